"""Fréchet Gesture Distance (GENEA numerical evaluations): a small 1-D convolutional
autoencoder over 30-frame chunks of 3-D joint positions, trained on natural motion with an L1
+ velocity L1 reconstruction loss (`t2b train fgd`); FGD is the Fréchet distance between
Gaussians fitted to the encoder features of two sets of chunks.

Input of the network: positions (frames, J, 3) resampled to `fps`, made root-relative
(the root joint subtracted per frame, so standing place does not matter), flattened to
(frames, 3J) and standardised with the training mean/std (stored in the artifact).
Features: the flattened encoder output, (latent_channels * (chunk // 2 // 2)) values per chunk.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from text2behaviour.core.config import from_dict, load_config, to_dict
from text2behaviour.core.errors import ArtifactError, IncompatibleError, InputError, T2BError
from text2behaviour.core.train import TrainConfig, TrainResult, TrainTask, fit_task

__all__ = ["FGDConfig", "GestureAutoencoder", "FGDTrainConfig", "FGDTask", "FGDModel", "load_train_config", "train",
           "export_checkpoint", "frechet_distance", "chunk_frames", "flatten_positions"]


@dataclass
class FGDConfig:
    input_dim: int = 0  # 3 * joints; set from the data
    chunk: int = 30  # frames per chunk
    fps: float = 20.0
    hidden: int = 64
    latent_channels: int = 8
    stride: int = 15  # hop between chunks when extracting features


class GestureAutoencoder(nn.Module):
    """(B, chunk, input_dim) standardised positions -> latent (B, latent_channels, chunk // 2 // 2)
    -> reconstruction (B, chunk, input_dim)."""

    def __init__(self, cfg: FGDConfig) -> None:
        super().__init__()
        if cfg.input_dim < 1 or cfg.chunk < 4:
            raise InputError(f"FGD model needs input_dim >= 1 and chunk >= 4, got {cfg.input_dim}, {cfg.chunk}")
        self.cfg = cfg
        h, d, z = cfg.hidden, cfg.input_dim, cfg.latent_channels
        act = nn.LeakyReLU(0.2)
        self.encoder = nn.Sequential(
            nn.Conv1d(d, h, 3, padding=1), act,
            nn.Conv1d(h, h, 4, stride=2, padding=1), act,  # T -> T/2
            nn.Conv1d(h, h, 3, padding=1), act,
            nn.Conv1d(h, z, 4, stride=2, padding=1),  # -> T/4
        )
        self.decoder = nn.Sequential(
            nn.ConvTranspose1d(z, h, 4, stride=2, padding=1), act,
            nn.ConvTranspose1d(h, h, 4, stride=2, padding=1), act,
        )
        self.out = nn.Conv1d(h, d, 3, padding=1)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.encoder(x.transpose(1, 2))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.encode(x)
        y = F.interpolate(self.decoder(z), size=x.shape[1], mode="linear", align_corners=False)
        return self.out(y).transpose(1, 2), z


def flatten_positions(pos: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> (T, 3J) root-relative positions, float32."""
    pos = np.asarray(pos, dtype=np.float64)
    return (pos - pos[:, :1]).reshape(len(pos), -1).astype(np.float32)


def chunk_frames(x: np.ndarray, chunk: int, stride: int) -> np.ndarray:
    """(T, D) -> (N, chunk, D) windows starting every `stride` frames (N = 0 when T < chunk)."""
    if len(x) < chunk:
        return np.zeros((0, chunk, x.shape[1]), x.dtype)
    starts = np.arange(0, len(x) - chunk + 1, stride)
    return np.stack([x[s : s + chunk] for s in starts])


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to feature rows a (N, F) and b (M, F):
    |mu_a - mu_b|^2 + tr(C_a + C_b - 2 (C_a C_b)^(1/2))."""
    from scipy import linalg

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or len(a) < 2 or len(b) < 2:
        raise InputError(f"Fréchet distance needs two (N>=2, F) feature sets, got {a.shape} and {b.shape}")
    mu1, mu2 = a.mean(0), b.mean(0)
    c1, c2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    c1, c2 = np.atleast_2d(c1), np.atleast_2d(c2)
    covmean = linalg.sqrtm(c1 @ c2)
    if not np.isfinite(covmean).all():  # singular product: regularise as the FID reference code does
        off = np.eye(len(c1)) * 1e-6
        covmean = linalg.sqrtm((c1 + off) @ (c2 + off))
    covmean = np.real(covmean)
    d = float(((mu1 - mu2) ** 2).sum() + np.trace(c1) + np.trace(c2) - 2 * np.trace(covmean))
    return max(d, 0.0)


# ---------------------------------------------------------------------------- training


def _default_train() -> TrainConfig:
    return TrainConfig(max_steps=3000, batch_size=32, lr=1e-3, schedule="cosine", grad_clip_norm=1.0,
                       ckpt_every=500, eval_every=500, log_every=50, num_threads=1)


@dataclass
class FGDTrainConfig:
    name: str = "fgd"
    model: FGDConfig = field(default_factory=FGDConfig)
    velocity_weight: float = 1.0
    train: TrainConfig = field(default_factory=_default_train)


class _Objective(nn.Module):
    def __init__(self, net: GestureAutoencoder, vw: float) -> None:
        super().__init__()
        self.net, self.vw = net, vw

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        y, _ = self.net(x)
        rec = F.l1_loss(y, x)
        vel = F.l1_loss(y[:, 1:] - y[:, :-1], x[:, 1:] - x[:, :-1])
        return {"loss": rec + self.vw * vel, "l1": rec.detach(), "velocity": vel.detach()}


class FGDTask(TrainTask):
    """Autoencoder training on random chunks of the BVH files under data_dir (positions held in
    memory at cfg.model.fps: 3J float32 values per frame)."""

    kind = "fgd"

    def __init__(self, data_dir: str | os.PathLike, cfg: FGDTrainConfig | None = None) -> None:
        from text2behaviour.evaluation.gesture_metrics import load_clips

        super().__init__()
        self.cfg = cfg or FGDTrainConfig()
        m = self.cfg.model
        clips = load_clips(data_dir, fps=m.fps)
        self.joints = clips[0].joints
        arrays = [flatten_positions(c.positions) for c in clips]
        self.arrays = [a for a in arrays if len(a) >= m.chunk]
        if not self.arrays:
            raise InputError(f"{data_dir}: no BVH file has {m.chunk} frames at {m.fps:g} fps")
        allx = np.concatenate(self.arrays).astype(np.float64)
        self.mean = allx.mean(0).astype(np.float32)
        self.std = np.where(allx.std(0) > 1e-3, allx.std(0), 1.0).astype(np.float32)
        self.arrays = [(a - self.mean) / self.std for a in self.arrays]
        self.model_cfg = dataclasses.replace(m, input_dim=int(allx.shape[1]))
        self.weights = torch.tensor([len(a) - m.chunk + 1 for a in self.arrays], dtype=torch.float64)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.cfg.train.seed)
            self.net = GestureAutoencoder(self.model_cfg)
        self.modules["model"] = _Objective(self.net, self.cfg.velocity_weight)

    def batch(self, step: int, generator) -> torch.Tensor:
        L = self.model_cfg.chunk
        B = self.trainer.cfg.batch_size if self.trainer else 8
        picks = torch.multinomial(self.weights, B, replacement=True, generator=generator).tolist()
        draws = [(i, int(torch.randint(0, len(self.arrays[i]) - L + 1, (1,), generator=generator))) for i in picks]
        if self.trainer:  # the global batch; under torchrun each rank keeps its share
            draws = self.trainer.shard(draws)
        return torch.from_numpy(np.stack([self.arrays[i][s : s + L] for i, s in draws]))

    def training_step(self, batch: torch.Tensor, step: int) -> dict[str, Any]:
        dev = next(self.net.parameters()).device
        return self.modules["model"](batch.to(dev))

    def evaluate(self, step: int, out_dir: Path) -> dict[str, float]:
        if not hasattr(self, "_eval"):
            self._eval = self.batch(0, torch.Generator().manual_seed(0))
        with torch.no_grad():
            r = self.modules["model"](self._eval.to(next(self.net.parameters()).device))
        return {"eval_l1": float(r["l1"]), "eval_velocity": float(r["velocity"])}

    def checkpoint_meta(self) -> dict[str, Any]:
        return {"config": to_dict(self.model_cfg), "name": self.cfg.name, "joints": self.joints,
                "mean": self.mean.tolist(), "std": self.std.tolist(), "clips": len(self.arrays)}


def load_train_config(config: FGDTrainConfig | str | os.PathLike | None = None,
                      overrides: list[str] | None = None) -> FGDTrainConfig:
    """Defaults < TOML/JSON file (or an FGDTrainConfig as it is) < `--set` overrides."""
    return load_config(FGDTrainConfig, config, overrides)


def train(config: FGDTrainConfig | str | os.PathLike | None, data: str | os.PathLike, run_dir: str | os.PathLike,
          overrides: list[str] | None = None, progress: bool = True) -> TrainResult:
    """`t2b train fgd`: train (or resume) the FGD autoencoder on the BVH files under data in
    run_dir."""
    cfg = load_train_config(config, overrides)
    return fit_task(lambda: FGDTask(data, cfg), cfg.train, run_dir, to_dict(cfg), progress)


def export_checkpoint(state: dict[str, Any], out: str | os.PathLike) -> Path:
    """Training checkpoint dict (kind "fgd") -> release artifact (kind "fgd")."""
    from text2behaviour.core.artifacts import export_weights

    return export_weights(state, out, "fgd", lambda c: GestureAutoencoder(from_dict(FGDConfig, c, "config")),
                          prefix="net.")


class FGDModel:
    """A loaded FGD autoencoder: features of position sequences and the FGD between two sets."""

    def __init__(self, net: GestureAutoencoder, joints: list[str], mean: np.ndarray, std: np.ndarray) -> None:
        self.net = net.eval()
        self.cfg = net.cfg
        self.joints = list(joints)
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)

    @classmethod
    def from_artifact(cls, path: str | os.PathLike) -> FGDModel:
        from text2behaviour.core.artifacts import build_model, load_artifact

        if not Path(path).is_file():
            raise InputError(f"{path}: FGD model file not found")
        art = load_artifact(path, kind="fgd")
        art.require("joints", "mean", "std", types={"joints": list, "mean": list, "std": list})
        try:
            cfg = from_dict(FGDConfig, art.config)
        except T2BError as e:
            raise ArtifactError(f"{path}: cannot build the FGD model ({e})") from e
        net = build_model(art, lambda: GestureAutoencoder(cfg), "FGD model")
        return cls(net, art.meta["joints"], np.asarray(art.meta["mean"]), np.asarray(art.meta["std"]))

    def features(self, positions: list[np.ndarray], fps: float, joints: list[str] | None = None) -> np.ndarray:
        """Sequences (T, J, 3) at fps -> (N_chunks, F) encoder features."""
        from text2behaviour.evaluation.gesture_metrics import resample_positions

        if joints is not None and list(joints) != self.joints:
            raise IncompatibleError(f"FGD model was trained on {len(self.joints)} joints ({self.joints[0]}...), "
                                    f"this motion has {len(joints)} ({joints[0]}...) with other names")
        ch = []
        for p in positions:
            x = (flatten_positions(resample_positions(p, fps, self.cfg.fps)) - self.mean) / self.std
            if x.shape[1] != self.cfg.input_dim:
                raise IncompatibleError(f"FGD model expects {self.cfg.input_dim // 3} joints, got {x.shape[1] // 3}")
            ch.append(chunk_frames(x, self.cfg.chunk, self.cfg.stride))
        chunks = np.concatenate(ch) if ch else np.zeros((0, self.cfg.chunk, self.cfg.input_dim), np.float32)
        if len(chunks) < 2:
            raise InputError(f"FGD needs at least 2 chunks of {self.cfg.chunk} frames at {self.cfg.fps:g} fps, "
                             f"got {len(chunks)}")
        with torch.no_grad():
            feats = [self.net.encode(torch.from_numpy(chunks[i : i + 256])).flatten(1)
                     for i in range(0, len(chunks), 256)]
        return torch.cat(feats).numpy().astype(np.float64)

    def distance(self, ref: list[np.ndarray], sys: list[np.ndarray], fps: float,
                 joints: list[str] | None = None) -> float:
        """FGD between two sets of (T, J, 3) sequences at fps."""
        return frechet_distance(self.features(ref, fps, joints), self.features(sys, fps, joints))
