//! `fc-sitl fly --airframe quad-tilt`: document 001's two scenarios on the
//! full model of the thrust-vectoring quad, with yaw free, flown by the
//! gain-scheduled LQR ([`fc::control::scheduled`]).
//!
//! The gain table is the shipped design for the airframe of model.md, or
//! designed at start for any other (trim by COBYLA, five-state DLQR at each
//! of Table 1's points), and handed to the controller as data. The
//! controller reads the plant's state (the document's setting; this
//! airframe has no IMU model yet). Angles in the record are the document's
//! (z up), in degrees.

use common::design::scheduled::{
    BRYSON_SPANS, DOCUMENT_WEIGHTS, DesignPoint, Weights, bryson_weights, design4, design5,
};
use common::design::trim::{RHO1, table_1};
use common::frame::{Euler, Quat};
use common::param::{self, ParamSet};
use common::plant::disturbance::{Disturbance, DisturbanceSpec};
use common::plant::sensor::{ImuSpec, Mpu6050};
use common::plant::tiltrotor::{TiltAirframe, TiltPlant, TiltState};
use common::rng::Rng;
use fc::control::scheduled::{GainSet, ScheduledLqr, Switching, state_from_frd};
use fc::estimate::Mahony;

/// A flight of the tilt quad (angles in degrees, the document's frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltScenario {
    pub name: &'static str,
    /// `(phi, theta)` at the start.
    pub initial_deg: (f64, f64),
    pub initial_yaw_deg: f64,
    /// `(phi, theta)` to reach, from `step_at_s` on (level before).
    pub reference_deg: (f64, f64),
    pub step_at_s: f64,
    pub samples: usize,
    pub disturbance: DisturbanceSpec,
    /// The controller reads an MPU-6050 through the attitude estimator; if
    /// not, the plant's state (the document's setting).
    pub estimator: bool,
    pub sensor_noise: bool,
    pub seed: u64,
}

const DOCUMENT: TiltScenario = TiltScenario {
    name: "",
    initial_deg: (0.0, 0.0),
    initial_yaw_deg: 0.0,
    reference_deg: (0.0, 0.0),
    step_at_s: 0.0,
    samples: 1000,
    disturbance: DisturbanceSpec { force_ned_n: [0.0; 3], torque_frd_n_m: [0.0; 3], gust: None },
    estimator: false,
    sensor_noise: false,
    seed: 1,
};

/// Document 001's two scenarios.
pub const SCENARIOS: [TiltScenario; 2] = [
    TiltScenario { name: "doc001-1", reference_deg: (-30.0, 30.0), ..DOCUMENT },
    TiltScenario { name: "doc001-2", initial_deg: (-30.0, -60.0), reference_deg: (60.0, 30.0), ..DOCUMENT },
];

/// A built-in scenario of `quad-plus` flown by the tilt quad: the same step,
/// initial attitude, disturbance, gusts and sensor noise, through its IMU and
/// estimator. FRD pitch is minus the document's theta. `None` for the yaw
/// step: this airframe's controller holds yaw rate, not heading.
pub fn from_built_in(name: &'static str) -> Result<Option<TiltScenario>, String> {
    let s = super::scenario::Scenario::load(name)?;
    let axis = s.step_axis()?;
    // quad-tilt holds yaw rate, not heading: no yaw step, and no scenario of
    // a heading turning at a rate it would take for a setpoint.
    if axis == Some(2) || s.yaw_rate_deg_s != 0.0 {
        return Ok(None);
    }
    let (mut reference, mut at) = ((0.0, 0.0), 0.0);
    if let (Some(ax), Some(st)) = (axis, &s.step) {
        reference = if ax == 0 { (st.deg, 0.0) } else { (0.0, -st.deg) };
        at = st.at_s;
    }
    let [r, p, y] = s.initial_attitude_deg;
    Ok(Some(TiltScenario {
        name,
        initial_deg: (r, -p),
        initial_yaw_deg: y,
        reference_deg: reference,
        step_at_s: at,
        samples: s.samples,
        disturbance: DisturbanceSpec {
            force_ned_n: [0.0; 3],
            torque_frd_n_m: s.disturbance_torque_n_m,
            gust: s.gust_spec(),
        },
        estimator: true,
        sensor_noise: s.sensor_noise,
        seed: s.seed,
    }))
}

