//! Every controller flies the step its design predicts. A 10 deg roll step on
//! the vehicle's full plant (motor lag, the MPU-6050 with its filter and
//! noise, the attitude estimator) is held against the prediction of the
//! design model alone (`common::design::predict`: the double integrator held
//! over each sample, the motors' lag, the law's linear form), which shares
//! no code with the flight path. The same check refuses a loop whose gain is
//! 1.5 times too high or too low (the plant's inertia divided or multiplied
//! by 1.5: the torque per unit command is off by that much), for every
//! controller: a wrong gain anywhere between the design and the rotors
//! cannot pass. The tilt quad's scheduled LQR is held to its five-state
//! design model at hover in the same way (module `quad_tilt`).

use common::airframe::Airframe;
use common::design::attitude::{AttitudeParams, Axis, LqrWeights, lqr_design, pole_placement};
use common::design::predict::{AxisPlant, Law, StepMetrics, step_metrics, step_response};
use common::design::sylvester::SecondOrder;
use common::param::{self as p, ParamSet};
use sim::fly::{Flight, controller_index, fly_on};
use sim::scenario::Scenario;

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

/// The tilt quad's scheduled LQR: a 10 deg roll step from hover, where the
/// hover set flies it, against the five-state design model at hover (its
/// rotor speeds in closed form, tilts zero) closed by the design's own gain.
/// The document's weights (Q = 1e5 I, R = I) make the angle loop a first
/// order one at the zero of the weighted output, -1 rad/s, whatever the
/// loop gain: rise and settling do not show a gain error, the body rate does
/// (just after the step the rate is the rotors' moment over the inertia, so
/// it scales with the loop gain until the loop pulls it back).
mod quad_tilt {
    use common::design::predict::{StepMetrics, state_feedback_step, step_metrics};
    use common::design::scheduled::{DOCUMENT_WEIGHTS, DesignPoint, design5};
    use common::matrix::Mat;
    use common::plant::tiltrotor::{TILT_ROTORS, TiltAirframe};
    use fc::control::scheduled::Switching;
    use sim::fly_tilt::{TiltFlight, TiltScenario, fly, from_built_in, gain_table_for};

    struct Prediction {
        roll_rad: Vec<f64>,
        roll_rate_rad_s: Vec<f64>,
        metrics: StepMetrics,
    }

    fn predict(af: &TiltAirframe, step_rad: f64) -> Prediction {
        let w = af.hover_rotor_speed_rad_s();
        let hover = DesignPoint {
            theta0_rad: 0.0,
            phi0_rad: 0.0,
            rotor_speed_rad_s: TILT_ROTORS.map(|r| r.speed_sign() * w),
            tilt_rad: [0.0; 4],
        };
        let g = design5(af, hover, &DOCUMENT_WEIGHTS).unwrap();
        // x = [p q r phi theta]: the reference moves phi.
        let x_ref = Mat::from_rows([[0.0], [0.0], [0.0], [step_rad], [0.0]]);
        let x = state_feedback_step(&g.ad, &g.bd, &g.k, &x_ref, 900);
        let roll_rad: Vec<f64> = x.iter().map(|x| x[(3, 0)]).collect();
        let metrics = step_metrics(&roll_rad, af.sample_time_s, step_rad);
        Prediction { roll_rad, roll_rate_rad_s: x.iter().map(|x| x[(0, 0)]).collect(), metrics }
    }

    /// Bounds of one check: the angle curve over `curve_s` and the body
    /// rate over the first second, as shares of the step and of the
    /// predicted peak rate; settling only where the loop sees the plant's
    /// own state (see the full-plant test).
    struct Bounds {
        rise_rel: f64,
        curve: f64,
        curve_s: f64,
        rate: f64,
        settling_s: Option<f64>,
    }

