//! The vehicle's rotational model from its own flight records (`fc-sitl
//! identify`, gcs's `POST /api/v1/records/{id}/identify`): per axis the control effectiveness (angular
//! acceleration per unit input, so the inertia, `l / I` or `1 / I`), the
//! motors' time constant and any pure delay, each with a 95 % interval and
//! the fit's residual.
//!
//! Method: equation error on the sampled model, with a prefilter. Over one
//! sample the body rate changes by `g Ts m_k + c Ts`, where `m_k` is the
//! mean over the sample of the input the motors apply: the recorded command
//! `u`, `d` samples late, through a first-order lag of time constant `T`
//! (integrated exactly over the held sample), and `c` a constant torque.
//! The same low-pass filter on both sides keeps the rate noise (MPU-6050,
//! estimator) out of the difference without biasing the fit, since a linear
//! filter commutes with the model. For each `(T, d)` on a grid the fit in
//! `(g, c)` is linear least squares; the pair with the least residual wins.
//! On yaw the regression has a second input: a rotor spun up or down pushes
//! the body back by its inertia times its acceleration, a torque on the
//! change of the applied input, larger than the drag torque above 0.5 Hz.
//! The interval of `g` is the regression's, with the residuals' serial
//! correlation counted (an AR(1) correction of the sample count); that of
//! `T` the range where the residual stays within the chi-square bound of
//! its minimum (a profile). Both are statistical: they shrink with the
//! noise, not with what the model leaves out (on yaw, about 2 %). The records may be any flights that move the
//! axis: the excitation scenarios (`chirp-roll`, ...) and gcs's excitation
//! records are made for it.

use crate::airframe::Airframe;
use crate::matrix::Mat;
use crate::mixer::Mixer;
use crate::record::RecordSample;

/// The motors' time constants tried [s].
const LAG_GRID_S: (f64, f64, f64) = (0.002, 0.2, 0.001);
/// Pure delays tried [samples].
const MAX_DELAY_SAMPLES: usize = 3;
/// The prefilter's corner [Hz] (two first-order sections): above the
/// excitation's band, below the noise.
const PREFILTER_HZ: f64 = 8.0;
/// An axis is identified from the records whose setpoint on it moves at
/// least this much (RMS, rad: 0.5 deg): a record of another axis carries
/// only noise on it.
const MIN_SETPOINT_RMS_RAD: f64 = 0.5 * core::f64::consts::PI / 180.0;
/// 95 % of chi-square with one degree of freedom.
const CHI2_95: f64 = 3.841;

/// An estimate and its 95 % interval `[low, high]`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub value: f64,
    pub low: f64,
    pub high: f64,
}

/// One axis identified.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AxisModel {
    /// 0 roll, 1 pitch, 2 yaw.
    pub axis: usize,
    /// Angular acceleration per unit input [rad/s^2 per N, or per N m on yaw].
    pub input_gain: Estimate,
    pub inertia_kg_m2: Estimate,
    pub motor_time_constant_s: Estimate,
    pub delay_s: f64,
    /// Residual over the filtered rate change, RMS to RMS (1 - R^2, rooted).
    pub residual: f64,
    pub samples: usize,
}

/// The fit laid over what it fits, on one axis: the filtered angular
/// acceleration measured and the model's, over the first record that moves
/// the axis (at most [`FIT_POINTS`] points).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AxisFit {
    pub axis: usize,
    /// From the start of the record's run of usable samples.
    pub time_s: Vec<f64>,
    pub measured_rad_s2: Vec<f64>,
    pub model_rad_s2: Vec<f64>,
}

/// The most points an [`AxisFit`] carries (a plot's worth).
pub const FIT_POINTS: usize = 500;

/// One record's signals on one axis.
struct Series {
    u: Vec<f64>,
    rate: Vec<f64>,
}

/// Two first-order low-pass sections at `hz`, from rest.
fn prefilter(x: &[f64], dt: f64, hz: f64) -> Vec<f64> {
    let a = (-2.0 * core::f64::consts::PI * hz * dt).exp();
    let mut out = x.to_vec();
    for _ in 0..2 {
        let mut y = 0.0;
        for v in out.iter_mut() {
            y = a * y + (1.0 - a) * *v;
            *v = y;
        }
    }
    out
}