/// One sample of the record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltSample {
    pub time_s: f64,
    /// `[p q r]` (z-up body) [rad/s].
    pub rate_rad_s: [f64; 3],
    /// `[phi theta psi]` (document's frame) [rad].
    pub attitude_rad: [f64; 3],
    pub reference_rad: [f64; 2],
    pub rotor_speed_rad_s: [f64; 4],
    pub tilt_rad: [f64; 4],
    /// The active controller, 1-based as in Table 1.
    pub controller: usize,
}

/// The result of a flight.
#[derive(Clone, Debug)]
pub struct TiltFlight {
    pub samples: Vec<TiltSample>,
    /// Per axis (phi, theta): last time outside the 2 % band (5 % of a
    /// degree at least), `None` if still outside at the end.
    pub settling_time_s: [Option<f64>; 2],
    pub final_error_rad: [f64; 2],
    pub switches: u32,
    /// Returns to a set left less than 0.5 s before (A -> B -> A).
    pub chatter: u32,
}

/// `--weights`: the LQR weight set of the tilt quad's gain table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum TiltWeights {
    /// Document 001's `Q = 1e5 I`, `R = I`: its slow pole near -1 rad/s.
    Document,
    /// Bryson's rule on the airframe's ranges ([`BRYSON_SPANS`]): the one the vehicle flies.
    #[default]
    Bryson,
}

impl TiltWeights {
    pub fn name(self) -> &'static str {
        match self {
            TiltWeights::Document => "document",
            TiltWeights::Bryson => "bryson",
        }
    }

    pub fn weights(self, af: &TiltAirframe) -> Result<Weights, String> {
        match self {
            TiltWeights::Document => Ok(DOCUMENT_WEIGHTS),
            TiltWeights::Bryson => bryson_weights(af, BRYSON_SPANS).map_err(|e| format!("Bryson weights: {e}")),
        }
    }

    /// The design output shipped for the airframe of model.md.
    pub fn shipped(self) -> &'static str {
        match self {
            TiltWeights::Document => SHIPPED_GAIN_TABLE,
            TiltWeights::Bryson => SHIPPED_GAIN_TABLE_BRYSON,
        }
    }
}

/// The gain table of Table 1, five states, as the vehicle holds it.
pub fn gain_table(af: &TiltAirframe, weights: TiltWeights) -> Result<Vec<GainSet>, String> {
    let w = weights.weights(af)?;
    let trims = table_1(af, RHO1).map_err(|e| format!("trim: {e}"))?;
    trims
        .iter()
        .map(|t| {
            let pt = DesignPoint::from(t);
            let g = design5(af, pt, &w).map_err(|e| format!("LQR: {e}"))?;
            Ok(GainSet {
                phi0_rad: t.phi0_rad as f32,
                theta0_rad: t.theta0_rad as f32,
                rotor_speed0_rad_s: t.rotor_speed_rad_s.map(|w| w as f32),
                tilt0_rad: t.tilt_rad.map(|a| a as f32),
                k: core::array::from_fn(|i| core::array::from_fn(|c| g.k[(i, c)] as f32)),
            })
        })
        .collect()
}

/// The gain table a flight of `af` uses: the shipped one when `af` is the
/// airframe it was designed for, else a fresh design.
pub fn gain_table_for(af: &TiltAirframe, weights: TiltWeights) -> Result<Vec<GainSet>, String> {
    if *af == TiltAirframe::quad_tilt() {
        gain_table_from_json(weights.shipped()).map_err(|e| format!("the shipped gain table: {e}"))
    } else {
        gain_table(af, weights)
    }
}

/// The design output for the airframe of model.md with the document's
/// weights (checked against a fresh design by a test), so that a flight
/// starts without running the trim.
pub const SHIPPED_GAIN_TABLE: &str = include_str!("../assets/quad-tilt-gains.json");
/// The same with the Bryson weights: the table `fc-sitl run --airframe
/// quad-tilt` loads by default.
pub const SHIPPED_GAIN_TABLE_BRYSON: &str = include_str!("../assets/quad-tilt-gains-bryson.json");

