//! The OpenAPI 3.1 description of the API.

use axum::Json;
use serde_json::{Value, json};

fn op(summary: &str, auth: bool) -> Value {
    let mut v = json!({ "summary": summary, "responses": { "200": { "description": "OK" } } });
    if auth {
        v["security"] = json!([{ "bearer": [] }]);
        v["responses"]["401"] = json!({ "description": "missing or wrong bearer token" });
        v["responses"]["403"] = json!({ "description": "cross-origin write refused" });
    }
    v
}

fn with_body(mut v: Value, schema: Value) -> Value {
    v["requestBody"] = json!({ "required": true, "content": { "application/json": { "schema": schema } } });
    v["responses"]["400"] = json!({ "description": "bad JSON body" });
    v["responses"]["422"] = json!({ "description": "a value out of range, not finite, or of the wrong type" });
    v
}

pub fn spec() -> Value {
    let setpoint = json!({ "type": "object", "required": ["thrust"], "additionalProperties": false, "properties": {
        "roll_deg": {"type": "number"}, "pitch_deg": {"type": "number"}, "yaw_deg": {"type": "number"},
        "thrust": {"type": "number", "minimum": 0, "maximum": 1} } });
    let record = json!({ "type": "object", "additionalProperties": false,
        "description": "samples x period_s is at most 600 s", "properties": {
        "samples": {"type": "integer", "default": 1000, "minimum": 1, "maximum": 100000},
        "period_s": {"type": "number", "default": 0.01, "minimum": 0.01, "maximum": 1.0,
            "description": "a multiple of the vehicle's 0.01 s ATTITUDE period"},
        "step": {"type": "object", "required": ["axis", "deg"], "properties": {
            "axis": {"enum": ["roll", "pitch", "yaw"]}, "deg": {"type": "number"}, "at_s": {"type": "number", "default": 0.5}}}}});
    let param_set = json!({ "type": "object", "required": ["value"], "additionalProperties": false, "properties": { "value": {"type": "number"} } });
    let counter = json!({"type": "integer", "minimum": 0});
    let endpoint = json!({ "type": "object", "properties": {
        "name": {"type": "string", "description": "the endpoint's link specification"},
        "connected": {"type": "boolean"}, "rx_rate_hz": {"type": "number"}, "tx_rate_hz": {"type": "number"},
        "rx_frames": counter, "rx_bytes": counter, "tx_frames": counter, "tx_bytes": counter, "tx_dropped": counter,
        "crc_errors": counter, "unknown_messages": counter, "sequence_gaps": counter,
        "unsigned": {"type": "integer", "minimum": 0, "description": "with a signing key: frames dropped for having no signature (unsigned RADIO_STATUS passes)"},
        "bad_signature": {"type": "integer", "minimum": 0, "description": "with a signing key: frames dropped for a signature that does not match the key"},
        "replayed": {"type": "integer", "minimum": 0, "description": "with a signing key: correctly signed frames dropped for a timestamp not after their stream's last, or a new stream more than a minute behind"},
        "setup_signing_dropped": {"type": "integer", "minimum": 0, "description": "SETUP_SIGNING frames received; never forwarded"},
        "ignored_datagrams": {"type": "integer", "minimum": 0, "description": "udpin: datagrams from an unknown address with no valid frame (it is not learned)"},
        "peers_evicted": {"type": "integer", "minimum": 0, "description": "udpin: peers not yet established (under 3 frames, or silent 1.5 s) dropped to make room past 64"},
        "peers_refused": {"type": "integer", "minimum": 0, "description": "udpin: newcomers turned away while all 64 peers were established"},
        "peers": {"type": "integer", "minimum": 0, "description": "udpin: peers now"} } });
    let mut link =
        op("Link statistics: frames, checksum errors, sequence gaps and signing refusals, per endpoint", false);
    link["responses"]["200"]["content"] = json!({ "application/json": { "schema": { "type": "object", "properties": {
        "vehicle_link": {"type": "string"}, "rx_rate_hz": {"type": "number"}, "rx_frames": counter,
        "crc_errors": counter, "sequence_gaps": counter,
        "signing": {"type": "boolean", "description": "MAVLink signing on (--signing-key)"},
        "tlog": {"type": "object", "description": "the session telemetry log: a write error goes on in a new part, never truncating what was written",
            "properties": { "file": {"type": ["string", "null"]}, "write_errors": counter, "last_error": {"type": ["string", "null"]},
                "records_written": counter, "records_pending": counter, "records_lost": counter } },
        "endpoints": {"type": "array", "items": endpoint, "description": "the vehicle link first"} } } } });
    let name = json!([{ "name": "name", "in": "path", "required": true, "schema": {"type": "string"} }]);
    let id = json!([{ "name": "id", "in": "path", "required": true, "schema": {"type": "string"},
        "description": "record id; add .csv, .json or .rrd to download that file" }]);
    let rec_id = json!([{ "name": "id", "in": "path", "required": true, "schema": {"type": "string"},
        "description": "the id of the record in progress (GET /api/v1/records, active.id)" }]);
    let mut cancel = op(
        "Cancel the record in progress: nothing of it is stored, a step test's setpoint goes back to level; answered once the slot is free",
        true,
    );
    cancel["responses"]["404"] = json!({ "description": "no record of this id in progress" });
    cancel["responses"]["409"] = json!({ "description": "the record is finished" });
    cancel["responses"]["504"] = json!({ "description": "the record has not stopped within 5 s" });
    let mut take = with_body(op("Take a record (optionally with a step test); 202 while it runs", true), record);
    take["responses"]["202"] = json!({ "description": "started: the record in progress (id, status)" });
    take["responses"]["409"] =
        json!({ "description": "a record is already in progress, or a step test on the ground" });
    take["responses"]["503"] = json!({ "description": "no vehicle connected" });
    json!({
        "openapi": "3.1.0",
        "info": { "title": "Vetor ground station", "version": env!("CARGO_PKG_VERSION"),
            "description": "Vehicle state, parameters, commands, message stream and flight records. Angles in degrees at this interface." },
        "components": { "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer" } } },
        "paths": {
            "/api/v1/vehicle": { "get": op("Vehicle identity, arming, failsafe, controller, status texts", false) },
            "/api/v1/messages": { "get": op("Latest message of each type per (system, component), with count and rate", false) },
            "/api/v1/messages/{name}": { "parameters": name, "get": op("Latest message of one type", false) },
            "/api/v1/attitude": { "get": op("Attitude and setpoint in degrees", false) },
            "/api/v1/link": { "get": link },
            "/api/v1/stream": { "get": {
                "summary": "Every message at full rate: WebSocket when upgraded, Server-Sent Events otherwise",
                "parameters": [{ "name": "filter", "in": "query", "schema": {"type": "string"}, "description": "regex on message names" }],
                "responses": { "101": {"description": "WebSocket"}, "200": {"description": "text/event-stream"}, "400": {"description": "bad regex"} } } },
            "/api/v1/params": { "get": op("Every parameter: the vehicle's value joined to min, max, unit and doc", false) },
            "/api/v1/params/{name}": { "parameters": name, "get": op("One parameter", false),
                "put": with_body(op("Set a parameter; answered once the vehicle echoes it (409 refused by the vehicle, 504 unconfirmed)", true), param_set) },
            "/api/v1/params.params": { "get": op("Export as a QGroundControl .params file", false) },
            "/api/v1/params/import": { "post": op("Import a QGroundControl .params file (all lines checked before anything is sent)", true) },
            "/api/v1/setpoint": { "post": with_body(op("Attitude and thrust setpoint", true), setpoint) },
            "/api/v1/arm": { "post": op("Arm; answered with the COMMAND_ACK result", true) },
            "/api/v1/disarm": { "post": op("Disarm (refused in flight unless thrust is low)", true) },
            "/api/v1/kill": { "post": op("Emergency stop: disarm at once, even in flight", true) },
            "/api/v1/records": { "get": op("Records and the one in progress", false),
                "post": take },
            "/api/v1/records/{id}": { "parameters": id, "get": op("Record metadata or file (404 says why a record was not stored)", false), "delete": op("Delete a record", true) },
            "/api/v1/records/{id}/cancel": { "parameters": rec_id, "post": cancel },
            "/api/v1/openapi.json": { "get": op("This document", false) },
        }
    })
}

pub async fn document() -> Json<Value> {
    Json(spec())
}
