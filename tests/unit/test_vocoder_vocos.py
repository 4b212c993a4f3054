"""Vocos-style generator (vocoder/vocos.py): exact framing, locality, batch independence, and
its training task on a tiny config: loss falls, GAN steps, exact resume, export -> load."""

import json

import numpy as np
import pytest
import torch

from text2behaviour.core.errors import ConfigError
from text2behaviour.core.train import Trainer
from text2behaviour.vocoder import load_vocoder
from text2behaviour.vocoder.train import (
    VocoderTask,
    export_checkpoint,
    load_train_config,
    train,
)
from text2behaviour.vocoder.vocos import VocosConfig, VocosGenerator

from .test_vocoder_train import TINY_SPEC, make_corpus

CFG = VocosConfig(n_mels=20, n_fft=256, hop=64, win_length=256, dim=16, intermediate=32, layers=2)
TINY = ["architecture=vocos", "generator.dim=16", "generator.intermediate=32", "generator.layers=2",
        *[f"melspec.{k}={v}" for k, v in TINY_SPEC.items()], "segment_size=1024",
        "stft_resolutions=[[128, 32, 128], [256, 64, 256]]", "mpd_periods=[2, 3]", "mpd_width=4",
        "msd_scales=2", "msd_width=16", "train.batch_size=2", "train.log_every=1", "train.ckpt_every=2",
        "train.eval_every=1000"]


def _gen(seed=0):
    torch.manual_seed(seed)
    return VocosGenerator(CFG).eval()


@pytest.mark.parametrize("frames", [1, 7, 33])
def test_exact_length(frames):
    with torch.no_grad():
        y = _gen()(torch.randn(2, 20, frames))
    assert y.shape == (2, 1, frames * 64) and torch.isfinite(y).all()


