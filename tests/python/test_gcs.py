"""End-to-end tests of gcs, the ground-station daemon, as its users see it:
through its HTTP API, its MAVLink endpoints (pymavlink, MAVSDK) and the files
it writes, with the vehicle built in, separate (fc-sitl over UDP) or behind a
serial cable (a socat pty pair). Fixtures are in conftest.py.

Debian packages needed besides python3 and python3-venv: socat (the serial
cable). Python packages: requirements.txt. Environment: GCS and FC_SITL, the
absolute paths of the two binaries.
"""

import asyncio
import csv
import http.client
import io
import json
import math
import os
import re
import struct
import subprocess
import sys
import time
import urllib.parse
from contextlib import asynccontextmanager
from pathlib import Path
from types import SimpleNamespace

import pytest
import websocket  # websocket-client
from pymavlink import mavutil  # MAVLink 2: conftest set MAVLINK20 before this import

from conftest import fc_sitl_path

mavlink = mavutil.mavlink
GCS_SYSTEM = 254  # the daemon's own messages: system 254, component 190
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
HOVER_THRUST = 0.2749
TEN_DEG = math.radians(10)
BODY_LIMIT = 256 * 1024


def f32(x):
    """x as the float32 a PARAM_VALUE carries."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


# --- helpers: the telemetry log ------------------------------------------------

def tlog_messages(path, type=None):
    """The messages of a tlog as pymavlink reads it; `_timestamp` is the
    record's time."""
    log = mavutil.mavlink_connection(str(path))
    out = []
    try:
        while (m := log.recv_match(type=type)) is not None:
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        log.close()
    return out


def tlog_records(data):
    """(Unix time in us, frame bytes) of each record, found by the frames'
    own lengths. A record still being written at the end is left out."""
    i, out = 0, []
    while i + 10 <= len(data):
        (us,) = struct.unpack_from(">Q", data, i)
        magic, length = data[i + 8], data[i + 9]
        if magic == 0xFD:
            n = 12 + length + (13 if data[i + 10] & 0x01 else 0)  # signed frames carry 13 more bytes
        elif magic == 0xFE:
            n = 8 + length
        else:
            raise AssertionError(f"record at byte {i}: 0x{magic:02x} does not start a MAVLink frame")
        if i + 8 + n > len(data):
            break
        out.append((us, data[i + 8:i + 8 + n]))
        i += 8 + n
    return out


def sent_by_daemon(gcs, since, type=None):
    """The daemon's own frames in its tlog from Unix time `since` on."""
    return [m for m in tlog_messages(gcs.tlog_path(), type)
            if m.get_srcSystem() == GCS_SYSTEM and m._timestamp >= since]


def wait_sent_by_daemon(gcs, type, since, timeout=3.0):
    """Until the tlog holds the daemon's `type` frames from `since` on."""
    return gcs.wait_until(f"a {type} of the daemon in the tlog",
                          lambda: sent_by_daemon(gcs, since, type), timeout, interval=0.1)


def wait_tlog_caught_up(gcs):
    """Until the tlog holds a frame of the daemon's sent after now (its next
    heartbeat): whatever a request made before sent is in the file then."""
    wait_sent_by_daemon(gcs, "HEARTBEAT", time.time())


# --- helpers: vehicle commands through the API -------------------------------------

def error_of(r):
    return r.json().get("error", "")


def arm(gcs, within=5.0):
    """POST /arm, retrying while the vehicle's estimator aligns."""
    deadline = time.monotonic() + within
    while True:
        r = gcs.request("POST", "/arm")
        if r.status == 200:
            assert r.json()["accepted"] is True, r
            gcs.wait_until("armed", lambda: gcs.get("/vehicle")["armed"], 3)
            return r.json()
        assert r.status == 409, r
        assert time.monotonic() < deadline, f"still not armed after {within} s: {r}"
        time.sleep(0.25)  # the estimator's alignment has no message to wait on


def setpoint(gcs, thrust, roll_deg=0.0, pitch_deg=0.0):
    r = gcs.request("POST", "/setpoint", {"roll_deg": roll_deg, "pitch_deg": pitch_deg, "thrust": thrust})
    assert r.status == 200, r
    return r.json()


def wait_vehicle_time(gcs, seconds):
    """Until the vehicle's clock (ATTITUDE time_boot_ms) has advanced by `seconds`."""
    t0 = gcs.get("/attitude")["time_boot_ms"]
    gcs.wait_until(f"{seconds} s on the vehicle's clock",
                   lambda: gcs.get("/attitude")["time_boot_ms"] >= t0 + seconds * 1000, seconds + 5)


def take_off(gcs):
    arm(gcs)
    setpoint(gcs, 0.33)  # climbs clear of the ground
    wait_vehicle_time(gcs, 1.5)
    setpoint(gcs, HOVER_THRUST)


def heartbeat_age(gcs):
    return gcs.get("/vehicle")["heartbeat"]["heartbeat_age_s"]


# --- helpers: records -------------------------------------------------------------

def take_record(gcs, request):
    """POST /records and wait until it is stored; returns its metadata."""
    r = gcs.request("POST", "/records", request)
    assert r.status == 202, r
    rec_id = r.json()["id"]
    listing = gcs.get("/records")
    assert listing["active"] and listing["active"]["id"] == rec_id, listing
    duration = request.get("samples", 1000) * request.get("period_s", 0.01)

    def stored():
        listing = gcs.get("/records")
        return listing["active"] is None and any(m["id"] == rec_id for m in listing["records"])
    gcs.wait_until(f"record {rec_id} stored", stored, duration * 1.5 + 5, interval=0.2)
    return gcs.get(f"/records/{rec_id}")


def record_csv(gcs, rec_id):
    r = gcs.request("GET", f"/records/{rec_id}.csv", token=False)
    assert r.status == 200, r
    assert r.headers["Content-Type"].startswith("text/csv"), r.headers
    header, *_ = r.text.splitlines()
    return header.split(","), list(csv.DictReader(io.StringIO(r.text)))


# --- parameters ------------------------------------------------------------------

def test_a_parameter_put_over_rest_reaches_a_pymavlink_client_on_the_udpin_endpoint(gcs, gcs_mav):
    index = gcs.get("/params/PP_OMEGA_N")["index"]
    mark = gcs_mav.mark()
    r = gcs.request("PUT", "/params/PP_OMEGA_N", {"value": 12})
    assert r.status == 200, r
    assert (r.json()["value"], r.json()["confirmed"]) == (12, True), r
    echo = gcs_mav.wait("PARAM_VALUE", lambda m: m.param_id == "PP_OMEGA_N", since=mark,
                        what="for PP_OMEGA_N through the daemon")
    assert (echo.param_value, echo.param_type, echo.param_index) == (12, REAL32, index)
    assert gcs_mav.param_read("PP_OMEGA_N").param_value == 12  # the vehicle holds it
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 12


