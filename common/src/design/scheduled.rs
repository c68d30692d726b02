//! The gain-scheduled LQR of document 001: at each equilibrium, the model
//! linearised in `x = [p q phi theta]` and `u = Omega` (eqs 22-28, with
//! model.md item 4's corrections), discretised by ZOH (eq 29, Ts = 10 ms) and
//! closed by a discrete LQR (Q = 1e5 I4, R = I4). The law is
//! `Omega = Omega_0j - K_j (x - x_ref)`, `alpha = alpha_0j` (model.md item 6).
//!
//! Also the five-state design the document lacks, `x = [p q r phi theta]`:
//! with yaw rate in the loop, so that `r` does not drift (model.md item 5).
//!
//! Angles are the document's (z-up body; see [`crate::design::trim`]).

use super::DesignError;
use super::riccati::dlqr;
use super::zoh::zoh;
use crate::matrix::Mat;
use crate::plant::tiltrotor::TiltAirframe;

/// One equilibrium (from [`crate::design::trim`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignPoint {
    pub theta0_rad: f64,
    pub phi0_rad: f64,
    pub rotor_speed_rad_s: [f64; 4],
    pub tilt_rad: [f64; 4],
}

/// Diagonal LQR weights: on `x = [p q r phi theta]` (the four-state design
/// drops `r`) and on the four rotor speeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    pub name: &'static str,
    pub q_diag: [f64; 5],
    pub r_diag: [f64; 4],
}

/// The document's weights, `Q = 1e5 I`, `R = I`. Rates weigh as much as
/// angles, so the angle loop closes at about `sqrt(Q_angle / Q_rate)`
/// = 1 rad/s: the slow pole that leaves a 10 deg step unsettled after 9 s.
pub const DOCUMENT_WEIGHTS: Weights = Weights { name: "document", q_diag: [1e5; 5], r_diag: [1.0; 4] };

/// Bryson's rule ([`super::bryson`]) on this airframe's ranges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltSpans {
    /// Body rates (p, q), yaw rate, attitude error [rad/s, rad/s, rad].
    pub rate_rad_s: f64,
    pub yaw_rate_rad_s: f64,
    pub angle_rad: f64,
}

/// The spans of the Bryson weight set: a rate of 2 rad/s, a yaw rate of
/// 0.5 rad/s and an attitude error of 10 deg are each "as bad as" a rotor
/// speed excursion across the headroom above hover.
pub const BRYSON_SPANS: TiltSpans = TiltSpans { rate_rad_s: 2.0, yaw_rate_rad_s: 0.5, angle_rad: 0.1745 };

/// The Bryson weight set: `1 / span^2` for each state, and for each rotor
/// the speed headroom above hover, `Omega_max - Omega_hover` (about 300 rad/s).
pub fn bryson_weights(af: &TiltAirframe, spans: TiltSpans) -> Result<Weights, DesignError> {
    let headroom = af.rotor_speed_max_rad_s - af.hover_rotor_speed_rad_s();
    let s = [spans.rate_rad_s, spans.rate_rad_s, spans.yaw_rate_rad_s, spans.angle_rad, spans.angle_rad];
    let q = super::bryson::bryson(s)?;
    let r = super::bryson::bryson([headroom; 4])?;
    Ok(Weights {
        name: "bryson",
        q_diag: core::array::from_fn(|i| q[(i, i)]),
        r_diag: core::array::from_fn(|i| r[(i, i)]),
    })
}

/// Rotor momentum `h = J_M sum Omega_i n_i` at the point (z-up body).
fn momentum(af: &TiltAirframe, pt: &DesignPoint) -> [f64; 3] {
    let mut h = [0.0; 3];
    for i in 0..4 {
        let n = TiltAirframe::thrust_axis_zup(i, pt.tilt_rad[i]);
        for k in 0..3 {
            h[k] += af.rotor_inertia_kg_m2 * pt.rotor_speed_rad_s[i] * n[k];
        }
    }
    h
}

/// `d(moment)/d(Omega_i)` at the point: thrust moment plus propeller drag.
fn moment_per_speed(af: &TiltAirframe, pt: &DesignPoint, i: usize) -> [f64; 3] {
    let n = TiltAirframe::thrust_axis_zup(i, pt.tilt_rad[i]);
    let r = af.rotor_position_zup(i);
    let w = pt.rotor_speed_rad_s[i];
    let rxn = crate::frame::cross(r, n);
    core::array::from_fn(|k| 2.0 * af.thrust_coeff * w * rxn[k] - 2.0 * af.drag_coeff * libm::fabs(w) * n[k])
}

