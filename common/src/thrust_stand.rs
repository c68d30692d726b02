//! A thrust stand's table (`fc-sitl identify --thrust-stand`): one motor
//! run at a series of ESC pulses (MAV_CMD_DO_MOTOR_TEST), its thrust and
//! reaction torque read at each, and optionally its speed. From it the ESC
//! curve (eq. 3.36: thrust against `x = pulse - 1000 us`, the thesis's
//! Figs 9-10), the yaw torque per thrust `d/b` the mixer allocates with
//! and, with the speed, the thrust and drag coefficients `b` and `d`; each
//! with a 95 % interval from the regression.

use crate::airframe::Airframe;
use crate::identify::Estimate;
use crate::matrix::Mat;

/// The columns of a table, with units; `speed_rad_s` may be left out.
pub const HEADER: &str = "pulse_us,thrust_n,torque_n_m,speed_rad_s";

/// One reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StandRow {
    pub pulse_us: f64,
    pub thrust_n: f64,
    pub torque_n_m: f64,
    /// NaN where not measured.
    pub speed_rad_s: f64,
}

/// What a table gives.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StandFit {
    /// Thrust [N] = a2 x^2 + a1 x + a0 over `x` in us above 1000.
    pub esc_a2_n: Estimate,
    pub esc_a1_n: Estimate,
    pub esc_a0_n: Estimate,
    /// The curve at full command (x = 1000 us).
    pub rotor_thrust_max_n: f64,
    /// RMS of the thrust residual [N].
    pub thrust_residual_n: f64,
    /// d/b [m]: the reaction torque per unit of thrust.
    pub yaw_per_thrust_m: Estimate,
    /// b and d, from the speed column where every row has it.
    pub thrust_coeff_n_s2_rad2: Option<Estimate>,
    pub drag_coeff_n_m_s2_rad2: Option<Estimate>,
    pub rows: usize,
}

