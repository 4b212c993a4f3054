"""Gesture model speed for the default configuration (the one the embedded model will use).

Prints training throughput (frames/s, steps/s) of the full GestureTask step (window cutting
from cached .npy + forward + backward + Adam) and sampling speed (x real time) for 1 and 4
samples at once, on `--threads` CPU threads.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/gesture_speed.py --threads 2
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=20.0, help="audio length for the sampling test")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()

    import numpy as np
    import torch

    from text2behaviour.core.train import TrainConfig, Trainer
    from text2behaviour.gesture.data import prepare_gesture
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.gesture.synthetic import synthetic_corpus
    from text2behaviour.gesture.train import GestureTask, GestureTrainConfig

    torch.set_num_threads(args.threads)
    d = Path(tempfile.mkdtemp(prefix="t2b-gesture-bench-"))
    synthetic_corpus(d / "corpus", n_clips=4, seconds=30.0, fps=60.0)
    prepare_gesture(d / "corpus", d / "prep")
    cfg = GestureTrainConfig()  # the default model and window
    cfg.train = TrainConfig(**{**cfg.train.__dict__, "max_steps": args.steps + 3, "ckpt_every": 10**9,
                               "device": args.device})
    task = GestureTask(d / "prep", cfg)
    model = task.flow
    n_params = sum(p.numel() for p in model.parameters())
    trainer = Trainer(task, cfg.train, d / "run", progress=False)
    times = []
    for step in range(1, args.steps + 4):
        gen = torch.Generator().manual_seed(step)
        t0 = time.perf_counter()
        batch = task.batch(step, gen)
        loss = task.training_step(batch, step)["loss"]
        trainer.optimize("main", loss)
        if args.device != "cpu":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    per = float(np.median(times[3:]))
    frames = cfg.train.batch_size * cfg.window
    m = task.model_cfg
    print(f"config: K={m.n_steps} {m.rnn.upper()} hidden {m.hidden} x{m.rnn_layers}, cond_embed {m.cond_embed}, "
          f"pose_dim {m.pose_dim}, control {m.control_dim}x{m.control_window}, style {m.style_dim}, "
          f"{n_params / 1e6:.2f} M parameters; batch {cfg.train.batch_size} x window {cfg.window}")
    print(f"train: {per * 1000:.0f} ms/step, {1 / per:.2f} steps/s, {frames / per:.0f} frames/s "
          f"({args.threads} threads, {args.device}); last loss {loss.item():.3f}")
    g = GestureModel(model, task.checkpoint_meta(), device=args.device)
    wav = np.random.default_rng(0).normal(0, 0.1, int(args.seconds * 16000)).astype(np.float32)
    g.sample(wav[:16000], 16000)  # warm-up
    for n in (1, 4):
        t0 = time.perf_counter()
        out = g.sample(wav, 16000, n_samples=n, num_threads=args.threads)
        el = time.perf_counter() - t0
        print(f"sample: {n} x {args.seconds:.0f} s ({out.shape[1]} frames) in {el:.2f} s = "
              f"{args.seconds / el:.1f}x real time ({n * args.seconds / el:.1f}x summed over samples)")
    print(f"estimated steps in 1 h: {3600 / per:.0f}")


if __name__ == "__main__":
    main()
