//! The SITL board: the flight controller's `Vehicle` against `common`'s
//! plant, in lockstep. One [`Board::step`] is one control sample: sensors
//! at time t ([`Board::sense`]), the vehicle's step, its pulses held over
//! the next 10 ms of plant integration ([`Board::actuate`]). [`Sim`] is the
//! "+" quad's; [`TiltSim`] the thrust-vectoring quad's: ESC and tilt-servo
//! pulses to its plant, with a ground to take off from.

use common::airframe::Airframe;
use common::param::{self, ParamSet};
use common::plant::disturbance::Disturbance;
use common::plant::sensor::{ImuSample, Mpu6050};
use common::plant::tiltrotor::{TILT_ROTORS, TiltAirframe, TiltPlant, TiltState};
use common::plant::{Plant, PlantConfig};
use common::record::RecordSample;
use common::rng::Rng;
use fc::control::scheduled::{GainSet, ScheduledLqr, Switching};
use fc::core::{FlightCore, StepInput};
use fc::hal::ImuReading;
use fc::mixer::{Outputs, TiltOutputStage};
use fc::vehicle::{Vehicle, VehicleConfig};

/// A simulated vehicle: a plant and the flight controller flying it.
pub trait Board {
    fn vehicle(&mut self) -> &mut Vehicle;
    /// Simulated time of the next sample.
    fn time_us(&self) -> u64;
    fn sample_time_s(&self) -> f64;
    /// The sensors as the vehicle reads them at this sample.
    fn sense(&mut self) -> StepInput;
    /// The vehicle's outputs to the plant, and the plant one sample on.
    fn actuate(&mut self, out: &Outputs);

    /// One control sample.
    fn step(&mut self) -> Outputs {
        let input = self.sense();
        let out = self.vehicle().step(&input);
        self.actuate(&out);
        out
    }
}

/// Plant and vehicle in lockstep.
#[derive(Debug)]
pub struct Sim {
    pub plant: Plant,
    pub vehicle: Vehicle,
    time_us: u64,
    sample_us: u64,
    /// The IMU's readings reach the vehicle this late (at most one sample).
    imu_delay_s: f64,
    previous_imu: Option<ImuReading>,
}

/// The IMU register contents as the flight controller reads them.
pub fn imu_reading(plant: &Plant) -> ImuReading {
    reading_of(&plant.imu().read())
}

fn reading_of(s: &ImuSample) -> ImuReading {
    ImuReading {
        gyro_frd_rad_s: s.gyro_frd_rad_s.map(|v| v as f32),
        accel_frd_m_s2: s.accel_frd_m_s2.map(|v| v as f32),
    }
}

/// ESC pulses to the plant's ESC commands (eq. 3.36's x).
pub fn esc_commands(af: &Airframe, pulses_us: [u16; 4]) -> [f64; 4] {
    pulses_us.map(|p| (p as f64 - 1000.0).max(0.0) / 1000.0 * af.esc.command_max)
}

impl Sim {
    pub fn new(af: Airframe, plant: PlantConfig, params: ParamSet, cfg: VehicleConfig) -> Result<Self, String> {
        Self::with_plant(&af, af, plant, params, cfg)
    }

    /// A vehicle designed for `design` flying a plant of airframe `truth`
    /// (model error: the plant is not what the gains were computed for).
    pub fn with_plant(
        design: &Airframe,
        truth: Airframe,
        plant: PlantConfig,
        params: ParamSet,
        cfg: VehicleConfig,
    ) -> Result<Self, String> {
        let vehicle = Vehicle::new(design, params, cfg).map_err(|e| format!("parameters: {e}"))?;
        let sample_us = (design.sample_time_s * 1e6) as u64;
        Ok(Self {
            plant: Plant::new(truth, plant),
            vehicle,
            time_us: 0,
            sample_us,
            imu_delay_s: 0.0,
            previous_imu: None,
        })
    }

    /// Deliver the IMU's readings `delay_s` late (0 to one sample: the
    /// reading of that moment, between the last two samples' readings).
    pub fn with_imu_delay(mut self, delay_s: f64) -> Result<Self, String> {
        let ts = self.sample_us as f64 * 1e-6;
        if !(0.0..=ts + 1e-12).contains(&delay_s) {
            return Err(format!("the IMU delay must be within 0..={ts} s (one sample)"));
        }
        self.imu_delay_s = delay_s;
        Ok(self)
    }

