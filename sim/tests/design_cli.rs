//! `fc-sitl design` as a user runs it.

use std::process::Command;

fn design(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fc-sitl")).arg("design").args(args).output().expect("run fc-sitl")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = design(args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

#[test]
fn pole_placement_prints_the_documents_roll_gain_by_default() {
    let v = json(&["--airframe", "quad-plus", "--controller", "pole-placement", "--json"]);
    let k = &v["axes"][0]["k_continuous"][0];
    assert_eq!(v["axes"][0]["axis"], "roll");
    assert!((k[0].as_f64().unwrap() - 6.0267).abs() < 5e-5, "{k}");
    assert!((k[1].as_f64().unwrap() - 0.9643).abs() < 5e-5, "{k}");
    let pole = &v["axes"][0]["poles_continuous"][0];
    assert!((pole["re"].as_f64().unwrap() + 8.0).abs() < 1e-9);
    // Discrete poles are exp(s Ts) of the continuous ones.
    let z = &v["axes"][2]["poles_discrete"][0];
    let want = (-0.08f64).exp() * 0.06f64.cos();
    assert!((z["re"].as_f64().unwrap() - want).abs() < 1e-9);
    let text = String::from_utf8(design(&["--controller", "pole-placement"]).stdout).unwrap();
    assert!(text.contains("[6.0267 0.9643]"), "{text}");
}

#[test]
fn lqr_and_tvlqr_print_their_riccati_solutions() {
    let v = json(&["--controller", "lqr", "--json"]);
    assert!(v["axes"][1]["riccati_discrete"].is_array());
    assert!((v["weights"]["r"].as_f64().unwrap() - 0.0025).abs() < 1e-12);
    let tv = json(&["--controller", "tvlqr", "--json"]);
    let k = tv["k_hover"].as_array().unwrap();
    assert_eq!(k.len(), 3);
    assert_eq!(k[0].as_array().unwrap().len(), 6);
    // At hover the coupled design is the per-axis DLQR.
    let per_axis = v["axes"][0]["k_discrete"][0][0].as_f64().unwrap();
    assert!((k[0][0].as_f64().unwrap() - per_axis).abs() < 1e-9);
}

#[test]
fn bad_design_inputs_are_refused_with_a_reason() {
    for (args, why) in [
        (&["--controller", "pole-placement", "--zeta", "-1"][..], "zeta must be finite and > 0"),
        (&["--controller", "pole-placement", "--omega-n", "nan"][..], "omega_n must be finite"),
        (&["--controller", "lqr", "--r", "0"][..], "R must be symmetric positive definite"),
        (&["--controller", "lqr", "--airframe", "hexa"][..], "unknown airframe 'hexa'"),
    ] {
        let out = design(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "{args:?}: {err}");
    }
}

#[test]
fn an_airframe_file_overrides_the_design_inputs() {
    let dir = std::env::temp_dir().join(format!("vetor-design-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("long-arms.toml");
    std::fs::write(&path, "base = \"quad-plus\"\narm_length_m = 0.58\n").unwrap();
    let v = json(&["--controller", "pole-placement", "--airframe", path.to_str().unwrap(), "--json"]);
    // Twice the arm, twice the input gain: half the roll gain.
    let k0 = v["axes"][0]["k_continuous"][0][0].as_f64().unwrap();
    assert!((k0 - 6.0267 / 2.0).abs() < 1e-3, "{k0}");
    std::fs::write(&path, "base = \"quad-plus\"\narm_lenght_m = 0.58\n").unwrap();
    let out = design(&["--controller", "lqr", "--airframe", path.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("did you mean 'arm_length_m'"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn quad_tilt_prints_the_nine_equilibria_of_table_1_and_their_lqr_gains() {
    let v = json(&["--airframe", "quad-tilt", "--controller", "scheduled-lqr", "--weights", "document", "--json"]);
    let rows = v["equilibria"].as_array().unwrap();
    assert_eq!(rows.len(), 9);
    let table_1 = [(-45, -45), (-45, 0), (-45, 45), (0, -45), (0, 0), (0, 45), (45, -45), (45, 0), (45, 45)];
    for (row, (th, ph)) in rows.iter().zip(table_1) {
        assert_eq!((row["theta0_deg"].as_f64().unwrap(), row["phi0_deg"].as_f64().unwrap()), (th as f64, ph as f64));
        assert!(row["balance_residual"].as_f64().unwrap() < 1e-6, "{row}");
        assert!(row["cost"].as_f64().unwrap() > 0.0);
        let k = row["lqr"]["k"].as_array().unwrap();
        assert_eq!((k.len(), k[0].as_array().unwrap().len()), (4, 4));
    }
    // Row 5 is Table 2's hover row: 198.9 rad/s on each rotor, untilted.
    let hover = &rows[4];
    for (i, w) in hover["rotor_speed_rad_s"].as_array().unwrap().iter().enumerate() {
        let want = if i % 2 == 0 { 198.9 } else { -198.9 };
        assert!((w.as_f64().unwrap() - want).abs() < 0.05, "{hover}");
    }
    assert!(hover["tilt_deg"].as_array().unwrap().iter().all(|a| a.as_f64().unwrap().abs() < 1e-3));
    // Each row predicts its 10 deg steps; at hover the angle loop is first
    // order at the weights' zero, -1 rad/s: rise 2.2 s (ln 9), settling 3.9 s (ln 50).
    for axis in ["phi", "theta"] {
        let p = &hover["predicted_step"][axis];
        assert!((p["rise_time_s"].as_f64().unwrap() - 9f64.ln()).abs() < 0.03, "{p}");
        assert!((p["settling_time_s"].as_f64().unwrap() - 50f64.ln()).abs() < 0.03, "{p}");
        assert!(p["overshoot_pct"].as_f64().unwrap() < 0.1, "{p}");
    }
    assert!(rows.iter().all(|r| r["predicted_step"]["phi"]["settling_time_s"].as_f64().is_some_and(|s| s < 10.0)));
    // Both weight sets, with their hover predictions: Bryson's weights
    // (the vehicle's) close the angle loop ten times faster.
    let sets = v["weight_sets"].as_array().unwrap();
    let names: Vec<&str> = sets.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["document", "bryson"]);
    let settle = |s: &serde_json::Value| s["predicted_step_at_hover"]["phi"]["settling_time_s"].as_f64().unwrap();
    assert!(settle(&sets[1]) < 0.1 * settle(&sets[0]), "{sets:?}");
    assert!(sets[1]["r_diag"][0].as_f64().unwrap() > 0.0 && sets[1]["spans"]["angle_rad"].as_f64().is_some());
    let bryson = json(&["--airframe", "quad-tilt", "--controller", "scheduled-lqr", "--yaw", "--json"]);
    assert_eq!(bryson["weights"], "bryson", "the vehicle's set is the default");
    // Each equilibrium's margins, loop at a time at each rotor, for both designs.
    for (design, v) in [("document, four states", &v), ("bryson, five states", &bryson)] {
        for row in v["equilibria"].as_array().unwrap() {
            let rotors = row["margins"].as_array().unwrap();
            assert_eq!(rotors.len(), 4, "{row}");
            for (i, r) in rotors.iter().enumerate() {
                assert_eq!(r["rotor"], i + 1);
                let m = &r["margins"];
                assert!(m["gain_margin_db"].as_f64().is_some_and(|g| g > 2.0), "{design} {}: {m}", row["index"]);
                assert!(m["includes"].as_str().unwrap().contains("loop at a time"));
            }
        }
    }
    let text = String::from_utf8(design(&["--airframe", "quad-tilt", "--controller", "scheduled-lqr"]).stdout).unwrap();
    assert_eq!(text.matches("margins (one sample of delay, loop at a time)").count(), 9, "{text}");
    // Every parameter is tagged document or assumed.
    let params = v["parameters"].as_array().unwrap();
    assert!(params.iter().all(|p| p["source"].get("document").is_some() || p["source"].get("assumed").is_some()));
    // The controller belongs to the airframe.
    assert!(!design(&["--airframe", "quad-plus", "--controller", "scheduled-lqr"]).status.success());
    assert!(!design(&["--airframe", "quad-tilt", "--controller", "lqr"]).status.success());
}

#[test]
fn every_design_prints_its_margins_and_a_faster_loop_has_less() {
    for c in ["pole-placement", "lqr", "tvlqr", "robust-lqr", "pid"] {
        let v = json(&["--controller", c, "--json"]);
        for axis in v["axes"].as_array().unwrap() {
            let m = &axis["margins"];
            let (gm, pm, dm) =
                (m["gain_margin_db"].as_f64(), m["phase_margin_deg"].as_f64(), m["delay_margin_s"].as_f64());
            assert!(gm.unwrap() > 3.0 && pm.unwrap() > 10.0 && dm.unwrap() > 0.005, "{c} {}: {m}", axis["axis"]);
            assert!(m["gain_crossover_rad_s"].as_f64() < m["phase_crossover_rad_s"].as_f64(), "{c}: {m}");
        }
    }
    // Faster poles cross over higher and leave less phase and delay.
    let slow = json(&["--controller", "pole-placement", "--omega-n", "8", "--json"]);
    let fast = json(&["--controller", "pole-placement", "--omega-n", "14", "--json"]);
    let (s, f) = (&slow["axes"][0]["margins"], &fast["axes"][0]["margins"]);
    assert!(f["gain_crossover_rad_s"].as_f64() > s["gain_crossover_rad_s"].as_f64(), "{s} {f}");
    assert!(f["phase_margin_deg"].as_f64() < s["phase_margin_deg"].as_f64(), "{s} {f}");
    assert!(f["delay_margin_s"].as_f64() < s["delay_margin_s"].as_f64(), "{s} {f}");
    let text = String::from_utf8(design(&["--controller", "pole-placement"]).stdout).unwrap();
    assert!(text.contains("margins (motor lag, one sample of delay): gain 11.4 dB"), "{text}");
    // The PID's integrator on the rate: it needs a least gain too, and only it.
    let pid = json(&["--controller", "pid", "--json"]);
    for axis in pid["axes"].as_array().unwrap() {
        let down = axis["margins"]["gain_reduction_margin_db"].as_f64();
        assert!(down.is_some_and(|d| d < -10.0), "{axis}");
    }
    let pp = json(&["--controller", "pole-placement", "--json"]);
    assert!(pp["axes"][0]["margins"]["gain_reduction_margin_db"].is_null());
}

#[test]
fn design_on_an_identified_model_shows_the_new_gains_beside_the_current_ones() {
    let dir = std::env::temp_dir().join(format!("vetor-design-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.params");
    // 30 % more roll inertia than the airframe says.
    std::fs::write(&path, "# identified\n1\t1\tMDL_IXX\t0.02272075\t9\n").unwrap();
    let v = json(&["--controller", "pole-placement", "--model", path.to_str().unwrap(), "--json"]);
    let roll = &v["retune"]["axes"][0];
    let (now, new) = (roll["k_now"][0].as_f64().unwrap(), roll["k_new"][0].as_f64().unwrap());
    // Pole placement keeps its poles: the gain grows with the inertia.
    assert!((new / now - 1.3).abs() < 0.01, "{roll}");
    // With today's gains the heavier axis overshoots more; the new ones give the design back.
    let over = |k: &str| roll[k]["overshoot_pct"].as_f64().unwrap();
    let designed = v["axes"][0]["predicted_step"]["overshoot_pct"].as_f64().unwrap();
    assert!(over("predicted_now") > designed + 1.0 && (over("predicted_new") - designed).abs() < 0.1, "{roll}");
    // The other axes did not change (but for the parameters' f32).
    let pitch = &v["retune"]["axes"][1];
    for i in 0..2 {
        let (a, b) = (pitch["k_now"][i].as_f64().unwrap(), pitch["k_new"][i].as_f64().unwrap());
        assert!((a - b).abs() < 1e-6 * a.abs(), "{pitch}");
    }
    std::fs::write(&path, "1\t1\tMDL_IZZ\t0.2\t9\n").unwrap();
    let out = design(&["--controller", "lqr", "--model", path.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("MDL_IZZ"));
    std::fs::write(&path, "1\t1\tMDL_SPIN\t1\t9\n").unwrap();
    let out = design(&["--controller", "lqr", "--model", path.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("no parameter MDL_SPIN"));
    let _ = std::fs::remove_dir_all(&dir);
}
