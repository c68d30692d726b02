//! The OpenAPI 3.1 description of the API.
//!
//! Every answer is described with its status, media type and body, errors
//! included (`{"error": "..."}`), so that a client generated from it, or a
//! fuzzer checking answers against it (tests/python/test_schema.py), sees
//! what the daemon really sends.

use axum::Json;
use serde_json::{Value, json};

/// An error answer's body, as `ApiError` sends it.
const ERROR: &str = "#/components/schemas/Error";
/// The access checks every request passes first (`api::access`).
const HOST_REFUSED: &str = "a Host header that is not an IP address, localhost or a name given with --allow-host";
const READ_TOKEN: &str = "on a public address (--http-public) every API request needs the bearer token";

fn json_of(schema: Value) -> Value {
    json!({ "application/json": { "schema": schema } })
}

/// An answer with a JSON body.
fn answer(description: &str, schema: Value) -> Value {
    json!({ "description": description, "content": json_of(schema) })
}

/// An error answer: `{"error": "what was wrong"}`.
fn error(description: &str) -> Value {
    answer(description, json!({ "$ref": ERROR }))
}

/// An operation answered `200` with `ok`; a write (`auth`) needs the token,
/// a read needs it only on a public address.
fn op(summary: &str, auth: bool, ok: Value) -> Value {
    let mut v = json!({ "summary": summary, "responses": { "200": ok } });
    if auth {
        v["security"] = json!([{ "bearer": [] }]);
        v["responses"]["401"] = error("missing or wrong bearer token");
        v["responses"]["403"] = error(&format!("cross-origin write refused, or {HOST_REFUSED}"));
    } else {
        v["security"] = json!([{}, { "bearer": [] }]);
        v["responses"]["401"] = error(READ_TOKEN);
        v["responses"]["403"] = error(HOST_REFUSED);
    }
    v
}

fn respond(mut v: Value, status: &str, response: Value) -> Value {
    v["responses"][status] = response;
    v
}

fn too_large() -> Value {
    error("the body is over 256 KiB")
}

/// An operation with a JSON body, refused 400 when it is not the JSON asked for.
fn with_body(mut v: Value, schema: Value, required: bool) -> Value {
    v["requestBody"] = json!({ "required": required, "content": json_of(schema) });
    v["responses"]["400"] = error("bad JSON body: not JSON, an unknown field, or a field of the wrong type");
    v["responses"]["413"] = too_large();
    v["responses"]["422"] = error("a value out of range or not finite");
    v
}

/// The answers of a command to the vehicle (COMMAND_LONG or a setpoint).
fn vehicle_errors(v: Value, refused: &str) -> Value {
    let v = respond(v, "409", error(refused));
    let v = respond(v, "503", error("no vehicle connected"));
    respond(v, "504", error("the vehicle did not answer in time"))
}

