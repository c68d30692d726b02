"""End-to-end tests of the fc-sitl vehicle over MAVLink, as a ground station
sees it (pymavlink, MAVProxy). Fixtures are in conftest.py."""

import json
import math
import os
import queue
import random
import re
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil  # MAVLink 2: conftest set MAVLINK20 before this import

mavlink = mavutil.mavlink
HERE = Path(__file__).parent
VEHICLE = (1, 1)  # system, component
ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM_MODE = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PARAM_TYPE = {"REAL32": mavlink.MAV_PARAM_TYPE_REAL32, "INT32": mavlink.MAV_PARAM_TYPE_INT32}
HOVER_THRUST = 0.2749  # 1.44123 kg * 9.81 / (4 * 12.86 N)
TEN_DEG = math.radians(10)


def f32(x):
    """x as the float32 a PARAM_VALUE carries."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def quaternion(roll, pitch, yaw=0.0):
    """[w, x, y, z] of Z-Y-X Euler angles (NED/FRD)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def fly(mav, seconds, roll=0.0, pitch=0.0, thrust=HOVER_THRUST):
    """Stream an attitude setpoint at 50 Hz for `seconds`; returns the
    ATTITUDE messages received meanwhile."""
    mark, q = mav.mark(), quaternion(roll, pitch)
    start = next_send = time.monotonic()
    while (now := time.monotonic()) < start + seconds:
        if now >= next_send:
            mav.send(mav.mav.set_attitude_target_encode(
                int(now * 1000) & 0xFFFFFFFF, *VEHICLE, 7, q, 0, 0, 0, thrust))  # 7: ignore body rates
            next_send += 0.02
        mav.pump(max(0.0, min(next_send, start + seconds) - time.monotonic()))
    return mav.messages("ATTITUDE", since=mark)


