//! Vetor's ground-station daemon.
//!
//! Data flows vehicle -> link ([`transport`]) -> [`router`] -> other
//! endpoints (QGroundControl, MAVProxy, pymavlink, MAVSDK), and from the
//! router to the ground station's own consumers: the vehicle store and
//! state ([`vehicle`]), the HTTP API ([`api`]), flight records
//! ([`records`]) and the telemetry log ([`tlog`]); [`web`] is the dashboard. With no link given, a
//! SITL vehicle ([`sitl`]) runs in process. With a key, [`signing`] signs the
//! station's frames and checks every frame received.

pub mod api;
pub mod auth;
pub mod config;
pub mod frame;
pub mod records;
#[cfg(feature = "rerun")]
pub mod rerun_sink;
pub mod router;
pub mod sequence;
pub mod signing;
pub mod sitl;
pub mod tlog;
pub mod transport;
pub mod vehicle;
pub mod web;
