//! Telemetry streams and their rates (MAV_CMD_SET_MESSAGE_INTERVAL).

use super::outbound::Outbound;
use mavlink::MessageData;
use mavlink::dialects::common as m;

/// One periodic message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stream {
    pub message_id: u32,
    pub message: Outbound,
    pub default_interval_us: u32,
    /// `None`: disabled.
    pub interval_us: Option<u32>,
    next_due_us: u64,
}

/// Why an interval request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NotStreamable;

/// Default rates: HEARTBEAT and SYS_STATUS 1 Hz, ATTITUDE 100 Hz,
/// ATTITUDE_QUATERNION and ATTITUDE_TARGET 50 Hz, SERVO_OUTPUT_RAW 20 Hz,
/// SCALED_IMU (the accelerometer: the thrust the rotors make) 10 Hz,
/// BATTERY_STATUS 1 Hz.
pub const DEFAULT_INTERVALS_US: [(u32, Outbound, u32); 8] = [
    (m::HEARTBEAT_DATA::ID, Outbound::Heartbeat, 1_000_000),
    (m::SYS_STATUS_DATA::ID, Outbound::SysStatus, 1_000_000),
    (m::ATTITUDE_DATA::ID, Outbound::Attitude, 10_000),
    (m::ATTITUDE_QUATERNION_DATA::ID, Outbound::AttitudeQuaternion, 20_000),
    (m::ATTITUDE_TARGET_DATA::ID, Outbound::AttitudeTarget, 20_000),
    (m::SERVO_OUTPUT_RAW_DATA::ID, Outbound::ServoOutputRaw, 50_000),
    (m::SCALED_IMU_DATA::ID, Outbound::ScaledImu, 100_000),
    (m::BATTERY_STATUS_DATA::ID, Outbound::BatteryStatus, 1_000_000),
];

/// Where each default stream falls in its period, in control samples: the
/// slower streams take turns instead of all coming due in the same sample,
/// which evens the cost of the cycles (and the bursts on a slow link).
const PHASE_SAMPLES: [u64; 8] = [1, 3, 0, 0, 1, 2, 4, 5];

/// The stream table.
#[derive(Clone, Debug)]
pub struct Streams {
    streams: [Stream; 8],
    /// Nothing can be sent faster than the control loop produces it.
    min_interval_us: u32,
}

impl Streams {
    pub fn new(min_interval_us: u32) -> Self {
        Self {
            streams: core::array::from_fn(|i| {
                let (id, msg, us) = DEFAULT_INTERVALS_US[i];
                Stream {
                    message_id: id,
                    message: msg,
                    default_interval_us: us,
                    interval_us: Some(us),
                    next_due_us: PHASE_SAMPLES[i] * min_interval_us as u64,
                }
            }),
            min_interval_us,
        }
    }

    /// Set a rate: `interval_us` -1 disables, 0 restores the default.
    pub fn set_interval(&mut self, message_id: u32, interval_us: f32) -> Result<(), NotStreamable> {
        let min = self.min_interval_us;
        let s = self.streams.iter_mut().find(|s| s.message_id == message_id).ok_or(NotStreamable)?;
        s.interval_us = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            Some(s.default_interval_us)
        } else {
            Some((interval_us as u32).max(min))
        };
        Ok(())
    }

    /// The interval in force (MESSAGE_INTERVAL semantics: -1 disabled, 0 not streamable).
    pub fn interval_us(&self, message_id: u32) -> i32 {
        match self.streams.iter().find(|s| s.message_id == message_id) {
            Some(Stream { interval_us: Some(us), .. }) => *us as i32,
            Some(_) => -1,
            None => 0,
        }
    }

    /// Emit every stream that is due at `now_us`.
    pub fn due(&mut self, now_us: u64, mut emit: impl FnMut(Outbound)) {
        for s in &mut self.streams {
            let Some(interval) = s.interval_us else { continue };
            if now_us >= s.next_due_us {
                emit(s.message);
                s.next_due_us += interval as u64;
                if s.next_due_us <= now_us {
                    s.next_due_us = now_us + interval as u64;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(streams: &mut Streams, msg: Outbound, seconds: u64) -> usize {
        let mut n = 0;
        for k in 0..seconds * 100 {
            streams.due(k * 10_000, |m| n += usize::from(m == msg));
        }
        n
    }

    #[test]
    fn default_rates_and_interval_changes() {
        let mut s = Streams::new(10_000);
        assert_eq!(count(&mut s, Outbound::Attitude, 2), 200);
        let mut s = Streams::new(10_000);
        assert_eq!(count(&mut s, Outbound::Heartbeat, 3), 3);
        let mut s = Streams::new(10_000);
        s.set_interval(30, 50_000.0).unwrap();
        assert_eq!(s.interval_us(30), 50_000);
        let n = count(&mut s.clone(), Outbound::Attitude, 1);
        assert!((19..=21).contains(&n), "{n}");
        s.set_interval(30, -1.0).unwrap();
        assert_eq!(s.interval_us(30), -1);
        assert_eq!(count(&mut s, Outbound::Attitude, 1), 0);
        s.set_interval(30, 1.0).unwrap();
        assert_eq!(s.interval_us(30), 10_000, "clamped to the loop rate");
        assert_eq!(s.set_interval(77, 1000.0), Err(NotStreamable));
    }

    #[test]
    fn the_slower_streams_take_turns_so_no_sample_carries_them_all() {
        let mut s = Streams::new(10_000);
        let mut worst = 0;
        for k in 0..300u64 {
            let mut n = 0;
            s.due(k * 10_000, |m| n += usize::from(m != Outbound::Attitude));
            worst = worst.max(n);
        }
        // Five slower streams; at most two of them in any one sample.
        assert_eq!(worst, 2);
    }
}