/// A gain table from the JSON `fc-sitl design --airframe quad-tilt
/// --controller scheduled-lqr --yaw --json` prints: the equilibria and
/// their five-state gains, checked (every number finite, the shapes right).
pub fn gain_table_from_json(text: &str) -> Result<Vec<GainSet>, String> {
    use serde_json::Value;
    let v: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let state = v.get("state").and_then(Value::as_array).ok_or("no \"state\": not a design of quad-tilt")?;
    if state.iter().map(|s| s.as_str().unwrap_or("")).ne(["p", "q", "r", "phi", "theta"]) {
        return Err("the vehicle flies the five-state design [p q r phi theta] (design --yaw)".into());
    }
    let rows = v.get("equilibria").and_then(Value::as_array).ok_or("no \"equilibria\"")?;
    let num = |x: &Value, what: &str| -> Result<f32, String> {
        match x.as_f64() {
            Some(f) if f.is_finite() => Ok(f as f32),
            _ => Err(format!("{what}: expected a finite number, found {x}")),
        }
    };
    let four = |x: Option<&Value>, what: &str| -> Result<[f32; 4], String> {
        let a = x.and_then(Value::as_array).filter(|a| a.len() == 4).ok_or(format!("{what}: expected 4 numbers"))?;
        let mut out = [0.0; 4];
        for (o, x) in out.iter_mut().zip(a) {
            *o = num(x, what)?;
        }
        Ok(out)
    };
    let mut table = Vec::with_capacity(rows.len());
    for (j, r) in rows.iter().enumerate() {
        let at = |field: &str| format!("equilibria[{j}].{field}");
        let deg = |field: &str| -> Result<f32, String> {
            num(r.get(field).unwrap_or(&Value::Null), &at(field)).map(f32::to_radians)
        };
        let k_rows = r.pointer("/lqr/k").and_then(Value::as_array).filter(|k| k.len() == 4);
        let k_rows = k_rows.ok_or(format!("{}: expected 4 rows of 5 gains", at("lqr.k")))?;
        let mut k = [[0.0; 5]; 4];
        for (i, row) in k_rows.iter().enumerate() {
            let row = row.as_array().filter(|x| x.len() == 5).ok_or(format!("{}: expected 5 gains", at("lqr.k")))?;
            for (c, x) in row.iter().enumerate() {
                k[i][c] = num(x, &at("lqr.k"))?;
            }
        }
        table.push(GainSet {
            phi0_rad: deg("phi0_deg")?,
            theta0_rad: deg("theta0_deg")?,
            rotor_speed0_rad_s: four(r.get("rotor_speed_rad_s"), &at("rotor_speed_rad_s"))?,
            tilt0_rad: four(r.get("tilt_deg"), &at("tilt_deg"))?.map(f32::to_radians),
            k,
        });
    }
    Ok(table)
}

/// The document's rates and angles from FRD ones: `phi` is roll, `theta`
/// and `psi` are minus pitch and yaw; `p`, `q`, `r` likewise.
pub fn doc_from_frd(rate_frd_rad_s: [f64; 3], e: Euler<f64>) -> ([f64; 3], [f64; 3]) {
    let w = rate_frd_rad_s;
    ([w[0], -w[1], -w[2]], [e.roll_rad, -e.pitch_rad, -e.yaw_rad])
}

/// The controller's state `[p q r phi theta]` (document's frame).
pub fn controller_state(rate_frd_rad_s: [f64; 3], e: Euler<f64>) -> [f32; 5] {
    let euler = Euler { roll_rad: e.roll_rad as f32, pitch_rad: e.pitch_rad as f32, yaw_rad: e.yaw_rad as f32 };
    state_from_frd(rate_frd_rad_s.map(|w| w as f32), euler)
}

