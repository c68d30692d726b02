//! Airframes: the physical parameters of a vehicle, each tagged with where it
//! comes from (the source document, or an assumption and its reasoning).
//!
//! `quad-plus` is the thesis's "+" quadcopter (document 000, corrected as in
//! `docs/model.md`). Values can be overridden from a TOML file (see
//! [`Airframe::from_toml`]); the rotor layout is geometry as data
//! ([`PLUS_ROTORS`]).
//!
//! ```
//! let af = common::airframe::Airframe::quad_plus();
//! assert!((af.hover_thrust_per_rotor_n() - 3.5346).abs() < 1e-3);
//! ```

use core::fmt;

/// Where a parameter value comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// Stated in the source document (where).
    Document(&'static str),
    /// The document is silent; the value is assumed (why).
    Assumed(&'static str),
}

/// Sense of rotation of a rotor seen from above.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spin {
    Clockwise,
    CounterClockwise,
}

impl Spin {
    /// Sign of the rotor's angular velocity about body z (FRD, z down):
    /// clockwise seen from above is positive about +z_frd.
    pub const fn sign_z_frd(self) -> f64 {
        match self {
            Spin::Clockwise => 1.0,
            Spin::CounterClockwise => -1.0,
        }
    }
}

/// One rotor: its position as a unit direction in the body x-y plane (times
/// the arm length) and its spin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorDef {
    pub direction_frd: [f64; 2],
    pub spin: Spin,
}

/// The thesis's "+" layout (model.md, corrections 2 and 4), in FRD: rotor 1
/// front, 2 right, 3 rear, 4 left; 1 and 3 clockwise seen from above.
pub const PLUS_ROTORS: [RotorDef; 4] = [
    RotorDef { direction_frd: [1.0, 0.0], spin: Spin::Clockwise },
    RotorDef { direction_frd: [0.0, 1.0], spin: Spin::CounterClockwise },
    RotorDef { direction_frd: [-1.0, 0.0], spin: Spin::Clockwise },
    RotorDef { direction_frd: [0.0, -1.0], spin: Spin::CounterClockwise },
];

/// ESC command to static rotor thrust, eq. 3.36: `F = a2 x^2 + a1 x + a0`
/// with `x` in 0..=`command_max` (pulse width minus 1000 us). At `x = 0` the
/// motor is stopped and gives no thrust.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EscCurve {
    pub a2: f64,
    pub a1: f64,
    pub a0: f64,
    pub command_max: f64,
}

impl EscCurve {
    pub fn thrust_n(&self, command: f64) -> f64 {
        let x = command.clamp(0.0, self.command_max);
        if x <= 0.0 { 0.0 } else { (self.a2 * x + self.a1) * x + self.a0 }
    }

    /// The command that gives `thrust_n` (the inverse of eq. 3.36), clamped to
    /// the command range. Thrusts below the curve's idle value map to 0.
    pub fn command_for_thrust(&self, thrust_n: f64) -> f64 {
        if thrust_n.is_nan() || thrust_n <= self.a0 {
            return 0.0;
        }
        let c = self.a0 - thrust_n;
        let x = if self.a2.abs() < 1e-300 {
            -c / self.a1
        } else {
            (-self.a1 + libm::sqrt(self.a1 * self.a1 - 4.0 * self.a2 * c)) / (2.0 * self.a2)
        };
        x.clamp(0.0, self.command_max)
    }
}

/// Physical parameters of a rigid-body multirotor with fixed rotors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Airframe {
    pub mass_kg: f64,
    /// Principal moments of inertia about x, y, z of FRD.
    pub inertia_kg_m2: [f64; 3],
    pub arm_length_m: f64,
    pub gravity_m_s2: f64,
    /// b: rotor thrust per squared rotor speed.
    pub thrust_coeff_n_s2_rad2: f64,
    /// d: rotor drag torque per squared rotor speed.
    pub drag_coeff_n_m_s2_rad2: f64,
    /// Jr: inertia of one rotor with its propeller.
    pub rotor_inertia_kg_m2: f64,
    pub rotor_thrust_min_n: f64,
    pub rotor_thrust_max_n: f64,
    /// First-order lag of rotor speed behind the ESC command.
    pub motor_time_constant_s: f64,
    /// Rotor drag: force against the body's horizontal (x, y) velocity.
    pub rotor_drag_n_s_m: f64,
    pub esc: EscCurve,
    /// Control sample time.
    pub sample_time_s: f64,
}

