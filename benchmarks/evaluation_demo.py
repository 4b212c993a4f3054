"""Evaluation figures on the demo motion corpus (data/demo/gesture, 20 fps procedural motion):
FGD autoencoder training time and loss, FGD of held-out natural motion vs itself, vs other
natural motion and vs degraded copies (noise, frozen, time-reversed), Hellinger distances and
the evaluate-gesture wall time.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/evaluation_demo.py [--train 200] [--steps 600] [--work /tmp/t2b-eval]
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np

from text2behaviour.core.checkpoints import load_checkpoint
from text2behaviour.core.train import TrainConfig
from text2behaviour.evaluation import gesture_metrics as gm
from text2behaviour.evaluation.fgd import FGDModel, FGDTrainConfig, export_checkpoint
from text2behaviour.evaluation.fgd import train as train_fgd
from text2behaviour.gesture.bvh import read_bvh, write_bvh

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT / "data" / "demo" / "gesture"))
    ap.add_argument("--train", type=int, default=200)
    ap.add_argument("--test", type=int, default=40)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--work", default="/tmp/t2b-eval-bench")
    a = ap.parse_args()
    files = sorted(Path(a.data).glob("*.bvh"))
    work = Path(a.work)
    shutil.rmtree(work, ignore_errors=True)
    sets = {"train": files[: a.train], "ref": files[a.train: a.train + a.test],
            "other": files[a.train + a.test: a.train + 2 * a.test]}
    for k, fs in sets.items():
        (work / k).mkdir(parents=True)
        for f in fs:
            (work / k / f.name).symlink_to(f.resolve())
    rng = np.random.default_rng(0)
    for name, fn in (("noise1cm", lambda m, b: m + rng.normal(0, 1.0, m.shape)),
                     ("frozen", lambda m, b: np.repeat(m[:1], len(m), 0)),
                     ("reversed", lambda m, b: m[::-1].copy())):
        (work / name).mkdir()
        for f in sets["ref"]:
            b = read_bvh(f)
            write_bvh(work / name / f.name, b.with_motion(fn(b.motion, b)))
    cfg = FGDTrainConfig(train=TrainConfig(max_steps=a.steps, batch_size=32, lr=1e-3, schedule="cosine",
                                           log_every=100, ckpt_every=a.steps, eval_every=a.steps, num_threads=1))
    t0 = time.perf_counter()
    res = train_fgd(cfg, work / "train", work / "run", progress=False)
    t_train = time.perf_counter() - t0
    export_checkpoint(load_checkpoint(res.checkpoint), work / "fgd.safetensors")
    model = FGDModel.from_artifact(work / "fgd.safetensors")
    print(f"FGD autoencoder: {a.steps} steps on {a.train} files in {t_train:.1f} s "
          f"({1000 * t_train / a.steps:.0f} ms/step incl. loading), final loss {res.last_losses['loss']:.4f}")
    ref = gm.load_clips(work / "ref")
    for name in ("ref", "other", "noise1cm", "frozen", "reversed"):
        clips = gm.load_clips(work / name)
        d = model.distance([c.positions for c in ref], [c.positions for c in clips], ref[0].fps)
        print(f"FGD ref vs {name:9s}: {d:9.3f}")
    from text2behaviour.evaluation.gesture_report import evaluate_gesture

    t0 = time.perf_counter()
    r = evaluate_gesture(work / "ref", [work / n for n in ("other", "noise1cm", "frozen", "reversed")], work / "report",
                         fgd_model=work / "fgd.safetensors")
    print(f"evaluate_gesture: 5 sets x {a.test} files in {time.perf_counter() - t0:.1f} s")
    for n, s in r["systems"].items():
        print(f"{n:9s} accel {s['acceleration_mean']:8.1f} jerk {s['jerk_mean']:9.1f} "
              f"H_all {s['hellinger_all_joints']:.3f} H_hands {s['hellinger_hands']:.3f} FGD {s['fgd']:.3f}")


if __name__ == "__main__":
    main()
