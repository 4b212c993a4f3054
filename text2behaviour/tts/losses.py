"""Tacotron training losses and alignment quality measures (training-side, not in the model)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch.nn import functional as F

from text2behaviour.tts.layers import guided_attention_weights

__all__ = ["LossConfig", "tacotron_loss", "alignment_metrics"]


@dataclass
class LossConfig:
    mel: Literal["l1", "mse"] = "l1"
    gate_pos_weight: float = 5.0
    gate_weight: float = 1.0
    guided_weight: float = 1.0
    guided_sigma: float = 0.2
    guided_halflife: int = 5000  # steps for the guided weight to halve; 0 = constant
    guided_min: float = 0.0  # floor of the annealed weight
    guided_prior: Literal["diagonal", "durations"] = "diagonal"  # durations: TTSDataset.positions

    def __post_init__(self) -> None:
        if self.guided_prior not in ("diagonal", "durations"):
            raise ValueError(f"loss.guided_prior must be 'diagonal' or 'durations', got {self.guided_prior!r}")


def tacotron_loss(out: dict, batch: dict, cfg: LossConfig, r: int, step: int) -> dict[str, torch.Tensor]:
    """Masked mel loss before/after postnet + weighted BCE on the gate + guided attention loss."""
    mels, mel_lens = batch["mels"], batch["mel_lens"]
    b, nm, t = mels.shape
    mask = (torch.arange(t, device=mels.device)[None, :] < mel_lens[:, None]).unsqueeze(1).float()
    dist = F.l1_loss if cfg.mel == "l1" else F.mse_loss
    denom = mask.sum() * nm
    mel_pre = (dist(out["mel"], mels, reduction="none") * mask).sum() / denom
    mel_post = (dist(out["mel_post"], mels, reduction="none") * mask).sum() / denom
    steps = -(-mel_lens // r)
    smask = (torch.arange(t // r, device=mels.device)[None, :] < steps[:, None]).float()
    gate = F.binary_cross_entropy_with_logits(out["gate"], batch["gate"], reduction="none",
                                              pos_weight=torch.tensor(cfg.gate_pos_weight, device=mels.device))
    gate = (gate * smask).sum() / smask.sum()
    a = out["alignment"]
    pos = batch.get("token_pos") if cfg.guided_prior == "durations" else None
    w = guided_attention_weights(batch["token_lens"], steps, a.shape[2], a.shape[1], cfg.guided_sigma, pos)
    guided = (a * w).sum() / (steps.sum().float())
    gw = cfg.guided_weight * (0.5 ** (step / cfg.guided_halflife) if cfg.guided_halflife > 0 else 1.0)
    gw = max(gw, cfg.guided_min)
    loss = mel_pre + mel_post + cfg.gate_weight * gate + gw * guided
    return {"loss": loss, "mel_pre": mel_pre.detach(), "mel_post": mel_post.detach(), "gate": gate.detach(),
            "guided": guided.detach()}


def alignment_metrics(a: np.ndarray, n_tokens: int, n_steps: int | None = None) -> dict[str, float]:
    """Quality of one (S, N) alignment.

    monotonic: fraction of step transitions where the argmax does not move back;
    focus: mean over steps of the largest weight; coverage: fraction of the n_tokens tokens
    that are the argmax of some step; end: argmax at the last step / (n_tokens - 1).
    """
    a = np.asarray(a)[: n_steps or None, :n_tokens]
    am = a.argmax(axis=1)
    mono = float(np.mean(np.diff(am) >= 0)) if len(am) > 1 else 1.0
    return {
        "monotonic": mono,
        "focus": float(a.max(axis=1).mean()),
        "coverage": float(len(np.unique(am)) / n_tokens),
        "end": float(am[-1] / max(n_tokens - 1, 1)),
    }
