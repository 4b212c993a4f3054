"""The recipes' GPU-scale configs load and build the published model sizes (docs/training.md)."""

import dataclasses
from pathlib import Path

import pytest

from text2behaviour.core.config import load_config

ROOT = Path(__file__).resolve().parents[2]


def _params(m) -> float:
    return sum(p.numel() for p in m.parameters()) / 1e6


def test_moglow_at_the_stylegestures_size():
    from text2behaviour.gesture.model import MoGlow
    from text2behaviour.gesture.train import GestureTrainConfig

    cfg = load_config(GestureTrainConfig, ROOT / "recipes/genea2020/moglow_paper_gpu.toml")
    assert (cfg.train.device, cfg.train.batch_size, cfg.train.max_steps) == ("cuda", 80, 80000)
    assert cfg.train.lr == 1.5e-3 and cfg.train.warmup_steps == 3000 and cfg.model.pose_dropout == 0.4
    m = MoGlow(dataclasses.replace(cfg.model, pose_dim=45, control_dim=27, style_dim=0))
    assert _params(m) == pytest.approx(82.0, abs=0.5)  # ANCHORS: about 82 M at hidden 512


def test_tacotron2_at_paper_size():
    from text2behaviour.tts.train import load_train_config

    cfg = load_train_config(ROOT / "recipes/ljspeech/tacotron2_paper_gpu.toml")
    assert (cfg.train.device, cfg.train.batch_size) == ("cuda", 64)
    assert _params(cfg.tts_arch.model_cls(cfg.model_config(100, 80))) == pytest.approx(28.0, abs=0.5)


def test_hifigan_v1():
    from text2behaviour.vocoder.hifigan import HiFiGANConfig, HiFiGANGenerator
    from text2behaviour.vocoder.train import load_train_config

    cfg = load_train_config(ROOT / "recipes/ljspeech/hifigan_v1_gpu.toml")
    assert (cfg.train.device, cfg.train.batch_size, cfg.segment_size, cfg.quick) == ("cuda", 16, 8192, False)
    assert cfg.train.optimizer == "adamw" and cfg.train.betas == (0.8, 0.99) and cfg.train.lr == 2e-4
    assert _params(HiFiGANGenerator(HiFiGANConfig.preset(cfg.preset))) == pytest.approx(13.9, abs=0.1)
