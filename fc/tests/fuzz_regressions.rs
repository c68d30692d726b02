//! The fuzz targets' checks (`fc/fuzz`, run with `cargo +nightly fuzz`) on
//! stable: every input that ever crashed a target
//! (`fc/tests/fuzz_regressions/TARGET/`) and the committed, minimised corpus
//! (`fc/fuzz/corpus/TARGET/`) go through the same functions as under
//! libFuzzer.

mod fuzz_checks;

#[path = "fuzz_checks/replay.rs"]
mod fuzz_replay;

fn replay(target: &str, check: fn(&[u8])) {
    fuzz_replay::replay(std::path::Path::new(env!("CARGO_MANIFEST_DIR")), target, check);
}

#[test]
fn decoder() {
    replay("decoder", fuzz_checks::decoder::check);
}

#[test]
fn inbound() {
    replay("inbound", fuzz_checks::inbound::check);
}

#[test]
fn vehicle() {
    replay("vehicle", fuzz_checks::vehicle::check);
}

#[test]
fn param_image() {
    replay("param_image", fuzz_checks::param_image::check);
}

#[test]
fn flash_store() {
    replay("flash_store", fuzz_checks::flash_store::check);
}
