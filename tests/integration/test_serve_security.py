"""`t2b serve` as a real process on a real socket: the Host allow-list (DNS rebinding), the
WebSocket Origin check, exact JSON media types, the access token (never logged nor answered),
no absolute paths in answers, and the start-up refusals (one line, exit code)."""

import base64
import json
import os
import socket
import subprocess
import sys
import time

import pytest

from .pipeline_models import build_models
from .serve_process import ServeProcess, free_port

TOKEN = "t0ken-for-the-security-tests-9f8e7d"
EXTRA_HOST = "viewer.example"  # given with --allow-host
SEEN: list[bytes] = []  # every answer (status line, headers, body): the token must be in none


def _cli(*args, env=None, timeout=90):
    env = {k: v for k, v in (env or os.environ).items() if k != "T2B_TOKEN"} | {"OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "text2behaviour.cli", "serve", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return build_models(tmp_path_factory.mktemp("security"))


class Server(ServeProcess):
    """t2b serve with the token, --allow-host EXTRA_HOST and a results folder; every answer is
    recorded in SEEN, and handshake() sends a raw WebSocket upgrade request."""

    def __init__(self, models, root):
        super().__init__(models, root, "--allow-host", EXTRA_HOST, token=TOKEN, results=root / "results")

    def request(self, *args, **kw):
        status, headers, data = super().request(*args, **kw)
        SEEN.append(f"{status} {headers}".encode() + data)
        return status, headers, data

    def handshake(self, path="/api/stream", host=None, origin=None, auth=True) -> tuple[int, bytes]:
        """A raw WebSocket upgrade request: (status, the answer's head and any body read)."""
        lines = [f"GET {path} HTTP/1.1", f"Host: {host or self.host}", "Upgrade: websocket", "Connection: Upgrade",
                 f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}", "Sec-WebSocket-Version: 13"]
        lines += [f"Origin: {origin}"] * (origin is not None) + [f"Authorization: Bearer {TOKEN}"] * auth
        with socket.create_connection(("127.0.0.1", self.port), timeout=30) as s:
            s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
            data = b""
            while b"\r\n\r\n" not in data:
                part = s.recv(4096)
                if not part:
                    break
                data += part
            if not data.startswith(b"HTTP/1.1 101"):
                s.settimeout(2)
                try:
                    while part := s.recv(4096):
                        data += part
                except OSError:
                    pass
        SEEN.append(data)
        return int(data.split(b" ", 2)[1]), data


@pytest.fixture(scope="module")
def server(models, tmp_path_factory):
    srv = Server(models, tmp_path_factory.mktemp("serve_proc"))
    yield srv
    srv.stop()


@pytest.mark.parametrize("host", ["evil.example", "evil.example:{port}", "127.0.0.1.evil.example:{port}",
                                  "localhost.evil.example", "[::2]:{port}", "", "127.0.0.1:{port}@evil.example",
                                  "localhost@evil.example:{port}", "127.0.0.1:{port}/x"])
def test_a_foreign_host_gets_421_over_http_and_websocket(server, host):
    host = host.format(port=server.port)
    status, headers, body = server.request("GET", "/api/models", headers={"Host": host})
    assert status == 421 and headers["content-type"] == "application/json", (status, body)
    err = json.loads(body)
    assert err["status"] == 421 and "--allow-host" in err["error"]
    assert server.request("GET", "/", headers={"Host": host})[0] == 421
    if host:
        status, data = server.handshake("/api/stream", host=host)
        assert status == 421 and b" 101 " not in data, data


@pytest.mark.parametrize("host", ["127.0.0.1:{port}", "127.0.0.1", "localhost:{port}", "LocalHost", "[::1]:{port}",
                                  EXTRA_HOST, f"{EXTRA_HOST}:{{port}}"])
def test_allowed_hosts_are_answered(server, host):
    status, _, body = server.request("GET", "/api/models", headers={"Host": host.format(port=server.port)})
    assert status == 200 and json.loads(body)["fps"] == 20.0


@pytest.mark.parametrize("origin", ["http://evil.example", "https://evil.example:8443", "null",
                                    "http://127.0.0.1.evil.example", "http://[::1"])
def test_a_cross_origin_websocket_handshake_is_refused(server, origin):
    status, data = server.handshake("/api/stream", origin=origin)
    assert status == 403 and b" 101 " not in data and b"cross-origin" in data, data


def test_a_same_origin_or_originless_websocket_handshake_is_accepted(server):
    for origin in (f"http://127.0.0.1:{server.port}", f"http://localhost:{server.port}", None):
        status, data = server.handshake("/api/stream", origin=origin)
        assert status == 101, data


@pytest.mark.parametrize("content_type", ["text/plain; application/json",
                                          "application/x-www-form-urlencoded; x=application/json",
                                          "application/jsonx", "multipart/form-data; boundary=application/json", ""])
def test_json_posts_need_exactly_the_json_media_type(server, content_type):
    before = set(os.listdir(server.results))
    headers = {"Content-Type": content_type} if content_type else {}
    status, _, body = server.request("POST", "/api/synthesize", headers=headers, body=b'{"text": "Hi."}')
    assert status == 415 and json.loads(body)["status"] == 415, body
    assert set(os.listdir(server.results)) == before  # nothing synthesised


def test_a_cross_origin_simple_post_never_synthesises(server):
    before = set(os.listdir(server.results))
    for ct in ("text/plain", "application/json"):
        status, _, _ = server.request("POST", "/api/synthesize", body=b'{"text": "Hi."}',
                                      headers={"Content-Type": ct, "Origin": "http://evil.example"})
        assert status == 403
    assert set(os.listdir(server.results)) == before


def _strings(x):
    if isinstance(x, str):
        yield x
    elif isinstance(x, dict):
        for v in x.values():
            yield from _strings(v)
    elif isinstance(x, list):
        for v in x:
            yield from _strings(v)


def test_no_answer_or_result_names_an_absolute_path(server):
    status, _, body = server.request("GET", "/api/models")
    info = json.loads(body)
    assert status == 200 and info["models"]["tts"]["path"] == "tts-tiny.safetensors"
    assert not [s for s in _strings(info) if s.startswith("/")], info
    json_utf8 = {"Content-Type": "Application/JSON; charset=utf-8"}  # the media type is case-insensitive
    status, _, body = server.request("POST", "/api/synthesize", headers=json_utf8, body=b'{"text": "Hi there."}')
    assert status == 200, body
    d = json.loads(body)
    rec = json.loads(server.request("GET", d["json_url"])[2])
    on_disk = json.loads((server.results / d["id"] / "utt.json").read_text())
    assert rec == on_disk and rec["models"]["gesture"]["path"] == "gesture-tiny.safetensors"
    assert not [s for s in _strings(rec) if s.startswith("/")], rec


@pytest.mark.parametrize("path", ["/api/models", "/api/results/0123456789abcdef0123456789abcdef/utt.json"])
def test_without_the_token_the_api_answers_401(server, path):
    for headers in ({}, {"Authorization": "Bearer wrong-token-of-some-length"}, {"Authorization": TOKEN},
                    {"Authorization": f"Basic {TOKEN}"}):
        status, h, body = server.request("GET", path, headers=headers, auth=False)
        assert status == 401 and json.loads(body)["status"] == 401 and h.get("www-authenticate") == "Bearer"
    assert server.request("GET", f"{path}?token=wrong", auth=False)[0] == 401
    status, _, _ = server.request("POST", "/api/synthesize", headers={"Content-Type": "application/json"},
                                  body=b'{"text": "Hi."}', auth=False)
    assert status == 401
    assert server.handshake("/api/stream", auth=False)[0] == 401
    assert server.handshake("/api/stream?token=wrong", auth=False)[0] == 401


def test_with_the_token_the_api_answers_and_the_viewer_needs_none(server):
    assert server.request("GET", "/api/models")[0] == 200  # Authorization: Bearer
    assert server.request("GET", f"/api/models?token={TOKEN}", auth=False)[0] == 200
    assert server.handshake(f"/api/stream?token={TOKEN}", auth=False)[0] == 101
    status, _, page = server.request("GET", f"/?token={TOKEN}", auth=False)
    assert status == 200 and b"viewer.js" in page and b'name="referrer" content="no-referrer"' in page
    assert server.request("GET", "/static/viewer.js", auth=False)[0] == 200
    assert server.request("GET", f"/api/results/x/y?token={TOKEN}", auth=False)[0] == 404


def test_the_token_is_in_no_answer_and_no_log(server):
    """Last in this file: it stops the server, so that everything it wrote is in the logs."""
    server.request("GET", f"/api/nothing?token={TOKEN}&x=1", auth=False)
    server.request("POST", f"/api/synthesize?token={TOKEN}", headers={"Content-Type": "application/json"},
                   body=b'{"text": 5}', auth=False)
    server.handshake(f"/api/stream?token={TOKEN}", origin="http://evil.example", auth=False)
    server.stop()
    logs = server.logs()
    assert "t2b serve: http://127.0.0.1" in logs  # the logs were captured
    assert TOKEN not in logs, logs
    assert SEEN and not [a for a in SEEN if TOKEN.encode() in a]


def _one_line_error(r, code):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == code and len(lines) == 1 and lines[0].startswith("error: "), (r.returncode, r.stderr)
    return lines[0]


def test_a_non_loopback_bind_without_a_token_refuses_to_start(models):
    t = time.monotonic()
    r = _cli("--host", "0.0.0.0", "--port", str(free_port()), "--models", str(models))
    line = _one_line_error(r, 2)
    assert "--token" in line and "T2B_TOKEN" in line and "t2b serve: http" not in r.stderr + r.stdout
    assert time.monotonic() - t < 60
    line = _one_line_error(_cli("--host", "0.0.0.0", "--token", "short", "--models", str(models)), 2)
    assert "--token" in line and "short" not in line


def test_start_up_errors_are_one_line_with_their_exit_code(models, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        line = _one_line_error(_cli("--port", str(busy.getsockname()[1]), "--models", str(models)), 6)
        assert "in use" in line
    line = _one_line_error(_cli("--host", "no such host!", "--models", str(models)), 2)
    assert "--host" in line
    (tmp_path / "file").write_text("x")
    line = _one_line_error(_cli("--results", str(tmp_path / "file"), "--port", str(free_port()),
                                "--models", str(models)), 2)
    assert "--results" in line