/// The input the motors apply, `u` delayed by `d` through the lag `tau`
/// and held over each sample (exact): its mean over each sample, and its
/// change over it.
fn applied(u: &[f64], dt: f64, tau: f64, d: usize) -> (Vec<f64>, Vec<f64>) {
    let a = (-dt / tau).exp();
    let frac = tau / dt * (1.0 - a);
    let mut state = 0.0;
    let (mut mean, mut change) = (Vec::with_capacity(u.len()), Vec::with_capacity(u.len()));
    for k in 0..u.len() {
        let cmd = if k >= d { u[k - d] } else { 0.0 };
        mean.push(cmd + (state - cmd) * frac);
        let next = cmd + (state - cmd) * a;
        change.push(next - state);
        state = next;
    }
    (mean, change)
}

/// A least-squares fit of `y = g x + h z + c` (`h = 0` without `z`).
struct Fit {
    g: f64,
    /// The variance factor of `g`: `[(X^T X)^-1]_gg`.
    g_var: f64,
    ssr: f64,
    residuals: Vec<f64>,
}

/// Least squares over the records' samples, each `(x, z)` regressor row
/// with its `y`.
fn fit(rows: &[(f64, f64)], ys: &[f64], with_z: bool) -> Option<Fit> {
    let reg = |r: &(f64, f64)| [r.0, if with_z { r.1 } else { 0.0 }, 1.0];
    let mut xtx = Mat::<f64, 3, 3>::zeros();
    let mut xty = Mat::<f64, 3, 1>::zeros();
    for (r, y) in rows.iter().zip(ys) {
        let v = reg(r);
        for i in 0..3 {
            xty[(i, 0)] += v[i] * y;
            for j in 0..3 {
                xtx[(i, j)] += v[i] * v[j];
            }
        }
    }
    if !with_z {
        xtx[(1, 1)] = 1.0;
    }
    if rows.len() < 10 {
        return None;
    }
    let inv = xtx.inverse().ok()?;
    let beta = inv * xty;
    let residuals: Vec<f64> = rows
        .iter()
        .zip(ys)
        .map(|(r, y)| {
            let v = reg(r);
            y - (beta[(0, 0)] * v[0] + beta[(1, 0)] * v[1] + beta[(2, 0)] * v[2])
        })
        .collect();
    let ssr = residuals.iter().map(|r| r * r).sum();
    Some(Fit { g: beta[(0, 0)], g_var: inv[(0, 0)], ssr, residuals })
}

/// The samples' worth of independent information in `res`: `n (1 - rho) /
/// (1 + rho)` with `rho` the lag-one autocorrelation.
fn effective_count(res: &[f64]) -> f64 {
    let n = res.len() as f64;
    let var: f64 = res.iter().map(|r| r * r).sum();
    let cov: f64 = res.windows(2).map(|w| w[0] * w[1]).sum();
    let rho = if var > 0.0 { (cov / var).clamp(0.0, 0.99) } else { 0.0 };
    (n * (1.0 - rho) / (1.0 + rho)).max(3.0)
}