    fn deviations(f: &TiltFlight, sc: &TiltScenario, pred: &Prediction, b: &Bounds) -> Vec<String> {
        let step_rad = sc.reference_deg.0.to_radians();
        // The sample of the step, then the state one sample on (the law acts on the sample it reads).
        let k0 = f.samples.iter().position(|s| s.time_s >= sc.step_at_s - 1e-9).expect("the step is in the record");
        let after = &f.samples[k0 + 1..];
        assert!(after.iter().all(|s| s.controller == 5), "the hover set flies a 10 deg step");
        let roll: Vec<f64> = after.iter().map(|s| s.attitude_rad[0]).collect();
        let m = step_metrics(&roll, 0.01, step_rad);
        let pm = pred.metrics;
        let mut out = Vec::new();
        match (m.rise_time_s, pm.rise_time_s) {
            (Some(r), Some(pr)) if (r - pr).abs() <= b.rise_rel * pr => {}
            (r, pr) => out.push(format!("rise {r:?} s vs predicted {pr:?} s")),
        }
        if (m.overshoot_pct - pm.overshoot_pct).abs() > 2.0 {
            out.push(format!("overshoot {:.2} % vs predicted {:.2} %", m.overshoot_pct, pm.overshoot_pct));
        }
        if let Some(tol) = b.settling_s {
            match (m.settling_time_s, pm.settling_time_s) {
                (Some(s), Some(ps)) if (s - ps).abs() <= tol => {}
                (s, ps) => out.push(format!("settling {s:?} s vs predicted {ps:?} s")),
            }
        }
        let n = (b.curve_s / 0.01) as usize;
        let worst = (0..n).map(|i| (roll[i] - pred.roll_rad[i]).abs() / step_rad).fold(0.0, f64::max);
        if worst > b.curve {
            out.push(format!("roll curve off the prediction by {:.1} % of the step", worst * 100.0));
        }
        let peak = pred.roll_rate_rad_s.iter().copied().fold(0.0, f64::max);
        let worst =
            (0..100).map(|i| (after[i].rate_rad_s[0] - pred.roll_rate_rad_s[i]).abs() / peak).fold(0.0, f64::max);
        if worst > b.rate {
            out.push(format!("roll rate off the prediction by {:.1} % of its peak", worst * 100.0));
        }
        out
    }

    fn check(sc: &TiltScenario, b: &Bounds) {
        let af = TiltAirframe::quad_tilt();
        let table = gain_table_for(&af, sim::fly_tilt::TiltWeights::Document).unwrap();
        let pred = predict(&af, sc.reference_deg.0.to_radians());
        assert!(pred.metrics.rise_time_s.is_some_and(|r| r > 1.0) && pred.metrics.settling_time_s.is_some());
        for gain in [1.0, 1.5, 1.0 / 1.5] {
            let mut truth = af;
            truth.inertia_kg_m2 = af.inertia_kg_m2.map(|i| i / gain);
            let f = fly(truth, &table, sc, Switching::HYSTERESIS).unwrap();
            let off = deviations(&f, sc, &pred, b);
            if gain == 1.0 {
                assert!(off.is_empty(), "the tilt quad did not fly its predicted step: {off:?}");
            } else {
                assert!(off.iter().any(|o| o.starts_with("roll rate")), "loop gain x{gain:.2} passed: {off:?}");
            }
        }
    }

    #[test]
    fn on_its_own_state_the_tilt_quad_flies_its_design_model_and_a_gain_off_by_half_again_shows_in_the_rate() {
        // The document's setting: the law reads the plant's state.
        let sc = TiltScenario { estimator: false, ..from_built_in("step-roll").unwrap().unwrap() };
        check(&sc, &Bounds { rise_rel: 0.02, curve: 0.01, curve_s: 9.0, rate: 0.05, settling_s: Some(0.05) });
    }