fn schemas() -> Value {
    let mut refusals: Vec<Value> = common::param::Refusal::ALL.iter().map(|r| json!(r.name())).collect();
    refusals.push(Value::Null);
    let int = json!({"type": "integer", "minimum": 0});
    let heartbeat = json!({ "type": ["object", "null"], "properties": {
        "system_id": int, "component_id": int, "type": {"type": "string"}, "autopilot": {"type": "string"},
        "system_status": {"type": "string"}, "custom_mode": int, "base_mode": int, "heartbeat_age_s": {"type": "number"} } });
    let other = json!({ "type": "object", "properties": {
        "system_id": int, "component_id": int, "type": {"type": "string"}, "autopilot": {"type": "string"},
        "endpoint": {"type": "integer", "minimum": 0, "description": "the endpoint (index in /api/v1/link's endpoints) its heartbeat came in on"},
        "heartbeat_age_s": {"type": "number"} } });
    let vehicle = json!({ "type": "object",
        "required": ["connected", "heartbeat", "armed", "failsafe", "controller", "params", "status_texts", "link", "other_systems"],
        "properties": {
        "connected": {"type": "boolean", "description": "a vehicle heartbeat within the last 3 s"},
        "heartbeat": heartbeat, "armed": {"type": "boolean"}, "failsafe": {"type": "boolean"},
        "controller": {"type": ["string", "null"]},
        "params": { "type": "object", "properties": { "received": int, "count": {"type": ["integer", "null"], "minimum": 0} } },
        "status_texts": { "type": "array", "description": "the last 10, newest first", "items": { "type": "object", "properties": {
            "time": {"type": "number"}, "severity": {"type": "integer", "minimum": 0, "maximum": 7}, "text": {"type": "string"} } } },
        "autopilot_version": {"type": ["object", "null"], "description": "the vehicle's AUTOPILOT_VERSION, once it answered", "properties": {
            "firmware_version": {"type": "string"}, "capabilities": {"type": "array", "items": {"type": "string"},
            "description": "MAV_PROTOCOL_CAPABILITY names without their prefix"}, "capability_bits": int, "uid": int,
            "vendor_id": int, "product_id": int } },
        "link": {"type": "string"},
        "other_systems": { "type": "array", "maxItems": 32, "items": other } } });
    let message = json!({ "type": "object", "required": ["name", "id", "system_id", "component_id", "count", "latest"], "properties": {
        "name": {"type": "string"}, "id": int, "system_id": int, "component_id": int, "count": int,
        "rate_hz": {"type": "number"}, "age_s": {"type": "number"},
        "latest": {"type": ["object", "null"], "description": "the message's fields (null for a message id the dialect does not know)"} } });
    let messages = json!({ "type": "object", "required": ["messages"], "properties": {
        "messages": { "type": "array", "items": { "$ref": "#/components/schemas/Message" } } } });
    let rates = json!({"type": "number"});
    let attitude_sp = json!({ "type": ["object", "null"], "description": "the vehicle's ATTITUDE_TARGET, if any", "properties": {
        "roll_deg": rates, "pitch_deg": rates, "yaw_deg": rates, "thrust": rates,
        "roll_rate_deg_s": rates, "pitch_rate_deg_s": rates, "yaw_rate_deg_s": rates } });
    let attitude = json!({ "type": "object", "required": ["time_boot_ms", "roll_deg", "pitch_deg", "yaw_deg", "setpoint"], "properties": {
        "time_boot_ms": int, "roll_deg": rates, "pitch_deg": rates, "yaw_deg": rates,
        "roll_rate_deg_s": rates, "pitch_rate_deg_s": rates, "yaw_rate_deg_s": rates, "setpoint": attitude_sp } });
    let param = json!({ "type": "object", "required": ["name", "index", "type", "value", "min", "max"], "properties": {
        "name": {"type": "string"}, "index": int, "type": {"enum": ["REAL32", "INT32"]},
        "value": {"type": ["number", "null"], "description": "the vehicle's value; null until it has been received"},
        "default": {"type": "number"}, "min": {"type": "number"}, "max": {"type": "number"},
        "unit": {"type": "string"}, "group": {"type": "string"}, "doc": {"type": "string"}, "synced": {"type": "boolean"} } });
    let params = json!({ "type": "object", "required": ["count", "received", "params"], "properties": {
        "count": int, "received": int, "vehicle_count": {"type": ["integer", "null"], "minimum": 0},
        "params": { "type": "array", "items": { "$ref": "#/components/schemas/Param" } } } });
    let step = json!({ "type": ["object", "null"], "properties": {
        "axis": {"enum": ["roll", "pitch", "yaw"]}, "deg": {"type": "number"}, "at_s": {"type": "number"} } });
    let excitation = json!({ "type": ["object", "null"], "properties": {
        "kind": {"enum": ["doublet", "chirp", "multisine"]}, "axis": {"enum": ["roll", "pitch", "yaw"]},
        "amplitude_deg": {"type": "number"}, "f0_hz": {"type": "number"}, "f1_hz": {"type": "number"},
        "duration_s": {"type": "number"}, "at_s": {"type": "number"} } });
    let active = json!({ "type": "object", "required": ["id", "status"], "description": "the record in progress", "properties": {
        "id": {"type": "string"}, "status": {"enum": ["recording", "cancelling"]}, "samples": int,
        "period_s": {"type": "number"}, "expected_duration_s": {"type": "number"}, "step": step,
        "excitation": excitation } });
    let nullable_number = json!({"type": ["number", "null"]});
    let metrics = json!({ "type": ["object", "null"], "description": "step response metrics of a step test", "properties": {
        "axis": {"type": "string"}, "rise_time_s": nullable_number, "overshoot_pct": nullable_number,
        "settling_time_s": nullable_number, "steady_state_error_deg": nullable_number, "rms_error_deg": nullable_number,
        "peak_effort": nullable_number } });
    let gap = json!({ "type": "object", "properties": {
        "from_index": int, "to_index": int, "missing": int, "from_s": {"type": "number"}, "to_s": {"type": "number"} } });
    let record = json!({ "type": "object", "required": ["id", "created_unix", "sample_count", "period_s", "files"], "properties": {
        "id": {"type": "string"}, "created_unix": {"type": "number"}, "created_utc": {"type": "string"},
        "airframe": {"type": "string"}, "controller": {"type": ["string", "null"]},
        "gains": {"type": "object", "additionalProperties": {"type": ["number", "null"]}},
        "link": {"type": "string"}, "vehicle": {"type": "object", "properties": {"system_id": int, "component_id": int}},
        "samples_requested": int, "sample_count": int, "period_s": {"type": "number"},
        "start_time_boot_ms": {"type": ["integer", "null"], "minimum": 0},
        "gaps": {"type": "array", "items": gap}, "sequence_gaps": int, "frames_missed_by_station": int,
        "step": step, "excitation": excitation, "metrics": metrics, "columns": {"type": "array", "items": {"type": "string"}},
        "files": {"type": "object", "properties": {"csv": {"type": "string"}, "json": {"type": "string"},
            "tlog": {"type": "string"}, "rrd": {"type": ["string", "null"]}}} } });
    let records = json!({ "type": "object", "required": ["active", "records"], "properties": {
        "active": { "oneOf": [{ "type": "null" }, { "$ref": "#/components/schemas/ActiveRecord" }] },
        "records": { "type": "array", "description": "stored records, newest first", "items": { "$ref": "#/components/schemas/Record" } } } });
    json!({
        "Error": { "type": "object", "required": ["error"], "additionalProperties": false,
            "properties": { "error": { "type": "string", "description": "what was wrong" } } },
        "ParamRefusal": { "type": "object", "required": ["error", "refusal", "kept"], "additionalProperties": false,
            "properties": { "error": { "type": "string", "description": "what was wrong, with the vehicle's reason" },
                "refusal": { "enum": refusals, "description": "the kind, from the vehicle's PARAM_ERROR (null: it sent none)" },
                "kept": { "type": "number", "description": "the value the vehicle kept" } } },
        "Vehicle": vehicle, "Message": message, "Messages": messages, "Attitude": attitude, "Param": param, "Params": params,
        "ActiveRecord": active, "Record": record, "Records": records,
        "CommandResult": { "type": "object", "required": ["result", "accepted"], "properties": {
            "result": {"type": "string", "description": "the COMMAND_ACK result, e.g. MAV_RESULT_ACCEPTED"}, "accepted": {"const": true} } },
    })
}

