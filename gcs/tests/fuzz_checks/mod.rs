//! The fuzz harnesses of gcs as plain functions, one module per target.
//!
//! Each `check(data)` interprets fuzz input and panics when an invariant
//! breaks. The libFuzzer targets in `gcs/fuzz/fuzz_targets` (nightly,
//! `cargo fuzz`) call them, and `gcs/tests/fuzz_regressions.rs` replays the
//! committed corpus and every crash found through the same functions on
//! stable.

// Each fuzz target uses one module of these.
#![allow(dead_code)]

pub mod frame;
pub mod params_file;
pub mod record_request;
pub mod routing;

#[path = "../../../fc/tests/fuzz_checks/bytes.rs"]
mod bytes;
pub use bytes::Bytes;