/// Eqs 25-28 corrected: `A^c` and `B^c` of `x = [p q phi theta]`, `u = Omega`.
pub fn linearise4(af: &TiltAirframe, pt: &DesignPoint) -> (Mat<f64, 4, 4>, Mat<f64, 4, 4>) {
    let [jxx, jyy, _] = af.inertia_kg_m2;
    let hz = momentum(af, pt)[2];
    let (sp, cp) = libm::sincos(pt.phi0_rad);
    let tt = libm::tan(pt.theta0_rad);
    let a = Mat::from_rows([
        [0.0, -hz / jxx, 0.0, 0.0],
        [hz / jyy, 0.0, 0.0, 0.0],
        [1.0, sp * tt, 0.0, 0.0],
        [0.0, cp, 0.0, 0.0],
    ]);
    let b = Mat::from_fn(|row, i| match row {
        0 => moment_per_speed(af, pt, i)[0] / jxx,
        1 => moment_per_speed(af, pt, i)[1] / jyy,
        _ => 0.0,
    });
    (a, b)
}

/// The five-state model `x = [p q r phi theta]`: yaw rate in the loop.
pub fn linearise5(af: &TiltAirframe, pt: &DesignPoint) -> (Mat<f64, 5, 5>, Mat<f64, 5, 4>) {
    let [jxx, jyy, jzz] = af.inertia_kg_m2;
    let [hx, hy, hz] = momentum(af, pt);
    let (sp, cp) = libm::sincos(pt.phi0_rad);
    let tt = libm::tan(pt.theta0_rad);
    // M_G = -omega x h: d/dp, d/dq, d/dr of each component (rows p, q, r).
    let a = Mat::from_rows([
        [0.0, -hz / jxx, hy / jxx, 0.0, 0.0],
        [hz / jyy, 0.0, -hx / jyy, 0.0, 0.0],
        [-hy / jzz, hx / jzz, 0.0, 0.0, 0.0],
        [1.0, sp * tt, cp * tt, 0.0, 0.0],
        [0.0, cp, -sp, 0.0, 0.0],
    ]);
    let j = [jxx, jyy, jzz];
    let b = Mat::from_fn(|row, i| if row < 3 { moment_per_speed(af, pt, i)[row] / j[row] } else { 0.0 });
    (a, b)
}

/// One scheduled controller: the point and its discrete design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduledGain<const N: usize> {
    pub point: DesignPoint,
    pub ad: Mat<f64, N, N>,
    pub bd: Mat<f64, N, 4>,
    /// `Omega = Omega_0 - K (x - x_ref)`.
    pub k: Mat<f64, 4, N>,
}

fn design<const N: usize>(
    a: &Mat<f64, N, N>,
    b: &Mat<f64, N, 4>,
    point: DesignPoint,
    ts: f64,
    q_diag: [f64; N],
    r_diag: [f64; 4],
) -> Result<ScheduledGain<N>, DesignError> {
    let (ad, bd) = zoh(a, b, ts)?;
    let sol = dlqr(&ad, &bd, &Mat::diag(q_diag), &Mat::diag(r_diag))?;
    Ok(ScheduledGain { point, ad, bd, k: sol.k })
}

/// The document's four-state design at `point` (`w.q_diag` without `r`).
pub fn design4(af: &TiltAirframe, point: DesignPoint, w: &Weights) -> Result<ScheduledGain<4>, DesignError> {
    let (a, b) = linearise4(af, &point);
    let q = [w.q_diag[0], w.q_diag[1], w.q_diag[3], w.q_diag[4]];
    design(&a, &b, point, af.sample_time_s, q, w.r_diag)
}

