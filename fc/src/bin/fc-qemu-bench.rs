//! The frame decoder's cost on QEMU's mps2-an385 (a Cortex-M3, as the Due):
//! `qemu-system-arm -M mps2-an385 -nographic -icount shift=0 -kernel
//! fc-qemu-bench` prints instructions per byte for each stream; run by
//! `tests/bench/decoder_icount.py`.
#![no_std]
#![no_main]

use panic_halt as _;

#[cortex_m_rt::entry]
fn main() -> ! {
    fc::board::qemu::decoder_bench()
}