/// A parameter of [`Airframe`] for files and tables: key, unit, bounds, source.
#[derive(Clone, Copy, Debug)]
pub struct Field {
    pub key: &'static str,
    pub unit: &'static str,
    pub source: Source,
    /// Strictly positive, or allowed to be zero.
    pub positive: bool,
    pub get: fn(&Airframe) -> f64,
    pub set: fn(&mut Airframe, f64),
}

macro_rules! field {
    ($key:literal, $unit:literal, $pos:expr, $src:expr, |$a:ident| $place:expr) => {
        Field {
            key: $key,
            unit: $unit,
            source: $src,
            positive: $pos,
            get: |$a: &Airframe| $place,
            set: |$a: &mut Airframe, v: f64| $place = v,
        }
    };
}

use Source::{Assumed, Document};

/// Every parameter of `quad-plus`, in file order.
pub const FIELDS: &[Field] = &[
    field!("mass_kg", "kg", true, Document("000, sec. 3.2.3: m = 1.44123 kg"), |a| a.mass_kg),
    field!(
        "inertia_xx_kg_m2",
        "kg m^2",
        true,
        Document("000, eq. before 3.2.4 (unit printed as Kg m^3, a typo)"),
        |a| a.inertia_kg_m2[0]
    ),
    field!("inertia_yy_kg_m2", "kg m^2", true, Document("000, eq. before 3.2.4"), |a| a.inertia_kg_m2[1]),
    field!("inertia_zz_kg_m2", "kg m^2", true, Document("000, eq. before 3.2.4"), |a| a.inertia_kg_m2[2]),
    field!("arm_length_m", "m", true, Document("000, sec. 3.2.3: l = 0.29 m"), |a| a.arm_length_m),
    field!("gravity_m_s2", "m/s^2", true, Assumed("standard gravity, rounded; the document does not state g"), |a| a
        .gravity_m_s2),
    field!(
        "thrust_coeff_n_s2_rad2",
        "N/(rad/s)^2",
        true,
        Assumed("11x4.7 prop: hover at about 420 rad/s (model.md)"),
        |a| a.thrust_coeff_n_s2_rad2
    ),
    field!(
        "drag_coeff_n_m_s2_rad2",
        "N m/(rad/s)^2",
        true,
        Assumed("typical d/b = 0.019 m for an 11 inch prop; eq. 3.37 cannot be d (model.md)"),
        |a| a.drag_coeff_n_m_s2_rad2
    ),
    field!("rotor_inertia_kg_m2", "kg m^2", false, Assumed("2810 motor bell plus 11 inch prop (model.md)"), |a| a
        .rotor_inertia_kg_m2),
    field!("rotor_thrust_min_n", "N", false, Assumed("a stopped rotor gives no thrust"), |a| a.rotor_thrust_min_n),
    field!("rotor_thrust_max_n", "N", true, Document("000, eq. 3.36 at x = 1000"), |a| a.rotor_thrust_max_n),
    field!(
        "motor_time_constant_s",
        "s",
        true,
        Assumed("750 KV motor with an 11 inch prop on 4S: 20-40 ms; 30 ms taken"),
        |a| a.motor_time_constant_s
    ),
    field!(
        "rotor_drag_n_s_m",
        "N s/m",
        false,
        Assumed(
            "rotor drag (blade flapping), D/m = 0.4 1/s as measured on quadrotors of this size (Faessler et al. 2018); the document has no drag"
        ),
        |a| a.rotor_drag_n_s_m
    ),
    field!("esc_a2_n", "N", false, Document("000, eq. 3.36: 9e-6 x^2 (x = pulse - 1000 us)"), |a| a.esc.a2),
    field!("esc_a1_n", "N", false, Document("000, eq. 3.36: 0.0037 x"), |a| a.esc.a1),
    field!("esc_a0_n", "N", false, Document("000, eq. 3.36: 0.1613"), |a| a.esc.a0),
    field!("esc_command_max", "1", true, Document("000, fig. 11: command 0..1000 (1000-2000 us)"), |a| a
        .esc
        .command_max),
    field!("sample_time_s", "s", true, Document("000, sec. 4: flight tests logged at 0.01 s"), |a| a.sample_time_s),
];

