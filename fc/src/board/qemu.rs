//! QEMU's mps2-an385 (a Cortex-M3, like the Due's SAM3X8E) for firmware in
//! the loop: the same [`Firmware`] loop with the vehicle in HIL mode, its
//! MAVLink link on the emulated UART0 (a TCP socket on the host), sensors in
//! as HIL_SENSOR and ESC outputs back as HIL_ACTUATOR_CONTROLS. The host's
//! `fc-sitl hil-plant` runs the plant on the other end.
//!
//! Each cycle's cost is timed with SysTick on the core clock (25 MHz on this
//! board). Under `qemu-system-arm -icount shift=0` one instruction takes one
//! nanosecond of virtual time, so the LOOP_AVG and LOOP_MAX values the
//! firmware reports (in ns) are instruction counts.

use crate::core::StepInput;
use crate::firmware::Firmware;
use crate::hal::{ByteLink, ParamStorage};
use crate::vehicle::{IMAGE_LEN, VehicleConfig};
use common::airframe::Airframe;
use common::param::ParamSet;
use core::ptr::{read_volatile, write_volatile};
use cortex_m::peripheral::{SYST, syst::SystClkSource};

/// mps2-an385 core clock, which SysTick counts with CLKSOURCE = core.
pub const CORE_CLOCK_HZ: u32 = 25_000_000;
const NS_PER_TICK: u32 = 1_000_000_000 / CORE_CLOCK_HZ;
const SYSTICK_MASK: u32 = 0x00FF_FFFF;

/// ARM CMSDK APB UART0 of the mps2-an385.
#[derive(Debug)]
pub struct CmsdkUart {
    base: usize,
}

impl CmsdkUart {
    const DATA: usize = 0x00;
    const STATE: usize = 0x04;
    const CTRL: usize = 0x08;
    const BAUDDIV: usize = 0x10;
    const STATE_TX_FULL: u32 = 1 << 0;
    const STATE_RX_FULL: u32 = 1 << 1;
    const CTRL_TX_EN: u32 = 1 << 0;
    const CTRL_RX_EN: u32 = 1 << 1;

    /// UART0 at 115200 baud (QEMU ignores the rate but checks the divider).
    pub fn uart0() -> Self {
        let u = Self { base: 0x4000_4000 };
        u.write_reg(Self::BAUDDIV, CORE_CLOCK_HZ / 115_200);
        u.write_reg(Self::CTRL, Self::CTRL_TX_EN | Self::CTRL_RX_EN);
        u
    }

    fn read_reg(&self, offset: usize) -> u32 {
        // SAFETY: a device register of this board, naturally aligned.
        unsafe { read_volatile((self.base + offset) as *const u32) }
    }

    fn write_reg(&self, offset: usize, value: u32) {
        // SAFETY: as above.
        unsafe { write_volatile((self.base + offset) as *mut u32, value) }
    }
}

impl ByteLink for CmsdkUart {
    fn read(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        while n < buf.len() && self.read_reg(Self::STATE) & Self::STATE_RX_FULL != 0 {
            buf[n] = self.read_reg(Self::DATA) as u8;
            n += 1;
        }
        n
    }

    fn write(&mut self, data: &[u8]) -> usize {
        let mut n = 0;
        while n < data.len() && self.read_reg(Self::STATE) & Self::STATE_TX_FULL == 0 {
            self.write_reg(Self::DATA, data[n] as u32);
            n += 1;
        }
        n
    }
}

/// Parameters kept in RAM: this board has no flash that outlives QEMU.
#[derive(Debug)]
pub struct RamStorage {
    image: [u8; IMAGE_LEN],
    len: usize,
}

impl ParamStorage for RamStorage {
    type Error = core::convert::Infallible;
    fn load(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let n = self.len.min(buf.len());
        buf[..n].copy_from_slice(&self.image[..n]);
        Ok(n)
    }
    fn store(&mut self, image: &[u8]) -> Result<(), Self::Error> {
        let n = image.len().min(self.image.len());
        self.image[..n].copy_from_slice(&image[..n]);
        self.len = n;
        Ok(())
    }
}

/// SysTick as a free-running 24-bit down counter.
struct CycleTimer(SYST);

impl CycleTimer {
    fn start(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(SYSTICK_MASK);
        syst.clear_current();
        syst.enable_counter();
        Self(syst)
    }

    fn now(&self) -> u32 {
        SYST::get_current()
    }

    /// Nanoseconds since `start` (cycles shorter than 0.67 s).
    fn elapsed_ns(&self, start: u32) -> u32 {
        (start.wrapping_sub(self.now()) & SYSTICK_MASK).saturating_mul(NS_PER_TICK)
    }
}

/// Formats into the UART (bench reports).
struct UartText<'a>(&'a mut CmsdkUart);

impl core::fmt::Write for UartText<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let mut b = s.as_bytes();
        while !b.is_empty() {
            let n = self.0.write(b);
            b = &b[n..];
        }
        Ok(())
    }
}

/// Bytes per measured stream of the decoder bench.
const BENCH_STREAM_LEN: usize = 16 * 1024;

