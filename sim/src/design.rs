//! `fc-sitl design`: print the gains of the thesis's controllers.

use common::airframe::{Airframe, AirframeKind};
use common::design::attitude::{
    AttitudeParams, Axis, AxisDesign, LqrWeights, TvLqr, lqr_design, pole_placement, robust_lqr_design, spectral_radius,
};
use common::design::margins::{Margins, margins};
use common::design::predict::{AxisPlant, Law, StepMetrics, step_metrics, step_response};
use common::design::sylvester::SecondOrder;
use common::design::{Complex, eig2};
use common::matrix::Mat;
use common::param::{self, ParamSet};
use serde_json::{Value, json};

/// The controller whose design is printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DesignKind {
    PolePlacement,
    Lqr,
    Tvlqr,
    /// Document 001's nine LQRs (airframe quad-tilt).
    ScheduledLqr,
    /// The robust LQR: designed with the motor lag (`--decay` adds a
    /// prescribed degree of stability).
    RobustLqr,
    /// The cascaded PID (angle P, rate PID) with the vehicle's gains.
    Pid,
}

/// Options of `fc-sitl design`.
#[derive(Clone, Debug, clap::Args)]
pub struct DesignArgs {
    /// Built-in airframe name or TOML file.
    #[arg(long, default_value = "quad-plus")]
    pub airframe: String,
    #[arg(long, value_enum)]
    pub controller: DesignKind,
    /// Natural frequency of the placed poles [rad/s] (pole placement).
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub omega_n: f64,
    /// Damping ratio of the placed poles (pole placement).
    #[arg(long, default_value_t = 0.8, allow_hyphen_values = true)]
    pub zeta: f64,
    /// LQR weight on angle error [1/rad^2] (default: Bryson, 1/3.14^2).
    #[arg(long)]
    pub q_angle: Option<f64>,
    /// LQR weight on rate error [1/(rad/s)^2] (default: Bryson, 1/13.96^2).
    #[arg(long)]
    pub q_rate: Option<f64>,
    /// LQR weight on the roll and pitch inputs (default: Bryson, 1/20^2).
    #[arg(long)]
    pub r: Option<f64>,
    /// LQR weight on the yaw input (default: the thesis's, equal to --r).
    #[arg(long)]
    pub r_yaw: Option<f64>,
    /// Robust LQR: every closed-loop pole decays at least this fast [rad/s]
    /// (default: the vehicle's LQR_DECAY).
    #[arg(long)]
    pub decay: Option<f64>,
    /// Body rates p,q,r [rad/s] at which to show one time-varying LQR step.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub rates: Option<Vec<f64>>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Scheduled LQR: the five-state design with yaw rate in the loop.
    #[arg(long)]
    pub yaw: bool,
    /// A model to retune on: a `.params` file of MDL_* values (as `fc-sitl
    /// identify --params-out` writes it). Adds, per axis, the gains that
    /// model gives beside the current ones, and the 10 deg step each pair
    /// of gains predicts on it.
    #[arg(long, value_name = "FILE")]
    pub model: Option<std::path::PathBuf>,
    /// Scheduled LQR: the weight set, bryson (the vehicle's) or document (Q = 1e5 I, R = I).
    #[arg(long, value_enum, default_value_t)]
    pub weights: super::fly_tilt::TiltWeights,
}

fn mat_json<const R: usize, const C: usize>(m: &Mat<f64, R, C>) -> Value {
    json!(m.to_rows().iter().map(|row| row.to_vec()).collect::<Vec<_>>())
}

fn poles_json(p: &[Complex<f64>; 2]) -> Value {
    json!(p.iter().map(|c| json!({"re": c.re, "im": c.im})).collect::<Vec<_>>())
}

fn fmt_pole(c: &Complex<f64>) -> String {
    if c.im == 0.0 {
        format!("{:.6}", c.re)
    } else {
        format!("{:.6} {} {:.6}i", c.re, if c.im < 0.0 { '-' } else { '+' }, c.im.abs())
    }
}

pub use fc::retune::PREDICTED_STEP_RAD;

/// The predicted 10 deg step of one axis under gains `k`, on the design
/// model with the airframe's motor lag (see [`common::design::predict`]).
pub fn predicted_step(af: &Airframe, axis: usize, k: [f64; 2]) -> Result<StepMetrics, String> {
    predicted_step_of(af, axis, Law::StateFeedback { k })
}

