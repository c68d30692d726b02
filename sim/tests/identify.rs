//! `fc-sitl identify` on a vehicle whose truth only the test knows: the
//! inertias changed by tens of percent both ways and slow motors, flown on
//! the full plant (MPU-6050 noise, the estimator) by a controller designed
//! on the nominal model.

use common::airframe::Airframe;
use common::param::{self, ParamSet};
use sim::fly::{controller_index, fly_model_error};
use sim::identify::{identify, motor_time_constant};
use sim::scenario::Scenario;

fn truth() -> Airframe {
    let mut af = Airframe::quad_plus();
    af.inertia_kg_m2[0] *= 1.30;
    af.inertia_kg_m2[1] *= 1.20;
    af.inertia_kg_m2[2] *= 0.75;
    af.motor_time_constant_s = 0.055;
    af
}

/// `fc-sitl ARGS` succeeds, and its output is JSON.
fn fc_sitl_json(args: &[std::ffi::OsString]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fc-sitl")).args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn pole_placement() -> ParamSet {
    let mut ps = ParamSet::default();
    ps.set(param::CTRL_TYPE, controller_index("pole-placement").unwrap() as f32).unwrap();
    ps
}

/// The three chirps on `truth`, pole placement designed on the nominal model.
fn chirp_records(truth: Airframe) -> Vec<Vec<common::record::RecordSample>> {
    ["chirp-roll", "chirp-pitch", "chirp-yaw"]
        .iter()
        .map(|name| {
            let s = Scenario::built_in(name).unwrap();
            assert!(s.sensor_noise, "through the noisy IMU and the estimator");
            fly_model_error(Airframe::quad_plus(), truth, &s, pole_placement(), 0.0).unwrap().samples
        })
        .collect()
}

#[test]
fn three_chirp_records_give_the_inertias_within_5_percent_and_the_motor_lag_within_15() {
    let (nominal, truth) = (Airframe::quad_plus(), truth());
    let records = chirp_records(truth);
    let axes = identify(&nominal, &records).unwrap();
    for a in &axes {
        let want = truth.inertia_kg_m2[a.axis];
        let got = a.inertia_kg_m2;
        println!("{a:?} truth {want}");
        assert!((got.value - want).abs() < 0.05 * want, "axis {}: {got:?} vs {want}", a.axis);
        // The intervals count the noise; on roll and pitch the model is
        // the plant's and they hold the truth (yaw's unmodelled 2 % lies outside).
        if a.axis < 2 {
            assert!(got.low <= want && want <= got.high, "axis {}: the interval {got:?} misses {want}", a.axis);
        }
        assert!(got.high - got.low < 0.05 * want, "axis {}: {got:?}", a.axis);
        // Far from the nominal the controller was designed on.
        assert!((got.value - nominal.inertia_kg_m2[a.axis]).abs() > 0.1 * want);
    }
    // A ground station's record has the ESC pulses, not the law's command:
    // the same model from what the pulses make.
    let from_pulses: Vec<_> = records
        .iter()
        .map(|r| r.iter().map(|s| common::record::RecordSample { control: [f64::NAN; 3], ..*s }).collect::<Vec<_>>())
        .collect();
    let by_esc = identify(&nominal, &from_pulses).unwrap();
    for (a, b) in axes.iter().zip(&by_esc) {
        let want = truth.inertia_kg_m2[a.axis];
        println!("from the pulses: {b:?}");
        assert!((b.inertia_kg_m2.value - want).abs() < 0.05 * want, "axis {}: {b:?} vs {want}", a.axis);
    }
    assert!((motor_time_constant(&by_esc).value - 0.055).abs() < 0.15 * 0.055);
    let lag = motor_time_constant(&axes);
    println!("lag {lag:?}");
    assert!((lag.value - 0.055).abs() < 0.15 * 0.055 && lag.low <= 0.055 && 0.055 <= lag.high, "{lag:?}");
    for a in &axes {
        assert!(a.residual < 0.1, "{a:?}");
    }
}

