//! The documents' own simulation (`fc-sitl fly --plant ideal`): the
//! vehicle's law fed the true state (the thesis's state: the Euler angles
//! and their exact rates), its torques applied as commanded (no motor lag,
//! no rotor limits), no sensor and no estimator; the rigid body integrated
//! by RK4 at 1 ms with the input held over each 10 ms sample. Laid beside the
//! documents' figures, it shows what the design alone does; the full plant
//! (`--plant full`) shows what a vehicle adds to it.

use super::fly::Flight;
use super::scenario::Scenario;
use common::airframe::Airframe;
use common::mixer::{Mixer, Saturation};
use common::param::{self, ParamSet};
use common::plant::sensor::{ImuSpec, Mpu6050};
use common::record::RecordSample;
use common::rng::Rng;
use fc::chain::PlusController;
use fc::control::{AttitudeSetpoint, AttitudeState};
use fc::params::plus_law;

/// Integration steps per control sample (1 ms at the thesis's 10 ms).
pub const SUBSTEPS: usize = 10;

const DEG: f64 = core::f64::consts::PI / 180.0;

/// The thesis's state: roll, pitch, yaw and the body rates p, q, r (FRD/NED).
pub(crate) type State = [f64; 6];

/// Euler-angle rates from body rates (Z-Y-X).
pub fn euler_rates(s: &State) -> [f64; 3] {
    let ([phi, theta], [p, q, r]) = ([s[0], s[1]], [s[3], s[4], s[5]]);
    let (sf, cf, ct, tt) = (phi.sin(), phi.cos(), theta.cos(), theta.tan());
    [p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct]
}

/// The rigid body's state derivative under body torque `tau_frd_n_m`
/// (Euler's equations, the Euler-angle kinematics).
fn derivative(s: &State, inertia: [f64; 3], tau_frd_n_m: [f64; 3]) -> State {
    let [ix, iy, iz] = inertia;
    let [p, q, r] = [s[3], s[4], s[5]];
    let [dphi, dtheta, dpsi] = euler_rates(s);
    [
        dphi,
        dtheta,
        dpsi,
        (tau_frd_n_m[0] + (iy - iz) * q * r) / ix,
        (tau_frd_n_m[1] + (iz - ix) * p * r) / iy,
        (tau_frd_n_m[2] + (ix - iy) * p * q) / iz,
    ]
}

/// One RK4 step of `h` seconds.
pub(crate) fn rk4(s: &State, h: f64, inertia: [f64; 3], tau: [f64; 3]) -> State {
    let add = |a: &State, b: &State, k: f64| -> State { core::array::from_fn(|i| a[i] + k * b[i]) };
    let k1 = derivative(s, inertia, tau);
    let k2 = derivative(&add(s, &k1, h / 2.0), inertia, tau);
    let k3 = derivative(&add(s, &k2, h / 2.0), inertia, tau);
    let k4 = derivative(&add(s, &k3, h), inertia, tau);
    core::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// What the ideal plant leaves out, put back one at a time: the layers of
/// realism between the documents' simulation and the full plant
/// (`fc-sitl reproduce`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Layers {
    /// Each rotor's thrust follows its command through the motors' lag.
    pub motor_lag: bool,
    /// Each rotor's thrust within its range, by the vehicle's mixer and
    /// its priorities (roll and pitch before yaw before collective).
    pub rotor_limits: bool,
    /// The law reads the body rates from the MPU-6050 model (its low-pass
    /// filter, quantisation and, with the scenario's sensor noise, noise;
    /// the gyro bias calibrated out); the angles stay the true ones.
    pub sensor: bool,
}

/// Fly `scenario` on the ideal plant of airframe `af` with its law designed
/// from `params` (the scenario's disturbances, gusts and sensor noise do
/// not apply: there is no sensor, and the documents' simulations have none).
pub fn fly(af: &Airframe, scenario: &Scenario, params: &ParamSet) -> Result<Flight, String> {
    fly_with(af, scenario, params, Layers::default())
}

