//! `fc-sitl reproduce --out DIR`: every figure of the two documents that a
//! simulation can make, each as a PNG with a table of its metrics beside
//! the value the document prints (where it prints one) and the corrections
//! of model.md that change it; then one 10 deg roll step through the layers
//! of realism, from the documents' ideal simulation to the firmware in
//! QEMU, so that a reader sees which layer moves each metric.
//!
//! - Thesis Figs 14-16: the pole-placement steps of phi, theta and psi
//!   (angle and rate) on the ideal plant, beside the continuous design.
//! - Thesis Fig 17: the time-varying LQR from `x0 = ones`, as Appendix B
//!   computes it (the continuous `A_i` used as a transition matrix: the
//!   artefact of model.md item 12) and as it runs (ZOH and one Riccati step
//!   per sample from `P0 = 0.1 I`), beside the steady-state DLQR.
//! - Document 001 Figs 3-8: both scenarios as the document flies them (its
//!   four-state LQRs, yaw rate held at zero, eq 30 as printed), beside the
//!   same law on the full model with yaw free and the vehicle's five-state
//!   design; rotor speeds and the active controller.
//! - The layers: ideal; + motor lag; + rotor saturation; + the MPU-6050's
//!   filter and noise; + the estimator (the full plant); + the firmware in
//!   QEMU (with `--firmware`).

use super::figure::{Figure, Panel, Series, draw};
use super::fly::{fly_model_error, write_atomic};
use super::fly_tilt::{
    SCENARIOS as DOC001, TiltFlight, TiltModel, TiltScenario, TiltWeights, fly_on, four_state_table, gain_table_for,
};
use super::ideal::{Layers, State, euler_rates, fly_with, rk4};
use super::scenario::Scenario;
use common::airframe::Airframe;
use common::design::Complex;
use common::design::attitude::{
    AttitudeParams, Axis, LqrWeights, THESIS_POLES, TvLqr, TvStart, lqr_design, pole_placement,
};
use common::design::riccati::{dlqr, riccati_step};
use common::design::trim::{RHO1, table_1};
use common::matrix::Mat;
use common::metrics::AxisMetrics;
use common::param::{self, ParamSet, controller};
use common::plant::tiltrotor::TiltAirframe;
use common::record::RecordSample;
use fc::control::scheduled::Switching;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Options of `fc-sitl reproduce`.
#[derive(Clone, Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Where the figures, `report.md` and `report.json` go.
    #[arg(long)]
    pub out: PathBuf,
    /// The firmware for QEMU's mps2-an385 (`cargo fw-qemu`'s fc-qemu): the
    /// last layer flies it (needs qemu-system-arm); without it that row is
    /// left out, and says so.
    #[arg(long)]
    pub firmware: Option<PathBuf>,
    /// Print report.json instead of report.md.
    #[arg(long)]
    pub json: bool,
}

/// One line of a figure's table: a quantity, what the document prints, and
/// one value per column of ours.
#[derive(Clone, Debug)]
struct Line {
    quantity: String,
    document: String,
    ours: Vec<String>,
}

fn line(quantity: &str, document: &str, ours: Vec<String>) -> Line {
    Line { quantity: quantity.into(), document: document.into(), ours }
}

/// One reproduced figure: its file, its table and what changed it.
#[derive(Clone, Debug)]
struct Reproduced {
    id: &'static str,
    title: String,
    file: String,
    columns: Vec<String>,
    lines: Vec<Line>,
    corrections: Vec<&'static str>,
    /// The figures' numbers for a program (and the tests).
    data: Value,
}

const NOT_PRINTED: &str = "plotted only";

fn secs(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3} s"))
}

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2} %"))
}

fn pole(c: &Complex<f64>) -> String {
    if c.im.abs() < 1e-9 { format!("{:.3}", c.re) } else { format!("{:.3} ± {:.3}i", c.re, c.im.abs()) }
}

fn metrics_json(m: &AxisMetrics) -> Value {
    json!({
        "rise_time_s": m.rise_time_s,
        "overshoot_pct": m.overshoot_pct,
        "settling_time_s": m.settling_time_s,
        "steady_state_error_deg": m.steady_state_error_rad.to_degrees(),
        "rms_error_deg": m.rms_error_rad.to_degrees(),
        "peak_effort": m.peak_effort,
    })
}

/// A record whose measured attitude is the plant's true one: the layers
/// are compared on what the vehicle did, not on what it thought it did.
fn as_truth(samples: &[RecordSample]) -> Vec<RecordSample> {
    samples.iter().map(|s| RecordSample { attitude_rad: s.true_attitude_rad, ..*s }).collect()
}

fn pole_placement_params() -> ParamSet {
    let mut ps = ParamSet::default();
    ps.set(param::CTRL_TYPE, controller::POLE_PLACEMENT as f32).expect("a valid controller");
    ps
}

/// The 10 deg step of `axis` at 0 s, without noise: the documents' setting.
fn step_at_zero(axis: usize, samples: usize) -> Result<Scenario, String> {
    let name = ["step-roll", "step-pitch", "step-yaw"][axis];
    let mut s = Scenario::built_in(name).ok_or_else(|| format!("no built-in {name}"))?;
    if let Some(st) = &mut s.step {
        st.at_s = 0.0;
    }
    s.samples = samples;
    s.sensor_noise = false;
    Ok(s)
}

