import json

import numpy as np
import pytest
import torch

from text2behaviour.core.audio import write_wav
from text2behaviour.core.errors import ConfigError, IncompatibleError, InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.train import Trainer
from text2behaviour.vocoder.data import open_dataset
from text2behaviour.vocoder.train import VocoderTask, load_train_config

TINY_SPEC = dict(sample_rate=8000, n_fft=256, hop_length=64, win_length=256, n_mels=20, fmax=4000.0)
TINY = [
    "preset=v3",
    "generator.upsample_rates=[8, 8]",
    "generator.upsample_kernel_sizes=[16, 16]",
    "generator.upsample_initial_channel=32",
    "generator.resblock_kernel_sizes=[3]",
    "generator.resblock_dilation_sizes=[[1, 3]]",
    *[f"melspec.{k}={v}" for k, v in TINY_SPEC.items()],
    "segment_size=1024",
    "stft_resolutions=[[128, 32, 128], [256, 64, 256]]",
    "mpd_periods=[2, 3]",
    "mpd_width=4",
    "msd_scales=2",
    "msd_width=16",
    "train.batch_size=4",
    "train.log_every=1",
]


def make_corpus(folder, n=3, seconds=1.0, sr=16000):
    """Harmonic tones with different pitches at 16 kHz (resampled to the tiny MelSpec's 8 kHz)."""
    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(int(seconds * sr)) / sr
    for i in range(n):
        f0 = 110.0 * (1 + 0.25 * i)
        x = sum(np.sin(2 * np.pi * k * f0 * t) / k for k in range(1, 8)) * 0.3 * (0.6 + 0.4 * np.sin(3 * t))
        write_wav(folder / f"utt{i}.wav", x.astype(np.float32), sr)
    return folder


def losses(run):
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    return [r["loss"] for r in rows if "loss" in r]


def test_quick_generator_loss_falls(tmp_path):
    data = make_corpus(tmp_path / "wavs")
    cfg = load_train_config(None, TINY + ["train.max_steps=25", "train.lr=3e-3", "quick=true"])
    assert cfg.quick and cfg.segment_size == 1024 and cfg.train.batch_size == 4
    task = VocoderTask(cfg, data, tmp_path / "run")
    assert set(task.modules) == {"generator"}
    res = Trainer(task, cfg.train, tmp_path / "run", progress=False).fit()
    assert res.status == "finished"
    ls = losses(tmp_path / "run")
    assert len(ls) == 25
    assert np.mean(ls[-5:]) < 0.75 * np.mean(ls[:3])


def test_gan_mode_steps_both_optimisers(tmp_path):
    data = make_corpus(tmp_path / "wavs")
    cfg = load_train_config(None, TINY + ["train.max_steps=2"])
    task = VocoderTask(cfg, data, tmp_path / "run")
    assert set(task.modules) == {"generator", "mpd", "msd"}
    tr = Trainer(task, cfg.train, tmp_path / "run", progress=False)
    before = {k: [p.detach().clone() for p in m.parameters()] for k, m in task.modules.items()}
    res = tr.fit()
    assert set(res.last_losses) >= {"loss", "mel_l1", "adv", "fm", "d_loss"}
    for k, m in task.modules.items():
        assert any(not torch.equal(a, b) for a, b in zip(before[k], m.parameters(), strict=True)), k
    assert set(tr.optimizers) == {"generator", "discriminator"}


def test_segments_are_deterministic_and_match_mels(tmp_path):
    data = make_corpus(tmp_path / "wavs", n=4)
    spec = MelSpec(**TINY_SPEC)
    ds, valid = open_dataset(data, spec, 1024, cache_dir=tmp_path / "cache", valid_files=1)
    assert len(ds) == 3 and len(valid) == 1 and (tmp_path / "cache" / "manifest.jsonl").exists()
    a = ds.batch(3, torch.Generator().manual_seed(5))
    b = ds.batch(3, torch.Generator().manual_seed(5))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert a[0].shape == (3, 20, 16) and a[1].shape == (3, 1024)
    assert torch.allclose(a[0], spec.mel(a[1]))
    # the cache is reused: a second open gives the same arrays
    ds2, _ = open_dataset(data, spec, 1024, cache_dir=tmp_path / "cache", valid_files=1)
    assert np.array_equal(np.asarray(ds2.items[0].wav), np.asarray(ds.items[0].wav))


