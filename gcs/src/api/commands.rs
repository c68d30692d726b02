//! Vehicle commands: arm, disarm, kill, and attitude setpoints.

use super::{ApiError, ApiResult, AppState, body};
use crate::vehicle::commands::{CommandError, command};
use crate::vehicle::setpoint::{AttitudeSetpoint, AttitudeTarget};
use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::StatusCode;
use mavlink::dialects::common as m;
use serde_json::{Value, json};
use std::time::Duration;

async fn arm_disarm(st: &AppState, arm: bool, force: bool) -> ApiResult<Json<Value>> {
    if !arm {
        // No setpoint is streamed into a disarm or a kill.
        st.hub.held.release();
    }
    let p =
        [if arm { 1.0 } else { 0.0 }, if force { fc::vehicle::cmd::FORCE_MAGIC } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0];
    match command(&st.hub, m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p).await {
        Ok((r, reason)) => {
            if r == m::MavResult::MAV_RESULT_ACCEPTED {
                Ok(Json(json!({ "result": format!("{r:?}"), "accepted": true })))
            } else {
                let why = reason.map(|t| format!(": {t}")).unwrap_or_default();
                Err(ApiError::new(StatusCode::CONFLICT, format!("the vehicle answered {r:?}{why}")))
            }
        }
        Err(CommandError::NoVehicle) => Err(ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "no vehicle connected")),
        Err(CommandError::Timeout) => {
            Err(ApiError::new(StatusCode::GATEWAY_TIMEOUT, "the vehicle did not acknowledge the command"))
        }
    }
}

pub async fn arm(State(st): State<AppState>) -> ApiResult<Json<Value>> {
    arm_disarm(&st, true, false).await
}

pub async fn disarm(State(st): State<AppState>) -> ApiResult<Json<Value>> {
    arm_disarm(&st, false, false).await
}

/// Emergency stop: disarm even in flight (MAVLink's 21196).
pub async fn kill(State(st): State<AppState>) -> ApiResult<Json<Value>> {
    arm_disarm(&st, false, true).await
}

/// An attitude setpoint as the API takes it: degrees at the interface.
#[derive(Debug, Clone, Copy, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetpointRequest {
    #[serde(default)]
    pub roll_deg: f64,
    #[serde(default)]
    pub pitch_deg: f64,
    #[serde(default)]
    pub yaw_deg: f64,
    /// Normalised collective thrust 0..1.
    pub thrust: f64,
}

impl SetpointRequest {
    /// The setpoint in SI, or what is wrong with the request.
    pub fn validate(&self) -> Result<AttitudeSetpoint, String> {
        for (n, v) in [("roll_deg", self.roll_deg), ("pitch_deg", self.pitch_deg)] {
            if !v.is_finite() || v.abs() > 80.0 {
                return Err(format!("{n} must be finite and within +-80"));
            }
        }
        if !self.yaw_deg.is_finite() || self.yaw_deg.abs() > 360.0 {
            return Err("yaw_deg must be finite and within +-360".into());
        }
        if !(0.0..=1.0).contains(&self.thrust) {
            return Err("thrust must be within 0..1".into());
        }
        let euler_rad = [self.roll_deg, self.pitch_deg, self.yaw_deg].map(f64::to_radians);
        Ok(AttitudeSetpoint { euler_rad, thrust: self.thrust })
    }
}

/// Send a setpoint; answered with the vehicle's ATTITUDE_TARGET that shows it taken.
pub async fn setpoint(State(st): State<AppState>, raw: Bytes) -> ApiResult<Json<Value>> {
    let req: SetpointRequest = body(&raw)?;
    let sp = req.validate().map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e))?;
    let (sys, comp) = st
        .hub
        .vehicle_id()
        .await
        .ok_or_else(|| ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "no vehicle connected"))?;
    let mut rx = st.hub.subscribe();
    // Setpoints are a stream in MAVLink: held and streamed from now on
    // (vehicle::setpoint), and sent at once until the vehicle shows it.
    st.hub.held.set(sp.message(sys, comp));
    let mut taken = None;
    for _ in 0..4 {
        st.hub.send(sp.message(sys, comp)).await;
        taken = crate::vehicle::Hub::wait_for(&mut rx, Duration::from_millis(500), |f| match f.message() {
            Some(m::MavMessage::ATTITUDE_TARGET(t))
                if f.from_vehicle_link() && f.system_id == sys && (t.thrust as f64 - sp.thrust).abs() < 1e-3 =>
            {
                Some(t.clone())
            }
            _ => None,
        })
        .await;
        if taken.is_some() {
            break;
        }
    }
    match taken {
        Some(t) => Ok(Json(
            json!({ "accepted": true, "attitude_target": super::shapes::attitude_target(&AttitudeTarget::of(&t)) }),
        )),
        None => {
            Err(ApiError::new(StatusCode::GATEWAY_TIMEOUT, "the vehicle's ATTITUDE_TARGET did not show the setpoint"))
        }
    }
}
