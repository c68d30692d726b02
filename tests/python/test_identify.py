"""Identification through gcs: chirp records of a SITL vehicle whose plant
is not the model it was built on (inertias off by tens of percent both
ways, slow motors; the truth only this test knows), identified by the
daemon from the records' ESC pulses and rates, and the model uploaded to
the vehicle as parameters.

Needs: FC_SITL and GCS (debug or release builds)."""
from conftest import Sitl, fc_sitl_path
from test_gcs import error_of, take_off, take_record, wait_vehicle_time

NOMINAL = {"inertia_xx_kg_m2": 0.0174775, "inertia_yy_kg_m2": 0.0181872, "inertia_zz_kg_m2": 0.0344789}
TRUTH = {"inertia_xx_kg_m2": 0.0174775 * 1.3, "inertia_yy_kg_m2": 0.0181872 * 1.2,
         "inertia_zz_kg_m2": 0.0344789 * 0.75, "motor_time_constant_s": 0.055}


def chirp(axis):
    f0, f1 = (0.2, 2.0) if axis == "yaw" else (0.3, 4.0)
    return {"kind": "chirp", "axis": axis, "amplitude_deg": 5, "f0_hz": f0, "f1_hz": f1, "duration_s": 8, "at_s": 1}


def test_gcs_identifies_the_vehicle_from_three_chirp_records_and_uploads_the_model(tmp_path, start_gcs):
    truth = tmp_path / "truth.toml"
    truth.write_text('base = "quad-plus"\n' + "".join(f"{k} = {v}\n" for k, v in TRUTH.items()))
    vehicle = Sitl(fc_sitl_path(), tmp_path, ["--plant-airframe", str(truth)])
    vehicle.start()
    try:
        gcs = start_gcs(link=f"udp:127.0.0.1:{vehicle.port}")
        # An excitation needs the vehicle flying.
        r = gcs.request("POST", "/records", {"excitation": chirp("roll")})
        assert r.status == 409 and "armed and flying" in error_of(r), r
        # Checked before anything flies: too large, past the record's end, with a step.
        for bad, why in (({**chirp("roll"), "amplitude_deg": 30}, "amplitude"),
                         ({**chirp("roll"), "duration_s": 20}, "within the record"),
                         ({**chirp("roll"), "kind": "sine"}, "doublet, chirp, multisine")):
            r = gcs.request("POST", "/records", {"excitation": bad})
            assert r.status == 422 and why in error_of(r), (bad, r)
        take_off(gcs)
        wait_vehicle_time(gcs, 1.0)
        ids = [take_record(gcs, {"samples": 1000, "period_s": 0.01, "excitation": chirp(a)})["id"]
               for a in ("roll", "pitch", "yaw")]
        r = gcs.request("POST", f"/records/{ids[0]}/identify", {"with": ids[1:]}, timeout=120)
        assert r.status == 200, r
        found = r.json()
        print(found["axes"], found["motor_time_constant_s"])
        for a, key in zip(found["axes"], ("inertia_xx_kg_m2", "inertia_yy_kg_m2", "inertia_zz_kg_m2")):
            got, want = a["inertia_kg_m2"]["value"], TRUTH[key]
            assert abs(got - want) < 0.05 * want, (key, got, want)
            assert abs(got - NOMINAL[key]) > 0.1 * want, "the model the vehicle flew was off"
        lag = found["motor_time_constant_s"]["value"]
        assert abs(lag - 0.055) < 0.15 * 0.055, found["motor_time_constant_s"]
        # The truth's rotors are the model's: from SCALED_IMU's specific
        # force the map's thrust comes out right, and the hover thrust is
        # the vehicle's THR_HOVER.
        thrust = found["thrust"]
        assert abs(thrust["esc_thrust_scale"]["value"] - 1.0) < 0.02, thrust
        hover = gcs.get("/params/THR_HOVER")["value"]
        assert abs(found["parameters"]["THR_HOVER"] - hover) < 0.02 * hover, (thrust, hover)
        # The fit over each axis's own record, and the retune it implies:
        # the roll gain of pole placement grows with the roll inertia, and
        # on the truth the gains in force overshoot more than the new ones.
        assert [f["axis"] for f in found["fits"]] == [0, 1, 2] and all(len(f["time_s"]) > 100 for f in found["fits"])
        retune = found["retune"]
        assert retune["parameters_from"] == "vehicle"
        roll = retune["axes"][0]
        assert roll["axis"] == "roll" and roll["k_new"][0] > 1.2 * roll["k_now"][0], roll
        assert roll["predicted_now"]["overshoot_pct"] > roll["predicted_new"]["overshoot_pct"] + 1.0, roll
        assert abs(roll["predicted_new"]["angle_deg"][-1] - 10.0) < 0.2, "the nose settles at the 10 deg step"
        # The upload: the daemon's own .params text, checked and sent.
        r = gcs.request("POST", "/params/import", found["params_file"])
        assert r.status == 200 and not r.json()["failed"], r
        for name, value in found["parameters"].items():
            assert abs(gcs.get(f"/params/{name}")["value"] - value) < 1e-4 * abs(value), name
        # An id that names no record.
        r = gcs.request("POST", "/records/rec-none/identify")
        assert r.status == 404, r
        r = gcs.request("POST", "/kill")
        assert r.status == 200, r
    finally:
        vehicle.stop()
