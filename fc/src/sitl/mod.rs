//! The host side of the flight controller: design tools and the SITL vehicle.

pub mod design;