/// The five-state design (yaw rate in the loop) at `point`.
pub fn design5(af: &TiltAirframe, point: DesignPoint, w: &Weights) -> Result<ScheduledGain<5>, DesignError> {
    let (a, b) = linearise5(af, &point);
    design(&a, &b, point, af.sample_time_s, w.q_diag, w.r_diag)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::frd_from_zup;

    fn hover(af: &TiltAirframe) -> DesignPoint {
        let w = af.hover_rotor_speed_rad_s();
        DesignPoint { theta0_rad: 0.0, phi0_rad: 0.0, rotor_speed_rad_s: [w, -w, w, -w], tilt_rad: [0.0; 4] }
    }

    /// Body rate derivatives of the full nonlinear model (z-up), at rest.
    fn rate_dot_zup(af: &TiltAirframe, w: &[f64; 4], a: &[f64; 4], rate: [f64; 3]) -> [f64; 3] {
        let (_, m) = af.rotor_wrench_zup(w, a, rate);
        let j = af.inertia_kg_m2;
        let jw = [j[0] * rate[0], j[1] * rate[1], j[2] * rate[2]];
        let c = crate::frame::cross(rate, jw);
        core::array::from_fn(|k| (m[k] - c[k]) / j[k])
    }

    #[test]
    fn the_linearisation_matches_finite_differences_of_the_full_model() {
        let af = TiltAirframe::quad_tilt();
        let pt = DesignPoint {
            theta0_rad: -0.6,
            phi0_rad: 0.4,
            rotor_speed_rad_s: [230.0, -190.0, 260.0, -150.0],
            tilt_rad: [0.3, -0.5, 0.7, 0.1],
        };
        let (a, b) = linearise5(&af, &pt);
        let h = 1e-4;
        for i in 0..4 {
            let mut up = pt.rotor_speed_rad_s;
            let mut dn = up;
            up[i] += h;
            dn[i] -= h;
            let (fu, fd) =
                (rate_dot_zup(&af, &up, &pt.tilt_rad, [0.0; 3]), rate_dot_zup(&af, &dn, &pt.tilt_rad, [0.0; 3]));
            for k in 0..3 {
                let fdiff = (fu[k] - fd[k]) / (2.0 * h);
                assert!((b[(k, i)] - fdiff).abs() < 1e-7, "B[{k},{i}] = {} vs {fdiff}", b[(k, i)]);
            }
        }
        for j in 0..3 {
            let mut up = [0.0; 3];
            up[j] = h;
            let dn = up.map(|v: f64| -v);
            let (fu, fd) = (
                rate_dot_zup(&af, &pt.rotor_speed_rad_s, &pt.tilt_rad, up),
                rate_dot_zup(&af, &pt.rotor_speed_rad_s, &pt.tilt_rad, dn),
            );
            for k in 0..3 {
                let fdiff = (fu[k] - fd[k]) / (2.0 * h);
                assert!((a[(k, j)] - fdiff).abs() < 1e-7, "A[{k},{j}] = {} vs {fdiff}", a[(k, j)]);
            }
        }
        // The four-state model is the five-state one without r.
        let (a4, b4) = linearise4(&af, &pt);
        let keep = [0usize, 1, 3, 4];
        for (r4, &r5) in keep.iter().enumerate() {
            for (c4, &c5) in keep.iter().enumerate() {
                assert_eq!(a4[(r4, c4)], a[(r5, c5)]);
            }
            for i in 0..4 {
                assert_eq!(b4[(r4, i)], b[(r5, i)]);
            }
        }
    }

    #[test]
    fn at_hover_the_gain_is_symmetric_and_speeds_up_the_rotor_on_the_low_side() {
        let af = TiltAirframe::quad_tilt();
        let g = design4(&af, hover(&af), &DOCUMENT_WEIGHTS).unwrap();
        let k = g.k;
        // Reference values of the corrected model (u = -K dx, rad and rad/s).
        assert!((k[(0, 1)] + 106.044).abs() < 0.01 && (k[(0, 3)] + 104.701).abs() < 0.01, "{k:?}");
        assert!((k[(1, 0)] + 106.044).abs() < 0.01 && (k[(1, 2)] + 104.701).abs() < 0.01, "{k:?}");
        for c in 0..4 {
            assert!((k[(2, c)] + k[(0, c)]).abs() < 1e-9 && (k[(3, c)] + k[(1, c)]).abs() < 1e-9);
        }
        // Rolled right (phi > 0 in the z-up frame too) with no reference: the
        // controller must lift the right side, rotor 4: |Omega_4| grows.
        // Omega_4 is negative (clockwise), so its change is negative.
        let dx = [0.0, 0.0, 0.1, 0.0];
        let du4: f64 = -(0..4).map(|c| k[(3, c)] * dx[c]).sum::<f64>();
        assert!(du4 < 0.0, "rotor 4 must spin faster: dOmega_4 = {du4}");
        // And the frames agree: phi is FRD roll, so the right side is FRD +y.
        assert!(frd_from_zup(af.rotor_position_zup(3))[1] > 0.0, "rotor 4 is on the right");
    }

    #[test]
    fn the_closed_loops_are_stable_at_every_design_point_in_both_designs() {
        let af = TiltAirframe::quad_tilt();
        for t in crate::design::trim::quad_tilt_table_1() {
            let pt = DesignPoint::from(t);
            let g4 = design4(&af, pt, &DOCUMENT_WEIGHTS).unwrap();
            let g5 = design5(&af, pt, &DOCUMENT_WEIGHTS).unwrap();
            // Spectral radius below one: |M^k|^(1/k) tends to it.
            let decays = |m: Mat<f64, 5, 5>| {
                let mut p = m;
                for _ in 0..4095 {
                    p = p * m;
                }
                let rho = libm::pow(p.max_abs(), 1.0 / 4096.0);
                assert!(rho < 0.999, "spectral radius ~{rho}");
                true
            };
            let cl4 = g4.ad - g4.bd * g4.k;
            let cl4_5 = Mat::<f64, 5, 5>::from_fn(|i, j| if i < 4 && j < 4 { cl4[(i, j)] } else { 0.0 });
            assert!(decays(cl4_5), "4-state loop unstable at {pt:?}");
            assert!(decays(g5.ad - g5.bd * g5.k), "5-state loop unstable at {pt:?}");
        }
    }
}
