//! `fc-sitl fly`: an offline lockstep flight of a scenario, with per-axis
//! metrics and the flight record.

use super::scenario::Scenario;
use crate::board::{Board, Sim};
use common::airframe::{Airframe, AirframeKind};
use common::frame::Euler;
use common::metrics::{AxisMetrics, estimation_error};
use common::param::{self, ParamSet, controller};
use common::plant::{DisturbanceSpec, ImuSpec, PlantConfig};
use common::record::RecordSample;
use fc::control::AttitudeSetpoint;
use fc::vehicle::VehicleConfig;
use serde_json::json;

const DEG: f64 = core::f64::consts::PI / 180.0;

/// The controllers by name.
pub fn controller_index(name: &str) -> Result<i32, String> {
    controller::index(name)
        .ok_or_else(|| format!("unknown controller '{name}' (known: {})", controller::NAMES.join(", ")))
}

/// Options of `fc-sitl fly`.
#[derive(Clone, Debug, clap::Args)]
pub struct FlyArgs {
    #[arg(long, default_value = "quad-plus")]
    pub airframe: String,
    /// quad-plus: pole-placement (default), lqr, tvlqr, pid or robust-lqr; quad-tilt: scheduled-lqr.
    #[arg(long)]
    pub controller: Option<String>,
    /// step-roll, step-pitch, step-yaw, initial-attitude, disturbance, gusts, recovery-45,
    /// yawing-roll-step, or a TOML file.
    #[arg(long, default_value = "step-roll")]
    pub scenario: String,
    /// Turn on integral action of the state-feedback laws.
    #[arg(long)]
    pub integral: bool,
    /// Extra parameters, NAME=VALUE (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// Write the flight record as CSV.
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// quad-tilt: how the scheduled LQR switches: hysteresis, or document (eq 30 as printed).
    #[arg(long, default_value = "hysteresis")]
    pub switching: String,
    /// The sensor-noise and gust draw (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// tvlqr: where its Riccati recursion starts: dare (the steady-state
    /// solution) or forward (the thesis's, from P0 = 0.1 I at the first sample).
    #[arg(long, value_enum, default_value_t = TvlqrInit::Dare)]
    pub tvlqr_init: TvlqrInit,
    /// full: motor lag, rotor limits, the MPU-6050 and the estimator; ideal
    /// (quad-plus): the thesis's own simulation (the true state fed back,
    /// torques as commanded, RK4 at 1 ms: `sim::ideal`); document
    /// (quad-tilt): document 001's, its four-state LQRs with the yaw rate
    /// held at zero, tilts as commanded, the true state fed back.
    #[arg(long, value_enum, default_value_t = PlantKind::Full)]
    pub plant: PlantKind,
    /// The plant's airframe (a TOML file or a built-in name), when it is not
    /// the one the controller is designed on (`--airframe`): model error.
    #[arg(long)]
    pub plant_airframe: Option<String>,
    /// The IMU's readings reach the vehicle this late [s] (0 to one sample).
    #[arg(long, default_value_t = 0.0)]
    pub imu_delay: f64,
    /// quad-tilt: the LQR weight set, bryson or document (default: bryson,
    /// and document with --plant document).
    #[arg(long, value_enum)]
    pub weights: Option<super::fly_tilt::TiltWeights>,
}

/// `--plant`: which plant the flight is flown on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantKind {
    Full,
    Ideal,
    Document,
}

/// `--tvlqr-init`: the vehicle's TVLQR_INIT.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TvlqrInit {
    Dare,
    Forward,
}

/// Result of one flight.
#[derive(Clone, Debug)]
pub struct Flight {
    pub samples: Vec<RecordSample>,
    pub metrics: [AxisMetrics; 3],
    /// RMS and largest estimation error per axis (true - estimated) [rad].
    pub estimation_error: [(f64, f64); 3],
}