/// Which model of the tilt quad a flight is flown on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TiltModel {
    /// The full model with yaw free and servo lag.
    Full,
    /// Document 001's simulation: the yaw rate held at zero, tilts as
    /// commanded, the plant's state fed back (no sensor, no estimator).
    Document,
}

/// Document 001's four-state LQRs (`x = [p q phi theta]`) at the
/// equilibria of `table`, in the vehicle's five-state layout with a zero
/// gain on `r`: the law as the document has it, blind to yaw rate.
pub fn four_state_table(af: &TiltAirframe, table: &[GainSet], weights: TiltWeights) -> Result<Vec<GainSet>, String> {
    let w = weights.weights(af)?;
    table
        .iter()
        .map(|g| {
            let pt = DesignPoint {
                theta0_rad: g.theta0_rad as f64,
                phi0_rad: g.phi0_rad as f64,
                rotor_speed_rad_s: g.rotor_speed0_rad_s.map(f64::from),
                tilt_rad: g.tilt0_rad.map(f64::from),
            };
            let d = design4(af, pt, &w).map_err(|e| format!("four-state LQR: {e}"))?;
            let col = [0, 1, usize::MAX, 2, 3];
            let k = core::array::from_fn(|i| {
                core::array::from_fn(|c| if col[c] == usize::MAX { 0.0 } else { d.k[(i, col[c])] as f32 })
            });
            Ok(GainSet { k, ..*g })
        })
        .collect()
}

/// A flight on the full model ([`TiltModel::Full`]).
pub fn fly(
    af: TiltAirframe,
    table: &[GainSet],
    scenario: &TiltScenario,
    switching: Switching,
) -> Result<TiltFlight, String> {
    fly_on(af, table, scenario, switching, TiltModel::Full)
}