def stop_group(proc):
    """Terminate a process started with start_new_session, and its children."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
            return proc.wait(5)
        except ProcessLookupError:
            return proc.wait(5)
        except subprocess.TimeoutExpired:
            pass


def take_off(mav):
    mav.arm()
    mav.wait_armed(True)
    fly(mav, 1.5, thrust=0.33)  # climbs clear of the ground


def cut_thrust_and_disarm(mav):
    fly(mav, 0.5, thrust=0.0)
    assert mav.command(ARM_DISARM, 0).result == ACCEPTED
    mav.wait_armed(False)


# --- heartbeat and streams -------------------------------------------------

def test_first_heartbeat_comes_within_2_s_from_a_disarmed_generic_quadrotor(sitl, mav):
    hb = mav.messages("HEARTBEAT")[0]
    assert hb._timestamp - sitl.started_at <= 2.0
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == VEHICLE
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
    assert hb.base_mode & CUSTOM_MODE
    assert not hb.base_mode & ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY


def test_attitude_streams_at_100_hz_in_simulated_real_time_and_heartbeat_and_sys_status_at_1_hz(mav):
    mav.wait("ATTITUDE", timeout=3)
    mav.pump(1.0)  # warm-up
    mark = mav.mark()
    mav.pump(5.0)
    att = mav.messages("ATTITUDE", since=mark)
    stamps = [m.time_boot_ms for m in att]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "time_boot_ms not increasing"
    # Rates on the vehicle's clock: one ATTITUDE per 10 ms sample, none lost on loopback.
    vehicle_s = (stamps[-1] - stamps[0]) / 1000
    rate = (len(att) - 1) / vehicle_s
    assert 99 <= rate <= 101, f"ATTITUDE at {rate:.1f} Hz of vehicle time"
    assert max(b - a for a, b in zip(stamps, stamps[1:])) <= 20, "a sample's ATTITUDE was lost"
    # Pacing is the one wall-clock property here: loose, for a busy machine.
    pace = vehicle_s / (att[-1]._timestamp - att[0]._timestamp)
    assert abs(pace - 1) < 0.2, f"simulated time runs at {pace:.3f}x real time"
    for type in ("HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS"):
        n = len(mav.messages(type, since=mark))
        assert vehicle_s - 1.5 <= n <= vehicle_s + 1.5, f"{n} {type} in {vehicle_s:.2f} s of vehicle time"
    # The SITL's full 4S pack, disarmed (no current): about 16.8 V, 100 %.
    s = mav.messages("SYS_STATUS", since=mark)[-1]
    assert 16_000 <= s.voltage_battery <= 16_900 and s.battery_remaining >= 95, s
    b = mav.messages("BATTERY_STATUS", since=mark)[-1]
    assert b.voltages[0] == s.voltage_battery or abs(b.voltages[0] - s.voltage_battery) < 50, b
    assert b.type == mavlink.MAV_BATTERY_TYPE_LIPO and b.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK, b


def test_attitude_quaternion_attitude_target_and_servo_output_raw_are_streamed(mav):
    mark = mav.mark()
    for type in ("SYS_STATUS", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET", "SERVO_OUTPUT_RAW"):
        mav.wait(type, timeout=3, since=mark)
    q = mav.messages("ATTITUDE_QUATERNION")[-1]
    assert math.isclose(math.hypot(q.q1, q.q2, q.q3, q.q4), 1, abs_tol=1e-3)


def test_set_message_interval_changes_the_attitude_rate_and_minus_one_stops_it(mav):
    mav.wait("ATTITUDE", timeout=3)
    assert mav.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 50_000).result == ACCEPTED
    mav.pump(0.3)  # let the old schedule drain
    rate = mav.vehicle_rate("ATTITUDE", 3.0)
    assert 19.5 <= rate <= 20.5, f"ATTITUDE at {rate:.1f} Hz of vehicle time after asking for 20 Hz"
    assert mav.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1).result == ACCEPTED
    mav.pump(0.3)
    mark = mav.mark()
    mav.assert_absent("ATTITUDE", 2.0, since=mark)
    assert mav.messages("HEARTBEAT", since=mark), "other streams stopped too"


# --- parameters -------------------------------------------------------------

def test_params_json_lists_a_consistent_table_with_pp_omega_n_and_ctrl_type(param_table):
    entries = sorted(param_table.values(), key=lambda p: p["index"])
    assert [p["index"] for p in entries] == list(range(len(entries)))
    for p in entries:
        assert set(p) == {"name", "index", "type", "default", "min", "max", "unit", "group", "doc"}, p
        assert len(p["name"]) <= 16 and p["type"] in PARAM_TYPE, p
        assert p["min"] <= p["default"] <= p["max"], p
    omega = param_table["PP_OMEGA_N"]
    assert (omega["type"], omega["default"], omega["unit"]) == ("REAL32", 10, "rad/s")
    assert 1 <= omega["min"] < omega["max"] <= 40
    ctrl = param_table["CTRL_TYPE"]
    assert (ctrl["type"], ctrl["min"], ctrl["max"]) == ("INT32", 0, 6)


def test_param_request_list_streams_every_parameter_once_with_the_table_count(mav, param_table):
    n = len(param_table)
    mark = mav.mark()
    mav.send(mav.mav.param_request_list_encode(*VEHICLE))
    deadline = time.monotonic() + 5
    while len({m.param_index for m in mav.messages("PARAM_VALUE", since=mark)}) < n:
        mav.wait("PARAM_VALUE", timeout=deadline - time.monotonic(), what="completing the list")
    values = mav.messages("PARAM_VALUE", since=mark)
    assert len(values) == n, "some parameters were sent twice"
    for m in values:
        p = param_table.get(m.param_id)
        assert p is not None, f"{m.param_id} is not in the table"
        assert (m.param_index, m.param_count, m.param_type) == (p["index"], n, PARAM_TYPE[p["type"]]), m
        assert m.param_value == f32(p["default"]), m  # a fresh param file holds the defaults


def test_param_request_read_answers_by_name_and_by_index(mav, param_table):
    omega, ctrl = param_table["PP_OMEGA_N"], param_table["CTRL_TYPE"]
    by_name = mav.param_read("PP_OMEGA_N")
    assert (by_name.param_index, by_name.param_value, by_name.param_count) == \
        (omega["index"], f32(omega["default"]), len(param_table))
    by_index = mav.param_read(index=ctrl["index"])
    assert (by_index.param_id, by_index.param_type) == ("CTRL_TYPE", mavlink.MAV_PARAM_TYPE_INT32)
    assert by_index.param_value == ctrl["default"]


@pytest.mark.parametrize("name, value", [("PP_OMEGA_N", 12.5), ("CTRL_TYPE", 1)])
def test_param_set_of_a_valid_value_is_echoed_and_reads_back(mav, param_table, name, value):
    p = param_table[name]
    mark = mav.param_set(name, value, PARAM_TYPE[p["type"]])
    echo = mav.wait("PARAM_VALUE", lambda m: m.param_id == name, since=mark)
    # INT32 travels C-cast: the float equals the integer.
    assert (echo.param_value, echo.param_index, echo.param_type) == (value, p["index"], PARAM_TYPE[p["type"]])
    assert mav.param_read(name).param_value == value


REJECTED = [
    ("PP_OMEGA_N", lambda p: math.nan, "NaN"),
    ("PP_OMEGA_N", lambda p: p["max"] + 1, "above max"),
    ("PP_OMEGA_N", lambda p: p["min"] - 0.5, "below min"),
    ("CTRL_TYPE", lambda p: 1.5, "not an integer"),
    ("CTRL_TYPE", lambda p: p["max"] + 1, "above max"),
    ("CTRL_TYPE", lambda p: p["min"] - 1, "below min"),
]


@pytest.mark.parametrize("name, bad, why", REJECTED, ids=[f"{n}-{w.replace(' ', '_')}" for n, _, w in REJECTED])
def test_rejected_param_set_answers_the_old_value_and_a_statustext_and_changes_nothing(
        mav, param_table, name, bad, why):
    p = param_table[name]
    old = mav.param_read(name).param_value
    mark = mav.param_set(name, bad(p), PARAM_TYPE[p["type"]])
    answer = mav.wait("PARAM_VALUE", lambda m: m.param_id == name, since=mark)
    assert answer.param_value == old
    assert mav.wait("STATUSTEXT", since=mark, what=f"explaining the refusal ({why})").text
    assert mav.param_read(name).param_value == old


def test_param_set_of_an_unknown_name_gets_only_a_statustext(mav, param_table):
    mark = mav.param_set("NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert mav.wait("STATUSTEXT", since=mark).text
    mav.assert_absent("PARAM_VALUE", 1.0, since=mark)
    assert mav.param_read(index=0).param_count == len(param_table)


def test_a_set_parameter_survives_killing_and_restarting_with_the_same_param_file(sitl, mav, param_table):
    mark = mav.param_set("PP_OMEGA_N", 12.5, mavlink.MAV_PARAM_TYPE_REAL32)
    mav.wait("PARAM_VALUE", lambda m: m.param_id == "PP_OMEGA_N" and m.param_value == 12.5, since=mark)
    mav.pump(1.0)  # room for a deferred write; then a hard kill, as on power loss
    sitl.stop(kill=True)
    before = mav.messages("ATTITUDE")[-1].time_boot_ms
    sitl.start()
    mav.wait("ATTITUDE", lambda m: m.time_boot_ms < before, timeout=5, what="from the restarted vehicle")
    assert mav.param_read("PP_OMEGA_N").param_value == 12.5
    assert mav.param_read("CTRL_TYPE").param_value == param_table["CTRL_TYPE"]["default"]


# --- commands ---------------------------------------------------------------

def test_arming_shows_armed_and_active_in_heartbeat_and_disarming_clears_it(mav):
    mav.arm()
    hb = mav.wait_armed(True)
    assert hb.base_mode & CUSTOM_MODE and hb.system_status == mavlink.MAV_STATE_ACTIVE
    assert mav.command(ARM_DISARM, 0).result == ACCEPTED
    hb = mav.wait_armed(False)
    assert hb.system_status == mavlink.MAV_STATE_STANDBY


def test_arming_without_a_ground_station_heartbeat_is_refused_with_a_statustext(silent_mav):
    mav = silent_mav
    deadline = time.monotonic() + 4  # past the estimator's alignment
    while time.monotonic() < deadline:
        mark = mav.mark()
        ack = mav.command(ARM_DISARM, 1)
        assert ack.result in (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED), ack
        assert mav.wait("STATUSTEXT", since=mark, what="naming the failed check").text
        mav.pump(0.5)
    assert not any(hb.base_mode & ARMED for hb in mav.messages("HEARTBEAT"))


def test_emergency_kill_disarms_in_flight(mav):
    take_off(mav)
    assert mav.command(ARM_DISARM, 0, 21196).result == ACCEPTED
    mav.wait_armed(False)


@pytest.mark.parametrize("command", [31000, mavlink.MAV_CMD_NAV_TAKEOFF])
def test_unknown_commands_are_acked_unsupported(mav, command):
    assert mav.command(command).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_request_message_148_is_accepted_and_sends_autopilot_version(mav):
    mark = mav.mark()
    assert mav.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148).result == ACCEPTED
    mav.wait("AUTOPILOT_VERSION", since=mark)


def test_a_motor_test_from_pymavlink_drives_one_esc_for_its_time_and_is_refused_armed(mav):
    """MAV_CMD_DO_MOTOR_TEST as QGroundControl's motor test sends it: motor
    2 at 20 % for 1 s. SERVO_OUTPUT_RAW shows that ESC alone at 1200 us, on
    the vehicle's clock for 1 s, then all at rest; armed, it is refused."""
    mark = mav.mark()
    ack = mav.command(mavlink.MAV_CMD_DO_MOTOR_TEST, 2, mavlink.MOTOR_TEST_THROTTLE_PERCENT, 20, 1.0, 0, 0)
    assert ack.result == ACCEPTED
    mav.pump(1.6)
    outs = [(s.time_usec, (s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw))
            for s in mav.messages("SERVO_OUTPUT_RAW", since=mark)]
    driven = [t for t, p in outs if p == (1000, 1200, 1000, 1000)]
    assert driven, outs
    assert all(p in ((1000, 1200, 1000, 1000), (1000, 1000, 1000, 1000)) for _, p in outs), outs
    span_s = (driven[-1] - driven[0]) / 1e6
    assert 0.8 <= span_s <= 1.0, f"ESC 2 driven for {span_s} s of the vehicle's clock"
    assert outs[-1][1] == (1000, 1000, 1000, 1000), "at rest after its time"
    mav.arm()
    mark = mav.mark()
    ack = mav.command(mavlink.MAV_CMD_DO_MOTOR_TEST, 1, mavlink.MOTOR_TEST_THROTTLE_PERCENT, 10, 1.0, 0, 0)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    mav.wait("STATUSTEXT", lambda t: "refused: armed" in t.text, since=mark)


