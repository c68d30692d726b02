//! The HTTP API under `/api/v1` (JSON), described at `/api/v1/openapi.json`.
//!
//! Reads are open on localhost; every request that changes the vehicle or
//! deletes data needs `Authorization: Bearer TOKEN`, and cross-origin writes
//! are refused. Bodies are size-limited.

pub mod commands;
pub mod openapi;
pub mod params;
pub mod records;
pub mod telemetry;

use crate::records::Records;
use crate::router::EndpointStats;
use crate::vehicle::Hub;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::{self, Next};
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
    pub token: Arc<String>,
    pub endpoints: Arc<Vec<(String, Arc<EndpointStats>)>>,
    pub records: Records,
    pub link: Arc<String>,
    /// Whether MAVLink signing is on (`--signing-key`).
    pub signing: bool,
    /// The session telemetry log's state, write errors included.
    pub tlog: Arc<crate::tlog::TlogStatus>,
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

fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else { return true };
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
    origin.split_once("://").map(|(_, h)| h.trim_end_matches('/')) == Some(host)
}

async fn guard(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let writes = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    if writes {
        if !same_origin(req.headers()) {
            return ApiError::new(StatusCode::FORBIDDEN, "cross-origin requests may not change anything")
                .into_response();
        }
        let token = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        if token != Some(st.token.as_str()) {
            return ApiError::new(
                StatusCode::UNAUTHORIZED,
                "this request needs 'Authorization: Bearer TOKEN' (see the data directory's token file)",
            )
            .into_response();
        }
    }
    next.run(req).await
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
        .route("/stream", get(telemetry::stream))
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
        .route("/openapi.json", get(openapi::document))
        .fallback(not_found)
        .layer(middleware::from_fn_with_state(state.clone(), guard))
        .layer(DefaultBodyLimit::max(BODY_LIMIT));
    Router::new().nest("/api/v1", api).merge(crate::web::router()).with_state(state)
}
