"""Long text: whole-process `t2b tts` on 600 and 6 000 characters, wall time and peak RSS of the
child process, runs interleaved; the time ratio shows whether cost is linear in length.

    .venv/bin/python benchmarks/long_text.py [--reps 2] [--models DIR]

Target (issue 16): peak RSS at 6 000 characters <= 1.0 GB; time per character at 6 000 no
higher than at 600 (ratio of the two wall times <= ~10).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import PARAGRAPH_600, machine, median, run_process, summary, t2b_exe  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--models", default=None)
    a = ap.parse_args()
    texts = {"600": PARAGRAPH_600, "6000": " ".join([PARAGRAPH_600] * 10)}
    res = {k: [] for k in texts}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cmds = {}
        for k, t in texts.items():
            (d / f"{k}.txt").write_text(t)
            cmds[k] = [t2b_exe(), "tts", "--text-file", str(d / f"{k}.txt"), "-o", str(d / f"{k}.wav")]
            cmds[k] += ["--models", a.models] if a.models else []
        for _ in range(a.reps):
            for k, c in cmds.items():
                res[k].append(run_process(c))
    print(machine())
    wall = {k: median(w for w, _, _ in v) for k, v in res.items()}
    rss = {k: max(r for _, r, _ in v) for k, v in res.items()}
    cpu = {k: median(c for _, _, c in v) for k, v in res.items()}
    for k in texts:
        print(f"  {len(texts[k]):5d} characters: wall {wall[k]:7.2f} s, CPU {cpu[k]:7.2f} s, peak RSS {rss[k]:6.0f} MB")
    ratio = cpu["6000"] / cpu["600"]
    print(f"  CPU 6000 / 600: {ratio:.2f}, wall {wall['6000'] / wall['600']:.2f} "
          "(10 = linear; each includes the fixed start-up cost once)")
    summary([
        {"name": f"peak RSS, t2b tts {len(texts['6000'])} characters", "value": round(rss["6000"]), "unit": "MB",
         "target": "<= 1000",
         "met": rss["6000"] <= 1000, "note": f"600 characters: {rss['600']:.0f} MB"},
        {"name": f"CPU time {len(texts['6000'])} / {len(texts['600'])} characters", "value": round(ratio, 2),
         "unit": "x", "target": "<= 10 (linear)",
         "met": ratio <= 10, "note": f"{cpu['600']:.1f} s and {cpu['6000']:.1f} s CPU"},
    ])


if __name__ == "__main__":
    main()
