//! The HTTP API's own rules, without sockets (`tower::ServiceExt::oneshot`):
//! authentication, origin checks, body limits and validation come before
//! anything reaches the vehicle.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use gcs::api::{AppState, router};
use gcs::records::Records;
use gcs::vehicle::{Hub, store::Store};
use std::sync::Arc;
use tokio::sync::{broadcast, mpsc};
use tower::ServiceExt;

const TOKEN: &str = "test-token-123";

/// An app with no vehicle behind it; the router channel is kept so nothing is sent anywhere.
fn app() -> (axum::Router, mpsc::Receiver<gcs::router::Inbound>) {
    let (to_router, rx) = mpsc::channel(16);
    let (events, _) = broadcast::channel(16);
    let (_store_tx, store_rx) = mpsc::channel(16);
    let hub = Hub::new(
        gcs::router::Inlet::queue_only(to_router),
        events,
        Store::spawn(store_rx, gcs::clock::Clock::system()),
        254,
    );
    let dir = std::env::temp_dir().join(format!("vetor-api-{}-{:?}", std::process::id(), std::thread::current().id()));
    let records = Records::new(dir, "test".into(), "quad-plus".into()).unwrap();
    let state = AppState {
        hub,
        access: Arc::new(gcs::api::access::Access::local(TOKEN)),
        endpoints: Arc::new(vec![("udp:test".into(), Default::default())]),
        records,
        link: Arc::new("udp:test".into()),
        signing: false,
        tlog: Default::default(),
        channels: Default::default(),
        streams: Default::default(),
    };
    (router(state), rx)
}

async fn call(app: axum::Router, req: Request<Body>) -> (StatusCode, serde_json::Value) {
    let resp = app.oneshot(req).await.unwrap();
    let status = resp.status();
    let bytes = axum::body::to_bytes(resp.into_body(), 1 << 20).await.unwrap();
    (status, serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null))
}

fn put(path: &str) -> axum::http::request::Builder {
    Request::builder().method("PUT").uri(path).header("content-type", "application/json")
}