fn link() -> Value {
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
    let channel = json!({ "type": "object", "required": ["dropped"], "properties": {
        "dropped": {"type": "integer", "minimum": 0, "description": "frames this consumer lost for not keeping up"},
        "capacity": {"type": "integer", "minimum": 0, "description": "frames its queue holds"},
        "open": {"type": "integer", "minimum": 0, "description": "streams: open now"},
        "max": {"type": "integer", "minimum": 0, "description": "streams: the most open at once"} } });
    let schema = json!({ "type": "object",
        "required": ["vehicle_link", "rx_rate_hz", "rx_frames", "crc_errors", "sequence_gaps", "signing", "tlog", "endpoints"],
        "properties": {
        "vehicle_link": {"type": "string"}, "rx_rate_hz": {"type": "number"}, "rx_frames": counter,
        "crc_errors": counter, "sequence_gaps": counter,
        "signing": {"type": "boolean", "description": "MAVLink signing on (--signing-key)"},
        "tlog": {"type": "object", "description": "the session telemetry log: a write error goes on in a new part, never truncating what was written",
            "properties": { "file": {"type": ["string", "null"]}, "write_errors": counter, "last_error": {"type": ["string", "null"]},
                "records_written": counter, "records_pending": counter, "records_lost": counter } },
        "channels": {"type": "object", "additionalProperties": channel,
            "description": "the router's consumers (store, tlog, rerun) and the message streams (streams), with their drop counters"},
        "endpoints": {"type": "array", "items": endpoint, "description": "the vehicle link first"} } });
    op(
        "Link statistics: frames, checksum errors, sequence gaps and signing refusals, per endpoint; drops per internal channel",
        false,
        answer("OK", schema),
    )
}

