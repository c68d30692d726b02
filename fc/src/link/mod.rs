#![allow(deprecated)] // PING and PROTOCOL_VERSION are deprecated in the dialect; clients still send them.

//! The MAVLink endpoint, sans-io: bytes in, typed messages out; typed
//! messages to frames. No sockets or clocks here.
//!
//! Bytes and frames:
//! - [`framer`]: frame decoding (resynchronising, counting errors) and encoding;
//! - [`lengths`]: each message's payload length and CRC extra;
//! - [`inbound`]: payloads to the messages the vehicle accepts;
//! - [`outbound`]: the messages the vehicle sends and their encoding;
//! - [`outbox`]: the queue between the services and the board's sends;
//! - [`dialect`]: the dialect's names for the values matched on;
//! - [`signing`]: MAVLink 2 signing on every link;
//! - [`dedupe`]: network duplicates of commands and parameter writes.
//!
//! The services, one per protocol:
//! - [`params`]: the parameter protocol;
//! - [`commands`]: COMMAND_LONG / COMMAND_INT;
//! - [`telemetry`]: the streams and their rates (MAV_CMD_SET_MESSAGE_INTERVAL);
//! - [`ftp`]: MAVLink FTP;
//! - [`ping`]: PING and TIMESYNC.

pub mod commands;
pub mod dedupe;
pub mod dialect;
pub mod framer;
pub mod ftp;
pub mod inbound;
pub mod lengths;
pub mod outbound;
pub mod outbox;
pub mod params;
pub mod ping;
pub mod signing;
pub mod telemetry;

pub use mavlink::MavlinkVersion;