def test_get_params_joins_every_vehicle_value_to_the_table_of_fc_sitl(gcs, param_table):
    listing = gcs.get("/params")
    rows = {p["name"]: p for p in listing["params"]}
    assert set(rows) == set(param_table) and listing["count"] == len(param_table)
    for name, p in rows.items():
        t = param_table[name]
        assert {k: p[k] for k in t} == t, f"{name}: the API says {p}, fc-sitl's table {t}"
        assert p["synced"] is True and p["value"] == f32(t["default"]), p  # a fresh vehicle holds the defaults
    assert gcs.get("/params/pp_omega_n")["name"] == "PP_OMEGA_N"
    r = gcs.request("GET", "/params/NO_SUCH_PARAM", token=False)
    assert r.status == 404 and "unknown parameter" in error_of(r), r


BAD_PUTS = [
    ("NaN", "PP_OMEGA_N", "NaN", 422, r"not finite"),
    ("infinity", "PP_OMEGA_N", "inf", 422, r"not finite"),
    ("above_max", "PP_OMEGA_N", 41, 422, r"out of range \[1, 40\]"),
    ("below_min", "PP_OMEGA_N", 0.5, 422, r"out of range \[1, 40\]"),
    ("beyond_float32", "PP_OMEGA_N", 1e300, 422, r"out of range"),
    ("int32_not_an_integer", "CTRL_TYPE", 1.5, 422, r"integer"),
    ("int32_above_max", "CTRL_TYPE", 7, 422, r"out of range \[0, 6\]"),
    ("unknown_name", "NO_SUCH_PARAM", 1, 404, r"unknown parameter 'NO_SUCH_PARAM'"),
    ("string", "PP_OMEGA_N", "12", 422, r"must be a number, got a string"),
    ("boolean", "PP_OMEGA_N", True, 422, r"must be a number, got a boolean"),
    ("null", "PP_OMEGA_N", None, 422, r"must be a number, got null"),
    ("array", "PP_OMEGA_N", [12], 422, r"must be a number, got an array"),
]


@pytest.mark.parametrize("name, value, status, reason", [c[1:] for c in BAD_PUTS], ids=[c[0] for c in BAD_PUTS])
def test_a_refused_parameter_put_answers_its_status_and_reason_and_puts_no_param_set_on_the_wire(
        gcs, gcs_mav, name, value, status, reason):
    t_bad, mark = time.time(), gcs_mav.mark()
    r = gcs.request("PUT", f"/params/{name}", {"value": value})
    assert r.status == status, r
    message = error_of(r)
    assert message.startswith(f"{name}:") and re.search(reason, message), message
    # The router gives the daemon's PARAM_SET to the vehicle only, so a client
    # sees what the vehicle answers to one: a PARAM_VALUE, or a STATUSTEXT for
    # a name it does not know. Watch past the daemon's 1 s retry.
    gcs_mav.pump(1.5)
    heard = [m for m in gcs_mav.received[mark:] if m.get_type() in ("PARAM_SET", "PARAM_VALUE", "STATUSTEXT")]
    assert not heard, f"after the refused PUT the client heard {heard}"
    if name != "NO_SUCH_PARAM":
        assert gcs.get(f"/params/{name}")["value"] == gcs.get(f"/params/{name}")["default"]
    # A good PUT next is seen both ways: the checks above can see a PARAM_SET.
    t_good, mark = time.time(), gcs_mav.mark()
    r = gcs.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
    assert r.status == 200, r
    gcs_mav.wait("PARAM_VALUE", lambda m: m.param_id == "PP_OMEGA_N" and m.param_value == 12.5, since=mark)
    sets = wait_sent_by_daemon(gcs, "PARAM_SET", t_bad)
    early = [m for m in sets if m._timestamp < t_good]
    assert not early, f"the tlog shows a PARAM_SET of the daemon after the refused PUT: {early[0]}"
    assert all((m.param_id, m.param_value) == ("PP_OMEGA_N", 12.5) for m in sets), sets


def test_a_put_the_vehicle_refuses_is_answered_409_with_its_reason(gcs):
    arm(gcs)  # the vehicle keeps its controller while armed
    since = time.time()
    r = gcs.request("PUT", "/params/CTRL_TYPE", {"value": 1})
    assert r.status == 409, r
    told = [t["text"] for t in gcs.get("/vehicle")["status_texts"] if t["time"] >= since]
    assert told and told[0].startswith("CTRL_TYPE: "), f"the vehicle gave no reason: {told}"
    reason = told[0].removeprefix("CTRL_TYPE: ")
    assert "refused" in error_of(r) and reason in error_of(r), f"the vehicle said {told[0]!r}; {r}"
    # The kind comes typed, from the vehicle's PARAM_ERROR, not from the words.
    assert r.json()["refusal"] == "permission-denied" and r.json()["kept"] == 0, r
    assert gcs.get("/params/CTRL_TYPE")["value"] == 0


def test_a_refusal_reaches_a_pymavlink_client_as_param_error_with_its_kind(gcs, gcs_mav, param_table):
    """A damping ratio out of range: the client that asked gets PARAM_ERROR
    (VALUE_OUT_OF_RANGE), then PARAM_VALUE with the value kept."""
    mark = gcs_mav.param_set("PP_ZETA", 50.0, REAL32)
    err = gcs_mav.wait("PARAM_ERROR", lambda m: m.param_id == "PP_ZETA", since=mark)
    assert err.error == mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    assert err.target_system == gcs_mav.mav.srcSystem, "addressed to the client that asked"
    assert err.param_index == param_table["PP_ZETA"]["index"]
    kept = gcs_mav.wait("PARAM_VALUE", lambda m: m.param_id == "PP_ZETA", since=mark)
    assert kept.param_value == pytest.approx(param_table["PP_ZETA"]["default"]), "the vehicle kept its damping ratio"


