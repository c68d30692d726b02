"""Who may use the gcs API, and how much a stream may take: Host names
against DNS rebinding, Origin on WebSocket upgrades, the token on a public
address and where it may come from, and the stream's bounds (client
message size, number of streams, filter size). Each against a real daemon
over loopback, with a real WebSocket client."""

import http.client
import os
import socket
import subprocess
import time

import pytest
import websocket  # websocket-client

from conftest import gcs_path
from test_gcs_hostile import rss_kib


def raw_get(port, path, headers):
    """A GET with exactly these headers (http.client would add its own Host)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        conn.putrequest("GET", path, skip_host=True)
        for k, v in headers.items():
            conn.putheader(k, v)
        conn.endheaders()
        r = conn.getresponse()
        return r.status, r.read().decode(errors="replace")
    finally:
        conn.close()


def test_a_dns_rebound_name_is_refused_and_addresses_are_not(start_gcs):
    g = start_gcs(wait_vehicle=False, extra_args=["--allow-host", "vetor.lan"])
    port = g.http_port
    # What a browser sends after attacker.example was rebound to 127.0.0.1.
    status, body = raw_get(port, "/api/v1/vehicle", {"Host": f"attacker.example:{port}"})
    assert status == 403 and "--allow-host" in body, (status, body)
    # The dashboard itself is no more open to it.
    assert raw_get(port, "/", {"Host": f"attacker.example:{port}"})[0] == 403
    for host in [f"127.0.0.1:{port}", f"localhost:{port}", f"vetor.lan:{port}", f"[::1]:{port}"]:
        assert raw_get(port, "/api/v1/vehicle", {"Host": host})[0] == 200, host


def test_a_websocket_from_another_origin_is_refused_and_the_dashboards_own_opens(gcs):
    url = f"ws://127.0.0.1:{gcs.http_port}/api/v1/stream?filter=%5EATTITUDE%24"
    with pytest.raises(websocket.WebSocketBadStatusException) as e:
        websocket.create_connection(url, timeout=3, origin="http://attacker.example")
    assert e.value.status_code == 403
    ws = websocket.create_connection(url, timeout=3, origin=f"http://127.0.0.1:{gcs.http_port}")
    try:
        assert '"ATTITUDE"' in ws.recv()
    finally:
        ws.close()


def test_a_non_loopback_address_needs_a_flag_and_then_every_api_request_the_token(start_gcs, tmp_path):
    port = socket.socket()
    port.bind(("127.0.0.1", 0))
    p = port.getsockname()[1]
    port.close()
    r = subprocess.run([gcs_path(), "--data-dir", str(tmp_path / "d"), "--http", f"0.0.0.0:{p}",
                        "--no-default-endpoints"], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "--http-public" in r.stderr, (r.returncode, r.stderr)
    g = start_gcs(wait_vehicle=False, http_host="0.0.0.0", extra_args=["--http-public"])
    assert g.wait_line("every API request needs the token", since=0)
    assert g.request("GET", "/vehicle", token=False).status == 401
    assert g.request("GET", "/vehicle", token="wrong-token-000").status == 401
    assert g.request("GET", "/vehicle").status == 200
    # The document and the dashboard's files hold no data.
    assert g.request("GET", "/openapi.json", token=False).status == 200
    assert raw_get(g.http_port, "/", {"Host": f"127.0.0.1:{g.http_port}"})[0] == 200
    # A browser's WebSocket cannot set headers: the token goes in the query.
    url = f"ws://127.0.0.1:{g.http_port}/api/v1/stream?filter=%5EHEARTBEAT%24"
    with pytest.raises(websocket.WebSocketBadStatusException) as e:
        websocket.create_connection(url, timeout=3)
    assert e.value.status_code == 401
    ws = websocket.create_connection(url + f"&access_token={g.token}", timeout=3)
    try:
        assert '"HEARTBEAT"' in ws.recv()
    finally:
        ws.close()


def test_the_token_comes_from_a_private_file_or_the_environment_and_a_loose_file_is_refused(start_gcs, tmp_path):
    tok = tmp_path / "token"
    fd = os.open(tok, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    os.write(fd, b"file-token-0123456789\n")
    os.close(fd)
    g = start_gcs(wait_vehicle=False, extra_args=["--token-file", str(tok)])
    g.token = "file-token-0123456789"
    assert g.request("POST", "/disarm").status != 401
    assert g.request("POST", "/disarm", token="env-token-0123456789").status == 401
    g.stop()
    # From the environment (what the test harness uses for every daemon).
    e = start_gcs(wait_vehicle=False, token="env-token-0123456789")
    assert e.request("POST", "/disarm").status != 401
    assert not any("visible to other users" in line for _, line in e.lines)
    e.stop()
    # A loose mode or a symbolic link: refused at start, the file untouched.
    data = tmp_path / "loose-data"
    data.mkdir()
    (data / "api-token").write_text("0123456789abcdef")
    os.chmod(data / "api-token", 0o644)

    def refused(*args):
        r = subprocess.run([gcs_path(), "--http", "127.0.0.1:0", "--no-default-endpoints", *args],
                           capture_output=True, text=True, timeout=20)
        assert r.returncode == 2, (args, r.returncode, r.stdout, r.stderr)
        return r.stderr

    assert "mode 0644" in refused("--data-dir", str(data))
    os.chmod(data / "api-token", 0o600)
    os.symlink(data / "api-token", data / "link")
    assert "symbolic link" in refused("--data-dir", str(tmp_path / "x"), "--token-file", str(data / "link"))
    assert (data / "api-token").read_text() == "0123456789abcdef"


def test_a_client_message_past_4_kib_closes_its_websocket_and_costs_no_memory(gcs):
    url = f"ws://127.0.0.1:{gcs.http_port}/api/v1/stream?filter=%5EATTITUDE%24"
    rss0 = rss_kib(gcs.proc.pid)
    closed = 0
    for _ in range(6):
        ws = websocket.create_connection(url, timeout=3)
        ws.recv()
        try:
            ws.send_binary(b"\0" * (64 << 20 if closed == 0 else 1 << 20))
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                ws.recv()  # frames until the server closes it
        except (websocket.WebSocketConnectionClosedException, ConnectionError, OSError):
            closed += 1
        finally:
            ws.close()
    assert closed == 6, "a stream took a message past its limit"
    rss1 = rss_kib(gcs.proc.pid)
    # Six 64 MiB messages were 398 MB before; now nothing is buffered.
    assert rss1 - rss0 < 32 << 10, (rss0, rss1)
    # A small message is fine and the stream goes on.
    ws = websocket.create_connection(url, timeout=3)
    try:
        ws.send("ping")
        assert '"ATTITUDE"' in ws.recv()
    finally:
        ws.close()


def test_streams_past_the_cap_are_refused_with_429_and_a_place_freed_is_taken(gcs):
    url = f"ws://127.0.0.1:{gcs.http_port}/api/v1/stream?filter=%5EHEARTBEAT%24"
    opened = [websocket.create_connection(url, timeout=3) for _ in range(32)]
    try:
        with pytest.raises(websocket.WebSocketBadStatusException) as e:
            websocket.create_connection(url, timeout=3)
        assert e.value.status_code == 429
        r = gcs.request("GET", "/stream", token=False)
        assert r.status == 429 and "32 streams" in r.json()["error"], r
        assert gcs.get("/link")["channels"]["streams"]["open"] == 32
        opened.pop().close()
        gcs.wait_until("a place freed", lambda: gcs.get("/link")["channels"]["streams"]["open"] == 31)
        opened.append(websocket.create_connection(url, timeout=3))
        assert '"HEARTBEAT"' in opened[-1].recv()
    finally:
        for ws in opened:
            ws.close()


def test_a_long_or_huge_filter_is_refused_at_once(gcs):
    r = gcs.request("GET", "/stream?filter=" + "A" * 10_000, token=False)
    assert r.status == 400 and "at most 256" in r.json()["error"], r
    r = gcs.request("GET", "/stream?filter=%5Cw%7B1000%7D%5Cw%7B1000%7D", token=False)
    assert r.status == 400 and "size limit" in r.json()["error"], r
    assert gcs.get("/link")["channels"]["streams"]["open"] == 0, "a refused stream holds no place"


def test_link_shows_every_taps_bound_and_its_drops_none_on_a_quiet_link(gcs):
    ch = gcs.get("/link")["channels"]
    for name in ("store", "tlog"):
        assert ch[name]["capacity"] > 0 and ch[name]["dropped"] == 0, ch
    assert ch["streams"]["max"] == 32
