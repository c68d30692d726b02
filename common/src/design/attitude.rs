//! The attitude models and designs of document 000, per axis and coupled.
//!
//! Per axis (eqs. 3.43-3.46) the state is `[angle, rate]` and the input the
//! axis's control input of [`crate::mixer`]: `B = [0; l/Ixx]` for roll,
//! `[0; l/Iyy]` for pitch and `[0; 1/Izz]` for yaw (U_yaw is a torque;
//! model.md correction 10). The time-varying LQR uses the coupled 6-state
//! model `x = [roll, p, pitch, q, yaw, r]`, `u = [U_roll, U_pitch, U_yaw]`,
//! whose `A(x)` carries the gyroscopic coefficients of the measured rates.
//!
//! ```
//! use common::{airframe::Airframe, design::attitude::*};
//! let params = AttitudeParams::<f64>::from_airframe(&Airframe::quad_plus());
//! let d = pole_placement(&params, THESIS_POLES).unwrap();
//! assert!((d[0].k_continuous[(0, 0)] - 6.0267).abs() < 1e-4);
//! ```

use super::bryson::{THESIS_SPANS, bryson};
use super::riccati::{Lqr, dlqr, lqr, riccati_step};
use super::sylvester::{SecondOrder, place_second_order};
use super::zoh::{exp_and_integral, zoh};
use super::{Complex, DesignError, eig2};
use crate::airframe::Airframe;
use crate::matrix::Mat;
use crate::real::Real;

/// A body axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    Roll,
    Pitch,
    Yaw,
}

impl Axis {
    pub const ALL: [Axis; 3] = [Axis::Roll, Axis::Pitch, Axis::Yaw];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        match self {
            Axis::Roll => "roll",
            Axis::Pitch => "pitch",
            Axis::Yaw => "yaw",
        }
    }
}

/// What the attitude designs need of an airframe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeParams<T> {
    pub arm_length_m: T,
    pub inertia_kg_m2: [T; 3],
    pub rotor_inertia_kg_m2: T,
    pub sample_time_s: T,
    /// The motors' first-order lag (the robust LQR designs with it).
    pub motor_time_constant_s: T,
    /// The yaw torque of the rotors' spin-up per unit of the drag torque
    /// it changes, `Jr / (2 d Omega_hover)` [s] ([`yaw_reaction_s`]).
    pub yaw_reaction_s: T,
}

/// How hard a rotor's spin-up kicks the yaw axis: a yaw command changes the
/// rotors' drag torque `d Omega^2` by speeding two rotors and slowing two,
/// and accelerating a rotor of inertia `Jr` pushes the body the same way,
/// `Jr dOmega/dt`. Per unit of drag torque that is `Jr / (2 d Omega)` seconds
/// times its rate of change: through the motors' lag `tau` the yaw torque
/// answers a step of the command at once with `T_r / tau` of it (about 10 on
/// the thesis's quad), where the double integrator expects nothing yet.
pub fn yaw_reaction_s<T: Real>(rotor_inertia_kg_m2: T, drag_coeff: T, thrust_coeff: T, hover_thrust_n: T) -> T {
    let speed = (hover_thrust_n / thrust_coeff).sqrt();
    rotor_inertia_kg_m2 / (T::from_f64(2.0) * drag_coeff * speed)
}

impl<T: Real> AttitudeParams<T> {
    pub fn from_airframe(af: &Airframe) -> Self {
        Self {
            arm_length_m: T::from_f64(af.arm_length_m),
            inertia_kg_m2: af.inertia_kg_m2.map(T::from_f64),
            rotor_inertia_kg_m2: T::from_f64(af.rotor_inertia_kg_m2),
            sample_time_s: T::from_f64(af.sample_time_s),
            motor_time_constant_s: T::from_f64(af.motor_time_constant_s),
            yaw_reaction_s: yaw_reaction_s(
                T::from_f64(af.rotor_inertia_kg_m2),
                T::from_f64(af.drag_coeff_n_m_s2_rad2),
                T::from_f64(af.thrust_coeff_n_s2_rad2),
                T::from_f64(af.mass_kg * af.gravity_m_s2 / 4.0),
            ),
        }
    }

    /// The rotors' spin-up reaction on `axis` ([`yaw_reaction_s`]; none on
    /// roll and pitch, where opposite rotors' reactions cancel).
    pub fn reaction_s(&self, axis: Axis) -> T {
        if axis == Axis::Yaw { self.yaw_reaction_s } else { T::ZERO }
    }

