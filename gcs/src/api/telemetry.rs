//! Reads: vehicle state, latest messages, attitude and link statistics.

use super::{ApiError, ApiResult, AppState};
use crate::router::EndpointStats;
use crate::tlog::TlogStatus;
use crate::vehicle::store::MessageSummary;
use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use mavlink::MessageData;
use mavlink::dialects::common as m;
use serde_json::{Value, json};
use std::sync::atomic::Ordering;

pub async fn vehicle(State(st): State<AppState>) -> Json<Value> {
    let s = st.hub.store.vehicle().await;
    let hb = s.heartbeat.as_ref().map(|h| {
        json!({
            "system_id": h.system_id, "component_id": h.component_id,
            "type": format!("{:?}", h.data.mavtype), "autopilot": format!("{:?}", h.data.autopilot),
            "system_status": format!("{:?}", h.data.system_status),
            "custom_mode": h.data.custom_mode, "base_mode": h.data.base_mode.bits(),
            "heartbeat_age_s": h.at.elapsed().as_secs_f64(),
        })
    });
    let ctrl = s.param("CTRL_TYPE").map(|p| p.value as usize);
    let failsafe = s.heartbeat.as_ref().is_some_and(|h| h.data.system_status == m::MavState::MAV_STATE_CRITICAL);
    let texts: Vec<Value> = s
        .status_texts
        .iter()
        .rev()
        .take(10)
        .map(|(t, sev, text)| json!({"time": crate::clock::unix_s(*t), "severity": sev, "text": text}))
        .collect();
    let version = s.version.as_ref().map(|v| {
        let sw = v.flight_sw_version;
        json!({
            "firmware_version": format!("{}.{}.{}", sw >> 24, (sw >> 16) & 0xff, (sw >> 8) & 0xff),
            "capabilities": v.capabilities.iter_names()
                .map(|(n, _)| n.trim_start_matches("MAV_PROTOCOL_CAPABILITY_")).collect::<Vec<_>>(),
            "capability_bits": v.capabilities.bits(), "uid": v.uid, "vendor_id": v.vendor_id, "product_id": v.product_id,
        })
    });
    Json(json!({
        // Connected while heartbeats keep coming (MAVLink's link-loss rule of thumb: 3 s).
        "connected": s.heartbeat.as_ref().is_some_and(|h| h.at.elapsed().as_secs_f64() < 3.0),
        "heartbeat": hb,
        "armed": s.armed(),
        "failsafe": failsafe,
        "controller": ctrl.and_then(|i| common::param::controller::NAMES.get(i)),
        "params": { "received": s.params.len(), "count": s.param_count },
        "status_texts": texts,
        "autopilot_version": version,
        "link": st.link.as_str(),
        // Everything else that sent a heartbeat: listed, never the vehicle.
        "other_systems": s.others.iter().map(|(sys, o)| json!({
            "system_id": sys, "component_id": o.component_id, "type": format!("{:?}", o.mavtype),
            "autopilot": format!("{:?}", o.autopilot), "endpoint": o.endpoint,
            "heartbeat_age_s": o.at.elapsed().as_secs_f64(),
        })).collect::<Vec<_>>(),
    }))
}

fn summary(e: &MessageSummary) -> Value {
    json!({
        "name": e.latest.name(),
        "id": e.latest.message_id,
        "system_id": e.latest.system_id,
        "component_id": e.latest.component_id,
        "count": e.count,
        "rate_hz": (e.rate_hz * 100.0).round() / 100.0,
        "age_s": e.age.as_secs_f64(),
        "latest": super::shapes::message(&e.latest),
    })
}

pub async fn messages(State(st): State<AppState>) -> Json<Value> {
    Json(json!({ "messages": st.hub.store.all().await.iter().map(summary).collect::<Vec<_>>() }))
}

pub async fn message(State(st): State<AppState>, Path(name): Path<String>) -> ApiResult<Json<Value>> {
    let v: Vec<Value> = st.hub.store.by_name(&name).await.iter().map(summary).collect();
    if v.is_empty() {
        return Err(ApiError::new(StatusCode::NOT_FOUND, format!("no {name} message received")));
    }
    Ok(Json(json!({ "messages": v })))
}