/// A flight of `scenario` on `model`.
pub fn fly_on(
    af: TiltAirframe,
    table: &[GainSet],
    scenario: &TiltScenario,
    switching: Switching,
    model: TiltModel,
) -> Result<TiltFlight, String> {
    let (af, scenario) = match model {
        TiltModel::Full => (af, *scenario),
        TiltModel::Document => (
            TiltAirframe { servo_time_constant_s: 0.0, ..af },
            TiltScenario { estimator: false, sensor_noise: false, ..*scenario },
        ),
    };
    let scenario = &scenario;
    let mut ctrl = ScheduledLqr::new(table, switching, af.rotor_speed_max_rad_s as f32)
        .map_err(|e| format!("gain table: {e:?}"))?;
    let (phi0, theta0) = (scenario.initial_deg.0.to_radians(), scenario.initial_deg.1.to_radians());
    let reference = [scenario.reference_deg.0.to_radians(), scenario.reference_deg.1.to_radians()];
    let x_ref_at = |t: f64| {
        let on = t >= scenario.step_at_s - 1e-9;
        [0.0, 0.0, 0.0, if on { reference[0] as f32 } else { 0.0 }, if on { reference[1] as f32 } else { 0.0 }]
    };
    // Start at rest with the actuators where the first chosen set puts them.
    let mut state = TiltState::hovering([0.0; 4]);
    let yaw0 = scenario.initial_yaw_deg.to_radians();
    state.attitude = Quat::from_euler(Euler { roll_rad: phi0, pitch_rad: -theta0, yaw_rad: -yaw0 });
    let first = ctrl.step(&[0.0, 0.0, 0.0, phi0 as f32, theta0 as f32], &x_ref_at(0.0));
    state.rotor_speed_rad_s = first.rotor_speed_rad_s.map(|w| w as f64);
    state.tilt_rad = first.tilt_rad.map(|a| a as f64);
    let mut plant = TiltPlant::new(af, state);
    if model == TiltModel::Document {
        plant = plant.with_yaw_rate_held();
    }
    let mut disturbance = Disturbance::new(scenario.disturbance, Rng::stream(scenario.seed, 2));
    let mut imu =
        Mpu6050::new(ImuSpec { noisy: scenario.sensor_noise, ..ImuSpec::default() }, Rng::stream(scenario.seed, 1));
    let ps = ParamSet::default();
    let mut estimator = Mahony::new(ps.f32(param::EST_KP), ps.f32(param::EST_KP_GND), ps.f32(param::EST_KI));
    // In flight from the start, as `fc-sitl fly` starts the "+" quad: aligned to the truth.
    let bias = imu.gyro_bias_rad_s().map(|b| b as f32);
    estimator.align_to(Euler { roll_rad: phi0 as f32, pitch_rad: -theta0 as f32, yaw_rad: -yaw0 as f32 }, bias);
    let mut samples = Vec::with_capacity(scenario.samples);
    let mut history: Vec<(f64, usize)> = Vec::new();
    let mut chatter = 0;
    let dt = af.sample_time_s;
    for k in 0..scenario.samples {
        let t = k as f64 * dt;
        let truth = plant.state();
        let (rate, att) = if scenario.estimator {
            imu.update(t, truth.rate_frd_rad_s, plant.specific_force_frd_m_s2());
            let r = imu.read();
            let e = estimator.update(
                r.gyro_frd_rad_s.map(|v| v as f32),
                r.accel_frd_m_s2.map(|v| v as f32),
                dt as f32,
                true,
            );
            let eu = e.euler;
            let euler =
                Euler { roll_rad: eu.roll_rad as f64, pitch_rad: eu.pitch_rad as f64, yaw_rad: eu.yaw_rad as f64 };
            doc_from_frd(e.rate_frd_rad_s.map(|v| v as f64), euler)
        } else {
            doc_from_frd(truth.rate_frd_rad_s, truth.euler_frd())
        };
        let x = [rate[0] as f32, rate[1] as f32, rate[2] as f32, att[0] as f32, att[1] as f32];
        let x_ref = x_ref_at(t);
        let out = ctrl.step(&x, &x_ref);
        if history.last().is_none_or(|&(_, j)| j != out.active) {
            if history.len() >= 2 {
                let (t_prev, j_prev) = history[history.len() - 2];
                if j_prev == out.active && t - t_prev < 0.5 {
                    chatter += 1;
                }
            }
            history.push((t, out.active));
        }
        plant.command(out.rotor_speed_rad_s.map(|w| w as f64), out.tilt_rad.map(|a| a as f64));
        samples.push(TiltSample {
            time_s: t,
            rate_rad_s: rate,
            attitude_rad: att,
            reference_rad: [x_ref[3] as f64, x_ref[4] as f64],
            rotor_speed_rad_s: plant.state().rotor_speed_rad_s,
            tilt_rad: plant.state().tilt_rad,
            controller: out.active + 1,
        });
        disturbance.advance(dt);
        plant.set_disturbance(disturbance.force_ned_n(), disturbance.torque_frd_n_m());
        plant.run_sample();
        if !plant.state().rate_frd_rad_s.iter().all(|w| w.is_finite() && w.abs() < 1e3) {
            return Err(format!("{}: the vehicle tumbled at {t:.2} s", scenario.name));
        }
    }
    let settle = |axis: usize| {
        let start = if axis == 0 { phi0 } else { theta0 };
        let band = (0.02 * (reference[axis] - start).abs()).max(0.05f64.to_radians());
        let last_out = samples.iter().rposition(|s| (s.attitude_rad[axis] - s.reference_rad[axis]).abs() > band);
        match last_out {
            None => Some(0.0),
            Some(i) if i + 1 < samples.len() => Some(samples[i + 1].time_s),
            Some(_) => None,
        }
    };
    let last = samples.last().expect("at least one sample");
    Ok(TiltFlight {
        settling_time_s: [settle(0), settle(1)],
        final_error_rad: [last.attitude_rad[0] - reference[0], last.attitude_rad[1] - reference[1]],
        switches: ctrl.switches(),
        chatter,
        samples,
    })
}