    /// Angular acceleration per unit control input on `axis`.
    pub fn input_gain(&self, axis: Axis) -> T {
        let i = self.inertia_kg_m2[axis.index()];
        match axis {
            Axis::Roll | Axis::Pitch => self.arm_length_m / i,
            Axis::Yaw => T::ONE / i,
        }
    }

    /// The per-axis double integrator `(A, B)`.
    pub fn axis_model(&self, axis: Axis) -> (Mat<T, 2, 2>, Mat<T, 2, 1>) {
        (Mat::from_rows([[T::ZERO, T::ONE], [T::ZERO, T::ZERO]]), Mat::from_rows([[T::ZERO], [self.input_gain(axis)]]))
    }

    /// The coupled model at body rates `rate_frd_rad_s` and rotor angular
    /// momentum `rotor_momentum_z` (N m s about +z_frd). Each gyroscopic
    /// product is split half on each rate, so `A(x) x` equals the nonlinear
    /// term exactly (document 000, sec. 3.2.4).
    pub fn coupled_model(&self, rate_frd_rad_s: [T; 3], rotor_momentum_z: T) -> (Mat<T, 6, 6>, Mat<T, 6, 3>) {
        let [ixx, iyy, izz] = self.inertia_kg_m2;
        let [p, q, r] = rate_frd_rad_s;
        let half = T::from_f64(0.5);
        let h = rotor_momentum_z;
        let mut a = Mat::<T, 6, 6>::zeros();
        a[(0, 1)] = T::ONE;
        a[(2, 3)] = T::ONE;
        a[(4, 5)] = T::ONE;
        let (cx, cy, cz) = ((iyy - izz) / ixx * half, (izz - ixx) / iyy * half, (ixx - iyy) / izz * half);
        a[(1, 3)] = cx * r - h / ixx;
        a[(1, 5)] = cx * q;
        a[(3, 1)] = cy * r + h / iyy;
        a[(3, 5)] = cy * p;
        a[(5, 1)] = cz * q;
        a[(5, 3)] = cz * p;
        let mut b = Mat::<T, 6, 3>::zeros();
        for axis in Axis::ALL {
            b[(2 * axis.index() + 1, axis.index())] = self.input_gain(axis);
        }
        (a, b)
    }
}

/// The thesis's pole pair: omega_n = 10 rad/s, zeta = 0.8 (poles -8 +- 6i).
pub const THESIS_POLES: SecondOrder<f64> = SecondOrder { omega_n_rad_s: 10.0, zeta: 0.8 };

/// One axis's design: gains for `u = -K [angle_error, rate_error]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisDesign<T> {
    pub axis: Axis,
    pub k_continuous: Mat<T, 1, 2>,
    pub k_discrete: Mat<T, 1, 2>,
    pub poles_continuous: [Complex<T>; 2],
    /// Closed-loop eigenvalues of the discrete loop (z plane).
    pub poles_discrete: [Complex<T>; 2],
    /// Riccati solutions (continuous, discrete) of an LQR design.
    pub riccati: Option<(Mat<T, 2, 2>, Mat<T, 2, 2>)>,
}

/// The thesis's pole placement on every axis, continuous and on the ZOH pair.
pub fn pole_placement<T: Real>(
    params: &AttitudeParams<T>,
    poles: SecondOrder<f64>,
) -> Result<[AxisDesign<T>; 3], DesignError> {
    poles.validate()?;
    let poles = SecondOrder { omega_n_rad_s: T::from_f64(poles.omega_n_rad_s), zeta: T::from_f64(poles.zeta) };
    let ts = params.sample_time_s;
    let design = |axis: Axis| -> Result<AxisDesign<T>, DesignError> {
        let (a, b) = params.axis_model(axis);
        let k_continuous = place_second_order(&a, &b, poles.poles())?;
        let (ad, bd) = zoh(&a, &b, ts)?;
        let k_discrete = place_second_order(&ad, &bd, poles.discrete_poles(ts))?;
        Ok(AxisDesign {
            axis,
            k_continuous,
            k_discrete,
            poles_continuous: eig2(&(a - b * k_continuous)),
            poles_discrete: eig2(&(ad - bd * k_discrete)),
            riccati: None,
        })
    };
    Ok([design(Axis::Roll)?, design(Axis::Pitch)?, design(Axis::Yaw)?])
}

/// LQR weights per axis: `Q = diag(q_angle, q_rate)`, `R = r` on roll and
/// pitch (N) and `r_yaw` on yaw (N m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LqrWeights<T> {
    pub q_angle: T,
    pub q_rate: T,
    pub r: T,
    pub r_yaw: T,
}

