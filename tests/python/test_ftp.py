"""MAVLink FTP and component metadata on the SITL vehicle, with the real
clients: pymavlink's mavftp (direct, through gcs, and over a lossy UDP
relay), MAVProxy's ftp module, and MAVSDK's component metadata plugin
(what QGroundControl does: COMPONENT_METADATA, the general file, the
parameter file, xz). Every parameter of the vehicle's table must be in the
metadata with its unit and range.

Needs: FC_SITL and GCS (debug or release builds)."""
import asyncio
import json
import lzma
import math
import os
import queue
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

from conftest import GcsClient, Link
from faultlink import Impairment, UdpRelay
from pymavlink import mavftp, mavutil
from pymavlink.dialects.v20 import common as mavlink

FILES = ("general.json", "parameters.json.xz")


def ftp_crc(data):
    """MAVLink FTP's CRC-32 (initial value 0, no final xor)."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def mavftp_get(port, remote, local, settings=()):
    """pymavlink's MAVFTP: `get` of one file from the vehicle at `port`."""
    master = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=250, source_component=190)
    try:
        # The vehicle learns a UDP client from its packets: beat until it answers.
        deadline = time.monotonic() + 10
        while True:
            master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if master.wait_heartbeat(timeout=0.5):
                break
            assert time.monotonic() < deadline, "no heartbeat"
        ftp = mavftp.MAVFTP(master, target_system=master.target_system, target_component=master.target_component,
                            settings=mavftp.MAVFTPSettings([(k, type(v), v) for k, v in settings]) if settings else None)
        ret = ftp.cmd_get([remote, str(local)])
        assert ret.error_code == mavftp.FtpError.Success, ret.error_code
        ret = ftp.process_ftp_reply("get", timeout=60)
        assert ret.error_code == mavftp.FtpError.Success, ret.error_code
        listing = ftp.cmd_list(["/"])
        crc = ftp.cmd_crc([remote])
        return listing, crc
    finally:
        master.close()


def read_metadata(directory):
    general = json.loads((directory / "general.json").read_bytes())
    params = json.loads(lzma.decompress((directory / "parameters.json.xz").read_bytes()))
    return general, params


def same_f32(a, b):
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-30)


def check_every_parameter(params, param_table):
    assert params["version"] == 1
    by_name = {p["name"]: p for p in params["parameters"]}
    assert set(by_name) == set(param_table), "every parameter of the table, no other"
    for p in param_table.values():
        m = by_name[p["name"]]
        assert m["type"] == {"REAL32": "Float", "INT32": "Int32"}[p["type"]], m
        assert all(same_f32(m[k], p[k]) for k in ("min", "max", "default")), (m, p)
        assert m.get("units", "") == p["unit"] and m["group"] == p["group"], (m, p)
        assert m["shortDesc"] and p["doc"].startswith(m["shortDesc"].rstrip(".")), m


def test_pymavlink_reads_the_metadata_files_direct_and_through_gcs(sitl, param_table, tmp_path, start_gcs):
    for via, port in (("direct", sitl.port), ("gcs", None)):
        if via == "gcs":
            gcs = start_gcs(link=f"udp:127.0.0.1:{sitl.port}", clients=1)
            port = GcsClient(gcs).port
        out = tmp_path / via
        out.mkdir()
        for name in FILES:
            mavftp_get(port, "/" + name, out / name)
        general, params = read_metadata(out)
        crc = general["metadataTypes"][0]["fileCrc"]
        assert general["version"] == 1 and general["metadataTypes"][0]["type"] == 1, general
        assert general["metadataTypes"][0]["uri"] == "mftp://parameters.json.xz"
        assert crc == ftp_crc((out / "parameters.json.xz").read_bytes()), "the general file names the parameter file's CRC"
        check_every_parameter(params, param_table)


def test_a_burst_over_a_lossy_link_still_delivers_the_file_whole(sitl, param_table, tmp_path):
    """20 % loss, duplicates, reordering, corruption and delay both ways:
    pymavlink reads the gaps again; the file arrives byte for byte."""
    relay = UdpRelay(("127.0.0.1", sitl.port), Impairment.netem(), seed=5)
    relay.start()
    try:
        local = tmp_path / "parameters.json.xz"
        mavftp_get(relay.port, "/parameters.json.xz", local)
        check_every_parameter(json.loads(lzma.decompress(local.read_bytes())), param_table)
        stats = relay.stats()
        assert sum(d["dropped"] for d in stats.values()) > 0, f"the relay lost nothing: {stats}"
    finally:
        relay.stop()


