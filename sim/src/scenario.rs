//! Flight scenarios for offline lockstep flights: built-in ones and TOML files.
//!
//! ```toml
//! name = "my-step"
//! samples = 1000                    # at the airframe's sample time
//! initial_attitude_deg = [0, 0, 0]  # roll, pitch, yaw at t = 0
//! step = { axis = "roll", deg = 10, at_s = 0.5 }
//! disturbance_torque_n_m = [0.05, 0, 0]   # FRD, constant
//! gust = { torque_sigma_n_m = 0.02, force_sigma_n = 0.5, correlation_time_s = 0.5 }
//! sensor_noise = true
//! seed = 1
//! yaw_rate_deg_s = 0                # a sustained yaw rate, the heading turning with it
//! # superposed on one axis's setpoint, to identify the vehicle (common::excitation):
//! excitation = { kind = "chirp", axis = "roll", amplitude_deg = 5, f0_hz = 0.3, f1_hz = 4, duration_s = 8, at_s = 1 }
//! ```

use common::excitation::ExcitationSpec;
use common::plant::GustSpec;
use serde::Deserialize;

/// A setpoint step.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    pub axis: String,
    pub deg: f64,
    #[serde(default)]
    pub at_s: f64,
}

fn axis_index(name: &str) -> Option<usize> {
    ["roll", "pitch", "yaw"].iter().position(|a| *a == name)
}

/// Gusts as in [`GustSpec`].
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GustToml {
    pub torque_sigma_n_m: f64,
    pub force_sigma_n: f64,
    pub correlation_time_s: f64,
}

fn default_samples() -> usize {
    1000
}
fn yes() -> bool {
    true
}
fn altitude() -> f64 {
    50.0
}

/// One scenario.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default = "default_samples")]
    pub samples: usize,
    #[serde(default)]
    pub initial_attitude_deg: [f64; 3],
    #[serde(default)]
    pub step: Option<StepSpec>,
    #[serde(default)]
    pub disturbance_torque_n_m: [f64; 3],
    #[serde(default)]
    pub gust: Option<GustToml>,
    #[serde(default = "yes")]
    pub sensor_noise: bool,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "altitude")]
    pub altitude_m: f64,
    /// A yaw rate held all through: the heading setpoint turns with it, and
    /// the rate is fed forward.
    #[serde(default)]
    pub yaw_rate_deg_s: f64,
    /// Superposed on one axis's setpoint.
    #[serde(default)]
    pub excitation: Option<ExcitationSpec>,
}

/// The built-in excitation scenarios, for `fc-sitl identify` (not in
/// `compare`'s set).
pub const IDENTIFICATION: &[&str] =
    &["chirp-roll", "chirp-pitch", "chirp-yaw", "doublet-roll", "doublet-pitch", "doublet-yaw"];

pub const BUILT_IN: &[&str] = &[
    "step-roll",
    "step-pitch",
    "step-yaw",
    "initial-attitude",
    "disturbance",
    "gusts",
    "recovery-45",
    "yawing-roll-step",
];

/// The yaw rate of `yawing-roll-step` [deg/s]: near the airframe's limit
/// (ATT_YRATE_MAX is 200), where the TV-LQR's coupling terms matter.
pub const YAWING_RATE_DEG_S: f64 = 180.0;

impl Scenario {
    fn base(name: &str) -> Self {
        Scenario {
            name: name.into(),
            samples: 1000,
            initial_attitude_deg: [0.0; 3],
            step: None,
            disturbance_torque_n_m: [0.0; 3],
            gust: None,
            sensor_noise: true,
            seed: 1,
            altitude_m: 50.0,
            yaw_rate_deg_s: 0.0,
            excitation: None,
        }
    }

