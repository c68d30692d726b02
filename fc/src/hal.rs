//! The hardware boundary: the only traits through which the flight
//! controller touches the world. `board::*` implements them for the Arduino
//! Due, QEMU and the SITL plant; nothing else in `fc` names hardware,
//! sockets, files or wall time.

/// One IMU reading in the body frame (FRD).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuReading {
    pub gyro_frd_rad_s: [f32; 3],
    /// Specific force: reads about `[0, 0, -g]` at rest, level.
    pub accel_frd_m_s2: [f32; 3],
}

/// Why an IMU read failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorFault {
    /// No answer on the bus in time.
    Timeout,
    /// The device did not identify as expected (WHO_AM_I).
    WrongDevice,
    /// No new sample since the last read.
    Stale,
}

pub trait Imu {
    fn read(&mut self) -> Result<ImuReading, SensorFault>;
}

/// ESC outputs: one pulse width per rotor, 1000-2000 us.
pub trait Motors {
    fn write_pulses_us(&mut self, pulses_us: [u16; 4]);
}

/// The RC receiver's channels as pulse widths (0 = no pulse on that channel).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RcFrame {
    pub pulses_us: [u16; 6],
}

pub trait RcInput {
    /// The newest complete frame, if one arrived since the last call.
    fn read(&mut self) -> Option<RcFrame>;
}

/// Monotonic time since boot.
pub trait Clock {
    fn now_us(&self) -> u64;
}

/// Storage of the parameter image (a file in SITL, flash on the Due).
pub trait ParamStorage {
    type Error: core::fmt::Debug;
    /// Read the stored image into `buf`; `Ok(0)` when nothing is stored.
    fn load(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error>;
    /// Replace the stored image; on error the previous image stays readable.
    fn store(&mut self, image: &[u8]) -> Result<(), Self::Error>;
}

/// A byte link to the ground (UART, USB serial, a socket in SITL).
pub trait ByteLink {
    /// Read what is available without blocking; returns the count.
    fn read(&mut self, buf: &mut [u8]) -> usize;
    /// Queue bytes for sending; returns how many were taken.
    fn write(&mut self, data: &[u8]) -> usize;
}
