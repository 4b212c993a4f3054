"""`t2b serve` as a real process: it removes only the results it wrote (a user's folders and
files in --results stay, whatever their names), kept results stay within their byte budget,
slow and idle connections and WebSockets are closed, and one client address cannot hold the
worker and the whole queue (issue 33)."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest

from tests.adversarial.hostile import tiny_models

from .serve_process import ServeProcess, session

SHORT = "Hello there."
LONG_STREAM = "Hello there. " + "[pause=5] " * 12  # a minute of speech: a stream paced by --lead runs that long
IDS = ["0123456789abcdef0123456789abcdef", "fedcba9876543210fedcba9876543210", "00000000000000000000000000000000"]
MARKER = ".t2b-serve-result"


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return tiny_models(tmp_path_factory.mktemp("serve_resources") / "models")


def _error(status, headers, body, want):
    assert status == want and headers["content-type"] == "application/json", (status, body)
    err = json.loads(body)
    assert err["status"] == want and isinstance(err["error"], str) and "\n" not in err["error"] and err["error"]
    return err


def _plant(results: Path, outside: Path) -> dict[Path, bytes]:
    """A user's things in the results folder (and one outside it, reached by a link); path -> content."""
    planted: dict[Path, bytes] = {}

    def put(p: Path, data: bytes) -> None:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
        planted[p] = data

    for i in range(55):
        put(results / f"user{i:02d}" / "notes.txt", f"precious {i}".encode())
    for rid in IDS:  # the user's folders named like result ids, holding files named like results
        for name in ("utt.wav", "utt.bvh", "utt.json"):
            put(results / rid / name, f"user's {name}".encode())
    put(results / "abcdefabcdefabcdefabcdefabcdefab" / MARKER, b"11111111111111111111111111111111\n")  # not its id
    put(results / "abcdefabcdefabcdefabcdefabcdefab" / "utt.wav", b"user's")
    put(results / "notes.txt", b"top-level file")
    put(results / "99999999999999999999999999999999", b"a file named like an id")
    put(outside / "kept" / "utt.wav", b"outside the results folder")
    os.symlink(outside / "kept", results / "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa")
    return planted


def _intact(planted: dict[Path, bytes]) -> None:
    missing = [str(p) for p, data in planted.items() if not p.is_file() or p.read_bytes() != data]
    assert not missing, missing


def _own(results: Path) -> list[Path]:
    return [d for d in results.iterdir() if not d.is_symlink() and d.is_dir() and (d / MARKER).is_file()
            and (d / MARKER).read_text().strip() == d.name]


def test_results_pruning_removes_only_the_servers_own_results(models, tmp_path):
    """Before: a POST into a --results folder of 55 user folders deleted 6 of them (pruning kept
    the newest 50 folders of any kind), and the user's id-named folders were served as results."""
    results = tmp_path / "results"
    planted = _plant(results, tmp_path / "outside")
    srv = ServeProcess(models, tmp_path, results=results)
    try:
        ids = []
        for i in range(3):
            status, _, body = srv.post({"text": SHORT, "seed": i})
            assert status == 200, body
            ids.append(json.loads(body)["id"])
        with srv.ws() as ws:
            got, close = session(ws, [{"type": "start", "text": SHORT}])
        assert got[-1]["type"] == "done" and close is not None and close.code == 1000, got[-1:]
        ids.append(got[-1]["id"])
        _intact(planted)
        assert sorted(d.name for d in _own(results)) == sorted(ids)
        for rid in ids:
            assert (results / rid / MARKER).read_text().strip() == rid
            assert srv.request("GET", f"/api/results/{rid}/utt.wav")[0] == 200
        for rid in [*IDS, "abcdefabcdefabcdefabcdefabcdefab", "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"]:
            _error(*srv.request("GET", f"/api/results/{rid}/utt.wav"), 404)  # not the server's: never served
    finally:
        srv.stop()
    _intact(planted)


