"""The seed's gesture evaluation figures for the shipped model (the IVA 2020 comparison):
training motion vs motion generated from natural speech vs from synthetic speech (our TTS
reading the same sentences), through `t2b evaluate gesture` (jerk, acceleration, hand-speed
histograms + Hellinger, hand peak velocities across the N samples, gesture-space plot).

    .venv/bin/python recipes/demo/gesture_eval.py --data data/demo --out eval/gesture \
        [--models text2behaviour/assets/models] [--clips 20] [--samples 2] [--extra-wav real.wav ...]

Natural speech: the utterances `make_motion.py --holdout` kept out of training
(<data>/gesture-heldout.txt), wavs from <data>/speech; their transcripts (metadata.csv) are
read by the TTS for the synthetic set. Reference: --clips training BVHs (every k-th one).
Writes <out>/{reference,natural,synthetic}/*.bvh and <out>/report/ (report.md, report.json,
hand_speed.png, gesture_space.png).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from text2behaviour.core.audio import read_audio
from text2behaviour.core.io import ensure_dir
from text2behaviour.evaluation.gesture_report import evaluate_gesture, format_gesture_report
from text2behaviour.gesture.bvh import write_bvh
from text2behaviour.pipeline.options import SynthesisOptions
from text2behaviour.pipeline.synthesizer import Synthesizer


def _name(uid: str, i: int) -> str:
    """NAME.bvh, NAME_2.bvh, ... (the sample naming t2b evaluate gesture groups for diversity)."""
    return f"{uid}.bvh" if i == 0 else f"{uid}_{i + 1}.bvh"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("data/demo"))
    ap.add_argument("--models", type=Path, default=None)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--clips", type=int, default=20, help="held-out utterances (and training reference clips)")
    ap.add_argument("--samples", type=int, default=2)
    ap.add_argument("--extra-wav", type=Path, nargs="*", default=[], help="more natural recordings (any rate)")
    a = ap.parse_args(argv)
    held = [x.strip() for x in (a.data / "gesture-heldout.txt").read_text().splitlines() if x.strip()][: a.clips]
    text = {}
    for line in (a.data / "speech" / "metadata.csv").read_text(encoding="utf-8").splitlines():
        parts = line.split("|")
        text[parts[0]] = parts[-1]
    s = Synthesizer.load(a.models)
    opts = SynthesisOptions(seed=0, samples=a.samples, video=False)  # the default temperature and smoothing
    g = s.gesture_model
    ref = ensure_dir(a.out / "reference")
    train = sorted((a.data / "gesture").glob("*.bvh"))
    for p in train[:: max(1, len(train) // a.clips)][: a.clips]:
        dst = ref / p.name
        if not dst.exists():
            os.symlink(p.resolve(), dst)
    nat, syn = ensure_dir(a.out / "natural"), ensure_dir(a.out / "synthetic")
    natural = [(uid, a.data / "speech" / "wavs" / f"{uid}.wav") for uid in held]
    natural += [(p.stem, p) for p in a.extra_wav]
    for uid, path in natural:
        wav, sr = read_audio(path)
        for i, m in enumerate(s.gesture(wav, sr, opts)):
            write_bvh(nat / _name(uid, i), g.to_bvh(m))
    for uid in held:
        r = s.synthesize(text[uid], opts)
        for i, m in enumerate(r.motions):
            write_bvh(syn / _name(uid, i), g.to_bvh(m))
    rep = evaluate_gesture(ref, [nat, syn], a.out / "report")
    print(format_gesture_report(rep))
    return 0


if __name__ == "__main__":
    sys.exit(main())
