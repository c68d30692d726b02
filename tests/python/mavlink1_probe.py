"""A MAVLink 1 ground station for test_sitl.py. Run with MAVLINK20 unset:
    python mavlink1_probe.py PORT
Sends heartbeats and one PARAM_REQUEST_READ (index 0) to the vehicle on
127.0.0.1:PORT for at most 5 s and prints, as JSON, what came back."""

import json
import os
import sys
import time

assert "MAVLINK20" not in os.environ, "pymavlink would speak MAVLink 2"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sys.argv[1]}", source_system=255, source_component=190)
conn.first_byte = False  # don't let a MAVLink 2 reply switch this client to MAVLink 2
seen = {"HEARTBEAT": False, "ATTITUDE": False, "PARAM_VALUE": None, "magic": set()}
deadline = time.monotonic() + 5
next_beat = requested = 0
while time.monotonic() < deadline and not (seen["HEARTBEAT"] and seen["ATTITUDE"] and seen["PARAM_VALUE"]):
    if time.monotonic() >= next_beat:
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
        next_beat = time.monotonic() + 0.5
    m = conn.recv_match(blocking=True, timeout=0.1)
    if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != 1:
        continue
    seen["magic"].add(m.get_msgbuf()[0])
    if m.get_type() in ("HEARTBEAT", "ATTITUDE"):
        seen[m.get_type()] = True
    if m.get_type() == "HEARTBEAT" and not requested:
        conn.mav.param_request_read_send(1, 1, b"", 0)
        requested = True
    if m.get_type() == "PARAM_VALUE":
        seen["PARAM_VALUE"] = {"param_id": m.param_id, "param_index": m.param_index, "param_count": m.param_count}
seen["magic"] = sorted(seen["magic"])
print(json.dumps(seen))
