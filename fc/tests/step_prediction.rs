//! Every controller flies the step its design predicts. A 10 deg roll step on
//! the vehicle's full plant (motor lag, the MPU-6050 with its filter and
//! noise, the attitude estimator) is held against the prediction of the
//! design model alone (`common::design::predict`: the double integrator held
//! over each sample, the motors' lag, the law's linear form), which shares
//! no code with the flight path. The same check refuses a loop whose gain is
//! 1.5 times too high or too low (the plant's inertia divided or multiplied
//! by 1.5: the torque per unit command is off by that much), for every
//! controller: a wrong gain anywhere between the design and the rotors
//! cannot pass.

use common::airframe::Airframe;
use common::design::attitude::{AttitudeParams, Axis, LqrWeights, lqr_design, pole_placement};
use common::design::predict::{AxisPlant, Law, StepMetrics, step_metrics, step_response};
use common::design::sylvester::SecondOrder;
use common::param::{self as p, ParamSet};
use fc::sitl::fly::{Flight, controller_index, fly_on};
use fc::sitl::scenario::Scenario;

/// Rise time within this share of the prediction.
const RISE_REL: f64 = 0.25;
/// Overshoot within this many percentage points.
const OVERSHOOT_PTS: f64 = 2.0;
/// 2 % settling within this much.
const SETTLING_S: f64 = 0.25;
/// The measured angle within this share of the step of the predicted one,
/// sample by sample over the 2 s after the step, one sample later: the
/// estimate the loop acts on lags the plant by a sample.
const CURVE: f64 = 0.04;
const CURVE_SAMPLES: usize = 200;

const CONTROLLERS: [&str; 4] = ["pole-placement", "lqr", "tvlqr", "pid"];

/// The linear form of `controller`'s roll law at the default parameters,
/// computed from the parameters as a reader of the documents would.
fn law(controller: &str, af: &Airframe) -> Law {
    let ps = ParamSet::default();
    let ap = AttitudeParams::<f64>::from_airframe(af);
    let f = |id| ps.f32(id) as f64;
    let k = |k: common::matrix::Mat<f64, 1, 2>| Law::StateFeedback { k: [k[(0, 0)], k[(0, 1)]] };
    match controller {
        "pole-placement" => {
            let poles = SecondOrder { omega_n_rad_s: f(p::PP_OMEGA_N), zeta: f(p::PP_ZETA) };
            k(pole_placement(&ap, poles).unwrap()[0].k_discrete)
        }
        // The TV-LQR at rest (zero rates) is the DLQR.
        "lqr" | "tvlqr" => {
            let w = LqrWeights {
                q_angle: f(p::LQR_Q_ANG),
                q_rate: f(p::LQR_Q_RATE),
                r: f(p::LQR_R),
                r_yaw: f(p::LQR_R_YAW),
            };
            k(lqr_design(&ap, w).unwrap()[0].k_discrete)
        }
        "pid" => Law::CascadedPid {
            angle_p: f(p::ATT_ROLL_P),
            rate_p: f(p::RATE_ROLL_P),
            rate_i: f(p::RATE_ROLL_I),
            rate_d: f(p::RATE_ROLL_D),
            input_per_accel: 1.0 / ap.input_gain(Axis::Roll),
        },
        other => panic!("no law for {other}"),
    }
}

struct Prediction {
    angle_rad: Vec<f64>,
    metrics: StepMetrics,
}

fn predict(controller: &str, af: &Airframe, step_rad: f64) -> Prediction {
    let ap = AttitudeParams::<f64>::from_airframe(af);
    let plant = AxisPlant {
        input_gain: ap.input_gain(Axis::Roll),
        sample_time_s: af.sample_time_s,
        motor_lag_s: af.motor_time_constant_s,
    };
    let angle_rad = step_response(plant, law(controller, af), step_rad, 400).unwrap();
    let metrics = step_metrics(&angle_rad, af.sample_time_s, step_rad);
    Prediction { angle_rad, metrics }
}

