//! The HTTP API under `/api/v1` (JSON), described at `/api/v1/openapi.json`.
//!
//! Access rules come first ([`access`]): on loopback reads are open and
//! every request that changes the vehicle or deletes data needs
//! `Authorization: Bearer TOKEN`; beyond loopback reads need it too. Bodies
//! are size-limited, streams capped ([`stream`]).

pub mod access;
pub mod commands;
pub mod openapi;
pub mod params;
pub mod records;
pub mod shapes;
pub mod stream;
pub mod telemetry;

use crate::records::Records;
use crate::router::{ChannelStats, EndpointStats};
use crate::vehicle::Hub;
use axum::extract::DefaultBodyLimit;
use axum::http::StatusCode;
use axum::middleware;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post, put};
use axum::{Json, Router};
use serde_json::json;
use std::sync::Arc;

/// Largest request body accepted [bytes].
pub const BODY_LIMIT: usize = 256 * 1024;

/// What the handlers share.
#[derive(Clone, Debug)]
pub struct AppState {
    pub hub: Hub,
    pub access: Arc<access::Access>,
    pub endpoints: Arc<Vec<(String, Arc<EndpointStats>)>>,
    pub records: Records,
    pub link: Arc<String>,
    /// Whether MAVLink signing is on (`--signing-key`).
    pub signing: bool,
    /// The session telemetry log's state, write errors included.
    pub tlog: Arc<crate::tlog::TlogStatus>,
    /// The router's taps (store, telemetry log, rerun) and their drops.
    pub channels: Arc<Vec<(&'static str, Arc<ChannelStats>)>>,
    pub streams: Arc<stream::Streams>,
}

/// An error answer: status and a message saying what was wrong.
#[derive(Debug)]
pub struct ApiError(pub StatusCode, pub String);

impl ApiError {
    pub fn new(status: StatusCode, msg: impl Into<String>) -> Self {
        Self(status, msg.into())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(json!({ "error": self.1 }))).into_response()
    }
}

pub type ApiResult<T> = Result<T, ApiError>;

/// Parse a JSON body ourselves so that a bad body gets a clear message.
pub fn body<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> ApiResult<T> {
    serde_json::from_slice(bytes).map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, format!("bad JSON body: {e}")))
}

/// Refusals made before a handler runs (a path that is not UTF-8, a body
/// over the limit, a repeated query parameter) come as plain text from
/// axum's extractors: turned into the API's JSON error, words kept.
async fn json_errors(req: axum::extract::Request, next: middleware::Next) -> Response {
    let resp = next.run(req).await;
    let plain = resp
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/plain"));
    if !(resp.status().is_client_error() && plain) {
        return resp;
    }
    let status = resp.status();
    let text = axum::body::to_bytes(resp.into_body(), 4096).await.unwrap_or_default();
    ApiError::new(status, String::from_utf8_lossy(&text).trim().to_string()).into_response()
}

async fn not_found() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "no such API route; see /api/v1/openapi.json")
}

/// The API router.
pub fn router(state: AppState) -> Router {
    let api = Router::new()
        .route("/vehicle", get(telemetry::vehicle))
        .route("/messages", get(telemetry::messages))
        .route("/messages/{name}", get(telemetry::message))
        .route("/attitude", get(telemetry::attitude))
        .route("/link", get(telemetry::link))
        .route("/stream", get(stream::stream))
        .route("/params", get(params::list))
        .route("/params/{name}", put(params::set).get(params::get))
        .route("/params.params", get(params::export))
        .route("/params/import", post(params::import))
        .route("/setpoint", post(commands::setpoint))
        .route("/arm", post(commands::arm))
        .route("/disarm", post(commands::disarm))
        .route("/kill", post(commands::kill))
        .route("/records", post(records::start).get(records::list))
        .route("/records/{id}", get(records::get).delete(records::delete))
        .route("/records/{id}/cancel", post(records::cancel))
        .route("/records/{id}/identify", post(records::identify))
        .route("/openapi.json", get(openapi::document))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(middleware::from_fn(json_errors));
    Router::new()
        .nest("/api/v1", api)
        .merge(crate::web::router())
        .layer(middleware::from_fn_with_state(state.clone(), access::guard))
        .with_state(state)
}
