//! `fc-sitl compare` as a user runs it: the table, its files and the plots.

use std::process::Command;

#[test]
fn compare_flies_every_controller_on_every_airframe_and_writes_the_table_and_plots() {
    let dir = std::env::temp_dir().join(format!("vetor-compare-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_fc-sitl")).args(["compare", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // 8 scenarios x 5 controllers on quad-plus; on quad-tilt 2 switching rules on 6 of them
    // (not the yaw step or the yawing roll step) and on document 001's 2 scenarios (2 angles each).
    assert_eq!(rows.len(), 40 + 2 * 6 + 8);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let get = |sc: &str, ctrl: &str, axis: &str, c: &str| -> f64 {
        let r = rows
            .iter()
            .find(|r| r[col("scenario")] == sc && r[col("controller")] == ctrl && r[col("axis")] == axis)
            .unwrap();
        r[col(c)].parse().unwrap()
    };
    // Physical meaning: without integral action a constant torque leaves an offset, the PID's integrator removes it.
    assert!(get("disturbance", "pole-placement", "roll", "steady_state_error_deg") > 1.5);
    assert!(get("disturbance", "pid", "roll", "steady_state_error_deg").abs() < 0.1);
    // The thesis's pole placement is faster than its LQR on a roll step.
    assert!(get("step-roll", "pole-placement", "roll", "rise_s") < get("step-roll", "lqr", "roll", "rise_s"));
    // Document 001's scenarios settle within 5 s.
    for sc in ["doc001-1", "doc001-2"] {
        for axis in ["phi", "theta"] {
            assert!(get(sc, "scheduled-lqr", axis, "settling_s") <= 5.0, "{sc} {axis}");
        }
    }
    let md = std::fs::read_to_string(dir.join("compare.md")).unwrap();
    assert!(md.starts_with("| airframe | scenario |") && md.lines().filter(|l| l.starts_with('|')).count() == 2 + 60);
    // A verdict per scenario and axis, naming a winner and a runner-up of the same group.
    let verdicts: Vec<&str> = md.lines().filter(|l| l.starts_with("- ")).collect();
    assert_eq!(verdicts.len(), 8 + 6 + 4, "{md}");
    assert!(
        verdicts
            .iter()
            .any(|v| v.starts_with("- quad-plus yawing-roll-step (roll): ") && v.contains(" wins, RMS error "))
    );
    // Large rates: with the body rates of the turn fed forward every law follows the roll step.
    for c in ["pole-placement", "lqr", "tvlqr", "pid", "robust-lqr"] {
        assert!(get("yawing-roll-step", c, "roll", "rms_error_deg") < 2.0, "{c}");
    }
    // The tilt quad on the gusts with sensor noise, through its estimator: it stays near level.
    assert!(get("gusts", "scheduled-lqr", "phi", "rms_error_deg") < 2.0);
    for name in ["quad-plus-step-roll.png", "quad-plus-gusts.png", "quad-tilt-doc001-2-theta.png"] {
        let png = std::fs::read(dir.join(name)).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}");
        // IHDR: 960 x 540.
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 960);
        assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 540);
    }
    let bad = Command::new(env!("CARGO_BIN_EXE_fc-sitl"))
        .args(["compare", "--airframes", "quad-x", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("unknown airframe"));
    let _ = std::fs::remove_dir_all(&dir);
}
