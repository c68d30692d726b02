//! The full-rate message stream: a WebSocket, or Server-Sent Events.
//!
//! Bounded on every side: at most [`MAX_STREAMS`] at once (429 past it),
//! client messages of at most [`MAX_CLIENT_MESSAGE`] bytes (larger closes
//! the socket), a filter of at most [`MAX_FILTER_LEN`] characters compiled
//! within [`FILTER_SIZE_LIMIT`] bytes, and each frame serialised once
//! whatever the number of streams ([`Frame::json`]). A stream that falls
//! behind loses frames (told to a WebSocket as `{"lagged": n}`), counted in
//! `/api/v1/link`.

use super::{ApiError, AppState};
use crate::frame::Frame;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{FromRequestParts, Query, State};
use axum::http::StatusCode;
use axum::http::request::Parts;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use tokio::sync::broadcast;

/// Streams open at once.
pub const MAX_STREAMS: usize = 32;
/// Largest message a client may send on the WebSocket [bytes] (the stream
/// needs none; pings and closes are small).
pub const MAX_CLIENT_MESSAGE: usize = 4096;
/// Longest filter expression [characters].
pub const MAX_FILTER_LEN: usize = 256;
/// Largest compiled filter [bytes]: a message-name pattern needs a few KiB.
pub const FILTER_SIZE_LIMIT: usize = 64 * 1024;

/// The open streams and what they lost.
#[derive(Debug, Default)]
pub struct Streams {
    open: AtomicUsize,
    lagged: AtomicU64,
}

impl Streams {
    pub fn json(&self) -> serde_json::Value {
        json!({ "open": self.open.load(Ordering::Relaxed), "max": MAX_STREAMS,
            "dropped": self.lagged.load(Ordering::Relaxed) })
    }

    /// A place for one more stream, if there is one.
    fn take(self: &Arc<Self>) -> Option<Slot> {
        let mut n = self.open.load(Ordering::Relaxed);
        loop {
            if n >= MAX_STREAMS {
                return None;
            }
            match self.open.compare_exchange(n, n + 1, Ordering::AcqRel, Ordering::Relaxed) {
                Ok(_) => return Some(Slot(self.clone())),
                Err(now) => n = now,
            }
        }
    }
}

/// One open stream; its place is given back when it ends.
struct Slot(Arc<Streams>);

impl Slot {
    fn lagged(&self, n: u64) {
        self.0.lagged.fetch_add(n, Ordering::Relaxed);
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Ordering::AcqRel);
    }
}

#[derive(Debug, serde::Deserialize)]
pub struct StreamQuery {
    filter: Option<String>,
}

/// A message-name filter, bounded in length and compiled size.
pub fn compile_filter(f: &str) -> Result<regex::Regex, String> {
    let n = f.chars().count();
    if n > MAX_FILTER_LEN {
        return Err(format!("filter is {n} characters long; at most {MAX_FILTER_LEN}"));
    }
    regex::RegexBuilder::new(f)
        .size_limit(FILTER_SIZE_LIMIT)
        .dfa_size_limit(FILTER_SIZE_LIMIT)
        .build()
        .map_err(|e| format!("bad filter regex: {e}"))
}

/// WebSocket when asked for an upgrade, Server-Sent Events otherwise.
pub async fn stream(State(st): State<AppState>, Query(q): Query<StreamQuery>, parts: Parts) -> Response {
    let filter = match q.filter.as_deref().map(compile_filter).transpose() {
        Ok(f) => f,
        Err(e) => return ApiError::new(StatusCode::BAD_REQUEST, e).into_response(),
    };
    let Some(slot) = st.streams.take() else {
        let msg = format!("{MAX_STREAMS} streams are open, the most at once; close one and retry");
        let mut r = ApiError::new(StatusCode::TOO_MANY_REQUESTS, msg).into_response();
        r.headers_mut().insert(axum::http::header::RETRY_AFTER, axum::http::HeaderValue::from_static("1"));
        return r;
    };
    let rx = st.hub.subscribe();
    let mut parts = parts;
    match WebSocketUpgrade::from_request_parts(&mut parts, &()).await {
        Ok(ws) => ws
            .max_message_size(MAX_CLIENT_MESSAGE)
            .max_frame_size(MAX_CLIENT_MESSAGE)
            .on_upgrade(move |socket| ws_loop(socket, rx, filter, slot))
            .into_response(),
        Err(_) => sse(rx, filter, slot).into_response(),
    }
}