def test_a_put_the_vehicle_never_confirms_is_answered_504(start_gcs):
    """A stand-in vehicle that sends heartbeats and ignores everything else."""
    fake = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    port = fake.port.getsockname()[1]
    try:
        g = start_gcs(link=f"udp:127.0.0.1:{port}", wait_vehicle=False)
        # The daemon's heartbeat tells the stand-in where to answer.
        assert fake.recv_match(type="HEARTBEAT", blocking=True, timeout=3), "no heartbeat from the daemon"

        def beat():
            fake.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0,
                                    mavlink.MAV_STATE_STANDBY)
            return g.get("/vehicle")["connected"]
        g.wait_until("connected to the stand-in", beat, 5, interval=0.2)
        started = time.monotonic()
        r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12})
        assert r.status == 504, r
        assert "did not confirm" in error_of(r), r
        assert time.monotonic() - started >= 1.0, "answered 504 without waiting for the vehicle"
        sets = []
        while (m := fake.recv_match(type="PARAM_SET", blocking=True, timeout=0.2)) is not None:
            sets.append(m)
        assert sets and all((m.param_id, m.param_value) == ("PP_OMEGA_N", 12) for m in sets), sets
    finally:
        fake.close()


def test_params_export_is_a_qgroundcontrol_file_and_import_of_one_bad_line_sends_nothing(gcs, gcs_mav):
    r = gcs.request("GET", "/params.params", token=False)
    assert r.status == 200 and r.headers["Content-Type"].startswith("text/plain"), r
    rows = [line.split("\t") for line in r.text.splitlines() if line and not line.startswith("#")]
    table = {row[2]: row for row in rows}
    assert len(table) == gcs.get("/params")["count"]
    assert table["PP_OMEGA_N"][:2] == ["1", "1"] and float(table["PP_OMEGA_N"][3]) == 10
    assert table["PP_OMEGA_N"][4] == str(REAL32)

    t_bad, mark = time.time(), gcs_mav.mark()
    bad = "1\t1\tPP_OMEGA_N\t12.5\t9\n1\t1\tPP_ZETA\t99\t9\n"
    r = gcs.request("POST", "/params/import", bad)
    assert r.status == 422, r
    assert "nothing imported" in error_of(r) and "line 2" in error_of(r) and "PP_ZETA" in error_of(r), r
    gcs_mav.assert_absent("PARAM_VALUE", 1.5, since=mark)
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 10

    t_good = time.time()
    r = gcs.request("POST", "/params/import", "1\t1\tPP_OMEGA_N\t12.5\t9\n1\t1\tPP_ZETA\t0.7\t9\n")
    assert r.status == 200, r
    assert r.json()["status"] == "ok" and not r.json()["failed"], r
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 12.5 and gcs.get("/params/PP_ZETA")["value"] == f32(0.7)
    # Both PARAM_SETs reach the tlog, written as they go out: wait for the second too.
    sets = gcs.wait_until("both PARAM_SETs of the import in the tlog", lambda: (
        lambda got: got if {m.param_id for m in got} >= {"PP_OMEGA_N", "PP_ZETA"} else None)(
        sent_by_daemon(gcs, t_bad, "PARAM_SET")), 3.0, interval=0.1)
    assert all(m._timestamp >= t_good for m in sets), "the refused import sent a PARAM_SET"
    assert {m.param_id for m in sets} == {"PP_OMEGA_N", "PP_ZETA"}


# --- records ---------------------------------------------------------------------

def test_a_1000_sample_record_has_one_row_every_10_ms_of_vehicle_time_taken_from_the_vehicles_attitude(gcs):
    meta = take_record(gcs, {"samples": 1000, "period_s": 0.01})
    assert meta["period_s"] == 0.01 and meta["samples_requested"] == 1000
    assert isinstance(meta["start_time_boot_ms"], int) and meta["start_time_boot_ms"] > 0, meta
    columns, rows = record_csv(gcs, meta["id"])
    assert columns[0] == "time_s" and columns == meta["columns"]
    assert "roll_rad" in columns and "p_rad_s" in columns  # units in the names
    missing = sum(g["missing"] for g in meta["gaps"])
    assert meta["sample_count"] == len(rows) and len(rows) + missing == 1000, (len(rows), meta["gaps"])
    # Row k is grid point k; the grid points of reported gaps are absent, and nothing else is.
    gap_points = {k for g in meta["gaps"] for k in range(g["from_index"], g["to_index"] + 1)}
    times = [float(r["time_s"]) for r in rows]
    points = [round(t / 0.01) for t in times]
    assert points == [k for k in range(1000) if k not in gap_points]
    steps = [(b - a, j - i) for (a, i), (b, j) in zip(zip(times, points), zip(times[1:], points[1:]))]
    assert all(abs(dt - 0.01 * dk) < 1e-9 for dt, dk in steps), "time_s is not on the 10 ms grid"
    assert all(abs(dt - 0.010) < 1e-9 for dt, dk in steps if dk == 1)
    # Vehicle time: row k is the ATTITUDE the vehicle stamped start + 10 k ms.
    last = meta["start_time_boot_ms"] + 10 * points[-1]

    def attitude_in_tlog():
        by_time = {m.time_boot_ms: m for m in tlog_messages(gcs.tlog_path(), "ATTITUDE") if m.get_srcSystem() == 1}
        return by_time if last in by_time else None
    attitude = gcs.wait_until("the record's last ATTITUDE in the tlog", attitude_in_tlog, 3, interval=0.2)
    for row, k in zip(rows, points):
        a = attitude.get(meta["start_time_boot_ms"] + 10 * k)
        assert a is not None, f"no ATTITUDE at time_boot_ms {meta['start_time_boot_ms'] + 10 * k} in the tlog"
        assert (float(row["roll_rad"]), float(row["pitch_rad"]), float(row["yaw_rad"])) == (a.roll, a.pitch, a.yaw), \
            f"row at {row['time_s']} s is not the vehicle's ATTITUDE of that time"


# A record's step metrics against the design's own prediction, with the
# bounds that fc/tests/step_prediction.rs shows a loop gain off by 1.5 (either
# way) breaks on pole placement: rise within 25 %, overshoot within 2 points,
# settling within 0.25 s.
RISE_REL, OVERSHOOT_PTS, SETTLING_S = 0.25, 2.0, 0.25


def predicted_step(controller, axis="roll"):
    """`fc-sitl design --json`'s predicted 10 deg step of one axis: the design
    model with the motors' lag, no code of the flight path."""
    out = subprocess.run([fc_sitl_path(), "design", "--controller", controller, "--json"],
                         capture_output=True, text=True, timeout=60, check=True)
    axes = {a["axis"]: a for a in json.loads(out.stdout)["axes"]}
    return axes[axis]["predicted_step"]


def assert_flies_as_predicted(metrics, predicted):
    assert abs(metrics["rise_time_s"] - predicted["rise_time_s"]) <= RISE_REL * predicted["rise_time_s"], \
        (metrics, predicted)
    assert abs(metrics["overshoot_pct"] - predicted["overshoot_pct"]) <= OVERSHOOT_PTS, (metrics, predicted)
    assert abs(metrics["settling_time_s"] - predicted["settling_time_s"]) <= SETTLING_S, (metrics, predicted)


