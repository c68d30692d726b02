//! Parameters: the vehicle's values joined to `common`'s table, changed by
//! PARAM_SET and confirmed only by the vehicle's matching PARAM_VALUE.
//! Values are checked against the table before anything is sent.

use super::{Hub, ParamEntry, VehicleState};
use common::param::{PARAMS, ParamError, ParamMeta, ParamType, Refusal, find};
use mavlink::dialects::common as m;
use std::time::Duration;

/// Why a change was not made.
#[derive(Clone, Debug, PartialEq)]
pub enum SetError {
    UnknownName(String),
    /// The JSON value is not a number (what it is).
    WrongType(String),
    Invalid(ParamError),
    NoVehicle,
    /// The vehicle answered with another value (its reason, if it gave one).
    Rejected {
        current: f32,
        /// The kind, from the vehicle's PARAM_ERROR.
        refusal: Option<Refusal>,
        /// The reason in words, from its STATUSTEXT.
        reason: Option<String>,
    },
    Timeout,
}

impl std::fmt::Display for SetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SetError::UnknownName(n) => write!(f, "unknown parameter '{n}'"),
            SetError::WrongType(t) => write!(f, "value must be a number, got {t}"),
            SetError::Invalid(e) => write!(f, "{e}"),
            SetError::NoVehicle => write!(f, "no vehicle connected"),
            SetError::Rejected { current, reason, .. } => match reason {
                Some(r) => write!(f, "the vehicle refused the value and kept {current}: {r}"),
                None => write!(f, "the vehicle refused the value and kept {current}"),
            },
            SetError::Timeout => write!(f, "the vehicle did not confirm the value"),
        }
    }
}

pub const ATTEMPTS: u32 = 3;
pub const ATTEMPT_TIMEOUT: Duration = Duration::from_millis(1000);

/// The table's entry for `name` (any case).
pub fn lookup(name: &str) -> Result<&'static ParamMeta, SetError> {
    find(name).map(|id| &PARAMS[id.0]).ok_or_else(|| SetError::UnknownName(name.into()))
}

/// Check a value against the table without sending anything.
pub fn validate(name: &str, v: f64) -> Result<(&'static ParamMeta, f32), SetError> {
    let meta = lookup(name)?;
    if v.is_finite() && v.abs() > f32::MAX as f64 {
        return Err(SetError::Invalid(ParamError::OutOfRange { min: meta.min, max: meta.max }));
    }
    meta.check(v as f32).map_err(SetError::Invalid)?;
    Ok((meta, v as f32))
}

fn mav_type(meta: &ParamMeta) -> m::MavParamType {
    match meta.ty {
        ParamType::Real32 => m::MavParamType::MAV_PARAM_TYPE_REAL32,
        ParamType::Int32 => m::MavParamType::MAV_PARAM_TYPE_INT32,
    }
}

