//! `fc-sitl design --airframe quad-tilt --controller scheduled-lqr`: the nine
//! equilibria of document 001's Table 1, their discrete LQR gains, and the
//! 10 deg steps of phi and theta each predicts from its equilibrium.

use super::design::{margins_json, margins_line, prediction_json};
use super::fly_tilt::TiltWeights;
use common::design::margins::{Margins, channel_margins};
use common::design::predict::{StepMetrics, state_feedback_step, step_metrics};
use common::design::scheduled::{BRYSON_SPANS, DesignPoint, ScheduledGain, Weights, design4, design5};
use common::design::trim::{RHO1, table_1};
use common::matrix::Mat;
use common::plant::tiltrotor::{TILT_FIELDS, TiltAirframe};
use serde_json::{Value, json};

fn mat_json<const R: usize, const C: usize>(m: &Mat<f64, R, C>) -> Value {
    json!(m.to_rows().iter().map(|row| row.to_vec()).collect::<Vec<_>>())
}

fn source_json(s: &common::airframe::Source) -> Value {
    match s {
        common::airframe::Source::Document(w) => json!({"document": w}),
        common::airframe::Source::Assumed(w) => json!({"assumed": w}),
    }
}

/// The 10 deg steps of phi and theta (the last two states) from the
/// equilibrium, on the design's own model closed by its gain, over 10 s
/// (the document's weights leave a pole near -1 rad/s).
fn predicted_steps<const N: usize>(g: &ScheduledGain<N>, ts: f64) -> [StepMetrics; 2] {
    let step = 10f64.to_radians();
    core::array::from_fn(|a| {
        let i = N - 2 + a;
        let x_ref = Mat::from_fn(|r, _| if r == i { step } else { 0.0 });
        let x = state_feedback_step(&g.ad, &g.bd, &g.k, &x_ref, (10.0 / ts) as usize);
        let y: Vec<f64> = x.iter().map(|x| x[(i, 0)]).collect();
        step_metrics(&y, ts, step)
    })
}

/// What the tilt quad's margins include: its rotors follow their command
/// at once (the document's quasi-static rotors).
const ROTOR_LOOP: &str =
    "one sample of computation delay; loop at a time at one rotor's command, the other three closed";

/// Each rotor's loop-at-a-time margins of design `g`.
fn rotor_margins<const N: usize>(g: &ScheduledGain<N>, ts: f64) -> Result<[Margins; 4], String> {
    channel_margins(&g.ad, &g.bd, &g.k, ts).map_err(|e| format!("margins: {e}"))
}

/// The rotor whose loop has the least gain margin, and its margins.
fn worst(m: &[Margins; 4]) -> (usize, Margins) {
    let gm = |j: usize| m[j].gain_margin_db.unwrap_or(f64::INFINITY);
    let j = (0..4).min_by(|&a, &b| gm(a).total_cmp(&gm(b))).expect("four rotors");
    (j, m[j])
}

fn step_text(m: &StepMetrics) -> String {
    let s = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2} s"));
    format!("rise {}, overshoot {:.1} %, settling {}", s(m.rise_time_s), m.overshoot_pct, s(m.settling_time_s))
}

/// Both weight sets, each with the 10 deg steps its five-state design
/// predicts at hover (set 5).
fn weight_sets(af: &TiltAirframe) -> Result<Value, String> {
    let trims = table_1(af, RHO1).map_err(|e| format!("trim: {e}"))?;
    let hover = DesignPoint::from(&trims[4]);
    let mut sets = Vec::new();
    for ws in [TiltWeights::Document, TiltWeights::Bryson] {
        let w: Weights = ws.weights(af)?;
        let g = design5(af, hover, &w).map_err(|e| format!("LQR at hover: {e}"))?;
        let steps = predicted_steps(&g, af.sample_time_s);
        let mut v = json!({
            "name": w.name,
            "q_diag": w.q_diag,
            "r_diag": w.r_diag,
            "predicted_step_at_hover": {"phi": prediction_json(&steps[0]), "theta": prediction_json(&steps[1])},
        });
        if ws == TiltWeights::Bryson {
            let s = BRYSON_SPANS;
            v["spans"] = json!({
                "rate_rad_s": s.rate_rad_s,
                "yaw_rate_rad_s": s.yaw_rate_rad_s,
                "angle_rad": s.angle_rad,
                "rotor_speed_rad_s": af.rotor_speed_max_rad_s - af.hover_rotor_speed_rad_s(),
            });
        }
        sets.push(v);
    }
    Ok(json!(sets))
}

