"""The gcs API fuzzed from its own OpenAPI document (/api/v1/openapi.json)
with schemathesis: every operation but the stream, with the bearer token so
that the writes (arm, disarm, kill, setpoint, parameters, records) are
exercised too, against a daemon with its built-in SITL vehicle. No answer
may be a 5xx, and every answer must be one the document gives for that
operation: status code, media type, body schema and headers.

Bounded and repeatable: a fixed number of examples per operation, generated
deterministically (schemathesis' --generation-deterministic: Hypothesis
derandomised, the same cases every run) with no example database, one
worker so that the vehicle sees the requests in the same order every run.
Each request is bounded by the daemon itself (a vehicle command is answered
within about 2 s, a cancel within 5 s) and by --request-timeout here.

The vehicle may well be armed, flown, killed or have its parameters changed
by the fuzzer: it is this test's own SITL vehicle (the daemon's data
directory is the test's temporary directory), nothing waits for a state of
it, and the daemon is stopped at the end whatever state it is in.

Fixtures are in conftest.py; environment as for test_gcs.py (GCS; the
vehicle is built into gcs). Python packages: requirements.txt (schemathesis).
"""

import json
import os
import subprocess
import sys
import time

import pytest

CHECKS = [
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_schema_conformance",
    "response_headers_conformance",
]
# Test cases per operation and phase (examples, coverage, fuzzing; the
# stateful phase chains operations through the document's inferred links).
MAX_EXAMPLES = int(os.environ.get("SCHEMA_MAX_EXAMPLES", "100"))
# Excluded from the run, each with its reason.
EXCLUDED_PATHS = {
    # A WebSocket when upgraded, else Server-Sent Events: the answer never
    # ends, so no check could ever read a whole body. test_gcs.py and
    # test_gcs_access.py test it with real clients.
    "/api/v1/stream": "an endless WebSocket / Server-Sent Events answer",
}


def schemathesis_command(gcs, report):
    cmd = [
        sys.executable, "-m", "schemathesis.cli", "run", f"{gcs.url}/api/v1/openapi.json",
        "--header", f"Authorization: Bearer {gcs.token}",
        "--checks", ",".join(CHECKS),
        "--max-examples", str(MAX_EXAMPLES),
        "--generation-deterministic",  # and so no example database
        "--workers", "1",
        "--request-timeout", "15",
        "--no-color",
        "--report", "json", "--report-json-path", str(report),
    ]
    for path in EXCLUDED_PATHS:
        cmd += ["--exclude-path", path]
    return cmd


@pytest.mark.timeout(300)
def test_fuzzed_requests_get_no_5xx_and_only_answers_the_openapi_document_gives(gcs, tmp_path):
    report = tmp_path / "schemathesis.json"
    env = dict(os.environ, NO_COLOR="1", COLUMNS="120")
    start = time.monotonic()
    try:
        run = subprocess.run(schemathesis_command(gcs, report), capture_output=True, text=True, timeout=240,
                             cwd=tmp_path, env=env, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
        pytest.fail(f"schemathesis still running after {e.timeout} s; gcs {gcs.state()}:\n{out[-6000:]}")
    elapsed = time.monotonic() - start
    out = run.stdout + run.stderr
    assert report.exists(), f"schemathesis wrote no report (exit {run.returncode}):\n{out[-6000:]}"
    r = json.loads(report.read_text())
    ops, cases = r["operations"], r["test_cases"]
    # Shown with -s, and by pytest when the test fails.
    print(f"schemathesis {r['schemathesis_version']}: {ops['tested']} of {ops['total']} operations, "
          f"{cases['generated']} test cases in {elapsed:.1f} s; gcs {gcs.state()}")
    assert run.returncode == 0 and r["exit_code"] == 0 and not r["failures"] and not r["errors"], \
        f"schemathesis found {cases['unique_failures']} failures, {len(r['errors'])} errors:\n{out[-12000:]}"
    assert r["complete"] and r["stop_reason"] == "completed", r["stop_reason"]
    assert ops["total"] - ops["selected"] == len(EXCLUDED_PATHS), ops
    assert ops["tested"] == ops["selected"] and not ops["errored"] and not ops["skipped"], ops
    assert gcs.state() == "running", gcs.log_tail()
