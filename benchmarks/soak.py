"""Soak: many consecutive synthesis calls in one process, and several processes at once.

    .venv/bin/python benchmarks/soak.py [--calls 200] [--procs 4] [--models DIR] [--out DIR]

Each call synthesises one sentence (speech + gesture, no video) with a different seed and
writes its output set; every output is then checked (wav readable and as long as the JSON
says, BVH frames = round(duration * fps), JSON complete). The resident set size is sampled
after the 10th call (warm: imports, caches) and after the last; growth must stay <= 10 %.
`--procs N` runs N such processes at once into one shared folder (distinct names).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SENTENCES = [
    "So, uh, I was thinking about this the other day.",
    "The weather was fine, and we walked to the river.",
    "Um, could you pass me the salt, please?",
    "[breath] It is, you know, quite simple once you see it.",
    "Right, [pause=0.4] let me explain how this works.",
]


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def check(out: Path, name: str) -> None:
    import soundfile as sf

    from text2behaviour.gesture.bvh import read_bvh
    from text2behaviour.pipeline.schema import read_record

    rec = read_record(out / f"{name}.json")  # any schema version
    info = sf.info(str(out / rec["files"]["wav"]))
    dur = info.frames / info.samplerate
    assert abs(dur - rec["duration_s"]) < 1e-6, name
    b = read_bvh(out / rec["files"]["bvh"][0])
    assert b.n_frames == round(dur * b.fps) == rec["n_frames"], name


def worker(calls: int, out: Path, tag: str, models: str | None) -> dict:
    import warnings

    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.outputs import write_outputs
    from text2behaviour.pipeline.synthesizer import Synthesizer

    warnings.simplefilter("ignore")
    s = Synthesizer.load(models)
    warm = None
    t0 = time.perf_counter()
    for i in range(calls):
        opts = SynthesisOptions(seed=i, video=False)
        name = f"{tag}_{i:04d}"
        write_outputs(s.synthesize(SENTENCES[i % len(SENTENCES)], opts), s, out, name)
        check(out, name)
        if i == min(9, calls - 1):
            warm = rss_mb()
    end = rss_mb()
    return {"tag": tag, "calls": calls, "seconds": round(time.perf_counter() - t0, 1), "rss_warm_mb": round(warm, 1),
            "rss_end_mb": round(end, 1), "growth_pct": round(100 * (end - warm) / warm, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--procs", type=int, default=4)
    ap.add_argument("--models", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    out = Path(a.out or tempfile.mkdtemp(prefix="t2b-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    if a.worker:
        print(json.dumps(worker(a.calls, out, a.worker, a.models)), flush=True)
        return
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}

    def run(tags: list[str]) -> list[dict]:
        cmd = [sys.executable, __file__, "--calls", str(a.calls), "--out", str(out)] + (
            ["--models", a.models] if a.models else [])
        procs = [subprocess.Popen([*cmd, "--worker", t], env=env, stdout=subprocess.PIPE, text=True) for t in tags]
        res = []
        for p in procs:
            stdout, _ = p.communicate()
            if p.returncode != 0:
                raise SystemExit(f"worker failed with exit {p.returncode}")
            res.append(json.loads(stdout.strip().splitlines()[-1]))
        return res

    print("one process:", json.dumps(run(["single"])[0]), flush=True)
    for r in run([f"p{k}" for k in range(a.procs)]):
        print(f"{a.procs} concurrent:", json.dumps(r), flush=True)
    leftovers = [p.name for p in out.iterdir() if p.name.startswith(".t2b-tmp.")]
    n = len(list(out.glob("*.json")))
    print(f"{n} output sets in {out}, {len(leftovers)} temporary files left")


if __name__ == "__main__":
    main()