/// The equilibria and gains as JSON and as text.
pub fn run(json_out: bool, five_state: bool, weights: TiltWeights) -> Result<String, String> {
    let af = TiltAirframe::quad_tilt();
    let w = weights.weights(&af)?;
    let ts = af.sample_time_s;
    let trims = table_1(&af, RHO1).map_err(|e| format!("trim: {e}"))?;
    let mut rows = Vec::new();
    let mut text = format!(
        "quad-tilt, scheduled LQR (document 001): Ts = {} s, {} weights Q = diag [{}], R = diag [{}], rho1 = {RHO1:e}\n\
         angles in the document's frame (z up; theta > 0 nose down); u = Omega_0 - K (x - x_ref), \
         x = {}\n",
        af.sample_time_s,
        w.name,
        w.q_diag.map(|q| format!("{q:.4e}")).join(" "),
        w.r_diag.map(|r| format!("{r:.4e}")).join(" "),
        if five_state { "[p q r phi theta]" } else { "[p q phi theta]" }
    );
    for (j, t) in trims.iter().enumerate() {
        let gain = |k: Value, ad: Value, bd: Value| json!({"k": k, "ad": ad, "bd": bd});
        let (g, k_text, steps, margins) = if five_state {
            let g: ScheduledGain<5> =
                design5(&af, DesignPoint::from(t), &w).map_err(|e| format!("LQR {}: {e}", j + 1))?;
            (
                gain(mat_json(&g.k), mat_json(&g.ad), mat_json(&g.bd)),
                format!("{:.3?}", g.k.to_rows()),
                predicted_steps(&g, ts),
                rotor_margins(&g, ts)?,
            )
        } else {
            let g: ScheduledGain<4> =
                design4(&af, DesignPoint::from(t), &w).map_err(|e| format!("LQR {}: {e}", j + 1))?;
            (
                gain(mat_json(&g.k), mat_json(&g.ad), mat_json(&g.bd)),
                format!("{:.3?}", g.k.to_rows()),
                predicted_steps(&g, ts),
                rotor_margins(&g, ts)?,
            )
        };
        let (least, least_m) = worst(&margins);
        rows.push(json!({
            "index": j + 1,
            "theta0_deg": t.theta0_rad.to_degrees(),
            "phi0_deg": t.phi0_rad.to_degrees(),
            "rotor_speed_rad_s": t.rotor_speed_rad_s,
            "tilt_deg": t.tilt_rad.map(f64::to_degrees),
            "cost": t.cost,
            "balance_residual": t.residual,
            "lqr": g,
            "predicted_step": {"phi": prediction_json(&steps[0]), "theta": prediction_json(&steps[1])},
            "margins": margins.iter().enumerate()
                .map(|(i, m)| json!({"rotor": i + 1, "margins": margins_json(m, ROTOR_LOOP)}))
                .collect::<Vec<_>>(),
        }));
        text += &format!(
            "{}: theta0 {:>4.0} phi0 {:>4.0}  Omega0 [{}] rad/s  alpha0 [{}] deg  J = {:.5e}\n   K = {k_text}\n   \
             10 deg step predicted (design model): phi {}, theta {}\n   \
             margins (one sample of delay, loop at a time), rotor {} (the least gain margin): {}\n",
            j + 1,
            t.theta0_rad.to_degrees(),
            t.phi0_rad.to_degrees(),
            t.rotor_speed_rad_s.iter().map(|w| format!("{w:7.2}")).collect::<Vec<_>>().join(" "),
            t.tilt_rad.iter().map(|a| format!("{:6.2}", a.to_degrees())).collect::<Vec<_>>().join(" "),
            t.cost,
            step_text(&steps[0]),
            step_text(&steps[1]),
            least + 1,
            margins_line(&least_m),
        );
    }
    if !json_out {
        return Ok(text);
    }
    let fields: Vec<Value> = TILT_FIELDS
        .iter()
        .map(|f| json!({"key": f.key, "value": (f.get)(&af), "unit": f.unit, "source": source_json(&f.source)}))
        .collect();
    let out = json!({
        "airframe": "quad-tilt",
        "controller": "scheduled-lqr",
        "frame": "document 001's body frame, z up (theta > 0 nose down); u = Omega_0 - K (x - x_ref)",
        "state": if five_state { json!(["p", "q", "r", "phi", "theta"]) } else { json!(["p", "q", "phi", "theta"]) },
        "sample_time_s": af.sample_time_s,
        "weights": w.name,
        "q_diag": w.q_diag,
        "r_diag": w.r_diag,
        "weight_sets": weight_sets(&af)?,
        "rho1": RHO1,
        "parameters": fields,
        "equilibria": rows,
    });
    Ok(serde_json::to_string_pretty(&out).expect("json") + "\n")
}