/// The continuous closed loop of the design, `omega_n^2 / (s^2 + 2 zeta
/// omega_n s + omega_n^2)`, after a step of `step_rad`: angle and rate at `t`.
fn second_order(t: f64, step_rad: f64) -> (f64, f64) {
    let (w, z) = (THESIS_POLES.omega_n_rad_s, THESIS_POLES.zeta);
    let wd = w * (1.0 - z * z).sqrt();
    let decay = (-z * w * t).exp();
    let angle = 1.0 - decay * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin());
    let rate = w / (1.0 - z * z).sqrt() * decay * (wd * t).sin();
    (step_rad * angle, step_rad * rate)
}

/// Thesis Figs 14-16: pole placement, one axis.
fn thesis_step(af: &Airframe, axis: usize, out: &Path) -> Result<Reproduced, String> {
    let scenario = step_at_zero(axis, 150)?;
    let step_rad = scenario.step.as_ref().map_or(0.0, |s| s.deg.to_radians());
    let flight = super::ideal::fly(af, &scenario, &pole_placement_params())?;
    let ap = AttitudeParams::<f64>::from_airframe(af);
    let design = pole_placement(&ap, THESIS_POLES).map_err(|e| e.to_string())?[axis];
    // The design's own curve, at 1 ms, measured as a flight is.
    let dt = 0.001;
    let analytic: Vec<RecordSample> = (0..1500)
        .map(|i| {
            let t = i as f64 * dt;
            let (a, r) = second_order(t, step_rad);
            let mut sp = [0.0; 3];
            sp[axis] = step_rad;
            let mut att = [0.0; 3];
            att[axis] = a;
            let mut rate = [0.0; 3];
            rate[axis] = r;
            RecordSample {
                time_s: t,
                setpoint_rad: sp,
                attitude_rad: att,
                rate_setpoint_frd_rad_s: [0.0; 3],
                rate_frd_rad_s: rate,
                control: [0.0; 3],
                thrust: 0.0,
                esc_pulse_us: [f64::NAN; 4],
                true_attitude_rad: att,
                accel_frd_m_s2: [f64::NAN; 3],
            }
        })
        .collect();
    let analytic_m = scenario.metrics(&analytic)[axis];
    let flown = flight.metrics[axis];
    let (fig_no, angle, rate, name) =
        [(14, "phi", "p", "roll"), (15, "theta", "q", "pitch"), (16, "psi", "r", "yaw")][axis];
    let deg = |v: f64| v.to_degrees();
    let pick = |s: &[RecordSample], f: fn(&RecordSample) -> [f64; 3]| -> Vec<(f64, f64)> {
        s.iter().map(|x| (x.time_s, deg(f(x)[axis]))).collect()
    };
    let fig = Figure {
        title: format!("Thesis Fig {fig_no}: pole-placement step of {angle} (omega_n = 10 rad/s, zeta = 0.8)"),
        panels: vec![
            Panel {
                y_label: format!("{angle} [deg]"),
                series: vec![
                    Series::reference("setpoint", pick(&flight.samples, |x| x.setpoint_rad)),
                    Series::line("ideal plant, the vehicle's discrete law", pick(&flight.samples, |x| x.attitude_rad)),
                    Series::line("design (continuous)", pick(&analytic, |x| x.attitude_rad)),
                ],
            },
            Panel {
                y_label: format!("{angle} rate [deg/s]"),
                series: vec![
                    Series::line("ideal plant", pick(&flight.samples, |x| x.rate_frd_rad_s)),
                    Series::line("design (continuous)", pick(&analytic, |x| x.rate_frd_rad_s)),
                ],
            },
        ],
        size_px: None,
    };
    let file = format!("thesis-fig{fig_no}-{angle}.png");
    draw(&fig, &out.join(&file))?;
    let k = |m: &Mat<f64, 1, 2>| format!("[{:.4} {:.4}]", m[(0, 0)], m[(0, 1)]);
    let printed_k = if axis == 0 { "[6.0267 0.9643] (eq 3.56)" } else { "not printed (\"the same steps\")" };
    let mut corrections = vec![
        "model.md 000-10: the printed K needs omega_n = 10 rad/s (the text's 6.75 does not give its own poles -8 ± 6i); the digital law places exp(s Ts) on the ZOH pair",
    ];
    corrections.push(match axis {
        0 => "model.md 000-10: B = [0; l/Ixx] (Appendix A's code has 1/Ix); 000-3: the roll torque is l U2",
        1 => "model.md 000-10: B = [0; l/Iyy]; 000-3: the pitch torque is l U3",
        _ => "model.md 000-10: yaw's B = [0; 1/Izz] (U4 is a torque; Appendix B's l/Iz is wrong); the rotors give about 0.49 N m of yaw at most, which the ideal plant does not limit (see the layers)",
    });
    Ok(Reproduced {
        id: ["thesis-fig14", "thesis-fig15", "thesis-fig16"][axis],
        title: format!("Thesis Fig {fig_no}: step response of {angle} ({name}, with {rate})"),
        file,
        columns: vec!["design (continuous)".into(), "ideal plant (flown)".into()],
        lines: vec![
            line("gain K, continuous", printed_k, vec![k(&design.k_continuous), "-".into()]),
            line("gain K, discrete (flown)", "-", vec!["-".into(), k(&design.k_discrete)]),
            line("natural frequency", "6.75 rad/s (text)", vec!["10 rad/s".into(), "-".into()]),
            line(
                "closed-loop poles",
                "-8 ± 6i",
                vec![pole(&design.poles_continuous[0]), format!("z = {}", pole(&design.poles_discrete[0]))],
            ),
            line("rise 10-90 %", NOT_PRINTED, vec![secs(analytic_m.rise_time_s), secs(flown.rise_time_s)]),
            line("overshoot", NOT_PRINTED, vec![pct(analytic_m.overshoot_pct), pct(flown.overshoot_pct)]),
            line("2 % settling", NOT_PRINTED, vec![secs(analytic_m.settling_time_s), secs(flown.settling_time_s)]),
        ],
        corrections,
        data: json!({"design": metrics_json(&analytic_m), "ideal": metrics_json(&flown),
            "k_continuous": [design.k_continuous[(0, 0)], design.k_continuous[(0, 1)]],
            "k_discrete": [design.k_discrete[(0, 0)], design.k_discrete[(0, 1)]]}),
    })
}

