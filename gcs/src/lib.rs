//! Vetor's ground-station daemon.
//!
//! Data flows vehicle -> link ([`transport`]) -> [`router`] -> other
//! endpoints (QGroundControl, MAVProxy, pymavlink, MAVSDK), and from the
//! router to the ground station's own consumers: the vehicle store and
//! state ([`vehicle`]), the HTTP API ([`api`]), flight records
//! ([`records`]) and the telemetry log ([`tlog`]); [`web`] is the dashboard.
//! [`station`] assembles these parts (for `main`, and for the in-process
//! tests), and every part reads time from the injected [`clock`]. With no
//! link given, it starts the simulator's `fc-sitl` as its vehicle ([`sitl`],
//! a child process). With a key, [`signing`] signs the station's frames and
//! checks every frame received.
//!
//! It depends on `common` and on `fc` for the frame decoder only: never on
//! the simulator, so no plotting, solver or simulation code is linked in.

pub mod api;
pub mod auth;
pub mod clock;
pub mod config;
pub mod frame;
pub mod records;
#[cfg(feature = "rerun")]
pub mod rerun_sink;
pub mod router;
pub mod sequence;
pub mod signing;
pub mod sitl;
pub mod station;
pub mod tlog;
pub mod transport;
pub mod vehicle;
pub mod web;