def test_a_roll_step_record_in_flight_rises_as_its_design_predicts_and_its_csv_shows_the_vehicle_at_10_deg(gcs):
    take_off(gcs)
    meta = take_record(gcs, {"samples": 1000, "period_s": 0.01, "step": {"axis": "roll", "deg": 10}})
    metrics = meta["metrics"]
    assert meta["controller"] == "pole-placement" and "PP_OMEGA_N" in meta["gains"], meta
    assert metrics["axis"] == "roll", metrics
    assert_flies_as_predicted(metrics, predicted_step("pole-placement"))
    at = meta["step"]["at_s"]
    _, rows = record_csv(gcs, meta["id"])
    # An empty cell is unknown: no ATTITUDE_TARGET had come yet when the record began.
    roll = [(float(r["time_s"]), float(r["roll_rad"]), float(r["roll_sp_rad"] or "nan")) for r in rows]
    before = [r for t, r, _ in roll if t < at - 0.05]
    assert before and max(abs(r) for r in before) < 0.02, "not level before the step"
    settled = [(t, r) for t, r, _ in roll if t >= at + 1.0]
    assert settled[-1][0] >= 9.9
    worst = max(settled, key=lambda s: abs(s[1] - TEN_DEG))
    assert abs(worst[1] - TEN_DEG) <= 0.02, f"roll {worst[1]:.4f} rad at {worst[0]} s, not 0.1745 +- 0.02"
    # The setpoint column shows the step the daemon flew.
    assert all(abs(sp) < 1e-3 for t, _, sp in roll if t < at - 0.1 and not math.isnan(sp))
    assert all(abs(sp - TEN_DEG) < 1e-3 for t, _, sp in roll if t > at + 0.1)
    r = gcs.request("POST", "/kill")
    assert r.status == 200 and r.json()["accepted"], r


def test_records_are_listed_downloadable_as_json_and_csv_and_deleted(gcs):
    meta = take_record(gcs, {"samples": 50})
    assert meta["sample_count"] + sum(g["missing"] for g in meta["gaps"]) == 50
    listed = gcs.get("/records")["records"]
    assert [m["id"] for m in listed] == [meta["id"]]
    r = gcs.request("GET", f"/records/{meta['id']}.json", token=False)
    assert r.status == 200 and r.json() == meta, r
    assert gcs.request("DELETE", f"/records/{meta['id']}", token=False).status == 401
    r = gcs.request("DELETE", f"/records/{meta['id']}")
    assert r.status == 200, r
    for suffix in ("", ".csv", ".json"):
        assert gcs.request("GET", f"/records/{meta['id']}{suffix}", token=False).status == 404
    assert gcs.get("/records")["records"] == []


def test_a_step_record_on_the_ground_is_refused_409(gcs):
    r = gcs.request("POST", "/records", {"samples": 100, "step": {"axis": "roll", "deg": 10}})
    assert r.status == 409 and "armed" in error_of(r), r
    assert gcs.get("/records") == {"active": None, "records": []}


# --- commands ----------------------------------------------------------------------

def test_arm_setpoint_and_kill_over_rest_are_answered_by_the_vehicle(gcs):
    acked = arm(gcs)
    assert acked["result"] == "MAV_RESULT_ACCEPTED", acked
    shown = setpoint(gcs, 0.33)
    assert shown["accepted"] and abs(shown["attitude_target"]["thrust"] - 0.33) < 1e-3, shown
    wait_vehicle_time(gcs, 1.0)
    shown = setpoint(gcs, HOVER_THRUST, roll_deg=5)
    assert abs(shown["attitude_target"]["roll_deg"] - 5) < 0.01, shown
    assert abs(gcs.get("/attitude")["setpoint"]["roll_deg"] - 5) < 0.01
    r = gcs.request("POST", "/kill")  # in flight: force disarm
    assert r.status == 200 and r.json()["accepted"], r
    gcs.wait_until("disarmed", lambda: not gcs.get("/vehicle")["armed"], 3)


def test_an_api_setpoint_is_held_as_a_stream_and_released_by_a_kill(gcs):
    # The vehicle fails safe COM_OF_LOSS_T (1 s) after its last setpoint: the
    # daemon streams the one it was given, so the vehicle flies on it.
    arm(gcs)
    setpoint(gcs, 0.33)
    since = time.time()
    wait_vehicle_time(gcs, 1.0)
    setpoint(gcs, HOVER_THRUST, roll_deg=5)
    wait_vehicle_time(gcs, 3.0)
    texts = [t["text"] for t in gcs.get("/vehicle")["status_texts"] if t["time"] >= since]
    assert not [t for t in texts if "Failsafe" in t], f"the held setpoint lapsed: {texts}"
    att = gcs.get("/attitude")
    assert abs(att["setpoint"]["roll_deg"] - 5) < 0.01 and abs(att["roll_deg"] - 5) < 1.5, att
    assert gcs.get("/vehicle")["armed"]
    r = gcs.request("POST", "/kill")
    assert r.status == 200, r
    gcs.wait_until("disarmed", lambda: not gcs.get("/vehicle")["armed"], 3)
    # Released: armed again, nothing is streamed, so nothing holds the thrust up.
    arm(gcs)
    wait_vehicle_time(gcs, 0.5)
    assert gcs.get("/attitude")["setpoint"]["thrust"] < 0.1, gcs.get("/attitude")
    gcs.request("POST", "/kill")


def test_a_disarm_the_vehicle_refuses_in_flight_is_answered_409_with_the_vehicles_reason(gcs):
    take_off(gcs)
    since = time.time()
    r = gcs.request("POST", "/disarm")  # thrust is not low: the vehicle refuses and says why
    assert r.status == 409, r
    told = gcs.wait_until("the vehicle's STATUSTEXT", lambda: [
        t["text"] for t in gcs.get("/vehicle")["status_texts"] if t["time"] >= since], 3)
    assert "MAV_RESULT_DENIED" in r.text, r
    assert told[0] in error_of(r), f"409 names another reason than the vehicle's {told[0]!r}: {r}"
    assert gcs.get("/vehicle")["armed"]


