"""Raw gains (CTRL_TYPE 6) uploaded as QGroundControl does it, a `.params`
file through gcs's import: a stable matrix is taken, an unstable one is
refused naming its pole and the old gains stay; and what the vehicle says
it is (AUTOPILOT_VERSION) as gcs shows it.

Needs: FC_SITL and GCS (debug or release builds)."""

PARAMS = """# Vetor: gains designed offline
1\t1\tCTRL_TYPE\t6\t6
1\t1\tRAW_K11\t5.0\t9
1\t1\tRAW_K12\t0.9\t9
1\t1\tRAW_K23\t5.2\t9
1\t1\tRAW_K24\t0.95\t9
1\t1\tRAW_K35\t3.0\t9
1\t1\tRAW_K36\t0.5\t9
"""


def test_a_params_file_of_raw_gains_is_checked_for_stability_before_it_flies(sitl, start_gcs):
    gcs = start_gcs(link=f"udp:127.0.0.1:{sitl.port}")
    r = gcs.request("POST", "/params/import", PARAMS)
    assert r.status == 200 and not r.json()["failed"], r
    assert gcs.get("/params/CTRL_TYPE")["value"] == 6 and abs(gcs.get("/params/RAW_K23")["value"] - 5.2) < 1e-5
    assert gcs.get("/vehicle")["controller"] == "raw-gains"
    # Pitch angle gain of the wrong sign: the vehicle refuses it, naming the pole.
    r = gcs.request("POST", "/params/import", "1\t1\tRAW_K23\t-5\t9\n")
    assert r.status == 200, r
    failed = r.json()["failed"]
    assert len(failed) == 1 and failed[0]["name"] == "RAW_K23", failed
    assert "unstable" in failed[0]["error"] and "pitch" in failed[0]["error"], failed
    assert abs(gcs.get("/params/RAW_K23")["value"] - 5.2) < 1e-5, "the old gain stays in force"


def test_gcs_shows_the_vehicles_capabilities_and_version(sitl, start_gcs):
    gcs = start_gcs(link=f"udp:127.0.0.1:{sitl.port}")
    v = gcs.wait_until("AUTOPILOT_VERSION", lambda: gcs.get("/vehicle")["autopilot_version"], 10)
    assert v["firmware_version"] == "0.1.0", v
    for c in ("MAVLINK2", "FTP", "PARAM_FLOAT", "PARAM_ENCODE_C_CAST", "COMMAND_INT", "SET_ATTITUDE_TARGET"):
        assert c in v["capabilities"], (c, v)
    assert "MISSION_INT" not in v["capabilities"], "only what is true"