/// Set a parameter and wait for the vehicle to confirm it.
pub async fn set(hub: &Hub, name: &str, value: f64) -> Result<ParamEntry, SetError> {
    let (meta, v) = validate(name, value)?;
    let (sys, comp) = hub.vehicle_id().await.ok_or(SetError::NoVehicle)?;
    let ty = mav_type(meta);
    let mut rx = hub.subscribe();
    // A refusal comes as PARAM_ERROR (its kind) and STATUSTEXT (its words)
    // just before the PARAM_VALUE of the value kept. Another value with
    // neither before it is not an answer to this PARAM_SET: it can be one
    // already on its way (another client's read, a late duplicate), so the
    // wait goes on for the echo.
    let mut refusal: Option<Refusal> = None;
    let mut refused = false;
    let mut reason: Option<String> = None;
    let mut unexplained: Option<f32> = None;
    let matches = |p: &m::PARAM_VALUE_DATA| p.param_type == ty && (p.param_value - v).abs() <= 1e-6 * v.abs().max(1.0);
    for _ in 0..ATTEMPTS {
        hub.send(m::MavMessage::PARAM_SET(m::PARAM_SET_DATA {
            param_value: v,
            target_system: sys,
            target_component: comp,
            param_id: meta.name.into(),
            param_type: ty,
        }))
        .await;
        let echo = Hub::wait_for(&mut rx, ATTEMPT_TIMEOUT, |f| match f.message() {
            Some(m::MavMessage::PARAM_VALUE(p))
                if f.from_vehicle_link() && f.system_id == sys && p.param_id.to_str() == Ok(meta.name) =>
            {
                if matches(p) || refused || reason.is_some() {
                    Some(p.clone())
                } else {
                    unexplained = Some(p.param_value);
                    None
                }
            }
            Some(m::MavMessage::PARAM_ERROR(e))
                if f.from_vehicle_link() && f.system_id == sys && e.param_id.to_str() == Ok(meta.name) =>
            {
                // A code this station does not know (another stack's) is a
                // refusal all the same, of no kind it can name.
                refused = true;
                refusal = Refusal::from_code(e.error as u8);
                None
            }
            Some(m::MavMessage::STATUSTEXT(t)) if f.from_vehicle_link() && f.system_id == sys => {
                let text = t.text.to_str().unwrap_or("");
                if text.contains(meta.name) {
                    let why = text.strip_prefix(meta.name).map(|r| r.trim_start_matches([':', ' '])).unwrap_or(text);
                    reason = Some(why.to_string());
                }
                None
            }
            _ => None,
        })
        .await;
        let Some(p) = echo else { continue };
        let entry = ParamEntry {
            value: p.param_value,
            param_type: p.param_type,
            index: p.param_index,
            updated: hub.clock.wall(),
        };
        if matches(&p) {
            return Ok(entry);
        }
        return Err(SetError::Rejected { current: p.param_value, refusal, reason });
    }
    // Only other values came back, every attempt: the vehicle keeps its own
    // without saying why.
    match unexplained {
        Some(current) => Err(SetError::Rejected { current, refusal: None, reason: None }),
        None => Err(SetError::Timeout),
    }
}

/// QGroundControl's `.params` text of the cached values.
pub fn export(st: &VehicleState) -> String {
    let (sys, comp) = st.heartbeat.as_ref().map(|h| (h.system_id, h.component_id)).unwrap_or((1, 1));
    let mut s = format!(
        "# Onboard parameters for Vehicle {sys}\n#\n# Stack: Vetor\n# Vehicle: Multi-Rotor\n#\n# Vehicle-Id Component-Id Name Value Type\n"
    );
    for (name, e) in &st.params {
        s += &params_line(sys, comp, name, e.value, e.param_type as u32);
    }
    s
}

pub use common::param::params_file_line as params_line;

/// Parse a `.params` file into (name, value) pairs, checking every line
/// against the table before anything is sent.
pub fn parse_params_file(text: &str) -> Result<Vec<(String, f32)>, Vec<String>> {
    let mut out = Vec::new();
    let mut errors = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line.split(['\t', ' ']).filter(|c| !c.is_empty()).collect();
        if cols.len() != 5 {
            errors.push(format!("line {}: expected 5 columns (vehicle, component, name, value, type)", n + 1));
            continue;
        }
        let (name, value) = (cols[2], cols[3]);
        match value.parse::<f64>() {
            Err(_) => errors.push(format!("line {}: {name}: '{value}' is not a number", n + 1)),
            Ok(v) => match validate(name, v) {
                Ok((meta, v)) => out.push((meta.name.to_string(), v)),
                Err(e) => errors.push(format!("line {}: {name}: {e}", n + 1)),
            },
        }
    }
    if errors.is_empty() { Ok(out) } else { Err(errors) }
}

