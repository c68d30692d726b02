//! Equilibrium inputs of the thrust-vectoring quad (document 001, eqs
//! 17-21 corrected by model.md item 3): rotor speeds and tilts that hold a
//! given attitude `(theta_0, phi_0)` at rest, at the least
//! `J = sum (Omega_i^2 + rho1 alpha_i^2)` (alpha in rad, rho1 = 1e6).
//!
//! Six balance equations (force and moment, at zero velocity and rate) in
//! eight unknowns, with bounds: solved by COBYLA (the `cobyla` crate, a
//! derivative-free constrained optimiser) from 81 starts, one per pattern of
//! tilt signs, keeping the cheapest feasible point. Corners of the design
//! grid have several local minima (Table 2's rows 1 and 9 are two of them).
//! Spin directions are fixed (rotors 1, 3 counter-clockwise, 2, 4 clockwise):
//! a fixed-pitch propeller turned backwards gives no `+k_p Omega^2`.
//!
//! Angles here are the document's: body z up, `theta > 0` nose down (FRD
//! pitch is `-theta`), `phi` the same as FRD roll.
//!
//! ```
//! use common::{design::trim::trim, plant::tiltrotor::TiltAirframe};
//! let hover = trim(&TiltAirframe::quad_tilt(), 0.0, 0.0, 1e6).unwrap();
//! assert!((hover.rotor_speed_rad_s[0] - 198.9).abs() < 0.05);
//! ```

use crate::design::scheduled::DesignPoint;
use crate::plant::tiltrotor::{TILT_ROTORS, TiltAirframe};

/// Table 1: the nine design points, `(theta_0, phi_0)` in degrees.
pub const TABLE_1_DEG: [(f64, f64); 9] = [
    (-45.0, -45.0),
    (-45.0, 0.0),
    (-45.0, 45.0),
    (0.0, -45.0),
    (0.0, 0.0),
    (0.0, 45.0),
    (45.0, -45.0),
    (45.0, 0.0),
    (45.0, 45.0),
];

/// model.md item 3: the tilt weight that reproduces Table 2.
pub const RHO1: f64 = 1e6;

/// An equilibrium.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trim {
    pub theta0_rad: f64,
    pub phi0_rad: f64,
    /// Signed: rotors 1 and 3 positive.
    pub rotor_speed_rad_s: [f64; 4],
    pub tilt_rad: [f64; 4],
    pub cost: f64,
    /// Largest balance error, as a share of `m g` (force) and `m g l` (moment).
    pub residual: f64,
}

impl From<&Trim> for DesignPoint {
    /// The equilibrium a trim found, as the LQR design takes it.
    fn from(t: &Trim) -> Self {
        Self {
            theta0_rad: t.theta0_rad,
            phi0_rad: t.phi0_rad,
            rotor_speed_rad_s: t.rotor_speed_rad_s,
            tilt_rad: t.tilt_rad,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum TrimError {
    /// No start reached a point that balances (the attitude cannot be held).
    Infeasible {
        best_residual: f64,
    },
    InvalidInput(&'static str),
}

impl core::fmt::Display for TrimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TrimError::Infeasible { best_residual } => {
                write!(f, "no equilibrium within the actuator bounds (best balance error {best_residual:.2e})")
            }
            TrimError::InvalidInput(why) => write!(f, "{why}"),
        }
    }
}

impl std::error::Error for TrimError {}

/// Points closer to balance than this are equilibria.
pub const FEASIBLE: f64 = 1e-6;

/// Force and moment balance in the z-up body frame at rest, scaled by
/// `m g` and `m g l`: `F_T + F_G` and `M_T + M_F` (eqs 18-19).
pub fn balance(
    af: &TiltAirframe,
    rotor_speed_rad_s: &[f64; 4],
    tilt_rad: &[f64; 4],
    theta0: f64,
    phi0: f64,
) -> [f64; 6] {
    let (force, moment) = af.rotor_wrench_zup(rotor_speed_rad_s, tilt_rad, [0.0; 3]);
    let mg = af.mass_kg * af.gravity_m_s2;
    // Eq 5: gravity in the body frame.
    let gravity = [mg * theta0.sin(), -mg * phi0.sin() * theta0.cos(), -mg * phi0.cos() * theta0.cos()];
    let mgl = mg * af.arm_length_m;
    [
        (force[0] + gravity[0]) / mg,
        (force[1] + gravity[1]) / mg,
        (force[2] + gravity[2]) / mg,
        moment[0] / mgl,
        moment[1] / mgl,
        moment[2] / mgl,
    ]
}

/// `J = sum (Omega_i^2 + rho1 alpha_i^2)`.
pub fn cost(rotor_speed_rad_s: &[f64; 4], tilt_rad: &[f64; 4], rho1: f64) -> f64 {
    (0..4).map(|i| rotor_speed_rad_s[i].powi(2) + rho1 * tilt_rad[i].powi(2)).sum()
}

fn unscale(af: &TiltAirframe, z: &[f64]) -> ([f64; 4], [f64; 4]) {
    (core::array::from_fn(|i| z[i] * af.rotor_speed_max_rad_s), core::array::from_fn(|i| z[4 + i] * af.tilt_max_rad))
}

/// The balance at the last point asked for: COBYLA asks for the twelve
/// constraints one by one at the same point.
type Memo = core::cell::RefCell<([f64; 8], [f64; 6])>;

/// One balance equation as two inequalities `eps +- c >= 0`, COBYLA's form.
fn constraint<'a>(
    af: &'a TiltAirframe,
    memo: &'a Memo,
    k: usize,
    sign: f64,
    theta0: f64,
    phi0: f64,
) -> impl Fn(&[f64], &mut ()) -> f64 + 'a {
    move |z: &[f64], _: &mut ()| {
        let mut m = memo.borrow_mut();
        if m.0[..] != z[..8] {
            let (w, a) = unscale(af, z);
            m.0.copy_from_slice(&z[..8]);
            m.1 = balance(af, &w, &a, theta0, phi0);
        }
        FEASIBLE * 1e-3 + sign * m.1[k]
    }
}