/// Identify one axis from `series`; `lever` turns the input gain into an
/// inertia (`l` on roll and pitch, 1 on yaw).
fn identify_axis(axis: usize, series: &[Series], dt: f64, lever: f64) -> Result<(AxisModel, AxisFit), String> {
    let name = ["roll", "pitch", "yaw"][axis];
    if series.is_empty() {
        return Err(format!("{name}: no record moves this axis (fly chirp-{name} or doublet-{name})"));
    }
    // Filtered rate changes, sample k to k+1.
    let ys: Vec<Vec<f64>> = series
        .iter()
        .map(|s| {
            let diff: Vec<f64> = s.rate.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
            prefilter(&diff, dt, PREFILTER_HZ)
        })
        .collect();
    let y: Vec<f64> = ys.concat();
    // Yaw: a rotor spun up or down pushes the body back by its inertia
    // times its acceleration, a torque on the change of the applied input.
    let with_z = axis == 2;
    let regress = |tau: f64, d: usize| {
        let mut rows = Vec::with_capacity(y.len());
        for s in series {
            let (mean, change) = applied(&s.u, dt, tau, d);
            let m = prefilter(&mean[..mean.len() - 1], dt, PREFILTER_HZ);
            let c: Vec<f64> = change[..change.len() - 1].iter().map(|v| v / dt).collect();
            let c = prefilter(&c, dt, PREFILTER_HZ);
            rows.extend(m.into_iter().zip(c));
        }
        fit(&rows, &y, with_z)
    };
    let (lo, hi, step) = LAG_GRID_S;
    let taus: Vec<f64> = (0..).map(|i| lo + i as f64 * step).take_while(|t| *t <= hi + 1e-12).collect();
    // The residual at every (delay, lag) of the grid; the least wins, and
    // its delay's row is the lag's profile.
    let grid: Vec<Vec<f64>> = (0..=MAX_DELAY_SAMPLES)
        .map(|d| taus.iter().map(|&t| regress(t, d).map_or(f64::INFINITY, |f| f.ssr)).collect())
        .collect();
    let (d, i) = (0..grid.len())
        .flat_map(|d| (0..taus.len()).map(move |i| (d, i)))
        .filter(|&(d, i)| grid[d][i].is_finite())
        .min_by(|a, b| grid[a.0][a.1].total_cmp(&grid[b.0][b.1]))
        .ok_or_else(|| format!("{name}: the input does not move (nothing to fit)"))?;
    let (tau, profile) = (taus[i], &grid[d]);
    let Fit { g, g_var, ssr, residuals: res } = regress(tau, d).ok_or_else(|| format!("{name}: the fit failed"))?;
    let n_eff = effective_count(&res);
    let sigma2 = ssr / (n_eff - 3.0).max(1.0);
    let se_g = (sigma2 * g_var * res.len() as f64 / n_eff).sqrt();
    let bound = ssr * (1.0 + CHI2_95 / n_eff);
    let within: Vec<f64> = taus.iter().zip(profile).filter(|(_, s)| **s <= bound).map(|(t, _)| *t).collect();
    // At least the grid's own resolution.
    let half_step = 0.5 * LAG_GRID_S.2;
    let (t_lo, t_hi) =
        (within.first().copied().unwrap_or(tau) - half_step, within.last().copied().unwrap_or(tau) + half_step);
    let g_est = Estimate { value: g, low: g - 1.96 * se_g, high: g + 1.96 * se_g };
    if !(g_est.low > 0.0) {
        return Err(format!("{name}: the input's effect is not told apart from zero (gain {g:.3e} +- {se_g:.1e})"));
    }
    let y_ss: f64 = y.iter().map(|y| y * y).sum();
    let first = ys[0].len();
    let every = first.div_ceil(FIT_POINTS).max(1);
    let fit = AxisFit {
        axis,
        time_s: (0..first).step_by(every).map(|k| k as f64 * dt).collect(),
        measured_rad_s2: y[..first].iter().step_by(every).copied().collect(),
        model_rad_s2: y[..first].iter().zip(&res).step_by(every).map(|(y, r)| y - r).collect(),
    };
    let model = AxisModel {
        axis,
        input_gain: g_est,
        inertia_kg_m2: Estimate { value: lever / g, low: lever / g_est.high, high: lever / g_est.low },
        motor_time_constant_s: Estimate { value: tau, low: t_lo, high: t_hi },
        delay_s: d as f64 * dt,
        residual: (ssr / y_ss.max(f64::MIN_POSITIVE)).sqrt(),
        samples: res.len(),
    };
    Ok((model, fit))
}

/// The model of every axis from `records` (each a flight record of `af`'s
/// vehicle): the records that move an axis identify it.
pub fn identify(af: &Airframe, records: &[Vec<RecordSample>]) -> Result<[AxisModel; 3], String> {
    identify_with_fits(af, records).map(|(axes, _)| axes)
}