# --- flight -----------------------------------------------------------------

def test_positive_roll_setpoint_of_10_deg_is_reached_within_1_s_and_held_within_1_deg(mav):
    take_off(mav)
    samples = fly(mav, 2.5, roll=TEN_DEG, thrust=HOVER_THRUST / math.cos(TEN_DEG))
    step = samples[0].time_boot_ms
    error = lambda s: abs(math.degrees(s.roll) - 10)
    reached = next((s for s in samples if error(s) <= 1), None)
    assert reached and reached.time_boot_ms - step <= 1000, \
        f"roll not within 1 deg of 10 deg 1 s after the step; max {math.degrees(max(s.roll for s in samples)):.2f} deg"
    held = [s for s in samples if reached.time_boot_ms <= s.time_boot_ms <= reached.time_boot_ms + 1000]
    assert held[-1].time_boot_ms - reached.time_boot_ms >= 990
    worst = max(held, key=error)
    assert error(worst) <= 1, f"roll {math.degrees(worst.roll):.2f} deg at t={worst.time_boot_ms - step} ms"
    cut_thrust_and_disarm(mav)


def test_positive_pitch_setpoint_lifts_the_nose(mav):
    take_off(mav)
    samples = fly(mav, 2.0, pitch=TEN_DEG, thrust=HOVER_THRUST / math.cos(TEN_DEG))
    late = [s for s in samples if s.time_boot_ms - samples[0].time_boot_ms >= 1000]
    assert late, f"only {len(samples)} ATTITUDE in 2 s"
    assert min(math.degrees(s.pitch) for s in late) > 5, \
        f"pitch {[round(math.degrees(s.pitch), 1) for s in late[::10]]} deg for a +10 deg setpoint"
    cut_thrust_and_disarm(mav)


