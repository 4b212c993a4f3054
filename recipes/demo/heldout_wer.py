"""Pocketsphinx WER on the held-out sentences: the teacher's own audio, or a folder of ours.

    .venv/bin/python recipes/demo/heldout_wer.py --heldout data/demo/speech/heldout.txt
    .venv/bin/python recipes/demo/heldout_wer.py --heldout data/demo/speech/heldout.txt --wavs DIR

With --wavs, DIR/heldout_000.wav ... DIR/heldout_049.wav (line i of heldout.txt) are scored;
without it the teacher synthesises each sentence (plain text, its native rate) and that is scored.
Prints `WER xx.x% over N sentences (M words)`.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from teachers import DEFAULT_TEACHER, TEACHERS, Teacher, missing  # noqa: E402

from text2behaviour.evaluation.asr import norm_words, transcribe, wer  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--heldout", required=True)
    ap.add_argument("--wavs", default=None)
    ap.add_argument("--teacher", default=DEFAULT_TEACHER, choices=sorted(TEACHERS))
    args = ap.parse_args()
    with open(args.heldout) as f:
        refs = [line.strip() for line in f if line.strip()]
    if args.wavs:
        import soundfile as sf

        audio = [sf.read(os.path.join(args.wavs, f"heldout_{i:03d}.wav"), dtype="float32") for i in range(len(refs))]
        audio = [(w if w.ndim == 1 else w.mean(axis=1), sr) for w, sr in audio]
        what = args.wavs
    else:
        why = missing(args.teacher)
        if why:
            raise SystemExit(f"error: {why}")
        audio = Teacher(args.teacher).synth(refs)
        what = f"teacher {args.teacher}"
    hyps = [transcribe(w, sr) for w, sr in audio]
    n = sum(len(norm_words(r)) for r in refs)
    print(f"{what}: WER {100 * wer(refs, hyps):.1f}% over {len(refs)} sentences ({n} words)")


if __name__ == "__main__":
    main()
