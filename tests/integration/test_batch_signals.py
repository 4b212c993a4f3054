"""Real `t2b batch` / `t2b gesture DIR` processes stopped by signals (issue 33): workers never
outlive their parent (SIGKILL included), SIGINT, SIGTERM and SIGHUP stop a run within 2 s, and
summary.json then counts what is on disk."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.adversarial import hostile

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

T2B = str(Path(sys.executable).with_name("t2b"))
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return hostile.tiny_models(tmp_path_factory.mktemp("signals") / "models")


def _prompts(tmp: Path, n: int = 300) -> Path:
    p = tmp / "p.txt"
    p.write_text("".join(f"Prompt number {k}, um, with a few more words to speak.\n" for k in range(n)))
    return p


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _descendants(pid: int) -> list[int]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int(Path(d, "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.append(k)
            todo.append(k)
    return out


def _records(out: Path) -> set[str]:
    """Finished items: their NAME.json (not a temporary .t2b-tmp.* file being written)."""
    return {p.stem for p in out.glob("*.json") if not p.name.startswith(".")} - {"summary"}


def _default_signals() -> None:
    """In the child before exec: SIGINT and SIGHUP at their defaults, as in a terminal. A test run
    started in the background (`make test &`, nohup) has them ignored, the child would inherit
    that, and t2b rightly keeps a signal ignored that it was started with."""
    for sig in (signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def _start(argv, out: Path, **kw) -> subprocess.Popen:
    kw = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "preexec_fn": _default_signals, **kw}
    return subprocess.Popen([T2B, *argv], env=ENV, text=True, **kw)


def _wait_for_records(proc, out: Path, n: int = 2, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while len(_records(out)) < n:
        assert proc.poll() is None, proc.stderr and proc.stderr.read()
        assert time.monotonic() < deadline, "no item finished in time"
        time.sleep(0.05)


def _gone_within(pids, seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        left = [p for p in pids if _alive(p)]
        if not left:
            return []
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def _kill_all(pids) -> None:
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass


def _batch(prompts: Path, out: Path, models: Path, *extra: str) -> list[str]:
    return ["batch", str(prompts), "-o", str(out), "--models", str(models), "--no-video", *extra]


@pytest.mark.parametrize("video", [False, True], ids=["no-video", "video"])
def test_sigkill_of_a_jobs_2_batch_leaves_no_process_of_ours_alive(models, tmp_path, video):
    out = tmp_path / "out"
    argv = _batch(_prompts(tmp_path), out, models, "--jobs", "2")
    if video:
        argv.remove("--no-video")
    proc = _start(argv, out, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # orphans would hold a pipe
    kids: list[int] = []
    try:
        _wait_for_records(proc, out)
        kids = _descendants(proc.pid)
        assert len(kids) >= 2, kids  # the workers (and the resource tracker, any ffmpeg)
        proc.kill()
        proc.wait()
        left = _gone_within(kids, 2.0)
        assert left == [], f"still running 2 s after the parent's SIGKILL: {left}"
        n = len(_records(out))
        time.sleep(0.5)
        assert len(_records(out)) == n  # nobody writes into the folder any more
    finally:
        proc.kill()
        _kill_all(kids)


def test_a_worker_whose_parent_dies_exits_by_polling_where_the_kernel_cannot_tell_it(tmp_path):
    """The portable half of batch_pool.watch_parent (the kernel's PR_SET_PDEATHSIG switched off)."""
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(f"""
        import subprocess, sys, time
        child = subprocess.Popen([sys.executable, "-c", '''
        import os, sys, time
        sys.path.insert(0, {str(Path.cwd())!r})
        sys.platform = "not-linux"  # no prctl: only the polling thread
        from text2behaviour.pipeline.batch_pool import watch_parent
        watch_parent(os.getppid())
        print("watching", flush=True)
        time.sleep(60)
        '''], stdout=sys.stdout)
        print(child.pid, flush=True)
        time.sleep(60)
    """))
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        child = int(parent.stdout.readline())
        assert parent.stdout.readline().strip() == "watching"
        parent.kill()
        parent.wait()
        assert _gone_within([child], 2.0) == [], "the child outlived its parent by 2 s"
    finally:
        parent.kill()
        _kill_all([child] if "child" in locals() else [])