fn wanted(f: &Frame, filter: &Option<regex::Regex>) -> bool {
    filter.as_ref().is_none_or(|r| r.is_match(f.name()))
}

/// Frames written to a WebSocket per system call at most: what is already
/// waiting goes out together, not one write per frame.
const WS_BATCH: usize = 256;

async fn ws_loop(
    mut socket: WebSocket,
    mut rx: broadcast::Receiver<Arc<Frame>>,
    filter: Option<regex::Regex>,
    slot: Slot,
) {
    use futures_util::SinkExt;
    use tokio::sync::broadcast::error::{RecvError, TryRecvError};
    loop {
        tokio::select! {
            first = rx.recv() => {
                let mut next = Some(first);
                let mut queued = 0;
                while let Some(got) = next.take() {
                    let message = match got {
                        Ok(f) if wanted(&f, &filter) => Some(Message::Text(super::shapes::stream_text(&f).into())),
                        Ok(_) => None,
                        Err(RecvError::Lagged(n)) => {
                            slot.lagged(n);
                            Some(Message::Text(json!({"lagged": n}).to_string().into()))
                        }
                        Err(RecvError::Closed) => return,
                    };
                    if let Some(m) = message {
                        if socket.feed(m).await.is_err() {
                            return;
                        }
                        queued += 1;
                    }
                    if queued < WS_BATCH {
                        next = match rx.try_recv() {
                            Ok(f) => Some(Ok(f)),
                            Err(TryRecvError::Empty) => None,
                            Err(TryRecvError::Lagged(n)) => Some(Err(RecvError::Lagged(n))),
                            Err(TryRecvError::Closed) => Some(Err(RecvError::Closed)),
                        };
                    }
                }
                if queued > 0 && socket.flush().await.is_err() {
                    return;
                }
            },
            // A message past the limit is an error: the socket closes.
            m = socket.recv() => match m {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return,
                _ => {}
            },
        }
    }
}

fn sse(
    rx: broadcast::Receiver<Arc<Frame>>,
    filter: Option<regex::Regex>,
    slot: Slot,
) -> Sse<impl futures_util::Stream<Item = Result<Event, std::convert::Infallible>>> {
    let stream = futures_util::stream::unfold((rx, slot), move |(mut rx, slot)| {
        let filter = filter.clone();
        async move {
            loop {
                match rx.recv().await {
                    Ok(f) if wanted(&f, &filter) => {
                        let event = Event::default().event(f.name()).data(super::shapes::stream_text(&f));
                        return Some((Ok(event), (rx, slot)));
                    }
                    Ok(_) => {}
                    Err(broadcast::error::RecvError::Lagged(n)) => slot.lagged(n),
                    Err(broadcast::error::RecvError::Closed) => return None,
                }
            }
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_are_bounded_in_length_and_compiled_size() {
        assert!(compile_filter("^(ATTITUDE|HEARTBEAT)$").unwrap().is_match("ATTITUDE"));
        let long = "A".repeat(MAX_FILTER_LEN + 1);
        assert!(compile_filter(&long).unwrap_err().contains("at most 256"));
        // Short, but huge once compiled (counted repetition of a Unicode class).
        let err = compile_filter(r"\w{1000}\w{1000}\w{1000}").unwrap_err();
        assert!(err.contains("bad filter regex") && err.contains("size limit"), "{err}");
        assert!(compile_filter("(").unwrap_err().contains("bad filter regex"));
    }

    #[test]
    fn the_cap_is_held_and_given_back() {
        let s = Arc::new(Streams::default());
        let slots: Vec<Slot> = (0..MAX_STREAMS).map(|_| s.take().expect("a place")).collect();
        assert!(s.take().is_none(), "past the cap");
        drop(slots);
        assert!(s.take().is_some());
        assert_eq!(s.open.load(Ordering::Relaxed), 0, "the temporary slot gave its place back");
    }
}
