"""Shared pieces of the performance benchmarks: test texts, machine description, timing of
whole processes (wall time and peak RSS), and the SUMMARY line that benchmarks/summary.py
(`make bench`) collects into one table."""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

# 576 characters of read prose with one breath and one filler (about the issue 16 paragraph size).
PARAGRAPH_600 = (
    "The old lighthouse keeper climbed the spiral stairs every evening, just as the sun dipped "
    "below the grey horizon. He had done this for nearly forty years, and, um, he knew every creak "
    "of the iron steps by heart. [breath] Some nights the wind howled so loudly that he could "
    "barely hear himself think, but the lamp still had to be lit. Ships depended on it, and so did "
    "the small fishing boats that came home late with their nets full. When the light finally "
    "turned, sweeping its long beam across the water, he sat down with a cup of tea, listened to "
    "the sea and waited for dawn."
)
SENTENCE = "Hello, and welcome to the demonstration."


def t2b_exe() -> str:
    return str(Path(sys.executable).parent / "t2b")


def machine() -> str:
    """One line: CPU model, logical CPUs, load average now (runnable processes: above the CPU
    count, every process waits for a core)."""
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{model}, {os.cpu_count()} logical CPUs, load average {load:.1f}"


def bench_env() -> dict[str, str]:
    """Environment for timed child processes: bytecode caching on (as for any installed
    package), whatever PYTHONDONTWRITEBYTECODE the caller had."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run_process(cmd: list[str], env: dict[str, str] | None = None,
                stdin: bytes | None = None) -> tuple[float, float, float]:
    """Run `cmd` to completion; (wall seconds, peak RSS in MB, CPU seconds) of that child.

    On a shared machine the CPU seconds (user + system, all threads) are the steadier
    figure: wall time there is mostly waiting for a core."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env or bench_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         stdin=subprocess.PIPE if stdin is not None else None)
    if stdin is not None:
        p.stdin.write(stdin)
        p.stdin.close()
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    err = p.stderr.read().decode(errors="replace")
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])}... failed ({p.returncode}): {err.strip()[-400:]}")
    return wall, usage.ru_maxrss / 1024, usage.ru_utime + usage.ru_stime


def median(xs) -> float:
    return float(statistics.median(xs))


def summary(rows: list[dict]) -> None:
    """Print the machine-readable line benchmarks/summary.py collects. Each row: name, value,
    unit, target (text), met (bool or None), note."""
    print("SUMMARY " + json.dumps({"machine": machine(), "rows": rows}))


def add_gesture_data_args(ap) -> None:
    """The demo gesture data a gesture benchmark reads: --model (default: the installed one),
    --corpus, --speech, --heldout and --unseen (held-out utterances used)."""
    ap.add_argument("--model", default=None)
    ap.add_argument("--corpus", default="data/demo/gesture")
    ap.add_argument("--speech", default="data/demo/speech")
    ap.add_argument("--heldout", default="data/demo/gesture-heldout.txt")
    ap.add_argument("--unseen", type=int, default=20)