impl<T: Real> LqrWeights<T> {
    /// Bryson's rule with the document's spans (eqs. 3.60-3.66).
    pub fn thesis() -> Self {
        let q = bryson([THESIS_SPANS.angle_rad, THESIS_SPANS.rate_rad_s]).expect("constant spans");
        let r = T::from_f64(bryson([THESIS_SPANS.input]).expect("constant span")[(0, 0)]);
        Self { q_angle: T::from_f64(q[(0, 0)]), q_rate: T::from_f64(q[(1, 1)]), r, r_yaw: r }
    }

    /// The weight of one axis's input.
    pub fn r_axis(&self, axis: Axis) -> T {
        if axis == Axis::Yaw { self.r_yaw } else { self.r }
    }

    pub fn q2(&self) -> Mat<T, 2, 2> {
        Mat::diag([self.q_angle, self.q_rate])
    }

    pub fn q6(&self) -> Mat<T, 6, 6> {
        Mat::diag([self.q_angle, self.q_rate, self.q_angle, self.q_rate, self.q_angle, self.q_rate])
    }

    pub fn r3(&self) -> Mat<T, 3, 3> {
        Mat::diag([self.r, self.r, self.r_yaw])
    }
}

/// Steady-state LQR on every axis: continuous (CARE) and discrete (DARE on
/// the ZOH pair).
pub fn lqr_design<T: Real>(params: &AttitudeParams<T>, w: LqrWeights<T>) -> Result<[AxisDesign<T>; 3], DesignError> {
    let design = |axis: Axis| -> Result<AxisDesign<T>, DesignError> {
        let r = Mat::from_rows([[w.r_axis(axis)]]);
        let (a, b) = params.axis_model(axis);
        let cont: Lqr<T, 2, 1> = lqr::<T, 2, 1, 4>(&a, &b, &w.q2(), &r)?;
        let (ad, bd) = zoh(&a, &b, params.sample_time_s)?;
        let disc = dlqr(&ad, &bd, &w.q2(), &r)?;
        Ok(AxisDesign {
            axis,
            k_continuous: cont.k,
            k_discrete: disc.k,
            poles_continuous: eig2(&(a - b * cont.k)),
            poles_discrete: eig2(&(ad - bd * disc.k)),
            riccati: Some((cont.p, disc.p)),
        })
    };
    Ok([design(Axis::Roll)?, design(Axis::Pitch)?, design(Axis::Yaw)?])
}

/// One axis of the robust LQR: designed on the axis with its motors, state
/// `[angle, rate, applied input]`, the applied input following the command
/// through the motors' lag.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatedAxis<T> {
    pub axis: Axis,
    /// `u = -(k[0] angle_error + k[1] rate_error + k[2] applied)`.
    pub k: [T; 3],
    /// The vehicle's model of the applied input, `applied+ = m[0] applied + m[1] u`
    /// (the motor lag held over a sample): the third state, which no sensor reads.
    pub model: [T; 2],
    /// The design model `(A_d, B_d)` and its Riccati solution.
    pub ad: Mat<T, 3, 3>,
    pub bd: Mat<T, 3, 1>,
    pub riccati: Mat<T, 3, 3>,
}

impl<T: Real> ActuatedAxis<T> {
    /// The closed loop on the design model, `A_d - B_d K`.
    pub fn closed_loop(&self) -> Mat<T, 3, 3> {
        self.ad - self.bd * Mat::from_rows([self.k])
    }
}

/// The gain of the vehicle's spin-up filter on the yaw command,
/// `y+ = y + alpha (u - y)`: the first-order lag of time constant
/// [`yaw_reaction_s`] (backward Euler) that cancels the lead the rotors'
/// spin-up puts in front of the motors' lag, so the yaw axis answers its
/// command as the designs model it. 1 (no filter) without rotor inertia.
pub fn spin_up_alpha<T: Real>(yaw_reaction_s: T, sample_time_s: T) -> T {
    sample_time_s / (sample_time_s + yaw_reaction_s)
}

/// One axis with its motors' lag `tau`, held over a sample `ts`: state
/// `[angle, rate, applied]`, `applied' = (u - applied) / tau`, and the
/// torque `applied + r applied'` (`r` the rotors' spin-up reaction,
/// [`yaw_reaction_s`]; 0 on roll and pitch), so
/// `rate' = g (1 - r / tau) applied + g (r / tau) u`. In closed form
/// (`e = exp(-ts / tau)`), which the vehicle computes without a general
/// matrix exponential.
pub fn lagged_axis_zoh<T: Real>(g: T, tau: T, r: T, ts: T) -> (Mat<T, 3, 3>, Mat<T, 3, 1>) {
    let e = (-ts / tau).exp();
    let one_e = T::ONE - e;
    let half = T::from_f64(0.5);
    // The lagged part, then the held command's direct push on the rate.
    let (gl, gd) = (g * (T::ONE - r / tau), g * r / tau);
    let ad = Mat::from_rows([
        [T::ONE, ts, gl * tau * (ts - tau * one_e)],
        [T::ZERO, T::ONE, gl * tau * one_e],
        [T::ZERO, T::ZERO, e],
    ]);
    let bd = Mat::from_rows([
        [gl * (half * ts * ts - tau * ts + tau * tau * one_e) + gd * half * ts * ts],
        [gl * (ts - tau * one_e) + gd * ts],
        [one_e],
    ]);
    (ad, bd)
}

