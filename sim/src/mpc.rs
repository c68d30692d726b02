//! Trajectory tracking for the thrust-vectoring quad by model predictive
//! control: document 001's announced next step ("an MPC whose inputs are the
//! tilt angles and one speed applied to all motors").
//!
//! Two loops. Inside, at 100 Hz, the scheduled LQR's hover set holds the
//! body level with yaw rate at zero. Outside, at 20 Hz, the MPC moves the
//! vehicle by tilting the rotors, with the body level: its inputs are
//! `u = [alpha_n, alpha_e, dOmega]`, the north and east tilts (rotors 1/3 and
//! 2/4 tilt in opposite senses, so their thrust moments cancel) and the
//! collective speed change. Its model, linearised at hover in NED, is
//! `vdot = (2 k_p Omega_h^2 [alpha_n, alpha_e], -8 k_p Omega_h dOmega) / m -
//! k_d v / m + d / m`, discretised by ZOH at 50 ms, horizon 20 (1 s).
//! `d` is a constant force the MPC does not know (wind); a disturbance
//! observer estimates it from the prediction error, so the hold is offset-free.
//!
//! The QP (states and inputs over the horizon as variables, the dynamics as
//! equalities; input bounds and rate bounds, the first against the input in
//! force) is solved by [`common::design::qp`] (OSQP's ADMM, in Rust, with
//! solution polishing). Its variables are ordered step by step
//! (`u_0, x_1, u_1, x_2, ...`), so the solver's system is a band a little over
//! two steps wide. It is set up and factorised once; every step changes only
//! its linear cost and bounds. Each solve is warm-started from the last plan
//! shifted by one step (states, inputs and the constraints' multipliers), the
//! usual start of a receding horizon; [`Start::Cold`] starts from zero, for
//! comparison. Solve time, iterations and whether the solver converged and
//! polished the plan are kept.
use super::fly_tilt::{controller_state, gain_table_for};
use common::design::qp::{Qp, QpData, QpSettings, QpStatus};
use common::design::zoh::zoh;
use common::frame::frd_from_zup;
use common::matrix::Mat;
use common::plant::tiltrotor::{TILT_ROTORS, TiltAirframe, TiltPlant, TiltState};
use fc::control::scheduled::{GainSet, ScheduledLqr, Switching};
use std::time::Duration;

const NX: usize = 6;
const NU: usize = 3;
/// Horizon (steps of [`MPC_TS`]).
pub const HORIZON: usize = 20;
pub const MPC_TS: f64 = 0.05;

/// Bounds of the MPC's inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcLimits {
    pub tilt_rad: f64,
    /// Collective change below / above hover speed.
    pub collective_rad_s: (f64, f64),
    /// Per MPC step (50 ms).
    pub tilt_rate_rad: f64,
    pub collective_rate_rad_s: f64,
}

impl MpcLimits {
    /// 30 deg of tilt, moved at most at 6 rad/s; -80..+150 rad/s collective.
    pub fn default_for(af: &TiltAirframe) -> Self {
        Self {
            tilt_rad: 30f64.to_radians().min(af.tilt_max_rad),
            collective_rad_s: (-80.0, 150.0),
            tilt_rate_rad: 6.0 * MPC_TS,
            collective_rate_rad_s: 400.0 * MPC_TS,
        }
    }
}

/// Weights: position and velocity error, input, input rate.
pub const Q_POS: f64 = 40.0;
pub const Q_VEL: f64 = 4.0;
pub const R_TILT: f64 = 2.0;
pub const R_COLLECTIVE: f64 = 1e-4;

/// A reference point: position and velocity (NED).
pub type Reference = [f64; NX];

/// Where each solve starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// From zero.
    Cold,
    /// From the last solution, shifted one step along the horizon.
    Shifted,
}

/// One solve's statistics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveStats {
    pub time: Duration,
    pub iterations: u32,
    /// Residuals within `eps_abs`, `eps_rel` (always so for a plan that is
    /// returned: the iteration limit is an error).
    pub converged: bool,
    /// Polishing succeeded: the plan solves the KKT system of the active
    /// set ADMM found, so bounds it touches are met exactly.
    pub polished: bool,
}

