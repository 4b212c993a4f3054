"""Training wrapper for the acoustic models on the core loop, and export.

Config (TOML): top-level `arch` ("attention": Tacotron 2, the default; "durations": the
non-attentive DurationTacotron), `preset` and `name`, tables [model] (overrides of the preset),
[loss] (LossConfig), [data] (DataConfig), [teacher] (scheduled sampling, attention only),
[train] (core TrainConfig).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.config import from_dict, load_config, to_dict
from text2behaviour.core.errors import ArtifactError, ConfigError, InputError
from text2behaviour.core.io import write_npy_atomic
from text2behaviour.core.plots import alignment_plot
from text2behaviour.core.spectral import GriffinLimConfig, mel_to_wav
from text2behaviour.core.train import TrainConfig, TrainResult, TrainTask, fit_task
from text2behaviour.tts.archs import TTSArch, get_arch
from text2behaviour.tts.data import TTSDataset
from text2behaviour.tts.losses import LossConfig, alignment_metrics

__all__ = ["DataConfig", "TeacherConfig", "TTSTrainConfig", "TTSTask", "load_train_config", "train",
           "export_checkpoint"]


@dataclass
class DataConfig:
    max_frames: int = 1000  # skip utterances longer than this (11.6 s at 86 fps)
    max_tokens: int = 300
    eval_items: int = 2  # utterances plotted/synthesised at each evaluation
    griffin_lim_iters: int = 32  # 0 = save mels only


@dataclass
class TeacherConfig:
    """Scheduled sampling: the chance of feeding the model's own previous frame rises linearly
    from 0 at `start_step` to `self_feed` at `start_step + ramp_steps`."""

    self_feed: float = 0.0
    start_step: int = 0
    ramp_steps: int = 1000

    def __post_init__(self) -> None:
        if not 0.0 <= self.self_feed <= 1.0:
            raise ConfigError(f"teacher.self_feed must be in [0, 1], got {self.self_feed}")
        if self.start_step < 0 or self.ramp_steps < 0:
            raise ConfigError("teacher.start_step and teacher.ramp_steps must be >= 0")

    def at(self, step: int) -> float:
        if step < self.start_step:
            return 0.0
        return self.self_feed * min(1.0, (step - self.start_step + 1) / max(self.ramp_steps, 1))


@dataclass
class TTSTrainConfig:
    name: str = "tts"
    # the voice's name in `--voice NAME` (t2b models lists it); empty: the artifact's name
    voice: str = ""
    # a TTS checkpoint (.pt) or exported TTS artifact (.safetensors: e.g. another voice's shipped
    # model, float16 read as float32) whose weights a fresh run starts from (a resumed run ignores
    # it); modules it lacks (e.g. the pitch path added to a trained model) start as built
    init_from: str = ""
    arch: str = "attention"
    preset: str = "small"
    model: dict[str, Any] = field(default_factory=dict)
    loss: LossConfig = field(default_factory=LossConfig)
    data: DataConfig = field(default_factory=DataConfig)
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        get_arch(self.arch)  # ConfigError naming the known archs

    @property
    def tts_arch(self) -> TTSArch:
        return get_arch(self.arch)

    def model_config(self, n_symbols: int, n_mels: int):
        cls, presets = self.tts_arch.config_cls, self.tts_arch.presets
        if self.preset not in presets:
            raise ConfigError(f"preset: unknown {self.preset!r}; choose {', '.join(presets)}")
        for k in ("n_symbols", "n_mels", "arch"):
            if k in self.model:
                raise ConfigError(f"model.{k} comes from the prepared data or `arch`; remove it from the config")
        try:
            return from_dict(cls, {**presets[self.preset], **self.model, "n_symbols": n_symbols, "n_mels": n_mels},
                             "model")
        except ValueError as e:
            raise ConfigError(str(e)) from e


class TTSTask(TrainTask):
    kind = "tts"

    def __init__(self, cfg: TTSTrainConfig, data: TTSDataset) -> None:
        super().__init__()
        self.cfg, self.data = cfg, data
        self.arch = cfg.tts_arch
        self.model_cfg = cfg.model_config(len(data.symbols), data.melspec.n_mels)
        self.arch.check_data(data)
        self.modules["tacotron"] = self.arch.model_cls(self.model_cfg)  # key kept for checkpoint compatibility
        if getattr(self.model_cfg, "pitch", False) and not data.has_pitch:
            raise InputError(f"{data.root}: model.pitch needs each utterance's pitch (pitch/ and stats.json "
                             "'pitch'); rerun `t2b prepare tts` on the corpus (it adds them, reusing the mels)")
        if cfg.init_from:
            _load_init(self.modules["tacotron"], cfg.init_from, data)
        self._outputs: dict | None = None
        if cfg.loss.adv_weight > 0:  # a mel patch discriminator beside it (tts/adversarial.py)
            from text2behaviour.tts.adversarial import MelPatchDiscriminator

            if cfg.arch != "durations":
                raise ConfigError(f"loss.adv_weight needs arch 'durations', not {cfg.arch!r}")
            self.modules["mel_disc"] = MelPatchDiscriminator()
            self.manual_optimization = True
            # the model's outputs of each training step, for the adversarial losses
            self.modules["tacotron"].register_forward_hook(lambda m, args, out: setattr(self, "_outputs", out))

    def batch(self, step: int, generator) -> dict:
        idx = self.data.sample(generator, self.cfg.train.batch_size)  # the global batch
        return self.data.collate(self.trainer.shard(idx) if self.trainer else idx, self.model_cfg.r)

    def param_groups(self) -> dict[str, list]:
        groups = self.arch.param_groups(self) or {"main": list(self.modules["tacotron"].parameters())}
        if "mel_disc" in self.modules:
            groups["disc"] = list(self.modules["mel_disc"].parameters())
        return groups

    def training_step(self, batch: dict, step: int) -> dict:
        dev = self.trainer.device if self.trainer else "cpu"
        batch = _to(batch, dev)
        losses = self.arch.training_step(self, batch, step)
        if "mel_disc" not in self.modules:
            return losses
        return self._adversarial(batch, losses, step)

    def _adversarial(self, batch: dict, losses: dict, step: int) -> dict:
        """Manual optimisation: the discriminator's step, then the TTS's on its losses plus the
        adversarial and feature-matching terms (from loss.adv_start on; the discriminator's learning-rate
        schedule, warm-up included, starts there)."""
        import torch

        from text2behaviour.tts.adversarial import discriminator_loss, generator_loss, mel_windows

        lc, loss = self.cfg.loss, losses["loss"]
        if not torch.isfinite(loss):
            raise ArtifactError(f"loss became {float(loss)} at step {step}; lower train.lr")
        if step > lc.adv_start:
            disc = self.modules["mel_disc"]
            real, fake = mel_windows(batch["mels"], self._outputs["mel_post"], batch["mel_lens"], lc.adv_frames)
            d = discriminator_loss(disc, real, fake)
            if not torch.isfinite(d):
                raise ArtifactError(f"discriminator loss became {float(d)} at step {step}; "
                                    "lower loss.adv_weight or train.lr")
            self.trainer.optimize("disc", d)
            adv, fm = generator_loss(disc, real, fake)
            loss = loss + lc.adv_weight * adv + lc.adv_fm_weight * fm
            if not torch.isfinite(loss):
                raise ArtifactError(f"loss became {float(loss)} at step {step} with the adversarial terms; "
                                    "lower loss.adv_weight")
            losses = {**losses, "disc": d.detach(), "adv": adv.detach(), "fm": fm.detach()}
        gn = self.trainer.optimize("main", loss)
        self._outputs = None
        return {**losses, "loss": loss.detach(), **({"grad_norm": gn} if gn is not None else {})}

    def checkpoint_meta(self) -> dict[str, Any]:
        return {
            "name": self.cfg.name,
            "voice": self.cfg.voice,
            "config": to_dict(self.model_cfg),
            "symbols": self.data.symbols.to_list(),
            "melspec": self.data.melspec.to_dict(),
            "stats": {"mel_mean": self.data.stats["mel_mean"], "mel_std": self.data.stats["mel_std"]},
            "frontend": to_dict(self.data.frontend),
        }

    def evaluate(self, step: int, out_dir: Path) -> dict[str, float]:
        """Teacher-forced alignments (PNG + metrics) and free-running samples (mel .npy, wav)."""
        import torch

        from text2behaviour.tts.inference import TTS

        model = self.modules["tacotron"]
        model.eval()
        idx = self.data.order[:: max(1, len(self.data) // max(self.cfg.data.eval_items, 1))][: self.cfg.data.eval_items]
        b = self.data.collate(idx, self.model_cfg.r)
        dev = next(model.parameters()).device
        out = self.arch.teacher_forward(self, model, _to(b, dev))
        out_dir.mkdir(parents=True, exist_ok=True)
        metrics: dict[str, list] = {"monotonic": [], "focus": [], "coverage": [], "finished": []}
        tts = TTS(model, self.model_cfg, self.data.symbols, self.data.melspec,
                  {"mel_mean": self.data.stats["mel_mean"], "mel_std": self.data.stats["mel_std"]}, self.data.frontend,
                  device=str(dev))
        for k, i in enumerate(idx):
            steps = -(-int(b["mel_lens"][k]) // self.model_cfg.r)
            a = out["alignment"][k, :steps, : int(b["token_lens"][k])].cpu().numpy()
            m = alignment_metrics(a, a.shape[1])
            for key in ("monotonic", "focus", "coverage"):
                metrics[key].append(m[key])
            uid = self.data.items[i]["id"]
            how = self.arch.teacher_label
            alignment_plot(a, out_dir / f"{uid}-teacher.png", f"step {step} {uid} ({how})")
            dec = tts.decode([self.data.ids[i]])[0]
            metrics["finished"].append(float(dec.finished))
            alignment_plot(dec.alignment, out_dir / f"{uid}-free.png", f"step {step} {uid} (free running)")
            write_npy_atomic(out_dir / f"{uid}.npy", dec.mel)
            if self.cfg.data.griffin_lim_iters > 0:
                from text2behaviour.core.audio import write_wav

                gl = GriffinLimConfig(n_iter=self.cfg.data.griffin_lim_iters)
                wav = mel_to_wav(dec.mel, self.data.melspec, gl)
                peak = float(np.abs(wav).max(initial=0.0))
                wav = wav / peak * 0.9 if peak > 0.9 else wav
                write_wav(out_dir / f"{uid}.wav", wav, self.data.melspec.sample_rate)
        model.train()
        del torch
        return {k: float(np.mean(v)) for k, v in metrics.items() if v}


def _to(batch: dict, dev) -> dict:
    """A collated batch with its tensors on `dev` (index lists stay as they are)."""
    return {k: (v.to(dev) if hasattr(v, "to") else v) for k, v in batch.items()}


def load_train_config(config: TTSTrainConfig | str | os.PathLike | None = None,
                      overrides: list[str] | None = None) -> TTSTrainConfig:
    """Defaults < TOML/JSON file (or a TTSTrainConfig as it is) < `--set` overrides."""
    return load_config(TTSTrainConfig, config, overrides)


def _load_init(model, path: str, data: TTSDataset | None = None) -> None:
    """Weights of a TTS checkpoint, or of an exported TTS artifact (its own tensors, not a mel
    refiner's; the artifact's symbol table and MelSpec must be the data's), into `model`; only
    modules the source lacks stay as built."""
    from text2behaviour.core.checkpoints import load_checkpoint

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"init_from: {p} not found")
    if p.suffix == ".safetensors":
        import torch

        from text2behaviour.core.artifacts import load_artifact
        from text2behaviour.tts.refiner import PREFIX

        art = load_artifact(p, kind="tts")
        if data is not None and art.meta.get("symbols") != data.symbols.to_list():
            raise ConfigError(f"init_from: {p}'s symbol table is not the one of {data.root}")
        if data is not None and art.meta.get("melspec") != data.melspec.to_dict():
            raise ConfigError(f"init_from: {p}'s mel analysis (melspec) is not the one of {data.root}")
        weights = {k: v.to(torch.float32) if v.is_floating_point() else v
                   for k, v in art.tensors.items() if not k.startswith(PREFIX)}
    else:
        state = load_checkpoint(p)
        if state.get("kind") != "tts" or "tacotron" not in state.get("modules", {}):
            raise ConfigError(f"init_from: {p} is not a TTS training checkpoint (kind {state.get('kind')!r})")
        weights = state["modules"]["tacotron"]
    try:
        res = model.load_state_dict(weights, strict=False)
    except RuntimeError as e:
        raise ConfigError(f"init_from: {p} does not fit this model: {str(e).strip().splitlines()[-1].strip()}") from e
    if res.unexpected_keys:
        raise ConfigError(f"init_from: {p} has weights this model lacks ({res.unexpected_keys[0]}, ...)")


def train(config: TTSTrainConfig | str | os.PathLike | None, data: str | os.PathLike, run_dir: str | os.PathLike,
          overrides: list[str] | None = None, progress: bool = True) -> TrainResult:
    """`t2b train tts`: train (or resume) on a prepared folder in run_dir."""
    cfg = load_train_config(config, overrides)
    return fit_task(lambda: TTSTask(cfg, TTSDataset(data, cfg.data.max_frames, cfg.data.max_tokens)), cfg.train,
                    run_dir, to_dict(cfg), progress)


def export_checkpoint(state: dict, out: str | os.PathLike, voice: str | None = None) -> Path:
    """Training checkpoint state -> release artifact (kind 'tts', weights only)."""
    from text2behaviour.core.artifacts import save_artifact

    if state.get("kind") != "tts":
        raise ArtifactError(f"expected a 'tts' checkpoint, got {state.get('kind')!r}")
    meta = json.loads(state["meta"])
    for k in ("config", "symbols", "melspec"):
        if k not in meta:
            raise ArtifactError(f"checkpoint metadata lacks '{k}'")
    tensors = state["modules"]["tacotron"]
    # BatchNorm's num_batches_tracked is a training counter: not needed for inference but harmless.
    return save_artifact(out, dict(tensors), kind="tts", config=meta["config"], symbols=meta["symbols"],
                         melspec=meta["melspec"], **({"stats": meta["stats"]} if meta.get("stats") else {}),
                         frontend=meta.get("frontend", {}),
                         name=meta.get("name", Path(out).stem), voice=voice or meta.get("voice") or "",
                         train_step=int(state["step"]))
