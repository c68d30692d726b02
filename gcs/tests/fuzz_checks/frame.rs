//! Received bytes as the station takes them: the flight controller's
//! decoder, then [`Frame::from_checked`], its name, target and stream
//! JSON. Checks: nothing panics; the frame keeps its bytes untouched; the
//! stream JSON is valid and names the frame; a decoded message encodes
//! back to the same id, and the target it reports is the message's own.

use gcs::frame::Frame;
use mavlink::Message;
use mavlink::dialects::common::MavMessage;

pub fn check(data: &[u8]) {
    let mut d = fc::link::framer::Decoder::default();
    d.push(data, |f| {
        let frame = Frame::from_checked(&f);
        assert_eq!(frame.raw, f.raw, "the frame's bytes were changed");
        assert_eq!((frame.system_id, frame.message_id), (f.system_id, f.message_id));
        let v: serde_json::Value =
            serde_json::from_str(gcs::api::shapes::stream_text(&frame)).expect("the stream JSON parses");
        assert_eq!(v["name"], frame.name());
        assert_eq!(v["id"], frame.message_id);
        let (sys, comp) = frame.target();
        match frame.message() {
            Some(m) => {
                assert_eq!(m.message_id(), f.message_id);
                assert_eq!(m.message_name(), frame.name());
                assert_eq!((sys, comp), (m.target_system_id().unwrap_or(0), m.target_component_id().unwrap_or(0)));
                // As JSON, or said why not with the payload kept.
                let body = &v["message"];
                match serde_json::to_value(m) {
                    Ok(want) => assert!(same_json(body, &want), "the stream JSON differs:\n{body}\n{want}"),
                    Err(_) => assert!(
                        body["error"].is_string()
                            && body["payload_hex"].as_str().is_some_and(|h| h.len() == 2 * f.payload.len()),
                        "{body}"
                    ),
                }
                // Serialised again, it parses to the same message.
                let mut buf = [0u8; 255];
                let n = m.ser(mavlink::MavlinkVersion::V2, &mut buf);
                let again =
                    MavMessage::parse(mavlink::MavlinkVersion::V2, m.message_id(), &buf[..n]).expect("parses again");
                assert_eq!(&again, m, "serialised and parsed again, the message differs");
            }
            None => {
                assert_eq!((sys, comp), (0, 0));
                let known = MavMessage::default_message_from_id(f.message_id).map(|m| m.message_name());
                assert_eq!(frame.name(), known.unwrap_or("UNKNOWN"));
            }
        }
    });
}

/// JSON values equal, numbers as the `f32` or integer they came from
/// (reading a float back from text may differ in its last `f64` digit).
fn same_json(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => match (x.as_i64(), y.as_i64(), x.as_u64(), y.as_u64()) {
            (Some(p), Some(q), _, _) => p == q,
            (_, _, Some(p), Some(q)) => p == q,
            _ => x.as_f64().map(|v| v as f32) == y.as_f64().map(|v| v as f32),
        },
        (V::Array(x), V::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_json(p, q)),
        (V::Object(x), V::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}