/// The MPC.
pub struct Mpc {
    ad: Mat<f64, NX, NX>,
    bd: Mat<f64, NX, NU>,
    /// Effect of a unit force on the state over one step.
    ed: Mat<f64, NX, 3>,
    limits: MpcLimits,
    solver: Qp,
    start: Start,
    /// The last solution (primal, dual), for the warm start.
    last: Option<(Vec<f64>, Vec<f64>)>,
    /// Bounds of the constraint rows: dynamics (l = u), inputs, rates.
    l: Vec<f64>,
    u: Vec<f64>,
    q: Vec<f64>,
    /// The input in force (the first of the last plan).
    pub u_applied: [f64; NU],
    /// Estimated unknown force (NED) [N].
    pub disturbance_n: [f64; 3],
    predicted: Option<[f64; NX]>,
    pub stats: Vec<SolveStats>,
}

impl core::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Mpc").field("u_applied", &self.u_applied).field("solves", &self.stats.len()).finish()
    }
}

const N_VARS: usize = HORIZON * (NX + NU);
const N_DYN: usize = HORIZON * NX;
const N_BOX: usize = HORIZON * NU;
const N_RATE: usize = HORIZON * NU;

/// Step k's block is `[u_k, x_{k+1}]`: the order that keeps the solver's
/// system a narrow band.
fn x_index(k: usize, i: usize) -> usize {
    k * (NX + NU) + NU + i // x_{k+1}, k = 0..HORIZON
}

fn u_index(k: usize, i: usize) -> usize {
    k * (NX + NU) + i
}

impl Mpc {
    pub fn new(af: &TiltAirframe, limits: MpcLimits, start: Start) -> Result<Self, String> {
        Self::with_model_gain(af, limits, start, 1.0)
    }

    /// An MPC whose model takes each input to be `gain` times as effective
    /// as it is: a wrong actuator model, for checks that must notice one.
    pub fn with_model_gain(af: &TiltAirframe, limits: MpcLimits, start: Start, gain: f64) -> Result<Self, String> {
        let hover = af.hover_rotor_speed_rad_s();
        let (m, kd) = (af.mass_kg, af.body_drag_n_s_m);
        let mut a = Mat::<f64, NX, NX>::zeros();
        let mut b = Mat::<f64, NX, NU>::zeros();
        let mut e = Mat::<f64, NX, 3>::zeros();
        for i in 0..3 {
            a[(i, 3 + i)] = 1.0;
            a[(3 + i, 3 + i)] = -kd / m;
            e[(3 + i, i)] = 1.0 / m;
        }
        let side = 2.0 * af.thrust_coeff * hover * hover / m;
        b[(3, 0)] = side;
        b[(4, 1)] = side;
        b[(5, 2)] = -8.0 * af.thrust_coeff * hover / m;
        let b = b.scale(gain);
        let (ad, bd) = zoh(&a, &b, MPC_TS).map_err(|e| e.to_string())?;
        let (_, ed) = zoh(&a, &e, MPC_TS).map_err(|e| e.to_string())?;
        // Cost: sum (x - r)' Q (x - r) + u' R u.
        let qd = [Q_POS, Q_POS, Q_POS, Q_VEL, Q_VEL, Q_VEL];
        let rd = [R_TILT, R_TILT, R_COLLECTIVE];
        let mut p = Vec::new();
        for k in 0..HORIZON {
            for i in 0..NX {
                p.push((x_index(k, i), x_index(k, i), qd[i]));
            }
            for i in 0..NU {
                p.push((u_index(k, i), u_index(k, i), rd[i]));
            }
        }
        // Constraints: dynamics (equalities), input bounds, input rates.
        let mut t = Vec::new();
        for k in 0..HORIZON {
            for i in 0..NX {
                let row = k * NX + i;
                t.push((row, x_index(k, i), -1.0));
                if k > 0 {
                    for j in 0..NX {
                        if ad[(i, j)] != 0.0 {
                            t.push((row, x_index(k - 1, j), ad[(i, j)]));
                        }
                    }
                }
                for j in 0..NU {
                    if bd[(i, j)] != 0.0 {
                        t.push((row, u_index(k, j), bd[(i, j)]));
                    }
                }
            }
            for j in 0..NU {
                t.push((N_DYN + k * NU + j, u_index(k, j), 1.0));
                t.push((N_DYN + N_BOX + k * NU + j, u_index(k, j), 1.0));
                if k > 0 {
                    t.push((N_DYN + N_BOX + k * NU + j, u_index(k - 1, j), -1.0));
                }
            }
        }
        let rows = N_DYN + N_BOX + N_RATE;
        let (mut l, mut u) = (vec![0.0; rows], vec![0.0; rows]);
        let lo = [-limits.tilt_rad, -limits.tilt_rad, limits.collective_rad_s.0];
        let hi = [limits.tilt_rad, limits.tilt_rad, limits.collective_rad_s.1];
        let rate = [limits.tilt_rate_rad, limits.tilt_rate_rad, limits.collective_rate_rad_s];
        for k in 0..HORIZON {
            for j in 0..NU {
                l[N_DYN + k * NU + j] = lo[j];
                u[N_DYN + k * NU + j] = hi[j];
                l[N_DYN + N_BOX + k * NU + j] = -rate[j];
                u[N_DYN + N_BOX + k * NU + j] = rate[j];
            }
        }
        let q = vec![0.0; N_VARS];
        let settings = QpSettings { eps_abs: 1e-5, eps_rel: 1e-5, max_iter: 4000, ..QpSettings::default() };
        let data = QpData { n: N_VARS, p: &p, q: &q, a: &t, l: &l, u: &u };
        let solver = Qp::new(&data, settings).map_err(|e| format!("MPC setup: {e}"))?;
        Ok(Self {
            ad,
            bd,
            ed,
            limits,
            solver,
            start,
            last: None,
            l,
            u,
            q,
            u_applied: [0.0; NU],
            disturbance_n: [0.0; 3],
            predicted: None,
            stats: Vec::new(),
        })
    }

