"""Tiny but real TTS and gesture artifacts for pipeline tests: prepare -> train 2 steps -> export."""

from pathlib import Path

from text2behaviour.core.checkpoints import load_checkpoint
from text2behaviour.core.train import TrainConfig
from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture
from text2behaviour.gesture.model import MoGlowConfig
from text2behaviour.gesture.synthetic import synthetic_corpus
from text2behaviour.gesture.train import GestureTrainConfig
from text2behaviour.gesture.train import export_checkpoint as export_gesture
from text2behaviour.gesture.train import train as train_gesture
from text2behaviour.tts.train import export_checkpoint as export_tts
from text2behaviour.tts.train import train as train_tts

from .tts_synthetic import write_synthetic

TTS_TINY = ["preset='tiny'", "train.batch_size=2", "train.max_steps=2", "train.eval_every=1000",
            "train.ckpt_every=2", "data.griffin_lim_iters=0", "data.eval_items=0"]
GESTURE_TINY = MoGlowConfig(n_steps=2, hidden=16, cond_embed=16, control_past=2, control_future=4, prev_poses=2)


def build_models(root: Path) -> Path:
    """Write tts-tiny.safetensors and gesture-tiny.safetensors under root/models; return that folder."""
    models = root / "models"
    models.mkdir(parents=True, exist_ok=True)
    write_synthetic(root / "tts_data")
    res = train_tts(None, root / "tts_data", root / "tts_run", TTS_TINY, progress=False)
    export_tts(load_checkpoint(res.checkpoint), models / "tts-tiny.safetensors")
    synthetic_corpus(root / "g_corpus", n_clips=2, seconds=3.0, fps=20.0)
    prepare_gesture(root / "g_corpus", root / "g_prep", GestureDataConfig())
    cfg = GestureTrainConfig(window=10, model=GESTURE_TINY,
                             train=TrainConfig(max_steps=2, batch_size=2, log_every=1, ckpt_every=2))
    res = train_gesture(cfg, root / "g_prep", root / "g_run", progress=False)
    export_gesture(load_checkpoint(res.checkpoint), models / "gesture-tiny.safetensors")
    return models