/// The 10 deg step `law` gives on one axis of `af` (motor lag included).
pub fn predicted_step_of(af: &Airframe, axis: usize, law: Law) -> Result<StepMetrics, String> {
    let y = step_response(axis_plant(af, axis), law, PREDICTED_STEP_RAD, (3.0 / af.sample_time_s) as usize)
        .map_err(|e| format!("predicted step: {e}"))?;
    Ok(step_metrics(&y, af.sample_time_s, PREDICTED_STEP_RAD))
}

/// One axis of `af` as the designs and their analyses see it.
fn axis_plant(af: &Airframe, axis: usize) -> AxisPlant {
    let ap = AttitudeParams::<f64>::from_airframe(af);
    AxisPlant {
        input_gain: ap.input_gain(Axis::ALL[axis]),
        sample_time_s: af.sample_time_s,
        motor_lag_s: af.motor_time_constant_s,
    }
}

/// The margins of one axis's loop under gains `k`, with the airframe's
/// motor lag and one sample of computation delay.
pub fn axis_margins(af: &Airframe, axis: usize, law: impl Into<Law>) -> Result<Margins, String> {
    margins(axis_plant(af, axis), law).map_err(|e| format!("margins: {e}"))
}

pub(crate) fn margins_json(m: &Margins, includes: &str) -> Value {
    json!({"gain_margin_db": m.gain_margin_db, "phase_crossover_rad_s": m.phase_crossover_rad_s,
        "gain_reduction_margin_db": m.gain_reduction_margin_db,
        "phase_margin_deg": m.phase_margin_deg, "gain_crossover_rad_s": m.gain_crossover_rad_s,
        "delay_margin_s": m.delay_margin_s, "includes": includes})
}

/// What the "+" quad's margins include.
const AXIS_LOOP: &str = "motor lag and one sample of computation delay";

/// One line of margins: gain (and, for a loop that needs a minimum gain,
/// the gain reduction), phase and delay.
pub(crate) fn margins_line(m: &Margins) -> String {
    let f = |v: Option<f64>, unit: &str, k: f64| v.map_or("none".into(), |v| format!("{:.1}{unit}", v * k));
    let reduction =
        m.gain_reduction_margin_db.map_or(String::new(), |v| format!(" (and {v:.1} dB, where the gain falls)"));
    format!(
        "gain {} at {}{reduction}, phase {} at {}, delay {}",
        f(m.gain_margin_db, " dB", 1.0),
        f(m.phase_crossover_rad_s, " rad/s", 1.0),
        f(m.phase_margin_deg, " deg", 1.0),
        f(m.gain_crossover_rad_s, " rad/s", 1.0),
        f(m.delay_margin_s, " ms", 1e3),
    )
}

fn margins_text(m: &Margins) -> String {
    format!("       margins (motor lag, one sample of delay): {}\n", margins_line(m))
}

pub(crate) fn prediction_json(m: &StepMetrics) -> Value {
    json!({"step_deg": 10.0, "rise_time_s": m.rise_time_s, "overshoot_pct": m.overshoot_pct, "settling_time_s": m.settling_time_s})
}

fn prediction_text(m: &StepMetrics) -> String {
    let s = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2} s"));
    format!(
        "       10 deg step predicted (design model, motor lag): rise {}, overshoot {:.1} %, settling {}\n",
        s(m.rise_time_s),
        m.overshoot_pct,
        s(m.settling_time_s)
    )
}

fn axis_json(d: &AxisDesign<f64>, (predicted, margins): &(StepMetrics, Margins)) -> Value {
    let mut v = json!({
        "predicted_step": prediction_json(predicted),
        "margins": margins_json(margins, AXIS_LOOP),
        "axis": d.axis.name(),
        "k_continuous": mat_json(&d.k_continuous),
        "k_discrete": mat_json(&d.k_discrete),
        "poles_continuous": poles_json(&d.poles_continuous),
        "poles_discrete": poles_json(&d.poles_discrete),
    });
    if let Some((pc, pd)) = &d.riccati {
        v["riccati_continuous"] = mat_json(pc);
        v["riccati_discrete"] = mat_json(pd);
    }
    v
}