/// Why an airframe file or value was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum AirframeError {
    #[cfg(feature = "std")]
    UnknownAirframe(String),
    #[cfg(feature = "std")]
    Parse(String),
    #[cfg(feature = "std")]
    UnknownKey {
        key: String,
        suggestion: Option<&'static str>,
    },
    #[cfg(feature = "std")]
    MissingKeys(Vec<&'static str>),
    #[cfg(feature = "std")]
    WrongType {
        key: String,
        found: &'static str,
    },
    NonPhysical {
        key: &'static str,
        value: f64,
        reason: &'static str,
    },
}

impl fmt::Display for AirframeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            #[cfg(feature = "std")]
            AirframeError::UnknownAirframe(n) => {
                write!(f, "unknown airframe '{n}' (known: {})", Airframe::NAMES.join(", "))
            }
            #[cfg(feature = "std")]
            AirframeError::Parse(e) => write!(f, "airframe file is not valid TOML: {e}"),
            #[cfg(feature = "std")]
            AirframeError::UnknownKey { key, suggestion: Some(s) } => {
                write!(f, "unknown airframe key '{key}' (did you mean '{s}'?)")
            }
            #[cfg(feature = "std")]
            AirframeError::UnknownKey { key, suggestion: None } => write!(f, "unknown airframe key '{key}'"),
            #[cfg(feature = "std")]
            AirframeError::MissingKeys(keys) => write!(
                f,
                "airframe file has no 'base' and lacks keys: {} (give every key, or set base = \"quad-plus\" to override a few)",
                keys.join(", ")
            ),
            #[cfg(feature = "std")]
            AirframeError::WrongType { key, found } => {
                write!(f, "airframe key '{key}' must be a number, found {found}")
            }
            AirframeError::NonPhysical { key, value, reason } => {
                write!(f, "airframe value {key} = {value} is not physical: {reason}")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for AirframeError {}

/// The airframes the stack flies: which plant, mixer and control chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum AirframeKind {
    /// Document 000's "+" quadcopter (fixed rotors).
    #[default]
    QuadPlus,
    /// Document 001's thrust-vectoring quadcopter (tilting rotors).
    QuadTilt,
}

impl AirframeKind {
    pub const ALL: [Self; 2] = [Self::QuadPlus, Self::QuadTilt];

    /// The name on command lines, in records and in the API.
    pub const fn name(self) -> &'static str {
        match self {
            Self::QuadPlus => "quad-plus",
            Self::QuadTilt => "quad-tilt",
        }
    }

    /// Where a SITL vehicle of this airframe keeps its parameters (in a
    /// data directory): one file per airframe, as their tables differ.
    pub const fn sitl_param_file(self) -> &'static str {
        match self {
            Self::QuadPlus => "sitl-params.bin",
            Self::QuadTilt => "sitl-params-quad-tilt.bin",
        }
    }
}

impl core::fmt::Display for AirframeKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(feature = "std")]
impl core::str::FromStr for AirframeKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            let known: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
            format!("unknown airframe '{s}' (known: {})", known.join(", "))
        })
    }
}

