"""End-to-end tests of the thrust-vectoring quad (`fc-sitl run --airframe
quad-tilt`) over MAVLink with pymavlink: its gain-scheduled LQR, tilt servos
and scheduling parameters, as a ground station sees them."""

import json
import math
import subprocess

import pytest
from conftest import Link, Sitl, fc_sitl_path
from test_gcs import take_off, take_record
from test_sitl import PARAM_TYPE, fly

# The table's speeds hold the vehicle at THR_HOVER (the parameter's default).
HOVER = 0.2749


@pytest.fixture
def tilt(tmp_path):
    vehicle = Sitl(fc_sitl_path(), tmp_path, ["--airframe", "quad-tilt"])
    vehicle.start()
    link = Link(vehicle)
    link.wait_until_talking()
    yield link
    link.close()
    state = vehicle.state()
    vehicle.stop()
    print(f"fc-sitl was {state} at teardown; log {vehicle.log_path}:\n{vehicle.log_tail()}")


def sched_sets(mav, since):
    return [m.value for m in mav.messages("NAMED_VALUE_INT", lambda m: m.name == "SCHED_SET", since)]


def test_the_tilt_vehicle_runs_the_scheduled_lqr_and_refuses_the_plus_quads_laws(tilt, param_table):
    ctrl = tilt.param_read("CTRL_TYPE")
    assert ctrl.param_value == 4, ctrl
    for name in ("SCHED_MARGIN", "SCHED_DWELL", "SCHED_RHO2"):
        assert tilt.param_read(name).param_value == pytest.approx(param_table[name]["default"], rel=1e-6)
    mark = tilt.param_set("CTRL_TYPE", 1, PARAM_TYPE["INT32"])
    echo = tilt.wait("PARAM_VALUE", lambda m: m.param_id == "CTRL_TYPE", since=mark)
    assert echo.param_value == 4
    text = tilt.wait("STATUSTEXT", lambda m: "CTRL_TYPE" in m.text, since=mark).text
    assert text == "CTRL_TYPE: quad-tilt flies only 4, scheduled LQR", text
    # A valid scheduling change is taken.
    mark = tilt.param_set("SCHED_MARGIN", 0.1, PARAM_TYPE["REAL32"])
    assert tilt.wait("PARAM_VALUE", lambda m: m.param_id == "SCHED_MARGIN", since=mark).param_value == \
        pytest.approx(0.1, rel=1e-6)


def test_disarmed_the_escs_stop_and_the_rotors_stand_upright(tilt):
    s = tilt.wait("SERVO_OUTPUT_RAW", timeout=3)
    assert [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw] == [1000] * 4
    assert [s.servo5_raw, s.servo6_raw, s.servo7_raw, s.servo8_raw] == [1500] * 4


def test_a_45_deg_roll_switches_to_set_6_and_tilts_the_rotors_back(tilt):
    mark = tilt.param_set("ATT_ANG_MAX", 50.0, PARAM_TYPE["REAL32"])
    assert tilt.wait("PARAM_VALUE", lambda m: m.param_id == "ATT_ANG_MAX", since=mark).param_value == 50.0
    tilt.arm()
    tilt.wait_armed(True)
    fly(tilt, 1.0, thrust=0.33)  # clear of the ground
    mark = tilt.mark()
    att = fly(tilt, 1.5, thrust=HOVER)
    assert abs(math.degrees(att[-1].roll)) < 2, att[-1]
    assert sched_sets(tilt, mark)[-1:] == [5], "Table 1's level set"
    mark = tilt.mark()
    att = fly(tilt, 5.0, roll=math.radians(45), thrust=HOVER)
    rolls = [math.degrees(a.roll) for a in att]
    assert rolls[0] < 10 and abs(rolls[-1] - 45) < 3, rolls[::50]
    assert all(abs(math.degrees(a.pitch)) < 5 for a in att)
    # Set 6 (phi0 = 45 deg) took over, once: no chatter.
    assert sched_sets(tilt, mark)[-1] == 6 and sched_sets(tilt, mark).count(6) >= 1
    changes = [s for i, s in enumerate(sched_sets(tilt, mark)) if i == 0 or s != sched_sets(tilt, mark)[i - 1]]
    assert changes in ([5, 6], [6]), changes
    # The tilt servos (5-8) moved off upright; the ESCs (1-4) spin.
    s = tilt.wait("SERVO_OUTPUT_RAW", timeout=1)
    assert max(abs(p - 1500) for p in (s.servo5_raw, s.servo6_raw, s.servo7_raw, s.servo8_raw)) > 50, s
    assert all(p > 1100 for p in (s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw)), s