fn axis_text(d: &AxisDesign<f64>, (predicted, margins): &(StepMetrics, Margins)) -> String {
    let mut s = format!(
        "{:<5}  K continuous = [{:.4} {:.4}]   poles s: {}, {}\n       K discrete   = [{:.4} {:.4}]   poles z: {}, {} (|z| = {:.4})\n",
        d.axis.name(),
        d.k_continuous[(0, 0)],
        d.k_continuous[(0, 1)],
        fmt_pole(&d.poles_continuous[0]),
        fmt_pole(&d.poles_continuous[1]),
        d.k_discrete[(0, 0)],
        d.k_discrete[(0, 1)],
        fmt_pole(&d.poles_discrete[0]),
        fmt_pole(&d.poles_discrete[1]),
        d.poles_discrete[0].abs(),
    );
    if let Some((pc, pd)) = &d.riccati {
        s += &format!(
            "       P continuous = [[{:.6e} {:.6e}] [{:.6e} {:.6e}]]\n       P discrete   = [[{:.6e} {:.6e}] [{:.6e} {:.6e}]]\n",
            pc[(0, 0)],
            pc[(0, 1)],
            pc[(1, 0)],
            pc[(1, 1)],
            pd[(0, 0)],
            pd[(0, 1)],
            pd[(1, 0)],
            pd[(1, 1)]
        );
    }
    s + &prediction_text(predicted) + &margins_text(margins)
}

/// Each axis's predicted step and margins.
fn predictions(af: &Airframe, axes: &[AxisDesign<f64>; 3]) -> Result<Vec<(StepMetrics, Margins)>, String> {
    (0..3)
        .map(|i| {
            let k = [axes[i].k_discrete[(0, 0)], axes[i].k_discrete[(0, 1)]];
            Ok((predicted_step(af, i, k)?, axis_margins(af, i, k)?))
        })
        .collect()
}

