//! External disturbances: constant force and torque, and seeded gusts.
//!
//! Gusts are first-order Gauss-Markov processes (exponentially correlated
//! noise, the discrete form of a Dryden filter of order one) on the force in
//! NED and the torque in FRD, advanced once per integration step.

use crate::frame::{Vec3, add};
use crate::rng::Rng;

/// Gust intensity and correlation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GustSpec {
    pub force_sigma_n: f64,
    pub torque_sigma_n_m: f64,
    pub correlation_time_s: f64,
}

/// What acts on the vehicle besides gravity and its rotors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DisturbanceSpec {
    pub force_ned_n: Vec3<f64>,
    pub torque_frd_n_m: Vec3<f64>,
    pub gust: Option<GustSpec>,
}

/// The disturbance generator.
#[derive(Clone, Debug)]
pub struct Disturbance {
    spec: DisturbanceSpec,
    rng: Rng,
    gust_force_ned_n: Vec3<f64>,
    gust_torque_frd_n_m: Vec3<f64>,
}

impl Disturbance {
    pub fn new(spec: DisturbanceSpec, rng: Rng) -> Self {
        Self { spec, rng, gust_force_ned_n: [0.0; 3], gust_torque_frd_n_m: [0.0; 3] }
    }

    pub fn spec(&self) -> &DisturbanceSpec {
        &self.spec
    }

    pub fn set_spec(&mut self, spec: DisturbanceSpec) {
        self.spec = spec;
    }

    /// Advance the gust processes by `dt_s`.
    pub fn advance(&mut self, dt_s: f64) {
        let Some(g) = self.spec.gust else { return };
        let a = libm::exp(-dt_s / g.correlation_time_s.max(1e-6));
        let k = libm::sqrt(1.0 - a * a);
        for i in 0..3 {
            self.gust_force_ned_n[i] = a * self.gust_force_ned_n[i] + k * g.force_sigma_n * self.rng.gaussian();
            self.gust_torque_frd_n_m[i] =
                a * self.gust_torque_frd_n_m[i] + k * g.torque_sigma_n_m * self.rng.gaussian();
        }
    }

    pub fn force_ned_n(&self) -> Vec3<f64> {
        add(self.spec.force_ned_n, self.gust_force_ned_n)
    }

    pub fn torque_frd_n_m(&self) -> Vec3<f64> {
        add(self.spec.torque_frd_n_m, self.gust_torque_frd_n_m)
    }
}