/// The frame decoder's cost on the target, for `tests/bench/decoder_icount.py`:
/// a stream of 0xFE bytes, random bytes and valid frames, each pushed in
/// 64-byte chunks (as the UART loop does) through the decoder alone and
/// through `Vehicle::receive` (decoding and handling), timed with SysTick.
/// Under `-icount shift=0` a nanosecond is an instruction, so it prints
/// instructions per byte (to a fortieth of a byte's worth: SysTick counts
/// 40 ns) and ends with `done`.
pub fn decoder_bench() -> ! {
    use crate::link::framer::{Decoder, MAX_FRAME_LEN, encode_frame};
    use crate::vehicle::Vehicle;
    use core::fmt::Write as _;
    use mavlink::{MavlinkVersion, MessageData, dialects::common as m};

    let cp = cortex_m::Peripherals::take().expect("taken once, at boot");
    let timer = CycleTimer::start(cp.SYST);
    let mut uart = CmsdkUart::uart0();
    let mut stream = [0u8; BENCH_STREAM_LEN];
    let mut vehicle = Vehicle::new(&Airframe::quad_plus(), ParamSet::default(), VehicleConfig::default())
        .expect("the default parameters design every controller");
    for case in ["0xfe", "random", "valid"] {
        match case {
            "0xfe" => stream.fill(0xFE),
            "random" => {
                let mut x = 0x2545_F491u32;
                for b in stream.iter_mut() {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    *b = x as u8;
                }
            }
            _ => {
                // ATTITUDE and HEARTBEAT frames back to back, as a ground
                // station's stream of small messages.
                let mut payload = [0u8; 255];
                let mut frame = [0u8; MAX_FRAME_LEN];
                let mut at = 0;
                let mut seq = 0u8;
                while at < BENCH_STREAM_LEN {
                    let (id, extra, n) = if seq.is_multiple_of(2) {
                        let a =
                            m::ATTITUDE_DATA { time_boot_ms: seq as u32, roll: 0.1, pitch: -0.2, ..Default::default() };
                        (m::ATTITUDE_DATA::ID, m::ATTITUDE_DATA::EXTRA_CRC, a.ser(MavlinkVersion::V2, &mut payload))
                    } else {
                        let h = m::HEARTBEAT_DATA { mavtype: m::MavType::MAV_TYPE_GCS, ..Default::default() };
                        (m::HEARTBEAT_DATA::ID, m::HEARTBEAT_DATA::EXTRA_CRC, h.ser(MavlinkVersion::V2, &mut payload))
                    };
                    let len = encode_frame(&mut frame, MavlinkVersion::V2, seq, 255, 190, id, extra, &payload[..n])
                        .unwrap_or(0);
                    let take = len.min(BENCH_STREAM_LEN - at);
                    stream[at..at + take].copy_from_slice(&frame[..take]);
                    at += take;
                    seq = seq.wrapping_add(1);
                }
            }
        }
        let mut decoder = Decoder::default();
        let mut frames = 0u32;
        let t0 = timer.now();
        for chunk in stream.chunks(64) {
            decoder.push(chunk, |_| frames += 1);
        }
        let decoder_ns = timer.elapsed_ns(t0);
        let t0 = timer.now();
        for chunk in stream.chunks(64) {
            vehicle.receive(0, chunk);
        }
        let receive_ns = timer.elapsed_ns(t0);
        let per_byte = |ns: u32| ns as f32 / BENCH_STREAM_LEN as f32;
        let _ = writeln!(
            UartText(&mut uart),
            "decoder {case} bytes {BENCH_STREAM_LEN} frames {frames} decoder_ns {decoder_ns} receive_ns {receive_ns} \
             decoder_per_byte {:.1} receive_per_byte {:.1}",
            per_byte(decoder_ns),
            per_byte(receive_ns)
        );
    }
    let _ = writeln!(UartText(&mut uart), "done");
    loop {
        cortex_m::asm::wfi();
    }
}

/// The firmware-in-the-loop main loop.
pub fn run() -> ! {
    let cp = cortex_m::Peripherals::take().expect("taken once, at boot");
    let timer = CycleTimer::start(cp.SYST);
    let mut uart = CmsdkUart::uart0();
    let mut storage = RamStorage { image: [0; IMAGE_LEN], len: 0 };
    let mut stored = [0u8; IMAGE_LEN];
    let n = storage.load(&mut stored).unwrap_or(0);
    let cfg = VehicleConfig { hil: true, ..VehicleConfig::default() };
    let mut fw = Firmware::new(&Airframe::quad_plus(), &stored[..n], cfg);
    let mut now_us = 0;
    let mut buf = [0u8; 256];
    loop {
        let n = uart.read(&mut buf);
        if n > 0 {
            fw.receive(now_us, &buf[..n]);
        }
        if let Some((t_us, imu)) = fw.vehicle_mut().take_hil_sensor() {
            now_us = t_us;
            let t0 = timer.now();
            fw.sample(&StepInput { time_us: t_us, imu: Ok(imu), rc: None, battery_pin_v: None });
            // Steps follow HIL_SENSOR, so a late sample is the plant's delay, not an overrun.
            fw.end_cycle(timer.elapsed_ns(t0), 0);
        }
        fw.transmit(&mut uart);
        fw.store_params(&mut storage);
    }
}