/// [`fly`] with `layers` of the vehicle put back.
pub fn fly_with(af: &Airframe, scenario: &Scenario, params: &ParamSet, layers: Layers) -> Result<Flight, String> {
    scenario.validate()?;
    // The law is designed on the vehicle's model (MDL_*), the body is `af`.
    let ap = fc::params::model(params, af.sample_time_s as f32);
    let law = plus_law(params, &ap).map_err(|e| format!("the law does not design: {e}"))?;
    let mut law = PlusController::new(law);
    let init = scenario.initial_attitude_deg.map(|d| d * DEG);
    let mut s: State = [init[0], init[1], init[2], 0.0, 0.0, 0.0];
    let (dt, hover) = (af.sample_time_s, params.f32(param::THR_HOVER) as f64);
    let torque_arm = [af.arm_length_m, af.arm_length_m, 1.0];
    let rotors = layers.motor_lag || layers.rotor_limits;
    let mixer =
        Mixer::<f64>::new(af.rotors(), af.yaw_torque_per_thrust_m(), af.rotor_thrust_min_n, af.rotor_thrust_max_n);
    // The collective that holds the vehicle, on every rotor from the start.
    let weight_n = af.mass_kg * af.gravity_m_s2;
    let mut thrust_n = [weight_n / 4.0; 4];
    let mut sat = Saturation::default();
    let lag_per_substep =
        if layers.motor_lag { 1.0 - (-(dt / SUBSTEPS as f64) / af.motor_time_constant_s).exp() } else { 1.0 };
    let mut imu = layers.sensor.then(|| {
        let spec = ImuSpec { noisy: scenario.sensor_noise, ..ImuSpec::default() };
        Mpu6050::new(spec, Rng::stream(scenario.seed, 1))
    });
    let mut samples = Vec::with_capacity(scenario.samples);
    for k in 0..scenario.samples {
        let t = k as f64 * dt;
        let euler = scenario.reference_rad(t).map(|v| v as f32);
        let rate = scenario.reference_rate_rad_s(t).map(|v| v as f32);
        let sp = AttitudeSetpoint { euler_rad: euler, rate_frd_rad_s: rate, thrust: hover as f32 };
        let mut rates = euler_rates(&s);
        if let Some(imu) = &mut imu {
            let collective: f64 = thrust_n.iter().sum();
            imu.update(t, [s[3], s[4], s[5]], [0.0, 0.0, -collective / af.mass_kg]);
            let (gyro, bias) = (imu.read().gyro_frd_rad_s, imu.gyro_bias_rad_s());
            rates = core::array::from_fn(|i| gyro[i] - bias[i]);
        }
        let x = AttitudeState {
            euler_rad: [s[0], s[1], s[2]].map(|v| v as f32),
            rate_frd_rad_s: rates.map(|v| v as f32),
            rotor_momentum_z: 0.0,
        };
        // Without rotor limits the law never sees a saturation.
        let u = law.step(&sp, &x, &sat, dt as f32);
        samples.push(RecordSample {
            time_s: t,
            setpoint_rad: euler.map(|v| v as f64),
            attitude_rad: [s[0], s[1], s[2]],
            rate_setpoint_frd_rad_s: scenario.reference_rate_rad_s(t),
            rate_frd_rad_s: rates,
            control: u.map(|v| v as f64),
            thrust: hover,
            esc_pulse_us: [f64::NAN; 4],
            true_attitude_rad: [s[0], s[1], s[2]],
            accel_frd_m_s2: [f64::NAN; 3],
        });
        let command = [weight_n, u[0] as f64, u[1] as f64, u[2] as f64];
        let commanded_n = if layers.rotor_limits {
            let m = mixer.mix(command);
            sat = m.saturation;
            m.rotor_thrust_n
        } else {
            mixer.mix_unlimited(command)
        };
        // What the mixer achieved, for a law that models its motors.
        let achieved = mixer.unmix(commanded_n);
        law.applied([achieved[1] as f32, achieved[2] as f32, achieved[3] as f32]);
        for _ in 0..SUBSTEPS {
            let tau: [f64; 3] = if rotors {
                for (f, c) in thrust_n.iter_mut().zip(commanded_n) {
                    *f += (c - *f) * lag_per_substep;
                }
                let achieved = mixer.unmix(thrust_n);
                core::array::from_fn(|i| torque_arm[i] * achieved[i + 1])
            } else {
                core::array::from_fn(|i| torque_arm[i] * u[i] as f64)
            };
            s = rk4(&s, dt / SUBSTEPS as f64, af.inertia_kg_m2, tau);
        }
        if !s.iter().all(|v| v.is_finite()) {
            return Err(format!("the ideal flight diverged at {t:.2} s"));
        }
    }
    let metrics = scenario.metrics(&samples);
    // The state is the truth: no estimation error.
    Ok(Flight { samples, metrics, estimation_error: [(0.0, 0.0); 3] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_layer_put_back_changes_the_yaw_step_as_the_vehicle_would() {
        let af = Airframe::quad_plus();
        let mut sc = Scenario::built_in("step-yaw").unwrap();
        sc.sensor_noise = false;
        sc.step.as_mut().unwrap().deg = 40.0;
        let ps = ParamSet::default();
        let fly = |l: Layers| fly_with(&af, &sc, &ps, l).unwrap();
        let ideal = fly(Layers::default());
        let limited = fly(Layers { rotor_limits: true, ..Layers::default() });
        // Pole placement asks more yaw torque than four rotors make (about
        // 0.49 N m): with their limits the heading turns later.
        let asked = ideal.samples.iter().map(|s| s.control[2].abs()).fold(0.0, f64::max);
        let authority = 4.0 * af.rotor_thrust_max_n / 2.0 * af.yaw_torque_per_thrust_m();
        assert!(asked > 1.05 * authority, "{asked} N m asked, {authority} N m available");
        let (ri, rl) = (ideal.metrics[2].rise_time_s.unwrap(), limited.metrics[2].rise_time_s.unwrap());
        assert!(rl > 1.1 * ri, "rise {ri} s unlimited, {rl} s limited");
        // The gyro's filter and noise move the rates the law reads, not the angles.
        let sensed = fly(Layers { sensor: true, ..Layers::default() });
        let (a, b) = (&ideal.samples[80], &sensed.samples[80]);
        assert_eq!(b.attitude_rad, b.true_attitude_rad);
        assert!((a.rate_frd_rad_s[2] - b.rate_frd_rad_s[2]).abs() > 1e-6);
    }

    #[test]
    fn a_free_body_keeps_its_momentum_and_rk4_its_energy() {
        let inertia = [0.02, 0.03, 0.05];
        let mut s: State = [0.0, 0.0, 0.0, 0.3, 2.0, 0.1];
        let energy = |s: &State| (0..3).map(|i| inertia[i] * s[3 + i] * s[3 + i]).sum::<f64>();
        let e0 = energy(&s);
        for _ in 0..5000 {
            s = rk4(&s, 0.001, inertia, [0.0; 3]);
        }
        assert!((energy(&s) - e0).abs() < 1e-9 * e0, "{} vs {e0}", energy(&s));
    }

    #[test]
    fn euler_rates_are_body_rates_when_level_and_pitch_rate_tilts_into_yaw_when_rolled() {
        assert_eq!(euler_rates(&[0.0, 0.0, 0.0, 0.1, 0.2, 0.3]), [0.1, 0.2, 0.3]);
        // Rolled 90 deg right, a body pitch rate turns the heading.
        let r = euler_rates(&[core::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 1.0, 0.0]);
        assert!(r[1].abs() < 1e-12 && (r[2] - 1.0).abs() < 1e-12, "{r:?}");
    }
}
