//! The output stages.
//!
//! The "+" quad: collective thrust and control inputs to ESC pulses.
//! `common::mixer` allocates rotor thrusts with saturation priority; here
//! each thrust becomes an ESC command through eq. 3.36 inverted
//! (`x = pulse - 1000 us`, `F = a2 x^2 + a1 x + a0`).
//!
//! The thrust-vectoring quad ([`TiltOutputStage`]): rotor speeds to ESC
//! pulses (speed-controlled ESCs, linear from stopped at 1000 us to the
//! airframe's top speed at 2000 us; the spin direction is the motor's
//! wiring), tilts to servo pulses (1500 us upright, +-500 us at the tilt
//! limit).
//!
//! Disarmed, every ESC output is the 1000 us disarmed pulse.

use crate::control::scheduled::ScheduledOutput;
use common::airframe::Airframe;
use common::mixer::{Mixer, Saturation};
use common::plant::tiltrotor::TiltAirframe;

/// Pulse that keeps an ESC disarmed (motor stopped).
pub const DISARMED_PULSE_US: u16 = 1000;
pub const MAX_PULSE_US: u16 = 2000;
/// Servo pulse of an upright rotor; the tilt limit is +-500 us from it.
pub const SERVO_CENTRE_US: u16 = 1500;
const SERVO_HALF_SPAN_US: f32 = 500.0;

/// What the outputs are.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    pub esc_pulse_us: [u16; 4],
    /// Tilt servos of rotors 1-4 (0: the airframe has none).
    pub servo_pulse_us: [u16; 4],
    pub rotor_thrust_n: [f32; 4],
    pub saturation: Saturation,
}

#[derive(Clone, Copy, Debug)]
pub struct OutputStage {
    mixer: Mixer<f32>,
    esc: [f32; 3],
    command_max: f32,
    /// 1000 us of pulse span over the ESC's command range (a product in the loop, not a division).
    pulse_per_command: f32,
    /// a1^2, 4 a2 and 1 / (2 a2) of the quadratic's root, computed once.
    inverse: [f32; 3],
    thrust_total_max_n: f32,
}

impl OutputStage {
    pub fn new(af: &Airframe) -> Self {
        Self::with_yaw_per_thrust(af, af.yaw_torque_per_thrust_m() as f32).expect("a valid airframe's allocation")
    }

    /// `af`'s rotors and ESCs, the yaw allocated at `yaw_per_thrust_m` (d/b
    /// of the vehicle's model, MDL_KD / MDL_KT); `None` if that allocation
    /// has no inverse.
    pub fn with_yaw_per_thrust(af: &Airframe, yaw_per_thrust_m: f32) -> Option<Self> {
        let mixer =
            Mixer::try_new(af.rotors(), yaw_per_thrust_m, af.rotor_thrust_min_n as f32, af.rotor_thrust_max_n as f32)?;
        Some(Self {
            mixer,
            esc: [af.esc.a2 as f32, af.esc.a1 as f32, af.esc.a0 as f32],
            command_max: af.esc.command_max as f32,
            pulse_per_command: 1000.0 / af.esc.command_max as f32,
            inverse: {
                let (a2, a1) = (af.esc.a2 as f32, af.esc.a1 as f32);
                [a1 * a1, 4.0 * a2, 0.5 / a2]
            },
            thrust_total_max_n: 4.0 * af.rotor_thrust_max_n as f32,
        })
    }

    /// Total thrust of a normalised thrust setpoint (linear: 1 = all rotors at full thrust).
    /// `[U_roll, U_pitch, U_yaw]` that `out`'s rotor thrusts make: the
    /// inputs after the mixer's limits.
    pub fn achieved(&self, out: &Outputs) -> [f32; 3] {
        let u = self.mixer.unmix(out.rotor_thrust_n);
        [u[1], u[2], u[3]]
    }

    pub fn collective_n(&self, thrust: f32) -> f32 {
        thrust.clamp(0.0, 1.0) * self.thrust_total_max_n
    }

