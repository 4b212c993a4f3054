"""`t2b serve` as a real process on a real socket, for tests: start it with any options, send
HTTP requests (any Host, or none), raw bytes, and WebSocket sessions; collect what came back."""

from __future__ import annotations

import http.client
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServeProcess:
    """`python -m text2behaviour.cli serve --models MODELS --port PORT *args`, ready when `GET /`
    answers. token: given as T2B_TOKEN (then every /api request here brings it unless told);
    env: more environment variables."""

    def __init__(self, models: Path, root: Path, *args: str, token: str | None = None, results: Path | None = None,
                 env: dict[str, str] | None = None):
        self.port, self.root, self.token = free_port(), Path(root), token
        extra_env = env or {}
        self.results = results
        self.out, self.err = open(self.root / "stdout", "wb"), open(self.root / "stderr", "wb")
        env = {k: v for k, v in os.environ.items() if k != "T2B_TOKEN"} | {"OMP_NUM_THREADS": "1"}
        if token is not None:
            env["T2B_TOKEN"] = token
        env |= extra_env
        argv = [sys.executable, "-m", "text2behaviour.cli", "serve", "--models", str(models), "--port", str(self.port),
                *(["--results", str(results)] if results is not None else []), *args]
        self.proc = subprocess.Popen(argv, env=env, stdout=self.out, stderr=self.err)
        for _ in range(600):
            if self.proc.poll() is not None:
                raise AssertionError(f"t2b serve ended with {self.proc.returncode}: {self.logs()}")
            try:
                if self.request("GET", "/", timeout=5)[0] == 200:
                    return
            except OSError:
                pass
            time.sleep(0.2)
        self.stop()
        raise AssertionError("t2b serve did not answer in 120 s")

    @property
    def host(self) -> str:
        return f"127.0.0.1:{self.port}"

    def auth(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def request(self, method: str, path: str, headers: dict | None = None, body: bytes | None = None,
                auth: bool = True, host: str | None = "", timeout: float = 60, source: str | None = None):
        """(status, headers with lower-case names, body) of one request. host: "" for 127.0.0.1:PORT,
        None for no Host header at all; source: the client address to connect from (127.0.0.x)."""
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout,
                                       source_address=(source, 0) if source else None)
        try:
            c.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
            h = {**({"Host": host or self.host} if host is not None else {}), **(self.auth() if auth else {}),
                 **(headers or {})}
            if body is not None and not any(k.lower() in ("content-length", "transfer-encoding") for k in h):
                h["Content-Length"] = str(len(body))
            for k, v in h.items():
                c.putheader(k, v)
            c.endheaders(body)
            r = c.getresponse()
            data = r.read()
        finally:
            c.close()
        return r.status, {k.lower(): v for k, v in r.getheaders()}, data

    def post(self, body, headers: dict | None = None, **kw):
        data = body if isinstance(body, bytes) else json.dumps(body).encode()
        return self.request("POST", "/api/synthesize", {"Content-Type": "application/json", **(headers or {})},
                            data, **kw)

    def raw(self, data: bytes, wait: float = 10.0) -> tuple[bytes, float]:
        """Send bytes on a new connection; (everything that came back until the server closed it,
        seconds until it did). Raises AssertionError if it is still open after `wait` s."""
        with socket.create_connection(("127.0.0.1", self.port), timeout=wait) as s:
            t = time.monotonic()
            if data:
                s.sendall(data)
            got = b""
            try:
                while part := s.recv(65536):
                    got += part
            except TimeoutError:
                raise AssertionError(f"connection still open after {wait} s; got {got[:200]!r}") from None
            except ConnectionResetError:
                pass
            return got, time.monotonic() - t

    def ws(self, path: str = "/api/stream", headers: dict | None = None, auth: bool = True, source: str | None = None,
           **kw):
        """A websockets.sync client connection (the token in Authorization unless told)."""
        from websockets.sync.client import connect

        sock = socket.create_connection(("127.0.0.1", self.port), timeout=30,
                                        source_address=(source, 0) if source else None)
        hdrs = {**(self.auth() if auth else {}), **(headers or {})}
        return connect(f"ws://{self.host}{path}", sock=sock, additional_headers=hdrs, open_timeout=30,
                       close_timeout=10, max_size=None, **kw)

    def logs(self) -> str:
        return (self.root / "stdout").read_text(errors="replace") + (self.root / "stderr").read_text(errors="replace")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.out.close(), self.err.close()


def session(ws, messages=(), timeout: float = 60) -> tuple[list, object]:
    """Send `messages` (dict: JSON text, bytes: a binary frame, str: raw text) on an open client
    connection, then read until the server closes it: (the JSON messages received, in order, with
    binary frames as their byte counts; the close frame received, or None when the connection
    dropped without one)."""
    from websockets.exceptions import ConnectionClosed

    for m in messages:
        ws.send(json.dumps(m) if isinstance(m, dict) else m)
    got: list = []
    try:
        while True:
            m = ws.recv(timeout=timeout)
            got.append(json.loads(m) if isinstance(m, str) else len(m))
    except ConnectionClosed as e:
        return got, e.rcvd
