//! The SITL board: the flight controller's `Vehicle` against `common`'s
//! plant, in lockstep. One [`Sim::step`] is one control sample: sensors at
//! time t, the vehicle's step, ESC pulses held over the next 10 ms of
//! plant integration.

use crate::core::StepInput;
use crate::hal::ImuReading;
use crate::mixer::Outputs;
use crate::vehicle::{Vehicle, VehicleConfig};
use common::airframe::Airframe;
use common::param::ParamSet;
use common::plant::{Plant, PlantConfig};
use common::record::RecordSample;

/// Plant and vehicle in lockstep.
#[derive(Debug)]
pub struct Sim {
    pub plant: Plant,
    pub vehicle: Vehicle,
    time_us: u64,
    sample_us: u64,
}

/// The IMU register contents as the flight controller reads them.
pub fn imu_reading(plant: &Plant) -> ImuReading {
    let s = plant.imu().read();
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
        let vehicle = Vehicle::new(&af, params, cfg).map_err(|e| format!("parameters: {e}"))?;
        Ok(Self { plant: Plant::new(af, plant), vehicle, time_us: 0, sample_us: (af.sample_time_s * 1e6) as u64 })
    }

    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// One control sample.
    pub fn step(&mut self) -> Outputs {
        let input = StepInput { time_us: self.time_us, imu: Ok(imu_reading(&self.plant)), rc: None };
        let out = self.vehicle.step(&input);
        let cmds = esc_commands(self.plant.airframe(), out.esc_pulse_us);
        self.plant.set_esc_commands(cmds);
        self.plant.run_sample();
        self.time_us += self.sample_us;
        out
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
        }
    }
}
