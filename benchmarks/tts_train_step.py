"""`small` preset training step time and frames per second on CPU threads.

    .venv/bin/python benchmarks/tts_train_step.py [--arch attention|durations] [--threads 2] [--batch 16]
        [--frames 400] [--steps 5]

Synthetic batch (random ids and mels) of `frames` mel frames per utterance (LJSpeech's mean
is about 570 frames); forward + loss + backward + Adam step, median over `steps`.
"""

import argparse
import statistics
import time

import torch

from text2behaviour.tts.losses import LossConfig, duration_model_loss, tacotron_loss
from text2behaviour.tts.model import (
    DurationTacotron,
    DurationTacotronConfig,
    Tacotron,
    TacotronConfig,
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--tokens", type=int, default=80)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--preset", default="small")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--arch", choices=["attention", "durations"], default="attention")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=INT",
                    help="model config overrides, e.g. dec_channels=192")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    over = {k: int(v) for k, v in (x.split("=", 1) for x in a.set)}
    durations = a.arch == "durations"
    cfg = (DurationTacotronConfig if durations else TacotronConfig).preset(a.preset, n_symbols=170, **over)
    model = (DurationTacotron if durations else Tacotron)(cfg).to(a.device).train()
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    t = a.frames // cfg.r * cfg.r
    batch = {
        "ids": torch.randint(3, 170, (a.batch, a.tokens), device=a.device),
        "token_lens": torch.full((a.batch,), a.tokens),
        "mels": torch.randn(a.batch, 80, t, device=a.device),
        "mel_lens": torch.full((a.batch,), t, device=a.device),
        "gate": torch.zeros(a.batch, t // cfg.r, device=a.device),
    }
    times = []
    for i in range(a.steps + 1):
        t0 = time.perf_counter()
        if durations:
            out = model(batch["ids"], batch["token_lens"], batch["mels"], batch["mel_lens"])
            loss = duration_model_loss(out, batch, LossConfig(), i)["loss"]
        else:
            out = model(batch["ids"], batch["token_lens"], batch["mels"])
            loss = tacotron_loss(out, batch, LossConfig(), cfg.r, i)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if a.device != "cpu":
            torch.cuda.synchronize()
        if i:  # first step warms up
            times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    print(f"{a.arch} preset {a.preset}: {model.num_parameters() / 1e6:.2f} M parameters, r={cfg.r}, "
          f"device {a.device}, threads {a.threads}")
    print(f"batch {a.batch} x {t} frames x {a.tokens} tokens: {med:.2f} s/step (median of {a.steps}), "
          f"{a.batch * t / med:,.0f} mel frames/s, {a.batch * t / 86.13 / med:.1f} s of audio/s")


if __name__ == "__main__":
    main()
