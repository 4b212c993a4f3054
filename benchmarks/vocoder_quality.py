"""Vocoder quality and speed: copy synthesis Distill-MOS and RTF on held-out teacher speech and
on real read speech.

Sets (none of it seen by any model trained by recipes/demo):
- teacher: the everyday sentences of recipes/demo/everyday.txt spoken by each --teachers voice
  (default: the current corpus teacher flite-rms and the recipe default teacher);
- real: the five public-domain LibriVox clips of Debian's pocketsphinx-testdata (16 kHz).

Per set and vocoder: mean Distill-MOS of the original (at the MelSpec rate: 22050 Hz, so the
same band-limit the vocoder sees) and of the copy synthesis, their difference, and RTF
(mel -> waveform time / audio time, torch on --threads threads, the fastest of --repeats).
Griffin-Lim at 16, 32 (the default) and 100 iterations; any vocoder artifact passed with
--vocoder (HiFi-GAN, or another neural vocoder).

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/vocoder_quality.py \
        [--teachers flite-rms,festival-slt-hts] [--vocoder runs/vocoder.safetensors ...] [--json out.json]
    ... benchmarks/vocoder_quality.py --speed 3     # RTF: Griffin-Lim vs the recipe Vocos shape
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "recipes", "demo"))

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.core.features import MelSpec  # noqa: E402
from text2behaviour.evaluation import mos  # noqa: E402
from text2behaviour.vocoder import load_vocoder  # noqa: E402


def sets(teachers: list[str], spec: MelSpec) -> dict[str, list[np.ndarray]]:
    """name -> waveforms at the MelSpec rate (compare_teachers.unseen_speech, without transcripts)."""
    from compare_teachers import unseen_speech

    return {("real (LibriVox)" if name == "LibriVox" else f"teacher {name}"): [w for w, _ in items]
            for name, items in unseen_speech(teachers, spec.sample_rate).items()}


def run(voc, wavs: list[np.ndarray], repeats: int) -> tuple[list[np.ndarray], float]:
    """Copy synthesis of every waveform; RTF = fastest total time / audio time."""
    spec = voc.melspec
    mels = [torch.from_numpy(spec.mel_numpy(w))[None] for w in wavs]
    voc(mels[0][..., :50])  # warm-up
    best, outs = float("inf"), []
    for _ in range(repeats):
        t0 = time.perf_counter()
        outs = [voc(m)[0].numpy() for m in mels]
        best = min(best, time.perf_counter() - t0)
    return outs, best / (sum(len(w) for w in wavs) / spec.sample_rate)


def speed(wavs: list[np.ndarray], spec: MelSpec, rounds: int) -> None:
    """RTF of Griffin-Lim (32 it) and of an untrained Vocos generator (recipes/demo/vocoder.toml's
    shape; speed does not depend on the weights), interleaved round by round on a shared machine."""
    from text2behaviour.vocoder.load import HiFiGANVocoder
    from text2behaviour.vocoder.train import load_train_config, resolve_generator
    from text2behaviour.vocoder.vocos import VocosGenerator

    cfg = load_train_config(os.path.join(ROOT, "recipes", "demo", "vocoder.toml"))
    torch.manual_seed(0)
    g = VocosGenerator(resolve_generator(cfg, spec))
    vocs = {"Griffin-Lim 32 it": load_vocoder("griffinlim"),
            f"Vocos {sum(p.numel() for p in g.parameters()) / 1e6:.1f} M (untrained)": HiFiGANVocoder(g, spec, "vocos")}
    best = {k: float("inf") for k in vocs}
    for _ in range(rounds):
        for k, v in vocs.items():
            best[k] = min(best[k], run(v, wavs, 1)[1])
    print("| vocoder | RTF (best of rounds) | relative to Griffin-Lim |\n|---|---|---|")
    for k, r in best.items():
        print(f"| {k} | {r:.4f} | {r / best['Griffin-Lim 32 it']:.2f} |")


def main() -> None:
    from teachers import DEFAULT_TEACHER

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--teachers", default=f"flite-rms,{DEFAULT_TEACHER}")
    ap.add_argument("--vocoder", nargs="*", default=[], help="vocoder artifacts to measure beside Griffin-Lim")
    ap.add_argument("--iters", default="16,32,100", help="Griffin-Lim iteration counts")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--speed", type=int, default=0, metavar="ROUNDS",
                    help="only time Griffin-Lim vs an untrained Vocos on the LibriVox clips, interleaved")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.speed:
        spec = MelSpec()
        speed([read_audio(p, spec.sample_rate)[0] for p, _ in mos.librivox_clips()], spec, args.speed)
        return
    mos.require("vocoder_quality.py")
    spec = MelSpec()
    vocs = [(f"Griffin-Lim {n} it" + (" (default)" if n == 32 else ""), load_vocoder("griffinlim", n_iter=n))
            for n in (int(x) for x in args.iters.split(","))]
    vocs += [(load_vocoder(p).name, load_vocoder(p)) for p in args.vocoder]
    data = sets([t for t in args.teachers.split(",") if t], spec)
    print(f"torch {torch.__version__}, {args.threads} thread(s), fastest of {args.repeats}; "
          + ", ".join(f"{k}: {len(v)} files {sum(map(len, v)) / spec.sample_rate:.1f} s" for k, v in data.items()),
          flush=True)
    rows = []
    print("| set | vocoder | MOS original | MOS copy synthesis | difference | RTF |\n|---|---|---|---|---|---|")
    for set_name, wavs in data.items():
        orig = float(np.mean(mos.score_many([(w, spec.sample_rate) for w in wavs])))
        for name, voc in vocs:
            outs, rtf = run(voc, wavs, args.repeats)
            m = float(np.mean(mos.score_many([(y, voc.sample_rate) for y in outs])))
            rows.append({"set": set_name, "vocoder": name, "mos_original": orig, "mos_copy": m,
                         "difference": m - orig, "rtf": rtf})
            print(f"| {set_name} | {name} | {orig:.2f} | {m:.2f} | {m - orig:+.2f} | {rtf:.3f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