fn stream() -> Value {
    let mut v = op(
        "Every message at full rate: WebSocket when upgraded, Server-Sent Events otherwise",
        false,
        json!({ "description": "Server-Sent Events, one event per message (named after it, data its JSON), until the client leaves",
            "content": { "text/event-stream": { "schema": { "type": "string" } } } }),
    );
    v["parameters"] = json!([
        { "name": "filter", "in": "query", "schema": {"type": "string", "maxLength": 256}, "description": "regex on message names" },
        { "name": "access_token", "in": "query", "schema": {"type": "string"},
            "description": "the bearer token, for a browser's WebSocket (it cannot set headers)" }]);
    v["responses"]["101"] = json!({ "description": "WebSocket: one text message per MAVLink message, its JSON (time, system_id, component_id, sequence, name, id, message; ATTITUDE_TARGET also has attitude_target, its angles and rates in degrees); {\"lagged\": n} when n were lost" });
    v["responses"]["400"] = error("bad filter regex, too large once compiled, or over 256 characters");
    v["responses"]["403"] = error(&format!("cross-origin WebSocket upgrade, or {HOST_REFUSED}"));
    v["responses"]["429"] = json!({ "description": "32 streams are open, the most at once",
        "headers": { "Retry-After": { "required": true, "schema": {"type": "integer"} } },
        "content": json_of(json!({ "$ref": ERROR })) });
    v
}