def _stopped(proc, sig: int, out: Path, group: bool = False) -> tuple[float, str]:
    kids = _descendants(proc.pid)
    t = time.monotonic()
    (os.killpg if group else os.kill)(proc.pid, sig)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        _kill_all(kids)
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"still running 10 s after {signal.Signals(sig).name}")
    took = time.monotonic() - t
    assert _gone_within(kids, 1.0) == [], "workers outlived the stopped run"
    return took, err


def _summary_counts_the_disk(out: Path, total: int) -> dict:
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["total"] == total
    assert set(s["done"]) == _records(out), (len(s["done"]), len(_records(out)))
    return s


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_signal_stops_a_batch_within_2_s_and_the_summary_counts_what_is_on_disk(models, tmp_path, sig, jobs):
    out = tmp_path / "out"
    proc = _start(_batch(_prompts(tmp_path), out, models, "--jobs", jobs), out)
    _wait_for_records(proc, out)
    took, err = _stopped(proc, getattr(signal, sig), out)
    assert took < 2.0, f"{sig} took {took:.1f} s"
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert "Traceback" not in err and ("interrupted" if sig == "SIGINT" else f"stopped by {sig}") in err, err
    s = _summary_counts_the_disk(out, 300)
    assert 2 <= len(s["done"]) < 300 and s["failed"] == []


def test_ctrl_c_to_the_process_group_stops_a_jobs_2_batch_quietly(models, tmp_path):
    out = tmp_path / "out"
    proc = _start(_batch(_prompts(tmp_path), out, models, "--jobs", "2"), out, start_new_session=True)
    _wait_for_records(proc, out)
    took, err = _stopped(proc, signal.SIGINT, out, group=True)
    assert took < 2.0 and proc.returncode == 130, (took, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err  # the workers ignore it
    _summary_counts_the_disk(out, 300)


def test_a_stopped_batch_resumes_where_the_disk_says(models, tmp_path):
    out = tmp_path / "out"
    prompts = _prompts(tmp_path, 40)
    proc = _start(_batch(prompts, out, models, "--jobs", "2"), out)
    _wait_for_records(proc, out)
    _stopped(proc, signal.SIGTERM, out)
    before = _summary_counts_the_disk(out, 40)
    r = subprocess.run([T2B, *_batch(prompts, out, models, "--jobs", "2")], env=ENV, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert sorted(s["skipped"]) == sorted(before["done"]) and len(s["done"]) + len(s["skipped"]) == 40


def test_a_worker_killed_under_its_item_fails_that_item_and_the_run_goes_on(models, tmp_path):
    out = tmp_path / "out"
    proc = _start(_batch(_prompts(tmp_path, 30), out, models, "--jobs", "2"), out)
    _wait_for_records(proc, out, n=1)
    workers = [k for k in _descendants(proc.pid) if "resource_tracker" not in Path(f"/proc/{k}/cmdline").read_text()]
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    s = json.loads((out / "summary.json").read_text())
    assert [f["error"] for f in s["failed"]] == ["internal error: its worker process was killed by SIGKILL, "
                                                 "perhaps out of memory"], s["failed"]
    assert len(s["done"]) == 29 and s["interrupted"] is False


def test_sigterm_stops_a_gesture_folder_run_and_writes_its_summary(models, tmp_path):
    rec = tmp_path / "rec"
    rec.mkdir()
    for k in range(60):
        hostile.wav(rec / f"r{k:03d}.wav", seconds=2.0)
    out = tmp_path / "out"
    proc = _start(["gesture", str(rec), "-o", str(out), "--models", str(models), "--no-video"], out)
    _wait_for_records(proc, out)
    took, err = _stopped(proc, signal.SIGTERM, out)
    assert took < 2.0 and proc.returncode == 143, (took, err)
    s = _summary_counts_the_disk(out, 60)
    assert 2 <= len(s["done"]) < 60