/// The identified model uploaded as parameters (MDL_*): pole placement on
/// the truth's ideal plant is back to its zeta = 0.8, omega_n = 10 design.
#[test]
fn uploading_the_identified_model_puts_pole_placement_back_on_its_design() {
    let (nominal, truth) = (Airframe::quad_plus(), truth());
    let ps = pole_placement();
    let records = chirp_records(truth);
    let axes = identify(&nominal, &records).unwrap();
    let mut step = Scenario::built_in("step-roll").unwrap();
    step.step.as_mut().unwrap().at_s = 0.0;
    let design = sim::ideal::fly(&nominal, &step, &ps).unwrap().metrics[0];
    let before = sim::ideal::fly(&truth, &step, &ps).unwrap().metrics[0];
    let mut tuned = ps.clone();
    for (id, a) in [param::MDL_IXX, param::MDL_IYY, param::MDL_IZZ].into_iter().zip(&axes) {
        tuned.set(id, a.inertia_kg_m2.value as f32).unwrap();
    }
    tuned.set(param::MDL_TAU_M, motor_time_constant(&axes).value as f32).unwrap();
    let after = sim::ideal::fly(&truth, &step, &tuned).unwrap().metrics[0];
    let (o, s) = (
        |m: &common::metrics::AxisMetrics| m.overshoot_pct.unwrap(),
        |m: &common::metrics::AxisMetrics| m.settling_time_s.unwrap(),
    );
    println!("design {design:?}\nbefore {before:?}\nafter {after:?}");
    // 30 % more roll inertia than designed for: less damped, it overshoots.
    assert!(o(&before) > o(&design) + 1.0, "before {before:?}, design {design:?}");
    assert!((o(&after) - o(&design)).abs() < 1.0, "after {after:?}, design {design:?}");
    assert!((s(&after) - s(&design)).abs() < 0.15 * s(&design), "after {after:?}, design {design:?}");
}

/// Rotors 8 % stronger than the ESC map says: the accelerometer's specific
/// force against the map's thrust finds the scale, and the hover thrust
/// that holds the vehicle is lower by as much.
#[test]
fn the_accelerometer_finds_rotors_stronger_than_the_esc_map() {
    let nominal = Airframe::quad_plus();
    let mut strong = nominal;
    strong.esc.a2 *= 1.08;
    strong.esc.a1 *= 1.08;
    strong.esc.a0 *= 1.08;
    strong.rotor_thrust_max_n *= 1.08;
    let s = Scenario::built_in("chirp-roll").unwrap();
    let record = fly_model_error(nominal, strong, &s, pole_placement(), 0.0).unwrap().samples;
    let t = sim::identify::thrust(&nominal, std::slice::from_ref(&record)).unwrap();
    println!("{t:?}");
    assert!((t.esc_thrust_scale.value - 1.08).abs() < 0.01, "{t:?}");
    let want = nominal.mass_kg * nominal.gravity_m_s2 / (1.08 * 4.0 * nominal.rotor_thrust_max_n);
    assert!((t.hover_thrust.value - want).abs() < 0.01 * want, "{t:?} vs {want}");
    assert!(t.esc_thrust_scale.low < 1.08 && 1.08 < t.esc_thrust_scale.high, "{t:?}");
    // The vehicle's map says 8 % less thrust than it makes: on the nominal
    // hover thrust it climbs: the specific force up is above g.
    let up = -record.iter().map(|s| s.accel_frd_m_s2[2]).sum::<f64>() / record.len() as f64;
    assert!(up > 1.05 * nominal.gravity_m_s2, "{up}");
    // Without the accelerometer's columns there is no thrust model.
    let blind: Vec<_> =
        record.iter().map(|s| common::record::RecordSample { accel_frd_m_s2: [f64::NAN; 3], ..*s }).collect();
    assert!(sim::identify::thrust(&nominal, &[blind]).is_none());
}

