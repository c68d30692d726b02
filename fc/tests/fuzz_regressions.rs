//! The fuzz targets' checks (`fc/fuzz`, run with `cargo +nightly fuzz`) on
//! stable: every input that ever crashed a target
//! (`fc/tests/fuzz_regressions/TARGET/`) and the committed, minimised corpus
//! (`fc/fuzz/corpus/TARGET/`) go through the same functions as under
//! libFuzzer.

mod fuzz_checks;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn inputs(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
    files.sort();
    files
}

/// Every crash and corpus input of `target`; fails naming each input that
/// breaks a check.
fn replay(target: &str, check: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let crashes = inputs(&root.join("tests/fuzz_regressions").join(target));
    let corpus = inputs(&root.join("fuzz/corpus").join(target));
    let mut failed = Vec::new();
    for path in crashes.iter().chain(&corpus) {
        // A fuzzer running on the corpus replaces files as it minimises them.
        let data = match std::fs::read(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            r => r.unwrap(),
        };
        if catch_unwind(AssertUnwindSafe(|| check(&data))).is_err() {
            failed.push(path.strip_prefix(root).unwrap_or(path).display().to_string());
        }
    }
    assert!(failed.is_empty(), "{target}: {} input(s) fail (panics above): {failed:#?}", failed.len());
    eprintln!("{target}: {} crash inputs and {} corpus inputs replayed", crashes.len(), corpus.len());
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