/// Parameters with `NAME=VALUE` overrides, each checked like a PARAM_SET.
pub fn params_with(overrides: &[String], base: ParamSet) -> Result<ParamSet, String> {
    let mut ps = base;
    for o in overrides {
        let (name, value) = o.split_once('=').ok_or_else(|| format!("--param '{o}' must be NAME=VALUE"))?;
        let id = param::find(name.trim()).ok_or_else(|| format!("unknown parameter '{name}'"))?;
        let v: f32 = value.trim().parse().map_err(|_| format!("--param {name}: '{value}' is not a number"))?;
        ps.set(id, v).map_err(|e| format!("--param {name}: {e}"))?;
    }
    Ok(ps)
}

/// Fly a scenario with a parameter set.
pub fn fly(af: Airframe, scenario: &Scenario, params: ParamSet) -> Result<Flight, String> {
    fly_on(af, af, scenario, params)
}

/// [`fly`] with the vehicle designed for `af` on a plant of airframe `truth`.
pub fn fly_on(af: Airframe, truth: Airframe, scenario: &Scenario, params: ParamSet) -> Result<Flight, String> {
    fly_model_error(af, truth, scenario, params, 0.0)
}

/// [`fly_on`] with the IMU's readings `imu_delay_s` late (at most one sample).
pub fn fly_model_error(
    af: Airframe,
    truth: Airframe,
    scenario: &Scenario,
    params: ParamSet,
    imu_delay_s: f64,
) -> Result<Flight, String> {
    scenario.validate()?;
    let init = scenario.initial_attitude_deg.map(|d| d * DEG);
    let plant_cfg = PlantConfig {
        attitude: Euler { roll_rad: init[0], pitch_rad: init[1], yaw_rad: init[2] },
        disturbance: DisturbanceSpec {
            torque_frd_n_m: scenario.disturbance_torque_n_m,
            gust: scenario.gust_spec(),
            ..DisturbanceSpec::default()
        },
        imu: ImuSpec { noisy: scenario.sensor_noise, ..ImuSpec::default() },
        seed: scenario.seed,
        ..PlantConfig::hovering(scenario.altitude_m)
    };
    let hover = params.f32(param::THR_HOVER);
    let mut sim =
        Sim::with_plant(&af, truth, plant_cfg, params, VehicleConfig::default())?.with_imu_delay(imu_delay_s)?;
    let bias = sim.plant.imu().gyro_bias_rad_s().map(|b| b as f32);
    let init32 = Euler { roll_rad: init[0] as f32, pitch_rad: init[1] as f32, yaw_rad: init[2] as f32 };
    sim.vehicle.core_mut().start_in_flight(0, init32, bias, hover);
    let dt = af.sample_time_s;
    let mut samples = Vec::with_capacity(scenario.samples);
    for k in 0..scenario.samples {
        let t = k as f64 * dt;
        let euler = scenario.reference_rad(t).map(|v| v as f32);
        let rate = scenario.reference_rate_rad_s(t).map(|v| v as f32);
        let sp = AttitudeSetpoint { euler_rad: euler, rate_frd_rad_s: rate, thrust: hover };
        let now = sim.time_us();
        sim.vehicle.core_mut().set_setpoint(now, sp);
        sim.step();
        samples.push(sim.record_sample());
    }
    let metrics = scenario.metrics(&samples);
    let estimation_error =
        core::array::from_fn(|axis| estimation_error(&samples, axis).unwrap_or((f64::NAN, f64::NAN)));
    Ok(Flight { samples, metrics, estimation_error })
}

fn metrics_json(m: &AxisMetrics, est: (f64, f64)) -> serde_json::Value {
    json!({
        "estimation_error_rms_rad": est.0,
        "estimation_error_max_rad": est.1,
        "rise_time_s": m.rise_time_s,
        "overshoot_pct": m.overshoot_pct,
        "settling_time_s": m.settling_time_s,
        "steady_state_error_rad": m.steady_state_error_rad,
        "rms_error_rad": m.rms_error_rad,
        "max_abs_error_rad": m.max_abs_error_rad,
        "peak_effort": m.peak_effort,
    })
}