    /// ESC command 0..=command_max for a rotor thrust (eq. 3.36 inverted).
    pub fn command_for_thrust(&self, thrust_n: f32) -> f32 {
        let [a1_sq, four_a2, inv_two_a2] = self.inverse;
        let [_, a1, a0] = self.esc;
        if !(thrust_n > a0) {
            return 0.0;
        }
        let x = (libm::sqrtf(a1_sq + four_a2 * (thrust_n - a0)) - a1) * inv_two_a2;
        x.clamp(0.0, self.command_max)
    }

    pub fn run(&self, armed: bool, thrust: f32, u: [f32; 3]) -> Outputs {
        if !armed {
            return Outputs { esc_pulse_us: [DISARMED_PULSE_US; 4], ..Outputs::default() };
        }
        let out = self.mixer.mix([self.collective_n(thrust), u[0], u[1], u[2]]);
        let mut pulses = [DISARMED_PULSE_US; 4];
        for i in 0..4 {
            let x = self.command_for_thrust(out.rotor_thrust_n[i]);
            pulses[i] = (DISARMED_PULSE_US as f32 + libm::roundf(x * self.pulse_per_command)) as u16;
        }
        Outputs {
            esc_pulse_us: pulses,
            rotor_thrust_n: out.rotor_thrust_n,
            saturation: out.saturation,
            ..Outputs::default()
        }
    }
}

/// The yaw command shaped for the rotors' spin-up: a rotor sped up or
/// slowed for yaw kicks the body the same way through its inertia before
/// its drag torque follows, about ten times the command at first on the
/// thesis's quad, which drives a yaw loop tuned on the double integrator
/// from one ESC limit to the other every sample. The first-order lag of
/// time constant `MDL_JR / (2 MDL_KD Omega_hover)` cancels that lead
/// ([`common::design::attitude::spin_up_alpha`]): the body then feels the
/// yaw command through the motors' lag alone, as the designs model it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpinUpFilter {
    alpha: f32,
    /// The command allocated last sample, and the one before it.
    last: f32,
    before: f32,
}

impl SpinUpFilter {
    /// `alpha` 1: no filter (a model without rotor inertia).
    pub fn new(alpha: f32) -> Self {
        Self { alpha, last: 0.0, before: 0.0 }
    }

    /// The yaw command to allocate for the law's `u`. `held`: the mixer
    /// could not serve yaw last sample, so the filter does not wind up
    /// with a command that never acted (it may still unwind).
    pub fn shape(&mut self, u: f32, held: bool) -> f32 {
        let y = self.last + self.alpha * (u - self.last);
        self.before = self.last;
        if !held || y.abs() < self.last.abs() {
            self.last = y;
        }
        y
    }

    /// The law's command that the yaw `achieved` this sample (after the
    /// mixer's limits) answers: the filter run backwards.
    pub fn command_of(&self, achieved: f32) -> f32 {
        self.before + (achieved - self.before) / self.alpha
    }

    /// A new model's filter, its state kept (the rotors are where they are).
    pub fn set_alpha(&mut self, alpha: f32) {
        self.alpha = alpha;
    }

    pub fn reset(&mut self) {
        (self.last, self.before) = (0.0, 0.0);
    }
}

/// The thrust-vectoring quad's ESCs and tilt servos.
#[derive(Clone, Copy, Debug)]
pub struct TiltOutputStage {
    rotor_speed_max_rad_s: f32,
    tilt_max_rad: f32,
    thrust_coeff: f32,
}

impl TiltOutputStage {
    pub fn new(af: &TiltAirframe) -> Self {
        Self {
            rotor_speed_max_rad_s: af.rotor_speed_max_rad_s as f32,
            tilt_max_rad: af.tilt_max_rad as f32,
            thrust_coeff: af.thrust_coeff as f32,
        }
    }