@pytest.mark.parametrize("body, says", [
    ({"thrust": 1.5}, "thrust"), ({"thrust": -0.1}, "thrust"), ({"roll_deg": 90, "thrust": 0.3}, "roll_deg"),
    ({"pitch_deg": -81, "thrust": 0.3}, "pitch_deg"), ({"yaw_deg": 400, "thrust": 0.3}, "yaw_deg"),
], ids=["thrust_above_1", "thrust_below_0", "roll_beyond_80", "pitch_beyond_80", "yaw_beyond_360"])
def test_a_setpoint_out_of_range_is_refused_422_and_not_sent(gcs, body, says):
    since = time.time()
    r = gcs.request("POST", "/setpoint", body)
    assert r.status == 422 and says in error_of(r), r
    wait_tlog_caught_up(gcs)
    assert not sent_by_daemon(gcs, since, "SET_ATTITUDE_TARGET")


# --- the telemetry log ---------------------------------------------------------------

def run_mavlogdump(*args):
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}  # as a user runs it
    exe = Path(sys.executable).with_name("mavlogdump.py")
    out = subprocess.run([sys.executable, str(exe), *args], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, f"mavlogdump.py {' '.join(args)} exited {out.returncode}:\n{out.stderr[-2000:]}"
    return out.stdout.splitlines()


def test_the_session_tlog_reads_in_mavlogdump_with_attitude_at_100_hz_and_heartbeats_at_1_hz(gcs, tmp_path):
    gcs.wait_until("5 vehicle heartbeats", lambda: any(
        m["system_id"] == 1 and m["count"] >= 5 for m in gcs.get("/messages/HEARTBEAT")["messages"]), 10)
    data = gcs.tlog_path().read_bytes()  # the log grows: read one snapshot of it
    records = tlog_records(data)
    tlog = tmp_path / "snapshot.tlog"
    tlog.write_bytes(data[:sum(8 + len(frame) for _, frame in records)])
    span = (records[-1][0] - records[0][0]) / 1e6
    attitude = run_mavlogdump("--types", "ATTITUDE", str(tlog))
    assert attitude and all(" ATTITUDE {" in line for line in attitude), attitude[:3]
    in_records = sum(1 for _, f in records if f[0] == 0xFD and f[7:10] == b"\x1e\x00\x00")  # id 30
    assert len(attitude) == in_records, "mavlogdump did not read every ATTITUDE frame"
    assert 0.9 <= len(attitude) / span / 100 <= 1.1, f"{len(attitude)} ATTITUDE in {span:.2f} s"
    beats = {}
    for line in run_mavlogdump("--types", "HEARTBEAT", "--show-source", str(tlog)):
        m = re.search(r"srcSystem=(\d+)", line)
        assert " HEARTBEAT {" in line and m, line
        beats[int(m[1])] = beats.get(int(m[1]), 0) + 1
    assert set(beats) == {1, GCS_SYSTEM}, beats
    for system, n in beats.items():
        assert abs(n - span) <= 1.5, f"{n} HEARTBEAT from system {system} in {span:.2f} s"


def test_the_tlog_is_big_endian_microsecond_times_each_followed_by_one_whole_frame(gcs):
    records = gcs.wait_until("200 records in the tlog",
                             lambda: len(r := tlog_records(gcs.tlog_path().read_bytes())) >= 200 and r, 5)
    started, now = gcs.started_at, time.time()
    stamps = [us / 1e6 for us, _ in records]
    assert started - 1 <= stamps[0] and stamps[-1] <= now + 1, (started, stamps[0], stamps[-1], now)
    back = [(i, round((stamps[i - 1] - stamps[i]) * 1e6), records[i - 1][1][5], records[i][1][5])
            for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert not back, f"record times go backwards (record, by us, previous and this frame's system): {back[:5]}"
    parser = mavlink.MAVLink(None)
    for us, frame in records:
        msgs = parser.parse_buffer(frame)
        assert msgs and len(msgs) == 1 and msgs[0].get_type() != "BAD_DATA", f"record at {us}: {frame.hex()}"
    assert parser.total_receive_errors == 0


# --- links -----------------------------------------------------------------------------

def test_over_a_serial_cable_the_vehicle_is_seen_set_and_found_again_when_the_device_returns(
        socat, serial_sitl, start_gcs, gcs_client):
    g = start_gcs(link=f"serial:{socat.b}:115200")
    pid = g.proc.pid
    vehicle = g.get("/vehicle")
    assert vehicle["connected"] and vehicle["link"] == f"serial:{socat.b}:115200", vehicle
    assert vehicle["heartbeat"]["system_id"] == 1 and vehicle["heartbeat"]["heartbeat_age_s"] < 1.5
    assert g.get("/attitude")["time_boot_ms"] > 0
    link = g.get("/link")
    assert link["endpoints"][0]["connected"] and link["rx_frames"] > 0 and link["crc_errors"] == 0, link
    r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})
    assert r.status == 200 and r.json()["confirmed"], r
    mav = gcs_client(g)
    before = mav.wait("ATTITUDE", timeout=3).time_boot_ms

    socat.stop()  # the cable is pulled: the device disappears
    g.wait_until("the serial endpoint down", lambda: not g.get("/link")["endpoints"][0]["connected"], 3)
    serial_sitl.stop()  # its end died with the pty
    mark = g.mark()
    socat.start()
    serial_sitl.start()
    g.wait_line(r"serial .* open", timeout=3, since=mark)
    back = mav.wait("ATTITUDE", lambda m: m.time_boot_ms < before, timeout=5, what="from the vehicle behind the new pty")
    # On the vehicle's clock (it booted with the new pty): the daemon reopened
    # the device and data flowed within 2 s, however late this process looked.
    assert back.time_boot_ms <= 2000, f"data flowed again {back.time_boot_ms} ms after the vehicle behind the pty booted"
    assert g.get("/link")["endpoints"][0]["connected"]
    r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 13})
    assert r.status == 200 and r.json()["confirmed"], r
    assert g.proc.pid == pid and g.state() == "running"


def test_the_daemon_recovers_by_itself_when_its_vehicle_is_killed_and_restarted(sitl, start_gcs, gcs_client):
    g = start_gcs(link=f"udp:127.0.0.1:{sitl.port}")
    r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 12.5})  # kept in the vehicle's param file
    assert r.status == 200, r
    mav = gcs_client(g)
    mav.wait("ATTITUDE", timeout=3)
    sitl.stop(kill=True)
    mav.pump(0.1)
    last = mav.messages("ATTITUDE")[-1].time_boot_ms
    age = g.wait_until("a heartbeat older than 2 s", lambda: (a := heartbeat_age(g)) > 2 and a, 5)
    g.wait_until("the heartbeat age growing", lambda: heartbeat_age(g) > age + 0.5, 3)
    mark = mav.mark()
    sitl.start()
    mav.wait("ATTITUDE", lambda m: m.time_boot_ms < last, timeout=5, since=mark, what="from the restarted vehicle")
    g.wait_until("a fresh heartbeat", lambda: heartbeat_age(g) < 1.5, 5)
    assert g.get("/attitude")["time_boot_ms"] < last
    assert mav.param_read("PP_OMEGA_N").param_value == 12.5  # answered by the restarted vehicle
    assert g.get("/params/PP_OMEGA_N")["value"] == 12.5
    mark = mav.mark()
    r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 13})
    assert r.status == 200 and r.json()["confirmed"], r
    mav.wait("PARAM_VALUE", lambda m: m.param_id == "PP_OMEGA_N" and m.param_value == 13, since=mark)