/// A local solve from `start` (rotor speeds, tilts); `None` if COBYLA fails.
pub fn trim_from(af: &TiltAirframe, theta0: f64, phi0: f64, rho1: f64, start: ([f64; 4], [f64; 4])) -> Option<Trim> {
    let memo = Memo::new(([f64::NAN; 8], [0.0; 6]));
    let cons: Vec<_> =
        (0..12).map(|j| constraint(af, &memo, j / 2, if j % 2 == 0 { 1.0 } else { -1.0 }, theta0, phi0)).collect();
    let mut bounds = [(-1.0, 1.0); 8];
    for (i, r) in TILT_ROTORS.iter().enumerate() {
        bounds[i] = if r.speed_sign() > 0.0 { (0.0, 1.0) } else { (-1.0, 0.0) };
    }
    let scale = 4.0 * af.rotor_speed_max_rad_s.powi(2);
    let objective = |z: &[f64], _: &mut ()| {
        let (w, a) = unscale(af, z);
        cost(&w, &a, rho1) / scale
    };
    let z0: Vec<f64> = (0..8)
        .map(|i| {
            let v = if i < 4 { start.0[i] / af.rotor_speed_max_rad_s } else { start.1[i - 4] / af.tilt_max_rad };
            v.clamp(bounds[i].0, bounds[i].1)
        })
        .collect();
    let tol = cobyla::StopTols { xtol_abs: vec![1e-10; 8], ftol_rel: 1e-12, ..cobyla::StopTols::default() };
    let (_, z, _) =
        cobyla::minimize(objective, &z0, &bounds, &cons, (), 20_000, cobyla::RhoBeg::All(0.1), Some(tol)).ok()?;
    let (w, a) = unscale(af, &z);
    let residual = balance(af, &w, &a, theta0, phi0).iter().fold(0.0f64, |m, r| m.max(r.abs()));
    Some(Trim {
        theta0_rad: theta0,
        phi0_rad: phi0,
        rotor_speed_rad_s: w,
        tilt_rad: a,
        cost: cost(&w, &a, rho1),
        residual,
    })
}

/// The global equilibrium at `(theta0, phi0)`: 81 starts (tilts of -30, 0
/// or +30 deg on each rotor, speeds at hover), the cheapest that balances.
/// Of two starts that reach the same cost (the edge points of Table 1 have
/// two mirror-image optima), the first in start order is kept.
pub fn trim(af: &TiltAirframe, theta0: f64, phi0: f64, rho1: f64) -> Result<Trim, TrimError> {
    if !(theta0.is_finite() && phi0.is_finite() && rho1.is_finite() && rho1 >= 0.0) {
        return Err(TrimError::InvalidInput("attitude and rho1 must be finite, rho1 >= 0"));
    }
    let hover = af.hover_rotor_speed_rad_s();
    let levels = [-30f64.to_radians(), 0.0, 30f64.to_radians()];
    let mut best: Option<Trim> = None;
    let mut best_residual = f64::INFINITY;
    for pattern in 0..81 {
        let tilt: [f64; 4] = core::array::from_fn(|i| levels[(pattern / 3usize.pow(i as u32)) % 3]);
        let speeds = TILT_ROTORS.map(|r| r.speed_sign() * hover);
        let Some(t) = trim_from(af, theta0, phi0, rho1, (speeds, tilt)) else { continue };
        best_residual = best_residual.min(t.residual);
        if t.residual <= FEASIBLE && best.is_none_or(|b| t.cost < b.cost * (1.0 - 1e-9)) {
            best = Some(t);
        }
    }
    best.ok_or(TrimError::Infeasible { best_residual })
}

