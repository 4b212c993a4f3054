"""Issue 29's probe of a generative mel refiner: a conditional flow from the TTS's mel to a real one.

A regression-trained TTS predicts the mean of the spectra the text allows; this probe learns only
the step from that mean to a sample: rectified-flow interpolation x_t = (1 - t) x_0 + t x_1 from
x_0 = the TTS mel + sigma * noise to x_1 = the recording's mel (both normalised by the corpus's
band statistics), a network predicting x_1 from (x_t, the TTS mel, t), trained on the TTS's
teacher-forced mels (`t2b prepare vocoder-pairs`, which line up with the recordings frame for
frame), and sampled by N Euler steps. Not part of the product: a measurement (docs/tts.md, "A
flow-matching mel refiner").

    t2b prepare vocoder-pairs data/demo/tts-prep-256 --corpus data/demo/speech \\
        --model text2behaviour/assets/models/tts-demo.safetensors -o data/demo/vocoder-pairs
    nice -n 5 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/mel_refiner_probe.py train \\
        --run runs/exp/refiner2 --steps 10000 --sigma 0.3           # resumes from RUN/last.pt
    nice -n 5 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/mel_refiner_probe.py eval \\
        --checkpoint runs/exp/refiner2/last.pt --euler 2,4 [--sigma 0] [--json out.json]

`eval` speaks benchmarks/voice_quality.py's 24 everyday sentences with the shipped TTS, refines each
mel (N = 0: unrefined, in the same run), inverts it by the artifact's Griffin-Lim and reports
dithered Distill-MOS and WER (voice_quality.measure). Resuming restarts the batch generator from
the step (not bit-exact with an uninterrupted run; a probe, not a recipe).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

CROP, BATCH = 128, 16


def build(channels: int = 192, blocks: int = 8):
    from text2behaviour.tts.refiner import RefinerConfig
    from text2behaviour.tts.refiner_model import MelRefiner

    return MelRefiner(RefinerConfig(channels=channels, blocks=blocks))


def band_stats(path: str) -> tuple[np.ndarray, np.ndarray]:
    st = json.load(open(path))
    return np.asarray(st["mel_mean"], np.float32)[:, None], np.asarray(st["mel_std"], np.float32)[:, None]


def train(a) -> None:
    import torch

    torch.set_num_threads(1)
    mean, std = band_stats(a.stats)
    items = []
    for p in sorted(glob.glob(os.path.join(a.pairs, "*.npy"))):
        real = np.load(os.path.join(a.mels, os.path.basename(p)))
        items.append(((np.load(p) - mean) / std, (real - mean) / std))
    if not items:
        sys.exit(f"error: {a.pairs}: no NAME.npy pairs (t2b prepare vocoder-pairs)")
    os.makedirs(a.run, exist_ok=True)
    net = build(channels=a.channels, blocks=a.blocks)
    opt = torch.optim.AdamW(net.parameters(), 4e-4, weight_decay=0.0)
    step, ck = 0, os.path.join(a.run, "last.pt")
    if os.path.exists(ck):
        d = torch.load(ck)
        net.load_state_dict(d["net"])
        opt.load_state_dict(d["opt"])
        step = d["step"]
    g = torch.Generator().manual_seed(1234 + step)
    t0, acc = time.time(), 0.0
    while step < a.steps:
        xs, cs, ms = [], [], []
        for _ in range(BATCH):  # a random 128-frame crop of a random utterance
            c, x = items[int(torch.randint(len(items), (1,), generator=g))]
            s = int(torch.randint(max(1, c.shape[1] - CROP + 1), (1,), generator=g))
            cc, xx = c[:, s:s + CROP], x[:, s:s + CROP]
            m = np.zeros((1, CROP), np.float32)
            m[:, : cc.shape[1]] = 1
            pad = ((0, 0), (0, CROP - cc.shape[1]))
            xs.append(np.pad(xx, pad))
            cs.append(np.pad(cc, pad))
            ms.append(m)
        x1, c, m = (torch.from_numpy(np.stack(v)) for v in (xs, cs, ms))
        x0 = c + a.sigma * torch.randn(c.shape, generator=g)
        t = torch.rand(BATCH, generator=g)
        xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * x1
        loss = (((c + net(xt, c, t, m) - x1) ** 2) * m).sum() / (m.sum() * c.shape[1])
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        step += 1
        acc += loss.item()
        if step % 50 == 0:
            print(f"step {step} loss {acc / 50:.4f} {(time.time() - t0) / 50:.2f}s/step", flush=True)
            acc, t0 = 0.0, time.time()
        if step % 250 == 0 or step == a.steps:
            torch.save({"net": net.state_dict(), "opt": opt.state_dict(), "step": step,
                        "cfg": {"C": a.channels, "NB": a.blocks, "SIGMA": a.sigma}}, ck + ".tmp")
            os.replace(ck + ".tmp", ck)  # atomic: an interrupted run resumes from the last save


def evaluate(a) -> None:
    import torch
    import voice_quality as vq

    from text2behaviour.core.io import write_json_atomic
    from text2behaviour.evaluation import mos
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.tts.refiner_model import refine as refine_mel

    torch.set_num_threads(1)
    mos.require("mel_refiner_probe.py")
    mean, std = band_stats(a.stats)
    d = torch.load(a.checkpoint)
    net = build(channels=d["cfg"]["C"], blocks=d["cfg"]["NB"])
    net.load_state_dict(d["net"])
    net.eval()
    sigma = a.sigma
    synth = Synthesizer.load(tts=a.tts, need=("tts", "vocoder"))
    sents = vq.read_sentences(a.sentences or vq.SENTENCES)
    mels = [synth.tts.synthesize(s).mel for s in sents]

    def refine(mel: np.ndarray, n: int, seed: int) -> np.ndarray:
        c = torch.from_numpy(((mel - mean) / std).astype(np.float32))[None]
        x = refine_mel(net, c, n, sigma, torch.Generator().manual_seed(seed))
        return x[0].numpy() * std + mean

    rows = []
    print(f"checkpoint step {d['step']}, sampling sigma {sigma:g}", flush=True)
    for n in [0] + [int(v) for v in a.euler.split(",")]:
        t0 = time.process_time()
        out = [refine(mel, n, i) if n else mel for i, mel in enumerate(mels)]
        cpu = time.process_time() - t0
        audio = [(np.asarray(synth.vocoder.vocode_numpy(mel), np.float32), synth.vocoder.sample_rate) for mel in out]
        row = vq.measure(f"euler {n}", audio, sents, cpu, None)  # rtf: the refiner's CPU time alone
        rows.append(row)
        print(f"N = {n}: MOS {row['mos']:.3f} (raw {row['mos_raw']:.3f}), WER {100 * row['wer']:.1f} %, "
              f"refiner RTF {row['rtf']:.4f}", flush=True)
    if a.json:
        write_json_atomic(a.json, {"checkpoint": a.checkpoint, "step": d["step"], "sigma": sigma, "sentences": sents,
                                   "rows": rows})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--pairs", default="data/demo/vocoder-pairs")
    t.add_argument("--mels", default="data/demo/tts-prep-256/mels", help="the recordings' mels (t2b prepare tts)")
    t.add_argument("--run", required=True)
    t.add_argument("--steps", type=int, default=10000)
    t.add_argument("--sigma", type=float, default=0.3)
    t.add_argument("--channels", type=int, default=192)
    t.add_argument("--blocks", type=int, default=8)
    e = sub.add_parser("eval")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--euler", default="1,2", help="Euler step counts to compare with the unrefined mel")
    e.add_argument("--sigma", type=float, default=0.0, help="sampling noise (0: deterministic, the best measured)")
    e.add_argument("--tts", default=None, help="TTS artifact (default: the shipped one)")
    e.add_argument("--sentences", default=None, help="one per line (default: voice_quality.py's everyday ones)")
    e.add_argument("--json", default=None)
    for p in (t, e):
        p.add_argument("--stats", default="data/demo/tts-prep-256/stats.json", help="the corpus's band statistics")
    a = ap.parse_args()
    train(a) if a.cmd == "train" else evaluate(a)


if __name__ == "__main__":
    main()
