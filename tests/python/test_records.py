"""Flight records through gcs's API: the bounds of a request, cancelling the
record in progress, a record that cannot be stored, and the frames a record
counts as lost on the vehicle's link (`sequence_gaps`): none on a clean
link, and exactly those a relay dropped when it also duplicates and
reorders (faultlink.py). Fixtures are in conftest.py; environment as for
test_gcs.py (GCS and FC_SITL).
"""

import os
import shutil
import time

from faultlink import DOWN, Impairment, UdpRelay
from test_faults import parse_datagram
from test_gcs import error_of, take_off, take_record, wait_vehicle_time

SEED = int(os.environ.get("FAULTS_SEED", "11"))

# Each body out of bounds, and the words of the refusal naming the bound.
OUT_OF_BOUNDS = [
    ({"samples": 100000, "period_s": 1e15}, "period_s must be 0.01..=1 s"),
    ({"period_s": 1.5}, "period_s must be 0.01..=1 s"),
    ({"period_s": 0.005}, "period_s must be 0.01..=1 s"),
    ({"period_s": -1}, "period_s must be 0.01..=1 s"),
    ({"period_s": 0.015}, "a multiple of the vehicle's ATTITUDE period (0.01 s)"),
    ({"samples": 0}, "samples must be 1..=100000"),
    ({"samples": 100001}, "samples must be 1..=100000"),
    ({"samples": 60001}, "a record lasts at most 600 s"),
    ({"samples": 601, "period_s": 1.0}, "a record lasts at most 600 s"),
]


def test_a_record_past_its_bounds_is_refused_422_naming_the_bound_and_the_recorder_stays_free(gcs):
    for body, says in OUT_OF_BOUNDS:
        r = gcs.request("POST", "/records", body)
        assert r.status == 422 and says in error_of(r), (body, r)
        assert gcs.get("/records") == {"active": None, "records": []}, f"{body} took the recorder"
    meta = take_record(gcs, {"samples": 20, "period_s": 0.02})
    assert meta["sample_count"] + sum(g["missing"] for g in meta["gaps"]) == 20


def test_the_record_in_progress_is_cancelled_by_its_id_nothing_of_it_is_stored_and_the_next_is_taken(gcs):
    r = gcs.request("POST", "/records", {"samples": 60000})  # 600 s, the longest
    assert r.status == 202, r
    rec_id = r.json()["id"]
    busy = gcs.request("POST", "/records", {"samples": 10})
    assert busy.status == 409 and f"/api/v1/records/{rec_id}/cancel" in error_of(busy), busy
    assert gcs.request("POST", f"/records/{rec_id}/cancel", token=False).status == 401
    other = gcs.request("POST", "/records/rec-19700101-000000-000/cancel")
    assert other.status == 404 and "in progress" in error_of(other), other
    assert gcs.get("/records")["active"]["id"] == rec_id, "a refused cancel ended the record"
    started = time.monotonic()
    r = gcs.request("POST", f"/records/{rec_id}/cancel")
    assert r.status == 200 and r.json() == {"cancelled": rec_id}, r
    assert time.monotonic() - started < 2
    # Answered once the recorder is free: at once the next record is taken.
    assert gcs.get("/records") == {"active": None, "records": []}
    assert list((gcs.data_dir / "records").iterdir()) == [], "a cancelled record left files"
    r = gcs.request("GET", f"/records/{rec_id}", token=False)
    assert r.status == 404 and error_of(r) == f"record '{rec_id}' was not stored: cancelled", r
    assert gcs.request("POST", f"/records/{rec_id}/cancel").status == 404
    meta = take_record(gcs, {"samples": 20})
    r = gcs.request("POST", f"/records/{meta['id']}/cancel")
    assert r.status == 409 and "finished" in error_of(r), r
    assert [m["id"] for m in gcs.get("/records")["records"]] == [meta["id"]]


