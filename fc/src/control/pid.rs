//! Cascaded attitude control as PX4 and ArduPilot fly it: an angle P loop
//! gives a body-rate setpoint, a rate PID gives the angular acceleration,
//! scaled by inertia (and arm length) to the control inputs.
//!
//! Gains are in physical units (angular acceleration per rate error), so
//! they carry across airframes; the angle P defaults are PX4's (MC_ROLL_P 6.5,
//! MC_YAW_P 2.8).

use super::{AttitudeSetpoint, AttitudeState, ControlInputs, angle_error, axis_saturated};
use common::mixer::Saturation;

/// Gains and limits of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPid {
    pub angle_p: f32,
    pub rate_p: f32,
    pub rate_i: f32,
    pub rate_d: f32,
}

/// Configuration of the cascaded controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidConfig {
    pub axes: [AxisPid; 3],
    /// Rate integrator limit [rad/s^2].
    pub i_max: f32,
    /// Rate setpoint limits [rad/s] (roll/pitch, yaw).
    pub rate_max: [f32; 3],
    /// Control input per angular acceleration: `I/l` (roll, pitch), `I` (yaw).
    pub input_per_accel: [f32; 3],
}

#[derive(Clone, Debug)]
pub struct CascadedPid {
    cfg: PidConfig,
    integrator: [f32; 3],
    last_rate: Option<[f32; 3]>,
}

impl CascadedPid {
    pub fn new(cfg: PidConfig) -> Self {
        Self { cfg, integrator: [0.0; 3], last_rate: None }
    }

    pub fn set_config(&mut self, cfg: PidConfig) {
        self.cfg = cfg;
    }

    pub fn reset(&mut self) {
        self.integrator = [0.0; 3];
        self.last_rate = None;
    }

    pub fn step(&mut self, sp: &AttitudeSetpoint, x: &AttitudeState, sat: &Saturation, dt: f32) -> ControlInputs {
        let e = angle_error(x, sp);
        let mut u = [0.0; 3];
        for i in 0..3 {
            let a = self.cfg.axes[i];
            let rate_sp = (sp.rate_frd_rad_s[i] - a.angle_p * e[i]).clamp(-self.cfg.rate_max[i], self.cfg.rate_max[i]);
            let rate_err = rate_sp - x.rate_frd_rad_s[i];
            // Derivative on the measurement: no kick on setpoint steps.
            let rate_dot = match self.last_rate {
                Some(prev) if dt > 0.0 => (x.rate_frd_rad_s[i] - prev[i]) / dt,
                _ => 0.0,
            };
            if !axis_saturated(sat, i) {
                self.integrator[i] =
                    (self.integrator[i] + a.rate_i * rate_err * dt).clamp(-self.cfg.i_max, self.cfg.i_max);
            }
            let accel = a.rate_p * rate_err + self.integrator[i] - a.rate_d * rate_dot;
            u[i] = accel * self.cfg.input_per_accel[i];
        }
        self.last_rate = Some(x.rate_frd_rad_s);
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> PidConfig {
        let axis = AxisPid { angle_p: 6.5, rate_p: 25.0, rate_i: 20.0, rate_d: 0.3 };
        PidConfig { axes: [axis; 3], i_max: 30.0, rate_max: [3.8, 3.8, 3.5], input_per_accel: [0.06, 0.06, 0.034] }
    }

    #[test]
    fn angle_error_becomes_a_limited_rate_demand() {
        let mut c = CascadedPid::new(cfg());
        let sp = AttitudeSetpoint { euler_rad: [1.5, 0.0, 0.0], ..AttitudeSetpoint::default() };
        let u = c.step(&sp, &AttitudeState::default(), &Saturation::default(), 0.01);
        // Rate setpoint clamps at 3.8 rad/s: u = (25 * 3.8 + 20 * 3.8 * 0.01) * 0.06.
        assert!((u[0] - (25.0 * 3.8 + 0.76) * 0.06).abs() < 1e-4, "{u:?}");
    }

    #[test]
    fn integrators_hold_on_the_axes_the_mixer_could_not_serve() {
        // A steady small error on every axis: an integrating axis's command
        // grows from sample to sample, a held one stays. Roll and pitch hold
        // when the mixer limits roll/pitch or the collective; yaw holds when
        // it limits yaw or roll/pitch (yaw is given up first).
        let sp = AttitudeSetpoint { euler_rad: [0.05, 0.05, 0.05], ..AttitudeSetpoint::default() };
        let x = AttitudeState::default();
        let growing = |sat: Saturation| {
            let mut c = CascadedPid::new(cfg());
            let first = c.step(&sp, &x, &sat, 0.01);
            let later = (0..20).map(|_| c.step(&sp, &x, &sat, 0.01)).last().unwrap();
            core::array::from_fn::<bool, 3, _>(|i| (later[i] - first[i]).abs() > 1e-4)
        };
        let none = Saturation::default();
        assert_eq!(growing(none), [true; 3], "unlimited: every axis integrates");
        assert_eq!(growing(Saturation { roll_pitch: true, ..none }), [false; 3]);
        assert_eq!(growing(Saturation { collective: true, ..none }), [false, false, true]);
        assert_eq!(growing(Saturation { yaw: true, ..none }), [true, true, false]);
    }

    #[test]
    fn derivative_acts_on_measured_rate_only() {
        let mut c = CascadedPid::new(cfg());
        let x = AttitudeState::default();
        c.step(&AttitudeSetpoint::default(), &x, &Saturation::default(), 0.01);
        let sp = AttitudeSetpoint { rate_frd_rad_s: [1.0, 0.0, 0.0], ..AttitudeSetpoint::default() };
        let u = c.step(&sp, &x, &Saturation::default(), 0.01);
        assert!(u[0] > 0.0 && u[0] < 2.0, "no derivative kick: {u:?}");
    }
}