def test_kept_results_stay_within_the_byte_budget_and_only_own_files_go(models, tmp_path):
    """--results-mb bounds the bytes of the kept results (oldest own ones out first); a result of
    an earlier run is the server's too, but a file the user put into its folder stays."""
    results = tmp_path / "results"
    planted = _plant(results, tmp_path / "outside")
    earlier = results / "0123456789abcdef0123456789abcdee"
    earlier.mkdir()
    for name in ("utt.wav", "utt.bvh", "utt.json"):
        (earlier / name).write_bytes(b"x" * 1000)
    (earlier / MARKER).write_text(earlier.name + "\n")
    (earlier / "mine.txt").write_text("the user's")
    budget = 60_000  # a result here is about 22 kB
    srv = ServeProcess(models, tmp_path, "--results-mb", str(budget / 1e6), results=results)
    try:
        assert srv.request("GET", f"/api/results/{earlier.name}/utt.wav")[0] == 200  # adopted
        limits = json.loads(srv.request("GET", "/api/models")[2])["limits"]
        assert limits["results_mb"] == budget / 1e6
        ids = []
        for i in range(8):
            status, _, body = srv.post({"text": "Hello there, my friend.", "seed": i})
            assert status == 200, body
            ids.append(json.loads(body)["id"])
            own = _own(results)
            assert sum(f.stat().st_size for d in own for f in d.iterdir()) <= budget
        assert {d.name for d in _own(results)} == set(ids[-len(_own(results)):]) and len(_own(results)) >= 2
        _error(*srv.request("GET", f"/api/results/{ids[0]}/utt.wav"), 404)
        assert srv.request("GET", f"/api/results/{ids[-1]}/utt.wav")[0] == 200
        assert sorted(os.listdir(earlier)) == ["mine.txt"]  # its results went, the user's file stayed
        _intact(planted)

        before = set(os.listdir(results))
        err = _error(*srv.post({"text": "Hi. [pause=2]"}), 413)  # 2 s of audio: 88 kB of wav alone
        assert "--results-mb" in err["error"] and set(os.listdir(results)) == before
        with srv.ws() as ws:
            got, close = session(ws, [{"type": "start", "text": "Hi. [pause=2]"}])
        assert got[-1]["type"] == "error" and got[-1]["status"] == 413 and "--results-mb" in got[-1]["error"], got[-1]
        assert close is not None and close.code == 1008
        assert set(os.listdir(results)) == before
        assert srv.request("GET", f"/api/results/{ids[-1]}/utt.wav")[0] == 200
    finally:
        srv.stop()
    _intact(planted)


def test_the_output_duration_limit_is_a_one_line_422_before_any_work(models, tmp_path):
    """The pipeline's output limit (T2B_MAX_OUTPUT_S, core/limits.py) over the API: refused before
    synthesis with one line naming it, over POST and over the WebSocket (an error and a close
    frame); no result folder is left."""
    results = tmp_path / "results"
    srv = ServeProcess(models, tmp_path, results=results, env={"T2B_MAX_OUTPUT_S": "5"})
    try:
        pauses = "Hi. " + "[pause=10] " * 150  # 1.5 kB of text, 25 minutes of audio
        t = time.monotonic()
        err = _error(*srv.post({"text": pauses}), 422)
        assert "T2B_MAX_OUTPUT_S" in err["error"] and "5 s" in err["error"] and time.monotonic() - t < 10, err
        with srv.ws() as ws:
            got, close = session(ws, [{"type": "start", "text": pauses}], timeout=30)
        events = [m for m in got if isinstance(m, dict)]
        assert events[-1]["type"] == "error" and events[-1]["status"] == 422, events[-1:]
        assert "T2B_MAX_OUTPUT_S" in events[-1]["error"] and "\n" not in events[-1]["error"]
        assert close is not None and close.code == 1008
        assert not list(results.iterdir())
        assert srv.post({"text": SHORT})[0] == 200  # under the limit
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def timed(models, tmp_path_factory):
    srv = ServeProcess(models, tmp_path_factory.mktemp("timed"), "--read-timeout", "2")
    yield srv
    srv.stop()


HEAD = b"POST /api/synthesize HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"