/// Run the subcommand; returns the text to print or an error message.
pub fn run(args: &DesignArgs) -> Result<String, String> {
    let tilt = args.airframe.parse() == Ok(AirframeKind::QuadTilt);
    match (tilt, args.controller) {
        (true, DesignKind::ScheduledLqr) => return super::design_tilt::run(args.json, args.yaw, args.weights),
        (true, _) => return Err("quad-tilt has the controller scheduled-lqr".into()),
        (false, DesignKind::ScheduledLqr) => {
            return Err("scheduled-lqr is the controller of --airframe quad-tilt".into());
        }
        (false, _) => {}
    }
    let af = Airframe::load(&args.airframe).map_err(|e| e.to_string())?;
    let params = AttitudeParams::<f64>::from_airframe(&af);
    let thesis = LqrWeights::<f64>::thesis();
    let w = LqrWeights {
        q_angle: args.q_angle.unwrap_or(thesis.q_angle),
        q_rate: args.q_rate.unwrap_or(thesis.q_rate),
        r: args.r.unwrap_or(thesis.r),
        r_yaw: args.r_yaw.or(args.r).unwrap_or(thesis.r_yaw),
    };
    let header = json!({
        "airframe": args.airframe,
        "sample_time_s": af.sample_time_s,
        "frame": "FRD body; u = [U_roll N, U_pitch N, U_yaw N m]; u = -K [angle_error rad, rate_error rad/s]",
    });
    let (mut out_json, mut text) = (header, String::new());
    text += &format!(
        "airframe {}  Ts = {} s  (FRD body; u = -K [angle error, rate error])\n",
        args.airframe, af.sample_time_s
    );
    match args.controller {
        DesignKind::PolePlacement => {
            let poles = SecondOrder { omega_n_rad_s: args.omega_n, zeta: args.zeta };
            let axes = pole_placement(&params, poles).map_err(|e| format!("pole placement: {e}"))?;
            out_json["controller"] = json!("pole-placement");
            out_json["omega_n_rad_s"] = json!(args.omega_n);
            out_json["zeta"] = json!(args.zeta);
            let predicted = predictions(&af, &axes)?;
            out_json["axes"] = json!(axes.iter().zip(&predicted).map(|(d, p)| axis_json(d, p)).collect::<Vec<_>>());
            text += &format!("pole placement by Sylvester, omega_n = {} rad/s, zeta = {}\n", args.omega_n, args.zeta);
            for (d, p) in axes.iter().zip(&predicted) {
                text += &axis_text(d, p);
            }
        }
        DesignKind::Lqr => {
            let axes = lqr_design(&params, w).map_err(|e| format!("LQR: {e}"))?;
            out_json["controller"] = json!("lqr");
            out_json["weights"] = json!({"q_angle": w.q_angle, "q_rate": w.q_rate, "r": w.r, "r_yaw": w.r_yaw});
            let predicted = predictions(&af, &axes)?;
            out_json["axes"] = json!(axes.iter().zip(&predicted).map(|(d, p)| axis_json(d, p)).collect::<Vec<_>>());
            text += &format!(
                "steady-state LQR, Q = diag({:.6}, {:.6}), R = {} (yaw {})\n",
                w.q_angle, w.q_rate, w.r, w.r_yaw
            );
            for (d, p) in axes.iter().zip(&predicted) {
                text += &axis_text(d, p);
            }
        }
        DesignKind::RobustLqr => {
            let decay = args.decay.unwrap_or(ParamSet::default().f32(param::LQR_DECAY) as f64);
            let axes = robust_lqr_design(&params, w, decay).map_err(|e| format!("robust LQR: {e}"))?;
            out_json["controller"] = json!("robust-lqr");
            out_json["weights"] = json!({"q_angle": w.q_angle, "q_rate": w.q_rate, "r": w.r, "r_yaw": w.r_yaw});
            out_json["decay_rate_rad_s"] = json!(decay);
            out_json["motor_time_constant_s"] = json!(af.motor_time_constant_s);
            out_json["state"] = json!(["angle_error", "rate_error", "applied_input"]);
            text += &format!(
                "robust LQR on [angle, rate, applied input] with the motor lag ({} s), Q = diag({:.6}, {:.6}, 0), \
                 R = {} (yaw {}), every pole inside |z| = exp(-{decay} Ts) = {:.4}\n",
                af.motor_time_constant_s,
                w.q_angle,
                w.q_rate,
                w.r,
                w.r_yaw,
                (-decay * af.sample_time_s).exp()
            );
            let mut rows = Vec::new();
            for (i, d) in axes.iter().enumerate() {
                let law = Law::Actuated { k: d.k };
                let radius = spectral_radius(&d.closed_loop());
                let predicted = predicted_step_of(&af, i, Law::Actuated { k: d.k })?;
                let margins = axis_margins(&af, i, law)?;
                text += &format!(
                    "{:<5}  K = [{:.4} {:.4} {:.4}]   motor model [{:.4} {:.4}]   max |z| = {:.4}\n",
                    d.axis.name(),
                    d.k[0],
                    d.k[1],
                    d.k[2],
                    d.model[0],
                    d.model[1],
                    radius
                );
                text += &prediction_text(&predicted);
                text += &margins_text(&margins);
                rows.push(json!({"axis": d.axis.name(), "k_discrete": d.k, "motor_model": d.model,
                    "spectral_radius": radius, "riccati": mat_json(&d.riccati),
                    "predicted_step": prediction_json(&predicted), "margins": margins_json(&margins, AXIS_LOOP)}));
            }
            out_json["axes"] = json!(rows);
        }
        DesignKind::ScheduledLqr => unreachable!("answered above for quad-tilt"),
        DesignKind::Pid => {
            // The vehicle's own gains, on the model of this airframe.
            let ps = ParamSet::for_airframe(&af).map_err(|e| format!("the airframe's model: {e}"))?;
            let cfg = fc::params::pid_config(&ps, &fc::params::model(&ps, af.sample_time_s as f32));
            out_json["controller"] = json!("pid");
            out_json["state"] = json!(["angle_error", "rate_error"]);
            text += "cascaded PID: angle P to a rate setpoint, rate PID (derivative on the measured rate) to an \
                     angular acceleration, times I / l (roll, pitch) or I (yaw)\n";
            let mut rows = Vec::new();
            for (i, a) in cfg.axes.iter().enumerate() {
                let law = Law::CascadedPid {
                    angle_p: a.angle_p as f64,
                    rate_p: a.rate_p as f64,
                    rate_i: a.rate_i as f64,
                    rate_d: a.rate_d as f64,
                    input_per_accel: cfg.input_per_accel[i] as f64,
                };
                let (predicted, margins) = (predicted_step_of(&af, i, law)?, axis_margins(&af, i, law)?);
                let name = Axis::ALL[i].name();
                text += &format!(
                    "{name:<5}  angle P {:.3} 1/s, rate P {:.3} 1/s, I {:.3} 1/s^2, D {:.4}, input per accel {:.5}\n",
                    a.angle_p, a.rate_p, a.rate_i, a.rate_d, cfg.input_per_accel[i]
                );
                text += &prediction_text(&predicted);
                text += &margins_text(&margins);
                rows.push(json!({"axis": name, "angle_p": a.angle_p, "rate_p": a.rate_p, "rate_i": a.rate_i,
                    "rate_d": a.rate_d, "input_per_accel": cfg.input_per_accel[i],
                    "predicted_step": prediction_json(&predicted), "margins": margins_json(&margins, AXIS_LOOP)}));
            }
            out_json["axes"] = json!(rows);
        }
        DesignKind::Tvlqr => {
            let mut tv = TvLqr::new(params, w).map_err(|e| format!("time-varying LQR: {e}"))?;
            let k = *tv.k();
            let p = *tv.p();
            out_json["controller"] = json!("tvlqr");
            out_json["weights"] = json!({"q_angle": w.q_angle, "q_rate": w.q_rate, "r": w.r, "r_yaw": w.r_yaw});
            out_json["state"] = json!(["roll", "p", "pitch", "q", "yaw", "r"]);
            out_json["k_hover"] = mat_json(&k);
            out_json["riccati_hover"] = mat_json(&p);
            text += "time-varying LQR on x = [roll p pitch q yaw r]; at hover (zero rates) it is the DLQR:\n";
            let (a, b) = params.coupled_model([0.0; 3], 0.0);
            let (ad, bd) = common::design::zoh::zoh(&a, &b, af.sample_time_s).map_err(|e| e.to_string())?;
            let acl = ad - bd * k;
            let mut axes = Vec::new();
            for (i, name) in ["roll", "pitch", "yaw"].iter().enumerate() {
                let blk: Mat<f64, 2, 2> = acl.block(2 * i, 2 * i);
                let z = eig2(&blk);
                text += &format!(
                    "{name:<5}  K discrete = [{:.4} {:.4}]   poles z: {}, {}\n",
                    k[(i, 2 * i)],
                    k[(i, 2 * i + 1)],
                    fmt_pole(&z[0]),
                    fmt_pole(&z[1])
                );
                let ki = [k[(i, 2 * i)], k[(i, 2 * i + 1)]];
                let (predicted, margins) = (predicted_step(&af, i, ki)?, axis_margins(&af, i, ki)?);
                text += &prediction_text(&predicted);
                text += &margins_text(&margins);
                axes.push(json!({"axis": name, "k_discrete": ki, "poles_discrete": poles_json(&z),
                    "predicted_step": prediction_json(&predicted), "margins": margins_json(&margins, AXIS_LOOP)}));
            }
            out_json["axes"] = json!(axes);
            text += "K (3x6):\n";
            for row in &k.to_rows() {
                text += &format!("  [{}]\n", row.iter().map(|v| format!("{v:>10.4}")).collect::<Vec<_>>().join(" "));
            }
            text += "P (6x6):\n";
            for row in &p.to_rows() {
                text += &format!("  [{}]\n", row.iter().map(|v| format!("{v:>11.4e}")).collect::<Vec<_>>().join(" "));
            }
            if let Some(r) = &args.rates {
                let rates: [f64; 3] =
                    r.as_slice().try_into().map_err(|_| "--rates takes three values: p,q,r in rad/s".to_string())?;
                if rates.iter().any(|v| !v.is_finite()) {
                    return Err("--rates must be finite".into());
                }
                let k1 = *tv.update(rates, 0.0).map_err(|e| e.to_string())?;
                out_json["k_after_one_step"] = json!({"rates_rad_s": rates, "k": mat_json(&k1)});
                text += &format!("K after one step at rates {rates:?} rad/s:\n");
                for row in &k1.to_rows() {
                    text +=
                        &format!("  [{}]\n", row.iter().map(|v| format!("{v:>10.4}")).collect::<Vec<_>>().join(" "));
                }
            }
        }
    }
    if let Some(path) = &args.model {
        let (v, t) = retune(&af, args, w, path)?;
        out_json["retune"] = v;
        text += &t;
    }
    if args.json { Ok(serde_json::to_string_pretty(&out_json).expect("json") + "\n") } else { Ok(text) }
}