/// The nine equilibria of Table 1, in its order. The points are
/// independent, so each is solved on a thread of its own.
pub fn table_1(af: &TiltAirframe, rho1: f64) -> Result<Vec<Trim>, TrimError> {
    std::thread::scope(|s| {
        let solving: Vec<_> = TABLE_1_DEG
            .iter()
            .map(|&(th, ph)| s.spawn(move || trim(af, th.to_radians(), ph.to_radians(), rho1)))
            .collect();
        solving.into_iter().map(|h| h.join().expect("a trim thread panicked")).collect()
    })
}

/// Table 1 of the quad-tilt airframe at [`RHO1`], solved once per test
/// binary: 729 COBYLA runs, the bulk of the tests' time if each test ran them.
#[cfg(test)]
pub(crate) fn quad_tilt_table_1() -> &'static [Trim] {
    static TABLE: std::sync::OnceLock<Vec<Trim>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| table_1(&TiltAirframe::quad_tilt(), RHO1).expect("Table 1 has an equilibrium at every point"))
}

/// The row of [`quad_tilt_table_1`] at `(theta_0, phi_0)` in degrees.
#[cfg(test)]
pub(crate) fn quad_tilt_row(theta0_deg: f64, phi0_deg: f64) -> &'static Trim {
    quad_tilt_table_1()
        .iter()
        .find(|t| {
            (t.theta0_rad.to_degrees() - theta0_deg).abs() < 1e-9 && (t.phi0_rad.to_degrees() - phi0_deg).abs() < 1e-9
        })
        .expect("a point of Table 1")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_balance_is_scaled_by_the_weight_and_the_weight_times_the_arm() {
        let af = TiltAirframe::quad_tilt();
        let hover = TILT_ROTORS.map(|r| r.speed_sign() * af.hover_rotor_speed_rad_s());
        let level = balance(&af, &hover, &[0.0; 4], 0.0, 0.0);
        assert!(level.iter().all(|r| r.abs() < 1e-12), "hover balances: {level:?}");
        // Rotors stopped at an attitude: the balance is gravity alone, in
        // units of m g (eq 5 in the z-up body frame), and no moment.
        let (th, ph) = (0.3f64, -0.4f64);
        let r = balance(&af, &[0.0; 4], &[0.0; 4], th, ph);
        let want = [th.sin(), -ph.sin() * th.cos(), -ph.cos() * th.cos(), 0.0, 0.0, 0.0];
        assert!(r.iter().zip(want).all(|(r, w)| (r - w).abs() < 1e-12), "{r:?} vs {want:?}");
        // One rotor lifts 1 % of the weight more: 1 % of m g up (z up), and
        // that force at the arm's end, 1 % of m g l, about the level axis
        // across its arm (rotor 1's arm is on x, rotor 2's on y).
        for i in 0..4 {
            let mut w = hover;
            w[i] *= 1.04f64.sqrt();
            let r = balance(&af, &w, &[0.0; 4], 0.0, 0.0);
            assert!(r[0].abs() < 1e-12 && r[1].abs() < 1e-12, "rotor {}: {r:?}", i + 1);
            assert!((r[2] - 0.01).abs() < 1e-12, "rotor {}: {r:?}", i + 1);
            let [x, y, _] = af.rotor_position_zup(i).map(|p| p / af.arm_length_m);
            // r x F with F = 0.01 m g on z: (y, -x) 0.01 m g l.
            assert!((r[3] - 0.01 * y).abs() < 1e-12 && (r[4] + 0.01 * x).abs() < 1e-12, "rotor {}: {r:?}", i + 1);
        }
    }

    fn deg(a: [f64; 4]) -> [f64; 4] {
        a.map(f64::to_radians)
    }

    fn close(t: &Trim, w: [f64; 4], a_deg: [f64; 4], tol_w: f64, tol_a_deg: f64) -> bool {
        (0..4).all(|i| {
            (t.rotor_speed_rad_s[i] - w[i]).abs() <= tol_w && (t.tilt_rad[i].to_degrees() - a_deg[i]).abs() <= tol_a_deg
        })
    }

    #[test]
    fn table_2s_hover_row_is_198_9_rad_s_untilted() {
        let t = trim(&TiltAirframe::quad_tilt(), 0.0, 0.0, RHO1).unwrap();
        assert!(close(&t, [198.9, -198.9, 198.9, -198.9], [0.0; 4], 0.05, 0.01), "{t:?}");
        assert!(t.residual < 1e-8);
    }

    #[test]
    fn the_printed_corner_rows_3_and_7_are_the_global_optima() {
        // trim() at (-45, 45) and (45, -45), as table_1 solves them.
        let row3 = quad_tilt_row(-45.0, 45.0);
        assert!(close(row3, [338.4, -289.5, 114.6, -101.8], [76.6, 69.6, -2.4, -3.3], 0.3, 0.1), "{row3:?}");
        let row7 = quad_tilt_row(45.0, -45.0);
        assert!(close(row7, [114.6, -101.7, 338.4, -289.5], [-2.4, -3.3, 76.6, 69.6], 0.3, 0.1), "{row7:?}");
    }

    #[test]
    fn rows_1_and_9_as_printed_are_local_optima_and_cost_more_than_the_global_one() {
        let af = TiltAirframe::quad_tilt();
        for (th, ph, w, a) in [
            (-45.0f64, -45.0f64, [274.8, -188.9, 214.3, -244.2], [80.0, -35.0, -54.8, 80.0]),
            (45.0, 45.0, [214.3, -101.8, 274.8, -289.5], [-54.8, 3.3, 80.0, -69.6]),
        ] {
            // Started at the printed row, COBYLA stays there: a local optimum.
            let local = trim_from(&af, th.to_radians(), ph.to_radians(), RHO1, (w, deg(a))).unwrap();
            assert!(local.residual < FEASIBLE && close(&local, w, a, 0.5, 0.2), "{local:?}");
            // What trim() finds from its 81 starts.
            let global = quad_tilt_row(th, ph);
            assert!(global.cost < 0.9 * local.cost, "global {} vs printed {}", global.cost, local.cost);
            assert!((global.cost - 3.49066e6).abs() < 0.001e6, "{global:?}");
        }
    }

    #[test]
    fn mirrored_attitudes_have_mirrored_equilibria_of_equal_cost() {
        let af = TiltAirframe::quad_tilt();
        for &(th, ph) in &TABLE_1_DEG {
            let t = quad_tilt_row(th, ph);
            assert!(t.residual < FEASIBLE, "{t:?}");
            // Symmetry A of the balance equations: theta -> -theta maps
            // rotors 1, 3 to themselves with their tilts negated, and swaps
            // rotors 2 and 4 (|Omega| and -alpha).
            let w = t.rotor_speed_rad_s;
            let a = t.tilt_rad;
            let mirrored_w = [w[0], -w[3].abs(), w[2], -w[1].abs()];
            let mirrored_a = [-a[0], -a[3], -a[2], -a[1]];
            let r = balance(&af, &mirrored_w, &mirrored_a, (-th).to_radians(), ph.to_radians());
            assert!(
                r.iter().all(|v| v.abs() < 1e-5),
                "the mirror of ({th}, {ph}) does not balance at ({}, {ph}): {r:?}",
                -th
            );
            let m = quad_tilt_row(-th, ph);
            assert!((m.cost - t.cost).abs() < 1e-4 * t.cost, "({th},{ph}) J={} vs ({},{ph}) J={}", t.cost, -th, m.cost);
            // Symmetry B (a half turn in yaw): (theta, phi) -> (-theta, -phi), rotor i takes rotor i+2's inputs.
            let b = quad_tilt_row(-th, -ph);
            assert!((b.cost - t.cost).abs() < 1e-4 * t.cost);
        }
        // The edge rows: each is one of two mirror-image optima; the printed one or its twin.
        let row2 = quad_tilt_row(-45.0, 0.0);
        assert!(
            close(row2, [167.7, -193.5, 335.9, -136.2], [5.4, 0.0, -75.6, 0.0], 0.3, 0.1)
                || close(row2, [335.8, -193.4, 167.6, -136.1], [75.6, 0.0, -5.4, 0.0], 0.3, 0.1),
            "{row2:?}"
        );
    }

    #[test]
    fn a_bad_request_is_an_error() {
        let af = TiltAirframe::quad_tilt();
        assert!(matches!(trim(&af, f64::NAN, 0.0, RHO1), Err(TrimError::InvalidInput(_))));
        // Rotors that cannot reach hover speed cannot hold any attitude.
        let mut weak = af;
        weak.rotor_speed_max_rad_s = 150.0;
        assert!(matches!(trim(&weak, 0.0, 0.0, RHO1), Err(TrimError::Infeasible { .. })));
    }
}
