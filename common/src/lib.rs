//! Physics, airframes and control design shared by the Vetor flight
//! controller (`fc`), the simulator (`sim`) and the ground station (`gcs`),
//! and the schemas they exchange (parameters, flight records, metrics,
//! signing). It depends on no other crate of the workspace and on nothing
//! that needs an operating system outside the `std` feature; its matrices
//! are nalgebra's fixed-size ones ([`matrix`]), `no_std` as the rest.
//!
//! Data flows through it as it does on the vehicle:
//! [`plant`] (rigid body, rotors, ESCs, IMU, disturbances) produces sensor
//! readings; the controllers designed with [`design`] produce control inputs;
//! [`mixer`] turns them into rotor thrusts and the ESC curve of
//! [`airframe`] into commands. [`frame`] fixes the frames (FRD body, NED
//! world) and holds the one conversion from the documents' z-up frame.
//! [`excitation`] makes the setpoint signals that identify the vehicle.
//!
//! `no_std` (with `libm`) by default on embedded targets; the `std` feature
//! adds file loading.

#![cfg_attr(not(feature = "std"), no_std)]

pub mod airframe;
pub mod battery;
#[cfg(feature = "std")]
pub mod bench;
#[cfg(feature = "std")]
pub mod csv;
pub mod design;
pub mod dot;
pub mod excitation;
#[cfg(feature = "std")]
pub mod files;
pub mod frame;
#[cfg(feature = "std")]
pub mod identify;
pub mod matrix;
pub mod metadata;
#[cfg(feature = "std")]
pub mod metrics;
pub mod mixer;
pub mod param;
pub mod plant;
pub mod real;
pub mod record;
pub mod rng;
pub mod signing;
#[cfg(feature = "std")]
pub mod thrust_stand;