    /// The last solution moved one step along the horizon, its last step
    /// repeated: where the next solve starts.
    fn shifted(x: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let shift = |v: &[f64], base: usize, width: usize, out: &mut Vec<f64>| {
            for k in 0..HORIZON {
                let from = base + (k + 1).min(HORIZON - 1) * width;
                out.extend_from_slice(&v[from..from + width]);
            }
        };
        let (mut xs, mut ys) = (Vec::with_capacity(x.len()), Vec::with_capacity(y.len()));
        shift(x, 0, NX + NU, &mut xs);
        shift(y, 0, NX, &mut ys);
        shift(y, N_DYN, NU, &mut ys);
        shift(y, N_DYN + N_BOX, NU, &mut ys);
        (xs, ys)
    }

    pub fn limits(&self) -> &MpcLimits {
        &self.limits
    }

    /// One step from the measured state `x0` (NED position, velocity)
    /// toward `refs[k]` (for x_{k+1}); returns the input to apply.
    pub fn step(&mut self, x0: &[f64; NX], refs: &[Reference; HORIZON]) -> Result<[f64; NU], String> {
        // Disturbance observer: what the last prediction missed, as a force.
        if let Some(pred) = self.predicted {
            for i in 0..3 {
                let miss = x0[3 + i] - pred[3 + i];
                self.disturbance_n[i] += 0.3 * miss / self.ed[(3 + i, i)];
            }
        }
        let q_diag = [Q_POS, Q_POS, Q_POS, Q_VEL, Q_VEL, Q_VEL];
        for (k, r) in refs.iter().enumerate() {
            for i in 0..NX {
                self.q[x_index(k, i)] = -q_diag[i] * r[i];
            }
        }
        // Dynamics: -x_1 + B u_0 = -(A x0 + E d); -x_{k+1} + A x_k + B u_k = -E d.
        for k in 0..HORIZON {
            for i in 0..NX {
                let mut c: f64 = (0..3).map(|j| self.ed[(i, j)] * self.disturbance_n[j]).sum();
                if k == 0 {
                    c += (0..NX).map(|j| self.ad[(i, j)] * x0[j]).sum::<f64>();
                }
                self.l[k * NX + i] = -c;
                self.u[k * NX + i] = -c;
            }
        }
        // The first rate row is against the input in force.
        let rate = [self.limits.tilt_rate_rad, self.limits.tilt_rate_rad, self.limits.collective_rate_rad_s];
        for j in 0..NU {
            self.l[N_DYN + N_BOX + j] = self.u_applied[j] - rate[j];
            self.u[N_DYN + N_BOX + j] = self.u_applied[j] + rate[j];
        }
        let qp_err = |e: common::design::qp::QpError| format!("MPC QP: {e}");
        self.solver.update_lin_cost(&self.q).map_err(qp_err)?;
        self.solver.update_bounds(&self.l, &self.u).map_err(qp_err)?;
        match (self.start, &self.last) {
            (Start::Shifted, Some((x, y))) => {
                let (x, y) = Self::shifted(x, y);
                self.solver.warm_start(&x, &y).map_err(qp_err)?;
            }
            (Start::Shifted, None) => {}
            (Start::Cold, _) => self.solver.cold_start(),
        }
        let t0 = std::time::Instant::now();
        let sol = self.solver.solve();
        let time = t0.elapsed();
        match sol.status {
            QpStatus::Solved => {}
            QpStatus::MaxIterations => return Err("MPC QP not solved: iteration limit".into()),
            QpStatus::PrimalInfeasible => return Err("MPC QP not solved: constraints infeasible".into()),
        }
        let iterations = sol.iterations as u32;
        self.stats.push(SolveStats { time, iterations, converged: true, polished: sol.polished });
        let z = &sol.x;
        let u: [f64; NU] = core::array::from_fn(|j| z[u_index(0, j)]);
        self.last = Some((sol.x.clone(), sol.y.clone()));
        let mut pred = [0.0; NX];
        for i in 0..NX {
            pred[i] = (0..NX).map(|j| self.ad[(i, j)] * x0[j]).sum::<f64>()
                + (0..NU).map(|j| self.bd[(i, j)] * u[j]).sum::<f64>()
                + (0..3).map(|j| self.ed[(i, j)] * self.disturbance_n[j]).sum::<f64>();
        }
        self.predicted = Some(pred);
        self.u_applied = u;
        Ok(u)
    }
}

