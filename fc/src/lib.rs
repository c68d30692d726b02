//! Vetor flight controller.
//!
//! The data flow of one sample, each stage in its own module:
//! IMU ([`hal`]) -> attitude estimate ([`estimate`]) -> commander (arming,
//! setpoint source, failsafes: [`commander`]) -> attitude controller
//! ([`control`]) -> mixer and ESC pulses ([`mixer`]). [`core::FlightCore`]
//! runs that chain once per sample; [`link`] is the sans-io MAVLink endpoint
//! and [`vehicle::Vehicle`] joins the two with the parameter set;
//! [`firmware::Firmware`] is the main loop every board runs around it, and
//! [`board`] holds the boards (the Due, QEMU) behind the [`hal`] traits.
//!
//! The crate is `no_std` and allocation-free (its unit tests alone use
//! `std`); the boards are features (`due`, `qemu`). It depends on `common`
//! and the MAVLink dialect only: never on the simulator (`sim`), the ground
//! station, or anything that needs an operating system.
#![cfg_attr(not(test), no_std)]

pub mod commander;
pub mod control;
pub mod core;
pub mod estimate;
pub mod firmware;
pub mod hal;
pub mod link;
pub mod mixer;
pub mod vehicle;

#[cfg(any(feature = "due", feature = "qemu"))]
pub mod board;
pub mod drivers;
