"""How much context the streaming vocoder's Griffin-Lim blocks need to equal the whole mel.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/stream_seams.py [--iters 32] [--contexts 16,24,32]

The shipped TTS speaks benchmarks/stream_latency.py's text; for every 45th frame b, the block of
mel frames [b - c, b + c) is vocoded alone with GriffinLimVocoder.generate_at_numpy, the numpy
engine the streaming BlockVocoder runs (the phase of a frame is the same in every block), and
its 4 middle frames are compared with the whole mel vocoded at once the same way. It prints
the worst absolute difference (full scale 1.0) for each context c: the streaming vocoder
(pipeline/stream.py BlockVocoder.CTX) uses the smallest at float noise.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from stream_latency import TEXT  # noqa: E402


def main() -> None:
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.vocoder.griffinlim import GriffinLimConfig, GriffinLimVocoder

    ap = argparse.ArgumentParser()
    ap.add_argument("--iters", type=int, default=GriffinLimConfig().n_iter)
    ap.add_argument("--contexts", default="16,20,24,28,32,40", help="context sizes in frames, comma-separated")
    a = ap.parse_args()
    tts = Synthesizer.load(need=("tts",)).tts
    mel = tts.synthesize(TEXT, seed=0).mel
    v = GriffinLimVocoder(tts.melspec, GriffinLimConfig(**{**tts.griffinlim, "n_iter": a.iters}))  # as the voice asks
    hop, t = v.hop_length, mel.shape[-1]
    whole = v.generate_at_numpy(mel, 0)
    worst = {}
    for c in map(int, a.contexts.split(",")):
        w = 0.0
        for b in range(100, t - 60, 45):
            y = v.generate_at_numpy(mel[:, b - c : b + c], b - c)
            w = max(w, float(np.abs(y[(c - 2) * hop : (c + 2) * hop] - whole[(b - 2) * hop : (b + 2) * hop]).max()))
        worst[c] = float(f"{w:.2g}")
    print(json.dumps({"mel_frames": t, "iterations": a.iters, "peak": round(float(np.abs(whole).max()), 3),
                      "worst_abs_difference_by_context_frames": worst}))


if __name__ == "__main__":
    main()