    /// ESC pulse for a rotor speed (its magnitude; the sign is the motor's).
    pub fn esc_pulse_us(&self, speed_rad_s: f32) -> u16 {
        let x = (libm::fabsf(speed_rad_s) / self.rotor_speed_max_rad_s).clamp(0.0, 1.0);
        DISARMED_PULSE_US + libm::roundf(x * 1000.0) as u16
    }

    /// Rotor speed magnitude an ESC pulse commands.
    pub fn speed_rad_s(&self, pulse_us: u16) -> f32 {
        let x = (pulse_us.clamp(DISARMED_PULSE_US, MAX_PULSE_US) - DISARMED_PULSE_US) as f32 / 1000.0;
        x * self.rotor_speed_max_rad_s
    }

    pub fn servo_pulse_us(&self, tilt_rad: f32) -> u16 {
        let x = (tilt_rad / self.tilt_max_rad).clamp(-1.0, 1.0);
        (SERVO_CENTRE_US as f32 + libm::roundf(x * SERVO_HALF_SPAN_US)) as u16
    }

    /// Tilt a servo pulse commands (a pulse outside 1000-2000 us is clamped).
    pub fn tilt_rad(&self, pulse_us: u16) -> f32 {
        let d = pulse_us.clamp(DISARMED_PULSE_US, MAX_PULSE_US) as f32 - SERVO_CENTRE_US as f32;
        d / SERVO_HALF_SPAN_US * self.tilt_max_rad
    }