/// The robust LQR, the thesis's future work: a DLQR on each axis modelled
/// with its motors' lag, which the thesis's laws leave out, with an
/// optional prescribed degree of stability (Anderson and Moore).
///
/// - The motors in the model: the loop is shaped where the actuators are,
///   so its margins are those of an LQR on a model that contains the lag
///   that eats them (the usual LQR designs on the double integrator and
///   loses its margins to the unmodelled lag). The applied input is not
///   measured; the vehicle runs `model` on what its mixer achieved.
/// - The degree of stability (`decay_rate_rad_s`, 0 for none): the DARE of
///   `(A_d / rho, B_d / rho)`, `rho = exp(-decay Ts)`, whose stabilising
///   gain puts every pole of `A_d - B_d K` inside `|z| < rho`.
///
/// The guarantees are on the nominal model; the margins are measured
/// (`fc-sitl design`) and model error flown (`fc-sitl sweep`).
pub fn robust_lqr_design<T: Real>(
    params: &AttitudeParams<T>,
    w: LqrWeights<T>,
    decay_rate_rad_s: T,
) -> Result<[ActuatedAxis<T>; 3], DesignError> {
    if !(decay_rate_rad_s.is_finite() && decay_rate_rad_s >= T::ZERO) {
        return Err(DesignError::InvalidInput("the decay rate must be finite and >= 0"));
    }
    let tau = params.motor_time_constant_s;
    if !(tau.is_finite() && tau > T::ZERO) {
        return Err(DesignError::InvalidInput("the robust LQR designs with the motor lag: it must be > 0"));
    }
    let inv_rho = (decay_rate_rad_s * params.sample_time_s).exp();
    let q = Mat::diag([w.q_angle, w.q_rate, T::ZERO]);
    let design = |axis: Axis| -> Result<ActuatedAxis<T>, DesignError> {
        // The vehicle shapes its yaw command for the rotors' spin-up
        // ([`spin_up_alpha`]), so the design model is the lag alone.
        let (ad, bd) = lagged_axis_zoh(params.input_gain(axis), tau, T::ZERO, params.sample_time_s);
        let r = Mat::from_rows([[w.r_axis(axis)]]);
        // The doubling solver: a few iterations, so a retune in flight
        // costs the vehicle a sample at most.
        let sol = dlqr(&ad.scale(inv_rho), &bd.scale(inv_rho), &q, &r)?;
        let k = [sol.k[(0, 0)], sol.k[(0, 1)], sol.k[(0, 2)]];
        Ok(ActuatedAxis { axis, k, model: [ad[(2, 2)], bd[(2, 0)]], ad, bd, riccati: sol.p })
    };
    Ok([design(Axis::Roll)?, design(Axis::Pitch)?, design(Axis::Yaw)?])
}

/// `max |z|` of a matrix's eigenvalues, by `|M^n|^(1/n)` (n = 2^10).
pub fn spectral_radius<T: Real, const N: usize>(m: &Mat<T, N, N>) -> T {
    let mut p = *m;
    let mut log_scale = T::ZERO;
    for _ in 0..10 {
        p = p * p;
        log_scale = log_scale + log_scale;
        // Renormalise so the powers neither overflow nor vanish.
        let s = p.max_abs();
        if !(s > T::ZERO) {
            return T::ZERO;
        }
        p = p.scale(T::ONE / s);
        log_scale += s.ln();
    }
    (log_scale / T::from_f64(1024.0)).exp()
}

/// Where the time-varying LQR's Riccati recursion starts, at each arming.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TvStart {
    /// The steady-state (DARE) solution at hover: the DLQR's gain from the
    /// first sample, the recursion then following the rates.
    Dare,
    /// The thesis's recursion, forward from `P0 = 0.1 I` at the first
    /// sample: the gain grows from small towards the DLQR's.
    Forward,
}

/// The thesis's `P0` of the forward recursion, times the identity.
pub const FORWARD_P0: f64 = 0.1;