    /// The sample the last step produced, as a flight record row.
    pub fn record_sample(&self) -> RecordSample {
        let t = self.vehicle.core().telemetry();
        let d = |v: [f32; 3]| v.map(|x| x as f64);
        let e = t.estimate.euler;
        RecordSample {
            time_s: t.time_us as f64 * 1e-6,
            setpoint_rad: d(t.setpoint.euler_rad),
            attitude_rad: [e.roll_rad as f64, e.pitch_rad as f64, e.yaw_rad as f64],
            rate_setpoint_frd_rad_s: d(t.setpoint.rate_frd_rad_s),
            rate_frd_rad_s: d(t.estimate.rate_frd_rad_s),
            control: d(t.control),
            thrust: t.setpoint.thrust as f64,
            esc_pulse_us: t.outputs.esc_pulse_us.map(|p| p as f64),
            true_attitude_rad: {
                let e = self.plant.state().attitude.to_euler();
                [e.roll_rad, e.pitch_rad, e.yaw_rad]
            },
            accel_frd_m_s2: d(t.accel_frd_m_s2),
        }
    }
}

impl Board for Sim {
    fn vehicle(&mut self) -> &mut Vehicle {
        &mut self.vehicle
    }

    fn time_us(&self) -> u64 {
        self.time_us
    }

    fn sample_time_s(&self) -> f64 {
        self.plant.airframe().sample_time_s
    }

    fn sense(&mut self) -> StepInput {
        let now = imu_reading(&self.plant);
        let imu = match self.previous_imu.replace(now) {
            Some(before) if self.imu_delay_s > 0.0 => {
                let f = (self.imu_delay_s / (self.sample_us as f64 * 1e-6)) as f32;
                let mix = |a: [f32; 3], b: [f32; 3]| core::array::from_fn(|i| (1.0 - f) * a[i] + f * b[i]);
                ImuReading {
                    gyro_frd_rad_s: mix(now.gyro_frd_rad_s, before.gyro_frd_rad_s),
                    accel_frd_m_s2: mix(now.accel_frd_m_s2, before.accel_frd_m_s2),
                }
            }
            _ => now,
        };
        // The pack through the vehicle's divider, as the Due's ADC pin sees it.
        let divider = self.vehicle.params().f32(param::BAT_V_DIV) as f64;
        let battery_pin_v = Some((self.plant.battery_voltage_v() / divider) as f32);
        StepInput { time_us: self.time_us, imu: Ok(imu), rc: None, battery_pin_v }
    }

    fn actuate(&mut self, out: &Outputs) {
        let cmds = esc_commands(self.plant.airframe(), out.esc_pulse_us);
        self.plant.set_esc_commands(cmds);
        self.plant.run_sample();
        self.time_us += self.sample_us;
    }
}

/// The thrust-vectoring quad and its vehicle in lockstep.
#[derive(Debug)]
pub struct TiltSim {
    pub plant: TiltPlant,
    pub vehicle: Vehicle,
    imu: Mpu6050,
    disturbance: Disturbance,
    stage: TiltOutputStage,
    time_us: u64,
    sample_us: u64,
}

impl TiltSim {
    /// `plant` gives the start (attitude, height: on the ground at 0), the
    /// sensors and the disturbance; the rotors start stopped and upright.
    pub fn new(
        af: TiltAirframe,
        table: &[GainSet],
        plant: &PlantConfig,
        params: ParamSet,
        cfg: VehicleConfig,
    ) -> Result<Self, String> {
        // The parameters' switching (SCHED_*) replaces this one at once.
        let controller = ScheduledLqr::new(table, Switching::HYSTERESIS, af.rotor_speed_max_rad_s as f32)
            .map_err(|e| format!("gain table: {e:?}"))?;
        let core = FlightCore::new_tilt(&af, controller, &params).map_err(|e| format!("parameters: {e}"))?;
        let hover = af.hover_rotor_speed_rad_s();
        let spin = if plant.rotors_at_hover { hover } else { 0.0 };
        let mut state = TiltState::hovering(TILT_ROTORS.map(|r| r.speed_sign() * spin));
        state.position_ned_m = plant.position_ned_m;
        state.attitude = common::frame::Quat::from_euler(plant.attitude);
        Ok(Self {
            plant: TiltPlant::new(af, state).with_ground(),
            vehicle: Vehicle::with_core(core, params, cfg),
            imu: Mpu6050::new(plant.imu, Rng::stream(plant.seed, 1)),
            disturbance: Disturbance::new(plant.disturbance, Rng::stream(plant.seed, 2)),
            stage: TiltOutputStage::new(&af),
            time_us: 0,
            sample_us: (af.sample_time_s * 1e6) as u64,
        })
    }
}