/// Read a table: a header naming the columns (any order, [`HEADER`]'s
/// names, `speed_rad_s` optional), then one reading per line.
pub fn from_csv(text: &str) -> Result<Vec<StandRow>, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let head: Vec<&str> = lines.next().ok_or("empty table")?.split(',').map(str::trim).collect();
    let col = |name: &str| head.iter().position(|h| *h == name);
    let (p, t, q) = match (col("pulse_us"), col("thrust_n"), col("torque_n_m")) {
        (Some(p), Some(t), Some(q)) => (p, t, q),
        _ => return Err(format!("the header must name pulse_us, thrust_n and torque_n_m (got: {})", head.join(","))),
    };
    if let Some(h) = head.iter().find(|h| !HEADER.split(',').any(|k| k == **h)) {
        return Err(format!("unknown column '{h}' (known: {HEADER})"));
    }
    let w = col("speed_rad_s");
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != head.len() {
            return Err(format!("row {}: {} cells, the header has {}", n + 1, cells.len(), head.len()));
        }
        let num = |i: usize| -> Result<f64, String> {
            let v: f64 = cells[i].parse().map_err(|e| format!("row {}, {}: '{}': {e}", n + 1, head[i], cells[i]))?;
            if v.is_finite() { Ok(v) } else { Err(format!("row {}, {}: not finite", n + 1, head[i])) }
        };
        let row = StandRow {
            pulse_us: num(p)?,
            thrust_n: num(t)?,
            torque_n_m: num(q)?,
            speed_rad_s: w.map(num).transpose()?.unwrap_or(f64::NAN),
        };
        if !(1000.0..=2000.0).contains(&row.pulse_us) {
            return Err(format!("row {}: pulse {} us outside 1000..2000", n + 1, row.pulse_us));
        }
        if row.thrust_n < 0.0 || row.speed_rad_s < 0.0 {
            return Err(format!("row {}: thrust and speed are not negative on a stand", n + 1));
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Least squares `y = X beta` with the 95 % half-widths of `beta`.
fn regress<const N: usize>(xs: &[[f64; N]], ys: &[f64]) -> Option<([f64; N], [f64; N], f64)> {
    let mut xtx = Mat::<f64, N, N>::zeros();
    let mut xty = Mat::<f64, N, 1>::zeros();
    for (x, y) in xs.iter().zip(ys) {
        for i in 0..N {
            xty[(i, 0)] += x[i] * y;
            for j in 0..N {
                xtx[(i, j)] += x[i] * x[j];
            }
        }
    }
    let inv = xtx.inverse().ok()?;
    let beta = inv * xty;
    let b: [f64; N] = core::array::from_fn(|i| beta[(i, 0)]);
    let ssr: f64 = xs.iter().zip(ys).map(|(x, y)| (y - (0..N).map(|i| b[i] * x[i]).sum::<f64>()).powi(2)).sum();
    let dof = xs.len().checked_sub(N).filter(|d| *d > 0)? as f64;
    let s2 = ssr / dof;
    Some((b, core::array::from_fn(|i| 1.96 * (s2 * inv[(i, i)]).sqrt()), (ssr / xs.len() as f64).sqrt()))
}

fn estimate(value: f64, half: f64) -> Estimate {
    Estimate { value, low: value - half, high: value + half }
}

/// The magnitude of a reaction torque's coefficient: its sign is only the
/// rotor's direction.
fn magnitude(e: Estimate) -> Estimate {
    if e.value < 0.0 { Estimate { value: -e.value, low: -e.high, high: -e.low } } else { e }
}

/// Fit a table (at least four readings above 1000 us).
pub fn fit(rows: &[StandRow]) -> Result<StandFit, String> {
    let spinning: Vec<&StandRow> = rows.iter().filter(|r| r.pulse_us > 1000.0).collect();
    if spinning.len() < 4 {
        return Err(format!(
            "{} readings above 1000 us: at least 4 fit the curve's three coefficients",
            spinning.len()
        ));
    }
    let xs: Vec<[f64; 3]> = spinning
        .iter()
        .map(|r| {
            let x = r.pulse_us - 1000.0;
            [x * x, x, 1.0]
        })
        .collect();
    let ts: Vec<f64> = spinning.iter().map(|r| r.thrust_n).collect();
    let (c, h, residual) = regress(&xs, &ts).ok_or("the pulses do not span a curve (too few distinct values)")?;
    let curve = |x: f64| (c[0] * x + c[1]) * x + c[2];
    let ratio: Vec<[f64; 1]> = spinning.iter().map(|r| [r.thrust_n]).collect();
    let qs: Vec<f64> = spinning.iter().map(|r| r.torque_n_m).collect();
    let (r, rh, _) = regress(&ratio, &qs).ok_or("no thrust to relate the torque to")?;
    let (b, d) = if spinning.iter().all(|r| r.speed_rad_s.is_finite()) {
        let w2: Vec<[f64; 1]> = spinning.iter().map(|r| [r.speed_rad_s * r.speed_rad_s]).collect();
        let b = regress(&w2, &ts).map(|(b, h, _)| estimate(b[0], h[0]));
        let d = regress(&w2, &qs).map(|(d, h, _)| estimate(d[0], h[0]));
        (b, d)
    } else {
        (None, None)
    };
    let fit = StandFit {
        esc_a2_n: estimate(c[0], h[0]),
        esc_a1_n: estimate(c[1], h[1]),
        esc_a0_n: estimate(c[2], h[2]),
        rotor_thrust_max_n: curve(1000.0),
        thrust_residual_n: residual,
        yaw_per_thrust_m: magnitude(estimate(r[0], rh[0])),
        thrust_coeff_n_s2_rad2: b,
        drag_coeff_n_m_s2_rad2: d.map(magnitude),
        rows: spinning.len(),
    };
    if !(1000.0 * 1000.0 * fit.esc_a2_n.value + 1000.0 * fit.esc_a1_n.value > 0.0 && fit.rotor_thrust_max_n > 0.0) {
        return Err("the thrust does not grow with the pulse: is the thrust column the motor's?".into());
    }
    Ok(fit)
}

impl StandFit {
    /// `af` with this ESC curve, thrust limit and rotor coefficients (`d`
    /// from d/b and `b` where the table has no speed), checked as an
    /// airframe file is.
    pub fn airframe(&self, af: &Airframe) -> Result<Airframe, String> {
        let mut out = *af;
        out.esc.a2 = self.esc_a2_n.value;
        out.esc.a1 = self.esc_a1_n.value;
        out.esc.a0 = self.esc_a0_n.value;
        out.rotor_thrust_max_n = self.rotor_thrust_max_n;
        if let Some(b) = self.thrust_coeff_n_s2_rad2 {
            out.thrust_coeff_n_s2_rad2 = b.value;
        }
        out.drag_coeff_n_m_s2_rad2 = match self.drag_coeff_n_m_s2_rad2 {
            Some(d) => d.value,
            None => self.yaw_per_thrust_m.value * out.thrust_coeff_n_s2_rad2,
        };
        out.validate().map_err(|e| format!("the fitted airframe: {e}"))?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_of_the_documents_curve_fits_back_to_it_and_bad_tables_say_why() {
        let af = Airframe::quad_plus();
        let d_over_b = af.drag_coeff_n_m_s2_rad2 / af.thrust_coeff_n_s2_rad2;
        let mut text = String::from("pulse_us,thrust_n,torque_n_m\n1000,0,0\n");
        for p in (1100..=2000).step_by(100) {
            let t = af.esc.thrust_n((p - 1000) as f64);
            text += &format!("{p},{t},{}\n", -d_over_b * t);
        }
        let fit = fit(&from_csv(&text).unwrap()).unwrap();
        assert!((fit.esc_a2_n.value - af.esc.a2).abs() < 1e-9 && (fit.esc_a0_n.value - af.esc.a0).abs() < 1e-6);
        assert!((fit.yaw_per_thrust_m.value - d_over_b).abs() < 1e-9, "the torque's sign is the rotor's direction");
        assert!(fit.thrust_coeff_n_s2_rad2.is_none());
        assert_eq!(fit.rows, 10);
        let back = fit.airframe(&af).unwrap();
        assert!((back.drag_coeff_n_m_s2_rad2 - af.drag_coeff_n_m_s2_rad2).abs() < 1e-12);
        for (bad, why) in [
            ("pulse_us,thrust_n\n1100,1\n", "torque_n_m"),
            ("pulse_us,thrust_n,torque_n_m,rpm\n", "unknown column 'rpm'"),
            ("pulse_us,thrust_n,torque_n_m\n1100,1\n", "2 cells"),
            ("pulse_us,thrust_n,torque_n_m\n2500,1,0\n", "outside 1000..2000"),
            ("pulse_us,thrust_n,torque_n_m\n1100,NaN,0\n", "not finite"),
            ("pulse_us,thrust_n,torque_n_m\n1100,-1,0\n", "not negative"),
        ] {
            let e = from_csv(bad).unwrap_err();
            assert!(e.contains(why), "{bad:?}: {e}");
        }
        let few = from_csv("pulse_us,thrust_n,torque_n_m\n1100,1,0\n1200,2,0\n").unwrap();
        assert!(super::fit(&few).unwrap_err().contains("at least 4"));
    }
}