    /// Outputs for the controller's command with every speed scaled by
    /// `speed_scale` (the collective). Disarmed: ESCs stopped, rotors upright.
    pub fn run(&self, armed: bool, cmd: &ScheduledOutput, speed_scale: f32) -> Outputs {
        if !armed {
            return Outputs {
                esc_pulse_us: [DISARMED_PULSE_US; 4],
                servo_pulse_us: [SERVO_CENTRE_US; 4],
                ..Outputs::default()
            };
        }
        let mut out = Outputs::default();
        for i in 0..4 {
            out.esc_pulse_us[i] = self.esc_pulse_us(cmd.rotor_speed_rad_s[i] * speed_scale);
            out.servo_pulse_us[i] = self.servo_pulse_us(cmd.tilt_rad[i]);
            let w = self.speed_rad_s(out.esc_pulse_us[i]);
            out.rotor_thrust_n[i] = self.thrust_coeff * w * w;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disarmed_outputs_the_disarmed_pulse_whatever_the_demand() {
        let s = OutputStage::new(&Airframe::quad_plus());
        assert_eq!(s.run(false, 0.9, [5.0, 0.0, 0.0]).esc_pulse_us, [1000; 4]);
    }

    #[test]
    fn hover_thrust_gives_the_documents_hover_pulse() {
        let af = Airframe::quad_plus();
        let s = OutputStage::new(&af);
        let hover = (af.mass_kg * af.gravity_m_s2 / (4.0 * af.rotor_thrust_max_n)) as f32;
        let out = s.run(true, hover, [0.0; 3]);
        let p = out.esc_pulse_us;
        for x in p {
            assert!((1438..=1442).contains(&x), "{p:?}");
        }
        // The thrusts it reports (the rotor momentum the TV-LQR reads comes
        // from them): a quarter of the weight each.
        let quarter = (af.mass_kg * af.gravity_m_s2 / 4.0) as f32;
        for t in out.rotor_thrust_n {
            assert!((t - quarter).abs() < 1e-3 * quarter, "{t} N vs {quarter} N");
        }
        assert!(!out.saturation.any());
        // A roll demand past what the rotors can give is reported as such
        // (the PID's anti-windup holds on it), and so is a yaw one.
        let sat = s.run(true, hover, [50.0, 0.0, 0.0]).saturation;
        assert!(sat.roll_pitch && !sat.yaw, "{sat:?}");
        let sat = s.run(true, hover, [0.0, 0.0, 50.0]).saturation;
        assert!(sat.yaw && !sat.roll_pitch, "{sat:?}");
    }

    #[test]
    fn positive_roll_input_speeds_up_the_left_rotor() {
        let s = OutputStage::new(&Airframe::quad_plus());
        let p = s.run(true, 0.3, [0.5, 0.0, 0.0]).esc_pulse_us;
        assert!(p[3] > p[1], "rotor 4 (left) above rotor 2 (right): {p:?}");
        let p = s.run(true, 0.3, [0.0, 0.5, 0.0]).esc_pulse_us;
        assert!(p[0] > p[2], "pitch up: front rotor above rear: {p:?}");
    }

    #[test]
    fn tilt_pulses_map_speeds_and_tilts_both_ways() {
        let s = TiltOutputStage::new(&TiltAirframe::quad_tilt());
        // 500 rad/s top speed, 80 deg tilt limit.
        assert_eq!(s.esc_pulse_us(-250.0), 1500);
        assert_eq!(s.esc_pulse_us(900.0), 2000);
        assert_eq!(s.speed_rad_s(1500), 250.0);
        assert_eq!(s.servo_pulse_us(0.0), 1500);
        assert_eq!(s.servo_pulse_us(-40f32.to_radians()), 1250);
        assert!((s.tilt_rad(1750) - 40f32.to_radians()).abs() < 1e-6);
        let cmd = ScheduledOutput { rotor_speed_rad_s: [200.0, -200.0, 200.0, -200.0], tilt_rad: [0.1; 4], active: 0 };
        let off = s.run(false, &cmd, 1.0);
        assert_eq!((off.esc_pulse_us, off.servo_pulse_us), ([1000; 4], [1500; 4]));
        let on = s.run(true, &cmd, 0.5);
        assert_eq!(on.esc_pulse_us, [1200; 4], "half the speed at a quarter of the hover thrust");
        assert!(on.servo_pulse_us.iter().all(|&p| p > 1500));
        // Each rotor's thrust is k_p Omega^2 of the speed its pulse gives: at
        // hover speed, a quarter of the weight (to the pulse's 0.5 rad/s step).
        let af = TiltAirframe::quad_tilt();
        let w = af.hover_rotor_speed_rad_s() as f32;
        let hover = ScheduledOutput { rotor_speed_rad_s: [w, -w, w, -w], tilt_rad: [0.0; 4], active: 4 };
        let quarter = (af.mass_kg * af.gravity_m_s2 / 4.0) as f32;
        for t in s.run(true, &hover, 1.0).rotor_thrust_n {
            assert!((t - quarter).abs() < 0.01 * quarter, "{t} N vs {quarter} N");
        }
    }

    #[test]
    fn the_spin_up_filter_passes_a_held_command_whole_and_runs_backwards_exactly() {
        let mut f = SpinUpFilter::new(0.03);
        // A held command arrives whole; a step arrives at alpha of it first.
        assert!((f.shape(0.1, false) - 0.003).abs() < 1e-7);
        let mut y = 0.0;
        for _ in 0..2000 {
            y = f.shape(0.1, false);
        }
        assert!((y - 0.1).abs() < 1e-5, "{y}");
        // What the mixer achieved maps back to the law's command.
        let y = f.shape(-0.05, false);
        assert!((f.command_of(y) + 0.05).abs() < 1e-5, "{}", f.command_of(y));
        // Held by the mixer, it does not wind further; it may unwind.
        let mut held = SpinUpFilter::new(0.03);
        let first = held.shape(0.2, true);
        assert_eq!(held.shape(0.2, true), first, "no wind-up while held");
        assert!(held.shape(0.0, true).abs() <= first.abs());
        // No rotor inertia in the model: no filter.
        let mut none = SpinUpFilter::new(1.0);
        assert_eq!(none.shape(0.07, false), 0.07);
        held.reset();
        assert_eq!(held.shape(0.0, false), 0.0);
    }
}
