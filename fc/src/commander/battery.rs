//! The battery as the vehicle sees it: the pack's voltage (the board's
//! divider on an ADC pin, times BAT_V_DIV), the current estimated from the
//! rotors' thrust (no current sensor on the thesis's quad), the charge used
//! and the charge left (from the load-compensated cell voltage), and the
//! two thresholds: below BAT_LOW_V it warns, below BAT_CRIT_V the failsafe
//! levels, descends and disarms. A level is taken after the filtered
//! voltage has stayed below it for [`DEBOUNCE_S`] (a punch of thrust sags
//! the pack for a moment), and held until the vehicle is disarmed with the
//! voltage back above it.

use common::battery::{charge_left, rotor_current_a};

/// Time constant of the voltage's low-pass filter [s].
pub const FILTER_S: f32 = 1.0;
/// How long the filtered voltage must stay below a threshold [s].
pub const DEBOUNCE_S: f32 = 2.0;

/// The battery parameters (BAT_*).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatteryConfig {
    pub cells: u8,
    /// 0 disables the warning.
    pub low_v: f32,
    /// 0 disables the failsafe.
    pub critical_v: f32,
    /// Pack voltage per ADC pin voltage.
    pub divider: f32,
    pub resistance_ohm: f32,
    pub current_per_thrust: f32,
}

/// How low the battery is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    #[default]
    Normal,
    Low,
    Critical,
}

/// What the vehicle reports of its battery.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BatteryState {
    /// Filtered pack voltage [V]; `None` without a measurement.
    pub voltage_v: Option<f32>,
    pub current_a: f32,
    pub consumed_mah: f32,
    /// Charge left, 0..1, once a voltage came.
    pub remaining: Option<f32>,
    pub level: Level,
}

/// The monitor.
#[derive(Clone, Copy, Debug, Default)]
pub struct Battery {
    state: BatteryState,
    /// Since when the filtered voltage is below the next level's threshold.
    below_since_us: Option<u64>,
}

impl Battery {
    pub fn state(&self) -> &BatteryState {
        &self.state
    }

    /// One sample: `pin_v` the ADC pin's voltage (`None`: no measurement),
    /// the rotors' thrusts. Returns the level when it worsens.
    pub fn update(
        &mut self,
        cfg: &BatteryConfig,
        now_us: u64,
        dt_s: f32,
        pin_v: Option<f32>,
        rotor_thrust_n: &[f32; 4],
        armed: bool,
    ) -> Option<Level> {
        let s = &mut self.state;
        s.current_a = if armed { rotor_current_a(cfg.current_per_thrust, rotor_thrust_n) } else { 0.0 };
        s.consumed_mah += s.current_a * dt_s / 3.6;
        let v = pin_v.map(|p| p * cfg.divider).filter(|v| v.is_finite() && *v >= 0.0)?;
        let a = dt_s / (FILTER_S + dt_s);
        let filtered = s.voltage_v.map_or(v, |f| f + a * (v - f));
        s.voltage_v = Some(filtered);
        let cells = cfg.cells.max(1) as f32;
        s.remaining = Some(charge_left((filtered + s.current_a * cfg.resistance_ohm) / cells));
        let threshold = |l: Level| match l {
            Level::Low => cfg.low_v,
            Level::Critical => cfg.critical_v,
            Level::Normal => f32::INFINITY,
        };
        // Back to normal only on the ground, with the voltage above the level held.
        if !armed && s.level != Level::Normal && filtered > threshold(s.level) {
            s.level = Level::Normal;
        }
        let next = match s.level {
            Level::Normal => Level::Low,
            _ => Level::Critical,
        };
        let crossed = (next == Level::Low && filtered < cfg.low_v) || filtered < cfg.critical_v;
        if s.level == Level::Critical || !crossed {
            self.below_since_us = None;
            return None;
        }
        let since = *self.below_since_us.get_or_insert(now_us);
        if now_us.saturating_sub(since) as f32 * 1e-6 < DEBOUNCE_S {
            return None;
        }
        self.below_since_us = None;
        // Straight to critical when the voltage is below both.
        s.level = if filtered < cfg.critical_v { Level::Critical } else { Level::Low };
        Some(s.level)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: BatteryConfig = BatteryConfig {
        cells: 4,
        low_v: 14.0,
        critical_v: 13.2,
        divider: 6.1,
        resistance_ohm: 0.06,
        current_per_thrust: 0.35,
    };

    fn run(b: &mut Battery, from_s: f32, seconds: f32, pack_v: f32, armed: bool) -> Vec<(f32, Level)> {
        let mut out = Vec::new();
        for k in 0..(seconds * 100.0) as u32 {
            let t = from_s + k as f32 * 0.01;
            if let Some(l) = b.update(&CFG, (t * 1e6) as u64, 0.01, Some(pack_v / CFG.divider), &[3.4; 4], armed) {
                out.push((t, l));
            }
        }
        out
    }

    #[test]
    fn a_sagging_pack_warns_then_goes_critical_after_the_debounce_and_a_moment_does_not() {
        let mut b = Battery::default();
        assert!(run(&mut b, 0.0, 5.0, 16.0, true).is_empty());
        assert!((b.state().voltage_v.unwrap() - 16.0).abs() < 0.01);
        assert!((8.0..10.0).contains(&b.state().current_a), "{:?}", b.state());
        let left = b.state().remaining.unwrap();
        assert!((0.75..0.95).contains(&left), "16 V under 9 A on 4S: {left}");
        // Half a second at 13 V: the filter and the debounce hold.
        assert!(run(&mut b, 5.0, 0.5, 13.0, true).is_empty());
        assert!(run(&mut b, 5.5, 3.0, 16.0, true).is_empty());
        // Down to 13.8 V: low after the filter and 2 s.
        let low = run(&mut b, 8.5, 6.0, 13.8, true);
        assert_eq!(low.len(), 1);
        assert_eq!(low[0].1, Level::Low);
        // The filter reaches 14 V after ln(2.2 / 0.2) = 2.4 s, then 2 s of debounce.
        assert!((12.5..13.3).contains(&low[0].0), "{low:?}");
        let crit = run(&mut b, 14.5, 6.0, 13.0, true);
        assert_eq!(crit.iter().map(|x| x.1).collect::<Vec<_>>(), [Level::Critical]);
        // Held in flight whatever the voltage does; cleared on the ground once it is back.
        assert!(run(&mut b, 20.5, 3.0, 16.0, true).is_empty());
        assert_eq!(b.state().level, Level::Critical);
        run(&mut b, 23.5, 3.0, 16.0, false);
        assert_eq!(b.state().level, Level::Normal);
        assert!(b.state().consumed_mah > 0.0);
        // No measurement: nothing known, nothing acts.
        let mut none = Battery::default();
        assert_eq!(none.update(&CFG, 0, 0.01, None, &[3.4; 4], true), None);
        assert_eq!((none.state().voltage_v, none.state().remaining), (None, None));
        assert_eq!(none.update(&CFG, 0, 0.01, Some(f32::NAN), &[3.4; 4], true), None);
    }
}