/// The thesis's state at each sample.
type Trajectory = Vec<[f64; 6]>;

/// The thesis's state `[phi phi' theta theta' psi psi']` of the rigid body.
fn thesis_state(s: &State) -> [f64; 6] {
    let r = euler_rates(s);
    [s[0], r[0], s[1], r[1], s[2], r[2]]
}

/// Body rates from Euler-angle rates (Z-Y-X), at attitude `e`.
fn body_rates(e: [f64; 3], euler_rate: [f64; 3]) -> [f64; 3] {
    let (sf, cf, st, ct) = (e[0].sin(), e[0].cos(), e[1].sin(), e[1].cos());
    let [df, dt, dp] = euler_rate;
    [df - st * dp, cf * dt + sf * ct * dp, -sf * dt + cf * ct * dp]
}

/// A state-feedback flight of the ideal body from `x0 = ones` (angles 1 rad,
/// their rates 1 rad/s): `gain(state, body rates)` gives `u = -K x`.
fn from_ones(
    af: &Airframe,
    samples: usize,
    mut gain: impl FnMut(&[f64; 6], [f64; 3]) -> Result<Mat<f64, 3, 6>, String>,
) -> Result<(Trajectory, f64), String> {
    let rates = body_rates([1.0; 3], [1.0; 3]);
    let mut s: State = [1.0, 1.0, 1.0, rates[0], rates[1], rates[2]];
    let (dt, arm) = (af.sample_time_s, [af.arm_length_m, af.arm_length_m, 1.0]);
    let (mut out, mut peak) = (Vec::with_capacity(samples), 0.0f64);
    for _ in 0..samples {
        let x = thesis_state(&s);
        out.push(x);
        let k = gain(&x, [s[3], s[4], s[5]])?;
        let u = (k * Mat::<f64, 6, 1>::from_fn(|i, _| x[i])).scale(-1.0);
        peak = peak.max(u.max_abs());
        let tau = [arm[0] * u[(0, 0)], arm[1] * u[(1, 0)], arm[2] * u[(2, 0)]];
        for _ in 0..super::ideal::SUBSTEPS {
            s = rk4(&s, dt / super::ideal::SUBSTEPS as f64, af.inertia_kg_m2, tau);
        }
        if !s.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
            return Err("the flight from x0 = ones diverged".into());
        }
    }
    Ok((out, peak))
}

/// Appendix B as printed: the continuous `A_i` of the measured rates used
/// as the transition matrix, `B` with `l/Iz` on yaw, `Q22 = 0.0005`, and
/// `x+ = (A_i - B K_i) x` from ones, nine steps (and MATLAB's dlqr on the
/// same `A_i`).
fn appendix_b(af: &Airframe) -> Result<(Trajectory, Trajectory), String> {
    let [ix, iy, iz] = af.inertia_kg_m2;
    let l = af.arm_length_m;
    let (a, b, c) = ((iy - iz) / (2.0 * ix), (iz - ix) / (2.0 * iy), (ix - iy) / (2.0 * iz));
    let bm = Mat::<f64, 6, 3>::from_fn(|r, k| match (r, k) {
        (1, 0) => l / ix,
        (3, 1) => l / iy,
        (5, 2) => l / iz,
        _ => 0.0,
    });
    let q = Mat::diag([0.101, 0.0005, 0.101, 0.0005, 0.101, 0.0005]);
    let r = Mat::<f64, 3, 3>::identity().scale(0.0025);
    let ai = |x: &[f64; 6]| {
        let mut m = Mat::<f64, 6, 6>::zeros();
        m[(0, 1)] = 1.0;
        m[(2, 3)] = 1.0;
        m[(4, 5)] = 1.0;
        m[(1, 3)] = a * x[5];
        m[(1, 5)] = a * x[3];
        m[(3, 1)] = b * x[5];
        m[(3, 5)] = b * x[1];
        m[(5, 1)] = c * x[3];
        m[(5, 3)] = c * x[1];
        m
    };
    let col = |x: &[f64; 6]| Mat::<f64, 6, 1>::from_fn(|i, _| x[i]);
    let arr = |m: Mat<f64, 6, 1>| core::array::from_fn(|i| m[(i, 0)]);
    let (mut x0, mut x1) = (vec![[1.0; 6]], vec![[1.0; 6]]);
    let mut p = Mat::<f64, 6, 6>::identity().scale(0.1);
    for _ in 0..9 {
        // The printed loop builds A_i from x0's rates for both traces.
        let a_i = ai(x0.last().expect("a state"));
        let (next, k) = riccati_step(&a_i, &bm, &q, &r, &p).map_err(|e| e.to_string())?;
        p = next;
        let x = col(x0.last().expect("a state"));
        x0.push(arr((a_i - bm * k) * x));
        let km = dlqr(&a_i, &bm, &q, &r).map_err(|e| format!("dlqr on A_i: {e}"))?.k;
        let x = col(x1.last().expect("a state"));
        x1.push(arr((a_i - bm * km) * x));
    }
    Ok((x0, x1))
}