/// `af`'s parameters with the model parameters (MDL_*) of a `.params`
/// file, each checked as the vehicle checks a PARAM_SET.
pub fn params_with_model(af: &Airframe, path: &std::path::Path) -> Result<ParamSet, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("--model {}: {e}", path.display()))?;
    let mut ps = ParamSet::for_airframe(af).map_err(|e| format!("the airframe's model: {e}"))?;
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#')) {
        let cols: Vec<&str> = line.split('\t').collect();
        let at = || format!("--model {} line {}", path.display(), n + 1);
        let (name, value) = match cols.as_slice() {
            [_, _, name, value, ..] => (*name, value.trim().parse::<f32>().map_err(|e| format!("{}: {e}", at()))?),
            _ => return Err(format!("{}: expected VEHICLE COMPONENT NAME VALUE TYPE", at())),
        };
        let id = param::find(name).ok_or_else(|| format!("{}: no parameter {name}", at()))?;
        ps.set(id, value).map_err(|e| format!("{}: {name}: {e}", at()))?;
    }
    param::check_consistency(&ps).map_err(|e| format!("--model {}: {e}", path.display()))?;
    Ok(ps)
}

/// The design the options ask for, as the vehicle's parameters select it.
fn design_params(mut ps: ParamSet, args: &DesignArgs, w: LqrWeights<f64>) -> Result<ParamSet, String> {
    let ctrl = match args.controller {
        DesignKind::PolePlacement => param::controller::POLE_PLACEMENT,
        DesignKind::Lqr => param::controller::LQR,
        DesignKind::Tvlqr => param::controller::TVLQR,
        DesignKind::RobustLqr => param::controller::ROBUST_LQR,
        DesignKind::Pid => param::controller::PID,
        DesignKind::ScheduledLqr => unreachable!("answered before for quad-tilt"),
    };
    let decay = args.decay.unwrap_or(ParamSet::default().f32(param::LQR_DECAY) as f64);
    for (id, v) in [
        (param::CTRL_TYPE, ctrl as f64),
        (param::PP_OMEGA_N, args.omega_n),
        (param::PP_ZETA, args.zeta),
        (param::LQR_Q_ANG, w.q_angle),
        (param::LQR_Q_RATE, w.q_rate),
        (param::LQR_R, w.r),
        (param::LQR_R_YAW, w.r_yaw),
        (param::LQR_DECAY, decay),
    ] {
        ps.set(id, v as f32).map_err(|e| format!("{}: {e}", param::PARAMS[id.0].name))?;
    }
    Ok(ps)
}

