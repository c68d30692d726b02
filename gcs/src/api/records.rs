//! Flight records: start, cancel, list, get (metadata or a file: .csv,
//! .json, .tlog, .rrd), delete, and the vehicle's model identified from
//! them with the retune it implies.

use super::{ApiError, ApiResult, AppState, body};
use crate::records::RecordRequest;
use axum::Json;
use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use common::param::ParamSet;
use serde_json::{Value, json};

pub async fn start(State(st): State<AppState>, raw: Bytes) -> ApiResult<(StatusCode, Json<Value>)> {
    let req: RecordRequest = if raw.is_empty() { body(b"{}")? } else { body(&raw)? };
    match st.records.start(st.hub.clone(), req).await {
        Ok(info) => Ok((StatusCode::ACCEPTED, Json(json!(info)))),
        Err(e) => Err(refused(e)),
    }
}

fn refused((code, msg): (u16, String)) -> ApiError {
    ApiError::new(StatusCode::from_u16(code).unwrap_or(StatusCode::BAD_REQUEST), msg)
}

/// `POST /records/{id}/cancel`: the record in progress, by its id (a stale
/// page cannot cancel the next one).
pub async fn cancel(State(st): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    st.records.cancel(&id).await.map_err(refused)?;
    Ok(Json(json!({ "cancelled": id })))
}

pub async fn list(State(st): State<AppState>) -> Json<Value> {
    Json(json!({ "active": st.records.active(), "records": st.records.list() }))
}

/// `GET /records/{id}` is the metadata; `{id}.csv`, `{id}.json`, `{id}.rrd` the files.
pub async fn get(State(st): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let (stem, ext) = match id.rsplit_once('.') {
        Some((s, e)) if ["csv", "json", "tlog", "rrd"].contains(&e) => (s.to_string(), Some(e)),
        _ => (id.clone(), None),
    };
    let not_found = || {
        let why = match st.records.ending(&stem) {
            Some(why) => format!("record '{stem}' was not stored: {why}"),
            None => format!("no record '{stem}'"),
        };
        ApiError::new(StatusCode::NOT_FOUND, why)
    };
    let path = st.records.path(&stem, ext.unwrap_or("json")).ok_or_else(not_found)?;
    let data = tokio::fs::read(&path).await.map_err(|_| not_found())?;
    let ctype = match ext {
        Some("csv") => "text/csv; charset=utf-8",
        Some("rrd") | Some("tlog") => "application/octet-stream",
        _ => "application/json",
    };
    let mut resp = (StatusCode::OK, [(header::CONTENT_TYPE, ctype)], Body::from(data)).into_response();
    if let Some(e) = ext {
        let disp = format!("attachment; filename=\"{stem}.{e}\"");
        resp.headers_mut().insert(header::CONTENT_DISPOSITION, disp.parse().expect("ascii header"));
    }
    Ok(resp)
}

/// `POST /records/{id}/identify`: the vehicle's model from this record and
/// the others the body names (`{"with": ["rec-...", ...]}`): per axis the
/// inertia, the motors' time constant and the delay with their intervals,
/// and the model parameters as a `.params` text for `POST /params/import`.
pub async fn identify(State(st): State<AppState>, Path(id): Path<String>, raw: Bytes) -> ApiResult<Json<Value>> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Body {
        #[serde(default)]
        with: Vec<String>,
    }
    let req: Body = if raw.is_empty() { body(b"{}")? } else { body(&raw)? };
    if req.with.len() > 8 {
        return Err(ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "at most 8 more records"));
    }
    // A station linked to a vehicle it was not told of flies the firmware's airframe.
    let name = match st.records.airframe() {
        "unknown" => "quad-plus",
        known => known,
    };
    let af = common::airframe::Airframe::load(name)
        .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("identification is the \"+\" quad's ({e})")))?;
    let mut records = Vec::new();
    for rec in std::iter::once(&id).chain(&req.with) {
        let path = st
            .records
            .path(rec, "csv")
            .ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, format!("no record '{rec}'")))?;
        let text = tokio::fs::read_to_string(&path)
            .await
            .map_err(|e| ApiError::new(StatusCode::NOT_FOUND, format!("record '{rec}': {e}")))?;
        let rows = common::record::from_csv(&text)
            .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("record '{rec}': {e}")))?;
        records.push(rows);
    }
    // The parameters in force: the vehicle's as the station holds them,
    // over the airframe's defaults.
    let mut now = ParamSet::for_airframe(&af)
        .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("the airframe's model: {e}")))?;
    let cached = st.hub.store.vehicle().await.params.iter().map(|(n, e)| (n.clone(), e.value)).collect::<Vec<_>>();
    let from_vehicle = !cached.is_empty();
    for (name, value) in cached {
        if let Some(id) = common::param::find(&name) {
            let _ = now.set(id, value);
        }
    }
    let dt = af.sample_time_s;
    let (found, retune) = tokio::task::spawn_blocking(move || {
        let found = common::identify::identified(&af, &records)?;
        let mut new = now.clone();
        for (name, value) in &found.parameters {
            let id = common::param::find(name).ok_or_else(|| format!("no parameter {name}"))?;
            new.set(id, *value as f32).map_err(|e| format!("{name} = {value}: {e}"))?;
        }
        let retune = fc::retune::retune(&now, &new, dt)?;
        Ok::<_, String>((found, retune))
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("identification: {e}")))?
    .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, e))?;
    let mut v = json!(found);
    v["records"] = json!(std::iter::once(&id).chain(&req.with).collect::<Vec<_>>());
    v["airframe"] = json!(name);
    v["retune"] = json!({
        "parameters_from": if from_vehicle { "vehicle" } else { "defaults" },
        "step_deg": fc::retune::PREDICTED_STEP_RAD.to_degrees(),
        "sample_time_s": dt,
        "axes": retune.iter().map(|a| json!({
            "axis": a.axis.name(), "k_now": a.k_now, "k_new": a.k_new,
            "predicted_now": prediction(&a.predicted_now), "predicted_new": prediction(&a.predicted_new),
        })).collect::<Vec<_>>(),
    });
    Ok(Json(v))
}

/// A predicted step as the dashboard plots it (degrees at its interface).
fn prediction(p: &fc::retune::Prediction) -> Value {
    json!({
        "rise_time_s": p.metrics.rise_time_s, "overshoot_pct": p.metrics.overshoot_pct,
        "settling_time_s": p.metrics.settling_time_s,
        "angle_deg": p.angle_rad.iter().map(|a| a.to_degrees()).collect::<Vec<_>>(),
    })
}

pub async fn delete(State(st): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    if st.records.delete(&id) {
        Ok(Json(json!({ "deleted": id })))
    } else {
        Err(ApiError::new(StatusCode::NOT_FOUND, format!("no record '{id}'")))
    }
}