/// The record as CSV (angles in degrees, the document's frame).
pub fn to_csv(samples: &[TiltSample]) -> String {
    use common::csv::{Csv, Num};
    let mut t = Csv::new(&[
        "time_s",
        "p_rad_s",
        "q_rad_s",
        "r_rad_s",
        "phi_deg",
        "theta_deg",
        "psi_deg",
        "phi_ref_deg",
        "theta_ref_deg",
        "omega1_rad_s",
        "omega2_rad_s",
        "omega3_rad_s",
        "omega4_rad_s",
        "alpha1_deg",
        "alpha2_deg",
        "alpha3_deg",
        "alpha4_deg",
        "controller",
    ]);
    for x in samples {
        let d = f64::to_degrees;
        let mut cells = vec![Num(x.time_s, Some(2))];
        cells.extend(x.rate_rad_s.map(|v| Num(v, Some(6))));
        cells.extend(x.attitude_rad.map(|v| Num(d(v), Some(5))));
        cells.extend(x.reference_rad.map(|v| Num(d(v), Some(3))));
        cells.extend(x.rotor_speed_rad_s.map(|v| Num(v, Some(3))));
        cells.extend(x.tilt_rad.map(|v| Num(d(v), Some(4))));
        let mut cells: Vec<String> = cells.iter().map(ToString::to_string).collect();
        cells.push(x.controller.to_string());
        t.row(cells);
    }
    t.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_gain_table_is_the_design_of_the_airframe() {
        for w in [TiltWeights::Document, TiltWeights::Bryson] {
            let shipped = gain_table_from_json(w.shipped()).unwrap();
            let designed = gain_table(&TiltAirframe::quad_tilt(), w).unwrap();
            assert_eq!(shipped.len(), 9);
            let close = |a: f32, b: f32| (a - b).abs() <= 1e-5 * (1.0 + b.abs());
            for (s, d) in shipped.iter().zip(&designed) {
                assert!(close(s.phi0_rad, d.phi0_rad) && close(s.theta0_rad, d.theta0_rad));
                for i in 0..4 {
                    assert!(
                        close(s.rotor_speed0_rad_s[i], d.rotor_speed0_rad_s[i])
                            && close(s.tilt0_rad[i], d.tilt0_rad[i])
                    );
                    assert!((0..5).all(|c| close(s.k[i][c], d.k[i][c])), "{:?} vs {:?}", s.k, d.k);
                }
            }
        }
    }

    #[test]
    fn a_gain_table_file_is_checked_before_it_is_used() {
        let good: serde_json::Value = serde_json::from_str(SHIPPED_GAIN_TABLE).unwrap();
        let with = |f: &dyn Fn(&mut serde_json::Value)| {
            let mut v = good.clone();
            f(&mut v);
            gain_table_from_json(&v.to_string()).unwrap_err()
        };
        assert!(gain_table_from_json("{").unwrap_err().contains("not JSON"));
        assert!(with(&|v| v["state"] = serde_json::json!(["p", "q", "phi", "theta"])).contains("five-state"));
        assert!(
            with(&|v| v["equilibria"][2]["lqr"]["k"][1] = serde_json::json!([1, 2])).contains("equilibria[2].lqr.k")
        );
        let e = with(&|v| v["equilibria"][0]["rotor_speed_rad_s"][3] = serde_json::json!("fast"));
        assert!(e.contains("equilibria[0].rotor_speed_rad_s") && e.contains("finite number"), "{e}");
    }

    #[test]
    fn both_document_scenarios_settle_within_5_s_without_chatter_with_yaw_free() {
        let af = TiltAirframe::quad_tilt();
        // The shipped design, the table the vehicle flies (checked against a fresh design above).
        let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
        for sc in &SCENARIOS {
            let f = fly(af, &table, sc, Switching::HYSTERESIS).unwrap();
            for axis in 0..2 {
                let t = f.settling_time_s[axis];
                assert!(t.is_some_and(|t| t <= 5.0), "{}: axis {axis} settles at {t:?}", sc.name);
                assert!(f.final_error_rad[axis].abs() < 0.1f64.to_radians(), "{}: {:?}", sc.name, f.final_error_rad);
            }
            assert_eq!(f.chatter, 0, "{}", sc.name);
            assert!(f.switches <= 3, "{}: {} switches", sc.name, f.switches);
            // Yaw is free, but its rate is held: it does not spin up.
            let r_end = f.samples.last().unwrap().rate_rad_s[2];
            assert!(r_end.abs() < 1e-3, "{}: r = {r_end}", sc.name);
            // The index history ends at the set nearest the reference.
            let end = f.samples.last().unwrap().controller;
            let want = if sc.name == "doc001-1" { 7 } else { 9 };
            assert_eq!(end, want, "{}: ends on set {end}", sc.name);
        }
        // Why the hysteresis: eq 30 as printed flips between sets 2, 5 and 6
        // every sample in the second scenario.
        let printed = fly(af, &table, &SCENARIOS[1], Switching::DOCUMENT).unwrap();
        assert!(printed.chatter >= 5, "{} returns", printed.chatter);
    }
}