/// The gains of `args.controller` on the current model and on the one in
/// `path`, and the step each predicts on the latter (the vehicle as it is):
/// the laws the vehicle designs on board from those parameters.
fn retune(
    af: &Airframe,
    args: &DesignArgs,
    w: LqrWeights<f64>,
    path: &std::path::Path,
) -> Result<(Value, String), String> {
    let now = design_params(ParamSet::for_airframe(af).map_err(|e| e.to_string())?, args, w)?;
    let new = design_params(params_with_model(af, path)?, args, w)?;
    let f = |id| new.f32(id) as f64;
    let inertia = [f(param::MDL_IXX), f(param::MDL_IYY), f(param::MDL_IZZ)];
    let mut text = format!(
        "retune on {} (inertias [{:.5} {:.5} {:.5}] kg m^2, motor lag {:.1} ms): the 10 deg step predicted on it\n",
        path.display(),
        inertia[0],
        inertia[1],
        inertia[2],
        f(param::MDL_TAU_M) * 1e3
    );
    let mut axes = Vec::new();
    for a in fc::retune::retune(&now, &new, af.sample_time_s)? {
        let k = |g: &[f64]| g.iter().map(|g| format!("{g:.4}")).collect::<Vec<_>>().join(" ");
        let (p_now, p_new) = (a.predicted_now.metrics, a.predicted_new.metrics);
        text += &format!("{:<5}  now K = [{}]\n       new K = [{}]\n", a.axis.name(), k(&a.k_now), k(&a.k_new));
        text += &prediction_text(&p_now).replace("design model, motor lag", "the current gains");
        text += &prediction_text(&p_new).replace("design model, motor lag", "the new gains");
        axes.push(json!({"axis": a.axis.name(), "k_now": a.k_now, "k_new": a.k_new,
            "predicted_now": prediction_json(&p_now), "predicted_new": prediction_json(&p_new)}));
    }
    Ok((
        json!({"model": path.display().to_string(), "inertia_kg_m2": inertia,
        "motor_time_constant_s": f(param::MDL_TAU_M), "axes": axes}),
        text,
    ))
}