/// Samples until every state stays within 2 % of its start (1).
fn settled_after(x: &[[f64; 6]]) -> Option<usize> {
    let last_out = x.iter().rposition(|s| s.iter().any(|v| v.abs() > 0.02))?;
    (last_out + 1 < x.len()).then_some(last_out + 1)
}

/// Thesis Fig 17.
fn thesis_tvlqr(af: &Airframe, out: &Path) -> Result<Reproduced, String> {
    let ap = AttitudeParams::<f64>::from_airframe(af);
    let w = LqrWeights::thesis();
    let n = 300;
    let mut tv = TvLqr::starting(ap, w, TvStart::Forward).map_err(|e| e.to_string())?;
    let mut first_gain = None;
    let (forward, forward_peak) = from_ones(af, n, |_, rates| {
        let k = *tv.update(rates, 0.0).map_err(|e| format!("TV-LQR step: {e}"))?;
        first_gain.get_or_insert([k[(0, 0)], k[(0, 1)]]);
        Ok(k)
    })?;
    let last_gain = [tv.k()[(0, 0)], tv.k()[(0, 1)]];
    let axes = lqr_design(&ap, w).map_err(|e| e.to_string())?;
    let k_dlqr = Mat::<f64, 3, 6>::from_fn(|i, c| if c / 2 == i { axes[i].k_discrete[(0, c % 2)] } else { 0.0 });
    let (steady, steady_peak) = from_ones(af, n, |_, _| Ok(k_dlqr))?;
    let (printed, printed_dlqr) = appendix_b(af)?;
    let dt = af.sample_time_s;
    let names = ["phi [rad]", "phi' [rad/s]", "theta [rad]", "theta' [rad/s]", "psi [rad]", "psi' [rad/s]"];
    let trace = |x: &[[f64; 6]], i: usize| -> Vec<(f64, f64)> {
        x.iter().enumerate().map(|(k, s)| (k as f64 * dt, s[i])).collect()
    };
    let fig = Figure {
        title: "Thesis Fig 17: time-varying LQR from x0 = ones".into(),
        panels: (0..6)
            .map(|i| Panel {
                y_label: names[i].into(),
                series: vec![
                    Series::markers("Appendix B as printed (A_i as a transition)", trace(&printed, i)),
                    Series::markers("Appendix B's dlqr on A_i", trace(&printed_dlqr, i)),
                    Series::line("TV-LQR as it runs (ZOH, P0 = 0.1 I)", trace(&forward, i)),
                    Series::line("steady-state DLQR", trace(&steady, i)),
                ],
            })
            .collect(),
        size_px: None,
    };
    let file = "thesis-fig17-tvlqr.png".to_string();
    draw(&fig, &out.join(&file))?;
    let samples =
        |v: Option<usize>| v.map_or("not within 3 s".into(), |k| format!("{k} samples ({:.2} s)", k as f64 * dt));
    let (sp, sf, ss) = (settled_after(&printed), settled_after(&forward), settled_after(&steady));
    Ok(Reproduced {
        id: "thesis-fig17",
        title: "Thesis Fig 17: the time-varying LQR (RLQ) from x0 = ones".into(),
        file,
        columns: vec!["Appendix B as printed".into(), "TV-LQR as it runs".into(), "steady-state DLQR".into()],
        lines: vec![
            line("every state within 2 % of x0", "two samples (its plot)", vec![samples(sp), samples(sf), samples(ss)]),
            line(
                "roll gain [K_phi K_phi'] first / last",
                "-",
                vec![
                    "-".into(),
                    format!(
                        "[{:.3} {:.3}] -> [{:.3} {:.3}]",
                        first_gain.unwrap_or_default()[0],
                        first_gain.unwrap_or_default()[1],
                        last_gain[0],
                        last_gain[1]
                    ),
                    format!("[{:.3} {:.3}]", k_dlqr[(0, 0)], k_dlqr[(0, 1)]),
                ],
            ),
            line(
                "largest input magnitude",
                "-",
                vec!["-".into(), format!("{forward_peak:.2}"), format!("{steady_peak:.2}")],
            ),
        ],
        corrections: vec![
            "model.md 000-12: Appendix B uses the continuous A_i as a discrete transition matrix (no exp(A T), no B T); at zero rates A_i^2 = 0, so its \"plant\" settles by itself in two steps and Fig 17 is an artefact; eq 2.41 has P_i on both sides",
            "model.md 000-11: Q22 = 1/13.96^2 = 0.005 (the code's 0.0005 is a typo), R = 0.0025 I",
            "model.md 000-10: yaw's B = 1/Izz (the code's l/Iz)",
        ],
        data: json!({"printed_settled_samples": sp, "forward_settled_samples": sf, "dlqr_settled_samples": ss,
            "forward_first_gain": first_gain, "forward_last_gain": last_gain,
            "dlqr_gain": [k_dlqr[(0, 0)], k_dlqr[(0, 1)]], "forward_peak_effort": forward_peak,
            "dlqr_peak_effort": steady_peak}),
    })
}

