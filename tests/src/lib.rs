//! End-to-end tests of the Vetor flight stack: they run the real binaries.
