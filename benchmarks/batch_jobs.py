"""Batch throughput: items per minute of `t2b batch --no-video` with --jobs 1 and --jobs 2 (one
thread per process), runs interleaved, fresh output folders each run (nothing skipped).

    .venv/bin/python benchmarks/batch_jobs.py [--items 8] [--reps 2] [--models DIR]

Whole-process times: they include each process's start-up and model loading (once per worker).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, median, run_process, summary, t2b_exe  # noqa: E402
from pipeline_e2e import SENTENCES  # noqa: E402

PROMPTS = SENTENCES  # the same ten sentences as the end-to-end benchmark


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--items", type=int, default=8)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--models", default=None)
    a = ap.parse_args()
    res = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        prompts = d / "prompts.txt"
        prompts.write_text("\n".join((PROMPTS * (a.items // len(PROMPTS) + 1))[: a.items]) + "\n")
        n = 0
        for _ in range(a.reps):
            for jobs in res:
                n += 1
                cmd = [t2b_exe(), "batch", str(prompts), "-o", str(d / f"out{n}"), "--no-video", "--jobs", str(jobs)]
                cmd += ["--models", a.models] if a.models else []
                res[jobs].append(run_process(cmd)[0])  # wall: throughput is what jobs buy
    print(machine())
    ipm = {j: a.items / median(v) * 60 for j, v in res.items()}
    for j, v in res.items():
        print(f"  --jobs {j}: median {median(v):6.1f} s for {a.items} items = {ipm[j]:5.1f} items/minute")
    print(f"  speed-up 2 jobs / 1 job: {ipm[2] / ipm[1]:.2f}")
    summary([{"name": f"batch --jobs 1 / --jobs 2 ({a.items} sentences)", "value": f"{ipm[1]:.1f} / {ipm[2]:.1f}",
              "unit": "items/min", "target": "", "met": None, "note": f"speed-up {ipm[2] / ipm[1]:.2f}"}])


if __name__ == "__main__":
    main()