/// The three flights of a document 001 scenario: the document's law with
/// the yaw rate held, the same law yaw free (it may tumble), the vehicle's.
struct Doc001Flights {
    held: TiltFlight,
    free: Result<TiltFlight, String>,
    ours: TiltFlight,
}

/// Figs 3-5 (or 6-8) of one scenario, drawn into `out`; their file names.
fn doc001_figures(f: &Doc001Flights, sc: &TiltScenario, figs: [u8; 3], out: &Path) -> Result<[String; 3], String> {
    let (held, free, ours) = (&f.held, &f.free, &f.ours);
    let d = f64::to_degrees;
    let curve = |f: &TiltFlight, pick: &dyn Fn(&super::fly_tilt::TiltSample) -> f64| -> Vec<(f64, f64)> {
        f.samples.iter().map(|s| (s.time_s, pick(s))).collect()
    };
    let label_held = "document: 4-state LQR, yaw rate held, eq 30";
    let label_free = "the same law on the full model, yaw free";
    let label_ours = "the vehicle: 5-state LQR (Bryson), yaw free";
    let ref_deg = format!("{:.0} {:.0}", sc.reference_deg.0, sc.reference_deg.1);
    let mut angle_panels = Vec::new();
    for (i, (name, rate)) in [("phi", "p"), ("theta", "q")].into_iter().enumerate() {
        let mut series = vec![
            Series::reference("reference", curve(held, &|s| d(s.reference_rad[i]))),
            Series::line(label_held, curve(held, &|s| d(s.attitude_rad[i]))),
        ];
        if let Ok(f) = &free {
            series.push(Series::line(label_free, curve(f, &|s| d(s.attitude_rad[i]))));
        }
        series.push(Series::line(label_ours, curve(ours, &|s| d(s.attitude_rad[i]))));
        angle_panels.push(Panel { y_label: format!("{name} [deg]"), series });
        let mut series = vec![Series::line(label_held, curve(held, &|s| s.rate_rad_s[i]))];
        if let Ok(f) = &free {
            series.push(Series::line(label_free, curve(f, &|s| s.rate_rad_s[i])));
        }
        series.push(Series::line(label_ours, curve(ours, &|s| s.rate_rad_s[i])));
        angle_panels.push(Panel { y_label: format!("{rate} [rad/s]"), series });
    }
    let start = format!("x0 = [0 0 {:.0} {:.0}]", sc.initial_deg.0, sc.initial_deg.1);
    let angles = Figure {
        title: format!("Document 001 Fig {}: phi, theta, p, q for x_ref = [0 0 {ref_deg}], {start}", figs[0]),
        panels: angle_panels,
        size_px: None,
    };
    let rotors = Figure {
        title: format!("Document 001 Fig {}: rotor speeds (the document's simulation)", figs[1]),
        panels: vec![Panel {
            y_label: "Omega_i [rad/s]".into(),
            series: (0..4)
                .map(|i| Series::line(format!("Omega_{}", i + 1), curve(held, &|s| s.rotor_speed_rad_s[i])))
                .collect(),
        }],
        size_px: None,
    };
    let index = Figure {
        title: format!("Document 001 Fig {}: the active controller (Table 1's index)", figs[2]),
        panels: vec![Panel {
            y_label: "controller".into(),
            series: vec![
                Series::line(label_held, curve(held, &|s| s.controller as f64)),
                Series::line(label_ours, curve(ours, &|s| s.controller as f64)),
            ],
        }],
        size_px: None,
    };
    let files = [
        format!("doc001-fig{}-angles.png", figs[0]),
        format!("doc001-fig{}-rotors.png", figs[1]),
        format!("doc001-fig{}-controller.png", figs[2]),
    ];
    draw(&angles, &out.join(&files[0]))?;
    draw(&rotors, &out.join(&files[1]))?;
    draw(&index, &out.join(&files[2]))?;
    Ok(files)
}