def test_a_cancelled_step_test_puts_the_vehicle_back_to_level_and_holds_it_there(gcs):
    take_off(gcs)
    r = gcs.request("POST", "/records", {"samples": 3000, "step": {"axis": "roll", "deg": 10, "at_s": 0.2}})
    assert r.status == 202, r
    rec_id = r.json()["id"]
    gcs.wait_until("rolled into the step", lambda: gcs.get("/attitude")["roll_deg"] > 8, 5)
    r = gcs.request("POST", f"/records/{rec_id}/cancel")
    assert r.status == 200, r
    gcs.wait_until("level again", lambda: abs(gcs.get("/attitude")["roll_deg"]) < 1, 5)
    # Held level (the setpoint stream goes on), not failing safe.
    wait_vehicle_time(gcs, 1.5)
    att = gcs.get("/attitude")
    assert abs(att["roll_deg"]) < 1 and abs(att["setpoint"]["roll_deg"]) < 0.1, att
    v = gcs.get("/vehicle")
    assert v["armed"] and not v["failsafe"], v
    assert gcs.request("POST", "/kill").status == 200


def test_a_record_that_cannot_be_stored_frees_the_recorder_says_why_and_the_next_is_stored(gcs):
    records = gcs.data_dir / "records"
    r = gcs.request("POST", "/records", {"samples": 100})
    assert r.status == 202, r
    rec_id = r.json()["id"]
    # While it runs, the records directory becomes a file: nothing can be written there.
    shutil.rmtree(records)
    records.write_text("in the way")
    gcs.wait_until("the record ended", lambda: gcs.get("/records")["active"] is None, 10, interval=0.1)
    r = gcs.request("GET", f"/records/{rec_id}", token=False)
    assert r.status == 404, r
    assert error_of(r).startswith(f"record '{rec_id}' was not stored: failed: cannot make the records directory"), r
    gcs.wait_line(f"gcs: record {rec_id} failed: cannot make the records directory", since=0)
    records.unlink()
    meta = take_record(gcs, {"samples": 20})
    assert (records / f"{meta['id']}.csv").is_file(), "the records directory was not made again"


def test_a_record_on_a_clean_link_counts_no_sequence_gaps(gcs):
    meta = take_record(gcs, {"samples": 300})
    # Every frame of the vehicle's came (loopback), whatever messages lay between two ATTITUDEs.
    assert meta["sequence_gaps"] == 0, meta
    assert meta["frames_missed_by_station"] == 0, meta


def is_type(*types):
    return lambda data: any(m.get_type() in types for m in parse_datagram(data))


def test_sequence_gaps_count_exactly_the_frames_a_relay_dropped_not_the_ones_it_duplicated_or_reordered(
        sitl, start_gcs):
    relay = UdpRelay(("127.0.0.1", sitl.port), seed=SEED).start()
    try:
        g = start_gcs(link=f"udp:127.0.0.1:{relay.port}", wait_vehicle=False)
        g.wait_vehicle(timeout=20)
        r = g.request("POST", "/records", {"samples": 400})
        assert r.status == 202, r
        rec_id = r.json()["id"]
        time.sleep(0.3)  # sampling has begun (its first ATTITUDE came 10 ms after the start)
        before = relay.stats()[DOWN]
        # Duplicates, and frames held back 150 ms (some 40 sequence numbers) behind later ones...
        relay.set_impairment(Impairment(duplicate=0.1, reorder=0.1), DOWN)
        # ... and 5 frames lost: 3 ATTITUDE in a row (3 samples missing) and 2 SERVO_OUTPUT_RAW.
        for _ in range(3):
            relay.drop_next(DOWN, is_type("ATTITUDE"))
        for _ in range(2):
            relay.drop_next(DOWN, is_type("SERVO_OUTPUT_RAW"))
        g.wait_until("the 5 frames dropped", lambda: relay.stats()[DOWN]["dropped"] - before["dropped"] == 5, 2)
        time.sleep(1.0)  # a second of duplicates and reordering on the vehicle's clock
        relay.set_impairment(Impairment(), DOWN)  # the held-back frames land well before the end
        g.wait_until(f"record {rec_id} stored", lambda: g.get("/records")["active"] is None, 10, interval=0.2)
        meta = g.get(f"/records/{rec_id}")
        after = relay.stats()[DOWN]
    finally:
        relay.stop()
    assert after["dropped"] - before["dropped"] == 5, after
    assert after["duplicated"] - before["duplicated"] > 10 and after["reordered"] - before["reordered"] > 10, after
    assert meta["sequence_gaps"] == 5, meta
    assert sum(gap["missing"] for gap in meta["gaps"]) == 3, meta["gaps"]
    assert meta["frames_missed_by_station"] == 0, meta
