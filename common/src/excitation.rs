//! Excitation signals for system identification, superposed on one axis's
//! attitude setpoint around hover: a doublet, a linear chirp or a
//! multisine (Schroeder phases), each bounded by its amplitude so that the
//! vehicle stays within its attitude limits. Shared by `fc-sitl fly`'s
//! scenarios and gcs's records, so that both excite the vehicle alike.

use core::f64::consts::PI;

/// The shape of an excitation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExcitationKind {
    /// `+A` for the first half of the duration, `-A` for the second.
    Doublet,
    /// A sine sweeping linearly from `f0` to `f1` over the duration,
    /// faded in and out over [`FADE_S`].
    Chirp,
    /// [`MULTISINE_TONES`] sines log-spaced from `f0` to `f1`, Schroeder
    /// phases (a low crest factor), scaled so that no sample exceeds `A`.
    Multisine,
}

impl ExcitationKind {
    pub const NAMES: [&'static str; 3] = ["doublet", "chirp", "multisine"];

    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "doublet" => Some(Self::Doublet),
            "chirp" => Some(Self::Chirp),
            "multisine" => Some(Self::Multisine),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

/// The chirp's fade in and out [s]: no step in the setpoint at either end.
pub const FADE_S: f64 = 0.3;
/// Tones of a multisine.
pub const MULTISINE_TONES: usize = 8;
/// The largest amplitude an excitation may have [rad] (15 deg): well
/// inside the attitude limits (ATT_ANG_MAX defaults to 35 deg).
pub const MAX_AMPLITUDE_RAD: f64 = 15.0 * PI / 180.0;

/// One excitation on one axis (0 roll, 1 pitch, 2 yaw), from `start_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Excitation {
    pub kind: ExcitationKind,
    pub axis: usize,
    pub amplitude_rad: f64,
    /// Frequency range [Hz] (chirp, multisine; a doublet ignores it).
    pub f0_hz: f64,
    pub f1_hz: f64,
    pub duration_s: f64,
    pub start_s: f64,
}

/// What is wrong with an excitation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExcitationError {
    Axis,
    Amplitude,
    Frequencies,
    Timing,
}

impl core::fmt::Display for ExcitationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Axis => "the axis must be roll, pitch or yaw",
            Self::Amplitude => "the amplitude must be finite, > 0 and at most 15 deg",
            Self::Frequencies => "the frequencies must be finite with 0 < f0 <= f1 <= a quarter of the sample rate",
            Self::Timing => "the duration must be finite and > 0, the start finite and >= 0",
        })
    }
}

impl Excitation {
    /// Checked against the sample time of the vehicle that flies it.
    pub fn validate(&self, sample_time_s: f64) -> Result<(), ExcitationError> {
        if self.axis > 2 {
            return Err(ExcitationError::Axis);
        }
        let a = self.amplitude_rad;
        if !(a.is_finite() && a > 0.0 && a <= MAX_AMPLITUDE_RAD + 1e-12) {
            return Err(ExcitationError::Amplitude);
        }
        let nyquist_half = 0.25 / sample_time_s;
        if self.kind != ExcitationKind::Doublet
            && !(self.f0_hz.is_finite()
                && self.f1_hz.is_finite()
                && self.f0_hz > 0.0
                && self.f0_hz <= self.f1_hz
                && self.f1_hz <= nyquist_half)
        {
            return Err(ExcitationError::Frequencies);
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.start_s.is_finite() && self.start_s >= 0.0) {
            return Err(ExcitationError::Timing);
        }
        Ok(())
    }

    /// The setpoint offset on the excitation's axis at `t` [rad] (0 outside it).
    pub fn value_rad(&self, t: f64) -> f64 {
        let tau = t - self.start_s;
        let d = self.duration_s;
        if !(0.0..d).contains(&tau) {
            return 0.0;
        }
        let a = self.amplitude_rad;
        match self.kind {
            ExcitationKind::Doublet => {
                if tau < 0.5 * d {
                    a
                } else {
                    -a
                }
            }
            ExcitationKind::Chirp => {
                let fade = (tau / FADE_S).min((d - tau) / FADE_S).min(1.0);
                let phase = 2.0 * PI * (self.f0_hz * tau + 0.5 * (self.f1_hz - self.f0_hz) / d * tau * tau);
                a * fade * libm::sin(phase)
            }
            ExcitationKind::Multisine => {
                let fade = (tau / FADE_S).min((d - tau) / FADE_S).min(1.0);
                a * fade * multisine(self.f0_hz, self.f1_hz, tau) / MULTISINE_PEAK
            }
        }
    }
}

/// The sum of the tones at `t`, each of unit amplitude.
fn multisine(f0: f64, f1: f64, t: f64) -> f64 {
    let n = MULTISINE_TONES;
    (0..n)
        .map(|k| {
            let f = if n > 1 { f0 * libm::pow(f1 / f0, k as f64 / (n - 1) as f64) } else { f0 };
            // Schroeder: phi_k = -pi k (k + 1) / n.
            let phase = -PI * (k * (k + 1)) as f64 / n as f64;
            libm::sin(2.0 * PI * f * t + phase)
        })
        .sum()
}

