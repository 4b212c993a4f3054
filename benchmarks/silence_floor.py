"""Griffin-Lim's silence floor (GriffinLimConfig.floor_db, docs/vocoder.md): how many frames of the
shipped TTS's mels it silences, what skipping them saves, and what it changes, in one run.

    .venv/bin/python benchmarks/silence_floor.py [--reps 7]

- frames at magnitude 0 and the parts griffin_lim_block computes, for the benchmark sentence and
  the 576-character paragraph;
- CPU time of numpy mel_to_wav with the default floor (-90 dBFS) against floor_db=None,
  interleaved pair by pair on one thread (min, median and the median of the pairs' ratios);
- the largest change of the waveform, and the spectral convergence of both outputs against the
  unfloored NNLS magnitude on the 24 everyday sentences of recipes/demo/everyday.txt (held out
  from every recipe's training).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "recipes" / "demo"))
from _common import PARAGRAPH_600, SENTENCE, machine  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args()
    from compare_teachers import read_sentences

    from text2behaviour.core import spectral_numpy as N
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.pipeline.threads import use_threads

    use_threads(1)
    s = Synthesizer.load(None, need=("tts", "vocoder"))
    spec, floor = s.vocoder.melspec, s.vocoder.config
    none = dataclasses.replace(floor, floor_db=None)
    reach = spec.n_fft // spec.hop_length - 1
    print(machine())
    mels = {"sentence": s.tts.synthesize(SENTENCE).mel, "paragraph": s.tts.synthesize(PARAGRAPH_600).mel}
    for k, mel in mels.items():
        mag = N.mel_to_linear(mel, spec, floor.inversion, floor.nnls_iters, floor.floor_db)
        spans = N.active_spans(mag, reach)
        diff = np.abs(N.mel_to_wav(mel, spec, floor) - N.mel_to_wav(mel, spec, none)).max()
        print(f"{k}: {mag.shape[0]} frames, {int((~mag.any(axis=1)).sum())} at magnitude 0 (floor "
              f"{floor.floor_db} dBFS); {len(spans)} part(s) of {sum(b - a for a, b in spans)} frames computed "
              f"(before the blocks' context); largest waveform change {diff:.2e}")
    times = {(k, m): [] for k in mels for m in ("floor", "none")}
    for _ in range(a.reps):
        for k, mel in mels.items():
            for name, cfg in (("floor", floor), ("none", none)):
                t0 = time.process_time()
                N.mel_to_wav(mel, spec, cfg)
                times[k, name].append(time.process_time() - t0)
    print(f"CPU ms of numpy mel_to_wav, {a.reps} interleaved pairs, one thread (min / median):")
    for k in mels:
        f, n = times[k, "floor"], times[k, "none"]
        pairs = statistics.median(x / y for x, y in zip(f, n, strict=True))
        print(f"  {k}: floor {min(f) * 1e3:.1f} / {statistics.median(f) * 1e3:.1f}, none {min(n) * 1e3:.1f} / "
              f"{statistics.median(n) * 1e3:.1f}; floor / none: minima {min(f) / min(n):.3f}, "
              f"medians {statistics.median(f) / statistics.median(n):.3f}, pairs {pairs:.3f}")
    sc = {"floor": [], "none": []}
    for text in read_sentences(str(ROOT / "recipes" / "demo" / "everyday.txt")):
        mel = s.tts.synthesize(text).mel
        mag = N.mel_to_linear(mel, spec, floor.inversion, floor.nnls_iters)
        for name, cfg in (("floor", floor), ("none", none)):
            est = np.abs(N.stft(N.mel_to_wav(mel, spec, cfg), spec))[: mag.shape[0]]
            sc[name].append(float(np.linalg.norm(est - mag) / np.linalg.norm(mag)))
    worst = max(abs(x - y) for x, y in zip(sc["floor"], sc["none"], strict=True))
    print(f"spectral convergence against the unfloored magnitude, {len(sc['floor'])} everyday sentences: floor "
          f"{np.mean(sc['floor']):.4f}, none {np.mean(sc['none']):.4f} (largest per-sentence difference {worst:.1e})")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