/// Keep the cache complete: request the list, then any index still
/// missing; and ask once for what the vehicle is (AUTOPILOT_VERSION, again
/// every 3 s until it comes).
pub fn spawn_fetcher(hub: Hub) {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(1000));
        let mut last_list: Option<tokio::time::Instant> = None;
        let mut last_version: Option<tokio::time::Instant> = None;
        loop {
            tick.tick().await;
            let Some((sys, comp)) = hub.vehicle_id().await else { continue };
            let Some(known) = hub.store.ask(|st| st.version.is_some()).await else { return };
            if !known && last_version.is_none_or(|t| t.elapsed() > Duration::from_secs(3)) {
                hub.send(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
                    param1: <m::AUTOPILOT_VERSION_DATA as mavlink::MessageData>::ID as f32,
                    command: m::MavCmd::MAV_CMD_REQUEST_MESSAGE,
                    target_system: sys,
                    target_component: comp,
                    ..Default::default()
                }))
                .await;
                last_version = Some(hub.clock.now());
            }
            let wall = hub.clock.wall();
            let cache = hub.store.ask(move |st| {
                let have: std::collections::HashSet<u16> = st.params.values().map(|e| e.index).collect();
                let missing: Vec<u16> = match st.param_count {
                    Some(n) => (0..n).filter(|i| !have.contains(i)).take(10).collect(),
                    None => Vec::new(),
                };
                let newest = st.params.values().map(|e| e.updated).max();
                let quiet = newest.is_none_or(|t| wall.duration_since(t).unwrap_or_default() > Duration::from_secs(1));
                (st.param_count, missing, quiet)
            });
            let Some((count, missing, quiet)) = cache.await else { return };
            // The whole list once at first (a value seen before, say a
            // PARAM_SET's echo, gives the count but not the rest), and again
            // while no count has come.
            if count.is_none() || last_list.is_none() {
                if last_list.is_none_or(|t| t.elapsed() > Duration::from_secs(3)) {
                    hub.send(m::MavMessage::PARAM_REQUEST_LIST(m::PARAM_REQUEST_LIST_DATA {
                        target_system: sys,
                        target_component: comp,
                    }))
                    .await;
                    last_list = Some(hub.clock.now());
                }
            } else if quiet {
                for i in missing {
                    hub.send(m::MavMessage::PARAM_REQUEST_READ(m::PARAM_REQUEST_READ_DATA {
                        param_index: i as i16,
                        target_system: sys,
                        target_component: comp,
                        param_id: "".into(),
                    }))
                    .await;
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_checked_before_anything_is_sent() {
        assert!(validate("PP_OMEGA_N", 12.0).is_ok());
        assert_eq!(validate("NOPE", 1.0).unwrap_err(), SetError::UnknownName("NOPE".into()));
        assert_eq!(validate("PP_OMEGA_N", f64::NAN).unwrap_err(), SetError::Invalid(ParamError::NotFinite));
        assert!(matches!(validate("PP_OMEGA_N", 1e300), Err(SetError::Invalid(ParamError::OutOfRange { .. }))));
        assert_eq!(validate("CTRL_TYPE", 1.5).unwrap_err(), SetError::Invalid(ParamError::NotAnInteger));
        assert_eq!(validate("pp_zeta", 0.7).unwrap().0.name, "PP_ZETA");
    }

    #[test]
    fn params_files_are_checked_line_by_line() {
        let good = "# comment\n1\t1\tPP_OMEGA_N\t12.5\t9\n1\t1\tCTRL_TYPE\t2\t6\n";
        assert_eq!(parse_params_file(good).unwrap(), vec![("PP_OMEGA_N".into(), 12.5), ("CTRL_TYPE".into(), 2.0)]);
        let bad = "1\t1\tPP_OMEGA_N\t99\t9\n1\t1\tNOPE\t1\t9\n1 1 PP_ZETA x 9\nshort line\n";
        let errs = parse_params_file(bad).unwrap_err();
        assert_eq!(errs.len(), 4, "{errs:?}");
        assert!(
            errs[0].contains("out of range")
                && errs[1].contains("unknown parameter")
                && errs[2].contains("not a number")
        );
    }
}
