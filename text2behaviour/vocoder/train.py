"""HiFi-GAN training on the core loop (`t2b train vocoder`) and export to a release artifact.

Full mode (default): GAN training as published: generator vs multi-period + multi-scale
discriminators, least-squares adversarial loss + 2 x feature matching + 45 x mel L1, two
AdamW optimisers (2e-4, betas 0.8/0.99, exponential decay).

QUICK MODE (`--quick`, clearly not HiFi-GAN quality): CPU smoke-scale training of the
generator alone with mel-L1 + multi-resolution STFT losses, no discriminators. It shows the
pipeline works end to end in minutes; its audio is buzzy. Use full mode for a real vocoder.

Fine-tuning on teacher-forced TTS mels: point --data at a folder of NAME.npy + NAME.wav pairs
(see data.py) and set init_from to a vocoder checkpoint or artifact.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from text2behaviour.core.artifacts import load_artifact, save_artifact
from text2behaviour.core.checkpoints import load_checkpoint
from text2behaviour.core.config import from_dict, load_config, merge, parse_overrides, read_config_file, to_dict
from text2behaviour.core.errors import ArtifactError, ConfigError, IncompatibleError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.train import TrainConfig, TrainResult, TrainTask, fit_task
from text2behaviour.vocoder.data import open_dataset
from text2behaviour.vocoder.discriminators import MultiPeriodDiscriminator, MultiScaleDiscriminator
from text2behaviour.vocoder.hifigan import HiFiGANConfig, HiFiGANGenerator
from text2behaviour.vocoder.losses import (
    MultiResolutionSTFTLoss,
    discriminator_loss,
    feature_matching_loss,
    generator_adversarial_loss,
    mel_l1_loss,
)
from text2behaviour.vocoder.vocos import VocosConfig, VocosGenerator

__all__ = ["VocoderTrainConfig", "VocoderTask", "load_train_config", "train", "export_checkpoint"]


def _gan_train() -> TrainConfig:
    return TrainConfig(
        max_steps=2_500_000, batch_size=16, optimizer="adamw", lr=2e-4, betas=(0.8, 0.99),
        schedule="exponential", decay_rate=0.999, decay_every=1000, grad_clip_norm=None,
        log_every=100, eval_every=5000, ckpt_every=5000,
    )


@dataclass
class VocoderTrainConfig:
    name: str = ""  # the artifact's name; "" = "hifigan-<preset>" or "vocos"
    architecture: str = "hifigan"  # hifigan | vocos (ConvNeXt at the frame rate + ISTFT head: vocos.py)
    preset: str = "v1"  # v1 | v2 | v3: generator shape, refined by `generator`
    generator: dict[str, Any] = field(default_factory=dict)  # HiFiGANConfig (or VocosConfig) fields over the preset
    melspec: dict[str, Any] = field(default_factory=dict)  # MelSpec fields over the default
    data_mode: str = "auto"  # auto | wav | pairs (teacher-forced TTS mels)
    segment_size: int = 8192
    cache: bool = True  # resample audio once into <run>/audio-cache
    valid_files: int = 1
    quick: bool = False  # QUICK MODE: generator only, mel + multi-resolution STFT losses
    lambda_mel: float = 45.0
    lambda_fm: float = 2.0
    lambda_adv: float = 1.0
    lambda_stft: float = 1.0  # quick mode only
    stft_resolutions: list[list[int]] = field(
        default_factory=lambda: [[512, 128, 512], [1024, 256, 1024], [2048, 512, 2048]]
    )
    mpd_periods: list[int] = field(default_factory=lambda: [2, 3, 5, 7, 11])
    mpd_width: int = 32
    msd_scales: int = 3
    msd_width: int = 128
    init_from: str = ""  # checkpoint (.pt) or vocoder artifact (.safetensors) to start from
    train: TrainConfig = field(default_factory=_gan_train)


QUICK_DEFAULTS: dict[str, Any] = {
    "name": "hifigan-quick",
    "preset": "v2",
    "generator": {"upsample_initial_channel": 64},  # half of V2: a few steps per second on a laptop
    "segment_size": 4096,
    "quick": True,
    "lambda_mel": 1.0,
    "train": {"max_steps": 200, "batch_size": 4, "lr": 1e-3, "schedule": "constant",
              "log_every": 10, "eval_every": 100, "ckpt_every": 100, "grad_clip_norm": 10.0},
}


def load_train_config(config: VocoderTrainConfig | str | os.PathLike | None = None,
                      overrides: list[str] | None = None) -> VocoderTrainConfig:
    """Defaults < quick-mode defaults (when the file or an override sets quick = true; `--quick`
    is `--set quick=true`) < TOML/JSON file (or a VocoderTrainConfig as it is) < `--set`
    overrides (nested keys merge)."""
    if isinstance(config, VocoderTrainConfig):
        return load_config(VocoderTrainConfig, config, overrides)
    file_data = read_config_file(config) if config is not None else {}
    over = parse_overrides(overrides)
    data = to_dict(VocoderTrainConfig())
    if over.get("quick", file_data.get("quick", False)) is True:
        arch = over.get("architecture", file_data.get("architecture", "hifigan"))
        # the quick generator shape is HiFi-GAN's; a quick Vocos keeps its own (small) defaults
        data = merge(data, QUICK_DEFAULTS if arch == "hifigan" else
                     {k: v for k, v in QUICK_DEFAULTS.items() if k not in ("generator", "preset", "name")})
    return from_dict(VocoderTrainConfig, merge(merge(data, file_data), over))


ARCHITECTURES = ("hifigan", "vocos")


def generator_for(arch: str, gcfg) -> HiFiGANGenerator | VocosGenerator:
    return VocosGenerator(gcfg) if arch == "vocos" else HiFiGANGenerator(gcfg)


def config_for(arch: str, d: dict) -> HiFiGANConfig | VocosConfig:
    if arch not in ARCHITECTURES:
        raise ConfigError(f"architecture must be one of {', '.join(ARCHITECTURES)}, got {arch!r}")
    return (VocosConfig if arch == "vocos" else HiFiGANConfig).from_dict(d)


def resolve_generator(cfg: VocoderTrainConfig, spec: MelSpec) -> HiFiGANConfig | VocosConfig:
    if cfg.architecture == "vocos":
        try:  # the STFT frame of the head follows the MelSpec unless the config says otherwise
            gcfg = from_dict(VocosConfig, {"n_mels": spec.n_mels, "n_fft": spec.n_fft, "hop": spec.hop_length,
                                           "win_length": spec.win_length, **cfg.generator})
        except (ValueError, TypeError) as e:
            raise ConfigError(f"generator: {e}") from e
        if gcfg.hop != spec.hop_length or gcfg.n_mels != spec.n_mels:
            raise ConfigError(f"generator hop {gcfg.hop} / n_mels {gcfg.n_mels} differ from the melspec's "
                              f"{spec.hop_length} / {spec.n_mels}")
        return gcfg
    config_for(cfg.architecture, {})  # unknown architecture -> ConfigError
    try:
        base = HiFiGANConfig.preset(cfg.preset)
        gcfg = from_dict(HiFiGANConfig, {**base.to_dict(), "n_mels": spec.n_mels, **cfg.generator})
    except (ValueError, TypeError) as e:
        raise ConfigError(f"generator: {e}") from e
    if gcfg.hop_length != spec.hop_length:
        raise ConfigError(
            f"generator.upsample_rates {gcfg.upsample_rates} multiply to {gcfg.hop_length}, "
            f"but melspec.hop_length is {spec.hop_length}"
        )
    return gcfg


def _melspec(cfg: VocoderTrainConfig) -> MelSpec:
    return MelSpec.from_dict({**MelSpec().to_dict(), **cfg.melspec})


class VocoderTask(TrainTask):
    """HiFi-GAN or Vocos generator (+ discriminators unless quick) trained on random segments."""

    kind = "vocoder"
    manual_optimization = True

    def __init__(self, cfg: VocoderTrainConfig, data_dir: str | os.PathLike, run_dir: str | os.PathLike) -> None:
        super().__init__()
        self.cfg = cfg
        self.spec = _melspec(cfg)
        init = _read_init(cfg.init_from) if cfg.init_from else None
        self.arch = cfg.architecture
        if init is not None:
            src_spec = MelSpec.from_dict(init["melspec"])
            if cfg.melspec:
                src_spec.check_compatible(self.spec, cfg.init_from, "this run's melspec")
            self.spec = src_spec
            self.arch = init["architecture"]
            self.gcfg = config_for(self.arch, init["config"])
        else:
            self.gcfg = resolve_generator(cfg, self.spec)
        cache = Path(run_dir) / "audio-cache" if cfg.cache else None
        self.data, self.valid = open_dataset(data_dir, self.spec, cfg.segment_size, cfg.data_mode, cache,
                                             cfg.valid_files)
        self.modules["generator"] = generator_for(self.arch, self.gcfg)
        if not cfg.quick:
            self.modules["mpd"] = MultiPeriodDiscriminator(cfg.mpd_periods, cfg.mpd_width)
            self.modules["msd"] = MultiScaleDiscriminator(cfg.msd_scales, cfg.msd_width)
        self.stft_loss = MultiResolutionSTFTLoss(cfg.stft_resolutions)
        if init is not None:
            self._load_init(init)

    # ------------------------------------------------------------------ init_from
    def _load_init(self, init: dict) -> None:
        g = self.modules["generator"]
        if init["weight_norm"] or self.arch == "vocos":
            g.load_state_dict(init["modules"]["generator"])
        else:  # an exported artifact: folded weights; re-derive weight norm from them
            g.remove_weight_norm()
            g.load_state_dict(init["modules"]["generator"])
            g.apply_weight_norm()
        for k in ("mpd", "msd"):
            if k in self.modules and k in init["modules"]:
                self.modules[k].load_state_dict(init["modules"][k])

    def param_groups(self) -> dict[str, list]:
        groups = {"generator": list(self.modules["generator"].parameters())}
        if not self.cfg.quick:
            groups["discriminator"] = list(self.modules["mpd"].parameters()) + list(self.modules["msd"].parameters())
        return groups

    # ------------------------------------------------------------------ steps
    def batch(self, step: int, generator: torch.Generator):
        if self.trainer is None:
            return self.data.batch(2, generator)
        picks = self.data.draw(self.trainer.cfg.batch_size, generator)  # the global batch
        return self.data.load(self.trainer.shard(picks), self.trainer.device)

    def training_step(self, batch, step: int) -> dict[str, Any]:
        mel, y = batch  # (B, n_mels, S/hop), (B, S)
        cfg = self.cfg
        y_hat = self.modules["generator"](mel)  # (B, 1, S)
        y1 = y.unsqueeze(1)
        mel_l1 = mel_l1_loss(self.spec, y_hat, y)
        if cfg.quick:
            sc, lmag = self.stft_loss(y_hat, y)
            loss = cfg.lambda_mel * mel_l1 + cfg.lambda_stft * (sc + lmag)
            self._check(loss, step)
            self.trainer.optimize("generator", loss)
            return {"loss": loss, "mel_l1": mel_l1, "stft_sc": sc, "stft_logmag": lmag}
        # Discriminator step on a detached generator output. Real and fake go through each
        # discriminator in one forward call (data-parallel wrappers allow one per backward).
        B = y1.shape[0]
        d_loss = y1.new_zeros(())
        for name in ("mpd", "msd"):
            outs, _ = self.modules[name](torch.cat([y1, y_hat.detach()]))
            d_loss = d_loss + discriminator_loss([o[:B] for o in outs], [o[B:] for o in outs])
        self._check(d_loss, step)
        self.trainer.optimize("discriminator", d_loss)
        # Generator step: adversarial + feature matching + mel L1. The discriminators run
        # unwrapped: only the generator's gradients are synchronised and stepped here.
        adv = fm = y1.new_zeros(())
        for name in ("mpd", "msd"):
            outs, feats = self.trainer.raw_modules[name](torch.cat([y1, y_hat]))
            adv = adv + generator_adversarial_loss([o[B:] for o in outs])
            fm = fm + feature_matching_loss([[f[:B] for f in fs] for fs in feats],
                                            [[f[B:] for f in fs] for fs in feats])
        g_loss = cfg.lambda_adv * adv + cfg.lambda_fm * fm + cfg.lambda_mel * mel_l1
        self._check(g_loss, step)
        self.trainer.optimize("generator", g_loss)
        return {"loss": g_loss, "mel_l1": mel_l1, "adv": adv, "fm": fm, "d_loss": d_loss}

    @staticmethod
    def _check(loss: torch.Tensor, step: int) -> None:
        if not torch.isfinite(loss):
            raise ArtifactError(f"loss became {float(loss)} at step {step}; lower train.lr")

    def evaluate(self, step: int, out_dir: Path) -> dict[str, float]:
        """Copy-synthesis of the held-out utterance (first 4 s): mel L1 and a wav sample."""
        import numpy as np

        from text2behaviour.core.audio import write_wav

        it = self.valid[0]
        n = min(len(it.wav), 4 * self.spec.sample_rate) // self.spec.hop_length * self.spec.hop_length
        if n == 0:
            return {}
        y = torch.from_numpy(np.asarray(it.wav[:n], np.float32))[None].to(self.trainer.device)
        mel = y.new_tensor(np.asarray(it.mel[:, : n // self.spec.hop_length])) [None] if it.mel is not None \
            else self.spec.mel(y)
        y_hat = self.modules["generator"](mel).squeeze(1)
        write_wav(Path(out_dir) / f"{it.name}.wav", y_hat[0].cpu().numpy(), self.spec.sample_rate)
        return {"val_mel_l1": float(mel_l1_loss(self.spec, y_hat, y))}

    def checkpoint_meta(self) -> dict[str, Any]:
        return {
            "architecture": self.arch,
            "config": self.gcfg.to_dict(),
            "melspec": self.spec.to_dict(),
            "name": self.cfg.name or (f"hifigan-{self.cfg.preset}" if self.arch == "hifigan" else self.arch),
            "quick": self.cfg.quick,
            "data_mode": self.data.mode,
            "training": to_dict(self.cfg),
        }


def _read_init(path: str) -> dict:
    """Generator (+ discriminator) weights, config and MelSpec from a checkpoint or artifact."""
    p = Path(path)
    if p.suffix == ".safetensors":
        art = load_artifact(p, kind="vocoder")
        art.require("melspec")
        return {"config": art.config, "melspec": art.meta["melspec"], "weight_norm": False,
                "architecture": art.meta.get("architecture", "hifigan"), "modules": {"generator": art.tensors}}
    state = load_checkpoint(p)
    if state.get("kind") != "vocoder":
        raise ArtifactError(f"{p}: init_from needs a vocoder checkpoint, got kind {state.get('kind')!r}")
    meta = json.loads(state["meta"])
    return {"config": meta["config"], "melspec": meta["melspec"], "weight_norm": True,
            "architecture": meta.get("architecture", "hifigan"), "modules": state["modules"]}


def train(config: VocoderTrainConfig | str | os.PathLike | None, data: str | os.PathLike,
          run_dir: str | os.PathLike, overrides: list[str] | None = None, progress: bool = True) -> TrainResult:
    """`t2b train vocoder`: train (or resume) in run_dir on a folder of audio (or mel/wav pairs).
    Under torchrun rank 0 fills the audio cache first, the others read it."""
    cfg = load_train_config(config, overrides)
    return fit_task(lambda: VocoderTask(cfg, data, run_dir), cfg.train, run_dir, to_dict(cfg), progress)


def export_checkpoint(state: dict[str, Any], out: str | os.PathLike) -> Path:
    """Training checkpoint -> generator-only artifact (kind "vocoder", weight norm removed)."""
    try:
        meta = json.loads(state["meta"])
        arch = meta.get("architecture", "hifigan")
        gcfg = config_for(arch, meta["config"])
        spec = MelSpec.from_dict(meta["melspec"])
        weights = state["modules"]["generator"]
    except (KeyError, TypeError, ValueError, ConfigError, json.JSONDecodeError) as e:
        raise ArtifactError(f"vocoder checkpoint lacks generator weights or metadata ({e})") from e
    if gcfg.hop_length != spec.hop_length:
        raise IncompatibleError(f"generator hop {gcfg.hop_length} != melspec hop {spec.hop_length}")
    g = VocosGenerator(gcfg) if arch == "vocos" else HiFiGANGenerator(gcfg, weight_norm=True)
    g.load_state_dict(weights)
    g.remove_weight_norm()
    return save_artifact(
        out, dict(g.state_dict()), kind="vocoder", config=dataclasses.asdict(gcfg),
        melspec=spec.to_dict(), name=meta.get("name", arch), architecture=arch,
        quick=bool(meta.get("quick", False)), train_step=int(state.get("step", 0)),
    )
