//! The parameter service: PARAM_REQUEST_LIST (streamed a few per sample,
//! within the link's budget), PARAM_REQUEST_READ and PARAM_SET. The values
//! live in the vehicle's `ParamSet`; a PARAM_SET is applied through the
//! vehicle (checked, designed, stored) and its outcome told here.

use super::dialect;
use super::outbound::{Outbound, severity};
use super::outbox::Outbox;
use common::param::{PARAMS, ParamError, ParamId, ParamType, find_bytes};

/// Messages left free in the outbox for other services while the list streams.
const RESERVE: usize = 8;

#[derive(Clone, Debug, Default)]
pub struct ParamService {
    /// The next index of a PARAM_REQUEST_LIST being streamed.
    cursor: Option<usize>,
}

/// A parameter name as text (up to 16 bytes, NUL-terminated when shorter).
pub fn name_str(name: &[u8; 16]) -> &str {
    let end = name.iter().position(|&b| b == 0).unwrap_or(16);
    core::str::from_utf8(&name[..end]).unwrap_or("?")
}

impl ParamService {
    /// PARAM_REQUEST_LIST: stream every parameter from the first.
    pub fn request_list(&mut self) {
        self.cursor = Some(0);
    }

    /// PARAM_REQUEST_READ by index (when >= 0) or by name.
    pub fn read(&self, index: i16, name: &[u8; 16], out: &mut Outbox) {
        let by_index = usize::try_from(index).ok().filter(|&i| i < PARAMS.len()).map(ParamId);
        match by_index.or_else(|| find_bytes(name)) {
            Some(id) => out.push(Outbound::ParamValue(id)),
            None => {
                out.status(severity::WARNING, format_args!("Unknown parameter '{}' (index {index})", name_str(name)))
            }
        }
    }

    /// PARAM_SET from `(sys, comp)`, applied by `apply`. A refusal is told
    /// twice: PARAM_ERROR with its kind (for programs) and STATUSTEXT with
    /// its reason (for people), then PARAM_VALUE with the value kept.
    #[allow(clippy::too_many_arguments)]
    pub fn set(
        &self,
        name: &[u8; 16],
        value: f32,
        param_type: u8,
        sys: u8,
        comp: u8,
        apply: impl FnOnce(ParamId, f32) -> Result<(), ParamError>,
        out: &mut Outbox,
    ) {
        let refuse = |index: i16, e: ParamError| Outbound::ParamError {
            target_system: sys,
            target_component: comp,
            index,
            name: *name,
            error: e.refusal().code(),
        };
        let Some(id) = find_bytes(name) else {
            out.push(refuse(-1, ParamError::UnknownName));
            out.status(severity::WARNING, format_args!("PARAM_SET: unknown parameter '{}'", name_str(name)));
            return;
        };
        let meta = &PARAMS[id.0];
        // REAL32 for every parameter (pymavlink's default); any integer type
        // for an INT32 one (clients differ).
        let integer = dialect::PARAM_TYPE_UINT8..=dialect::PARAM_TYPE_INT32;
        let type_ok =
            param_type == dialect::PARAM_TYPE_REAL32 || (meta.ty == ParamType::Int32 && integer.contains(&param_type));
        let outcome = if type_ok { apply(id, value) } else { Err(ParamError::WrongType) };
        if let Err(e) = outcome {
            out.push(refuse(id.0 as i16, e));
            out.status(severity::WARNING, format_args!("{}: {e}", meta.name));
        }
        // Accepted: the new value; refused: the unchanged one.
        out.push(Outbound::ParamValue(id));
    }

    /// Once per sample: the next few values of a list being streamed, at
    /// most `per_step`, leaving room in `out` for the other services.
    pub fn pump(&mut self, per_step: usize, out: &mut Outbox) {
        let Some(mut next) = self.cursor else { return };
        let budget = per_step.min(out.free().saturating_sub(RESERVE));
        for _ in 0..budget {
            if next >= PARAMS.len() {
                break;
            }
            out.push(Outbound::ParamValue(ParamId(next)));
            next += 1;
        }
        self.cursor = (next < PARAMS.len()).then_some(next);
    }
}
