"""gcs and rerun: live telemetry streamed to a headless rerun server over
gRPC, and each flight record saved as an .rrd that reads back in
rerun-sdk 0.36.3 with one entity path per quantity on the vehicle's clock,
and streamed to the server too, as the tree records/<id>/ beside the live
telemetry."""

import os
import subprocess
import time
from pathlib import Path

import pytest

from conftest import free_tcp_port
from test_gcs import take_record

# Imported, not skipped: a moved API must fail the suite (rerun-sdk is pinned).
import rerun.experimental as rr_exp  # noqa: E402


def rerun_cli():
    """The CLI binary itself (killing the Python wrapper could orphan it)."""
    import rerun
    exe = Path(rerun.__file__).parent.parent / "rerun_cli" / "rerun"
    assert exe.exists(), f"no rerun CLI in rerun-sdk at {exe}"
    return str(exe)


@pytest.fixture
def rerun_server(tmp_path):
    """`rerun --save` as a headless gRPC server on a free loopback port."""
    port = free_tcp_port()
    out = tmp_path / "live.rrd"
    env = dict(os.environ, CI="1", XDG_CONFIG_HOME=str(tmp_path / "xdg"))  # CI set: no analytics
    log = open(tmp_path / "rerun.log", "wb")
    proc = subprocess.Popen([rerun_cli(), "--save", str(out), "--bind", "127.0.0.1", "--port", str(port)],
                            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env)
    deadline = time.monotonic() + 20
    while b"Listening" not in (tmp_path / "rerun.log").read_bytes():
        assert proc.poll() is None and time.monotonic() < deadline, (tmp_path / "rerun.log").read_text()
        time.sleep(0.05)
    yield f"rerun+http://127.0.0.1:{port}/proxy", out
    proc.terminate()
    proc.wait(10)
    log.close()


def rows(path, entity):
    """Rows and vehicle_time values [s] of one entity in an .rrd (every recording in it)."""
    reader = rr_exp.RrdReader(str(path))
    n, times = 0, []
    stores = list(reader.recordings()) if hasattr(reader, "recordings") else [None]
    for store in stores:
        stream = reader.stream(store=store) if store is not None else reader.stream()
        for chunk in stream:
            if chunk.entity_path != entity or chunk.is_static:
                continue
            rb = chunk.to_record_batch()
            n += chunk.num_rows
            times += [t.total_seconds() for t in rb.column(rb.schema.get_field_index("vehicle_time")).to_pylist()]
    return n, sorted(times)


def test_a_record_reads_back_from_its_rrd_with_one_row_per_sample_on_vehicle_time(start_gcs, rerun_server):
    url, live = rerun_server
    gcs = start_gcs(extra_args=["--rerun", url])
    r = gcs.request("POST", "/records", {"samples": 200, "period_s": 0.01})
    assert r.status == 202, r
    rec_id = r.json()["id"]
    meta = gcs.wait_until("the record written", lambda: gcs.request("GET", f"/records/{rec_id}", token=False).status == 200
                          and gcs.get(f"/records/{rec_id}"), timeout=20)
    assert meta["files"]["rrd"] == f"{rec_id}.rrd"
    download = gcs.request("GET", f"/records/{rec_id}.rrd", token=False)
    assert download.status == 200 and len(download.body) > 1000
    rrd = gcs.data_dir / "records" / f"{rec_id}.rrd"
    csv = gcs.request("GET", f"/records/{rec_id}.csv", token=False).text.strip().splitlines()
    header = csv[0].split(",")
    known = lambda col: sum(1 for line in csv[1:] if line.split(",")[header.index(col)] != "")
    for entity, col in [("/attitude/roll/measured", "roll_rad"), ("/attitude/pitch/setpoint", "pitch_sp_rad"),
                        ("/rates/r/measured", "r_rad_s"), ("/motors/1", "esc1_us")]:
        n, times = rows(rrd, entity)
        # One row per sample with a known value (the first setpoint or motor message can come after
        # the first sample: SERVO_OUTPUT_RAW is 20 Hz).
        assert n == known(col) and n >= meta["sample_count"] - 10, (entity, n, known(col), meta["sample_count"])
        steps = {round(b - a, 4) for a, b in zip(times, times[1:])}
        assert steps == {0.01}, (entity, steps)
    # On the vehicle's clock: the first sample is at the record's start time_boot_ms.
    n, times = rows(rrd, "/attitude/roll/measured")
    assert abs(times[0] - meta["start_time_boot_ms"] / 1000) < 1e-6


def test_live_telemetry_reaches_the_rerun_server(start_gcs, rerun_server):
    url, live = rerun_server
    gcs = start_gcs(extra_args=["--rerun", url])
    gcs.wait_until("telemetry in the live file", lambda: live.exists() and rows(live, "/attitude/roll/measured")[0] > 100,
                   timeout=20, interval=0.5)
    n, times = rows(live, "/attitude/roll/measured")
    assert 0.009 < (times[-1] - times[0]) / (n - 1) < 0.011, "ATTITUDE at 100 Hz on vehicle_time"
    assert rows(live, "/motors/4")[0] > 5


def test_a_record_streams_to_the_live_server_as_the_tree_records_id_on_vehicle_time(start_gcs, rerun_server):
    url, live = rerun_server
    gcs = start_gcs(extra_args=["--rerun", url])
    meta = take_record(gcs, {"samples": 150, "period_s": 0.01})
    rec_id = meta["id"]
    csv = gcs.request("GET", f"/records/{rec_id}.csv", token=False).text.strip().splitlines()
    header = csv[0].split(",")
    cells = [line.split(",") for line in csv[1:]]
    tree = f"/records/{rec_id}"
    gcs.wait_until("the record in the live recording",
                   lambda: live.exists() and rows(live, f"{tree}/attitude/roll/measured")[0] == meta["sample_count"],
                   timeout=20, interval=0.5)
    # Each sample at its own vehicle time: the record's start time_boot_ms plus its time_s.
    t0 = meta["start_time_boot_ms"] / 1000
    _, times = rows(live, f"{tree}/attitude/roll/measured")
    expected = [t0 + float(c[header.index("time_s")]) for c in cells]
    assert max(abs(a - b) for a, b in zip(times, expected)) < 1e-6 and len(times) == len(expected)
    for entity, col in [("attitude/pitch/setpoint", "pitch_sp_rad"), ("rates/r/measured", "r_rad_s"),
                        ("motors/1", "esc1_us"), ("thrust/setpoint", "thrust")]:
        known = sum(1 for c in cells if c[header.index(col)] != "")
        assert known > 0 and rows(live, f"{tree}/{entity}")[0] == known, (entity, known)