/// The MPC scenarios.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MpcScenario {
    /// Hold position against a constant wind force (NED) [N].
    HoverInWind { force_ned_n: [f64; 3] },
    /// A figure-eight of `amplitude_m` north (half east) per `period_s`.
    FigureEight { amplitude_m: f64, period_s: f64 },
    /// Go to `position_ned_m` from the start (a step at t = 0) and hold it.
    Step { position_ned_m: [f64; 3] },
}

impl MpcScenario {
    pub const HOVER: Self = Self::HoverInWind { force_ned_n: [1.0, -0.6, 0.0] };
    pub const EIGHT: Self = Self::FigureEight { amplitude_m: 2.0, period_s: 12.0 };
    /// Six metres north, six east and two up at once: far enough that the
    /// tilts and the collective spend most of the move on their bounds.
    pub const STEP: Self = Self::Step { position_ned_m: [6.0, 6.0, -2.0] };

    /// Position and velocity (NED, relative to the start) at `t`.
    pub fn reference(&self, t: f64) -> Reference {
        match *self {
            Self::HoverInWind { .. } => [0.0; NX],
            Self::FigureEight { amplitude_m: a, period_s } => {
                let w = 2.0 * core::f64::consts::PI / period_s;
                let (s1, c1) = (w * t).sin_cos();
                let (s2, c2) = (2.0 * w * t).sin_cos();
                [a * s1, 0.5 * a * s2, 0.0, a * w * c1, a * w * c2, 0.0]
            }
            Self::Step { position_ned_m: [n, e, d] } => [n, e, d, 0.0, 0.0, 0.0],
        }
    }
}

/// One sample of an MPC flight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcSample {
    pub time_s: f64,
    pub position_ned_m: [f64; 3],
    pub reference_ned_m: [f64; 3],
    pub mpc_input: [f64; NU],
    pub tilt_rad: [f64; 4],
    pub attitude_frd_rad: [f64; 3],
}

/// What an MPC flight shows.
#[derive(Clone, Debug)]
pub struct MpcFlight {
    pub samples: Vec<MpcSample>,
    /// Horizontal position error over the evaluation window [m].
    pub rms_error_m: f64,
    pub max_error_m: f64,
    pub stats: Vec<SolveStats>,
    pub limits: MpcLimits,
    pub inputs: Vec<[f64; NU]>,
    pub disturbance_estimate_n: [f64; 3],
}