# --- other clients and bad input ---------------------------------------------

def test_a_mavlink_1_and_a_mavlink_2_client_at_once_are_each_answered_in_their_own(sitl, mav, param_table):
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    probe = subprocess.Popen([sys.executable, str(HERE / "mavlink1_probe.py"), str(sitl.port)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    mark = mav.mark()
    mav.pump(2.0)  # the MAVLink 2 client keeps talking while the MAVLink 1 one does
    out, err = probe.communicate(timeout=30)
    assert probe.returncode == 0, err
    seen = json.loads(out)
    assert seen["magic"] == [0xFE] and seen["ATTITUDE"] and seen["PARAM_VALUE"], seen
    got = mav.messages("ATTITUDE", since=mark)
    # On the vehicle's clock: the stream went on, a frame every 10 ms, however late this process read it.
    boot = [m.time_boot_ms for m in got]
    assert boot and boot[-1] - boot[0] >= 1500, f"the MAVLink 2 client's stream stopped: {boot[:3]}..{boot[-3:]}"
    assert max(b - a for a, b in zip(boot, boot[1:])) <= 50, "the MAVLink 2 client's stream paused"
    assert len(boot) >= 0.9 * (boot[-1] - boot[0]) / 10, f"{len(boot)} ATTITUDE over {boot[-1] - boot[0]} ms"
    assert {m.get_msgbuf()[0] for m in got} == {0xFD}, "the MAVLink 2 client was switched to MAVLink 1"


def test_a_mavlink_1_client_is_answered_in_mavlink_1(sitl, param_table):
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}  # present at all means v2
    out = subprocess.run([sys.executable, str(HERE / "mavlink1_probe.py"), str(sitl.port)],
                         env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout)
    assert seen["magic"] == [0xFE], f"frames from the vehicle started with {seen['magic']}"
    assert seen["HEARTBEAT"] and seen["ATTITUDE"], seen
    pv = seen["PARAM_VALUE"]
    assert pv and pv["param_index"] == 0 and pv["param_count"] == len(param_table), seen


def test_mavproxy_downloads_the_full_parameter_list_within_10_s(sitl, param_table, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, str(Path(sys.executable).with_name("mavproxy.py")),
         f"--master=udpout:127.0.0.1:{sitl.port}", "--non-interactive",
         f"--state-basedir={tmp_path}", "--logfile=mavproxy/mav.tlog"],
        cwd=tmp_path, env={**os.environ, "HOME": str(tmp_path), "PYTHONUNBUFFERED": "1"},
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.rstrip()) for line in proc.stdout], daemon=True).start()
    output, detected, received, saved = [], None, None, None
    try:
        deadline = time.monotonic() + 40  # MAVProxy's own start-up is slow on a busy machine
        while saved is None and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                continue
            output.append(line)
            if detected is None and line.startswith("Detected vehicle 1:1"):
                detected = time.monotonic()
            elif m := re.fullmatch(r"Received (\d+) parameters", line):
                received = (time.monotonic(), int(m[1]))
            elif received and (m := re.fullmatch(r"Saved \d+ parameters to (.+)", line)):
                saved = Path(tmp_path, m[1])
    finally:
        stop_group(proc)
    log = "\n".join(output[-30:])
    assert detected, f"MAVProxy never detected the vehicle:\n{log}"
    assert received, f"MAVProxy never completed the parameter list:\n{log}"
    assert received[1] == len(param_table)
    assert received[0] - detected <= 10, f"took {received[0] - detected:.1f} s:\n{log}"
    assert saved, f"MAVProxy saved no parameter file:\n{log}"
    names = {line.split()[0] for line in saved.read_text().splitlines() if line.strip()}
    assert names == set(param_table)


