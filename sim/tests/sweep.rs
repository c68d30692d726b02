//! `fc-sitl sweep`: Monte-Carlo flights over model error, and the replay
//! of its worst draw.

use common::airframe::Airframe;
use common::param::{self, ParamSet};
use sim::fly::{controller_index, fly_model_error};
use sim::scenario::Scenario;
use sim::sweep::{Ranges, SWEEP_ALTITUDE_M, sweep};
use std::process::Command;

const RANGES: Ranges =
    Ranges { inertia: 0.3, mass: 0.2, thrust: 0.2, drag: 0.2, motor_lag_s: [0.01, 0.06], imu_delay_s: [0.0, 0.01] };

fn params(controller: &str) -> ParamSet {
    let mut ps = ParamSet::default();
    ps.set(param::CTRL_TYPE, controller_index(controller).unwrap() as f32).unwrap();
    ps
}

fn scenario() -> Scenario {
    let mut s = Scenario::built_in("initial-attitude").unwrap();
    s.altitude_m = SWEEP_ALTITUDE_M;
    s
}

/// Pole placement's failures under model error were its yaw loop driven
/// between the ESC limits by the rotors' spin-up: a vehicle whose model says
/// its rotors have no inertia (MDL_JR 0: no spin-up filter) loses draws that
/// the same law with its filter keeps.
#[test]
fn the_spin_up_filter_keeps_the_draws_pole_placement_lost_to_its_yaw() {
    let af = Airframe::quad_plus();
    let (n, seed) = (60, 1);
    let mut bare = params("pole-placement");
    bare.set(param::MDL_JR, 0.0).unwrap();
    let unfiltered = sweep(&af, &scenario(), &bare, &RANGES, (seed, n, 2), &|| {});
    let pp = sweep(&af, &scenario(), &params("pole-placement"), &RANGES, (seed, n, 2), &|| {});
    let ok = |v: &[sim::sweep::Outcome]| v.iter().filter(|o| o.success).count();
    assert_eq!((pp.len(), unfiltered.len()), (n, n));
    // The same draws for both (flight i's plant is the i-th of the seed's stream).
    assert!(pp.iter().zip(&unfiltered).all(|(a, b)| a.draw == b.draw));
    assert!(ok(&pp) > ok(&unfiltered), "filtered {} of {n}, unfiltered {}", ok(&pp), ok(&unfiltered));
    let rescued = pp.iter().zip(&unfiltered).filter(|(a, b)| a.success && !b.success).count();
    assert!(rescued > 0);
    // A failure is physical: the vehicle ends more than 1 deg from level on some axis.
    for o in unfiltered.iter().filter(|o| !o.success) {
        assert!(o.final_error_rad > 1f64.to_radians(), "{o:?}");
    }
    // Threads do not change the outcome.
    let one = sweep(&af, &scenario(), &params("pole-placement"), &RANGES, (seed, 12, 1), &|| {});
    assert!(one.iter().zip(&pp).all(|(a, b)| a == b));
}

/// Motors three to ten times slower than the 30 ms every design assumes:
/// the robust LQR, designed with the lag in its model, keeps the vehicle;
/// the LQR and pole placement, designed on the double integrator, lose it.
#[test]
fn the_robust_lqr_survives_slow_motors_that_the_lqr_and_pole_placement_do_not() {
    let af = Airframe::quad_plus();
    let slow = Ranges { motor_lag_s: [0.1, 0.3], ..RANGES };
    let (n, seed) = (24, 1);
    let fly = |c: &str| sweep(&af, &scenario(), &params(c), &slow, (seed, n, 2), &|| {});
    let (pp, lqr, robust) = (fly("pole-placement"), fly("lqr"), fly("robust-lqr"));
    let ok = |v: &[sim::sweep::Outcome]| v.iter().filter(|o| o.success).count();
    assert!(ok(&robust) >= n * 8 / 10, "robust LQR {} of {n}", ok(&robust));
    assert!(ok(&lqr) <= n / 2 && ok(&pp) <= n / 2, "LQR {}, pole placement {} of {n}", ok(&lqr), ok(&pp));
    let rescued = lqr.iter().zip(&robust).filter(|(a, b)| a.draw == b.draw && !a.success && b.success).count();
    assert!(rescued >= n / 3, "{rescued} draws the LQR loses and the robust LQR keeps");
    // Lost is physical: the vehicle ends far from level (or tumbled).
    assert!(lqr.iter().filter(|o| !o.success).all(|o| o.final_error_rad > 1f64.to_radians()));
}

#[test]
fn the_cli_writes_its_table_plot_and_a_worst_draw_that_replays_exactly() {
    let dir = std::env::temp_dir().join(format!("vetor-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_fc-sitl"))
        .args(["sweep", "--controller", "pole-placement", "--n", "30", "--json", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["flights"], 30);
    assert!(v["real_time_factor"].as_f64().unwrap() > 1.0, "{v}");
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 31);
    assert!(std::fs::read(dir.join("sweep.png")).unwrap().starts_with(b"\x89PNG"));
    // The worst draw, flown again from its two files, ends where the sweep said.
    let worst = std::fs::read_to_string(dir.join("worst.toml")).unwrap();
    let delay: f64 = worst.lines().nth(1).unwrap().rsplit(' ').next().unwrap().parse().unwrap();
    let plant = Airframe::load(dir.join("worst.toml").to_str().unwrap()).unwrap();
    let s = Scenario::load(dir.join("scenario.toml").to_str().unwrap()).unwrap();
    assert_eq!(s, scenario());
    let f = fly_model_error(Airframe::quad_plus(), plant, &s, params("pole-placement"), delay).unwrap();
    let last = f.samples.last().unwrap();
    let err = (0..3)
        .map(|j| common::frame::wrap_pi(last.true_attitude_rad[j] - last.setpoint_rad[j]).abs())
        .fold(0.0, f64::max);
    let want = v["worst"]["final_error_deg"].as_f64().unwrap();
    assert!((err.to_degrees() - want).abs() < 1e-6, "replayed {} vs {want}", err.to_degrees());
    let _ = std::fs::remove_dir_all(&dir);
}