pub async fn attitude(State(st): State<AppState>) -> ApiResult<Json<Value>> {
    let att = st.hub.store.latest(m::ATTITUDE_DATA::ID).await;
    let target = st.hub.store.latest(m::ATTITUDE_TARGET_DATA::ID).await;
    let Some(Some(m::MavMessage::ATTITUDE(a))) = att.as_ref().map(|f| f.message()) else {
        return Err(ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "no ATTITUDE received from the vehicle yet"));
    };
    let sp = target.as_ref().and_then(|f| match f.message() {
        Some(m::MavMessage::ATTITUDE_TARGET(t)) => {
            Some(super::shapes::attitude_target(&crate::vehicle::setpoint::AttitudeTarget::of(t)))
        }
        _ => None,
    });
    Ok(Json(json!({
        "time_boot_ms": a.time_boot_ms,
        "roll_deg": a.roll.to_degrees(), "pitch_deg": a.pitch.to_degrees(), "yaw_deg": a.yaw.to_degrees(),
        "roll_rate_deg_s": a.rollspeed.to_degrees(), "pitch_rate_deg_s": a.pitchspeed.to_degrees(), "yaw_rate_deg_s": a.yawspeed.to_degrees(),
        "setpoint": sp,
    })))
}

pub async fn link(State(st): State<AppState>) -> Json<Value> {
    let eps: Vec<Value> = st
        .endpoints
        .iter()
        .map(|(name, s)| {
            let mut v = endpoint(s);
            v["name"] = json!(name);
            v
        })
        .collect();
    let vehicle = &st.endpoints[0].1;
    let mut channels: serde_json::Map<String, Value> = st
        .channels
        .iter()
        .map(|(name, c)| {
            (name.to_string(), json!({ "capacity": c.capacity, "dropped": c.dropped.load(Ordering::Relaxed) }))
        })
        .collect();
    channels.insert("streams".into(), st.streams.json());
    Json(json!({
        "vehicle_link": st.link.as_str(),
        "rx_rate_hz": eps[0]["rx_rate_hz"],
        "rx_frames": vehicle.rx_frames.load(Ordering::Relaxed),
        "crc_errors": vehicle.crc_errors.load(Ordering::Relaxed),
        "sequence_gaps": vehicle.seq_gaps.load(Ordering::Relaxed),
        "signing": st.signing,
        "tlog": tlog(&st.tlog),
        "channels": channels,
        "endpoints": eps,
    }))
}

/// `file` (the part being written, null while none can be),
/// `write_errors`, `last_error`, and records written, waiting, and lost.
fn tlog(t: &TlogStatus) -> Value {
    let r = t.records();
    json!({
        "file": t.file(), "write_errors": t.write_errors(), "last_error": t.last_error(),
        "records_written": r.written, "records_pending": r.pending, "records_lost": r.lost,
    })
}

fn endpoint(s: &EndpointStats) -> Value {
    let g = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    let (rx_rate, tx_rate) = s.rates();
    json!({
        "rx_rate_hz": (rx_rate * 10.0).round() / 10.0, "tx_rate_hz": (tx_rate * 10.0).round() / 10.0,
        "connected": s.connected.load(Ordering::Relaxed),
        "rx_frames": g(&s.rx_frames), "rx_bytes": g(&s.rx_bytes),
        "tx_frames": g(&s.tx_frames), "tx_bytes": g(&s.tx_bytes), "tx_dropped": g(&s.tx_dropped),
        "crc_errors": g(&s.crc_errors), "unknown_messages": g(&s.unknown_messages),
        "sequence_gaps": g(&s.seq_gaps),
        "unsigned": g(&s.unsigned), "bad_signature": g(&s.bad_signature), "replayed": g(&s.replayed),
        "setup_signing_dropped": g(&s.setup_signing_dropped),
        "ignored_datagrams": g(&s.ignored_datagrams), "peers_evicted": g(&s.peers_evicted),
        "peers_refused": g(&s.peers_refused), "peers": g(&s.peers),
    })
}
