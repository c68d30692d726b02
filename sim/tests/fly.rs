//! Offline lockstep flights: what each controller does on the built-in
//! scenarios, in physical terms.

use common::airframe::Airframe;
use common::design::attitude::{AttitudeParams, THESIS_POLES, pole_placement};
use common::param::{self, ParamSet};
use sim::fly::{controller_index, fly, params_with};
use sim::scenario::Scenario;

fn params(controller: &str, integral: bool) -> ParamSet {
    let mut ps = ParamSet::default();
    ps.set(param::CTRL_TYPE, controller_index(controller).unwrap() as f32).unwrap();
    ps.set(param::CTRL_INT_EN, if integral { 1.0 } else { 0.0 }).unwrap();
    ps
}

#[test]
fn every_controller_follows_a_ten_degree_roll_step() {
    let s = Scenario::built_in("step-roll").unwrap();
    for c in ["pole-placement", "lqr", "tvlqr", "pid"] {
        let f = fly(Airframe::quad_plus(), &s, params(c, false)).unwrap();
        let m = f.metrics[0];
        assert!(m.rise_time_s.unwrap() < 0.6, "{c}: {m:?}");
        assert!(m.overshoot_pct.unwrap() < 15.0, "{c}: {m:?}");
        assert!(m.settling_time_s.unwrap() < 2.0, "{c}: {m:?}");
        assert!(m.steady_state_error_rad.abs() < 0.2f64.to_radians(), "{c}: {m:?}");
        // The other axes stay put.
        assert!(f.metrics[1].max_abs_error_rad < 1f64.to_radians(), "{c}: pitch {:?}", f.metrics[1]);
        // The plant really rolled (the estimate is not fooling the metrics).
        let last = f.samples.last().unwrap();
        assert!((last.true_attitude_rad[0].to_degrees() - 10.0).abs() < 2.0, "{c}: {last:?}");
    }
}

#[test]
fn a_constant_torque_leaves_the_offset_the_document_predicts_and_integral_action_removes_it() {
    let af = Airframe::quad_plus();
    let s = Scenario::built_in("disturbance").unwrap();
    let tau = s.disturbance_torque_n_m[0];
    let k1 = pole_placement(&AttitudeParams::<f64>::from_airframe(&af), THESIS_POLES).unwrap()[0].k_discrete[(0, 0)];
    let predicted = tau / (af.arm_length_m * k1);
    let plain = fly(af, &s, params("pole-placement", false)).unwrap();
    let offset = plain.metrics[0].steady_state_error_rad;
    assert!((offset - predicted).abs() < 0.05 * predicted, "offset {offset} vs tau/(l K1) = {predicted}");
    assert!(offset > 0.0, "a positive roll torque rolls right: positive error");
    let with_i = fly(af, &s, params("pole-placement", true)).unwrap();
    assert!(with_i.metrics[0].steady_state_error_rad.abs() < 0.05 * predicted, "{:?}", with_i.metrics[0]);
}

#[test]
fn a_tilted_start_is_brought_level_on_every_axis() {
    let s = Scenario::built_in("initial-attitude").unwrap();
    for c in ["pole-placement", "lqr", "tvlqr", "pid"] {
        let f = fly(Airframe::quad_plus(), &s, params(c, false)).unwrap();
        for (axis, m) in f.metrics.iter().enumerate() {
            assert!(m.settling_time_s.is_some_and(|t| t < 3.0), "{c} axis {axis}: {m:?}");
        }
    }
}

#[test]
fn the_same_scenario_flies_the_same_bit_for_bit() {
    let s = Scenario::built_in("gusts").unwrap();
    let a = fly(Airframe::quad_plus(), &s, params("tvlqr", false)).unwrap();
    let b = fly(Airframe::quad_plus(), &s, params("tvlqr", false)).unwrap();
    assert_eq!(common::record::to_csv(&a.samples), common::record::to_csv(&b.samples));
    let mut other = s.clone();
    other.seed += 1;
    let c = fly(Airframe::quad_plus(), &other, params("tvlqr", false)).unwrap();
    assert_ne!(common::record::to_csv(&a.samples), common::record::to_csv(&c.samples));
    assert_eq!(a.samples.len(), 1000);
    assert!((a.samples[999].time_s - 9.99).abs() < 1e-9, "1000 samples at 0.01 s");
}