/// Document 001, one scenario: its three figures.
fn doc001(out: &Path, sc: &TiltScenario, figs: [u8; 3]) -> Result<Vec<Reproduced>, String> {
    let af = TiltAirframe::quad_tilt();
    let document = gain_table_for(&af, TiltWeights::Document)?;
    let four = four_state_table(&af, &document, TiltWeights::Document)?;
    let vehicle = gain_table_for(&af, TiltWeights::Bryson)?;
    let held = fly_on(af, &four, sc, Switching::DOCUMENT, TiltModel::Document)?;
    let free = fly_on(af, &four, sc, Switching::DOCUMENT, TiltModel::Full);
    let ours = fly_on(af, &vehicle, sc, Switching::HYSTERESIS, TiltModel::Full)?;
    let flights = Doc001Flights { held, free, ours };
    let files = doc001_figures(&flights, sc, figs, out)?;
    let Doc001Flights { held, free, ours } = flights;
    let d = f64::to_degrees;
    let start = format!("x0 = [0 0 {:.0} {:.0}]", sc.initial_deg.0, sc.initial_deg.1);
    let ref_deg = format!("{:.0} {:.0}", sc.reference_deg.0, sc.reference_deg.1);
    let settle = |f: &TiltFlight, i: usize| f.settling_time_s[i].map_or("not settled".into(), |t| format!("{t:.2} s"));
    let free_text = |f: &dyn Fn(&TiltFlight) -> String| match &free {
        Ok(fl) => f(fl),
        Err(e) => e.clone(),
    };
    let r_end = |f: &TiltFlight| format!("{:.3} rad/s", f.samples.last().map_or(0.0, |s| s.rate_rad_s[2]));
    let psi_end = |f: &TiltFlight| format!("{:.1} deg", d(f.samples.last().map_or(0.0, |s| s.attitude_rad[2])));
    let final_set = held.samples.last().map_or(0, |s| s.controller);
    let trims = table_1(&af, RHO1).map_err(|e| format!("trim: {e}"))?;
    let printed_omega = TABLE_2_OMEGA.get(final_set.wrapping_sub(1)).copied().unwrap_or("-");
    let trim_omega = trims.get(final_set.wrapping_sub(1)).map_or("-".into(), |t| {
        format!("[{}]", t.rotor_speed_rad_s.iter().map(|w| format!("{w:.1}")).collect::<Vec<_>>().join(" "))
    });
    let columns = vec!["document's simulation".into(), "same law, yaw free".into(), "the vehicle's design".into()];
    let lines = vec![
        line("phi settling (2 %)", NOT_PRINTED, vec![settle(&held, 0), free_text(&|f| settle(f, 0)), settle(&ours, 0)]),
        line(
            "theta settling (2 %)",
            NOT_PRINTED,
            vec![settle(&held, 1), free_text(&|f| settle(f, 1)), settle(&ours, 1)],
        ),
        line(
            "final error phi, theta",
            NOT_PRINTED,
            vec![final_error(&held), free_text(&final_error), final_error(&ours)],
        ),
        line("yaw rate at the end", "held at 0 (model.md)", vec![r_end(&held), free_text(&r_end), r_end(&ours)]),
        line("heading at the end", "-", vec![psi_end(&held), free_text(&psi_end), psi_end(&ours)]),
        line(
            "switches (returns within 0.5 s)",
            NOT_PRINTED,
            vec![
                format!("{} ({})", held.switches, held.chatter),
                free_text(&|f| format!("{} ({})", f.switches, f.chatter)),
                format!("{} ({})", ours.switches, ours.chatter),
            ],
        ),
        line(
            &format!("Omega_0 of the final set ({final_set}, Table 2)"),
            printed_omega,
            vec![trim_omega, "-".into(), "-".into()],
        ),
    ];
    let data = json!({
        "held": {"settling_time_s": held.settling_time_s, "final_error_deg": held.final_error_rad.map(d),
            "switches": held.switches, "chatter": held.chatter, "final_set": final_set},
        "free": free.as_ref().map(|f| json!({"settling_time_s": f.settling_time_s,
            "final_error_deg": f.final_error_rad.map(d),
            "yaw_rate_end_rad_s": f.samples.last().map(|s| s.rate_rad_s[2])})).unwrap_or_else(|e| json!({"error": e})),
        "vehicle": {"settling_time_s": ours.settling_time_s, "final_error_deg": ours.final_error_rad.map(d),
            "switches": ours.switches, "chatter": ours.chatter},
    });
    let corrections = vec![
        "model.md 001-2: the gyroscopic moment is -omega x h (eqs 9-11 print +omega x h)",
        "model.md 001-3: the equilibria minimise sum Omega^2 + rho1 alpha^2 (eq 17 as printed is linear); Table 2's corners are local optima",
        "model.md 001-4: a21 = +h_z0/Jyy (a12 is printed twice); B row 2 column 4",
        "model.md 001-5: the 4-state law ignores r: the scenarios reproduce only with r held at zero; yaw free, they drift or diverge",
        "model.md 001-6: u = Omega_0j - K_j (x - x_ref), alpha = alpha_0j",
    ];
    let title = |what: &str| format!("Document 001 Fig {what} (x_ref = [0 0 {ref_deg}], {start})");
    Ok(vec![
        Reproduced {
            id: if figs[0] == 3 { "doc001-fig3" } else { "doc001-fig6" },
            title: title(&format!("{}: phi, theta, p, q", figs[0])),
            file: files[0].clone(),
            columns: columns.clone(),
            lines,
            corrections: corrections.clone(),
            data,
        },
        Reproduced {
            id: if figs[1] == 4 { "doc001-fig4" } else { "doc001-fig7" },
            title: title(&format!("{}: rotor speeds", figs[1])),
            file: files[1].clone(),
            columns: vec!["document's simulation".into()],
            lines: (0..4)
                .map(|i| {
                    let w: Vec<f64> = held.samples.iter().map(|s| s.rotor_speed_rad_s[i]).collect();
                    let (lo, hi) = w.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                    line(&format!("Omega_{} range", i + 1), NOT_PRINTED, vec![format!("{lo:.1} .. {hi:.1} rad/s")])
                })
                .collect(),
            corrections: vec!["model.md 001-1: signed rotor speeds, rotors 1 and 3 positive (counter-clockwise)"],
            data: json!({}),
        },
        Reproduced {
            id: if figs[2] == 5 { "doc001-fig5" } else { "doc001-fig8" },
            title: title(&format!("{}: the active controller", figs[2])),
            file: files[2].clone(),
            columns: vec!["document's simulation".into(), "the vehicle's design".into()],
            lines: vec![line("sets in turn", NOT_PRINTED, vec![set_history(&held), set_history(&ours)])],
            corrections: vec![
                "eq 30 as printed flips between sets when two indices are close; the vehicle adds a margin and a dwell (SCHED_MARGIN, SCHED_DWELL)",
            ],
            data: json!({}),
        },
    ])
}