/// A bound on `|multisine|` for any band (the sum of its unit tones can
/// reach at most `n`; Schroeder phases keep it near `sqrt(2 n)`, but the
/// bound must hold for every band, so the sum's own ceiling is used).
const MULTISINE_PEAK: f64 = MULTISINE_TONES as f64;

/// An excitation as a file or a request gives it: the axis by name, the
/// amplitude in degrees (`fc-sitl fly` scenarios, gcs records).
#[cfg(feature = "std")]
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationSpec {
    /// doublet, chirp or multisine.
    pub kind: std::string::String,
    pub axis: std::string::String,
    pub amplitude_deg: f64,
    #[serde(default)]
    pub f0_hz: f64,
    #[serde(default)]
    pub f1_hz: f64,
    pub duration_s: f64,
    /// When it starts [s].
    #[serde(default = "default_start_s")]
    pub at_s: f64,
}

#[cfg(feature = "std")]
fn default_start_s() -> f64 {
    0.5
}

#[cfg(feature = "std")]
impl ExcitationSpec {
    /// The signal, checked for a vehicle sampled every `sample_time_s`.
    pub fn signal(&self, sample_time_s: f64) -> Result<Excitation, std::string::String> {
        use std::format;
        let kind = ExcitationKind::parse(&self.kind).ok_or_else(|| {
            format!("excitation kind '{}' must be one of {}", self.kind, ExcitationKind::NAMES.join(", "))
        })?;
        let axis = ["roll", "pitch", "yaw"]
            .iter()
            .position(|a| *a == self.axis)
            .ok_or_else(|| format!("excitation axis '{}' must be roll, pitch or yaw", self.axis))?;
        let e = Excitation {
            kind,
            axis,
            amplitude_rad: self.amplitude_deg.to_radians(),
            f0_hz: self.f0_hz,
            f1_hz: self.f1_hz,
            duration_s: self.duration_s,
            start_s: self.at_s,
        };
        e.validate(sample_time_s).map_err(|err| format!("excitation: {err}"))?;
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chirp() -> Excitation {
        Excitation {
            kind: ExcitationKind::Chirp,
            axis: 0,
            amplitude_rad: 0.1,
            f0_hz: 0.5,
            f1_hz: 5.0,
            duration_s: 8.0,
            start_s: 1.0,
        }
    }

    #[test]
    fn every_shape_stays_within_its_amplitude_and_is_zero_outside_its_window() {
        for kind in [ExcitationKind::Doublet, ExcitationKind::Chirp, ExcitationKind::Multisine] {
            let e = Excitation { kind, ..chirp() };
            assert!(e.validate(0.01).is_ok());
            let peak = (0..1200).map(|i| e.value_rad(i as f64 * 0.01).abs()).fold(0.0, f64::max);
            assert!(peak <= e.amplitude_rad + 1e-12 && peak > 0.3 * e.amplitude_rad, "{kind:?}: {peak}");
            assert_eq!(e.value_rad(0.99), 0.0);
            assert_eq!(e.value_rad(9.0), 0.0);
        }
        // A doublet: up, then down by as much.
        let d = Excitation { kind: ExcitationKind::Doublet, ..chirp() };
        assert_eq!((d.value_rad(2.0), d.value_rad(7.0)), (0.1, -0.1));
    }

    #[test]
    fn the_chirp_sweeps_its_band() {
        let e = chirp();
        let crossings = |from: f64, to: f64| {
            let v: Vec<f64> =
                (0..((to - from) / 0.001) as usize).map(|i| e.value_rad(from + i as f64 * 0.001)).collect();
            v.windows(2).filter(|w| w[0] != 0.0 && w[0].signum() != w[1].signum()).count()
        };
        // f0 D + (f1 - f0) D / 2 = 22 cycles over the sweep, two crossings each.
        let all = crossings(1.0, 9.0);
        assert!((42..=46).contains(&all), "{all}");
        // Near the end (tau 6.5 to 7.5 s) it runs at about 4.4 Hz.
        let late = crossings(7.5, 8.5);
        assert!((8..=10).contains(&late), "{late}");
    }

    #[test]
    fn a_bad_excitation_is_refused_with_what_is_wrong() {
        let bad = |f: &dyn Fn(&mut Excitation)| {
            let mut e = chirp();
            f(&mut e);
            e.validate(0.01).unwrap_err()
        };
        assert_eq!(bad(&|e| e.axis = 3), ExcitationError::Axis);
        assert_eq!(bad(&|e| e.amplitude_rad = 0.5), ExcitationError::Amplitude);
        assert_eq!(bad(&|e| e.amplitude_rad = f64::NAN), ExcitationError::Amplitude);
        assert_eq!(bad(&|e| e.f1_hz = 30.0), ExcitationError::Frequencies);
        assert_eq!(bad(&|e| e.f0_hz = 6.0), ExcitationError::Frequencies);
        assert_eq!(bad(&|e| e.duration_s = 0.0), ExcitationError::Timing);
        assert_eq!(ExcitationKind::parse("chirp"), Some(ExcitationKind::Chirp));
        assert_eq!(ExcitationKind::parse("sine"), None);
    }
}