/// The time-varying LQR of document 000 done right (model.md correction 12):
/// every sample, build `A(x_k)` from the measured rates, discretise it by
/// ZOH, and take one Riccati step from the previous `P`. At hover it
/// converges to the steady-state DLQR of the coupled model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TvLqr<T> {
    params: AttitudeParams<T>,
    q: Mat<T, 6, 6>,
    r: Mat<T, 3, 3>,
    p: Mat<T, 6, 6>,
    k: Mat<T, 3, 6>,
    start: TvStart,
    /// Most Taylor terms of the per-sample ZOH (`|A Ts|` is ~0.01, so few suffice).
    series_terms: u32,
    /// 1/k for the series, computed once (a division costs ~130 instructions without an FPU).
    recip: [T; SERIES_MAX + 3],
}

const SERIES_MAX: usize = 8;

impl<T: Real> TvLqr<T> {
    /// Start from the steady-state solution at hover.
    pub fn new(params: AttitudeParams<T>, w: LqrWeights<T>) -> Result<Self, DesignError> {
        Self::starting(params, w, TvStart::Dare)
    }

    /// Start as `start` says (and so again at each [`TvLqr::restart`]).
    pub fn starting(params: AttitudeParams<T>, w: LqrWeights<T>, start: TvStart) -> Result<Self, DesignError> {
        let (a, b) = params.coupled_model([T::ZERO; 3], T::ZERO);
        let (ad, bd) = zoh(&a, &b, params.sample_time_s)?;
        let sol = dlqr(&ad, &bd, &w.q6(), &w.r3())?;
        let recip = core::array::from_fn(|k| if k == 0 { T::ZERO } else { T::ONE / T::from_f64(k as f64) });
        let (q, r, series_terms) = (w.q6(), w.r3(), SERIES_MAX as u32);
        let mut s = Self { params, q, r, p: sol.p, k: sol.k, start, series_terms, recip };
        s.restart();
        Ok(s)
    }

    pub fn start(&self) -> TvStart {
        self.start
    }

    /// A new flight (arming): the forward recursion starts again from
    /// `P0`; from the DARE solution the recursion simply goes on (at rest
    /// it is that solution).
    pub fn restart(&mut self) {
        if self.start == TvStart::Forward {
            self.p = Mat::identity().scale(T::from_f64(FORWARD_P0));
        }
    }

    /// Start from `P = Q` (the first step of the recursion), to watch it converge.
    pub fn from_weights(params: AttitudeParams<T>, w: LqrWeights<T>) -> Result<Self, DesignError> {
        let mut s = Self::new(params, w)?;
        s.p = s.q;
        Ok(s)
    }

    pub fn p(&self) -> &Mat<T, 6, 6> {
        &self.p
    }

    /// The gain in force: `u = -K x`.
    pub fn k(&self) -> &Mat<T, 3, 6> {
        &self.k
    }

    /// One sample's update at the measured rates. On failure (which a
    /// bounded rate cannot cause) the previous gain stays in force.
    pub fn update(&mut self, rate_frd_rad_s: [T; 3], rotor_momentum_z: T) -> Result<&Mat<T, 3, 6>, DesignError> {
        let (a, b) = self.params.coupled_model(rate_frd_rad_s, rotor_momentum_z);
        if !a.is_finite() {
            return Err(DesignError::InvalidInput("rates must be finite"));
        }
        let (ad, bd) = self.zoh_coupled(&a, &b);
        let (p_next, k) = riccati_step(&ad, &bd, &self.q, &self.r, &self.p)?;
        self.p = p_next;
        self.k = k;
        Ok(&self.k)
    }
}

