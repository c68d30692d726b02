//! The firmware's main loop, shared by every board.
//!
//! A board owns the peripherals and calls, in its loop:
//! [`Firmware::receive`] with the bytes its UART collected,
//! [`Firmware::sample`] once per control tick with the sensors (it returns the
//! ESC pulses to write), [`Firmware::end_cycle`] with what the cycle cost, and
//! [`Firmware::transmit`] to move queued frames to the UART as it accepts
//! them. Frames are encoded whole into a transmit ring, so a slow UART drops
//! complete frames (counted) and never sends half of one.
//!
//! [`Firmware`] is that loop for a board with one serial link. Its parts,
//! [`Cycle`] (sample, loop reports), [`store_params`] (only while disarmed)
//! and [`Links`] (where frames go), are what the SITL board runs around its
//! vehicle and its UDP and serial links, so both loops behave alike by
//! construction.
//!
//! ```no_run
//! # use fc::firmware::Firmware;
//! # use fc::hal::{ByteLink, Imu};
//! # fn board(mut link: impl ByteLink, mut imu: impl Imu, tick: impl Fn() -> bool) {
//! let mut fw = Firmware::new(&common::airframe::Airframe::quad_plus(), &[], Default::default());
//! let mut t_us = 0;
//! loop {
//!     let mut buf = [0u8; 64];
//!     let n = link.read(&mut buf);
//!     fw.receive(t_us, &buf[..n]);
//!     if tick() {
//!         t_us += 10_000;
//!         let _pulses = fw.sample(&fc::core::StepInput { time_us: t_us, imu: imu.read(), rc: None, battery_pin_v: None });
//!     }
//!     fw.transmit(&mut link);
//! }
//! # }
//! ```

use crate::core::StepInput;
use crate::hal::{ByteLink, ParamStorage};
use crate::link::framer::MAX_FRAME_LEN;
use crate::link::outbound::{Encoder, LoopStats, Outbound, severity};
use crate::mixer::Outputs;
use crate::ring::Ring;
use crate::vehicle::{IMAGE_LEN, Vehicle, VehicleConfig};
use common::airframe::Airframe;
use common::param::ParamSet;

/// Transmit ring size: about 0.2 s of the default telemetry at 115200 baud.
pub const TX_RING_LEN: usize = 2048;
/// Cycles per loop report (1 s at 100 Hz).
const REPORT_CYCLES: u32 = 100;

/// Where the loop's messages go. Each link encodes a message for its own
/// peer (MAVLink version, signing link id) and queues the frame whole, or
/// drops it (and counts it) when it has no room: never half a frame.
pub trait Links {
    fn send(&mut self, vehicle: &mut Vehicle, msg: &Outbound);
}

/// A board's one serial link: its encoder and transmit ring.
#[derive(Clone, Debug)]
pub struct SerialTx {
    encoder: Encoder,
    ring: Ring<u8, TX_RING_LEN>,
    dropped: u32,
    /// Scratch for one frame: kept, not zeroed again for every message.
    frame: [u8; MAX_FRAME_LEN],
}

impl Default for SerialTx {
    fn default() -> Self {
        Self { encoder: Encoder::default(), ring: Ring::new(0), dropped: 0, frame: [0; MAX_FRAME_LEN] }
    }
}

impl SerialTx {
    /// The peer's version, from a frame it sent: replies follow it.
    pub fn peer_spoke(&mut self, version: mavlink::MavlinkVersion) {
        self.encoder.peer_spoke(version);
    }

    /// Frames dropped because the UART could not keep up.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }

    /// Hand queued bytes to the UART as far as it takes them.
    pub fn transmit(&mut self, link: &mut impl ByteLink) {
        while !self.ring.is_empty() {
            let n = link.write(self.ring.front());
            if n == 0 {
                break;
            }
            self.ring.consume(n);
        }
    }
}

impl Links for SerialTx {
    fn send(&mut self, vehicle: &mut Vehicle, msg: &Outbound) {
        if let Some(n) = vehicle.encode(msg, &mut self.encoder, &mut self.frame)
            && !self.ring.push_slice(&self.frame[..n])
        {
            self.dropped += 1;
        }
    }
}

/// Accumulates cycle times into one [`LoopStats`] window.
#[derive(Clone, Copy, Debug, Default)]
struct Window {
    cycles: u32,
    sum_ns: u64,
    max_ns: u32,
}

