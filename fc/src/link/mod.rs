#![allow(deprecated)] // PING and PROTOCOL_VERSION are deprecated in the dialect; clients still send them.

//! The MAVLink endpoint, sans-io: bytes in, typed messages out; typed
//! messages to frames. No sockets or clocks here.
//!
//! - [`framer`]: frame decoding (resynchronising, counting errors) and encoding;
//! - [`inbound`]: payloads to the messages the vehicle accepts;
//! - [`outbound`]: the messages the vehicle sends and their encoding;
//! - [`telemetry`]: the stream rates (MAV_CMD_SET_MESSAGE_INTERVAL).

pub mod dedupe;
pub mod framer;
pub mod inbound;
pub mod lengths;
pub mod outbound;
pub mod telemetry;

pub use mavlink::MavlinkVersion;
