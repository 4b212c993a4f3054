"""Training steps per second of each trainer at GPU scale (the recipes' *_gpu.toml configs), with
fp32, bf16 autocast and torch.compile, on synthetic data of realistic shape. Prints the card.

Prepared for a session with a GPU (one short run; GPU time is scarce):

    .venv/bin/python benchmarks/gpu_train_speed.py   # all trainers, fp32 + bf16 (+ compile for gesture/vocoder)
    .venv/bin/python benchmarks/gpu_train_speed.py --only vocoder --variants fp32
    .venv/bin/python benchmarks/gpu_train_speed.py --device cpu --scale tiny --steps 3   # CPU smoke test of the script

Each (trainer, variant) is one Trainer.fit() of warmup + steps steps; the figure is the median
of the loop's own per-step time (metrics.jsonl `step_time_s`, which includes drawing the batch;
the loop reads the loss every step, so GPU work is finished when a step's time is taken).
Data: gesture windows from a prepared synthetic corpus (GENEA settings), TTS utterances of
400-800 mel frames (LJSpeech-like lengths, teacher forced), vocoder segments of random audio.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {"gesture": ROOT / "recipes/genea2020/moglow_paper_gpu.toml",
           "tts": ROOT / "recipes/ljspeech/tacotron2_paper_gpu.toml",
           "vocoder": ROOT / "recipes/ljspeech/hifigan_v1_gpu.toml"}
TINY = {  # --scale tiny: the same code paths in seconds on a CPU
    "gesture": ["window=20", "model.n_steps=2", "model.hidden=16", "model.rnn_layers=1", "train.batch_size=4"],
    "tts": ["preset='tiny'", "train.batch_size=2"],
    "vocoder": ["preset='v3'", "generator.upsample_initial_channel=32", "segment_size=2048", "mpd_width=4",
                "msd_width=16", "train.batch_size=2"],
}


def gesture_data(root: Path, tiny: bool = False) -> Path:
    from text2behaviour.core.config import load_config
    from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture
    from text2behaviour.gesture.synthetic import synthetic_corpus

    synthetic_corpus(root / "gcorpus", n_clips=2 if tiny else 4, seconds=8.0 if tiny else 40.0, fps=60.0)
    cfg = load_config(GestureDataConfig, ROOT / "recipes/genea2020/gesture_data.toml")
    prepare_gesture(root / "gcorpus", root / "gesture", cfg)
    return root / "gesture"


def tts_data(root: Path, tiny: bool = False) -> Path:
    from text2behaviour.core.features import MelSpec
    from text2behaviour.tts.data import write_prepared
    from text2behaviour.tts.text.frontend import FrontendConfig
    from text2behaviour.tts.text.symbols import default_symbols

    syms = [s for s in default_symbols().to_list()[2:] if not s.startswith("[")]
    rng = np.random.default_rng(0)
    items = []
    for k in range(8 if tiny else 128):
        n_tok = int(rng.integers(10, 20) if tiny else rng.integers(80, 160))
        toks = [syms[i] for i in rng.integers(0, len(syms), n_tok)]
        frames = int(n_tok * rng.uniform(4.5, 5.5))
        items.append({"id": f"u{k:04d}", "text": "x", "normalized": "x", "tokens": toks,
                      "mel": rng.normal(-5, 2, (80, frames)).astype(np.float32)})
    write_prepared(root / "tts", items, MelSpec(), FrontendConfig())
    return root / "tts"


def vocoder_data(root: Path, tiny: bool = False, sr: int = 22050) -> Path:
    from text2behaviour.core.audio import write_wav

    d = root / "wavs"
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for k in range(2 if tiny else 6):
        write_wav(d / f"w{k}.wav", (0.1 * rng.standard_normal((1 if tiny else 10) * sr)).astype(np.float32), sr)
    return d


def run(kind: str, data: Path, run_dir: Path, overrides: list[str]) -> dict:
    import torch

    from text2behaviour.core.config import load_config, to_dict
    from text2behaviour.core.train import Trainer

    cfg_path = CONFIGS[kind]
    if kind == "gesture":
        from text2behaviour.gesture.train import GestureTask, GestureTrainConfig

        cfg = load_config(GestureTrainConfig, cfg_path, overrides)
        torch.manual_seed(cfg.train.seed)
        task = GestureTask(data, cfg)
    elif kind == "tts":
        from text2behaviour.tts.data import TTSDataset
        from text2behaviour.tts.train import TTSTask, load_train_config

        cfg = load_train_config(cfg_path, overrides)
        task = TTSTask(cfg, TTSDataset(data, cfg.data.max_frames, cfg.data.max_tokens))
    else:
        from text2behaviour.vocoder.train import VocoderTask, load_train_config

        cfg = load_train_config(cfg_path, overrides)
        task = VocoderTask(cfg, data, run_dir)
    params = sum(p.numel() for m in task.modules.values() for p in m.parameters())
    tr = Trainer(task, cfg.train, run_dir, run_config=to_dict(cfg), progress=False)
    if tr.device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    t0 = time.perf_counter()
    tr.fit()
    wall = time.perf_counter() - t0
    recs = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()]
    times = [r["step_time_s"] for r in recs if "step_time_s" in r]
    return {"params_m": params / 1e6, "batch": cfg.train.batch_size, "wall_s": wall, "times": times,
            "peak_gib": torch.cuda.max_memory_allocated() / 2**30 if tr.device.type == "cuda" else None,
            "loss": recs[-1].get("loss")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--scale", choices=["paper", "tiny"], default="paper")
    ap.add_argument("--only", default="gesture,tts,vocoder")
    ap.add_argument("--variants", default="fp32,bf16,compile")
    ap.add_argument("--steps", type=int, default=10, help="timed steps (after --warmup)")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="also write the figures as JSON")
    a = ap.parse_args()
    import torch

    if a.device.startswith("cuda"):
        if not torch.cuda.is_available():
            sys.exit("no CUDA device; use --device cpu --scale tiny for a smoke test")
        card = torch.cuda.get_device_name()
    else:
        card = "CPU"
    print(f"device: {card}; torch {torch.__version__}; scale {a.scale}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="t2b-gpu-speed-") as tmp:
        root = Path(tmp)
        makers = {"gesture": gesture_data, "tts": tts_data, "vocoder": vocoder_data}
        for kind in a.only.split(","):
            data = makers[kind](root, a.scale == "tiny")
            for var in a.variants.split(","):
                if var == "compile" and kind == "tts":
                    print("tts compile: skipped (the decoder is a Python loop per frame; compile unrolls it)")
                    continue
                over = [f"train.device='{a.device}'", f"train.max_steps={a.warmup + a.steps}", "train.log_every=1",
                        "train.eval_every=100000000", "train.ckpt_every=100000000"]
                over += TINY[kind] if a.scale == "tiny" else []
                over += {"fp32": [], "bf16": ["train.precision='bf16'"],
                         "compile": ["train.compile=true"]}[var]
                if a.device == "cpu":
                    over.append("train.accel_on_cpu=true")
                try:
                    r = run(kind, data, root / f"run-{kind}-{var}", over)
                except Exception as e:  # one failing variant must not cost the others' figures
                    print(f"{kind} {var}: FAILED {type(e).__name__}: {str(e).splitlines()[0][:300]}", flush=True)
                    continue
                t = statistics.median(r["times"][a.warmup:] or r["times"])
                row = {"trainer": kind, "variant": var, "card": card, "steps_per_s": 1 / t,
                       "samples_per_s": r["batch"] / t, **{k: r[k] for k in ("params_m", "batch", "peak_gib", "loss")},
                       "first_step_s": r["times"][0], "wall_s": r["wall_s"]}
                rows.append(row)
                mem = f", peak {row['peak_gib']:.1f} GiB" if row["peak_gib"] is not None else ""
                print(f"{kind:8s} {var:8s} {row['params_m']:6.1f} M params, batch {row['batch']}: "
                      f"{row['steps_per_s']:.2f} steps/s ({row['samples_per_s']:.0f} samples/s){mem}; "
                      f"first step {row['first_step_s']:.1f} s", flush=True)
    if a.out:
        a.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
