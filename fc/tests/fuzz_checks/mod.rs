//! The fuzz harnesses of fc as plain functions, one module per target.
//!
//! Each `check(data)` interprets fuzz input and panics when an invariant
//! breaks. The libFuzzer targets in `fc/fuzz/fuzz_targets` (nightly,
//! `cargo fuzz`) call them, and `fc/tests/fuzz_regressions.rs` replays the
//! committed corpus and every crash found through the same functions on
//! stable.

// Each fuzz target uses one module of these. PING and the older
// MAV_CMD_REQUEST_* are deprecated in the dialect; clients still send them.
#![allow(dead_code, deprecated)]

pub mod decoder;
pub mod flash_store;
pub mod inbound;
pub mod param_image;
pub mod vehicle;

/// Whether the check `name` is switched off by `VETOR_FUZZ_KNOWN`
/// (comma-separated names), to fuzz on past a bug already found and
/// reported. The regression tests never set it.
pub fn known(name: &str) -> bool {
    static KNOWN: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    KNOWN
        .get_or_init(|| std::env::var("VETOR_FUZZ_KNOWN").unwrap_or_default().split(',').map(str::to_owned).collect())
        .iter()
        .any(|k| k == name)
}

/// Whether `VETOR_FUZZ_TRACE` is set: the stateful harness then prints its
/// state after each operation (to read a crash input).
pub fn tracing() -> bool {
    static TRACE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *TRACE.get_or_init(|| std::env::var_os("VETOR_FUZZ_TRACE").is_some())
}

// The input cursor, shared with gcs's fuzz checks.
#[path = "bytes.rs"]
mod bytes;
pub use bytes::Bytes;

/// Float bit patterns worth trying anywhere: signed zeros, ones, extremes,
/// NaNs and infinities.
pub const SPECIAL_F32: [f32; 12] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    f32::MIN_POSITIVE,
    f32::MAX,
    f32::MIN,
    f32::EPSILON,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
];
