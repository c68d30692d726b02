//! The fuzz targets' checks (`gcs/fuzz`, run with `cargo +nightly fuzz`) on
//! stable: every input that ever crashed a target
//! (`gcs/tests/fuzz_regressions/TARGET/`) and the committed, minimised
//! corpus (`gcs/fuzz/corpus/TARGET/`) go through the same functions as
//! under libFuzzer.

mod fuzz_checks;

#[path = "../../fc/tests/fuzz_checks/replay.rs"]
mod fuzz_replay;

fn replay(target: &str, check: fn(&[u8])) {
    fuzz_replay::replay(std::path::Path::new(env!("CARGO_MANIFEST_DIR")), target, check);
}

#[test]
fn frame() {
    replay("frame", fuzz_checks::frame::check);
}

#[test]
fn params_file() {
    replay("params_file", fuzz_checks::params_file::check);
}

#[test]
fn record_request() {
    replay("record_request", fuzz_checks::record_request::check);
}

#[test]
fn routing() {
    replay("routing", fuzz_checks::routing::check);
}
