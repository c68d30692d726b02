//! `fc-sitl reproduce` as a reader runs it: every figure a file, every
//! table's reading physical (the firmware's row is flown by the FIL tests,
//! tests/python/test_fil.py, where QEMU is).

use serde_json::Value;
use std::process::Command;

fn figure<'a>(v: &'a Value, id: &str) -> &'a Value {
    v["figures"].as_array().unwrap().iter().find(|f| f["id"] == id).unwrap_or_else(|| panic!("no figure {id}"))
}

#[test]
fn reproduce_redraws_both_documents_and_walks_the_step_through_the_layers() {
    let dir = std::env::temp_dir().join(format!("vetor-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out =
        Command::new(env!("CARGO_BIN_EXE_fc-sitl")).args(["reproduce", "--json", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let ids: Vec<&str> = v["figures"].as_array().unwrap().iter().map(|f| f["id"].as_str().unwrap()).collect();
    let want = [
        "thesis-fig14",
        "thesis-fig15",
        "thesis-fig16",
        "thesis-fig17",
        "doc001-fig3",
        "doc001-fig4",
        "doc001-fig5",
        "doc001-fig6",
        "doc001-fig7",
        "doc001-fig8",
    ];
    assert_eq!(ids, want);
    for f in v["figures"].as_array().unwrap() {
        let png = std::fs::read(dir.join(f["file"].as_str().unwrap())).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{}", f["id"]);
        assert!(!f["corrections"].as_array().unwrap().is_empty(), "{}: no correction named", f["id"]);
    }
    // Fig 14: the ideal plant gives the design's zeta = 0.8 overshoot, and
    // the printed gain is the continuous design's.
    let fig14 = figure(&v, "thesis-fig14");
    let zeta_overshoot = 100.0 * (-0.8 * std::f64::consts::PI / (1.0f64 - 0.64).sqrt()).exp();
    let ideal = fig14["data"]["ideal"]["overshoot_pct"].as_f64().unwrap();
    let design = fig14["data"]["design"]["overshoot_pct"].as_f64().unwrap();
    assert!((ideal - zeta_overshoot).abs() < 0.1 && (design - zeta_overshoot).abs() < 0.02, "{ideal} {design}");
    let k = &fig14["data"]["k_continuous"];
    assert!((k[0].as_f64().unwrap() - 6.0267).abs() < 1e-3 && (k[1].as_f64().unwrap() - 0.9643).abs() < 1e-3);
    // Fig 17: the code as printed "settles" in two samples, an artefact; the
    // TV-LQR as it runs needs tens of samples, starts from a small gain
    // and uses less effort than the DLQR.
    let fig17 = &figure(&v, "thesis-fig17")["data"];
    assert!(fig17["printed_settled_samples"].as_u64().unwrap() <= 2, "{fig17}");
    let (fwd, dlqr) =
        (fig17["forward_settled_samples"].as_u64().unwrap(), fig17["dlqr_settled_samples"].as_u64().unwrap());
    assert!(fwd > dlqr && dlqr > 20, "{fig17}");
    assert!(fig17["forward_first_gain"][0].as_f64().unwrap() < 0.1 * fig17["dlqr_gain"][0].as_f64().unwrap());
    assert!(fig17["forward_peak_effort"].as_f64().unwrap() < fig17["dlqr_peak_effort"].as_f64().unwrap());
    // Document 001: with the yaw rate held its law reaches both references;
    // the same law with yaw free does not, and the vehicle's design does, faster.
    for id in ["doc001-fig3", "doc001-fig6"] {
        let d = &figure(&v, id)["data"];
        let held = d["held"]["settling_time_s"].as_array().unwrap();
        assert!(held.iter().all(|t| t.as_f64().is_some_and(|t| t < 7.0)), "{id}: {d}");
        let vehicle = d["vehicle"]["settling_time_s"].as_array().unwrap();
        assert!(vehicle.iter().all(|t| t.as_f64().is_some_and(|t| t < 2.0)), "{id}: {d}");
        let free = &d["free"];
        assert!(
            free.get("error").is_some() || free["settling_time_s"].as_array().unwrap().iter().all(Value::is_null),
            "{id}: {d}"
        );
    }
    // The layers: the ideal row is the design. The 30 ms motor lag makes
    // the loop third order (a real pole near -12 rad/s, the pair faster and
    // less damped, 16.7 rad/s at 0.64): it starts later and rises steeper.
    // A 10 deg step does not saturate the rotors. The estimator's lag is
    // what overshoots. The firmware's row says how to fly it.
    let layers = v["layers"].as_array().unwrap();
    assert_eq!(layers.len(), 6);
    let m = |i: usize, k: &str| layers[i]["metrics"][k].as_f64().unwrap();
    assert!((m(0, "overshoot_pct") - zeta_overshoot).abs() < 0.1, "{layers:?}");
    assert!(m(1, "rise_time_s") < 0.9 * m(0, "rise_time_s"), "{layers:?}");
    assert!((m(2, "rms_error_deg") - m(1, "rms_error_deg")).abs() < 1e-6, "{layers:?}");
    assert!(layers[2]["note"].as_str().unwrap().contains("no rotor reaches its limits"), "{layers:?}");
    assert!(m(4, "overshoot_pct") > m(3, "overshoot_pct") + 3.0, "{layers:?}");
    assert!(layers[5]["metrics"].is_null() && layers[5]["note"].as_str().unwrap().contains("--firmware"));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| + motor lag |") && md.contains("![thesis-fig17](thesis-fig17-tvlqr.png)"), "{md}");
    assert!(std::fs::read(dir.join("layers-step-roll.png")).unwrap().starts_with(b"\x89PNG"));
    let _ = std::fs::remove_dir_all(&dir);
}
