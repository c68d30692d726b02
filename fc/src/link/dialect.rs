//! The dialect's names for the values the vehicle matches on and answers
//! with, taken from the `mavlink` crate so that no number is written twice.

#![allow(deprecated)] // Deprecated commands are still sent by QGroundControl, MAVProxy and MAVSDK.

use mavlink::MessageData;
use mavlink::dialects::common as m;

/// MAV_CMD values the vehicle acts on.
pub mod cmd {
    use mavlink::dialects::common::MavCmd;
    pub const COMPONENT_ARM_DISARM: u16 = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u16;
    pub const DO_MOTOR_TEST: u16 = MavCmd::MAV_CMD_DO_MOTOR_TEST as u16;
    pub const GET_MESSAGE_INTERVAL: u16 = MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL as u16;
    pub const SET_MESSAGE_INTERVAL: u16 = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL as u16;
    pub const REQUEST_MESSAGE: u16 = MavCmd::MAV_CMD_REQUEST_MESSAGE as u16;
    pub const REQUEST_PROTOCOL_VERSION: u16 = MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION as u16;
    pub const REQUEST_AUTOPILOT_CAPABILITIES: u16 = MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES as u16;
    /// param2 of ARM_DISARM that forces a disarm in flight (PX4's and ArduPilot's value).
    pub const FORCE_MAGIC: f32 = 21196.0;
}

pub const MAV_TYPE_GCS: u8 = m::MavType::MAV_TYPE_GCS as u8;
pub const PARAM_TYPE_REAL32: u8 = m::MavParamType::MAV_PARAM_TYPE_REAL32 as u8;
pub const PARAM_TYPE_UINT8: u8 = m::MavParamType::MAV_PARAM_TYPE_UINT8 as u8;
pub const PARAM_TYPE_INT32: u8 = m::MavParamType::MAV_PARAM_TYPE_INT32 as u8;
pub const IGNORE_ROLL_RATE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE.bits();
pub const IGNORE_PITCH_RATE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE.bits();
pub const IGNORE_YAW_RATE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE.bits();
pub const IGNORE_THRUST: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE.bits();
pub const IGNORE_ATTITUDE: u8 = m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE.bits();
pub const AUTOPILOT_VERSION: u32 = m::AUTOPILOT_VERSION_DATA::ID;
pub const PROTOCOL_VERSION: u32 = m::PROTOCOL_VERSION_DATA::ID;
pub const COMPONENT_METADATA: u32 = m::COMPONENT_METADATA_DATA::ID;
pub const COMPONENT_INFORMATION: u32 = m::COMPONENT_INFORMATION_DATA::ID;
pub const PARAM_VALUE: u32 = m::PARAM_VALUE_DATA::ID;
