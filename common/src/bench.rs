//! A small timing harness for the benchmarks (`cargo bench`): no statistics
//! crate to compile, just repeated batches and their spread.

use std::time::Instant;

/// Nanoseconds per call of `f`: (10th percentile, median, 90th percentile)
/// over 31 batches of `batch` calls, after one warm-up batch.
pub fn per_call_ns(batch: u32, mut f: impl FnMut()) -> (f64, f64, f64) {
    for _ in 0..batch {
        f();
    }
    let mut per_call: Vec<f64> = (0..31)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            t.elapsed().as_nanos() as f64 / batch as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    (per_call[3], per_call[15], per_call[27])
}

/// Time `f` and print its line.
pub fn report(name: &str, batch: u32, f: impl FnMut()) {
    let (lo, med, hi) = per_call_ns(batch, f);
    println!("{name:<44} median {med:>9.1} ns   (10%-90%: {lo:.1}-{hi:.1} ns)");
}