def test_the_vehicle_refuses_writes_unknown_files_and_operations_with_the_specifications_codes(sitl):
    link = Link(sitl)
    try:
        link.wait_until_talking()

        def ftp(seq, opcode, path=b"", session=0, offset=0, size=None):
            payload = bytes([seq & 0xFF, seq >> 8, session, opcode, len(path) if size is None else size, 0, 0, 0]) \
                + offset.to_bytes(4, "little") + path
            mark = link.mark()
            link.send(link.mav.file_transfer_protocol_encode(0, 1, 1, list(payload.ljust(251, b"\0"))))
            reply = link.wait("FILE_TRANSFER_PROTOCOL", lambda m: m.payload[0] | m.payload[1] << 8 == seq + 1,
                              since=mark, what=f"for FTP opcode {opcode}")
            return bytes(reply.payload)
        NAK = 129
        cases = [(6, b"/new.txt", 9), (7, b"/general.json", 9), (8, b"/general.json", 9), (9, b"/logs", 9),
                 (4, b"/missing.json", 10), (3, b"/logs", 10), (5, b"", 4), (16, b"/", 7)]
        for i, (opcode, path, code) in enumerate(cases):
            r = ftp(100 + 2 * i, opcode, path, session=9)
            assert (r[3], r[4], r[5], r[12]) == (NAK, 1, opcode, code), (opcode, list(r[:13]))
            assert r[2] == 9, "the session byte is echoed"
        r = ftp(200, 5, size=240)
        assert (r[3], r[12]) == (NAK, 3), "more than 239 data bytes: InvalidDataSize"
    finally:
        link.close()


def test_mavproxy_ftp_module_gets_the_metadata(sitl, param_table, tmp_path):
    local = tmp_path / "got.json.xz"
    proc = subprocess.Popen(
        [sys.executable, str(Path(sys.executable).with_name("mavproxy.py")),
         f"--master=udpout:127.0.0.1:{sitl.port}", f"--state-basedir={tmp_path}",
         "--logfile=mavproxy/mav.tlog"],
        cwd=tmp_path, env={**os.environ, "HOME": str(tmp_path), "PYTHONUNBUFFERED": "1"},
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.rstrip()) for line in proc.stdout], daemon=True).start()
    output = []
    try:
        deadline = time.monotonic() + 60
        asked = False
        while time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
                output.append(line)
            except queue.Empty:
                line = ""
            # The ftp module is loaded by default; ask once the vehicle is there.
            if not asked and any("Detected vehicle" in l for l in output):
                proc.stdin.write(f"ftp get /parameters.json.xz {local}\n")
                proc.stdin.flush()
                asked = True
            if asked and any(l.startswith("Wrote ") and str(local) in l for l in output):
                break
        assert local.exists(), "MAVProxy did not get the file:\n" + "\n".join(output[-30:])
        # It says "Wrote" before it closes the file.
        deadline = time.monotonic() + 5
        while True:
            try:
                text = lzma.decompress(local.read_bytes())
                break
            except lzma.LZMAError:
                assert time.monotonic() < deadline, "MAVProxy's file stayed short of the vehicle's"
                time.sleep(0.1)
        check_every_parameter(json.loads(text), param_table)
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_mavsdk_finds_the_parameter_metadata_as_qgroundcontrol_does(sitl, param_table):
    """MAVSDK's component metadata plugin: COMPONENT_METADATA, then the
    general file and the xz parameter file over FTP, decompressed."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.component_metadata import ComponentMetadataAsync
    from mavsdk.plugins.component_metadata.component_metadata import MetadataType

    async def run():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await asyncio.wait_for(sdk.add_any_connection(f"udpout://127.0.0.1:{sitl.port}"), 5)
            system = await asyncio.wait_for(sdk.first_autopilot(timeout_s=10), 12)
            assert system is not None
            meta = ComponentMetadataAsync(system)
            await meta.request_autopilot_component()
            async def parameter_update():
                async for u in meta.subscribe_metadata_available():
                    if u.type == MetadataType.PARAMETER:
                        return u
            update = await asyncio.wait_for(parameter_update(), 30)
            return update.json_metadata
    params = json.loads(asyncio.run(run()))
    check_every_parameter(params, param_table)