#[test]
fn scenario_files_are_checked_and_errors_name_the_problem() {
    let dir = std::env::temp_dir().join(format!("vetor-scn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("s.toml");
    std::fs::write(&p, "name = \"x\"\nstep = { axis = \"pitch\", deg = -5 }\nsamples = 300\n").unwrap();
    let s = Scenario::load(p.to_str().unwrap()).unwrap();
    assert_eq!((s.samples, s.step_axis().unwrap()), (300, Some(1)));
    std::fs::write(&p, "name = \"x\"\nstepp = 1\n").unwrap();
    assert!(Scenario::load(p.to_str().unwrap()).unwrap_err().contains("unknown field `stepp`"));
    std::fs::write(&p, "name = \"x\"\nstep = { axis = \"spin\", deg = 5 }\n").unwrap();
    assert!(Scenario::load(p.to_str().unwrap()).unwrap_err().contains("must be roll, pitch or yaw"));
    assert!(Scenario::load("nope").unwrap_err().contains("unknown scenario"));
    assert!(params_with(&["PP_ZETA=abc".into()], ParamSet::default()).unwrap_err().contains("not a number"));
    assert!(params_with(&["PP_ZETA=9".into()], ParamSet::default()).unwrap_err().contains("out of range"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn quad_tilt_flies_document_001s_second_scenario_and_records_the_controller_index() {
    let dir = std::env::temp_dir().join(format!("vetor-tilt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("doc001-2.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fc-sitl"))
        .args(["fly", "--airframe", "quad-tilt", "--controller", "scheduled-lqr", "--scenario", "doc001-2", "--json"])
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["settling_time_s"]["phi"].as_f64().unwrap() <= 5.0, "{v}");
    assert!(v["settling_time_s"]["theta"].as_f64().unwrap() <= 5.0, "{v}");
    assert_eq!(v["chatter"], 0);
    let history = v["controller_history"].as_array().unwrap();
    assert_eq!(history.last().unwrap()["controller"], 9, "ends on the set nearest (60, 30) deg");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "controller").expect("a controller column");
    let last: Vec<&str> = text.lines().last().unwrap().split(',').collect();
    assert_eq!(last[col], "9");
    assert_eq!(text.lines().count(), 1001);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_thesis_forward_tvlqr_rises_slower_and_pushes_less_than_the_dlqr() {
    // The step at the first sample, as the thesis flies it: the forward
    // recursion's gain starts small (P0 = 0.1 I) and grows to the DLQR's.
    let mut s = Scenario::built_in("step-roll").unwrap();
    s.step.as_mut().unwrap().at_s = 0.0;
    let dlqr = fly(Airframe::quad_plus(), &s, params("lqr", false)).unwrap();
    let mut ps = params("tvlqr", false);
    let steady = fly(Airframe::quad_plus(), &s, ps.clone()).unwrap();
    ps.set(param::TVLQR_INIT, 1.0).unwrap();
    let forward = fly(Airframe::quad_plus(), &s, ps).unwrap();
    let (d, st, f) = (dlqr.metrics[0], steady.metrics[0], forward.metrics[0]);
    // From the DARE solution it is the DLQR (at hover the recursion stays there).
    assert!((st.rise_time_s.unwrap() - d.rise_time_s.unwrap()).abs() < 0.02, "{st:?} vs {d:?}");
    assert!(f.rise_time_s.unwrap() > d.rise_time_s.unwrap() + 0.05, "forward {f:?} vs DLQR {d:?}");
    assert!(f.peak_effort < 0.8 * d.peak_effort, "forward {f:?} vs DLQR {d:?}");
    // And it still gets there: the vehicle really rolled 10 degrees.
    let last = forward.samples.last().unwrap();
    assert!((last.true_attitude_rad[0].to_degrees() - 10.0).abs() < 1.0, "{last:?}");
}

#[test]
fn on_the_ideal_plant_pole_placement_overshoots_as_its_damping_says() {
    // The thesis's own simulation: true state, torques as commanded, the step at 0 s.
    let mut s = Scenario::built_in("step-roll").unwrap();
    s.step.as_mut().unwrap().at_s = 0.0;
    let ideal = sim::ideal::fly(&Airframe::quad_plus(), &s, &params("pole-placement", false)).unwrap();
    let m = ideal.metrics[0];
    let zeta: f64 = 0.8;
    let textbook = 100.0 * (-zeta * core::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
    assert!((m.overshoot_pct.unwrap() - textbook).abs() < 0.1, "{m:?} vs {textbook:.3} %");
    // omega_n = 10: rise 10-90 % about 0.24 s, 2 % settling under 4 / (zeta omega_n) = 0.5 s.
    assert!((m.rise_time_s.unwrap() - 0.24).abs() < 0.02 && m.settling_time_s.unwrap() < 0.5, "{m:?}");
    // The roll went right to 10 degrees and the other axes never moved.
    let last = ideal.samples.last().unwrap();
    assert!((last.attitude_rad[0].to_degrees() - 10.0).abs() < 1e-3);
    assert!(ideal.metrics[1].max_abs_error_rad < 1e-9 && ideal.metrics[2].max_abs_error_rad < 1e-9);
}