@pytest.mark.parametrize("case, data, answer", [
    ("nothing sent", b"", b""),
    ("half a head", b"GET /api/models HTTP/1.1\r\nHost: 127.0.0.1\r\n", b" 408 "),
    ("half a body", HEAD + b"Content-Length: 100\r\n\r\n{\"te", b" 408 "),
    ("a body after a refusal", b"POST /api/synthesize HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: text/plain\r\n"
                               b"Content-Length: 1000\r\n\r\nabc", b" 415 "),
])
def test_slow_and_idle_connections_are_closed(timed, case, data, answer):
    """Before: each of these connections was still open after 30 s (no header or body timeout)."""
    got, seconds = timed.raw(data, wait=10)
    assert seconds < 5, (case, seconds)
    assert answer in got.split(b"\r\n", 1)[0] if answer else got == b"", (case, got[:200])
    if answer and answer != b" 415 ":
        body = json.loads(got.split(b"\r\n\r\n", 1)[1])
        assert body["status"] == 408 and "within 2 s" in body["error"], body


def test_a_head_sent_byte_by_byte_is_cut_off_at_the_deadline(timed):
    import socket

    with socket.create_connection(("127.0.0.1", timed.port), timeout=10) as s:
        t = time.monotonic()
        head = b"GET /api/models HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 100
        got = b""
        for b in head:
            try:
                s.sendall(bytes([b]))
            except OSError:
                break
            time.sleep(0.05)
            if time.monotonic() - t > 6:
                break
        try:
            got = s.recv(4096)
        except OSError:
            pass
        assert b" 408 " in got.split(b"\r\n", 1)[0] and time.monotonic() - t < 6, got


def test_an_idle_kept_alive_connection_is_closed(timed):
    import socket

    with socket.create_connection(("127.0.0.1", timed.port), timeout=15) as s:
        s.sendall(b"GET /api/models HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        got = b""
        while b"\r\n\r\n" not in got:
            got += s.recv(65536)
        t = time.monotonic()
        while part := s.recv(65536):
            got += part
        assert got.startswith(b"HTTP/1.1 200") and time.monotonic() - t < 8


def test_an_idle_websocket_gets_an_error_and_a_close_frame(timed):
    """Before: a WebSocket that never sent its start message was still open after 30 s."""
    with timed.ws() as ws:
        t = time.monotonic()
        got, close = session(ws, timeout=10)
    assert time.monotonic() - t < 5
    assert [m["type"] for m in got] == ["error"] and got[0]["status"] == 408 and "within 2 s" in got[0]["error"]
    assert close is not None and close.code == 1008


def test_one_client_cannot_hold_the_worker_and_the_whole_queue(models, tmp_path):
    """--workers 1 --queue 4: one address may have 2 jobs running or waiting; its third is 429 at
    once, while another address still gets a place. Before: one client's long streams took the
    worker and all four queue places."""
    srv = ServeProcess(models, tmp_path)
    try:
        with srv.ws() as a1, srv.ws() as a2:
            a1.send(json.dumps({"type": "start", "text": LONG_STREAM}))
            assert json.loads(a1.recv(timeout=30))["type"] == "start"  # running: it holds the worker for a minute
            a2.send(json.dumps({"type": "start", "text": LONG_STREAM}))  # waiting
            time.sleep(0.5)
            err = _error(*srv.post({"text": SHORT}, timeout=10), 429)
            assert "this client" in err["error"] and "(2)" in err["error"], err
            with srv.ws() as a3:
                got, close = session(a3, [{"type": "start", "text": SHORT}], timeout=10)
            assert got[0]["type"] == "error" and got[0]["status"] == 429 and close is not None and close.code == 1008
            other: dict = {}
            t = threading.Thread(target=lambda: other.update(r=srv.post({"text": SHORT}, source="127.0.0.2",
                                                                         timeout=90)))
            t.start()
            time.sleep(1.0)
            assert t.is_alive(), other  # another address waits for the worker instead of a 429
            a1.close()
            a2.close()
            t.join(90)
            assert other["r"][0] == 200, other["r"]
        assert json.loads(srv.request("GET", "/api/models")[2])["limits"]["client_jobs"] == 2
    finally:
        srv.stop()