/// Write a file whole ([`common::files::write_atomic`]), the error naming it.
pub(crate) fn write_atomic(path: &std::path::Path, bytes: impl AsRef<[u8]>) -> Result<(), String> {
    common::files::write_atomic(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// `fly --airframe quad-tilt --scenario mpc-*`: the MPC's flights.
fn run_mpc(args: &FlyArgs) -> Result<Option<String>, String> {
    use super::mpc::{MpcScenario, fly as fly_mpc};
    let (scenario, seconds, settle_s) = match args.scenario.as_str() {
        "mpc-hover-wind" => (MpcScenario::HOVER, 10.0, 5.0),
        "mpc-figure-eight" => (MpcScenario::EIGHT, 24.0, 6.0),
        _ => return Ok(None),
    };
    let af = common::plant::tiltrotor::TiltAirframe::quad_tilt();
    let f = fly_mpc(af, scenario, seconds, settle_s)?;
    if let Some(path) = &args.out {
        let mut csv = String::from(
            "time_s,north_m,east_m,down_m,north_ref_m,east_ref_m,down_ref_m,tilt_north_rad,tilt_east_rad,collective_rad_s,roll_deg,pitch_deg,yaw_deg\n",
        );
        for x in &f.samples {
            csv += &format!(
                "{:.2},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.3},{:.4},{:.4},{:.4}\n",
                x.time_s,
                x.position_ned_m[0],
                x.position_ned_m[1],
                x.position_ned_m[2],
                x.reference_ned_m[0],
                x.reference_ned_m[1],
                x.reference_ned_m[2],
                x.mpc_input[0],
                x.mpc_input[1],
                x.mpc_input[2],
                x.attitude_frd_rad[0].to_degrees(),
                x.attitude_frd_rad[1].to_degrees(),
                x.attitude_frd_rad[2].to_degrees()
            );
        }
        write_atomic(path, &csv)?;
    }
    let mut times: Vec<f64> = f.stats.iter().map(|s| s.time.as_secs_f64() * 1e3).collect();
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    let p99 = times[((times.len() as f64 * 0.99) as usize).min(times.len() - 1)];
    let max = *times.last().unwrap_or(&0.0);
    let iters = f.stats.iter().map(|s| s.iterations as f64).sum::<f64>() / f.stats.len().max(1) as f64;
    if args.json {
        let v = json!({
            "airframe": "quad-tilt",
            "controller": "mpc + scheduled-lqr (hover set)",
            "scenario": args.scenario,
            "seconds": seconds,
            "error_window_from_s": settle_s,
            "rms_error_m": f.rms_error_m,
            "max_error_m": f.max_error_m,
            "disturbance_estimate_n": f.disturbance_estimate_n,
            "solves": f.stats.len(),
            "solve_time_ms": {"mean": mean, "p99": p99, "max": max},
            "iterations_mean": iters,
        });
        return Ok(Some(serde_json::to_string_pretty(&v).expect("json") + "\n"));
    }
    Ok(Some(format!(
        "scenario {} on quad-tilt, MPC (horizon {} x {} s, warm-started) over the scheduled LQR's hover set\n\
         horizontal tracking error from {settle_s} s: RMS {:.4} m, max {:.4} m\n\
         {} QP solves: {mean:.3} ms mean, {p99:.3} ms p99, {max:.3} ms max, {iters:.1} iterations mean\n",
        args.scenario,
        super::mpc::HORIZON,
        super::mpc::MPC_TS,
        f.rms_error_m,
        f.max_error_m,
        f.stats.len()
    )))
}

/// `fly --airframe quad-tilt`: document 001's scenarios, and the built-in
/// ones it applies to.
fn run_tilt(args: &FlyArgs) -> Result<String, String> {
    use super::fly_tilt::{
        SCENARIOS, TiltModel, TiltWeights, fly_on, four_state_table, from_built_in, gain_table_for, to_csv,
    };
    use super::scenario::BUILT_IN;
    use fc::control::scheduled::Switching;
    let model = match args.plant {
        PlantKind::Full => TiltModel::Full,
        PlantKind::Document => TiltModel::Document,
        PlantKind::Ideal => {
            return Err(
                "--plant ideal is the thesis's simulation of the \"+\" quad; quad-tilt has --plant document".into()
            );
        }
    };
    if let Some(text) = run_mpc(args)? {
        return Ok(text);
    }
    let mut names: Vec<&str> = SCENARIOS.iter().map(|s| s.name).collect();
    names.extend(BUILT_IN.iter().filter(|n| from_built_in(n).ok().flatten().is_some()));
    names.extend(["mpc-hover-wind", "mpc-figure-eight"]);
    let unknown = || format!("quad-tilt flies the scenarios {}", names.join(", "));
    let mut scenario = match SCENARIOS.iter().find(|s| s.name == args.scenario) {
        Some(s) => *s,
        None => {
            let name = BUILT_IN.iter().find(|n| **n == args.scenario).ok_or_else(unknown)?;
            from_built_in(name)?
                .ok_or("quad-tilt holds yaw rate, not heading: it has no step-yaw or yawing-roll-step")?
        }
    };
    scenario.seed = args.seed.unwrap_or(scenario.seed);
    let scenario = &scenario;
    let switching = match args.switching.as_str() {
        "hysteresis" => Switching::HYSTERESIS,
        "document" => Switching::DOCUMENT,
        other => return Err(format!("--switching '{other}': hysteresis or document")),
    };
    if args.controller.as_deref().is_some_and(|c| c != "scheduled-lqr") {
        return Err("quad-tilt has the controller scheduled-lqr".into());
    }
    let af = common::plant::tiltrotor::TiltAirframe::quad_tilt();
    let weights =
        args.weights.unwrap_or(if model == TiltModel::Document { TiltWeights::Document } else { TiltWeights::Bryson });
    let mut table = gain_table_for(&af, weights)?;
    if model == TiltModel::Document {
        table = four_state_table(&af, &table, weights)?;
    }
    let f = fly_on(af, &table, scenario, switching, model)?;
    let (plant, law) = match model {
        TiltModel::Full => ("full (yaw free)", "five-state"),
        TiltModel::Document => ("document (yaw rate held at 0)", "four-state"),
    };
    if let Some(path) = &args.out {
        write_atomic(path, to_csv(&f.samples))?;
    }
    let history: Vec<serde_json::Value> = f
        .samples
        .iter()
        .enumerate()
        .filter(|(i, s)| *i == 0 || f.samples[i - 1].controller != s.controller)
        .map(|(_, s)| json!({"time_s": s.time_s, "controller": s.controller}))
        .collect();
    if args.json {
        let v = json!({
            "airframe": "quad-tilt",
            "controller": "scheduled-lqr",
            "plant": if model == TiltModel::Document { "document" } else { "full" },
            "weights": weights.name(),
            "law": law,
            "scenario": scenario.name,
            "switching": args.switching,
            "samples": f.samples.len(),
            "sample_time_s": af.sample_time_s,
            "initial_deg": [scenario.initial_deg.0, scenario.initial_deg.1],
            "reference_deg": [scenario.reference_deg.0, scenario.reference_deg.1],
            "settling_time_s": {"phi": f.settling_time_s[0], "theta": f.settling_time_s[1]},
            "final_error_deg": {"phi": f.final_error_rad[0].to_degrees(), "theta": f.final_error_rad[1].to_degrees()},
            "switches": f.switches,
            "chatter": f.chatter,
            "controller_history": history,
        });
        return Ok(serde_json::to_string_pretty(&v).expect("json") + "\n");
    }
    let opt = |v: Option<f64>| v.map(|t| format!("{t:.2} s")).unwrap_or("not settled".into());
    Ok(format!(
        "scenario {} on quad-tilt, {plant} plant, {law} scheduled LQR ({} weights, {} switching), {} samples at {} s\n\
         phi: settles {}, final error {:.3} deg; theta: settles {}, final error {:.3} deg\n\
         {} switches, {} chattering; controllers: {}\n",
        scenario.name,
        weights.name(),
        args.switching,
        f.samples.len(),
        af.sample_time_s,
        opt(f.settling_time_s[0]),
        f.final_error_rad[0].to_degrees(),
        opt(f.settling_time_s[1]),
        f.final_error_rad[1].to_degrees(),
        f.switches,
        f.chatter,
        history
            .iter()
            .map(|h| format!("{} at {:.2} s", h["controller"], h["time_s"].as_f64().unwrap_or(0.0)))
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

pub fn run(args: &FlyArgs) -> Result<String, String> {
    if args.airframe.parse() == Ok(AirframeKind::QuadTilt) {
        return run_tilt(args);
    }
    let af = Airframe::load(&args.airframe).map_err(|e| e.to_string())?;
    let mut scenario = Scenario::load(&args.scenario)?;
    scenario.seed = args.seed.unwrap_or(scenario.seed);
    let mut base = ParamSet::for_airframe(&af).map_err(|e| format!("the model of {}: {e}", args.airframe))?;
    let controller = args.controller.as_deref().unwrap_or("pole-placement");
    base.set(param::CTRL_TYPE, controller_index(controller)? as f32).map_err(|e| e.to_string())?;
    if args.integral {
        base.set(param::CTRL_INT_EN, 1.0).map_err(|e| e.to_string())?;
    }
    if args.tvlqr_init == TvlqrInit::Forward {
        if controller != "tvlqr" {
            return Err(format!("--tvlqr-init forward is the tvlqr's; the controller is {controller}"));
        }
        base.set(param::TVLQR_INIT, 1.0).map_err(|e| e.to_string())?;
    }
    let params = params_with(&args.params, base)?;
    let truth = match &args.plant_airframe {
        Some(name) => Airframe::load(name).map_err(|e| format!("--plant-airframe {name}: {e}"))?,
        None => af,
    };
    let flight = match args.plant {
        PlantKind::Full => fly_model_error(af, truth, &scenario, params, args.imu_delay)?,
        PlantKind::Ideal if truth == af && args.imu_delay == 0.0 => super::ideal::fly(&af, &scenario, &params)?,
        PlantKind::Ideal => {
            return Err("--plant ideal flies the design's own model: no --plant-airframe or --imu-delay".into());
        }
        PlantKind::Document => {
            return Err(
                "--plant document is document 001's simulation of quad-tilt; quad-plus has --plant ideal".into()
            );
        }
    };
    if args.weights.is_some() {
        return Err("--weights is quad-tilt's; quad-plus takes its weights from the parameters".into());
    }
    let plant = if args.plant == PlantKind::Ideal { "ideal" } else { "full" };
    if let Some(path) = &args.out {
        write_atomic(path, common::record::to_csv(&flight.samples))?;
    }
    let names = ["roll", "pitch", "yaw"];
    if args.json {
        let axes: serde_json::Map<String, serde_json::Value> = names
            .iter()
            .zip(flight.metrics.iter().zip(&flight.estimation_error))
            .map(|(n, (m, e))| (n.to_string(), metrics_json(m, *e)))
            .collect();
        let v = json!({
            "scenario": scenario.name,
            "plant": plant,
            "controller": controller,
            "tvlqr_init": (controller == "tvlqr").then_some(if args.tvlqr_init == TvlqrInit::Forward { "forward" } else { "dare" }),
            "integral": args.integral,
            "samples": flight.samples.len(),
            "sample_time_s": af.sample_time_s,
            "axes": axes,
        });
        return Ok(serde_json::to_string_pretty(&v).expect("json") + "\n");
    }
    let opt =
        |v: Option<f64>, k: f64, w: usize| v.map(|x| format!("{:>w$.3}", x * k)).unwrap_or(format!("{:>w$}", "-"));
    let mut s = format!(
        "scenario {}, controller {}{}, {plant} plant, {} samples at {} s\naxis    rise_s  overshoot_%  settling_s  ss_error_deg  rms_deg  max_deg  peak_effort  est_err_rms_deg\n",
        scenario.name,
        controller,
        if args.integral { " + integral" } else { "" },
        flight.samples.len(),
        af.sample_time_s
    );
    for (n, (m, e)) in names.iter().zip(flight.metrics.iter().zip(&flight.estimation_error)) {
        s += &format!(
            "{n:<6} {} {} {} {:>13.3} {:>8.3} {:>8.3} {:>12.3} {:>16.3}\n",
            opt(m.rise_time_s, 1.0, 7),
            opt(m.overshoot_pct, 1.0, 12),
            opt(m.settling_time_s, 1.0, 11),
            m.steady_state_error_rad / DEG,
            m.rms_error_rad / DEG,
            m.max_abs_error_rad / DEG,
            m.peak_effort,
            e.0 / DEG
        );
    }
    Ok(s)
}
