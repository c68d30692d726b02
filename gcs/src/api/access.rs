//! Who may use the API, checked before any handler runs.
//!
//! - Host: only IP literals, `localhost` and names given with
//!   `--allow-host`, so a web page cannot reach the API through a DNS name
//!   rebound to 127.0.0.1 (the browser sends that name as Host).
//! - Origin: a request that changes anything, or opens a WebSocket (which
//!   the browser's same-origin policy does not cover), must come from the
//!   dashboard's own origin when it names one.
//! - Token: `Authorization: Bearer TOKEN` on every write; on reads too when
//!   the API listens beyond loopback (`--http-public`). A browser cannot set
//!   headers on a WebSocket, so the stream also takes `?access_token=`.
//!   The comparison takes the same time wherever the tokens differ.

use super::{ApiError, AppState};
use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::{Ipv4Addr, Ipv6Addr};

/// The API's access rules.
#[derive(Clone, Debug)]
pub struct Access {
    pub token: String,
    /// Reads need the token too (the API listens beyond loopback).
    pub reads_need_token: bool,
    /// Host names allowed besides IP literals and `localhost`.
    pub hosts: Vec<String>,
}

impl Access {
    /// Loopback rules: reads open, writes with `token`.
    pub fn local(token: &str) -> Self {
        Self { token: token.into(), reads_need_token: false, hosts: Vec::new() }
    }
}

/// Whether `a` equals `b`, in a time that depends on their lengths only.
pub fn same_secret(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let diff = a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y));
    std::hint::black_box(diff) == 0
}

/// Whether a Host header names this station: an IP literal or `localhost`
/// (with an optional port), or one of `extra` (case-insensitive).
pub fn host_allowed(host: &str, extra: &[String]) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        let Some((ip, tail)) = rest.split_once(']') else { return false };
        if !(tail.is_empty() || tail.strip_prefix(':').is_some_and(|p| p.parse::<u16>().is_ok())) {
            return false;
        }
        return ip.parse::<Ipv6Addr>().is_ok();
    } else {
        match host.rsplit_once(':') {
            Some((h, p)) if p.parse::<u16>().is_ok() => h,
            Some(_) => return false,
            None => host,
        }
    };
    let name = name.strip_suffix('.').unwrap_or(name);
    name.parse::<Ipv4Addr>().is_ok()
        || name.eq_ignore_ascii_case("localhost")
        || extra.iter().any(|e| e.eq_ignore_ascii_case(name))
}

/// Whether the request's Origin, if any, is the Host it was sent to.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN) else { return true };
    let Ok(origin) = origin.to_str() else { return false };
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
    origin.split_once("://").map(|(_, h)| h.trim_end_matches('/')) == Some(host)
}

fn is_upgrade(headers: &HeaderMap) -> bool {
    headers.get(header::UPGRADE).and_then(|v| v.to_str().ok()).is_some_and(|v| v.eq_ignore_ascii_case("websocket"))
}

/// The token a request carries: the bearer header, or for a GET the
/// `access_token` query parameter (WebSocket from a browser).
fn token_of(req: &Request) -> Option<std::borrow::Cow<'_, str>> {
    let bearer = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    if let Some(b) = bearer {
        return Some(b.strip_prefix("Bearer ").unwrap_or("").into());
    }
    if req.method() != Method::GET {
        return None;
    }
    let raw = req.uri().query()?.split('&').find_map(|kv| kv.strip_prefix("access_token="))?;
    Some(percent_decode(raw))
}

/// `%XX` escapes decoded (what `encodeURIComponent` makes); a bad escape
/// is kept as it is, and so will not match.
fn percent_decode(s: &str) -> std::borrow::Cow<'_, str> {
    if !s.contains('%') {
        return s.into();
    }
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex =
            b.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok()).and_then(|h| u8::from_str_radix(h, 16).ok());
        match (b[i], hex) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned().into()
}

/// The middleware: Host, then Origin, then token.
pub async fn guard(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let rules = &st.access;
    if let Some(host) = req.headers().get(header::HOST) {
        let host = host.to_str().unwrap_or("");
        if !host_allowed(host, &rules.hosts) {
            let msg = format!(
                "Host '{}' is not allowed: use an IP address or localhost, or start gcs with --allow-host NAME",
                host.chars().take(64).collect::<String>()
            );
            return ApiError::new(StatusCode::FORBIDDEN, msg).into_response();
        }
    }
    let path = req.uri().path();
    let api = path.starts_with("/api/") && path != "/api/v1/openapi.json";
    let writes = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    if (writes || is_upgrade(req.headers())) && !same_origin(req.headers()) {
        return ApiError::new(StatusCode::FORBIDDEN, "cross-origin requests may not change anything or open a stream")
            .into_response();
    }
    if api && (writes || rules.reads_need_token) {
        let ok = token_of(&req).is_some_and(|t| same_secret(t.as_bytes(), rules.token.as_bytes()));
        if !ok {
            let what = if writes { "this request" } else { "on a public address, every API request" };
            let msg = format!("{what} needs 'Authorization: Bearer TOKEN' (see the data directory's token file)");
            return ApiError::new(StatusCode::UNAUTHORIZED, msg).into_response();
        }
    }
    next.run(req).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_are_ip_literals_localhost_or_named() {
        let extra = vec!["vetor.lan".to_string()];
        for ok in
            ["127.0.0.1:8080", "127.0.0.1", "[::1]:8080", "[::1]", "localhost:8080", "LOCALHOST", "192.168.1.5:80"]
        {
            assert!(host_allowed(ok, &[]), "{ok}");
        }
        assert!(host_allowed("vetor.lan:8080", &extra));
        for bad in
            ["attacker.example:8080", "vetor.lan", "127.0.0.1:x", "[::1", "[::1]x", "localhost.attacker.example", ""]
        {
            assert!(!host_allowed(bad, &[]), "{bad}");
        }
    }

    #[test]
    fn query_tokens_are_percent_decoded() {
        assert_eq!(percent_decode("ab%2Fc%3D%zz"), "ab/c=%zz");
        assert_eq!(percent_decode("plain"), "plain");
    }

    #[test]
    fn secrets_compare_whole() {
        assert!(same_secret(b"abcdef0123", b"abcdef0123"));
        assert!(!same_secret(b"abcdef0123", b"abcdef0124"));
        assert!(!same_secret(b"Xbcdef0123", b"abcdef0123"));
        assert!(!same_secret(b"abc", b"abcdef0123"));
    }
}
