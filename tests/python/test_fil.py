"""Firmware in the loop: the fc-qemu firmware (the flight core built for a
Cortex-M3, QEMU's mps2-an385) flies the simulated plant of `fc-sitl
hil-plant` over its emulated UART, and gcs links to it like to any vehicle.
The flights are those of `fc-sitl fly`, and so are the metrics they must
reproduce.

Debian packages needed: qemu-system-arm. Environment: FC_QEMU (the firmware
ELF, `cargo fw-qemu`), FC_SITL and GCS.
"""

import json
import math
import subprocess

import pytest

from conftest import Link, GcsClient, fc_qemu_path, fc_sitl_path
from test_gcs import error_of, take_off, take_record, wait_vehicle_time

# By name, with each one's CTRL_TYPE (4 is the tilt quad's).
CTRL_TYPE = {"pole-placement": 0, "lqr": 1, "tvlqr": 2, "pid": 3, "robust-lqr": 5}
CONTROLLERS = list(CTRL_TYPE)

# Why these tolerances: the firmware runs the same core as `fc-sitl fly`,
# against the same plant model with the same sensor-noise seed, so what
# differs is how the flight began. `fly` starts trimmed in hover with the
# estimator aligned; here the vehicle aligned on the ground, took off and
# was brought to hover through gcs, and the step comes at a time set by the
# daemon, so the noise it meets is another draw. Times are on the 10 ms
# sample grid, so they may differ by a few samples; overshoot and the final
# error by what noise of ~0.7 deg RMS in the estimate (measured in issue 3)
# moves them. Settling time is the last exit from a band of 2 % (0.2 deg):
# the estimate still carries what the climb left in it (a tenth of a degree,
# corrected at EST_KP = 0.05/s), and a drift that small moves the last exit
# by up to about 0.4 s (seen once: 1.51 s against fly's 1.10 s, which spans
# 1.07-1.13 s over noise seeds 1-8).
TOL_RISE_S = 0.03
TOL_SETTLING_S = 0.5
TOL_OVERSHOOT_PCT = 3.0
TOL_STEADY_STATE_RAD = math.radians(0.3)