fn final_error(f: &TiltFlight) -> String {
    format!("{:.3}, {:.3} deg", f.final_error_rad[0].to_degrees(), f.final_error_rad[1].to_degrees())
}

/// The sets a flight used, in turn (at most a dozen, then a count).
fn set_history(f: &TiltFlight) -> String {
    let mut sets: Vec<usize> = Vec::new();
    for s in &f.samples {
        if sets.last() != Some(&s.controller) {
            sets.push(s.controller);
        }
    }
    let shown: Vec<String> = sets.iter().take(12).map(ToString::to_string).collect();
    if sets.len() > 12 { format!("{} ... ({} changes)", shown.join(" "), sets.len() - 1) } else { shown.join(" ") }
}

/// Table 2's rotor speeds as the document prints them.
const TABLE_2_OMEGA: [&str; 9] = [
    "[274.8 -188.9 214.3 -244.2]",
    "[167.7 -193.5 335.9 -136.2]",
    "[338.4 -289.5 114.6 -101.8]",
    "[136.2 -167.7 193.5 -335.9]",
    "[198.9 -198.9 198.9 -198.9]",
    "[193.5 -335.9 136.2 -167.7]",
    "[114.6 -101.7 338.4 -289.5]",
    "[167.7 -136.2 335.9 -193.5]",
    "[214.3 -101.8 274.8 -289.5]",
];

/// One row of the layers' table.
#[derive(Clone, Debug)]
struct Layer {
    name: &'static str,
    metrics: Option<AxisMetrics>,
    samples: Vec<RecordSample>,
    note: String,
}

/// The 10 deg roll step through the layers of realism.
fn layers(af: &Airframe, firmware: Option<&Path>) -> Result<Vec<Layer>, String> {
    let scenario = Scenario::built_in("step-roll").ok_or("no built-in step-roll")?;
    let ps = pole_placement_params();
    let mut rows = Vec::new();
    let ideal = |name, l: Layers| -> Result<Layer, String> {
        let f = fly_with(af, &scenario, &ps, l)?;
        let s = as_truth(&f.samples);
        Ok(Layer { name, metrics: Some(scenario.metrics(&s)[0]), samples: s, note: String::new() })
    };
    rows.push(ideal("ideal (the documents' simulation)", Layers::default())?);
    rows.push(ideal("+ motor lag", Layers { motor_lag: true, ..Layers::default() })?);
    let mut saturation =
        ideal("+ rotor saturation", Layers { motor_lag: true, rotor_limits: true, ..Layers::default() })?;
    let same = |a: &AxisMetrics, b: &AxisMetrics| {
        (a.rms_error_rad - b.rms_error_rad).abs() < 1e-9 && (a.max_abs_error_rad - b.max_abs_error_rad).abs() < 1e-9
    };
    if let (Some(a), Some(b)) = (rows.last().and_then(|r: &Layer| r.metrics), saturation.metrics)
        && same(&a, &b)
    {
        saturation.note = "no rotor reaches its limits on this step".into();
    }
    rows.push(saturation);
    rows.push(ideal("+ MPU-6050 filter and noise", Layers { motor_lag: true, rotor_limits: true, sensor: true })?);
    let full = fly_model_error(*af, *af, &scenario, ps.clone(), 0.0)?;
    let s = as_truth(&full.samples);
    rows.push(Layer {
        name: "+ estimator (the full plant, fc-sitl fly)",
        metrics: Some(scenario.metrics(&s)[0]),
        samples: s,
        note: String::new(),
    });
    let fw_row = match firmware {
        Some(path) => {
            let thrust_hover = ps.f32(param::THR_HOVER) as f64;
            let s = super::hil_plant::fly_firmware(path, *af, &scenario, thrust_hover)?;
            Layer {
                name: "+ the firmware in QEMU",
                metrics: Some(scenario.metrics(&s)[0]),
                samples: s,
                note: format!("{} after a take-off, on QEMU's mps2-an385 (-icount)", path.display()),
            }
        }
        None => Layer {
            name: "+ the firmware in QEMU",
            metrics: None,
            samples: Vec::new(),
            note: "not flown: give --firmware (cargo fw-qemu's fc-qemu) with qemu-system-arm installed".into(),
        },
    };
    rows.push(fw_row);
    Ok(rows)
}

