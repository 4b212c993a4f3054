"""Copy-synthesis log-mel L1 of Griffin-Lim and vocoder artifacts on given recordings: the
measure `t2b train vocoder` logs as val_mel_l1 (first 4 s of the held-out file, mean |log-mel
difference| with the vocoder's MelSpec), so a training curve can be read against Griffin-Lim.

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/vocoder_mel_l1.py \
        --files RUN_DATA/demo_00399.wav [--vocoder A.safetensors ...] [--iters 32]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from text2behaviour.core.audio import read_audio
from text2behaviour.vocoder import load_vocoder
from text2behaviour.vocoder.losses import mel_l1_loss


def mel_l1(voc, path: str, seconds: float = 4.0) -> float:
    spec = voc.melspec
    wav, _ = read_audio(path, spec.sample_rate)
    n = min(len(wav), int(seconds * spec.sample_rate)) // spec.hop_length * spec.hop_length
    y = torch.from_numpy(np.asarray(wav[:n], np.float32))[None]
    with torch.no_grad():
        y_hat = voc(spec.mel(y))
    return float(mel_l1_loss(spec, y_hat, y))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--files", nargs="+", required=True)
    ap.add_argument("--vocoder", nargs="*", default=[])
    ap.add_argument("--iters", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=4.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    vocs = [(f"Griffin-Lim {args.iters} it", load_vocoder("griffinlim", n_iter=args.iters))]
    vocs += [(p, load_vocoder(p)) for p in args.vocoder]
    print("| vocoder | " + " | ".join(args.files) + " |\n|---|" + "---|" * len(args.files))
    for name, voc in vocs:
        print(f"| {name} | " + " | ".join(f"{mel_l1(voc, f, args.seconds):.4f}" for f in args.files) + " |", flush=True)


if __name__ == "__main__":
    main()