/// Fly `scenario` for `seconds`; errors count after `settle_s`.
pub fn fly(af: TiltAirframe, scenario: MpcScenario, seconds: f64, settle_s: f64) -> Result<MpcFlight, String> {
    // The inner loop the MPC's weights were tuned over: the document's.
    let table = gain_table_for(&af, super::fly_tilt::TiltWeights::Document)?;
    fly_with(af, &table, scenario, seconds, settle_s, Start::Shifted, 1.0)
}

/// A flight by an MPC whose actuator model is `model_gain` times the
/// truth (1: as designed; see [`Mpc::with_model_gain`]).
pub fn fly_with(
    af: TiltAirframe,
    table: &[GainSet],
    scenario: MpcScenario,
    seconds: f64,
    settle_s: f64,
    start: Start,
    model_gain: f64,
) -> Result<MpcFlight, String> {
    // Inner loop: the hover set of the table (index 4, Table 1's fifth).
    let hover_set = table
        .iter()
        .min_by(|a, b| (a.phi0_rad.abs() + a.theta0_rad.abs()).total_cmp(&(b.phi0_rad.abs() + b.theta0_rad.abs())))
        .copied()
        .ok_or("empty gain table")?;
    let mut inner = ScheduledLqr::new(&[hover_set], Switching::HYSTERESIS, af.rotor_speed_max_rad_s as f32)
        .map_err(|e| format!("{e:?}"))?;
    let limits = MpcLimits::default_for(&af);
    let mut mpc = Mpc::with_model_gain(&af, limits, start, model_gain)?;
    let hover = hover_set.rotor_speed0_rad_s.map(|w| w as f64);
    let mut plant = TiltPlant::new(af, TiltState::hovering(hover));
    if let MpcScenario::HoverInWind { force_ned_n } = scenario {
        plant.set_disturbance(force_ned_n, [0.0; 3]);
    }
    let start = plant.state().position_ned_m;
    let decimation = (MPC_TS / af.sample_time_s).round() as usize;
    let samples_n = (seconds / af.sample_time_s).round() as usize;
    let mut samples = Vec::with_capacity(samples_n);
    let mut inputs = Vec::new();
    let mut u = [0.0; NU];
    for k in 0..samples_n {
        let t = k as f64 * af.sample_time_s;
        let s = *plant.state();
        let rel = [s.position_ned_m[0] - start[0], s.position_ned_m[1] - start[1], s.position_ned_m[2] - start[2]];
        if k % decimation == 0 {
            let x0 = [rel[0], rel[1], rel[2], s.velocity_ned_m_s[0], s.velocity_ned_m_s[1], s.velocity_ned_m_s[2]];
            let refs: [Reference; HORIZON] = core::array::from_fn(|j| scenario.reference(t + (j + 1) as f64 * MPC_TS));
            u = mpc.step(&x0, &refs)?;
            inputs.push(u);
        }
        // Inner loop: level, yaw rate zero.
        let e = s.euler_frd();
        let out = inner.step(&controller_state(s.rate_frd_rad_s, e), &[0.0; 5]);
        // The MPC's north/east tilts in the body frame (heading psi).
        let (sy, cy) = e.yaw_rad.sin_cos();
        let tilt_x = cy * u[0] + sy * u[1];
        let tilt_y_frd = -sy * u[0] + cy * u[1];
        // Rotor 2 is on the left (FRD -y): a tilt of -t on it and +t on rotor 4 pushes right.
        let tilt = [tilt_x, -tilt_y_frd, -tilt_x, tilt_y_frd];
        debug_assert!(frd_from_zup(af.rotor_position_zup(1))[1] < 0.0);
        let speeds: [f64; 4] =
            core::array::from_fn(|i| out.rotor_speed_rad_s[i] as f64 + TILT_ROTORS[i].speed_sign() * u[2]);
        plant.command(speeds, tilt);
        samples.push(MpcSample {
            time_s: t,
            position_ned_m: rel,
            reference_ned_m: {
                let r = scenario.reference(t);
                [r[0], r[1], r[2]]
            },
            mpc_input: u,
            tilt_rad: plant.state().tilt_rad,
            attitude_frd_rad: [e.roll_rad, e.pitch_rad, e.yaw_rad],
        });
        plant.run_sample();
        if !plant.state().position_ned_m.iter().all(|p| p.is_finite()) {
            return Err(format!("the vehicle left the model at {t:.2} s"));
        }
    }
    let errs: Vec<f64> = samples
        .iter()
        .filter(|s| s.time_s >= settle_s)
        .map(|s| {
            ((s.position_ned_m[0] - s.reference_ned_m[0]).powi(2)
                + (s.position_ned_m[1] - s.reference_ned_m[1]).powi(2))
            .sqrt()
        })
        .collect();
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len().max(1) as f64).sqrt();
    let max = errs.iter().copied().fold(0.0, f64::max);
    Ok(MpcFlight {
        samples,
        rms_error_m: rms,
        max_error_m: max,
        stats: mpc.stats.clone(),
        limits,
        inputs,
        disturbance_estimate_n: mpc.disturbance_n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fly_tilt::{SHIPPED_GAIN_TABLE, gain_table_from_json};

    /// How far past a bound an input may be: the solver's tolerance, scaled.
    const TOL: f64 = 1e-3;

    /// The inner loop's table: the shipped design (a test of its own checks
    /// it against a fresh one), so the flights need not run the trim.
    fn table() -> Vec<GainSet> {
        gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap()
    }

    fn check_constraints(f: &MpcFlight) {
        let l = f.limits;
        let mut prev = [0.0; NU];
        for u in &f.inputs {
            assert!(u[0].abs() <= l.tilt_rad + TOL && u[1].abs() <= l.tilt_rad + TOL, "tilt bound: {u:?}");
            assert!(
                u[2] >= l.collective_rad_s.0 - TOL && u[2] <= l.collective_rad_s.1 + TOL,
                "collective bound: {u:?}"
            );
            assert!(
                (u[0] - prev[0]).abs() <= l.tilt_rate_rad + TOL && (u[1] - prev[1]).abs() <= l.tilt_rate_rad + TOL,
                "tilt rate: {prev:?} -> {u:?}"
            );
            assert!((u[2] - prev[2]).abs() <= l.collective_rate_rad_s + TOL, "collective rate");
            prev = *u;
        }
    }

    #[test]
    fn the_mpc_holds_position_against_a_constant_wind_and_respects_its_constraints() {
        let af = TiltAirframe::quad_tilt();
        let table = table();
        let f = fly_with(af, &table, MpcScenario::HOVER, 10.0, 5.0, Start::Shifted, 1.0).unwrap();
        check_constraints(&f);
        assert!(f.max_error_m < 0.05, "held within {} m", f.max_error_m);
        // The observer takes up the wind (1, -0.6) N, with whatever else the
        // linear model misses (thrust lost to tilt, the inner loop's speed
        // changes): the same signs, most of the size.
        let d = f.disturbance_estimate_n;
        assert!(d[0] > 0.5 && d[1] < -0.15, "{d:?}");
        // The tilts lean into the wind: a wind pushing north and west needs thrust south and east.
        let u = f.inputs.last().unwrap();
        assert!(u[0] < 0.0 && u[1] > 0.0, "{u:?}");
        // The body stays nearly level: the tilts do the work. (Tilting the
        // north pair turns its propeller drag into a roll moment, which the
        // inner loop, proportional, holds with a small roll offset.)
        let att = f.samples.last().unwrap().attitude_frd_rad;
        assert!(att[0].abs() < 2.5f64.to_radians() && att[1].abs() < 2.5f64.to_radians(), "{att:?}");
    }

    #[test]
    fn the_mpc_flies_a_figure_eight_at_constant_altitude() {
        let af = TiltAirframe::quad_tilt();
        let table = table();
        let f = fly_with(af, &table, MpcScenario::EIGHT, 24.0, 6.0, Start::Shifted, 1.0).unwrap();
        check_constraints(&f);
        assert!(f.rms_error_m < 0.1, "RMS {} m", f.rms_error_m);
        let alt = f.samples.iter().map(|s| s.position_ned_m[2].abs()).fold(0.0, f64::max);
        assert!(alt < 0.05, "altitude drifted {alt} m");
        // It went round: both lobes of the eight were visited.
        let north = f.samples.iter().map(|s| s.position_ned_m[0]).fold(f64::MIN, f64::max);
        let south = f.samples.iter().map(|s| s.position_ned_m[0]).fold(f64::MAX, f64::min);
        assert!(north > 1.8 && south < -1.8, "{south}..{north}");
        // Every plan met the solver's tolerance (none stopped short and was taken
        // all the same) and was polished: the inputs checked above are the
        // QP's optimum on its active set, not an ADMM iterate near it.
        assert!(f.stats.iter().all(|s| s.converged && s.polished), "{:?}", f.stats.iter().find(|s| !s.polished));
    }

    /// The longest run of consecutive `true`.
    fn longest_run(xs: impl IntoIterator<Item = bool>) -> usize {
        xs.into_iter().fold((0, 0), |(run, best), x| if x { (run + 1, best.max(run + 1)) } else { (0, best) }).1
    }

    /// On a bound of size `bound` (either sign), to the solver's tolerance:
    /// absolute for bounds below one, relative above.
    fn at_bound(x: f64, bound: f64) -> bool {
        x.abs() >= bound - TOL * bound.max(1.0)
    }

    #[test]
    fn a_large_step_rides_the_tilt_and_rate_bounds_and_still_arrives() {
        let af = TiltAirframe::quad_tilt();
        let f = fly_with(af, &table(), MpcScenario::STEP, 6.0, 5.0, Start::Shifted, 1.0).unwrap();
        let l = f.limits;
        check_constraints(&f);
        // Every plan met the solver's tolerance. (Not all are polished: with the
        // collective on a bound too, polishing sometimes misses the active set.)
        assert!(f.stats.iter().all(|s| s.converged));
        // Rates as the rate rows see them: against the input in force, zero at the start.
        let rates: Vec<[f64; NU]> = f
            .inputs
            .iter()
            .scan([0.0; NU], |prev, u| {
                let d = core::array::from_fn(|j| u[j] - prev[j]);
                *prev = *u;
                Some(d)
            })
            .collect();
        for j in 0..2 {
            // Accelerating and braking at 30 deg: over half a second on the tilt bound.
            let on_tilt = longest_run(f.inputs.iter().map(|u| at_bound(u[j], l.tilt_rad)));
            assert!(on_tilt >= 10, "axis {j}: {on_tilt} samples on the tilt bound");
            // Reversing from +30 to -30 deg at 6 rad/s: several samples on the rate bound.
            let on_rate = longest_run(rates.iter().map(|d| at_bound(d[j], l.tilt_rate_rad)));
            assert!(on_rate >= 3, "axis {j}: {on_rate} samples on the tilt-rate bound");
        }
        // The climb: the collective ramps up at its rate bound.
        let on_rate = longest_run(rates.iter().map(|d| at_bound(d[2], l.collective_rate_rad_s)));
        assert!(on_rate >= 4, "{on_rate} samples on the collective-rate bound");
        // And it still arrives: within 2 cm of the point from 5 s on, in all
        // three axes, with an overshoot under 10 % of the step.
        let [n, e, d] = [6.0, 6.0, -2.0];
        assert!(f.max_error_m < 0.02, "horizontal error {} m after 5 s", f.max_error_m);
        for s in f.samples.iter().filter(|s| s.time_s >= 5.0) {
            assert!((s.position_ned_m[2] - d).abs() < 0.02, "{s:?}");
        }
        let past =
            |i: usize, to: f64| f.samples.iter().map(|s| (s.position_ned_m[i] - to) * to.signum()).fold(0.0, f64::max);
        assert!(
            past(0, n) < 0.6 && past(1, e) < 0.6 && past(2, d) < 0.2,
            "overshoot {} {} {} m",
            past(0, n),
            past(1, e),
            past(2, d)
        );
        // The tilts move it, not the body: level within 5 deg throughout.
        for s in &f.samples {
            assert!(
                s.attitude_frd_rad[0].abs() < 5f64.to_radians() && s.attitude_frd_rad[1].abs() < 5f64.to_radians(),
                "{s:?}"
            );
        }
    }

    #[test]
    fn without_its_bounds_the_first_plan_of_the_step_would_exceed_them() {
        let af = TiltAirframe::quad_tilt();
        let l = MpcLimits::default_for(&af);
        let refs: [Reference; HORIZON] = core::array::from_fn(|k| MpcScenario::STEP.reference((k + 1) as f64 * MPC_TS));
        let plan = |mpc: &Mpc| -> Vec<[f64; NU]> {
            let z = &mpc.last.as_ref().unwrap().0;
            (0..HORIZON).map(|k| core::array::from_fn(|j| z[u_index(k, j)])).collect()
        };
        // Bounds so wide that none is active: the unconstrained optimum.
        let wide =
            MpcLimits { tilt_rad: 1e3, collective_rad_s: (-1e5, 1e5), tilt_rate_rad: 1e3, collective_rate_rad_s: 1e5 };
        let mut free = Mpc::new(&af, wide, Start::Shifted).unwrap();
        let u = free.step(&[0.0; NX], &refs).unwrap();
        let free_plan = plan(&free);
        let peak = free_plan.iter().map(|u| u[0].abs().max(u[1].abs())).fold(0.0, f64::max);
        // From rest it would jump past the 6 rad/s rate at once, past 30 deg over the horizon,
        // and spin the rotors up faster than the collective rate allows.
        assert!(u[0] > 2.0 * l.tilt_rate_rad && u[1] > 2.0 * l.tilt_rate_rad, "{u:?}");
        assert!(peak > 2.0 * l.tilt_rad, "peak tilt {peak} rad");
        assert!(u[2] > 2.0 * l.collective_rate_rad_s, "{u:?}");
        // With the bounds, the first input sits on the rate bounds, the rest of the
        // plan on the tilt bound, and their multipliers are positive: each bound
        // holds the plan back (relaxing it would lower the cost).
        let mut bounded = Mpc::new(&af, l, Start::Shifted).unwrap();
        let u = bounded.step(&[0.0; NX], &refs).unwrap();
        assert!(at_bound(u[0], l.tilt_rate_rad) && at_bound(u[1], l.tilt_rate_rad), "{u:?}");
        assert!(at_bound(u[2], l.collective_rate_rad_s), "{u:?}");
        assert!(plan(&bounded)[1..5].iter().all(|u| at_bound(u[0], l.tilt_rad) && at_bound(u[1], l.tilt_rad)));
        let y = &bounded.last.as_ref().unwrap().1;
        let rate_row = |k: usize, j: usize| y[N_DYN + N_BOX + k * NU + j];
        let tilt_row = |k: usize, j: usize| y[N_DYN + k * NU + j];
        assert!(rate_row(0, 0) > 0.0 && rate_row(0, 1) > 0.0 && rate_row(0, 2) > 0.0);
        assert!(tilt_row(1, 0) > 0.0 && tilt_row(1, 1) > 0.0);
    }

    #[test]
    fn the_shifted_warm_start_finds_the_same_plan_in_fewer_iterations() {
        let af = TiltAirframe::quad_tilt();
        let table = table();
        let warm = fly_with(af, &table, MpcScenario::EIGHT, 6.0, 2.0, Start::Shifted, 1.0).unwrap();
        let cold = fly_with(af, &table, MpcScenario::EIGHT, 6.0, 2.0, Start::Cold, 1.0).unwrap();
        let mean = |f: &MpcFlight| f.stats.iter().map(|s| s.iterations as f64).sum::<f64>() / f.stats.len() as f64;
        assert!(mean(&warm) < 0.7 * mean(&cold), "warm {} vs cold {} iterations", mean(&warm), mean(&cold));
        // The same optimum either way: the same flight, to the solver's tolerance.
        for (w, c) in warm.samples.iter().zip(&cold.samples) {
            for i in 0..3 {
                assert!((w.position_ned_m[i] - c.position_ned_m[i]).abs() < 2e-3, "{w:?} vs {c:?}");
            }
        }
    }

    #[test]
    fn the_shifted_start_moves_every_block_one_step_and_repeats_the_last() {
        let x: Vec<f64> = (0..N_VARS).map(|i| i as f64).collect();
        let y: Vec<f64> = (0..N_DYN + N_BOX + N_RATE).map(|i| -(i as f64)).collect();
        let (xs, ys) = Mpc::shifted(&x, &y);
        assert_eq!((xs.len(), ys.len()), (x.len(), y.len()));
        assert_eq!(xs[x_index(0, 2)], x[x_index(1, 2)]);
        assert_eq!(xs[x_index(HORIZON - 1, 5)], x[x_index(HORIZON - 1, 5)]);
        assert_eq!(xs[u_index(3, 1)], x[u_index(4, 1)]);
        assert_eq!(xs[u_index(HORIZON - 1, 0)], x[u_index(HORIZON - 1, 0)]);
        assert_eq!(ys[N_DYN + N_BOX + 2 * NU], y[N_DYN + N_BOX + 3 * NU]);
    }
}
