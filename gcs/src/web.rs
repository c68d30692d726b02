//! The dashboard: static files embedded in the binary (nothing is fetched
//! at run time), served at `/` beside the API.

use axum::Router;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use axum::routing::get;

const INDEX: &str = include_str!("../web/index.html");
const APP_JS: &str = include_str!("../web/app.js");
const STYLE: &str = include_str!("../web/style.css");
const UPLOT_JS: &str = include_str!("../web/vendor/uplot.min.js");
const UPLOT_CSS: &str = include_str!("../web/vendor/uplot.min.css");
const UPLOT_LICENSE: &str = include_str!("../web/vendor/LICENSE-uplot.txt");

fn asset(ctype: &'static str, body: &'static str) -> impl IntoResponse {
    (StatusCode::OK, [(header::CONTENT_TYPE, ctype), (header::CACHE_CONTROL, "no-cache")], body)
}

/// Routes of the dashboard.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new()
        .route("/", get(|| async { asset("text/html; charset=utf-8", INDEX) }))
        .route("/assets/app.js", get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }))
        .route("/assets/style.css", get(|| async { asset("text/css; charset=utf-8", STYLE) }))
        .route("/assets/uplot.min.js", get(|| async { asset("text/javascript; charset=utf-8", UPLOT_JS) }))
        .route("/assets/uplot.min.css", get(|| async { asset("text/css; charset=utf-8", UPLOT_CSS) }))
        .route("/assets/LICENSE-uplot.txt", get(|| async { asset("text/plain; charset=utf-8", UPLOT_LICENSE) }))
}