    pub fn built_in(name: &str) -> Option<Self> {
        let step = |axis: &str| Some(StepSpec { axis: axis.into(), deg: 10.0, at_s: 0.5 });
        let mut s = Self::base(name);
        match name {
            "step-roll" => s.step = step("roll"),
            "step-pitch" => s.step = step("pitch"),
            "step-yaw" => s.step = step("yaw"),
            "initial-attitude" => s.initial_attitude_deg = [20.0, 20.0, 20.0],
            // About 40 % of the hover roll authority: a visible offset without integral action.
            "disturbance" => s.disturbance_torque_n_m = [0.05, 0.0, 0.0],
            "gusts" => s.gust = Some(GustToml { torque_sigma_n_m: 0.02, force_sigma_n: 0.5, correlation_time_s: 0.5 }),
            // Large attitudes: where the linear designs' small-angle model is furthest off.
            "recovery-45" => s.initial_attitude_deg = [45.0, 45.0, 0.0],
            // Large body rates: a roll step while yawing near the limit
            // (the thesis's case for the time-varying LQR).
            "yawing-roll-step" => {
                s.yaw_rate_deg_s = YAWING_RATE_DEG_S;
                s.step = Some(StepSpec { axis: "roll".into(), deg: 10.0, at_s: 1.0 });
            }
            _ => {
                let (kind, axis) = name.split_once('-')?;
                if !IDENTIFICATION.contains(&name) {
                    return None;
                }
                // A chirp across the attitude loop's band (yaw's is lower:
                // its authority is a tenth of roll's), or a 2 s doublet; 5 deg.
                let (f0_hz, f1_hz) = if axis == "yaw" { (0.2, 2.0) } else { (0.3, 4.0) };
                let duration_s = if kind == "chirp" { 8.0 } else { 2.0 };
                s.excitation = Some(ExcitationSpec {
                    kind: kind.into(),
                    axis: axis.into(),
                    amplitude_deg: 5.0,
                    f0_hz,
                    f1_hz,
                    duration_s,
                    at_s: 1.0,
                });
            }
        }
        Some(s)
    }

