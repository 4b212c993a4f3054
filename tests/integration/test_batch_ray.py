"""`t2b batch --ray` (issue 32): without Ray one line naming the extra; on a Ray cluster that the
test starts on 127.0.0.1 (a head and a second node, one CPU each), a worker process killed
mid-run loses no item, leaves no partial file, writes no set twice, and the outputs are byte
for byte those of `--jobs 1`. On the shipped models, tiny texts, mixed options and seeds."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.output_schema import check
from text2behaviour.cli import app

BIN = Path(sys.executable).parent
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0"}
STYLES = [None, {"height": 0.8}, "speed=0.3", {"radius": 0.2, "height": 0.4}]
ITEMS = [{"id": f"it{k:02d}", "text": t, **({"seed": 100 + k} if k % 3 == 0 else {}),
          **({"style": STYLES[k % 4]} if STYLES[k % 4] else {}), **({"temperature": 0.5} if k % 5 == 1 else {}),
          **({"samples": 2} if k == 4 else {}), **({"fps": 30} if k == 7 else {})}
         for k, t in enumerate(["Hi.", "Bye now.", "Okay.", "Yes.", "No way.", "Fine.", "Sure.", "Right.",
                                "Well, um, hello.", "See you.", "Thanks.", "Good.", "Great, uh, yes.", "Indeed.",
                                "Not now.", "Later."])]


def _prompts(tmp: Path) -> Path:
    p = tmp / "p.jsonl"
    p.write_text("".join(json.dumps(i) + "\n" for i in ITEMS))
    return p


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if not p.name.startswith("summary")}


def test_without_ray_the_flag_is_one_line_naming_the_extra(tmp_path):
    fake = tmp_path / "noray" / "ray"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('No module named ray')\n")
    r = subprocess.run([sys.executable, "-m", "text2behaviour.cli", "batch", str(_prompts(tmp_path)), "-o",
                        str(tmp_path / "o"), "--ray", "local"], capture_output=True, text=True, timeout=120,
                       env={**ENV, "PYTHONPATH": str(tmp_path / "noray")})
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1, r.stderr
    assert "pip install 'text2behaviour[ray]'" in err[0] and "--ray" in err[0]
    assert not (tmp_path / "o").exists()


def test_a_bad_address_is_one_line(tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'text2behaviour[ray]'; the dev extra has it)")
    r = CliRunner().invoke(app, ["batch", str(_prompts(tmp_path)), "-o", str(tmp_path / "o"), "--ray", "no such/x"])
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1 and "--ray takes local" in r.output


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ours(marker: str) -> list[int]:
    """Processes of the cluster this test started: they carry its marker in their environment."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if marker.encode() in (d / "environ").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