fn layers_figure(rows: &[Layer], out: &Path) -> Result<String, String> {
    let first = rows.first().ok_or("no layers")?;
    let mut series = vec![Series::reference(
        "setpoint",
        first.samples.iter().map(|s| (s.time_s, s.setpoint_rad[0].to_degrees())).collect(),
    )];
    for r in rows.iter().filter(|r| !r.samples.is_empty()) {
        series
            .push(Series::line(r.name, r.samples.iter().map(|s| (s.time_s, s.attitude_rad[0].to_degrees())).collect()));
    }
    let fig = Figure {
        title: "A 10 deg roll step (pole placement) through the layers of realism".into(),
        panels: vec![Panel { y_label: "roll, true [deg]".into(), series }],
        size_px: None,
    };
    let file = "layers-step-roll.png".to_string();
    draw(&fig, &out.join(&file))?;
    Ok(file)
}

fn report_md(figures: &[Reproduced], layers: &[Layer], layers_file: &str) -> String {
    let mut md = String::from(
        "# The documents reproduced\n\n`fc-sitl reproduce`: each figure as the document draws it, with the values it \
         prints (\"plotted only\" where it prints none) beside ours, and the corrections of model.md that change it.\n",
    );
    for f in figures {
        md += &format!("\n## {}\n\n![{}]({})\n\n| quantity | document |", f.title, f.id, f.file);
        for c in &f.columns {
            md += &format!(" {c} |");
        }
        md += &format!("\n|---|---|{}\n", "---|".repeat(f.columns.len()));
        for l in &f.lines {
            md += &format!("| {} | {} | {} |\n", l.quantity, l.document, l.ours.join(" | "));
        }
        md += "\nCorrections that change it:\n\n";
        for c in &f.corrections {
            md += &format!("- {c}\n");
        }
    }
    md += &format!(
        "\n## A 10 deg roll step through the layers of realism\n\nPole placement, the built-in step-roll; metrics \
         on the true roll.\n\n![layers]({layers_file})\n\n| layer | rise 10-90 % | overshoot | 2 % settling | \
         steady error | RMS error | note |\n|---|---|---|---|---|---|---|\n"
    );
    for r in layers {
        match &r.metrics {
            Some(m) => {
                md += &format!(
                    "| {} | {} | {} | {} | {:.3} deg | {:.3} deg | {} |\n",
                    r.name,
                    secs(m.rise_time_s),
                    pct(m.overshoot_pct),
                    secs(m.settling_time_s),
                    m.steady_state_error_rad.to_degrees(),
                    m.rms_error_rad.to_degrees(),
                    r.note
                )
            }
            None => md += &format!("| {} | - | - | - | - | - | {} |\n", r.name, r.note),
        }
    }
    md
}

pub fn run(args: &ReproduceArgs) -> Result<String, String> {
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let af = Airframe::quad_plus();
    let mut figures = Vec::new();
    for axis in [Axis::Roll, Axis::Pitch, Axis::Yaw] {
        figures.push(thesis_step(&af, axis.index(), &args.out)?);
    }
    figures.push(thesis_tvlqr(&af, &args.out)?);
    figures.extend(doc001(&args.out, &DOC001[0], [3, 4, 5])?);
    figures.extend(doc001(&args.out, &DOC001[1], [6, 7, 8])?);
    let rows = layers(&af, args.firmware.as_deref())?;
    let layers_file = layers_figure(&rows, &args.out)?;
    let md = report_md(&figures, &rows, &layers_file);
    let v = json!({
        "figures": figures.iter().map(|f| json!({"id": f.id, "title": f.title, "file": f.file,
            "columns": f.columns,
            "table": f.lines.iter().map(|l| json!({"quantity": l.quantity, "document": l.document, "ours": l.ours}))
                .collect::<Vec<_>>(),
            "corrections": f.corrections, "data": f.data})).collect::<Vec<_>>(),
        "layers": rows.iter().map(|r| json!({"layer": r.name, "metrics": r.metrics.as_ref().map(metrics_json),
            "note": r.note})).collect::<Vec<_>>(),
        "layers_file": layers_file,
    });
    let text = serde_json::to_string_pretty(&v).expect("json") + "\n";
    write_atomic(&args.out.join("report.md"), &md)?;
    write_atomic(&args.out.join("report.json"), &text)?;
    Ok(if args.json { text } else { md })
}