def test_garbage_truncated_and_corrupt_frames_neither_stop_nor_fool_the_vehicle(mav, param_table):
    mav.wait("ATTITUDE", timeout=3)
    rng = random.Random(1)
    read1 = mav.mav.param_request_read_encode(*VEHICLE, b"", 1).pack(mav.mav)
    set_omega = mav.mav.param_set_encode(*VEHICLE, b"PP_OMEGA_N", 12.5, mavlink.MAV_PARAM_TYPE_REAL32).pack(mav.mav)
    bad_crc = lambda frame: frame[:-1] + bytes([frame[-1] ^ 0xFF])
    junk = [rng.randbytes(n) for n in (1, 7, 64, 280, 1400)] + [
        read1[:len(read1) // 2], read1[:3], set_omega[:-2],   # truncated
        bad_crc(read1), bad_crc(set_omega),                  # checksum wrong: must be ignored
        b"\xfd\xff" + rng.randbytes(30), b"\xfe\xff" + rng.randbytes(30),  # lengths that run off the end
        b"\xfd" * 300, b"\xfe" * 300, bytes(600),
    ]
    mark = mav.mark()
    for chunk in junk:
        mav.send_raw(chunk)
    flow = mav.mark()
    mav.pump(1.0)
    # Judged on simulated time: a busy host may delay a few datagrams.
    stamps = [m.time_boot_ms for m in mav.messages("ATTITUDE", since=flow)]
    assert len(stamps) >= 80, f"{len(stamps)} ATTITUDE in 1 s after the garbage; vehicle {mav.sitl.state()}"
    assert max(b - a for a, b in zip(stamps, stamps[1:])) <= 20, "ATTITUDE stream has gaps"
    omega = mav.param_read("PP_OMEGA_N")
    assert omega.param_value == f32(param_table["PP_OMEGA_N"]["default"]), "a corrupt PARAM_SET was applied"
    assert not mav.messages("PARAM_VALUE", lambda m: m.param_index == 1, since=mark), \
        "a PARAM_REQUEST_READ with a bad checksum was answered"


def test_fc_sitl_reopens_its_serial_device_when_it_comes_back(socat, serial_sitl):
    def serial_attitude(after_ms, timeout):
        conn = mavutil.mavlink_connection(str(socat.b), baud=115200, source_system=255, source_component=190)
        try:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                m = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
                if m is not None and m.time_boot_ms > after_ms:
                    return m.time_boot_ms
            raise AssertionError(f"no ATTITUDE over the serial device within {timeout} s")
        finally:
            conn.close()

    before = serial_attitude(0, 5)
    socat.stop()  # the cable is pulled: the device disappears under fc-sitl
    time.sleep(1.0)
    socat.start()  # and comes back under the same name
    after = serial_attitude(before, 10)
    log = serial_sitl.log_path.read_text()
    assert "serial link lost" in log and "reopened" in log, log
    assert serial_sitl.state() == "running"
    assert after > before + 1000, "the same vehicle, on its own clock, flew on through the outage"