# --- MAVSDK ----------------------------------------------------------------------------

async def first(stream, pred=lambda x: True):
    async for x in stream:
        if pred(x):
            return x


@asynccontextmanager
async def native_mavsdk(port):
    """mavsdk 4.x: the C++ library in this process, no server."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        # udpout: MAVSDK sends first (its heartbeat), so the udpin endpoint learns it.
        await asyncio.wait_for(sdk.add_any_connection(f"udpout://127.0.0.1:{port}"), 5)
        system = await asyncio.wait_for(sdk.first_autopilot(timeout_s=10), 12)
        assert system is not None, "MAVSDK found no autopilot behind the daemon"
        telemetry, param, action = TelemetryAsync(system), ParamAsync(system), ActionAsync(system)
        yield SimpleNamespace(
            attitude=lambda: first(telemetry.subscribe_attitude_euler()),
            armed=lambda want: first(telemetry.subscribe_armed(), lambda a: a == want),
            get_param=param.get_param_float, set_param=param.set_param_float,
            arm=action.arm, disarm=action.disarm)


@asynccontextmanager
async def grpc_mavsdk(server):
    """mavsdk-grpc: the Python API of mavsdk_server, which the fixture runs."""
    from mavsdk_grpc import System

    drone = System(mavsdk_server_address="127.0.0.1", port=server.grpc_port)
    await asyncio.wait_for(drone.connect(), 10)
    await asyncio.wait_for(first(drone.core.connection_state(), lambda s: s.is_connected), 10)
    yield SimpleNamespace(
        attitude=lambda: first(drone.telemetry.attitude_euler()),
        armed=lambda want: first(drone.telemetry.armed(), lambda a: a == want),
        get_param=drone.param.get_param_float, set_param=drone.param.set_param_float,
        arm=drone.action.arm, disarm=drone.action.disarm)


async def mavsdk_session(sdk, gcs):
    bounded = lambda coro, s=10: asyncio.wait_for(coro, s)  # noqa: E731
    att = await bounded(sdk.attitude())
    assert abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5, att  # on the ground
    daemon = await asyncio.to_thread(gcs.get, "/attitude")
    assert abs(att.roll_deg - daemon["roll_deg"]) < 2 and abs(att.pitch_deg - daemon["pitch_deg"]) < 2
    assert await bounded(sdk.get_param("PP_OMEGA_N")) == 10
    await bounded(sdk.set_param("PP_OMEGA_N", 12.5))
    assert await bounded(sdk.get_param("PP_OMEGA_N")) == 12.5
    await asyncio.to_thread(gcs.wait_until, "the daemon's cache showing MAVSDK's value",
                            lambda: gcs.get("/params/PP_OMEGA_N")["value"] == 12.5, 2)
    deadline = time.monotonic() + 5  # the estimator aligns first
    while True:
        try:
            await bounded(sdk.arm())
            break
        except Exception as e:
            if type(e).__name__ != "ActionError" or time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.25)
    await bounded(sdk.armed(True), 3)
    assert (await asyncio.to_thread(gcs.get, "/vehicle"))["armed"]
    await bounded(sdk.disarm())
    await bounded(sdk.armed(False), 3)


def test_mavsdk_native_through_the_udpin_endpoint_reads_attitude_sets_a_parameter_and_arms(gcs):
    async def main():
        async with native_mavsdk(gcs.udpin_ports[0]) as sdk:
            await mavsdk_session(sdk, gcs)
    asyncio.run(asyncio.wait_for(main(), 60))


def test_mavsdk_server_through_the_udpin_endpoint_reads_attitude_sets_a_parameter_and_arms(gcs, mavsdk_server):
    async def main():
        async with grpc_mavsdk(mavsdk_server) as sdk:
            await mavsdk_session(sdk, gcs)
    asyncio.run(asyncio.wait_for(main(), 60))


# --- the HTTP API ------------------------------------------------------------------------

WRITES = [
    ("PUT", "/params/PP_OMEGA_N", {"value": 12}),
    ("POST", "/params/import", "1\t1\tPP_OMEGA_N\t12\t9\n"),
    ("POST", "/arm", None),
    ("POST", "/disarm", None),
    ("POST", "/kill", None),
    ("POST", "/setpoint", {"thrust": 0.1}),
    ("POST", "/records", {"samples": 10}),
    ("DELETE", "/records/rec-none", None),
]


def test_writes_need_the_bearer_token_from_the_private_token_file_and_without_it_get_401_and_do_nothing(gcs):
    token_file = gcs.data_dir / "api-token"
    assert token_file.stat().st_mode & 0o777 == 0o600
    assert len(gcs.token) >= 16 and gcs.token.isascii() and gcs.token.isprintable()
    since = time.time()
    for method, path, body in WRITES:
        for token in (False, "wrong-token-123", gcs.token + "x"):
            r = gcs.request(method, path, body, token=token)
            assert r.status == 401, f"{method} {path} with token {token!r}: {r}"
            assert "Authorization: Bearer" in error_of(r), r
        r = gcs.request(method, path, body, token=False, headers={"Authorization": f"Basic {gcs.token}"})
        assert r.status == 401, f"{method} {path} with Basic: {r}"
    assert gcs.request("GET", "/vehicle", token=False).status == 200  # reads are open
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 10
    assert gcs.get("/records") == {"active": None, "records": []}
    assert not gcs.get("/vehicle")["armed"]
    wait_tlog_caught_up(gcs)
    sent = {m.get_type() for m in sent_by_daemon(gcs, since)}
    assert sent == {"HEARTBEAT"}, f"refused requests put {sent - {'HEARTBEAT'}} on the wire"


def test_a_write_naming_another_origin_is_refused_403_even_with_the_token(gcs):
    since = time.time()
    for origin in ("http://evil.example", f"http://127.0.0.1:{gcs.http_port + 1}", "null",
                   f"https://attacker.test/?{gcs.http_port}"):
        r = gcs.request("PUT", "/params/PP_OMEGA_N", {"value": 12}, headers={"Origin": origin})
        assert r.status == 403 and "cross-origin" in error_of(r), f"Origin {origin}: {r}"
        r = gcs.request("POST", "/arm", headers={"Origin": origin})
        assert r.status == 403, f"Origin {origin}: {r}"
    assert gcs.request("GET", "/vehicle", token=False, headers={"Origin": "http://evil.example"}).status == 200
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 10
    wait_tlog_caught_up(gcs)
    assert {m.get_type() for m in sent_by_daemon(gcs, since)} == {"HEARTBEAT"}
    r = gcs.request("PUT", "/params/PP_OMEGA_N", {"value": 12}, headers={"Origin": gcs.url})  # its own page
    assert r.status == 200, r


def test_a_body_over_256_kib_is_refused_413_and_one_of_exactly_256_kib_is_taken(gcs):
    exact = b'{"value": 12.5}'.ljust(BODY_LIMIT, b" ")  # JSON allows the trailing blanks
    r = gcs.request("PUT", "/params/PP_OMEGA_N", exact + b" ")
    assert r.status == 413, r
    r = gcs.request("POST", "/params/import", b"#" * (BODY_LIMIT + 1))
    assert r.status == 413, r
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 10
    r = gcs.request("PUT", "/params/PP_OMEGA_N", exact)
    assert r.status == 200 and r.json()["value"] == 12.5, r


@pytest.mark.parametrize("method, path, body, says", [
    ("PUT", "/params/PP_OMEGA_N", '{"value": 12', "EOF"),
    ("PUT", "/params/PP_OMEGA_N", '{"value": NaN}', "expected value"),
    ("PUT", "/params/PP_OMEGA_N", "value=12", "expected value"),
    ("PUT", "/params/PP_OMEGA_N", '{"valeu": 12}', "unknown field `valeu`"),
    ("POST", "/setpoint", '{"thrust": 0.3, "roll": 5}', "unknown field `roll`"),
    ("POST", "/records", '{"samples": "many"}', "invalid type"),
], ids=["truncated", "nan_literal", "form_encoded", "misspelt_field", "unknown_setpoint_field", "wrong_field_type"])
def test_a_body_that_is_not_the_json_asked_for_is_refused_400_naming_the_fault(gcs, method, path, body, says):
    r = gcs.request(method, path, body)
    assert r.status == 400, r
    assert error_of(r).startswith("bad JSON body") and says in error_of(r), r


def test_openapi_json_is_an_openapi_3_1_document_of_every_route(gcs):
    doc = gcs.get("/openapi.json")
    assert doc["openapi"].startswith("3.1") and doc["info"]["title"], doc.get("info")
    routes = {
        "/vehicle": {"get"}, "/messages": {"get"}, "/messages/{name}": {"get"}, "/attitude": {"get"},
        "/link": {"get"}, "/stream": {"get"}, "/params": {"get"}, "/params/{name}": {"get", "put"},
        "/params.params": {"get"}, "/params/import": {"post"}, "/setpoint": {"post"}, "/arm": {"post"},
        "/disarm": {"post"}, "/kill": {"post"}, "/records": {"get", "post"}, "/records/{id}": {"get", "delete"},
        "/records/{id}/cancel": {"post"}, "/records/{id}/identify": {"post"}, "/openapi.json": {"get"},
    }
    methods = {"get", "put", "post", "delete", "patch"}
    paths = {p: {k for k in ops if k in methods} for p, ops in doc["paths"].items()}
    assert paths == {f"/api/v1{p}": ms for p, ms in routes.items()}
    assert doc["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    for p, ops in doc["paths"].items():
        for method in ops.keys() & methods - {"get"}:
            assert ops[method].get("security") == [{"bearer": []}], f"{method.upper()} {p} is not marked as needing the token"


def test_the_websocket_stream_filtered_to_attitude_delivers_only_attitude_at_100_hz(gcs):
    query = urllib.parse.urlencode({"filter": "^ATTITUDE$"})
    ws = websocket.create_connection(f"ws://127.0.0.1:{gcs.http_port}/api/v1/stream?{query}", timeout=3)
    try:
        got = [json.loads(ws.recv())]  # the stream is running
        start = time.monotonic()
        while time.monotonic() - start < 2.0:
            got.append(json.loads(ws.recv()))
        elapsed = time.monotonic() - start
    finally:
        ws.close()
    names = {m.get("name") for m in got}
    assert names == {"ATTITUDE"}, f"stream carried {names - {'ATTITUDE'}}: {[m for m in got if m.get('name') != 'ATTITUDE'][:3]}"
    assert all(m["system_id"] == 1 and m["message"]["type"] == "ATTITUDE" for m in got), got[0]
    stamps = [m["message"]["time_boot_ms"] for m in got]
    # On the vehicle's clock: every 10 ms sample's ATTITUDE, whatever the machine's load.
    rate = (len(got) - 1) / ((stamps[-1] - stamps[0]) / 1000)
    assert 99 <= rate <= 101, f"ATTITUDE at {rate:.1f} Hz of vehicle time over the WebSocket (over {elapsed:.2f} s)"
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert min(steps) > 0 and max(steps) <= 20, f"the WebSocket stream repeated or lost samples: steps {set(steps)} ms"


def test_without_an_upgrade_the_stream_is_server_sent_events_of_the_filtered_messages(gcs):
    conn = http.client.HTTPConnection("127.0.0.1", gcs.http_port, timeout=3)
    try:
        conn.request("GET", "/api/v1/stream?" + urllib.parse.urlencode({"filter": "^(HEARTBEAT|SYS_STATUS)$"}))
        r = conn.getresponse()
        assert r.status == 200 and r.headers["Content-Type"].startswith("text/event-stream"), r.headers
        events, event = [], {}
        while len(events) < 4:
            line = r.readline().decode().rstrip("\n")
            if not line:
                if "data" in event:
                    events.append(event)
                event = {}
            elif not line.startswith(":"):
                key, _, value = line.partition(":")
                event[key] = value.strip()
    finally:
        conn.close()
    for e in events:
        data = json.loads(e["data"])
        assert e["event"] == data["name"] and data["name"] in ("HEARTBEAT", "SYS_STATUS"), e
    assert {json.loads(e["data"])["system_id"] for e in events} <= {1, GCS_SYSTEM}


def test_bad_filter_regex_is_refused_400(gcs):
    r = gcs.request("GET", "/stream?" + urllib.parse.urlencode({"filter": "(ATTITUDE"}), token=False)
    assert r.status == 400 and "regex" in error_of(r), r


def test_messages_and_link_report_the_streams_and_per_endpoint_counters(gcs, gcs_mav):
    gcs_mav.wait("ATTITUDE", timeout=3)
    att = gcs.get("/messages/ATTITUDE")["messages"]
    assert len(att) == 1 and att[0]["system_id"] == 1 and att[0]["count"] > 0, att
    assert 90 <= att[0]["rate_hz"] <= 110, att[0]
    assert att[0]["latest"]["type"] == "ATTITUDE"
    assert gcs.request("GET", "/messages/NO_SUCH_MESSAGE", token=False).status == 404
    names = {m["name"] for m in gcs.get("/messages")["messages"]}
    assert {"HEARTBEAT", "ATTITUDE", "SYS_STATUS"} <= names, names
    link = gcs.get("/link")
    vehicle, client = link["endpoints"]
    assert client["name"] == f"udpin:127.0.0.1:{gcs.udpin_ports[0]}"
    assert vehicle["rx_frames"] > 0 and vehicle["tx_frames"] > 0 and vehicle["crc_errors"] == 0
    assert client["rx_frames"] > 0 and client["tx_frames"] > 0  # the client's heartbeats, and what it is sent
    assert link["sequence_gaps"] == 0 and link["crc_errors"] == 0, link


# --- the router and the token ------------------------------------------------------------

def test_the_router_gives_a_clients_frames_to_the_others_never_back_and_a_targeted_reply_only_to_its_sender(
        start_gcs, gcs_client):
    g = start_gcs(clients=2)
    a = gcs_client(g, 0, source_system=255)
    b = gcs_client(g, 1, source_system=200)
    a.pump(1.5)
    b.pump(0.1)
    from_a = lambda link: [m for m in link.received if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 255]  # noqa: E731
    assert from_a(b), "client B never got client A's heartbeats"
    assert not from_a(a), "client A got its own heartbeats back"
    assert [m for m in a.received if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == GCS_SYSTEM], \
        "the daemon's own heartbeat does not reach its clients"
    mark_b = b.mark()
    ack = a.command(31000)  # an unknown command: the vehicle acks it, addressed to A
    assert (ack.result, ack.target_system) == (mavlink.MAV_RESULT_UNSUPPORTED, 255), ack
    b.pump(1.0)
    assert not [m for m in b.received[mark_b:] if m.get_type() == "COMMAND_ACK"], "B got the ack addressed to A"
    assert b.messages("ATTITUDE", since=mark_b), "B stopped hearing the vehicle"


def test_a_udpin_peer_silent_for_10_s_is_forgotten(gcs, gcs_client):
    mav = gcs_client(gcs, heartbeat=False)  # made itself known with a PARAM_REQUEST_READ
    for _ in range(3):  # established (3 frames): it keeps the full 10 s
        mav.send(mav.mav.param_request_read_encode(1, 1, b"PP_ZETA", -1))
    mark = mav.mark()
    mav.pump(11.5)
    # On the vehicle's clock, which a busy test process does not delay: from
    # the first ATTITUDE after the client fell silent to the last it got.
    heard = [m.time_boot_ms for m in mav.messages("ATTITUDE", since=mark)]
    silent_for = (heard[-1] - heard[0]) / 1000 if heard else None
    assert heard and 9.0 <= silent_for <= 10.5, f"the last ATTITUDE came {silent_for} s after the client fell silent"


def test_a_udpin_peer_that_sent_one_frame_is_forgotten_after_its_probation(gcs, gcs_client):
    mav = gcs_client(gcs, heartbeat=False)
    mark = mav.mark()
    mav.pump(4.0)
    heard = [m.time_boot_ms for m in mav.messages("ATTITUDE", since=mark)]
    assert heard and (heard[-1] - heard[0]) / 1000 <= 2.0, \
        f"a one-frame peer still heard the stream {(heard[-1] - heard[0]) / 1000:.2f} s later (vehicle clock)"


def test_a_given_token_is_the_one_the_api_wants_and_is_not_written_to_the_data_dir(start_gcs):
    g = start_gcs(token="given-token-1234")
    assert not (g.data_dir / "api-token").exists()
    assert g.request("PUT", "/params/PP_OMEGA_N", {"value": 12}).status == 200
    r = g.request("PUT", "/params/PP_OMEGA_N", {"value": 13}, token="some-other-token")
    assert r.status == 401, r


def test_a_too_short_token_stops_the_daemon_at_start_with_a_reason(gcs_exe, tmp_path):
    out = subprocess.run([gcs_exe, "--data-dir", str(tmp_path / "d"), "--http", "127.0.0.1:0", "--no-default-endpoints",
                          "--token", "short"], stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=10)
    assert out.returncode != 0 and "--token" in out.stderr, (out.returncode, out.stderr)


def test_the_generated_token_is_kept_across_restarts(start_gcs):
    first_run = start_gcs(wait_vehicle=False)
    first_run.stop()
    again = start_gcs(wait_vehicle=False, data_dir=first_run.data_dir)
    assert again.token == first_run.token
    assert not [line for _, line in again.lines if "API token" in line], "a kept token was printed again"


def _children_named(pid, name):
    """The pids of `pid`'s children whose command is `name`."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        comm = stat[stat.index("(") + 1:stat.rindex(")")]
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        if ppid == pid and comm == name:
            found.append(int(entry.name))
    return found


