"""Does the trained flow follow its speech control? A small MoGlow is trained on the synthetic
corpus (forearms swing while the audio is loud, rest while it is quiet), then sampled from a
loud and a silent waveform; the mean hand speed (style feature "speed", cm/s) of the samples
should differ clearly. Also prints the style-control response: hand height of samples asked
for the 15 / 50 / 85 % height quantiles.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/gesture_control_sanity.py [--steps 400]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--clips", type=int, default=6)
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="training config override")
    args = ap.parse_args()

    import numpy as np
    import torch

    from text2behaviour.core.checkpoints import load_checkpoint
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.bvh import read_bvh
    from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.gesture.style import StyleConfig, style_features
    from text2behaviour.gesture.synthetic import synthetic_corpus
    from text2behaviour.gesture.train import GestureTrainConfig, export_checkpoint
    from text2behaviour.gesture.train import train as train_gesture

    torch.set_num_threads(1)
    d = Path(tempfile.mkdtemp(prefix="t2b-gesture-sanity-"))
    synthetic_corpus(d / "corpus", n_clips=args.clips, seconds=20.0, fps=40.0)
    # condition on height only: a speed control would tell the model the hand speed directly
    prepare_gesture(d / "corpus", d / "prep", load_config(GestureDataConfig, None, ['style.names=["height"]']))
    cfg = load_config(GestureTrainConfig, None, [
        "window=40", "model.n_steps=4", "model.hidden=64", "model.cond_embed=64",
        f"train.max_steps={args.steps}", "train.batch_size=16", "train.lr=2e-3", "train.warmup_steps=50",
        f"train.ckpt_every={args.steps}", "train.log_every=50", *args.overrides])
    t0 = time.perf_counter()
    res = train_gesture(cfg, d / "prep", d / "run", progress=False)
    print(f"trained {res.step} steps in {time.perf_counter() - t0:.0f} s, last nll {res.last_losses['loss']:.3f}")
    g = GestureModel.from_artifact(export_checkpoint(load_checkpoint(res.checkpoint), d / "g.safetensors"))
    sr, secs = 16000, 10.0
    rng = np.random.default_rng(123)
    loud = (0.3 * rng.standard_normal(int(sr * secs))).astype(np.float32)
    quiet = (1e-3 * rng.standard_normal(int(sr * secs))).astype(np.float32)
    sc = StyleConfig(names=["speed", "height"])
    print("training data: forearm swing (std of LeftForeArm Z angle) "
          f"{np.std(read_bvh(d / 'corpus' / 'clip_00.bvh').get_euler('LeftForeArm')[:, 0]):.1f} deg overall")
    for temp in (0.0, 0.5, 0.8):
        for name, wav in (("loud", loud), ("silent", quiet)):
            out = g.sample(wav, sr, n_samples=4 if temp else 1, seed=0, temperature=temp)
            bvhs = [g.to_bvh(o) for o in out]
            sp = [style_features(b, sc)[:, 0].mean() for b in bvhs]
            sw = [np.std(b.get_euler("LeftForeArm")[:, 0]) for b in bvhs]
            print(f"T={temp}: {name:>6} audio: mean hand speed {np.mean(sp):.1f} cm/s, "
                  f"forearm swing {np.mean(sw):.1f} deg")
    for q in (0.15, 0.5, 0.85):
        out = g.sample(loud, sr, style={"height": q}, n_samples=4, seed=0, temperature=0.8)
        h = [style_features(g.to_bvh(o), sc)[:, 1].mean() for o in out]
        want = float(g.quantiles.to_physical("height", q))
        print(f"height quantile {q:.2f} (training value {want:.1f} cm): samples {np.mean(h):.1f} cm")


if __name__ == "__main__":
    main()
