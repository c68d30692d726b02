//! Either airframe's flight core alone, stepped every 10 ms on a chosen IMU
//! reading and chosen inputs (no plant): for tests of the commander.

use common::airframe::Airframe;
use common::frame::Quat;
use common::param::{self as p, ParamId, ParamSet};
use common::plant::tiltrotor::TiltAirframe;
use fc::commander::failsafe::FailsafeReason;
use fc::control::scheduled::{ScheduledLqr, Switching};
use fc::core::{FlightCore, OffboardSetpoint, StepInput};
use fc::hal::{ImuReading, RcFrame, SensorFault};
use sim::fly_tilt::{SHIPPED_GAIN_TABLE, gain_table_from_json};

pub const DT_US: u64 = 10_000;
pub const HOVER: f32 = common::param::PARAMS[common::param::THR_HOVER.0].default;
/// What the IMU reads at rest, level, and in steady level flight.
pub const LEVEL: ImuReading = ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: [0.0, 0.0, -9.80665] };

/// Inputs given at every sample of a run.
#[derive(Clone, Copy, Default)]
pub struct Feed {
    pub heartbeat: bool,
    /// SET_ATTITUDE_TARGET level at this thrust.
    pub offboard: Option<f32>,
    /// MANUAL_CONTROL at this z (0..1000).
    pub manual: Option<i16>,
    /// An RC receiver frame at this throttle pulse.
    pub rc_throttle_us: Option<u16>,
    pub imu_fails: bool,
    /// A whole RC frame (instead of `rc_throttle_us`'s centred one).
    pub rc: Option<RcFrame>,
    /// This IMU reading instead of [`LEVEL`].
    pub imu: Option<ImuReading>,
}

/// The two airframes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// The "+" quad.
    Plus,
    /// The thrust-vectoring quad of document 001, on its shipped gain table.
    Tilt,
}

pub const BOTH: [Frame; 2] = [Frame::Plus, Frame::Tilt];

/// The defaults an airframe flies with (the tilt quad only flies CTRL_TYPE
/// 4), then `set`.
pub fn params(frame: Frame, set: &[(ParamId, f32)]) -> ParamSet {
    let mut ps = ParamSet::default();
    if frame == Frame::Tilt {
        ps.set(p::CTRL_TYPE, p::controller::SCHEDULED as f32).unwrap();
    }
    for &(id, v) in set {
        ps.set(id, v).unwrap();
    }
    ps
}

/// A fresh core (not aligned yet).
pub fn core(frame: Frame, ps: &ParamSet) -> FlightCore {
    match frame {
        Frame::Plus => FlightCore::new(&Airframe::quad_plus(), ps).unwrap(),
        Frame::Tilt => {
            let af = TiltAirframe::quad_tilt();
            let table = gain_table_from_json(SHIPPED_GAIN_TABLE).unwrap();
            let lqr = ScheduledLqr::new(&table, Switching::HYSTERESIS, af.rotor_speed_max_rad_s as f32).unwrap();
            FlightCore::new_tilt(&af, lqr, ps).unwrap()
        }
    }
}

pub struct Rig {
    pub core: FlightCore,
    pub t_us: u64,
}

impl Rig {
    /// The "+" quad's core with these parameters, aligned on the ground.
    pub fn new(set: &[(ParamId, f32)]) -> Self {
        Self::of(Frame::Plus, set)
    }

    /// This airframe's core with these parameters, aligned on the ground.
    pub fn of(frame: Frame, set: &[(ParamId, f32)]) -> Self {
        let mut rig = Rig { core: core(frame, &params(frame, set)), t_us: 0 };
        // Align on the ground.
        for _ in 0..300 {
            rig.step(Feed { heartbeat: true, ..Feed::default() });
        }
        rig
    }

    pub fn step(&mut self, f: Feed) {
        self.t_us += DT_US;
        let t = self.t_us;
        if f.heartbeat {
            self.core.gcs_heartbeat(t);
        }
        if let Some(thrust) = f.offboard {
            let sp = OffboardSetpoint {
                attitude: Some(Quat::from_array([1.0, 0.0, 0.0, 0.0])),
                body_rate_rad_s: [Some(0.0); 3],
                thrust: Some(thrust),
            };
            assert!(self.core.offboard_setpoint(t, sp));
        }
        if let Some(z) = f.manual {
            self.core.manual_control(t, 0, 0, z, 0);
        }
        let rc = f.rc.or(f.rc_throttle_us.map(|thr| RcFrame { pulses_us: [1500, 1500, thr, 1500, 1500, 1500] }));
        let imu = if f.imu_fails { Err(SensorFault::Timeout) } else { Ok(f.imu.unwrap_or(LEVEL)) };
        self.core.step(&StepInput { time_us: t, imu, rc, battery_pin_v: None });
    }

    /// Armed by command, then flown on `feed` for a second (thrust above
    /// half of hover: in the air).
    pub fn fly(&mut self, feed: Feed) {
        // Armed with the same inputs at low thrust, as arming requires.
        let low = Feed {
            offboard: feed.offboard.map(|_| 0.0),
            manual: feed.manual.map(|_| 0),
            rc_throttle_us: feed.rc_throttle_us.map(|_| 1000),
            ..feed
        };
        self.step(low);
        self.core.arm(self.t_us).expect("arms");
        for _ in 0..100 {
            self.step(feed);
        }
        assert!(self.core.armed() && self.core.telemetry().failsafe.is_none());
    }

    /// Step on `feed` until `done`; the time it became true.
    pub fn until(&mut self, feed: Feed, max_s: f64, done: impl Fn(&FlightCore) -> bool) -> Option<u64> {
        for _ in 0..(max_s * 100.0) as usize {
            self.step(feed);
            if done(&self.core) {
                return Some(self.t_us);
            }
        }
        None
    }

    pub fn failsafe(&self) -> Option<FailsafeReason> {
        self.core.telemetry().failsafe.map(|f| f.reason)
    }
}
