//! End-to-end tests of the Vetor flight stack: they run the real binaries
//! (`fc-sitl`, `gcs`, the firmware under QEMU) against real clients. Nothing
//! in the workspace depends on this crate.