/// The loop around a vehicle that every board runs, the SITL board too:
/// a control sample and what it queued sent to the links, the loop's timing
/// reported once a second, and changed parameters stored only while
/// disarmed. It holds neither the vehicle nor the links, so a board keeps
/// them where its hardware needs them.
#[derive(Clone, Copy, Debug)]
pub struct Cycle {
    window: Window,
    overruns: u32,
    period_ns: u32,
}

impl Cycle {
    pub fn new(sample_time_s: f64) -> Self {
        Self { window: Window::default(), overruns: 0, period_ns: (sample_time_s * 1e9) as u32 }
    }

    /// Ticks missed so far.
    pub fn overruns(&self) -> u32 {
        self.overruns
    }

    /// One control sample: step the vehicle and send what it queued.
    /// Kept out of line so that profiles of the firmware show the cycle whole.
    #[inline(never)]
    pub fn sample(&mut self, vehicle: &mut Vehicle, links: &mut impl Links, input: &StepInput) -> Outputs {
        let out = vehicle.step(input);
        send_queued(vehicle, links);
        out
    }

    /// What the cycle just run cost, and how many ticks were missed before it
    /// started. Once per second the window goes to the links.
    pub fn end_cycle(&mut self, vehicle: &mut Vehicle, links: &mut impl Links, cycle_ns: u32, missed_ticks: u32) {
        self.overruns += missed_ticks;
        let w = &mut self.window;
        w.cycles += 1;
        w.sum_ns += cycle_ns as u64;
        w.max_ns = w.max_ns.max(cycle_ns);
        if w.cycles >= REPORT_CYCLES {
            let stats = LoopStats {
                period_ns: self.period_ns,
                cycle_avg_ns: (w.sum_ns / w.cycles as u64) as u32,
                cycle_max_ns: w.max_ns,
                overruns: self.overruns,
            };
            self.window = Window::default();
            vehicle.report_loop(stats);
            send_queued(vehicle, links);
        }
    }
}

/// Encode and send every queued message.
pub fn send_queued(vehicle: &mut Vehicle, links: &mut impl Links) {
    while let Some(msg) = vehicle.pop() {
        links.send(vehicle, &msg);
    }
}

/// Store changed parameters, only while disarmed (a flash write stalls the
/// bank being written for milliseconds). A failed write stays pending, to be
/// retried, and its error comes back; `Ok(true)` when an image was stored.
pub fn store_params<S: ParamStorage>(
    vehicle: &mut Vehicle,
    links: &mut impl Links,
    storage: &mut S,
) -> Result<bool, S::Error> {
    if !vehicle.store_pending() || vehicle.core().armed() {
        return Ok(false);
    }
    let mut image = [0u8; IMAGE_LEN];
    let Some(n) = vehicle.take_param_image(&mut image) else {
        return Ok(false);
    };
    let stored = storage.store(&image[..n]);
    if stored.is_err() {
        vehicle.store_failed();
    }
    send_queued(vehicle, links);
    stored.map(|()| true)
}

/// Where the parameters came from at boot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamOrigin {
    Stored,
    /// Nothing stored yet.
    Defaults,
    /// The stored image failed its check or no longer designs a controller.
    DefaultsAfterBadImage,
}

/// The parameters a stored image (empty when none) gives, and where they came from.
pub fn boot_params(stored: &[u8]) -> (ParamSet, ParamOrigin) {
    let mut params = ParamSet::default();
    if stored.is_empty() {
        return (params, ParamOrigin::Defaults);
    }
    match params.decode(stored) {
        Some(_) => (params, ParamOrigin::Stored),
        None => (ParamSet::default(), ParamOrigin::DefaultsAfterBadImage),
    }
}

/// The vehicle with the board-facing half of the loop, for a board with one
/// serial link.
#[derive(Clone, Debug)]
pub struct Firmware {
    vehicle: Vehicle,
    tx: SerialTx,
    cycle: Cycle,
    origin: ParamOrigin,
}

