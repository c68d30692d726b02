//! Parameters: list (joined to the table's metadata), get, set (confirmed by
//! the vehicle), and QGroundControl `.params` export and import.

use super::{ApiError, ApiResult, AppState, body};
use crate::vehicle::VehicleState;
use crate::vehicle::params::{self as vp, SetError};
use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use common::param::PARAMS;
use serde_json::{Value, json};

/// Every parameter of the table, joined to the vehicle's values.
fn table(st: &VehicleState) -> Value {
    let rows: Vec<Value> = PARAMS
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let live = st.param(p.name);
            json!({
                "name": p.name, "index": i, "type": p.ty.name(),
                "value": live.map(|e| e.value), "default": p.default, "min": p.min, "max": p.max,
                "unit": p.unit, "group": p.group, "doc": p.doc,
                "synced": live.is_some(),
            })
        })
        .collect();
    json!({ "count": PARAMS.len(), "received": st.params.len(), "vehicle_count": st.param_count, "params": rows })
}

pub async fn list(State(st): State<AppState>) -> Json<Value> {
    Json(table(&st.hub.store.vehicle().await))
}

pub async fn get(State(st): State<AppState>, Path(name): Path<String>) -> ApiResult<Json<Value>> {
    let all = table(&st.hub.store.vehicle().await);
    all["params"]
        .as_array()
        .and_then(|v| v.iter().find(|p| p["name"].as_str().is_some_and(|n| n.eq_ignore_ascii_case(&name))).cloned())
        .map(Json)
        .ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, format!("unknown parameter '{name}'")))
}

fn json_type(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// A JSON value as parameter `name`'s number (the name is looked up first:
/// an unknown one is told as such whatever the value).
fn number(name: &str, value: &Value) -> Result<f64, SetError> {
    vp::lookup(name)?;
    match value {
        Value::Number(n) => n.as_f64().ok_or_else(|| SetError::WrongType("a number out of range".into())),
        // JSON has no NaN or infinity; accept them spelled out so that they are refused by name.
        Value::String(s)
            if ["nan", "inf", "-inf", "infinity", "-infinity"].contains(&s.to_ascii_lowercase().as_str()) =>
        {
            Ok(s.parse::<f64>().unwrap_or(f64::NAN))
        }
        other => Err(SetError::WrongType(json_type(other).into())),
    }
}

fn status_of(e: &SetError) -> StatusCode {
    match e {
        SetError::UnknownName(_) => StatusCode::NOT_FOUND,
        SetError::WrongType(_) | SetError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
        SetError::NoVehicle => StatusCode::SERVICE_UNAVAILABLE,
        SetError::Rejected { .. } => StatusCode::CONFLICT,
        SetError::Timeout => StatusCode::GATEWAY_TIMEOUT,
    }
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SetBody {
    value: Value,
}

pub async fn set(State(st): State<AppState>, Path(name): Path<String>, raw: Bytes) -> Response {
    let b: SetBody = match body(&raw) {
        Ok(b) => b,
        Err(e) => return e.into_response(),
    };
    let name = name.to_ascii_uppercase();
    let outcome = match number(&name, &b.value) {
        Ok(v) => vp::set(&st.hub, &name, v).await,
        Err(e) => Err(e),
    };
    match outcome {
        Ok(e) => Json(json!({ "name": name, "value": e.value, "confirmed": true })).into_response(),
        // The vehicle's refusal: its words, its kind and the value it kept.
        Err(e @ SetError::Rejected { current, refusal, .. }) => (
            StatusCode::CONFLICT,
            Json(json!({ "error": format!("{name}: {e}"), "refusal": refusal.map(|r| r.name()), "kept": current })),
        )
            .into_response(),
        Err(e) => ApiError::new(status_of(&e), format!("{name}: {e}")).into_response(),
    }
}

pub async fn export(State(st): State<AppState>) -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/plain; charset=utf-8"),
            (header::CONTENT_DISPOSITION, "attachment; filename=\"vetor.params\""),
        ],
        vp::export(&st.hub.store.vehicle().await),
    )
}

/// Import a `.params` file: every line is checked first; nothing is sent
/// unless all are valid. Then each is set and confirmed in turn.
pub async fn import(State(st): State<AppState>, raw: Bytes) -> ApiResult<Json<Value>> {
    let text = std::str::from_utf8(&raw)
        .map_err(|_| ApiError::new(StatusCode::BAD_REQUEST, "a .params file is UTF-8 text"))?;
    let pairs = vp::parse_params_file(text).map_err(|errs| {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("nothing imported: {}", errs.join("; ")))
    })?;
    let mut applied = Vec::new();
    let mut failed = Vec::new();
    for (name, value) in pairs {
        match vp::set(&st.hub, &name, value as f64).await {
            Ok(e) => applied.push(json!({"name": name, "value": e.value})),
            Err(e) => failed.push(json!({"name": name, "error": e.to_string()})),
        }
    }
    let status = if failed.is_empty() { "ok" } else { "partial" };
    Ok(Json(json!({ "status": status, "applied": applied, "failed": failed })))
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::param::ParamError;

    #[test]
    fn json_values_are_numbers_or_refused_by_kind() {
        assert_eq!(number("PP_OMEGA_N", &json!(12.0)), Ok(12.0));
        assert_eq!(number("NOPE", &json!("x")).unwrap_err(), SetError::UnknownName("NOPE".into()));
        assert_eq!(number("PP_OMEGA_N", &json!("12")).unwrap_err(), SetError::WrongType("a string".into()));
        assert_eq!(number("PP_OMEGA_N", &json!(true)).unwrap_err(), SetError::WrongType("a boolean".into()));
        let nan = number("PP_OMEGA_N", &json!("NaN")).unwrap();
        assert_eq!(vp::validate("PP_OMEGA_N", nan).unwrap_err(), SetError::Invalid(ParamError::NotFinite));
    }
}