#[cfg(test)]
mod document_plant {
    use super::*;

    /// Model.md, document 001 item 5: the document's four-state law ignores
    /// `r`, and its scenarios reproduce only with the yaw rate held.
    #[test]
    fn the_four_state_law_flies_the_document_scenarios_only_with_the_yaw_rate_held() {
        let af = TiltAirframe::quad_tilt();
        let four =
            four_state_table(&af, &gain_table_for(&af, TiltWeights::Document).unwrap(), TiltWeights::Document).unwrap();
        assert!(four.iter().all(|g| g.k.iter().all(|row| row[2] == 0.0)), "the law is blind to r");
        for sc in &SCENARIOS {
            let held = fly_on(af, &four, sc, Switching::HYSTERESIS, TiltModel::Document).unwrap();
            for axis in 0..2 {
                let t = held.settling_time_s[axis];
                assert!(t.is_some_and(|t| t < 7.0), "{}: axis {axis} settles at {t:?}", sc.name);
                // Set 9's inputs balance (45, 45) deg, not (60, 30): without
                // integral action a few tenths of a degree remain.
                assert!(
                    held.final_error_rad[axis].abs() < 0.5f64.to_radians(),
                    "{}: {:?}",
                    sc.name,
                    held.final_error_rad
                );
            }
            assert!(held.samples.iter().all(|s| s.rate_rad_s[2] == 0.0), "{}: the yaw rate is held", sc.name);
            // The same law on the full model, yaw free: the heading turns
            // away by tens of degrees, the yaw rate keeps going and neither
            // angle reaches its reference.
            let free = fly_on(af, &four, sc, Switching::HYSTERESIS, TiltModel::Full).unwrap();
            let last = free.samples.last().unwrap();
            assert!(last.rate_rad_s[2].abs() > 1.0, "{}: r = {} rad/s", sc.name, last.rate_rad_s[2]);
            assert!(last.attitude_rad[2].abs() > 90f64.to_radians(), "{}: psi = {}", sc.name, last.attitude_rad[2]);
            assert_eq!(free.settling_time_s, [None, None], "{}", sc.name);
        }
    }

    /// Issue 15 item 9: the Bryson weights move the slow pole the
    /// document's weights leave near -1 rad/s.
    #[test]
    fn with_the_bryson_weights_the_steps_settle_fast_on_the_vehicles_model() {
        let af = TiltAirframe::quad_tilt();
        let bryson = gain_table_for(&af, TiltWeights::Bryson).unwrap();
        let document = gain_table_for(&af, TiltWeights::Document).unwrap();
        let roll = from_built_in("step-roll").unwrap().unwrap();
        let settle = |table: &[GainSet], sc: &TiltScenario| {
            let f = fly(af, table, sc, Switching::HYSTERESIS).unwrap();
            assert_eq!(f.chatter, 0, "{}", sc.name);
            f.settling_time_s.map(|t| t.unwrap_or(f64::INFINITY)).into_iter().fold(0.0, f64::max)
        };
        // The roll step through the MPU-6050 and the estimator, with noise.
        let (b, d) = (settle(&bryson, &roll), settle(&document, &roll));
        assert!(b < 1.5 && d > 9.0, "step-roll settles in {b} s (document weights: {d} s)");
        for sc in &SCENARIOS {
            let (b, d) = (settle(&bryson, sc), settle(&document, sc));
            assert!(b < 2.0 && d > 3.0, "{}: settles in {b} s (document weights: {d} s)", sc.name);
        }
    }
}