/// [`identify`], and each axis's fit over its measurements.
pub fn identify_with_fits(
    af: &Airframe,
    records: &[Vec<RecordSample>],
) -> Result<([AxisModel; 3], [AxisFit; 3]), String> {
    let dt = af.sample_time_s;
    let mixer =
        Mixer::<f64>::new(af.rotors(), af.yaw_torque_per_thrust_m(), af.rotor_thrust_min_n, af.rotor_thrust_max_n);
    let axes: Vec<(AxisModel, AxisFit)> = (0..3)
        .map(|axis| {
            let moves = |r: &[RecordSample]| {
                let sp: Vec<f64> = r.iter().map(|s| s.setpoint_rad[axis]).filter(|v| v.is_finite()).collect();
                let n = sp.len().max(1) as f64;
                let mean = sp.iter().sum::<f64>() / n;
                (sp.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt() > MIN_SETPOINT_RMS_RAD
            };
            let series: Vec<Series> = records
                .iter()
                .filter(|r| moves(r))
                .map(|r| {
                    let u: Vec<f64> = r.iter().map(|s| input(af, &mixer, s, axis)).collect();
                    let rate: Vec<f64> = r.iter().map(|s| s.rate_frd_rad_s[axis]).collect();
                    // The longest run of samples with both (a ground station's
                    // record may start before the first pulses, or have gaps).
                    let ok: Vec<bool> = u.iter().zip(&rate).map(|(a, b)| a.is_finite() && b.is_finite()).collect();
                    let (mut best, mut start) = ((0, 0), 0);
                    for i in 0..=ok.len() {
                        if i == ok.len() || !ok[i] {
                            if i - start > best.1 - best.0 {
                                best = (start, i);
                            }
                            start = i + 1;
                        }
                    }
                    Series { u: u[best.0..best.1].to_vec(), rate: rate[best.0..best.1].to_vec() }
                })
                .filter(|s| s.u.len() > 50)
                .collect();
            let lever = if axis == 2 { 1.0 } else { af.arm_length_m };
            identify_axis(axis, &series, dt, lever)
        })
        .collect::<Result<_, _>>()?;
    let [(a0, f0), (a1, f1), (a2, f2)]: [(AxisModel, AxisFit); 3] = axes.try_into().expect("three axes");
    Ok(([a0, a1, a2], [f0, f1, f2]))
}

/// A sample's input on `axis`: the law's command where the record has it
/// (`fc-sitl fly`), else what the ESC pulses make through the ESC curve
/// and the mixer (a ground station's record has the pulses, not the law's
/// command; they are the input after the rotors' limits).
fn input(af: &Airframe, mixer: &Mixer<f64>, s: &RecordSample, axis: usize) -> f64 {
    if s.control[axis].is_finite() {
        return s.control[axis];
    }
    let thrust = s.esc_pulse_us.map(|p| af.esc.thrust_n((p - 1000.0) / 1000.0 * af.esc.command_max));
    mixer.unmix(thrust)[axis + 1]
}

/// The rotors' thrust against the ESC map, from the accelerometer: along
/// body z the specific force is the rotors' thrust over the mass (no drag
/// acts there), so any record, hovering or not, gives it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ThrustModel {
    /// The thrust the rotors make over the thrust the ESC map gives for
    /// their pulses, with the model's mass (1: the map is right).
    pub esc_thrust_scale: Estimate,
    /// The normalised collective thrust that holds the vehicle (THR_HOVER);
    /// it needs no mass: the map's thrust fraction times g over the
    /// specific force.
    pub hover_thrust: Estimate,
    pub samples: usize,
}

/// Samples per block of the thrust fit: the interval comes from the
/// spread of the blocks' ratios, which the serial correlation of the
/// motor lag and the accelerometer's hold does not shrink.
const THRUST_BLOCK_SAMPLES: usize = 100;
/// The accelerometer's bias left after calibration [m/s^2] (the sensor
/// model's 1 sigma): a systematic error in the specific force the blocks
/// all share, counted in the thrust fit's interval beside the noise.
const ACCEL_BIAS_M_S2: f64 = 0.05;

/// [`ThrustModel`] from the records' samples that carry both pulses and the
/// accelerometer (`None` when fewer than five blocks do).
pub fn thrust(af: &Airframe, records: &[Vec<RecordSample>]) -> Option<ThrustModel> {
    let map_n = |p: f64| {
        af.esc.thrust_n((p - 1000.0) / 1000.0 * af.esc.command_max).clamp(af.rotor_thrust_min_n, af.rotor_thrust_max_n)
    };
    // (map's total thrust [N], specific force up [m/s^2]) over each block.
    let mut blocks: Vec<(f64, f64)> = Vec::new();
    for r in records {
        let rows: Vec<(f64, f64)> = r
            .iter()
            .filter(|s| s.esc_pulse_us.iter().all(|p| p.is_finite()) && s.accel_frd_m_s2[2].is_finite())
            .map(|s| (s.esc_pulse_us.iter().map(|&p| map_n(p)).sum(), -s.accel_frd_m_s2[2]))
            .collect();
        for b in rows.chunks_exact(THRUST_BLOCK_SAMPLES) {
            let n = b.len() as f64;
            blocks.push((b.iter().map(|x| x.0).sum::<f64>() / n, b.iter().map(|x| x.1).sum::<f64>() / n));
        }
    }
    if blocks.len() < 5 || blocks.iter().any(|b| !(b.0 > 0.0 && b.1 > 0.0)) {
        return None;
    }
    let force = blocks.iter().map(|b| b.1).sum::<f64>() / blocks.len() as f64;
    let estimate = |f: &dyn Fn(&(f64, f64)) -> f64| {
        let v: Vec<f64> = blocks.iter().map(f).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let bias = mean * ACCEL_BIAS_M_S2 / force;
        let half = 1.96 * (sd * sd / n + bias * bias).sqrt();
        Estimate { value: mean, low: mean - half, high: mean + half }
    };
    let collective_max_n = 4.0 * af.rotor_thrust_max_n;
    Some(ThrustModel {
        esc_thrust_scale: estimate(&|b| af.mass_kg * b.1 / b.0),
        hover_thrust: estimate(&|b| af.gravity_m_s2 * b.0 / (b.1 * collective_max_n)),
        samples: blocks.len() * THRUST_BLOCK_SAMPLES,
    })
}