    #[test]
    fn on_the_full_plant_the_tilt_quad_flies_close_to_its_design_model_and_a_gain_off_by_half_again_shows_in_the_rate()
    {
        // Through the MPU-6050 with its noise and the attitude estimator. A
        // body held at 10 deg with untilted rotors accelerates sideways, and
        // the estimator's accelerometer correction reads that specific force
        // as less roll: the held angle creeps off over seconds (rise 20 %
        // slower, no 2 % settling in 9.5 s). So the angle is held to the
        // prediction over the first 3 s, and settling is not asserted here.
        let sc = from_built_in("step-roll").unwrap().unwrap();
        assert!(sc.estimator && sc.sensor_noise);
        check(&sc, &Bounds { rise_rel: 0.25, curve: 0.05, curve_s: 3.0, rate: 0.12, settling_s: None });
    }
}

/// The MPC of the tilt quad: a position step small enough that no bound
/// binds is flown as the unconstrained receding-horizon law, the constant
/// gain of the finite-horizon LQ problem with the MPC's weights (a backward
/// Riccati recursion over its horizon), on the model its module documents
/// (hover: a tilt of one radian gives g/2 of acceleration on its axis, the
/// collective `8 k_p Omega_h / m` per rad/s, linear drag), held over each
/// 50 ms step. Independent of the QP and its solver: a flight that strays
/// from it has a model, a weight or an input path that is not the design.
mod mpc {
    use common::design::predict::{StepMetrics, step_metrics};
    use common::design::zoh::zoh;
    use common::matrix::Mat;
    use common::plant::tiltrotor::TiltAirframe;
    use sim::fly_tilt::gain_table_for;
    use sim::mpc::{HORIZON, MPC_TS, MpcFlight, MpcScenario, Q_POS, Q_VEL, R_COLLECTIVE, R_TILT, Start, fly_with};

    /// North, east, down [m]: the first plan's tilts stay under the 0.3 rad
    /// a step may move them, and its collective under its 20 rad/s.
    const STEP_NED_M: [f64; 3] = [0.05, 0.04, -0.02];
    const STEPS: usize = 60;
    /// Rise within this share of the prediction (a sample is 7 % of it).
    const RISE_REL: f64 = 0.1;
    /// Each axis within this share of its step of the predicted path, step by step.
    const CURVE: f64 = 0.05;

    /// Positions after each MPC step, and the first input.
    fn predict(af: &TiltAirframe) -> (Vec<[f64; 3]>, [f64; 3]) {
        let (m, kd, g) = (af.mass_kg, af.body_drag_n_s_m, af.gravity_m_s2);
        let mut a = Mat::<f64, 6, 6>::zeros();
        let mut b = Mat::<f64, 6, 3>::zeros();
        for i in 0..3 {
            a[(i, 3 + i)] = 1.0;
            a[(3 + i, 3 + i)] = -kd / m;
        }
        // Two rotors of four tilt per axis: 2 k_p Omega_h^2 / m = g / 2.
        b[(3, 0)] = g / 2.0;
        b[(4, 1)] = g / 2.0;
        b[(5, 2)] = -8.0 * af.thrust_coeff * af.hover_rotor_speed_rad_s() / m;
        let (ad, bd) = zoh(&a, &b, MPC_TS).unwrap();
        let q = Mat::diag([Q_POS, Q_POS, Q_POS, Q_VEL, Q_VEL, Q_VEL]);
        let r = Mat::diag([R_TILT, R_TILT, R_COLLECTIVE]);
        // The cost weighs x_1 .. x_N; the gain of the first step is the one applied.
        let (mut s, mut k) = (q, Mat::<f64, 3, 6>::zeros());
        for n in 0..HORIZON {
            k = (r + bd.transpose() * s * bd).inverse().unwrap() * (bd.transpose() * s * ad);
            if n + 1 < HORIZON {
                s = q + ad.transpose() * s * (ad - bd * k);
            }
        }
        let [n, e, d] = STEP_NED_M;
        let x_ref = Mat::from_rows([[n], [e], [d], [0.0], [0.0], [0.0]]);
        let mut x = Mat::<f64, 6, 1>::zeros();
        let mut out = Vec::with_capacity(STEPS);
        let mut first = None;
        for _ in 0..STEPS {
            let u = (k * (x - x_ref)).scale(-1.0);
            first.get_or_insert([u[(0, 0)], u[(1, 0)], u[(2, 0)]]);
            x = ad * x + bd * u;
            out.push([x[(0, 0)], x[(1, 0)], x[(2, 0)]]);
        }
        (out, first.unwrap())
    }

