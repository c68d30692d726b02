//! Vetor flight controller.
//!
//! The data flow of one sample, each stage in its own module:
//! IMU ([`hal`]) -> attitude estimate ([`estimate`]) -> commander (arming,
//! setpoint source, failsafes: [`commander`]) -> control chain ([`chain`]:
//! the airframe's controller from [`control`], then its [`mixer`] and ESC
//! pulses). [`core::FlightCore`] runs that flow once per sample, with the
//! laws [`params`] designs from the parameter set; [`link`] is the sans-io
//! MAVLink endpoint and [`vehicle::Vehicle`] joins the two with the
//! parameter set; [`firmware`] is the main loop every board runs around it
//! (the SITL board too), and [`board`] holds the boards (the Due, QEMU)
//! behind the [`hal`] traits. [`ring`] is the one fixed-size FIFO.
//!
//! The crate is `no_std` and allocation-free (its unit tests alone use
//! `std`); the boards are features (`due`, `qemu`). It depends on `common`
//! and the MAVLink dialect only: never on the simulator (`sim`), the ground
//! station, or anything that needs an operating system.
#![cfg_attr(not(test), no_std)]

pub mod chain;
pub mod commander;
pub mod control;
pub mod core;
pub mod estimate;
pub mod firmware;
pub mod hal;
pub mod link;
pub mod mixer;
pub mod params;
#[cfg(any(test, feature = "std"))]
pub mod retune;
pub mod ring;
pub mod vehicle;

#[cfg(any(feature = "due", feature = "qemu"))]
pub mod board;
pub mod drivers;