impl Firmware {
    /// Start from the stored parameter image (empty when none): a bad image
    /// falls back to the defaults and says so on the link.
    pub fn new(af: &Airframe, stored: &[u8], cfg: VehicleConfig) -> Self {
        let (params, mut origin) = boot_params(stored);
        let mut vehicle = match Vehicle::new(af, params, cfg) {
            Ok(v) => v,
            Err(_) => {
                origin = ParamOrigin::DefaultsAfterBadImage;
                Vehicle::new(af, ParamSet::default(), cfg).expect("the default parameters design every controller")
            }
        };
        // The signing key stored after the parameters, if any.
        vehicle.restore_signing(stored);
        if origin == ParamOrigin::DefaultsAfterBadImage {
            vehicle.notify(Outbound::status_text(severity::WARNING, "Stored parameters invalid; using defaults"));
        }
        Self { vehicle, tx: SerialTx::default(), cycle: Cycle::new(af.sample_time_s), origin }
    }

    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    pub fn vehicle_mut(&mut self) -> &mut Vehicle {
        &mut self.vehicle
    }

    pub fn param_origin(&self) -> ParamOrigin {
        self.origin
    }

    /// Frames dropped because the UART could not keep up.
    pub fn tx_dropped(&self) -> u32 {
        self.tx.dropped()
    }

    pub fn overruns(&self) -> u32 {
        self.cycle.overruns()
    }

    pub fn receive(&mut self, now_us: u64, bytes: &[u8]) {
        if let Some(v) = self.vehicle.receive(now_us, bytes).version {
            self.tx.peer_spoke(v);
        }
    }

    /// One control sample; returns the outputs to write.
    pub fn sample(&mut self, input: &StepInput) -> Outputs {
        self.cycle.sample(&mut self.vehicle, &mut self.tx, input)
    }

    /// See [`Cycle::end_cycle`].
    pub fn end_cycle(&mut self, cycle_ns: u32, missed_ticks: u32) {
        self.cycle.end_cycle(&mut self.vehicle, &mut self.tx, cycle_ns, missed_ticks);
    }

    /// Hand queued bytes to the link as far as it takes them.
    pub fn transmit(&mut self, link: &mut impl ByteLink) {
        self.tx.transmit(link);
    }

