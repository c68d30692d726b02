//! Replaying fuzz inputs through a check on stable, shared by the fuzz
//! regression tests of fc and gcs.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

pub fn inputs(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
    files.sort();
    files
}

/// Every crash and corpus input of `target` under the crate at `root`
/// (`tests/fuzz_regressions/TARGET/`, `fuzz/corpus/TARGET/`); fails naming
/// each input that breaks a check.
pub fn replay(root: &Path, target: &str, check: fn(&[u8])) {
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