    /// A built-in name or a TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, String> {
        if let Some(s) = Self::built_in(name_or_path) {
            return Ok(s);
        }
        if !std::path::Path::new(name_or_path).exists() {
            return Err(format!(
                "unknown scenario '{name_or_path}' (built in: {}, {}; or a .toml file)",
                BUILT_IN.join(", "),
                IDENTIFICATION.join(", ")
            ));
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|e| format!("cannot read {name_or_path}: {e}"))?;
        let s: Scenario = toml::from_str(&text).map_err(|e| format!("scenario {name_or_path}: {e}"))?;
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1_000_000).contains(&self.samples) {
            return Err("samples must be 1..=1000000".into());
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&self.initial_attitude_deg) || self.initial_attitude_deg[..2].iter().any(|a| a.abs() > 80.0) {
            return Err("initial_attitude_deg must be finite, roll and pitch within +-80".into());
        }
        if !finite(&self.disturbance_torque_n_m) || !self.altitude_m.is_finite() || self.altitude_m <= 0.0 {
            return Err("disturbance_torque_n_m must be finite and altitude_m > 0".into());
        }
        if !self.yaw_rate_deg_s.is_finite() || self.yaw_rate_deg_s.abs() > 1000.0 {
            return Err("yaw_rate_deg_s must be finite and within +-1000".into());
        }
        if let Some(st) = &self.step {
            self.step_axis()?;
            if !st.deg.is_finite() || st.deg.abs() > 80.0 || !st.at_s.is_finite() || st.at_s < 0.0 {
                return Err("step: deg within +-80, at_s >= 0".into());
            }
        }
        if let Some(e) = &self.excitation {
            e.signal(0.01)?;
        }
        if let Some(g) = &self.gust
            && (![g.torque_sigma_n_m, g.force_sigma_n, g.correlation_time_s].iter().all(|v| v.is_finite() && *v >= 0.0)
                || g.correlation_time_s <= 0.0)
        {
            return Err("gust values must be finite, >= 0, correlation_time_s > 0".into());
        }
        Ok(())
    }

    /// The attitude reference at `t`: level (heading 0, or turning at the
    /// scenario's yaw rate) from the start, plus the step.
    pub fn reference_rad(&self, t: f64) -> [f64; 3] {
        let mut euler = [0.0, 0.0, common::frame::wrap_pi(self.yaw_rate_deg_s.to_radians() * t)];
        if let (Ok(Some(axis)), Some(st)) = (self.step_axis(), &self.step)
            && t >= st.at_s
        {
            euler[axis] = st.deg.to_radians();
        }
        if let Some(e) = self.excitation.as_ref().and_then(|e| e.signal(0.01).ok()) {
            euler[e.axis] += e.value_rad(t);
        }
        euler
    }

    /// The body rates (FRD) of the reference at `t`, fed forward: a heading
    /// turning at the yaw rate, seen from the reference attitude (rolled, a
    /// turn about the vertical is part pitch rate, part yaw rate).
    pub fn reference_rate_rad_s(&self, t: f64) -> [f64; 3] {
        let [phi, theta, _] = self.reference_rad(t);
        let yaw_rate = self.yaw_rate_deg_s.to_radians();
        [-yaw_rate * theta.sin(), yaw_rate * theta.cos() * phi.sin(), yaw_rate * theta.cos() * phi.cos()]
    }

    /// Each axis's metrics of a flight of this scenario: against its step,
    /// or against its initial attitude where it starts off level.
    pub fn metrics(&self, samples: &[common::record::RecordSample]) -> [common::metrics::AxisMetrics; 3] {
        use common::metrics::{Step, axis_metrics};
        let step_axis = self.step_axis().ok().flatten();
        core::array::from_fn(|axis| {
            let init = self.initial_attitude_deg[axis].to_radians();
            let step = match (step_axis, &self.step) {
                (Some(a), Some(st)) if a == axis => {
                    Some(Step { at_s: st.at_s, from_rad: 0.0, to_rad: st.deg.to_radians() })
                }
                _ if init != 0.0 => Some(Step { at_s: 0.0, from_rad: init, to_rad: 0.0 }),
                _ => None,
            };
            axis_metrics(samples, axis, step)
        })
    }

    /// The scenario as a file [`Scenario::load`] reads back.
    pub fn to_toml(&self) -> String {
        // `{:?}` writes the shortest text that reads back to the same f64.
        let v3 = |v: [f64; 3]| format!("[{:?}, {:?}, {:?}]", v[0], v[1], v[2]);
        let mut s = format!(
            "name = {:?}\nsamples = {}\ninitial_attitude_deg = {}\ndisturbance_torque_n_m = {}\n\
             sensor_noise = {}\nseed = {}\naltitude_m = {:?}\nyaw_rate_deg_s = {:?}\n",
            self.name,
            self.samples,
            v3(self.initial_attitude_deg),
            v3(self.disturbance_torque_n_m),
            self.sensor_noise,
            self.seed,
            self.altitude_m,
            self.yaw_rate_deg_s
        );
        if let Some(st) = &self.step {
            s += &format!("step = {{ axis = {:?}, deg = {:?}, at_s = {:?} }}\n", st.axis, st.deg, st.at_s);
        }
        if let Some(g) = &self.gust {
            s += &format!(
                "gust = {{ torque_sigma_n_m = {:?}, force_sigma_n = {:?}, correlation_time_s = {:?} }}\n",
                g.torque_sigma_n_m, g.force_sigma_n, g.correlation_time_s
            );
        }
        if let Some(e) = &self.excitation {
            s += &format!(
                "excitation = {{ kind = {:?}, axis = {:?}, amplitude_deg = {:?}, f0_hz = {:?}, f1_hz = {:?}, \
                 duration_s = {:?}, at_s = {:?} }}\n",
                e.kind, e.axis, e.amplitude_deg, e.f0_hz, e.f1_hz, e.duration_s, e.at_s
            );
        }
        s
    }

    /// The axis index of the step, if any.
    pub fn step_axis(&self) -> Result<Option<usize>, String> {
        match &self.step {
            None => Ok(None),
            Some(s) => match axis_index(&s.axis) {
                Some(i) => Ok(Some(i)),
                None => Err(format!("step axis '{}' must be roll, pitch or yaw", s.axis)),
            },
        }
    }

    pub fn gust_spec(&self) -> Option<GustSpec> {
        self.gust.map(|g| GustSpec {
            torque_sigma_n_m: g.torque_sigma_n_m,
            force_sigma_n: g.force_sigma_n,
            correlation_time_s: g.correlation_time_s,
        })
    }
}