def fly_metrics(controller):
    out = subprocess.run([fc_sitl_path(), "fly", "--scenario", "step-roll", "--controller", controller, "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)["axes"]["roll"]


def put_param(gcs, name, value):
    return gcs.request("PUT", f"/params/{name}", {"value": value})


@pytest.fixture
def fil_gcs(fil, start_gcs):
    g = start_gcs(link=f"udp:127.0.0.1:{fil.udp_port}", wait_vehicle=False)
    g.wait_until("the firmware's heartbeat through gcs", lambda: g.get("/vehicle").get("heartbeat"), 20)
    return g


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_firmware_flies_a_10_deg_roll_step_with_each_controller_as_fc_sitl_fly_does(fil_gcs, controller):
    gcs = fil_gcs
    r = put_param(gcs, "CTRL_TYPE", CTRL_TYPE[controller])
    assert r.status == 200, r
    take_off(gcs)
    wait_vehicle_time(gcs, 1.0)
    att = gcs.get("/attitude")
    assert abs(att["roll_deg"]) < 1.0 and abs(att["pitch_deg"]) < 1.0, f"not level in hover: {att}"
    meta = take_record(gcs, {"samples": 1000, "period_s": 0.01, "step": {"axis": "roll", "deg": 10}})
    assert meta["controller"] == controller, meta
    got = meta["metrics"]
    want = fly_metrics(controller)
    print(f"{controller}: firmware {got}\nfc-sitl fly {want}")
    # Physical meaning first: the vehicle rolled right to 10 deg and stayed there.
    assert got["rise_time_s"] is not None and got["settling_time_s"] is not None, got
    assert abs(got["rise_time_s"] - want["rise_time_s"]) <= TOL_RISE_S + 1e-9, (got, want)  # grid values
    assert abs(got["settling_time_s"] - want["settling_time_s"]) <= TOL_SETTLING_S, (got, want)
    assert abs(got["overshoot_pct"] - want["overshoot_pct"]) <= TOL_OVERSHOOT_PCT, (got, want)
    steady_state_rad = math.radians(got["steady_state_error_deg"])
    assert abs(steady_state_rad - want["steady_state_error_rad"]) <= TOL_STEADY_STATE_RAD, (got, want)
    r = gcs.request("POST", "/kill")
    assert r.status == 200 and r.json()["accepted"], r


def test_a_parameter_set_through_gcs_reaches_the_firmware_and_its_refusals_come_back(fil_gcs):
    gcs = fil_gcs
    r = put_param(gcs, "PP_OMEGA_N", 12.5)
    assert r.status == 200 and r.json()["value"] == 12.5, r
    assert gcs.get("/params/PP_OMEGA_N")["value"] == 12.5
    # A client behind gcs reads the firmware's own value, not the daemon's copy.
    link = Link(GcsClient(gcs))
    try:
        link.wait_until_talking(timeout=10)
        assert link.param_read("PP_OMEGA_N").param_value == 12.5
    finally:
        link.close()
    # Out of range: refused by the daemon with nothing sent, the value unchanged.
    r = put_param(gcs, "PP_OMEGA_N", 1e6)
    assert r.status == 422, r
    # Refused by the firmware itself: the controller cannot change in flight.
    take_off(gcs)
    r = put_param(gcs, "CTRL_TYPE", 2)
    assert r.status == 409 and "disarmed" in error_of(r), r
    rows = {p["name"]: p for p in gcs.get("/params")["params"]}
    assert rows["PP_OMEGA_N"]["value"] == 12.5 and rows["CTRL_TYPE"]["value"] == 0, rows["CTRL_TYPE"]
    r = gcs.request("POST", "/kill")
    assert r.status == 200, r


def test_the_firmware_flies_the_thesis_forward_tvlqr_and_locks_its_start_in_flight(fil_gcs):
    gcs = fil_gcs
    for name, value in (("CTRL_TYPE", 2), ("TVLQR_INIT", 1)):
        r = put_param(gcs, name, value)
        assert r.status == 200 and r.json()["value"] == value, r
    take_off(gcs)
    wait_vehicle_time(gcs, 1.0)
    meta = take_record(gcs, {"samples": 300, "period_s": 0.01, "step": {"axis": "roll", "deg": 10}})
    assert meta["controller"] == "tvlqr", meta
    got = meta["metrics"]
    print(f"firmware, TV-LQR started forward: {got}")
    # The vehicle rolled right to 10 deg and held it.
    assert got["rise_time_s"] is not None and got["rise_time_s"] < 1.0, got
    assert abs(got["steady_state_error_deg"]) < 1.0, got
    # Where the recursion starts is decided at arming: refused in flight, kept.
    r = put_param(gcs, "TVLQR_INIT", 0)
    assert r.status == 409 and "disarmed" in error_of(r), r
    assert gcs.get("/params/TVLQR_INIT")["value"] == 1
    r = gcs.request("POST", "/kill")
    assert r.status == 200, r


def test_reproduce_flies_the_last_layer_of_realism_on_the_firmware(tmp_path):
    # `fc-sitl reproduce --firmware`: the plant takes off and steps the
    # firmware in QEMU itself, and that row sits beside the full plant's.
    out = subprocess.run([fc_sitl_path(), "reproduce", "--json", "--out", str(tmp_path / "rep"),
                          "--firmware", fc_qemu_path()], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    layers = json.loads(out.stdout)["layers"]
    assert [r["layer"] for r in layers][-2:] == ["+ estimator (the full plant, fc-sitl fly)", "+ the firmware in QEMU"]
    full, firmware = layers[-2]["metrics"], layers[-1]["metrics"]
    print(f"full plant {full}\nfirmware {firmware}")
    assert firmware is not None, layers[-1]
    # The vehicle rolled right to the 10 deg step and held it, as the
    # full plant does: the same rise within a few samples, the same
    # estimator-driven overshoot within a few points, and no offset of a degree.
    assert abs(firmware["rise_time_s"] - full["rise_time_s"]) <= 0.05, (firmware, full)
    assert abs(firmware["overshoot_pct"] - full["overshoot_pct"]) <= 6.0, (firmware, full)
    assert firmware["overshoot_pct"] > layers[0]["metrics"]["overshoot_pct"], layers
    assert abs(firmware["steady_state_error_deg"]) < 1.0, firmware


def test_the_firmware_is_identified_through_gcs_and_flies_the_uploaded_model(tmp_path, start_gcs):
    """The identify-and-upload loop of test_identify.py, on the firmware:
    the plant's inertias and motor lag are not the model the firmware was
    built on; three chirp records through gcs identify them, the model goes
    up as parameters, and the firmware's own redesign on it overshoots less."""
    from fil import Fil
    from test_identify import TRUTH, chirp
    truth = tmp_path / "truth.toml"
    truth.write_text('base = "quad-plus"\n' + "".join(f"{k} = {v}\n" for k, v in TRUTH.items()))
    f = Fil(fc_qemu_path(), fc_sitl_path(), str(tmp_path / "fil"), plant_args=["--plant-airframe", str(truth)]).start()
    try:
        gcs = start_gcs(link=f"udp:127.0.0.1:{f.udp_port}", wait_vehicle=False)
        gcs.wait_until("the firmware's parameters through gcs",
                       lambda: (lambda p: p["count"] and p["received"] == p["count"])(gcs.get("/vehicle")["params"]), 30)
        take_off(gcs)
        wait_vehicle_time(gcs, 1.0)
        step = {"samples": 300, "period_s": 0.01, "step": {"axis": "roll", "deg": 10}}
        before = take_record(gcs, step)["metrics"]
        ids = [take_record(gcs, {"samples": 1000, "period_s": 0.01, "excitation": chirp(a)})["id"]
               for a in ("roll", "pitch", "yaw")]
        r = gcs.request("POST", f"/records/{ids[0]}/identify", {"with": ids[1:]}, timeout=120)
        assert r.status == 200, r
        found = r.json()
        print(found["axes"], found["motor_time_constant_s"], found["thrust"])
        for a, key in zip(found["axes"], ("inertia_xx_kg_m2", "inertia_yy_kg_m2", "inertia_zz_kg_m2")):
            got, want = a["inertia_kg_m2"]["value"], TRUTH[key]
            assert abs(got - want) < 0.05 * want, (key, got, want)
        assert abs(found["motor_time_constant_s"]["value"] - 0.055) < 0.15 * 0.055, found["motor_time_constant_s"]
        r = gcs.request("POST", "/params/import", found["params_file"])
        assert r.status == 200 and not r.json()["failed"], r
        wait_vehicle_time(gcs, 1.0)
        after = take_record(gcs, step)["metrics"]
        print("roll step before", before, "after", after)
        # 30 % more roll inertia than designed for: the gains in force
        # overshoot; redesigned on board on the identified model, less.
        predicted = found["retune"]["axes"][0]
        assert predicted["predicted_now"]["overshoot_pct"] > predicted["predicted_new"]["overshoot_pct"] + 1.0
        assert after["overshoot_pct"] < before["overshoot_pct"] - 1.0, (before, after)
        r = gcs.request("POST", "/kill")
        assert r.status == 200, r
    finally:
        state = f.state()
        f.stop()
        print(f"firmware in the loop was {state} at teardown:\n{f.log_tail()}")


def test_the_firmware_serves_its_parameter_metadata_over_mavlink_ftp(fil, param_table, tmp_path):
    """The same FTP server and files on the firmware as in SITL: pymavlink's
    mavftp reads the metadata through the firmware's UART."""
    import json
    import lzma
    from test_ftp import check_every_parameter, ftp_crc, mavftp_get
    general, params = tmp_path / "general.json", tmp_path / "parameters.json.xz"
    mavftp_get(fil.udp_port, "/general.json", general)
    mavftp_get(fil.udp_port, "/parameters.json.xz", params)
    meta = json.loads(general.read_bytes())
    assert meta["metadataTypes"][0]["fileCrc"] == ftp_crc(params.read_bytes())
    check_every_parameter(json.loads(lzma.decompress(params.read_bytes())), param_table)
