"""Cold start: whole-process wall time of `t2b synth "Hello." --no-video` next to its floor
(`python -c "import torch"`) and `t2b --help`, runs interleaved; plus an import-time profile
of the synth path (`python -X importtime`), top packages by self time.

    .venv/bin/python benchmarks/cold_start.py [--reps 5] [--models DIR] [--baseline OTHER/t2b]

--baseline times another installation's `t2b synth` in the same interleaved runs (e.g. the
main branch's venv) and prints this tree's time over it. Since the default engines are numpy
(docs/performance.md), `import torch` is no floor any more; it is timed as the reference it was.

Child processes run with bytecode caching on (as an installed package has). Target (issue 16):
cold `t2b synth "Hello." --no-video` <= 2.5 s.
"""

from __future__ import annotations

import argparse
import collections
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import bench_env, machine, median, run_process, summary, t2b_exe  # noqa: E402


def import_profile(cmd: list[str], top: int = 8) -> list[tuple[str, float]]:
    """Self import time per top-level package (ms) of `python -X importtime` running cmd."""
    r = subprocess.run([sys.executable, "-X", "importtime", *cmd], env=bench_env(), capture_output=True, text=True)
    tot: collections.Counter = collections.Counter()
    for line in r.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*(\S+)", line)
        if m:
            tot[m[2].split(".")[0]] += int(m[1]) / 1000
    return tot.most_common(top)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--models", default=None)
    ap.add_argument("--baseline", default=None, help="another t2b executable, timed interleaved")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        args = ["synth", "Hello.", "-o", tmp, "--no-video"] + (["--models", a.models] if a.models else [])
        synth = [t2b_exe(), *args]
        cmds = {
            "import torch": [sys.executable, "-c", "import torch"],
            "t2b --help": [t2b_exe(), "--help"],
            "t2b synth --no-video": synth,
        }
        if a.baseline:
            cmds["baseline synth"] = [a.baseline, *args]
        for c in cmds.values():  # warm the file and bytecode caches
            run_process(c)
        times = {k: [] for k in cmds}
        for _ in range(a.reps):
            for k, c in cmds.items():
                times[k].append(run_process(c))
        prof = import_profile(["-c", "import sys; from text2behaviour.cli import main; "
                               f"sys.argv = {synth!r}; main()"])
    print(machine())
    med = {k: median(w for w, _, _ in v) for k, v in times.items()}
    cpu = {k: median(c for _, _, c in v) for k, v in times.items()}
    for k, v in med.items():
        walls = [w for w, _, _ in times[k]]
        print(f"  {k:22s} median wall {v:6.2f} s (min {min(walls):.2f}, max {max(walls):.2f}), "
              f"CPU {cpu[k]:6.2f} s, {a.reps} runs")
    print(f"  synth / import torch: {med['t2b synth --no-video'] / med['import torch']:.2f} "
          "(the default engines import no torch)")
    print("  import self time by package (synth path): " + ", ".join(f"{n} {ms:.0f} ms" for n, ms in prof))
    v, vc = med["t2b synth --no-video"], cpu["t2b synth --no-video"]
    print(f"  CPU: synth {vc:.2f} s, import torch {cpu['import torch']:.2f} s, ratio {vc / cpu['import torch']:.2f}")
    rows = []
    if a.baseline:
        b, bc = med["baseline synth"], cpu["baseline synth"]
        print(f"  synth / baseline ({a.baseline}): wall {v / b:.2f}, CPU {vc / bc:.2f} (baseline {b:.2f} s wall, "
              f"{bc:.2f} s CPU)")
        rows.append({"name": "cold synth / baseline", "value": round(v / b, 2), "unit": "x", "target": "",
                     "met": None, "note": f"CPU ratio {vc / bc:.2f}; baseline {b:.2f} s wall"})
    summary([
        {"name": "cold t2b synth \"Hello.\" --no-video", "value": round(v, 2), "unit": "s wall", "target": "<= 2.5",
         "met": v <= 2.5, "note": f"CPU {vc:.2f} s; import torch alone {med['import torch']:.2f} s wall, "
                                  f"{cpu['import torch']:.2f} s CPU"},
        {"name": "cold synth / import torch", "value": round(v / med["import torch"], 2), "unit": "x",
         "target": "", "met": None, "note": f"t2b --help {med['t2b --help']:.2f} s"},
        *rows,
    ])


if __name__ == "__main__":
    main()