pub fn spec() -> Value {
    let setpoint = json!({ "type": "object", "required": ["thrust"], "additionalProperties": false, "properties": {
        "roll_deg": {"type": "number", "minimum": -80, "maximum": 80, "default": 0},
        "pitch_deg": {"type": "number", "minimum": -80, "maximum": 80, "default": 0},
        "yaw_deg": {"type": "number", "minimum": -360, "maximum": 360, "default": 0},
        "thrust": {"type": "number", "minimum": 0, "maximum": 1} } });
    let record = json!({ "type": "object", "additionalProperties": false,
        "description": "samples x period_s is at most 600 s", "properties": {
        "samples": {"type": "integer", "default": 1000, "minimum": 1, "maximum": 100000},
        "period_s": {"type": "number", "default": 0.01, "minimum": 0.01, "maximum": 1.0,
            "description": "a multiple of the vehicle's 0.01 s ATTITUDE period"},
        "step": {"type": "object", "required": ["axis", "deg"], "additionalProperties": false,
            "description": "a step test: only while the vehicle is armed and flying", "properties": {
            "axis": {"enum": ["roll", "pitch", "yaw"]}, "deg": {"type": "number", "minimum": -45, "maximum": 45},
            "at_s": {"type": "number", "default": 0.5, "minimum": 0, "description": "within the record"}}},
        "excitation": {"type": "object", "required": ["kind", "axis", "amplitude_deg", "duration_s"],
            "additionalProperties": false,
            "description": "an identification record: superposed on one axis's level setpoint, only while the vehicle is armed and flying; not with a step",
            "properties": {
            "kind": {"enum": ["doublet", "chirp", "multisine"]}, "axis": {"enum": ["roll", "pitch", "yaw"]},
            "amplitude_deg": {"type": "number", "exclusiveMinimum": 0, "maximum": 15},
            "f0_hz": {"type": "number", "description": "chirp and multisine: 0 < f0 <= f1 <= 25"},
            "f1_hz": {"type": "number"},
            "duration_s": {"type": "number", "exclusiveMinimum": 0},
            "at_s": {"type": "number", "default": 0.5, "minimum": 0, "description": "at_s + duration_s within the record"}}}}});
    let param_set = json!({ "type": "object", "required": ["value"], "additionalProperties": false,
        "properties": { "value": {"type": "number", "description": "within the parameter's min and max; an integer for INT32"} } });
    let name = json!([{ "name": "name", "in": "path", "required": true, "schema": {"type": "string"} }]);
    let param_name = json!([{ "name": "name", "in": "path", "required": true, "schema": {"type": "string"},
        "description": "a parameter's name, in any case", "example": "PP_OMEGA_N" }]);
    let id = json!([{ "name": "id", "in": "path", "required": true, "schema": {"type": "string"},
        "description": "record id; add .csv, .json, .tlog or .rrd to download that file" }]);
    let rec_id = json!([{ "name": "id", "in": "path", "required": true, "schema": {"type": "string"},
        "description": "the id of the record in progress (GET /api/v1/records, active.id)" }]);
    let rec_id_stored = json!([{ "name": "id", "in": "path", "required": true, "schema": {"type": "string"},
        "description": "a stored record's id (GET /api/v1/records)" }]);

    let ok = |schema: Value| answer("OK", schema);
    let r = |name: &str| json!({ "$ref": format!("#/components/schemas/{name}") });

    let message = respond(
        op("Latest message of one type, from every (system, component) that sent it", false, ok(r("Messages"))),
        "404",
        error("no message of this name received"),
    );
    let attitude = respond(
        op("Attitude and setpoint in degrees", false, ok(r("Attitude"))),
        "503",
        error("no ATTITUDE received from the vehicle yet"),
    );
    let param_get = respond(op("One parameter", false, ok(r("Param"))), "404", error("unknown parameter"));
    let param_put = with_body(
        op(
            "Set a parameter; answered once the vehicle echoes it (409 refused by the vehicle, 504 unconfirmed)",
            true,
            ok(json!({ "type": "object", "required": ["name", "value", "confirmed"], "properties": {
                "name": {"type": "string"}, "value": {"type": "number"}, "confirmed": {"const": true} } })),
        ),
        param_set,
        true,
    );
    let param_put = respond(param_put, "404", error("unknown parameter"));
    let mut param_put = vehicle_errors(param_put, "");
    param_put["responses"]["409"] = answer(
        "refused by the vehicle (e.g. locked while armed): its reason, its kind and the value kept",
        json!({ "$ref": "#/components/schemas/ParamRefusal" }),
    );
    let export = op(
        "Export as a QGroundControl .params file",
        false,
        json!({ "description": "the cached values, one tab-separated line each",
            "headers": { "Content-Disposition": { "required": true, "schema": {"type": "string"} } },
            "content": { "text/plain": { "schema": { "type": "string" } } } }),
    );
    let import_result = json!({ "type": "object", "required": ["status", "applied", "failed"], "properties": {
        "status": {"enum": ["ok", "partial"]},
        "applied": {"type": "array", "items": {"type": "object", "properties": {"name": {"type": "string"}, "value": {"type": "number"}}}},
        "failed": {"type": "array", "items": {"type": "object", "properties": {"name": {"type": "string"}, "error": {"type": "string"}}}} } });
    let mut import = op(
        "Import a QGroundControl .params file (all lines checked before anything is sent)",
        true,
        answer("every line set in turn: ok, or partial with the ones the vehicle did not take", import_result),
    );
    import["requestBody"] = json!({ "required": false, "content": { "text/plain": {
        "schema": { "type": "string" }, "example": "1\t1\tPP_OMEGA_N\t10\t9\n" } } });
    let import = respond(import, "400", error("not UTF-8 text"));
    let import = respond(import, "413", too_large());
    let import = respond(import, "422", error("nothing imported: the lines that are not valid, each named"));

    let setpoint_ok = json!({ "type": "object", "required": ["accepted", "attitude_target"], "properties": {
        "accepted": {"const": true},
        "attitude_target": { "type": "object", "description": "the vehicle's ATTITUDE_TARGET that shows it taken", "properties": {
            "roll_deg": {"type": "number"}, "pitch_deg": {"type": "number"}, "yaw_deg": {"type": "number"}, "thrust": {"type": "number"} } } } });
    let setpoint = with_body(op("Attitude and thrust setpoint", true, ok(setpoint_ok)), setpoint, true);
    let setpoint = respond(setpoint, "503", error("no vehicle connected"));
    let setpoint = respond(setpoint, "504", error("the vehicle's ATTITUDE_TARGET did not show the setpoint"));
    let command = |summary: &str| {
        vehicle_errors(op(summary, true, ok(r("CommandResult"))), "the vehicle refused it (MAV_RESULT and its reason)")
    };

    let mut cancel = op(
        "Cancel the record in progress: nothing of it is stored, a step test's setpoint goes back to level; answered once the slot is free",
        true,
        ok(json!({ "type": "object", "required": ["cancelled"], "properties": { "cancelled": {"type": "string"} } })),
    );
    cancel["responses"]["404"] = error("no record of this id in progress");
    cancel["responses"]["409"] = error("the record is finished");
    cancel["responses"]["504"] = error("the record has not stopped within 5 s");
    let mut take = with_body(
        op("Take a record (optionally with a step test); 202 while it runs", true, ok(json!({}))),
        record,
        false,
    );
    take["responses"].as_object_mut().expect("responses").remove("200");
    take["requestBody"]["content"]["application/json"]["example"] = json!({ "samples": 10 });
    take["responses"]["202"] = answer("started: the record in progress", r("ActiveRecord"));
    take["responses"]["409"] = error("a record is already in progress, or a step test on the ground");
    take["responses"]["503"] = error("no vehicle connected");
    let estimate = json!({ "type": "object", "required": ["value", "low", "high"], "properties": {
        "value": {"type": "number"}, "low": {"type": "number"}, "high": {"type": "number"} } });
    let nums = json!({"type": "array", "items": {"type": "number"}});
    let predicted = json!({"type": "object", "properties": {"rise_time_s": {"type": ["number", "null"]},
        "overshoot_pct": {"type": "number"}, "settling_time_s": {"type": ["number", "null"]}, "angle_deg": nums}});
    let identified = json!({ "type": "object", "required": ["axes", "parameters", "params_file"], "properties": {
        "axes": {"type": "array", "items": {"type": "object", "properties": {
            "axis": {"type": "integer", "description": "0 roll, 1 pitch, 2 yaw"}, "input_gain": estimate,
            "inertia_kg_m2": estimate, "motor_time_constant_s": estimate, "delay_s": {"type": "number"},
            "residual": {"type": "number"}, "samples": {"type": "integer", "minimum": 0}}}},
        "motor_time_constant_s": estimate,
        "fits": {"type": "array", "description": "per axis, the filtered angular acceleration measured and the model's",
            "items": {"type": "object", "properties": {"axis": {"type": "integer"},
            "time_s": nums, "measured_rad_s2": nums, "model_rad_s2": nums}}},
        "thrust": {"type": ["object", "null"], "description": "from the accelerometer: the thrust over the ESC map's, the hover thrust",
            "properties": {"esc_thrust_scale": estimate, "hover_thrust": estimate, "samples": {"type": "integer"}}},
        "retune": {"type": "object", "description": "the gains the vehicle designs on its parameters now and with the identified model, each with its 10 deg step predicted on the identified model",
            "properties": {"parameters_from": {"type": "string", "enum": ["vehicle", "defaults"]},
            "step_deg": {"type": "number"}, "sample_time_s": {"type": "number"},
            "axes": {"type": "array", "items": {"type": "object", "properties": {"axis": {"type": "string"},
            "k_now": nums, "k_new": nums, "predicted_now": predicted, "predicted_new": predicted}}}}},
        "parameters": {"type": "object", "additionalProperties": {"type": "number"},
            "description": "MDL_IXX, MDL_IYY, MDL_IZZ, MDL_TAU_M, and THR_HOVER with the accelerometer"},
        "params_file": {"type": "string", "description": "the parameters as a .params text for POST /api/v1/params/import"},
        "method": {"type": "string"}, "records": {"type": "array", "items": {"type": "string"}},
        "notes": {"type": "array", "items": {"type": "string"}, "description": "what the parameters hold that the estimates do not (a rigid body's bound met)"} } });
    let mut identify = with_body(
        op(
            "Identify the vehicle's model (inertias, motor lag, delay, with 95 % intervals) from this record and others",
            true,
            ok(identified),
        ),
        json!({ "type": "object", "additionalProperties": false, "properties": {
            "with": {"type": "array", "maxItems": 8, "items": {"type": "string"}, "description": "more record ids"} } }),
        false,
    );
    identify["responses"]["404"] = error("no such record");
    identify["responses"]["409"] = error("the station's airframe is not the \"+\" quad");
    identify["responses"]["422"] =
        error("no record moves an axis, or the fit cannot tell the input's effect from zero");
    let record_get = op(
        "Record metadata or file (404 says why a record was not stored)",
        false,
        json!({ "description": "the metadata (no extension, or .json), or the file asked for",
            "content": { "application/json": { "schema": r("Record") },
                "text/csv": { "schema": { "type": "string" } },
                "application/octet-stream": { "schema": { "type": "string", "contentMediaType": "application/octet-stream" } } } }),
    );
    let record_get = respond(record_get, "404", error("no such record, or why it was not stored"));
    let record_delete = respond(
        op(
            "Delete a record",
            true,
            ok(json!({ "type": "object", "required": ["deleted"], "properties": { "deleted": {"type": "string"} } })),
        ),
        "404",
        error("no such record"),
    );
    let mut document = op(
        "This document",
        false,
        ok(json!({ "type": "object", "required": ["openapi", "info", "paths"], "properties": {
            "openapi": {"type": "string"}, "info": {"type": "object"}, "paths": {"type": "object"} } })),
    );
    // Open whatever the address: a client needs it to find the rest.
    document["security"] = json!([]);
    document["responses"].as_object_mut().expect("responses").remove("401");
    json!({
        "openapi": "3.1.0",
        "info": { "title": "Vetor ground station", "version": env!("CARGO_PKG_VERSION"),
            "description": "Vehicle state, parameters, commands, message stream and flight records. Angles in degrees at this interface. Errors are {\"error\": \"...\"}." },
        "components": { "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer" } }, "schemas": schemas() },
        "paths": {
            "/api/v1/vehicle": { "get": op("Vehicle identity, arming, failsafe, controller, status texts", false, ok(r("Vehicle"))) },
            "/api/v1/messages": { "get": op("Latest message of each type per (system, component), with count and rate", false, ok(r("Messages"))) },
            "/api/v1/messages/{name}": { "parameters": name, "get": message },
            "/api/v1/attitude": { "get": attitude },
            "/api/v1/link": { "get": link() },
            "/api/v1/stream": { "get": stream() },
            "/api/v1/params": { "get": op("Every parameter: the vehicle's value joined to min, max, unit and doc", false, ok(r("Params"))) },
            "/api/v1/params/{name}": { "parameters": param_name, "get": param_get, "put": param_put },
            "/api/v1/params.params": { "get": export },
            "/api/v1/params/import": { "post": import },
            "/api/v1/setpoint": { "post": setpoint },
            "/api/v1/arm": { "post": command("Arm; answered with the COMMAND_ACK result") },
            "/api/v1/disarm": { "post": command("Disarm (refused in flight unless thrust is low)") },
            "/api/v1/kill": { "post": command("Emergency stop: disarm at once, even in flight") },
            "/api/v1/records": { "get": op("Records and the one in progress", false, ok(r("Records"))), "post": take },
            "/api/v1/records/{id}": { "parameters": id, "get": record_get, "delete": record_delete },
            "/api/v1/records/{id}/cancel": { "parameters": rec_id, "post": cancel },
            "/api/v1/records/{id}/identify": { "parameters": rec_id_stored, "post": identify },
            "/api/v1/openapi.json": { "get": document },
        }
    })
}

