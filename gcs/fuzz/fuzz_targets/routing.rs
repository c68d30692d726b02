#![no_main]

// The harness is shared with the stable regression test (gcs/tests/fuzz_regressions.rs).
#[path = "../../tests/fuzz_checks/mod.rs"]
mod fuzz_checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_checks::routing::check(data));
