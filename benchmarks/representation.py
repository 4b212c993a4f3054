"""Which spectral representation should the TTS predict? Copy synthesis through our Griffin-Lim
(numpy engine, the product's path) of speech no model was trained on, per mel band count and
Griffin-Lim iteration count: dithered Distill-MOS (evaluation/mos.py), ASR WER (pocketsphinx)
and the CPU cost per second of audio of the mel-to-linear inversion and of Griffin-Lim.

Sets: the everyday sentences of recipes/demo/everyday.txt spoken by each --teachers voice
(RHVoice bdl and slt by default: the recipe's teachers) and the five LibriVox clips of Debian's
pocketsphinx-testdata (real read speech). The originals are scored at the MelSpec rate.

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/representation.py \
        [--bands 80,128,192,256] [--iters 16,24,32] [--teachers rhvoice-bdl,rhvoice-slt] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "recipes", "demo"))

from compare_teachers import unseen_speech  # noqa: E402  (recipes/demo)

from text2behaviour.core import spectral_numpy  # noqa: E402
from text2behaviour.core.features import MelSpec  # noqa: E402
from text2behaviour.core.spectral import GriffinLimConfig  # noqa: E402
from text2behaviour.evaluation import asr, mos  # noqa: E402


def measure(items: list[tuple[np.ndarray, str]], sr: int, wer_on: bool) -> dict[str, float]:
    wavs = [w for w, _ in items]
    r: dict[str, float] = {"mos": float(np.mean(mos.score_many([(w, sr) for w in wavs]))),
                           "mos_raw": float(np.mean(mos.score_many([(w, sr) for w in wavs], dither=False)))}
    if wer_on:
        r["wer"] = asr.wer([s for _, s in items], [asr.transcribe(w, sr) for w in wavs])
    return r


def copy_synthesis(items, spec: MelSpec, n_iter: int) -> tuple[list[tuple[np.ndarray, str]], float, float]:
    """Waveforms through mel -> linear -> Griffin-Lim; CPU seconds per audio second of each stage."""
    cfg = GriffinLimConfig(n_iter=n_iter)
    t_inv = t_gl = 0.0
    out = []
    for w, s in items:
        mel = spec.mel_numpy(w)
        t0 = time.process_time()
        mag = spectral_numpy.mel_to_linear(mel, spec, cfg.inversion, cfg.nnls_iters, cfg.floor_db)
        t1 = time.process_time()
        y = spectral_numpy.griffin_lim(mag, spec, cfg.n_iter, cfg.momentum, cfg.init, cfg.seed)
        t2 = time.process_time()
        t_inv, t_gl = t_inv + t1 - t0, t_gl + t2 - t1
        out.append((np.clip(y[: len(w)], -1, 1), s))
    audio_s = sum(len(w) for w, _ in items) / spec.sample_rate
    return out, t_inv / audio_s, t_gl / audio_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--teachers", default="rhvoice-bdl,rhvoice-slt")
    ap.add_argument("--bands", default="80,128,192,256")
    ap.add_argument("--iters", default="16,24,32")
    ap.add_argument("--no-wer", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    mos.require("representation.py")
    wer_on = not args.no_wer and asr.available()
    base = MelSpec()
    data = unseen_speech([t for t in args.teachers.split(",") if t], base.sample_rate)
    print(", ".join(f"{k}: {len(v)} clips {sum(len(w) for w, _ in v) / base.sample_rate:.0f} s"
                    for k, v in data.items()), flush=True)
    rows = []
    print("| set | representation | GL it | MOS | MOS raw | WER | inversion CPU s/s | GL CPU s/s |\n"
          "|---|---|---|---|---|---|---|---|", flush=True)
    for name, items in data.items():
        m = measure(items, base.sample_rate, wer_on)
        rows.append({"set": name, "bands": 0, "iters": 0, **m})
        print(f"| {name} | original (22.05 kHz) | - | {m['mos']:.2f} | {m['mos_raw']:.2f} | "
              f"{m.get('wer', float('nan')):.3f} | - | - |", flush=True)
        for bands in (int(b) for b in args.bands.split(",")):
            spec = MelSpec(n_mels=bands)
            for it in (int(i) for i in args.iters.split(",")):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # librosa: empty low filters at 256 bands
                    outs, inv, gl = copy_synthesis(items, spec, it)
                m = measure(outs, spec.sample_rate, wer_on)
                rows.append({"set": name, "bands": bands, "iters": it, "inversion_cpu": inv, "gl_cpu": gl, **m})
                print(f"| {name} | {bands} mel bands | {it} | {m['mos']:.2f} | {m['mos_raw']:.2f} | "
                      f"{m.get('wer', float('nan')):.3f} | {inv:.4f} | {gl:.4f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