pub async fn document() -> Json<Value> {
    Json(spec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn operations(doc: &Value) -> Vec<(String, &Value)> {
        let mut out = Vec::new();
        for (path, item) in doc["paths"].as_object().expect("paths") {
            for (method, op) in item.as_object().expect("path item") {
                if method != "parameters" {
                    out.push((format!("{} {path}", method.to_uppercase()), op));
                }
            }
        }
        out
    }

    #[test]
    fn every_operation_documents_the_access_refusals_and_every_body_its_limit() {
        let doc = spec();
        for (name, op) in operations(&doc) {
            let responses = &op["responses"];
            assert_eq!(responses["403"]["content"]["application/json"]["schema"]["$ref"], ERROR, "{name}");
            assert!(responses["403"]["description"].as_str().unwrap().contains("--allow-host"), "{name}");
            if op.get("requestBody").is_some() {
                assert!(responses["413"]["content"].is_object(), "{name}: no 413");
                assert!(responses["400"].is_object() && responses["422"].is_object(), "{name}");
            }
            let open = name == "GET /api/v1/openapi.json";
            assert_eq!(responses.get("401").is_some(), !open, "{name}");
        }
    }

    #[test]
    fn every_answer_says_what_its_body_is_and_every_reference_resolves() {
        let doc = spec();
        for (name, op) in operations(&doc) {
            for (status, r) in op["responses"].as_object().expect("responses") {
                assert!(r["description"].is_string(), "{name} {status}");
                if status != "101" {
                    assert!(r["content"].as_object().is_some_and(|c| !c.is_empty()), "{name} {status}: no content");
                }
            }
        }
        fn refs(v: &Value, out: &mut Vec<String>) {
            match v {
                Value::Object(m) => {
                    if let Some(Value::String(r)) = m.get("$ref") {
                        out.push(r.clone());
                    }
                    m.values().for_each(|x| refs(x, out));
                }
                Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
                _ => {}
            }
        }
        let mut all = Vec::new();
        refs(&doc, &mut all);
        assert!(!all.is_empty());
        for r in all {
            let name = r.strip_prefix("#/components/schemas/").expect("a component schema");
            assert!(doc["components"]["schemas"][name].is_object(), "{r} does not resolve");
        }
    }
}