impl<T: Real> TvLqr<T> {
    /// ZOH of the coupled model by its blocks. With the states ordered
    /// angles then rates, `A = [[0, I], [0, G]]` and `B = [[0], [D]]` (`G` the
    /// 3x3 gyroscopic coupling, `D` diagonal), so
    /// `Ad = [[I, Ts F1], [0, E]]` and `Bd = [[Ts^2 F2 D], [Ts F1 D]]` with
    /// `E = sum (G Ts)^k / k!`, `F1 = sum (G Ts)^k / (k+1)!`,
    /// `F2 = sum (G Ts)^k / (k+2)!`: 3x3 products instead of 6x6, an eighth
    /// of the work. Falls back to the general ZOH if `|G Ts|` is not small.
    fn zoh_coupled(&self, a: &Mat<T, 6, 6>, b: &Mat<T, 6, 3>) -> (Mat<T, 6, 6>, Mat<T, 6, 3>) {
        let ts = self.params.sample_time_s;
        let g = Mat::<T, 3, 3>::from_fn(|i, j| a[(2 * i + 1, 2 * j + 1)]);
        let gt = g.scale(ts);
        if gt.norm_inf() > T::from_f64(0.25) {
            let (ad, s) = exp_and_integral(a, ts, self.series_terms);
            return (ad, s * *b);
        }
        let id = Mat::<T, 3, 3>::identity();
        let (mut term, mut e, mut f1, mut f2) = (id, id, id, id.scale(T::from_f64(0.5)));
        // term = (G Ts)^k / k!; F1 and F2 take it over (k+1) and (k+1)(k+2).
        // Stop once a term is below the precision of E (which is near I).
        for k in 1..=self.series_terms as usize {
            term = (term * gt).scale(self.recip[k]);
            e = e + term;
            let over_k1 = term.scale(self.recip[k + 1]);
            f1 = f1 + over_k1;
            f2 = f2 + over_k1.scale(self.recip[k + 2]);
            if term.max_abs() <= T::EPSILON {
                break;
            }
        }
        let mut ad = Mat::<T, 6, 6>::zeros();
        let mut bd = Mat::<T, 6, 3>::zeros();
        for i in 0..3 {
            ad[(2 * i, 2 * i)] = T::ONE;
            for j in 0..3 {
                let d = b[(2 * j + 1, j)];
                ad[(2 * i, 2 * j + 1)] = ts * f1[(i, j)];
                ad[(2 * i + 1, 2 * j + 1)] = e[(i, j)];
                bd[(2 * i, j)] = ts * ts * f2[(i, j)] * d;
                bd[(2 * i + 1, j)] = ts * f1[(i, j)] * d;
            }
        }
        (ad, bd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::riccati::dare_residual;

    #[test]
    fn the_block_zoh_of_the_coupled_model_is_the_general_zoh() {
        let p = params();
        let tv = TvLqr::new(p, LqrWeights::thesis()).unwrap();
        for (rates, h) in [([0.0; 3], 0.0), ([0.3, -0.5, 0.8], 0.02), ([4.0, -3.0, 6.0], -0.05)] {
            let (a, b) = p.coupled_model(rates, h);
            let (ad, bd) = tv.zoh_coupled(&a, &b);
            let (ad_ref, bd_ref) = zoh(&a, &b, p.sample_time_s).unwrap();
            assert!((ad - ad_ref).norm_fro() < 1e-12, "Ad at {rates:?}");
            assert!((bd - bd_ref).norm_fro() < 1e-12 * bd_ref.norm_fro(), "Bd at {rates:?}");
        }
    }

    fn params() -> AttitudeParams<f64> {
        AttitudeParams::from_airframe(&Airframe::quad_plus())
    }

    #[test]
    fn reproduces_the_documents_roll_gain() {
        // Eq. 3.56: K = [6.0267 0.9643] (with omega_n = 10, not the printed 6.75).
        let d = pole_placement(&params(), THESIS_POLES).unwrap();
        let k = d[0].k_continuous;
        assert!((k[(0, 0)] - 6.0267).abs() < 5e-5 && (k[(0, 1)] - 0.9643).abs() < 5e-5, "{k:?}");
        // The printed omega_n = 6.75 gives a different gain: the text is wrong, not the design.
        let wrong = pole_placement(&params(), SecondOrder { omega_n_rad_s: 6.75, zeta: 0.8 }).unwrap();
        assert!((wrong[0].k_continuous[(0, 0)] - 6.0267).abs() > 1.0);
    }

    #[test]
    fn placed_poles_are_the_closed_loop_eigenvalues_on_every_axis() {
        let d = pole_placement(&params(), THESIS_POLES).unwrap();
        let ts = params().sample_time_s;
        let want_s = THESIS_POLES.poles();
        let want_z = THESIS_POLES.discrete_poles(ts);
        for axis in &d {
            for i in 0..2 {
                assert!((axis.poles_continuous[i].re - want_s[i].re).abs() < 1e-9, "{:?}", axis.axis);
                assert!((axis.poles_continuous[i].im - want_s[i].im).abs() < 1e-9);
                assert!((axis.poles_discrete[i].re - want_z[i].re).abs() < 1e-9);
                assert!((axis.poles_discrete[i].im - want_z[i].im).abs() < 1e-9);
            }
        }
        assert!((want_s[0].re + 8.0).abs() < 1e-12 && (want_s[0].im - 6.0).abs() < 1e-12);
    }

    #[test]
    fn discrete_pole_placement_is_close_to_continuous_at_100_hz() {
        let d = pole_placement(&params(), THESIS_POLES).unwrap();
        let (kc, kd) = (d[0].k_continuous, d[0].k_discrete);
        assert!((kd[(0, 0)] / kc[(0, 0)] - 1.0).abs() < 0.15, "{kc:?} {kd:?}");
        assert!(kd != kc);
    }

    #[test]
    fn lqr_gains_satisfy_their_riccati_equations() {
        let w = LqrWeights::thesis();
        let d = lqr_design(&params(), w).unwrap();
        for axis in &d {
            let (a, b) = params().axis_model(axis.axis);
            let (ad, bd) = zoh(&a, &b, 0.01).unwrap();
            let (_, pd) = axis.riccati.unwrap();
            assert!(dare_residual(&ad, &bd, &w.q2(), &Mat::from_rows([[w.r_axis(axis.axis)]]), &pd) <= 1e-9);
            for p in axis.poles_discrete {
                assert!(p.abs() < 1.0);
            }
        }
    }

    #[test]
    fn coupled_model_reproduces_the_gyroscopic_terms() {
        let p = params();
        let rates = [0.3, -0.5, 0.8];
        let h = 0.02;
        let (a, _) = p.coupled_model(rates, h);
        let x = Mat::<f64, 6, 1>::from_rows([[0.0], [rates[0]], [0.0], [rates[1]], [0.0], [rates[2]]]);
        let xdot = a * x;
        let [ixx, iyy, izz] = p.inertia_kg_m2;
        let [pr, qr, rr] = rates;
        assert!((xdot[(1, 0)] - ((iyy - izz) * qr * rr - qr * h) / ixx).abs() < 1e-12);
        assert!((xdot[(3, 0)] - ((izz - ixx) * pr * rr + pr * h) / iyy).abs() < 1e-12);
        assert!((xdot[(5, 0)] - (ixx - iyy) * pr * qr / izz).abs() < 1e-12);
    }

    #[test]
    fn time_varying_lqr_converges_to_the_steady_state_dlqr_at_hover() {
        let p = params();
        let w = LqrWeights::thesis();
        let steady = TvLqr::new(p, w).unwrap();
        let mut tv = TvLqr::from_weights(p, w).unwrap();
        for _ in 0..3000 {
            tv.update([0.0; 3], 0.0).unwrap();
        }
        assert!((*tv.k() - *steady.k()).max_abs() < 1e-9 * steady.k().max_abs());
        // Decoupled at hover: the roll row of K equals the per-axis DLQR.
        let per_axis = lqr_design(&p, w).unwrap();
        assert!((steady.k()[(0, 0)] - per_axis[0].k_discrete[(0, 0)]).abs() < 1e-9);
        assert!((steady.k()[(0, 1)] - per_axis[0].k_discrete[(0, 1)]).abs() < 1e-9);
        assert!(steady.k()[(0, 2)].abs() < 1e-12);
    }

    #[test]
    fn the_forward_recursion_starts_small_and_grows_to_the_dlqr() {
        let p = params();
        let w = LqrWeights::thesis();
        let steady = TvLqr::new(p, w).unwrap();
        let mut tv = TvLqr::starting(p, w, TvStart::Forward).unwrap();
        let first = *tv.update([0.0; 3], 0.0).unwrap();
        // The thesis's first gain on roll, [angle, rate]: about [0.016, 3.16].
        let (k_angle, k_rate) = (first[(0, 0)], first[(0, 1)]);
        assert!((k_angle - 0.016).abs() < 0.004 && (k_rate - 3.16).abs() < 0.3, "{k_angle} {k_rate}");
        let mut last = k_angle;
        for _ in 0..3000 {
            let k = tv.update([0.0; 3], 0.0).unwrap()[(0, 0)];
            assert!(k >= last - 1e-12, "the angle gain grows monotonically");
            last = k;
        }
        assert!((*tv.k() - *steady.k()).max_abs() < 1e-6 * steady.k().max_abs());
        // Arming again starts from P0 again.
        tv.restart();
        assert!((tv.update([0.0; 3], 0.0).unwrap()[(0, 0)] - k_angle).abs() < 1e-12);
    }

    #[test]
    fn time_varying_lqr_couples_the_axes_when_rotating() {
        let mut tv = TvLqr::new(params(), LqrWeights::thesis()).unwrap();
        for _ in 0..50 {
            tv.update([0.0, 2.0, 3.0], 0.0).unwrap();
        }
        // Roll input now reacts to pitch rate (through the r q coupling).
        assert!(tv.k()[(0, 3)].abs() > 1e-4, "{:?}", tv.k());
        assert!(tv.update([f64::NAN, 0.0, 0.0], 0.0).is_err());
        assert!(tv.k().is_finite());
    }

    #[test]
    fn the_robust_lqr_puts_every_pole_inside_its_prescribed_radius() {
        let p = params();
        let w = LqrWeights::thesis();
        for decay in [0.0, 2.0, 5.0] {
            let rho = libm::exp(-decay * p.sample_time_s);
            for a in robust_lqr_design(&p, w, decay).unwrap() {
                let radius = spectral_radius(&a.closed_loop());
                assert!(radius < rho, "{:?} decay {decay}: {radius} >= {rho}", a.axis);
                // A roll right of the setpoint commands a roll-left input,
                // and input the motors already apply is taken off the command.
                assert!(a.k[0] > 0.0 && a.k[1] > 0.0 && a.k[2] > 0.0, "{a:?}");
                // The model is the motors' lag held over a sample.
                let m0 = libm::exp(-p.sample_time_s / p.motor_time_constant_s);
                assert!((a.model[0] - m0).abs() < 1e-9 && (a.model[0] + a.model[1] - 1.0).abs() < 1e-9);
            }
        }
        // A faster prescribed decay is a faster loop: higher angle gain.
        let (slow, fast) = (robust_lqr_design(&p, w, 0.0).unwrap(), robust_lqr_design(&p, w, 4.0).unwrap());
        assert!(fast[0].k[0] > 2.0 * slow[0].k[0]);
        // The closed form is the general ZOH of the lagged axis, with and
        // without the rotors' spin-up reaction.
        let (g, tau, ts) = (p.input_gain(Axis::Yaw), p.motor_time_constant_s, p.sample_time_s);
        for r in [0.0, p.yaw_reaction_s] {
            let a = Mat::from_rows([[0.0, 1.0, 0.0], [0.0, 0.0, g * (1.0 - r / tau)], [0.0, 0.0, -1.0 / tau]]);
            let b = Mat::from_rows([[0.0], [g * r / tau], [1.0 / tau]]);
            let (ad, bd) = zoh(&a, &b, ts).unwrap();
            let (ad_c, bd_c) = lagged_axis_zoh(g, tau, r, ts);
            assert!((ad - ad_c).max_abs() < 1e-12 && (bd - bd_c).max_abs() < 1e-12, "{ad:?} {ad_c:?} {bd:?} {bd_c:?}");
        }
        let no_lag = AttitudeParams { motor_time_constant_s: 0.0, ..p };
        assert!(robust_lqr_design(&no_lag, w, 0.0).is_err());
        assert!(robust_lqr_design(&p, w, f64::NAN).is_err() && robust_lqr_design(&p, w, -1.0).is_err());
    }

    #[test]
    fn yaw_uses_the_torque_input_gain() {
        let p = params();
        assert_eq!(p.input_gain(Axis::Yaw), 1.0 / p.inertia_kg_m2[2]);
        assert_eq!(p.input_gain(Axis::Pitch), 0.29 / p.inertia_kg_m2[1]);
    }

    #[test]
    fn a_yaw_command_step_kicks_the_plant_at_once_by_the_rotors_spin_up() {
        use crate::mixer::Mixer;
        use crate::plant::rigid_body::{Inputs, RigidBodyState, derivative, rotor_wrench};
        let af = Airframe::quad_plus();
        let p = params();
        // About 0.31 s on the thesis's quad: ten times the motors' lag.
        let ratio = p.yaw_reaction_s / p.motor_time_constant_s;
        assert!((0.2..0.6).contains(&p.yaw_reaction_s) && ratio > 8.0, "{} s", p.yaw_reaction_s);
        // At hover, a step of the yaw command through the mixer to rotor speeds.
        let w0 = (af.mass_kg * af.gravity_m_s2 / 4.0 / af.thrust_coeff_n_s2_rad2).sqrt();
        let s = RigidBodyState { rotor_speed_rad_s: [w0; 4], ..RigidBodyState::default() };
        let mixer = Mixer::<f64>::new(af.rotors(), af.yaw_torque_per_thrust_m(), 0.0, 100.0);
        let du = 0.01;
        let thrust = mixer.mix_unlimited([af.mass_kg * af.gravity_m_s2, 0.0, 0.0, du]);
        let target = thrust.map(|t| (t / af.thrust_coeff_n_s2_rad2).sqrt());
        let kick = derivative(&af, &s, &Inputs { rotor_speed_target_rad_s: target, ..Inputs::default() });
        // The drag torque has not moved yet; the spin-up pushes the same way as it will.
        let r_dot = kick.rate_dot_frd_rad_s2[2];
        let model = ratio * du / af.inertia_kg_m2[2];
        assert!(r_dot * du > 0.0 && (r_dot - model).abs() < 0.02 * model, "{r_dot} vs {model}");
        assert!(rotor_wrench(&af, &s.rotor_speed_rad_s).torque_frd_n_m[2].abs() < 1e-12);
    }
}
