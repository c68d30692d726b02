//! The battery's voltage divider on A0 (PA16, ADC channel 7): one
//! conversion started each sample and read at the next, 12 bits over the
//! 3.3 V reference. Free-running would do as well; a started conversion
//! keeps the ADC's clock off between samples.

use super::WriteOnly;
use atsam3x8e as pac;

/// The ADC's full scale [V] (VREF tied to 3.3 V on the Due).
const VREF_V: f32 = 3.3;

#[derive(Debug)]
pub struct BatteryAdc {
    adc: pac::ADC,
    started: bool,
}

impl BatteryAdc {
    pub fn new(adc: pac::ADC, pmc: &pac::PMC) -> Self {
        // Peripheral ID 37: the ADC.
        pmc.pmc_pcer1().write_only(|w| w.pid37().set_bit());
        adc.cr().write_only(|w| w.swrst().set_bit());
        // MCK / ((PRESCAL + 1) * 2) = 84 MHz / 8 = 10.5 MHz, within the
        // 1-22 MHz the ADC takes; a long start-up and tracking time for the
        // divider's source impedance.
        // SAFETY (field values): the prescaler and tracking time take any value in their width.
        adc.mr().write(|w| unsafe { w.prescal().bits(3).startup().sut64().tracktim().bits(15) });
        adc.cher().write_only(|w| w.ch7().set_bit());
        Self { adc, started: false }
    }

    /// The pin's voltage from the conversion started at the last call,
    /// and the next one started.
    pub fn read(&mut self) -> Option<f32> {
        let v = self.started.then(|| self.adc.cdr7().read().data().bits() as f32 * (VREF_V / 4095.0));
        self.adc.cr().write_only(|w| w.start().set_bit());
        self.started = true;
        v
    }
}