def test_pairs_mode_uses_tts_mels_as_input(tmp_path):
    data = make_corpus(tmp_path / "pairs", n=2)
    spec = MelSpec(**TINY_SPEC)
    for w in sorted(data.glob("*.wav")):
        from text2behaviour.core.audio import read_audio

        x, _ = read_audio(w, spec.sample_rate)
        np.save(w.with_suffix(".npy"), spec.mel_numpy(x) + 0.5)  # a "TTS" mel, offset from the truth
    ds, _ = open_dataset(data, spec, 1024)
    assert ds.mode == "pairs"
    mel, wav = ds.batch(2, torch.Generator().manual_seed(0))
    # frames whose window lies inside the segment agree (the edges see the segment padding)
    assert torch.allclose(mel[..., 2:14], spec.mel(wav)[..., 2:14] + 0.5, atol=1e-3)
    cfg = load_train_config(None, TINY + ["train.max_steps=2", "quick=true"])
    task = VocoderTask(cfg, data, tmp_path / "run")
    Trainer(task, cfg.train, tmp_path / "run", progress=False).fit()
    # a mel that does not belong to its wav is refused, naming the file
    np.save(data / "utt0.npy", np.zeros((20, 3), np.float32))
    with pytest.raises(InputError, match="utt0.npy"):
        open_dataset(data, spec, 1024)


def test_config_layers_and_errors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('preset = "v3"\n[train]\nmax_steps = 7\n')
    cfg = load_train_config(p, ["train.lr=1e-4"])
    assert cfg.preset == "v3" and cfg.train.max_steps == 7 and cfg.train.lr == 1e-4
    assert cfg.train.betas == (0.8, 0.99) and cfg.train.optimizer == "adamw"  # vocoder defaults kept
    with pytest.raises(ConfigError, match="did you mean"):
        load_train_config(None, ["segmnet_size=3"])
    data = make_corpus(tmp_path / "wavs", n=1)
    bad = load_train_config(None, TINY + ["generator.upsample_rates=[8, 4]", "generator.upsample_kernel_sizes=[16, 8]"])
    with pytest.raises(ConfigError, match="hop_length"):
        VocoderTask(bad, data, tmp_path / "run")
    with pytest.raises(InputError, match="no audio"):
        (tmp_path / "empty").mkdir()
        VocoderTask(load_train_config(None, TINY), tmp_path / "empty", tmp_path / "run")


def test_init_from_checks_melspec(tmp_path):
    data = make_corpus(tmp_path / "wavs", n=1)
    cfg = load_train_config(None, TINY + ["train.max_steps=1", "quick=true"])
    res = Trainer(VocoderTask(cfg, data, tmp_path / "a"), cfg.train, tmp_path / "a", progress=False).fit()
    ok = load_train_config(None, TINY + ["train.max_steps=1", f"init_from={str(res.checkpoint)!r}", "quick=true"])
    t2 = VocoderTask(ok, data, tmp_path / "b")
    sd = torch.load(res.checkpoint, weights_only=True)["modules"]["generator"]
    assert all(torch.equal(v, t2.modules["generator"].state_dict()[k]) for k, v in sd.items())
    bad = load_train_config(None, TINY + [f"init_from={str(res.checkpoint)!r}", "melspec.fmax=3000.0", "quick=true"])
    with pytest.raises(IncompatibleError, match="fmax"):
        VocoderTask(bad, data, tmp_path / "c")