def test_a_frame_changes_only_samples_within_its_reach():
    g = _gen()
    mel = torch.randn(1, 20, 60)
    t0 = 30
    bumped = mel.clone()
    bumped[..., t0] += 3.0
    with torch.no_grad():
        d = (g(bumped) - g(mel)).abs()[0, 0]
    reach = (CFG.kernel // 2) * (1 + CFG.layers)  # frames: embedding conv + one depthwise conv per block
    pad = (CFG.n_fft - CFG.hop) // 2  # frame f spans samples [f * hop - pad, f * hop - pad + n_fft)
    lo = (t0 - reach) * CFG.hop - pad
    hi = (t0 + reach) * CFG.hop - pad + CFG.n_fft
    assert d[max(lo, 0):hi].max() > 1e-4  # the change is heard near its frame
    assert d[: max(lo, 0)].max() == 0 and d[hi:].max() == 0  # and nowhere else


def test_batch_items_are_independent():
    g = _gen()
    a, b = torch.randn(1, 20, 12), torch.randn(1, 20, 12) * 5
    with torch.no_grad():
        assert torch.allclose(g(torch.cat([a, b]))[:1], g(a), atol=1e-6)


def test_config_checks():
    with pytest.raises(ValueError, match="even"):
        VocosConfig(n_fft=1024, hop=255, win_length=1024)
    with pytest.raises(ConfigError, match="architecture"):
        VocoderTask(load_train_config(None, ["architecture=wavenet"]), "unused", "unused")


def _losses(run):
    return [json.loads(x)["loss"] for x in (run / "metrics.jsonl").read_text().splitlines() if '"loss"' in x]


def test_quick_training_loss_falls(tmp_path):
    data = make_corpus(tmp_path / "wavs")
    cfg = load_train_config(None, TINY + ["train.max_steps=30", "train.lr=3e-3", "quick=true"])
    assert cfg.architecture == "vocos" and cfg.quick and "upsample_initial_channel" not in cfg.generator
    res = Trainer(VocoderTask(cfg, data, tmp_path / "run"), cfg.train, tmp_path / "run", progress=False).fit()
    ls = _losses(tmp_path / "run")
    assert res.status == "finished" and len(ls) == 30
    assert np.mean(ls[-5:]) < 0.8 * np.mean(ls[:3])


def test_gan_resume_is_exact_and_export_loads(tmp_path):
    data = make_corpus(tmp_path / "wavs")
    full = train(None, data, tmp_path / "a", overrides=TINY + ["train.max_steps=4"], progress=False)
    train(None, data, tmp_path / "b", overrides=TINY + ["train.max_steps=2"], progress=False)
    resumed = train(None, data, tmp_path / "b", overrides=TINY + ["train.max_steps=4"], progress=False)
    assert full.step == resumed.step == 4
    assert _losses(tmp_path / "a") == _losses(tmp_path / "b")  # bit-exact, step for step
    sa = torch.load(full.checkpoint, weights_only=True)
    sb = torch.load(resumed.checkpoint, weights_only=True)
    for m in ("generator", "mpd", "msd"):
        assert all(torch.equal(v, sb["modules"][m][k]) for k, v in sa["modules"][m].items()), m
    art = export_checkpoint(sa, tmp_path / "vocoder-vocos.safetensors")
    voc = load_vocoder(str(art))
    assert voc.describe()["name"] == "vocos" and voc.melspec.sample_rate == 8000  # no name set: its architecture
    g = VocoderTask(load_train_config(None, TINY), data, tmp_path / "c").modules["generator"]
    g.load_state_dict(sa["modules"]["generator"])
    mel = torch.randn(1, 20, 10)
    with torch.no_grad():
        assert torch.equal(voc(mel), g.eval()(mel).squeeze(1).clamp(-1, 1))


def test_recipe_config_builds_for_the_shared_melspec():
    from pathlib import Path

    from text2behaviour.core.features import MelSpec
    from text2behaviour.vocoder.train import resolve_generator

    path = Path(__file__).resolve().parents[2] / "recipes" / "demo" / "vocoder.toml"
    cfg = load_train_config(path)
    assert cfg.architecture == "vocos" and not cfg.quick and cfg.train.ckpt_every <= 1000
    gcfg = resolve_generator(cfg, MelSpec())
    assert (gcfg.n_fft, gcfg.hop, gcfg.n_mels, gcfg.dim, gcfg.layers) == (1024, 256, 80, 384, 8)
    with torch.no_grad():
        assert VocosGenerator(gcfg)(torch.zeros(1, 80, 3)).shape == (1, 1, 768)


def test_cpu_recipe_config_is_generator_only_at_the_melspec_frame():
    from pathlib import Path

    from text2behaviour.core.features import MelSpec
    from text2behaviour.vocoder.train import resolve_generator

    path = Path(__file__).resolve().parents[2] / "recipes" / "demo" / "vocos.toml"
    cfg = load_train_config(path)
    assert cfg.architecture == "vocos" and cfg.quick and cfg.segment_size % 256 == 0
    gcfg = resolve_generator(cfg, MelSpec())
    assert (gcfg.n_fft, gcfg.hop, gcfg.win_length, gcfg.dim, gcfg.layers) == (1024, 256, 1024, 192, 6)
    with torch.no_grad():
        assert VocosGenerator(gcfg)(torch.zeros(1, 80, 5)).shape == (1, 1, 5 * 256)


def test_generator_only_resume_is_exact(tmp_path):
    """The CPU recipe's mode (quick = true in the file, no --quick: mel + STFT losses, no GAN)."""
    data = make_corpus(tmp_path / "wavs")
    sets = TINY + ["quick=true", "train.lr=1e-3"]
    full = train(None, data, tmp_path / "a", overrides=sets + ["train.max_steps=4"], progress=False)
    train(None, data, tmp_path / "b", overrides=sets + ["train.max_steps=2"], progress=False)
    resumed = train(None, data, tmp_path / "b", overrides=sets + ["train.max_steps=4"], progress=False)
    assert _losses(tmp_path / "a") == _losses(tmp_path / "b") and len(_losses(tmp_path / "a")) == 4
    sa = torch.load(full.checkpoint, weights_only=True)
    sb = torch.load(resumed.checkpoint, weights_only=True)
    assert set(sa["modules"]) == {"generator"}
    assert all(torch.equal(v, sb["modules"]["generator"][k]) for k, v in sa["modules"]["generator"].items())


def test_vocos_spec_finds_the_installed_vocos_and_the_pipeline_refuses_another_melspec(tmp_path, monkeypatch):
    from text2behaviour.core import model_lookup
    from text2behaviour.core.errors import ArtifactError, IncompatibleError
    from text2behaviour.core.features import MelSpec
    from text2behaviour.pipeline.synthesizer import Synthesizer

    models = tmp_path / "models"
    models.mkdir()
    monkeypatch.setattr(model_lookup, "SHIPPED_MODELS", tmp_path / "none")
    monkeypatch.setenv("T2B_MODELS", str(models))
    with pytest.raises(ArtifactError, match="no Vocos vocoder is installed"):
        load_vocoder("vocos")
    data = make_corpus(tmp_path / "wavs")
    res = train(None, data, tmp_path / "run", overrides=TINY + ["quick=true", "train.max_steps=1"], progress=False)
    export_checkpoint(torch.load(res.checkpoint, weights_only=True), models / "vocoder-a-vocos.safetensors")
    voc = load_vocoder("vocos")
    assert voc.meta["architecture"] == "vocos" and voc.melspec.sample_rate == 8000
    # a TTS at the shared MelSpec (22050 Hz) must not be paired with this 8 kHz vocoder
    from text2behaviour.tts.inference import TTS
    from text2behaviour.tts.model import DurationTacotron, DurationTacotronConfig
    from text2behaviour.tts.text.symbols import default_symbols

    syms = default_symbols()
    cfg = DurationTacotronConfig.preset("tiny", n_symbols=len(syms))
    with pytest.raises(IncompatibleError, match="sample_rate") as e:
        Synthesizer(TTS.from_model(DurationTacotron(cfg), cfg, syms, MelSpec()), voc, None)
    assert "n_fft" in str(e.value) and "hop_length" in str(e.value) and "n_mels" in str(e.value)