#[tokio::test]
async fn writes_need_the_token() {
    let (app, mut rx) = app();
    let (s, v) = call(app, put("/api/v1/params/PP_OMEGA_N").body(Body::from(r#"{"value": 12}"#)).unwrap()).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    assert!(v["error"].as_str().unwrap().contains("Bearer"));
    assert!(rx.try_recv().is_err(), "nothing sent");
}

#[tokio::test]
async fn cross_origin_writes_are_refused_even_with_the_token() {
    let (app, _rx) = app();
    let req = put("/api/v1/params/PP_OMEGA_N")
        .header("authorization", format!("Bearer {TOKEN}"))
        .header("host", "127.0.0.1:8080")
        .header("origin", "http://attacker.example")
        .body(Body::from(r#"{"value": 12}"#))
        .unwrap();
    assert_eq!(call(app, req).await.0, StatusCode::FORBIDDEN);
    let (app, _rx) = self::app();
    let same = put("/api/v1/params/PP_OMEGA_N")
        .header("authorization", format!("Bearer {TOKEN}"))
        .header("host", "127.0.0.1:8080")
        .header("origin", "http://127.0.0.1:8080")
        .body(Body::from(r#"{"value": 12}"#))
        .unwrap();
    // Same origin passes the guard; with no vehicle the answer is 503.
    assert_eq!(call(app, same).await.0, StatusCode::SERVICE_UNAVAILABLE);
}

#[tokio::test]
async fn bad_values_are_refused_before_anything_is_sent() {
    for (body, status, needle) in [
        (r#"{"value": 100}"#, StatusCode::UNPROCESSABLE_ENTITY, "out of range"),
        (r#"{"value": "NaN"}"#, StatusCode::UNPROCESSABLE_ENTITY, "not finite"),
        (r#"{"value": "12"}"#, StatusCode::UNPROCESSABLE_ENTITY, "must be a number"),
        (r#"{"value": 12"#, StatusCode::BAD_REQUEST, "bad JSON body"),
        (r#"{"val": 12}"#, StatusCode::BAD_REQUEST, "unknown field"),
    ] {
        let (app, mut rx) = app();
        let req = put("/api/v1/params/PP_OMEGA_N")
            .header("authorization", format!("Bearer {TOKEN}"))
            .body(Body::from(body))
            .unwrap();
        let (s, v) = call(app, req).await;
        assert_eq!(s, status, "{body}: {v}");
        assert!(v["error"].as_str().unwrap().contains(needle), "{body}: {v}");
        assert!(rx.try_recv().is_err(), "{body}: nothing sent");
    }
    let (app, _rx) = app();
    let req = put("/api/v1/params/NO_SUCH")
        .header("authorization", format!("Bearer {TOKEN}"))
        .body(Body::from(r#"{"value": 1}"#))
        .unwrap();
    assert_eq!(call(app, req).await.0, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn oversized_bodies_are_refused() {
    let (app, _rx) = app();
    let big = format!(r#"{{"value": 1, "pad": "{}"}}"#, "x".repeat(300 * 1024));
    let req = put("/api/v1/params/PP_OMEGA_N")
        .header("authorization", format!("Bearer {TOKEN}"))
        .body(Body::from(big))
        .unwrap();
    assert_eq!(call(app, req).await.0, StatusCode::PAYLOAD_TOO_LARGE);
}

#[tokio::test]
async fn setpoints_and_records_are_validated() {
    for (path, body, needle) in [
        ("/api/v1/setpoint", r#"{"roll_deg": 100, "thrust": 0.3}"#, "roll_deg"),
        ("/api/v1/setpoint", r#"{"thrust": 1.5}"#, "thrust"),
        ("/api/v1/records", r#"{"period_s": 0.003}"#, "multiple"),
        ("/api/v1/records", r#"{"step": {"axis": "up", "deg": 5}}"#, "roll, pitch or yaw"),
        // The bounds, each named: a period of 1e15 s would hold the recorder for ever.
        ("/api/v1/records", r#"{"samples": 100000, "period_s": 1e15}"#, "period_s must be 0.01..=1 s"),
        ("/api/v1/records", r#"{"period_s": 2}"#, "period_s must be 0.01..=1 s"),
        ("/api/v1/records", r#"{"period_s": -0.01}"#, "period_s must be 0.01..=1 s"),
        ("/api/v1/records", r#"{"samples": 100001}"#, "samples must be 1..=100000"),
        ("/api/v1/records", r#"{"samples": 0}"#, "samples must be 1..=100000"),
        ("/api/v1/records", r#"{"samples": 1000, "period_s": 0.61}"#, "at most 600 s"),
        ("/api/v1/records", r#"{"samples": 100000}"#, "at most 600 s"),
    ] {
        let (app, _rx) = app();
        let req = Request::builder()
            .method("POST")
            .uri(path)
            .header("authorization", format!("Bearer {TOKEN}"))
            .body(Body::from(body))
            .unwrap();
        let (s, v) = call(app, req).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{path} {body}: {v}");
        assert!(v["error"].as_str().unwrap().contains(needle), "{v}");
    }
}

#[tokio::test]
async fn a_cancel_needs_the_token_and_names_the_record_in_progress() {
    let cancel = || Request::builder().method("POST").uri("/api/v1/records/rec-none/cancel");
    let (app, _rx) = app();
    assert_eq!(call(app, cancel().body(Body::empty()).unwrap()).await.0, StatusCode::UNAUTHORIZED);
    let (app, _rx) = self::app();
    let req = cancel().header("authorization", format!("Bearer {TOKEN}")).body(Body::empty()).unwrap();
    let (s, v) = call(app, req).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert_eq!(v["error"], "no record 'rec-none' in progress");
}

#[tokio::test]
async fn reads_are_open_and_the_api_is_described() {
    let (app, _rx) = app();
    let (s, v) = call(app, Request::get("/api/v1/openapi.json").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["openapi"], "3.1.0");
    for p in ["/api/v1/params/{name}", "/api/v1/records", "/api/v1/stream", "/api/v1/kill"] {
        assert!(v["paths"][p].is_object(), "{p}");
    }
    let (app, _rx) = self::app();
    let (s, v) = call(app, Request::get("/api/v1/params").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["count"].as_u64().unwrap() as usize, common::param::PARAMS.len());
    assert_eq!(v["params"][4]["name"], "PP_OMEGA_N");
    assert_eq!(v["params"][4]["unit"], "rad/s");
    let (app, _rx) = self::app();
    let (s, v) = call(app, Request::get("/api/v1/nope").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert!(v["error"].as_str().unwrap().contains("openapi"));
    let (app, _rx) = self::app();
    assert_eq!(
        call(app, Request::get("/api/v1/attitude").body(Body::empty()).unwrap()).await.0,
        StatusCode::SERVICE_UNAVAILABLE
    );
}

#[tokio::test]
async fn refusals_before_any_handler_are_json_errors_too() {
    let get = |uri: &str| Request::builder().uri(uri).body(Body::empty()).unwrap();
    let (s, v) = call(app().0, get("/api/v1/params/%FF")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(v["error"].as_str().unwrap().contains("UTF-8"), "{v}");
    let (s, v) = call(app().0, get("/api/v1/stream?filter=a&filter=b")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(v["error"].as_str().unwrap().contains("duplicate field"), "{v}");
    let big = put("/api/v1/params/PP_OMEGA_N")
        .header("authorization", format!("Bearer {TOKEN}"))
        .body(Body::from(vec![b'a'; 300_000]))
        .unwrap();
    let (s, v) = call(app().0, big).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
    assert!(v["error"].as_str().unwrap().contains("length limit"), "{v}");
}