/// The command line as a user runs it: three records flown on a plant
/// file, identified, written as a `.params` file the vehicle accepts.
#[test]
fn the_cli_identifies_records_and_writes_a_params_file() {
    let dir = std::env::temp_dir().join(format!("vetor-identify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let t = truth();
    let plant = dir.join("truth.toml");
    std::fs::write(
        &plant,
        format!(
            "base = \"quad-plus\"\ninertia_xx_kg_m2 = {}\ninertia_yy_kg_m2 = {}\ninertia_zz_kg_m2 = {}\nmotor_time_constant_s = 0.055\n",
            t.inertia_kg_m2[0], t.inertia_kg_m2[1], t.inertia_kg_m2[2]
        ),
    )
    .unwrap();
    let fc_sitl = env!("CARGO_BIN_EXE_fc-sitl");
    let mut records = Vec::new();
    for axis in ["roll", "pitch", "yaw"] {
        let csv = dir.join(format!("chirp-{axis}.csv"));
        let out = std::process::Command::new(fc_sitl)
            .args(["fly", "--scenario", &format!("chirp-{axis}"), "--plant-airframe"])
            .arg(&plant)
            .arg("--out")
            .arg(&csv)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        records.push(csv);
    }
    let params = dir.join("model.params");
    let mut args: Vec<std::ffi::OsString> = vec!["identify".into(), "--json".into()];
    args.extend(records.iter().map(|r| r.clone().into_os_string()));
    args.extend(["--params-out".into(), params.clone().into_os_string()]);
    let v = fc_sitl_json(&args);
    let ixx = v["parameters"]["MDL_IXX"].as_f64().unwrap();
    assert!((ixx - t.inertia_kg_m2[0]).abs() < 0.05 * t.inertia_kg_m2[0], "{v}");
    let text = std::fs::read_to_string(&params).unwrap();
    let names: Vec<&str> =
        text.lines().filter(|l| !l.starts_with('#')).map(|l| l.split('\t').nth(2).unwrap()).collect();
    assert_eq!(names, ["MDL_IXX", "MDL_IYY", "MDL_IZZ", "MDL_TAU_M", "THR_HOVER"]);
    // The truth's rotors are the model's: the map's thrust holds it.
    let scale = v["thrust"]["esc_thrust_scale"]["value"].as_f64().unwrap();
    assert!((scale - 1.0).abs() < 0.02, "{v}");
    // A record that moves no axis is no model: the error names what to fly.
    let level = dir.join("level.csv");
    let out =
        std::process::Command::new(fc_sitl).args(["fly", "--scenario", "gusts", "--out"]).arg(&level).output().unwrap();
    assert!(out.status.success());
    let out = std::process::Command::new(fc_sitl).arg("identify").arg(&level).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("chirp-roll"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A thrust stand's table of rotors unlike the model's (weaker, more drag,
/// another thrust coefficient), read with noise: the CLI fits the ESC
/// curve, d/b, b and d back within their intervals, and writes an airframe
/// and model parameters the tools and the vehicle accept.
#[test]
fn a_thrust_stand_table_gives_the_esc_curve_and_the_rotor_coefficients() {
    let dir = std::env::temp_dir().join(format!("vetor-stand-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let nominal = Airframe::quad_plus();
    let (scale, b, d) = (0.93, nominal.thrust_coeff_n_s2_rad2 * 1.1, nominal.thrust_coeff_n_s2_rad2 * 1.1 * 0.025);
    let mut rng = common::rng::Rng::new(7);
    let mut table = String::from("pulse_us,thrust_n,torque_n_m,speed_rad_s\n1000,0,0,0\n");
    for p in (1050..=2000).step_by(50) {
        let t = scale * nominal.esc.thrust_n((p - 1000) as f64);
        let w = (t / b).sqrt();
        // A load cell's noise, 0.02 N and 0.0005 N m; the rotor turns CCW.
        let (tn, qn) = (t + 0.02 * rng.gaussian(), -(d * w * w) + 0.0005 * rng.gaussian());
        table += &format!("{p},{tn:.4},{qn:.5},{w:.2}\n");
    }
    let csv = dir.join("stand.csv");
    std::fs::write(&csv, &table).unwrap();
    let (toml, params) = (dir.join("rotors.toml"), dir.join("rotors.params"));
    let fc_sitl = env!("CARGO_BIN_EXE_fc-sitl");
    let v = fc_sitl_json(&[
        "identify".into(),
        "--json".into(),
        "--thrust-stand".into(),
        csv.clone().into_os_string(),
        "--airframe-out".into(),
        toml.clone().into_os_string(),
        "--params-out".into(),
        params.clone().into_os_string(),
    ]);
    println!("{v}");
    let within = |key: &str, want: f64| {
        let e = &v[key];
        let (val, lo, hi) = (e["value"].as_f64().unwrap(), e["low"].as_f64().unwrap(), e["high"].as_f64().unwrap());
        assert!(lo <= want && want <= hi, "{key}: {e} misses {want}");
        assert!((val - want).abs() < 0.03 * want.abs(), "{key}: {val} vs {want}");
    };
    within("esc_a2_n", scale * nominal.esc.a2);
    within("esc_a1_n", scale * nominal.esc.a1);
    within("yaw_per_thrust_m", 0.025);
    within("thrust_coeff_n_s2_rad2", b);
    within("drag_coeff_n_m_s2_rad2", d);
    // The airframe the tools fly, with the weaker rotors' full thrust.
    let fitted = Airframe::load(toml.to_str().unwrap()).unwrap();
    let max = scale * nominal.esc.thrust_n(1000.0);
    assert!((fitted.rotor_thrust_max_n - max).abs() < 0.01 * max, "{fitted:?}");
    // The model parameters, each a value the vehicle takes.
    let text = std::fs::read_to_string(&params).unwrap();
    let kd: f64 = text.lines().find(|l| l.contains("MDL_KD")).unwrap().split('\t').nth(3).unwrap().parse().unwrap();
    assert!((kd - d).abs() < 0.03 * d, "{text}");
    // A table with a column the stand cannot have is refused, saying which.
    std::fs::write(&csv, "pulse_us,thrust_n,torque_n_m,rpm\n").unwrap();
    let out = std::process::Command::new(fc_sitl).args(["identify", "--thrust-stand"]).arg(&csv).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("unknown column 'rpm'"));
    let _ = std::fs::remove_dir_all(&dir);
}