    /// Each axis's position at the end of each MPC step of the flight.
    fn flown(f: &MpcFlight, af: &TiltAirframe) -> Vec<[f64; 3]> {
        let per = (MPC_TS / af.sample_time_s).round() as usize;
        (1..=STEPS).map(|j| f.samples[j * per].position_ned_m).collect()
    }

    fn metrics(p: &[[f64; 3]], axis: usize) -> StepMetrics {
        let y: Vec<f64> = p.iter().map(|p| p[axis]).collect();
        step_metrics(&y, MPC_TS, STEP_NED_M[axis])
    }

    fn deviations(flight: &[[f64; 3]], pred: &[[f64; 3]]) -> Vec<String> {
        let mut out = Vec::new();
        for (axis, name) in ["north", "east", "down"].iter().enumerate() {
            let (m, pm) = (metrics(flight, axis), metrics(pred, axis));
            match (m.rise_time_s, pm.rise_time_s) {
                (Some(r), Some(pr)) if (r - pr).abs() <= RISE_REL * pr => {}
                (r, pr) => out.push(format!("{name}: rise {r:?} s vs predicted {pr:?} s")),
            }
            if (m.overshoot_pct - pm.overshoot_pct).abs() > 2.0 {
                out.push(format!("{name}: overshoot {:.2} % vs predicted {:.2} %", m.overshoot_pct, pm.overshoot_pct));
            }
            match (m.settling_time_s, pm.settling_time_s) {
                (Some(s), Some(ps)) if (s - ps).abs() <= 0.25 => {}
                (s, ps) => out.push(format!("{name}: settling {s:?} s vs predicted {ps:?} s")),
            }
            let worst = flight
                .iter()
                .zip(pred)
                .map(|(f, p)| (f[axis] - p[axis]).abs() / STEP_NED_M[axis].abs())
                .fold(0.0, f64::max);
            if worst > CURVE {
                out.push(format!("{name}: curve off the prediction by {:.1} % of the step", worst * 100.0));
            }
        }
        out
    }

    #[test]
    fn a_small_position_step_is_flown_as_the_mpcs_unconstrained_law_and_a_model_off_by_half_again_is_not() {
        let af = TiltAirframe::quad_tilt();
        let table = gain_table_for(&af, sim::fly_tilt::TiltWeights::Document).unwrap();
        let (pred, first) = predict(&af);
        let fly = |gain: f64| {
            let sc = MpcScenario::Step { position_ned_m: STEP_NED_M };
            let seconds = (STEPS + 2) as f64 * MPC_TS;
            fly_with(af, &table, sc, seconds, 1.0, Start::Shifted, gain).unwrap()
        };
        let nominal = fly(1.0);
        // No bound binds: the QP's first move is the LQ law's, to the solver's tolerance.
        for (j, (u, want)) in nominal.inputs[0].iter().zip(first).enumerate() {
            assert!((u - want).abs() <= 1e-6 * want.abs(), "input {j}: {u} vs {want}");
        }
        assert!(first[..2].iter().all(|t| t.abs() < nominal.limits.tilt_rate_rad));
        let off = deviations(&flown(&nominal, &af), &pred);
        assert!(off.is_empty(), "the MPC did not fly its predicted step: {off:?}");
        // It is a step that gets there: the check has teeth.
        assert!(metrics(&pred, 0).rise_time_s.is_some_and(|r| r > 0.3) && metrics(&pred, 0).settling_time_s.is_some());
        for gain in [1.5, 1.0 / 1.5] {
            let off = deviations(&flown(&fly(gain), &af), &pred);
            for what in ["north: rise", "north: curve", "east: rise", "east: curve"] {
                assert!(off.iter().any(|o| o.starts_with(what)), "model x{gain:.2}: no {what} deviation in {off:?}");
            }
        }
    }
}
