"""Measure candidate teachers: pocketsphinx WER and synthesis speed on N sentences.

    .venv/bin/python recipes/demo/compare_teachers.py [--n 20] [--seed 7]

Prints one line per installed teacher; the figures go in recipes/demo/README.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from teachers import TEACHERS, Teacher, missing  # noqa: E402
from textsource import split_sentences  # noqa: E402

from text2behaviour.evaluation.asr import transcribe, wer  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--teachers", default=",".join(TEACHERS))
    args = ap.parse_args()
    _, sents = split_sentences(args.seed, n_heldout=args.n)
    print(f"{len(sents)} WordNet sentences (seed {args.seed}), pocketsphinx en-us")
    for name in args.teachers.split(","):
        why = missing(name)
        if why:
            print(f"{name:18s} skipped: {why}")
            continue
        t0 = time.perf_counter()
        out = Teacher(name).synth(sents)
        dt = time.perf_counter() - t0
        audio_s = sum(len(w) / sr for w, sr in out)
        hyps = [transcribe(w, sr) for w, sr in out]
        print(f"{name:18s} WER {100 * wer(sents, hyps):5.1f}%  audio {audio_s:6.1f}s  "
              f"synth RTF {dt / audio_s:.3f}  sr {out[0][1]}")


if __name__ == "__main__":
    main()