/// Every bound the flight breaks, named; empty when it flew as predicted.
fn deviations(f: &Flight, pred: &Prediction, at_s: f64, step_rad: f64) -> Vec<String> {
    let m = f.metrics[0];
    let pm = pred.metrics;
    let mut out = Vec::new();
    match (m.rise_time_s, pm.rise_time_s) {
        (Some(r), Some(pr)) if (r - pr).abs() <= RISE_REL * pr => {}
        (r, pr) => out.push(format!("rise {r:?} s vs predicted {pr:?} s")),
    }
    let os = m.overshoot_pct.unwrap_or(f64::NAN);
    if !((os - pm.overshoot_pct).abs() <= OVERSHOOT_PTS) {
        out.push(format!("overshoot {os:.2} % vs predicted {:.2} %", pm.overshoot_pct));
    }
    match (m.settling_time_s, pm.settling_time_s) {
        (Some(s), Some(ps)) if (s - ps).abs() <= SETTLING_S => {}
        (s, ps) => out.push(format!("settling {s:?} s vs predicted {ps:?} s")),
    }
    let k0 = f.samples.iter().position(|s| s.time_s >= at_s - 1e-9).expect("the step is in the record");
    let worst = (0..CURVE_SAMPLES)
        .map(|i| (f.samples[k0 + 1 + i].attitude_rad[0] - pred.angle_rad[i]).abs() / step_rad)
        .fold(0.0, f64::max);
    if worst > CURVE {
        out.push(format!("curve off the prediction by {:.1} % of the step", worst * 100.0));
    }
    out
}

/// The built-in 10 deg roll step, the vehicle designed for the "+" quad,
/// on a plant whose loop gain is `gain` times the designed one.
fn fly_with_gain(controller: &str, gain: f64) -> Flight {
    let af = Airframe::quad_plus();
    let mut truth = af;
    truth.inertia_kg_m2 = af.inertia_kg_m2.map(|i| i / gain);
    let mut ps = ParamSet::default();
    ps.set(p::CTRL_TYPE, controller_index(controller).unwrap() as f32).unwrap();
    fly_on(af, truth, &Scenario::built_in("step-roll").unwrap(), ps).unwrap()
}

#[test]
fn every_controller_flies_the_step_its_design_predicts_and_a_gain_off_by_half_again_does_not() {
    let af = Airframe::quad_plus();
    let s = Scenario::built_in("step-roll").unwrap();
    let st = s.step.as_ref().unwrap();
    let step_rad = st.deg.to_radians();
    for c in CONTROLLERS {
        let pred = predict(c, &af, step_rad);
        let nominal = fly_with_gain(c, 1.0);
        let off = deviations(&nominal, &pred, st.at_s, step_rad);
        assert!(off.is_empty(), "{c} did not fly its predicted step: {off:?}; {:?}", nominal.metrics[0]);
        // The prediction is a step that gets there: the check has teeth.
        assert!(pred.metrics.rise_time_s.is_some_and(|r| r > 0.05) && pred.metrics.settling_time_s.is_some());
        for gain in [1.5, 1.0 / 1.5] {
            let flight = fly_with_gain(c, gain);
            let off = deviations(&flight, &pred, st.at_s, step_rad);
            assert!(!off.is_empty(), "{c} with the loop gain x{gain:.2} passed as predicted: {:?}", flight.metrics[0]);
            if c == "pole-placement" || c == "pid" {
                // Rise, overshoot or settling alone tell it: a record's metrics suffice.
                assert!(off.iter().any(|o| !o.starts_with("curve")), "{c} x{gain:.2}: {off:?}");
            } else {
                // The thesis's LQR is overdamped: its slow pole sits near
                // -K1/K2, which no loop gain moves, so rise and settling
                // barely change; the faster pole does, and shows in the curve.
                assert!(off.iter().any(|o| o.starts_with("curve")), "{c} x{gain:.2}: {off:?}");
            }
        }
    }
}