impl Board for TiltSim {
    fn vehicle(&mut self) -> &mut Vehicle {
        &mut self.vehicle
    }

    fn time_us(&self) -> u64 {
        self.time_us
    }

    fn sample_time_s(&self) -> f64 {
        self.plant.airframe().sample_time_s
    }

    fn sense(&mut self) -> StepInput {
        let truth = self.plant.state();
        self.imu.update(self.plant.time_s(), truth.rate_frd_rad_s, self.plant.specific_force_frd_m_s2());
        let imu = reading_of(&self.imu.read());
        StepInput { time_us: self.time_us, imu: Ok(imu), rc: None, battery_pin_v: None }
    }

    fn actuate(&mut self, out: &Outputs) {
        // The ESCs spin each motor its own way; the pulses carry speed and tilt.
        let speeds =
            core::array::from_fn(|i| TILT_ROTORS[i].speed_sign() * self.stage.speed_rad_s(out.esc_pulse_us[i]) as f64);
        let tilts = out.servo_pulse_us.map(|p| self.stage.tilt_rad(p) as f64);
        self.plant.command(speeds, tilts);
        let dt = self.plant.airframe().sample_time_s;
        self.disturbance.advance(dt);
        // The ground holds a vehicle resting on it against the wind.
        match self.plant.on_ground() {
            true => self.plant.set_disturbance([0.0; 3], [0.0; 3]),
            false => self.plant.set_disturbance(self.disturbance.force_ned_n(), self.disturbance.torque_frd_n_m()),
        }
        self.plant.run_sample();
        self.time_us += self.sample_us;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fly_tilt::{SHIPPED_GAIN_TABLE, gain_table_from_json};
    use common::param::{self, controller};
    use fc::control::AttitudeSetpoint;

    fn run(sim: &mut TiltSim, seconds: f64, sp: AttitudeSetpoint) {
        for _ in 0..(seconds * 100.0) as usize {
            let now = sim.time_us();
            sim.vehicle.core_mut().set_setpoint(now, sp);
            sim.step();
        }
    }

    #[test]
    fn each_airframe_refuses_the_others_law_and_keeps_its_own() {
        let mut ps = ParamSet::default();
        ps.set(param::CTRL_TYPE, controller::SCHEDULED as f32).unwrap();
        let e = FlightCore::new(&Airframe::quad_plus(), &ps).unwrap_err();
        assert_eq!(e.to_string(), "4 (scheduled LQR) is quad-tilt's");
        let af = TiltAirframe::quad_tilt();
        let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
        let lqr = || ScheduledLqr::new(&table, Switching::HYSTERESIS, 500.0).unwrap();
        let e = FlightCore::new_tilt(&af, lqr(), &ParamSet::default()).unwrap_err();
        assert_eq!(e.to_string(), "quad-tilt flies only 4, scheduled LQR");
        let core = FlightCore::new_tilt(&af, lqr(), &ps).unwrap();
        let mut v = Vehicle::with_core(core, ps.clone(), VehicleConfig::default());
        assert!(v.set_param(param::CTRL_TYPE, controller::PID as f32).is_err());
        assert!(v.set_param(param::SCHED_MARGIN, f32::NAN).is_err());
        assert_eq!(v.params(), &ps, "refused values change nothing");
        v.set_param(param::SCHED_MARGIN, 0.2).unwrap();
        assert_eq!(v.params().f32(param::SCHED_MARGIN), 0.2);
    }

    #[test]
    fn with_its_imu_failed_in_flight_the_tilt_quad_keeps_its_rotors_turning_on_the_level_equilibrium() {
        use common::frame::Euler;
        use fc::hal::SensorFault;
        let mut ps = ParamSet::default();
        ps.set(param::CTRL_TYPE, controller::SCHEDULED as f32).unwrap();
        let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
        let lqr = ScheduledLqr::new(&table, Switching::HYSTERESIS, 500.0).unwrap();
        let mut core = FlightCore::new_tilt(&TiltAirframe::quad_tilt(), lqr, &ps).unwrap();
        let hover = core.thrust_hover();
        core.start_in_flight(0, Euler::default(), [0.0; 3], hover);
        let mut out = Outputs::default();
        for k in 0..50u64 {
            out = core.step(&StepInput {
                time_us: k * 10_000,
                imu: Err(SensorFault::Timeout),
                rc: None,
                battery_pin_v: None,
            });
        }
        let t = core.telemetry();
        assert!(!t.imu_healthy && t.failsafe.is_some() && t.armed, "{t:?}");
        // Level set 5's hover speeds at the failsafe's descent thrust
        // (sqrt(0.85) of hover speed, 199 rad/s): about 1368 us, not stopped.
        assert!(out.esc_pulse_us.iter().all(|&p| (1350..1390).contains(&p)), "{:?}", out.esc_pulse_us);
        assert_eq!(out.servo_pulse_us, [1500; 4], "rotors upright at the level equilibrium");
        assert_eq!(t.scheduled_set, Some(5));
    }

    #[test]
    fn the_tilt_quad_takes_off_and_rolls_45_deg_with_its_thrust_kept_vertical() {
        let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
        let mut ps = ParamSet::default();
        ps.set(param::CTRL_TYPE, controller::SCHEDULED as f32).unwrap();
        ps.set(param::ATT_ANG_MAX, 50.0).unwrap();
        let hover = ps.f32(param::THR_HOVER);
        let af = TiltAirframe::quad_tilt();
        let mut sim = TiltSim::new(af, &table, &PlantConfig::default(), ps, VehicleConfig::default()).unwrap();
        let level = |thrust| AttitudeSetpoint { euler_rad: [0.0; 3], rate_frd_rad_s: [0.0; 3], thrust };
        // On the ground, disarmed: ESCs stopped, rotors upright, nothing moves.
        run(&mut sim, 3.0, level(0.0));
        let out = sim.vehicle.core().telemetry().outputs;
        assert_eq!((out.esc_pulse_us, out.servo_pulse_us), ([1000; 4], [1500; 4]));
        assert!(sim.plant.on_ground());
        let now = sim.time_us();
        sim.vehicle.core_mut().arm(now).unwrap();
        // Above hover thrust it climbs; at hover thrust it keeps its climb
        // rate (the attitude law holds no height).
        run(&mut sim, 1.0, level(1.2 * hover));
        run(&mut sim, 1.0, level(hover));
        let before = *sim.plant.state();
        assert!(before.position_ned_m[2] < -0.5 && before.velocity_ned_m_s[2] < -0.5, "{before:?}");
        assert_eq!(sim.vehicle.core().telemetry().scheduled_set, Some(5), "Table 1's level set");
        // Roll right 45 deg: the body rolls, set 6 (phi0 = 45 deg) takes
        // over, and the tilts turn the rotors back so the thrust stays
        // vertical.
        let roll = 45f32.to_radians();
        run(&mut sim, 4.0, AttitudeSetpoint { euler_rad: [roll, 0.0, 0.0], rate_frd_rad_s: [0.0; 3], thrust: hover });
        let s = *sim.plant.state();
        let e = s.euler_frd();
        // Within 3 deg: the estimate, through a noisy and biased MPU-6050, is
        // itself off by about 1.5 deg just after the manoeuvre.
        assert!((e.roll_rad - roll as f64).abs() < 3f64.to_radians() && e.pitch_rad.abs() < 2f64.to_radians(), "{e:?}");
        let t = sim.vehicle.core().telemetry();
        assert_eq!(t.scheduled_set, Some(6));
        assert!(t.outputs.servo_pulse_us.iter().any(|&p| p.abs_diff(1500) > 50), "{:?}", t.outputs.servo_pulse_us);
        // Over the next second the acceleration is a fraction of a fixed-rotor
        // quad's g tan 45 deg = 9.8 m/s^2 sideways (the residue: the roll
        // error, and the tilt servos' steps of 0.16 deg).
        let v0 = s.velocity_ned_m_s;
        run(&mut sim, 1.0, AttitudeSetpoint { euler_rad: [roll, 0.0, 0.0], rate_frd_rad_s: [0.0; 3], thrust: hover });
        let v = sim.plant.state().velocity_ned_m_s;
        assert!((0..3).all(|i| (v[i] - v0[i]).abs() < 1.0), "velocity {v0:?} -> {v:?} in 1 s");
    }
}