/// The motors' time constant over the axes: the estimates weighed by their
/// intervals (one physical constant, seen three times).
pub fn motor_time_constant(axes: &[AxisModel; 3]) -> Estimate {
    let w: Vec<f64> = axes
        .iter()
        .map(|a| {
            let width = (a.motor_time_constant_s.high - a.motor_time_constant_s.low).max(LAG_GRID_S.2);
            1.0 / (width * width)
        })
        .collect();
    let sum: f64 = w.iter().sum();
    let value = axes.iter().zip(&w).map(|(a, w)| a.motor_time_constant_s.value * w).sum::<f64>() / sum;
    let half = 1.0 / sum.sqrt() / 2.0 * 1.96;
    Estimate { value, low: value - half, high: value + half }
}

/// Everything an identification gives, for a program: the axes, the
/// motors' time constant over them, and the model parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Identified {
    pub axes: [AxisModel; 3],
    pub fits: [AxisFit; 3],
    pub motor_time_constant_s: Estimate,
    /// From the records with the accelerometer's columns.
    pub thrust: Option<ThrustModel>,
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// [`params_file`]'s text.
    pub params_file: String,
    pub method: &'static str,
    /// What the parameters hold that the estimates do not (a bound met).
    pub notes: Vec<String>,
}

/// [`identify`] and what follows from it.
pub fn identified(af: &Airframe, records: &[Vec<RecordSample>]) -> Result<Identified, String> {
    let (axes, fits) = identify_with_fits(af, records)?;
    let thrust = thrust(af, records);
    let parameters = model_parameters(&axes, thrust.as_ref());
    Ok(Identified {
        axes,
        fits,
        motor_time_constant_s: motor_time_constant(&axes),
        thrust,
        parameters: parameters.iter().map(|(n, v)| (n.to_string(), *v)).collect(),
        params_file: params_file(&parameters)?,
        method: METHOD,
        notes: rigid_body(axes.map(|a| a.inertia_kg_m2.value)).1.into_iter().collect(),
    })
}

/// The method, in a line.
pub const METHOD: &str = "equation error on the sampled model (exact ZOH of a first-order motor lag; on yaw the rotors' \
     reaction torque), prefiltered, least squares over a grid of lag and delay; the thrust against the ESC map \
     from the accelerometer's specific force, block means";

/// The model parameters an identification sets, by name and value: the
/// inertias (as the vehicle's ESC map sees them: the torque its mixer
/// allocates over the acceleration it makes), the motor lag and, with the
/// accelerometer, the hover thrust.
pub fn model_parameters(axes: &[AxisModel; 3], thrust: Option<&ThrustModel>) -> Vec<(&'static str, f64)> {
    let (i, _) = rigid_body(axes.map(|a| a.inertia_kg_m2.value));
    let mut out =
        vec![("MDL_IXX", i[0]), ("MDL_IYY", i[1]), ("MDL_IZZ", i[2]), ("MDL_TAU_M", motor_time_constant(axes).value)];
    if let Some(t) = thrust {
        out.push(("THR_HOVER", t.hover_thrust.value));
    }
    out
}