impl Airframe {
    /// Names of the built-in airframes.
    pub const NAMES: &'static [&'static str] = &["quad-plus"];

    /// The thesis's quadcopter with the values of model.md.
    pub const fn quad_plus() -> Self {
        Airframe {
            mass_kg: 1.44123,
            inertia_kg_m2: [0.0174775, 0.0181872, 0.0344789],
            arm_length_m: 0.29,
            gravity_m_s2: 9.81,
            thrust_coeff_n_s2_rad2: 2.0e-5,
            drag_coeff_n_m_s2_rad2: 3.8e-7,
            rotor_inertia_kg_m2: 1.0e-4,
            rotor_thrust_min_n: 0.0,
            rotor_thrust_max_n: 12.86,
            motor_time_constant_s: 0.03,
            rotor_drag_n_s_m: 0.58,
            esc: EscCurve { a2: 9.0e-6, a1: 0.0037, a0: 0.1613, command_max: 1000.0 },
            sample_time_s: 0.01,
        }
    }

    #[cfg(feature = "std")]
    pub fn by_name(name: &str) -> Result<Self, AirframeError> {
        match name {
            "quad-plus" => Ok(Self::quad_plus()),
            _ => Err(AirframeError::UnknownAirframe(name.into())),
        }
    }

    pub fn rotors(&self) -> &'static [RotorDef; 4] {
        &PLUS_ROTORS
    }

    pub fn hover_thrust_per_rotor_n(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2 / 4.0
    }

    /// Rotor speed at hover.
    pub fn hover_rotor_speed_rad_s(&self) -> f64 {
        libm::sqrt(self.hover_thrust_per_rotor_n() / self.thrust_coeff_n_s2_rad2)
    }

    /// k = d / b: yaw torque per unit rotor thrust.
    pub fn yaw_torque_per_thrust_m(&self) -> f64 {
        self.drag_coeff_n_m_s2_rad2 / self.thrust_coeff_n_s2_rad2
    }

    /// Check that every value is finite and physical.
    pub fn validate(&self) -> Result<(), AirframeError> {
        for f in FIELDS {
            let v = (f.get)(self);
            if !v.is_finite() {
                return Err(AirframeError::NonPhysical { key: f.key, value: v, reason: "must be finite" });
            }
            if f.positive && v <= 0.0 {
                return Err(AirframeError::NonPhysical { key: f.key, value: v, reason: "must be greater than zero" });
            }
            if v < 0.0 {
                return Err(AirframeError::NonPhysical { key: f.key, value: v, reason: "must not be negative" });
            }
        }
        let [ixx, iyy, izz] = self.inertia_kg_m2;
        // Principal moments of a rigid body obey the triangle inequality.
        if ixx + iyy < izz || iyy + izz < ixx || izz + ixx < iyy {
            return Err(AirframeError::NonPhysical {
                key: "inertia_zz_kg_m2",
                value: izz,
                reason: "principal moments must satisfy Ixx + Iyy >= Izz (and cyclic)",
            });
        }
        if self.rotor_thrust_max_n <= self.rotor_thrust_min_n {
            return Err(AirframeError::NonPhysical {
                key: "rotor_thrust_max_n",
                value: self.rotor_thrust_max_n,
                reason: "must exceed rotor_thrust_min_n",
            });
        }
        if 4.0 * self.rotor_thrust_max_n <= self.mass_kg * self.gravity_m_s2 {
            return Err(AirframeError::NonPhysical {
                key: "rotor_thrust_max_n",
                value: self.rotor_thrust_max_n,
                reason: "four rotors at full thrust cannot lift the mass",
            });
        }
        if self.esc.thrust_n(self.esc.command_max) <= self.hover_thrust_per_rotor_n() {
            return Err(AirframeError::NonPhysical {
                key: "esc_a2_n",
                value: self.esc.a2,
                reason: "the ESC curve at full command gives less than hover thrust",
            });
        }
        Ok(())
    }

    #[cfg(feature = "std")]
    /// Apply `key = value`, refusing unknown keys and non-physical results
    /// (the airframe is unchanged on error).
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), AirframeError> {
        let f = FIELDS
            .iter()
            .find(|f| f.key == key)
            .ok_or_else(|| AirframeError::UnknownKey { key: key.into(), suggestion: suggest(key) })?;
        let mut next = *self;
        (f.set)(&mut next, value);
        next.validate()?;
        *self = next;
        Ok(())
    }

    /// Load an airframe from TOML. With `base = "quad-plus"` the file
    /// overrides only the keys it names; without `base` it must name them all.
    #[cfg(feature = "std")]
    pub fn from_toml(text: &str) -> Result<Self, AirframeError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| AirframeError::Parse(e.to_string()))?;
        let (mut af, full) = match table.get("base") {
            Some(toml::Value::String(name)) => (Self::by_name(name)?, false),
            Some(other) => return Err(AirframeError::WrongType { key: "base".into(), found: other.type_str() }),
            None => (Self::quad_plus(), true),
        };
        let mut seen = Vec::new();
        for (key, value) in &table {
            if key == "base" {
                continue;
            }
            let f = FIELDS
                .iter()
                .find(|f| f.key == key)
                .ok_or_else(|| AirframeError::UnknownKey { key: key.clone(), suggestion: suggest(key) })?;
            let v = match value {
                toml::Value::Float(x) => *x,
                toml::Value::Integer(i) => *i as f64,
                other => return Err(AirframeError::WrongType { key: key.clone(), found: other.type_str() }),
            };
            (f.set)(&mut af, v);
            seen.push(f.key);
        }
        if full {
            let missing: Vec<_> = FIELDS.iter().map(|f| f.key).filter(|k| !seen.contains(k)).collect();
            if !missing.is_empty() {
                return Err(AirframeError::MissingKeys(missing));
            }
        }
        af.validate()?;
        Ok(af)
    }

    /// A built-in name or a path to a TOML file.
    #[cfg(feature = "std")]
    pub fn load(name_or_path: &str) -> Result<Self, AirframeError> {
        if Self::NAMES.contains(&name_or_path) {
            return Self::by_name(name_or_path);
        }
        if name_or_path.ends_with(".toml") || std::path::Path::new(name_or_path).exists() {
            let text = std::fs::read_to_string(name_or_path)
                .map_err(|e| AirframeError::Parse(format!("cannot read {name_or_path}: {e}")))?;
            return Self::from_toml(&text);
        }
        Err(AirframeError::UnknownAirframe(name_or_path.into()))
    }

    /// The airframe as a complete TOML file, each value commented with its source.
    #[cfg(feature = "std")]
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        for f in FIELDS {
            let src = match f.source {
                Document(w) => format!("document: {w}"),
                Assumed(w) => format!("assumed: {w}"),
            };
            s.push_str(&format!("# [{}] {}\n{} = {:e}\n", f.unit, src, f.key, (f.get)(self)));
        }
        s
    }
}