def _wait_gone(pid, timeout=5.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
        except OSError:
            return True
        if state == "Z":  # exited, waiting for its parent (init) to reap it
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("how", ["ctrl-c", "sigkill"])
def test_the_built_in_vehicle_is_a_separate_process_that_stops_with_the_station(start_gcs, how):
    g = start_gcs()  # waits until the vehicle's heartbeats arrive through the link
    children = _children_named(g.proc.pid, "fc-sitl")
    assert len(children) == 1, f"the vehicle runs as fc-sitl beside gcs: {children}"
    vehicle = children[0]
    if how == "ctrl-c":
        g.stop()
    else:
        os.kill(g.proc.pid, 9)
        g.proc.wait(5)
    assert _wait_gone(vehicle), f"fc-sitl {vehicle} outlived the station ({how})"


def test_a_missing_simulator_program_is_an_error_that_says_how_to_build_it(tmp_path):
    from conftest import gcs_path
    missing = tmp_path / "no-such-dir" / "fc-sitl"
    r = subprocess.run([gcs_path(), "--data-dir", str(tmp_path / "data"), "--http", "127.0.0.1:0",
                        "--no-default-endpoints", "--sitl-program", str(missing)],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=20)
    assert r.returncode != 0
    assert f"cannot start the SITL vehicle {missing}" in r.stderr, r.stderr
    assert "cargo build -p sim" in r.stderr, r.stderr