/// The closest inertias a rigid body can have: each at most the sum of the
/// other two. A flat frame's Izz is close to Ixx + Iyy, and the estimate of
/// Izz (about 2 % high: what the model leaves out on yaw) may pass it; it
/// is then held just inside the bound, and the note says so.
pub fn rigid_body(mut i: [f64; 3]) -> ([f64; 3], Option<String>) {
    const INSIDE: f64 = 1.0 - 1e-4;
    let names = ["Ixx", "Iyy", "Izz"];
    for k in 0..3 {
        let others = i[(k + 1) % 3] + i[(k + 2) % 3];
        if i[k] > others * INSIDE {
            let note = format!(
                "{} {:.6} is past a rigid body's bound (the sum of the other two, {:.6}): held at it",
                names[k], i[k], others
            );
            i[k] = others * INSIDE;
            return (i, Some(note));
        }
    }
    (i, None)
}

/// The `.params` text of `parameters`, each value checked as the vehicle
/// checks a PARAM_SET (the file holds nothing the vehicle refuses).
pub fn params_file(parameters: &[(&'static str, f64)]) -> Result<String, String> {
    let mut ps = crate::param::ParamSet::default();
    let mut text =
        String::from("# Vetor: the model identified by fc-sitl identify\n# Vehicle-Id Component-Id Name Value Type\n");
    for &(name, value) in parameters {
        let id = crate::param::find(name).ok_or_else(|| format!("no parameter {name}"))?;
        ps.set(id, value as f32).map_err(|e| format!("{name} = {value}: {e}"))?;
        text += &crate::param::params_file_line(1, 1, name, value as f32, 9);
    }
    crate::param::check_consistency(&ps).map_err(|e| format!("the identified model: {e}"))?;
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sampled_lag_is_exact_for_a_held_step() {
        // A unit step held from sample 0 through a 30 ms lag: the mean over
        // sample k is 1 - (tau/dt)(1 - a) a^k.
        let (dt, tau) = (0.01, 0.03);
        let (m, _) = applied(&[1.0; 5], dt, tau, 0);
        let a = (-dt / tau).exp();
        for (k, v) in m.iter().enumerate() {
            let want = 1.0 - tau / dt * (1.0 - a) * a.powi(k as i32);
            assert!((v - want).abs() < 1e-12, "{k}: {v} vs {want}");
        }
        // A delay of two samples shifts it.
        let (d, _) = applied(&[1.0; 5], dt, tau, 2);
        assert_eq!((d[0], d[1]), (0.0, 0.0));
        assert!((d[2] - m[0]).abs() < 1e-12);
    }

    #[test]
    fn a_noise_free_lagged_double_integrator_is_recovered_exactly() {
        let (dt, tau, g) = (0.01, 0.05, 16.6);
        let u: Vec<f64> = (0..800).map(|k| (k as f64 * 0.07).sin() + 0.5 * (k as f64 * 0.23).sin()).collect();
        let (m, _) = applied(&u, dt, tau, 1);
        let mut rate = vec![0.0];
        for k in 0..u.len() - 1 {
            rate.push(rate[k] + g * dt * m[k]);
        }
        let (a, fit) = identify_axis(0, &[Series { u, rate }], dt, 0.29).unwrap();
        // The fit lies on what it fits.
        assert!(fit.time_s.len() <= FIT_POINTS && fit.time_s.len() == fit.model_rad_s2.len());
        for (m, f) in fit.measured_rad_s2.iter().zip(&fit.model_rad_s2) {
            assert!((m - f).abs() < 1e-6 * g, "{m} vs {f}");
        }
        assert!((a.input_gain.value - g).abs() < 1e-6 * g, "{a:?}");
        assert!((a.motor_time_constant_s.value - tau).abs() < 1e-9 && a.delay_s == dt, "{a:?}");
        assert!((a.inertia_kg_m2.value - 0.29 / g).abs() < 1e-9);
        assert!(a.residual < 1e-6);
        // Inertias past a rigid body's bound are held at it, and said so.
        let (i, note) = rigid_body([0.0175, 0.0182, 0.0364]);
        assert!(i[2] <= i[0] + i[1] && (i[2] - 0.0357).abs() < 1e-5, "{i:?}");
        assert!(note.unwrap().contains("Izz 0.036400"));
        assert_eq!(rigid_body([0.02, 0.02, 0.03]), ([0.02, 0.02, 0.03], None));
        // A record that does not move the axis identifies nothing, and says so.
        let e = identify_axis(1, &[], dt, 0.29).unwrap_err();
        assert!(e.contains("chirp-pitch"), "{e}");
    }
}