#[cfg(feature = "std")]
/// The known key closest to `key` by edit distance, if it is close.
fn suggest(key: &str) -> Option<&'static str> {
    fn dist(a: &str, b: &str) -> usize {
        let b: &[u8] = b.as_bytes();
        let mut prev: [usize; 64] = [0; 64];
        let n = b.len().min(63);
        for (j, p) in prev.iter_mut().enumerate().take(n + 1) {
            *p = j;
        }
        for (i, ca) in a.bytes().enumerate() {
            let mut cur = [0usize; 64];
            cur[0] = i + 1;
            for j in 0..n {
                let cost = usize::from(ca != b[j]);
                cur[j + 1] = (prev[j] + cost).min(prev[j + 1] + 1).min(cur[j] + 1);
            }
            prev = cur;
        }
        prev[n]
    }
    FIELDS.iter().map(|f| (dist(key, f.key), f.key)).filter(|(d, _)| *d <= 3).min_by_key(|(d, _)| *d).map(|(_, k)| k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_plus_is_valid_and_hovers_near_the_documents_command() {
        let af = Airframe::quad_plus();
        af.validate().unwrap();
        // model.md: hover needs x ~ 440 on the 0..1000 scale of eq. 3.36.
        let x = af.esc.command_for_thrust(af.hover_thrust_per_rotor_n());
        assert!((x - 440.0).abs() < 2.0, "hover command {x}");
        assert!((af.hover_rotor_speed_rad_s() - 420.0).abs() < 2.0);
        assert!((af.esc.thrust_n(1000.0) - af.rotor_thrust_max_n).abs() < 2e-3);
    }

    #[test]
    fn esc_curve_inverse_round_trips() {
        let esc = Airframe::quad_plus().esc;
        for x in [1.0, 100.0, 440.0, 999.0] {
            assert!((esc.command_for_thrust(esc.thrust_n(x)) - x).abs() < 1e-9);
        }
        assert_eq!(esc.command_for_thrust(-1.0), 0.0);
        assert_eq!(esc.command_for_thrust(f64::NAN), 0.0);
        assert_eq!(esc.command_for_thrust(100.0), 1000.0);
    }

    #[test]
    fn every_field_has_a_unique_key_and_a_source() {
        for (i, a) in FIELDS.iter().enumerate() {
            for b in &FIELDS[i + 1..] {
                assert_ne!(a.key, b.key);
            }
            let text = match a.source {
                Document(t) | Assumed(t) => t,
            };
            assert!(!text.is_empty());
        }
    }

    #[test]
    fn toml_overrides_on_a_base() {
        let af = Airframe::from_toml("base = \"quad-plus\"\nmass_kg = 1.6\narm_length_m = 0.3\n").unwrap();
        assert_eq!(af.mass_kg, 1.6);
        assert_eq!(af.arm_length_m, 0.3);
        assert_eq!(af.inertia_kg_m2, Airframe::quad_plus().inertia_kg_m2);
    }

    #[test]
    fn a_full_file_round_trips() {
        let af = Airframe::quad_plus();
        assert_eq!(Airframe::from_toml(&af.to_toml()).unwrap(), af);
    }

    #[test]
    fn unknown_missing_and_wrong_typed_keys_are_named() {
        let e = Airframe::from_toml("base = \"quad-plus\"\nmas_kg = 1.0").unwrap_err();
        assert_eq!(e, AirframeError::UnknownKey { key: "mas_kg".into(), suggestion: Some("mass_kg") });
        assert!(e.to_string().contains("did you mean 'mass_kg'"));
        let e = Airframe::from_toml("mass_kg = 1.0").unwrap_err();
        match &e {
            AirframeError::MissingKeys(k) => assert!(k.contains(&"arm_length_m") && !k.contains(&"mass_kg")),
            other => panic!("{other:?}"),
        }
        let e = Airframe::from_toml("base = \"quad-plus\"\nmass_kg = \"heavy\"").unwrap_err();
        assert!(e.to_string().contains("must be a number, found string"), "{e}");
        assert!(matches!(Airframe::from_toml("base = \"hexa\""), Err(AirframeError::UnknownAirframe(_))));
        assert!(matches!(Airframe::from_toml("mass_kg = = 1"), Err(AirframeError::Parse(_))));
    }

    #[test]
    fn non_physical_values_are_refused_and_leave_the_airframe_unchanged() {
        for (k, v) in [
            ("mass_kg", -1.0),
            ("inertia_xx_kg_m2", -0.01),
            ("arm_length_m", 0.0),
            ("mass_kg", f64::NAN),
            ("inertia_zz_kg_m2", 1.0),
            ("mass_kg", 10.0),
        ] {
            let mut af = Airframe::quad_plus();
            let e = af.set(k, v).unwrap_err();
            assert!(matches!(e, AirframeError::NonPhysical { .. }), "{k}={v}: {e}");
            assert_eq!(af, Airframe::quad_plus());
        }
        let e = Airframe::from_toml("base = \"quad-plus\"\narm_length_m = 0").unwrap_err();
        assert!(e.to_string().contains("arm_length_m = 0 is not physical"), "{e}");
    }
}