def test_a_gain_table_file_that_is_not_a_design_stops_the_start_with_the_reason(tmp_path):
    bad = tmp_path / "table.json"
    bad.write_text('{"state": ["p", "q", "phi", "theta"], "equilibria": []}')
    out = subprocess.run([fc_sitl_path(), "run", "--airframe", "quad-tilt", "--gain-table", str(bad),
                          "--listen", "127.0.0.1:0", "--param-file", str(tmp_path / "p.bin"), "--duration-s", "1"],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode != 0 and "five-state" in out.stderr and str(bad) in out.stderr, out.stderr


def test_gcs_runs_the_tilt_quad_as_its_sitl_vehicle_and_tunes_its_scheduling(start_gcs):
    gcs = start_gcs(extra_args=["--sitl-airframe", "quad-tilt"])
    v = gcs.get("/vehicle")
    assert v["controller"] == "scheduled-lqr", v
    assert gcs.get("/params/SCHED_DWELL")["group"] == "scheduled lqr"
    r = gcs.request("PUT", "/params/SCHED_DWELL", {"value": 20})
    assert r.status == 200, r
    assert gcs.get("/params/SCHED_DWELL")["value"] == 20
    # The "+" quad's laws are refused, and the reason reaches the API.
    r = gcs.request("PUT", "/params/CTRL_TYPE", {"value": 0})
    assert r.status >= 400 and "quad-tilt flies only 4" in r.text, r
    assert gcs.get("/vehicle")["controller"] == "scheduled-lqr"
    # Its flight records say which airframe and law flew them.
    meta = take_record(gcs, {"samples": 100, "period_s": 0.01})
    assert (meta["airframe"], meta["controller"]) == ("quad-tilt", "scheduled-lqr"), meta


def test_a_roll_step_record_of_the_tilt_quad_rises_as_its_hover_set_predicts(start_gcs):
    # `fc-sitl design`'s prediction for the hover set (Table 1's fifth), the
    # five-state design with the Bryson weights the vehicle flies.
    out = subprocess.run([fc_sitl_path(), "design", "--airframe", "quad-tilt", "--controller", "scheduled-lqr",
                          "--yaw", "--json"], capture_output=True, text=True, timeout=120, check=True)
    hover = json.loads(out.stdout)["equilibria"][4]
    assert (hover["theta0_deg"], hover["phi0_deg"]) == (0, 0), hover
    predicted = hover["predicted_step"]["phi"]
    gcs = start_gcs(extra_args=["--sitl-airframe", "quad-tilt"])
    take_off(gcs)
    meta = take_record(gcs, {"samples": 1000, "period_s": 0.01, "step": {"axis": "roll", "deg": 10}})
    m = meta["metrics"]
    print(f"record {m}, predicted {predicted}")
    assert (meta["airframe"], m["axis"]) == ("quad-tilt", "roll"), meta
    # Through the MPU-6050 and the estimator the flight rises up to 20 %
    # slower than the design model (fc/tests/step_prediction.rs); a loop gain
    # error does not move this rise (it shows in the body rate, checked there).
    assert abs(m["rise_time_s"] - predicted["rise_time_s"]) <= 0.25 * predicted["rise_time_s"], (m, predicted)
    assert m["overshoot_pct"] <= predicted["overshoot_pct"] + 2.0, (m, predicted)
    r = gcs.request("POST", "/kill")
    assert r.status == 200 and r.json()["accepted"], r


def test_the_plus_quad_refuses_the_scheduled_lqr_with_the_vehicles_reason(gcs):
    r = gcs.request("PUT", "/params/CTRL_TYPE", {"value": 4})
    assert r.status == 409 and "4 (scheduled LQR) is quad-tilt's" in r.text, r
    assert gcs.get("/vehicle")["controller"] == "pole-placement"