    /// See [`store_params`]; the board has nowhere to report a failed write
    /// but the retry.
    pub fn store_params<S: ParamStorage>(&mut self, storage: &mut S) {
        let _ = store_params(&mut self.vehicle, &mut self.tx, storage);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::ImuReading;
    use common::param;

    /// A UART with room for `room` more bytes (refilled by the test, as a
    /// baud rate would between samples).
    struct Uart {
        sent: Vec<u8>,
        room: usize,
    }

    impl ByteLink for Uart {
        fn read(&mut self, _: &mut [u8]) -> usize {
            0
        }
        fn write(&mut self, data: &[u8]) -> usize {
            let n = data.len().min(self.room);
            self.room -= n;
            self.sent.extend_from_slice(&data[..n]);
            n
        }
    }

    #[derive(Default)]
    struct Flash {
        image: Vec<u8>,
        fail: bool,
    }

    impl ParamStorage for Flash {
        type Error = ();
        fn load(&mut self, buf: &mut [u8]) -> Result<usize, ()> {
            buf[..self.image.len()].copy_from_slice(&self.image);
            Ok(self.image.len())
        }
        fn store(&mut self, image: &[u8]) -> Result<(), ()> {
            if self.fail {
                return Err(());
            }
            self.image = image.to_vec();
            Ok(())
        }
    }

    fn level() -> StepInput {
        StepInput {
            time_us: 0,
            imu: Ok(ImuReading { gyro_frd_rad_s: [0.0; 3], accel_frd_m_s2: [0.0, 0.0, -9.81] }),
            rc: None,
            battery_pin_v: None,
        }
    }

    fn names(bytes: &[u8]) -> Vec<String> {
        let mut d = crate::link::framer::Decoder::default();
        let mut out = Vec::new();
        d.push(bytes, |f| {
            use mavlink::Message;
            let m = mavlink::dialects::common::MavMessage::parse(f.version, f.message_id, f.payload).unwrap();
            out.push(m.message_name().to_string());
        });
        out
    }

    #[test]
    fn a_slow_uart_gets_whole_frames_only() {
        let mut fw = Firmware::new(&Airframe::quad_plus(), &[], VehicleConfig::default());
        // 20 bytes per 10 ms sample (2 kB/s): far below what the telemetry needs.
        let mut uart = Uart { sent: Vec::new(), room: 0 };
        for k in 0..1000u64 {
            fw.sample(&StepInput { time_us: k * 10_000, ..level() });
            uart.room = 20;
            fw.transmit(&mut uart);
        }
        assert!(fw.tx_dropped() > 0, "the link was too slow, so frames must have been dropped");
        let got = names(&uart.sent);
        assert!(got.iter().any(|n| n == "ATTITUDE"));
        // Every byte sent belongs to a frame that decodes: nothing half-sent.
        let mut d = crate::link::framer::Decoder::default();
        d.push(&uart.sent, |_| {});
        let s = d.stats();
        assert_eq!((s.crc_errors, s.bytes_skipped), (0, 0));
    }

    #[test]
    fn loop_timing_reaches_sys_status_and_named_values_once_a_second() {
        let mut fw = Firmware::new(&Airframe::quad_plus(), &[], VehicleConfig::default());
        let mut uart = Uart { sent: Vec::new(), room: usize::MAX };
        for k in 0..250u64 {
            fw.sample(&StepInput { time_us: k * 10_000, ..level() });
            // Every cycle 1 ms, and one tick missed at sample 50.
            fw.end_cycle(1_000_000 + k as u32, u32::from(k == 50));
            fw.transmit(&mut uart);
        }
        assert_eq!(fw.overruns(), 1);
        let mut d = crate::link::framer::Decoder::default();
        let mut loop_max = Vec::new();
        let mut load = Vec::new();
        d.push(&uart.sent, |f| {
            use mavlink::Message;
            use mavlink::dialects::common::MavMessage;
            match MavMessage::parse(f.version, f.message_id, f.payload).unwrap() {
                MavMessage::NAMED_VALUE_INT(n) if n.name.to_str().unwrap() == "LOOP_MAX" => loop_max.push(n.value),
                MavMessage::SYS_STATUS(s) => load.push((s.load, s.errors_count1)),
                _ => {}
            }
        });
        assert_eq!(loop_max, vec![1_000_099, 1_000_199]);
        // The SYS_STATUS after the first window: 1 ms of 10 ms is 100 per mille.
        assert_eq!(load.last(), Some(&(100, 1)));
    }

    #[test]
    fn parameters_survive_a_reboot_and_a_failed_store_is_retried() {
        let af = Airframe::quad_plus();
        let mut flash = Flash { fail: true, ..Flash::default() };
        let mut fw = Firmware::new(&af, &[], VehicleConfig::default());
        assert_eq!(fw.param_origin(), ParamOrigin::Defaults);
        fw.vehicle_mut().set_param(param::PP_OMEGA_N, 12.0).unwrap();
        fw.store_params(&mut flash);
        assert!(flash.image.is_empty() && fw.vehicle().store_pending(), "a failed write keeps the change pending");
        flash.fail = false;
        fw.store_params(&mut flash);
        assert!(!fw.vehicle().store_pending());

        let mut buf = vec![0u8; 4096];
        let n = flash.load(&mut buf).unwrap();
        let fw = Firmware::new(&af, &buf[..n], VehicleConfig::default());
        assert_eq!(fw.param_origin(), ParamOrigin::Stored);
        assert_eq!(fw.vehicle().params().f32(param::PP_OMEGA_N), 12.0);
    }

    #[test]
    fn a_corrupt_image_boots_on_defaults_and_says_so() {
        let af = Airframe::quad_plus();
        let mut image = [0u8; ParamSet::encoded_len()];
        let mut ps = ParamSet::default();
        ps.set(param::PP_OMEGA_N, 12.0).unwrap();
        let n = ps.encode(&mut image).unwrap();
        image[n / 2] ^= 0x40;
        let mut fw = Firmware::new(&af, &image[..n], VehicleConfig::default());
        assert_eq!(fw.param_origin(), ParamOrigin::DefaultsAfterBadImage);
        assert_eq!(fw.vehicle().params().f32(param::PP_OMEGA_N), 10.0);
        let mut uart = Uart { sent: Vec::new(), room: usize::MAX };
        fw.sample(&level());
        fw.transmit(&mut uart);
        assert!(names(&uart.sent).iter().any(|n| n == "STATUSTEXT"));
    }
}
