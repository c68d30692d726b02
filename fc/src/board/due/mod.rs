//! The Arduino Due (ATSAM3X8E, Cortex-M3 at 84 MHz): its peripherals
//! behind the [`crate::hal`] traits and the flight controller's main loop.
//!
//! | function | pins | module |
//! | --- | --- | --- |
//! | MAVLink link, 115200 8N1 | PA8 URXD, PA9 UTXD (programming port) | [`uart`] |
//! | MPU-6050 on TWI1, 400 kHz | PB12 SDA (pin 20), PB13 SCL (pin 21) | [`twi`] |
//! | ESCs, 400 Hz | PC21-PC24 (pins 9, 8, 7, 6) = motors 1-4 | [`pwm`] |
//! | RC receiver, 6 channels | PC1-PC6 (pins 33-38) | [`rc`] |
//! | parameters | flash 0xFE000-0xFFFFF | [`flash`] |
//!
//! Interrupts: the RC edges (PIOC) come first so their timestamps stay
//! exact; the UART next (one byte of holding register, 87 us per byte); the
//! 100 Hz control tick (TC0) last, since it only counts.

pub mod adc;
pub mod clock;
pub mod flash;
pub mod pwm;
pub mod rc;
pub mod timer;
pub mod twi;
pub mod uart;
pub mod watchdog;

use crate::core::StepInput;
use crate::drivers::flash_store::TwoBankStore;
use crate::drivers::mpu6050::{self, Mpu6050};
use crate::firmware::Firmware;
use crate::hal::{ByteLink, Imu, Motors, ParamStorage, RcInput};
use crate::vehicle::{IMAGE_LEN, VehicleConfig};
use atsam3x8e as pac;
use common::airframe::Airframe;
use cortex_m::peripheral::{DWT, NVIC};
use pac::Interrupt;
use pac::generic::{Reg, W, Writable};

/// Writes to registers the SVD gives no reset value: the write-only
/// enable, disable, set, clear, command and data registers, where a 0 bit
/// leaves its function alone, so the rest of the word is written as 0.
pub trait WriteOnly<REG: Writable> {
    fn write_only(&self, f: impl FnOnce(&mut W<REG>) -> &mut W<REG>);
}

impl<REG: Writable> WriteOnly<REG> for Reg<REG> {
    fn write_only(&self, f: impl FnOnce(&mut W<REG>) -> &mut W<REG>) {
        // SAFETY: for these registers 0 bits have no effect (see the trait).
        unsafe { self.write_with_zero(f) }
    }
}

/// NVIC priorities (upper 4 bits; lower value first).
const PRIO_RC: u8 = 0x00;
const PRIO_UART: u8 = 0x40;
const PRIO_TICK: u8 = 0x80;

/// Without a clock nothing else can run: wait for the reset-default
/// watchdog (16 s) to restart the board. The ESC pins are still inputs.
fn halt() -> ! {
    loop {
        cortex_m::asm::nop();
    }
}

/// Boot and fly. The motors get the disarmed pulse from the moment the PWM
/// starts; after that only [`Firmware::sample`]'s outputs reach them, and
/// the core keeps those at the disarmed pulse while disarmed or on a fault.
/// Without an IMU (init failed) the loop runs on: every sample reports the
/// fault, so the core refuses to arm and says why on the link.
pub fn run() -> ! {
    let mut cp = cortex_m::Peripherals::take().expect("taken once, at boot");
    let dp = pac::Peripherals::take().expect("taken once, at boot");
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();
    if clock::init(&dp.EFC0, &dp.EFC1, &dp.PMC).is_err() {
        halt();
    }

    let mut motors = pwm::EscPwm::new(dp.PWM, &dp.PIOC, &dp.PMC);
    let mut uart = uart::Uart::new(dp.UART, &dp.PIOA, &dp.PMC);

    let mut store = TwoBankStore::new(flash::ParamFlash::new(dp.EFC1));
    let mut image = [0u8; IMAGE_LEN];
    let stored = store.load(&mut image).unwrap_or(0);
    // Two PARAM_VALUEs per sample: what 115200 baud carries next to telemetry.
    let cfg = VehicleConfig { params_per_step: 2, ..VehicleConfig::default() };
    let mut fw = Firmware::new(&Airframe::quad_plus(), &image[..stored], cfg);

    let twi = twi::Twi::new(dp.TWI1, dp.PIOB, &dp.PMC);
    let mut imu = Mpu6050::init(twi, mpu6050::ADDR_AD0_LOW, &mut timer::delay_ms);

    timer::start(&dp.TC0, &dp.PMC);
    let mut rc = rc::RcCapture::new(dp.PIOC, &dp.PMC);
    let mut battery = adc::BatteryAdc::new(dp.ADC, &dp.PMC);
    let mut watchdog = watchdog::Watchdog::start(dp.WDT);

    // SAFETY: the handlers share data with the main loop only through the
    // rings, atomics and critical sections their modules define.
    unsafe {
        cp.NVIC.set_priority(Interrupt::PIOC, PRIO_RC);
        cp.NVIC.set_priority(Interrupt::UART, PRIO_UART);
        cp.NVIC.set_priority(Interrupt::TC0, PRIO_TICK);
        NVIC::unmask(Interrupt::PIOC);
        NVIC::unmask(Interrupt::UART);
        NVIC::unmask(Interrupt::TC0);
    }

    let mut last_tick = timer::ticks();
    let mut time_us: u64 = 0;
    let mut rx = [0u8; 64];
    loop {
        loop {
            let n = uart.read(&mut rx);
            if n == 0 {
                break;
            }
            fw.receive(time_us, &rx[..n]);
        }

        let tick = timer::ticks();
        let elapsed = tick.wrapping_sub(last_tick);
        if elapsed > 0 {
            last_tick = tick;
            time_us += elapsed as u64 * timer::TICK_US;
            let start = DWT::cycle_count();
            let reading = match &mut imu {
                Ok(dev) => dev.read(),
                Err(fault) => Err(*fault),
            };
            let out = fw.sample(&StepInput { time_us, imu: reading, rc: rc.read(), battery_pin_v: battery.read() });
            motors.write_pulses_us(out.esc_pulse_us);
            watchdog.feed();
            let cycle_ns = timer::cycles_to_ns(DWT::cycle_count().wrapping_sub(start));
            fw.end_cycle(cycle_ns, elapsed - 1);
        }

        fw.transmit(&mut uart);
        // Only while disarmed (checked inside): a write stalls bank 1 for milliseconds.
        fw.store_params(&mut store);

        // Sleep until the next interrupt unless work arrived meanwhile; WFI
        // wakes on a pending interrupt even with interrupts masked, so
        // nothing that lands between the check and the WFI is slept through.
        cortex_m::interrupt::free(|_| {
            if timer::ticks() == last_tick && !uart.rx_pending() {
                cortex_m::asm::wfi();
            }
        });
    }
}