def _with_descendants(pids: list[int]) -> list[int]:
    """pids and every process below them (Ray's agents do not carry the marker of their raylet)."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    found, todo = set(pids), list(pids)
    while todo:
        p = todo.pop()
        for child, ppid in parent.items():
            if ppid == p and child not in found:
                found.add(child)
                todo.append(child)
    return sorted(found)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


@pytest.fixture
def cluster(tmp_path):
    """`ray start --head` and a second node on 127.0.0.1, one CPU each, with token authentication
    (what `ray start` asks for since Ray 2.59: the token in RAY_AUTH_TOKEN of every node and of the
    driver, the environment the test gets); every process of it is stopped (by its pid: no `ray
    stop`, which would end other users' Ray too) at the end."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'text2behaviour[ray]'; the dev extra has it)")
    import secrets

    marker = f"T2B_TEST_CLUSTER={uuid.uuid4().hex}"
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    env = {**ENV, **auth, marker.split("=")[0]: marker.split("=")[1]}
    port, temp = _free_port(), Path("/tmp") / f"ray-t2b-{uuid.uuid4().hex[:8]}"
    common = ["--num-cpus", "1", "--node-ip-address", "127.0.0.1", "--disable-usage-stats"]
    try:
        subprocess.run([str(BIN / "ray"), "start", "--head", "--port", str(port), "--include-dashboard", "false",
                        "--temp-dir", str(temp), *common], env=env, check=True, capture_output=True, timeout=120)
        subprocess.run([str(BIN / "ray"), "start", "--address", f"127.0.0.1:{port}", *common], env=env, check=True,
                       capture_output=True, timeout=120)
        yield f"127.0.0.1:{port}", marker, {**ENV, **auth}
    finally:
        started = _with_descendants(_ours(marker))  # while they still have their parents
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for pid in sorted(set(started) | set(_with_descendants(_ours(marker)))):
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            time.sleep(1.0)
        import shutil

        shutil.rmtree(temp, ignore_errors=True)


def test_a_worker_killed_mid_run_loses_no_item_on_a_two_node_cluster(tmp_path, cluster):
    address, marker, env = cluster
    prompts = _prompts(tmp_path)
    no_token = {k: v for k, v in ENV.items() if not k.startswith("RAY_AUTH")}
    r = subprocess.run([str(BIN / "t2b"), "batch", str(prompts), "-o", str(tmp_path / "nt"), "--no-video", "--ray",
                        address], env=no_token, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr  # a driver without the cluster's token
    assert r.stderr.strip().splitlines()[-1].startswith(f"error: --ray {address}: cannot connect to Ray"), r.stderr
    ref = tmp_path / "ref"
    r = CliRunner().invoke(app, ["batch", str(prompts), "-o", str(ref), "--no-video"])
    assert r.exit_code == 0, r.output

    out = tmp_path / "ray"
    proc = subprocess.Popen([str(BIN / "t2b"), "batch", str(prompts), "-o", str(out), "--no-video", "--ray", address,
                             "--jobs", "2"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    inodes: dict[str, int] = {}  # each NAME.json as first seen: a second write would replace it
    killed = None
    deadline = time.monotonic() + 240
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            for p in out.glob("it*.json") if out.is_dir() else []:
                try:
                    inodes.setdefault(p.name, p.stat().st_ino)
                except FileNotFoundError:
                    pass
            if killed is None and len(inodes) >= 2:
                busy = [p for p in _ours(marker) if _cmdline(p).startswith("ray::BatchActor.run")]
                if busy:
                    killed = busy[0]
                    os.kill(killed, signal.SIGKILL)
            time.sleep(0.02)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "no Ray worker was seen running an item"
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr, stderr
    s = json.loads((out / "summary.json").read_text())
    check(s, "batch_summary")
    ids = [i["id"] for i in ITEMS]
    assert s["done"] == ids and s["skipped"] == [] and s["failed"] == [] and s["interrupted"] is False, s
    assert list(s["digests"]) == ids and f"{len(ids)} done" in stdout
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")], "partial files left"
    for p in out.glob("it*.json"):  # every set written once: the record first seen is the one there
        assert inodes.get(p.name, p.stat().st_ino) == p.stat().st_ino, f"{p.name} was written twice"
    assert _files(out) == _files(ref)  # byte for byte the --jobs 1 run, the killed item included


def test_ray_is_imported_only_by_the_ray_runner_and_only_when_used():
    import ast

    root = Path(__file__).resolve().parents[2] / "text2behaviour"
    where = []
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "ray" or n.startswith("ray.") for n in names):
                where.append((path.relative_to(root).as_posix(), node.col_offset))
    assert where and {p for p, _ in where} == {"pipeline/batch_ray.py"}, where
    assert all(col > 0 for _, col in where), "batch_ray.py imports ray at module level"
    r = subprocess.run([sys.executable, "-c", "import sys, text2behaviour.cli, text2behaviour.pipeline.batch_ray; "
                        "print('ray' in sys.modules)"], capture_output=True, text=True, env=ENV, timeout=60)
    assert r.stdout.strip() == "False", r.stderr
