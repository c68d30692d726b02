//! Vetor flight controller.
//!
//! The core is `no_std`; with the `std` feature the crate also has the host
//! side (`sitl`): the design command and the software-in-the-loop vehicle.
#![cfg_attr(not(feature = "std"), no_std)]

#[cfg(feature = "std")]
pub mod sitl;
