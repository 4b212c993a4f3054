"""Training losses of the acoustic models and alignment quality measures (training-side, not in
the models)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch.nn import functional as F

from text2behaviour.tts.layers import guided_attention_weights, sequence_mask

__all__ = ["LossConfig", "tacotron_loss", "duration_model_loss", "alignment_log_prior", "alignment_metrics"]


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
    # durations model (arch = "durations")
    duration_weight: float = 1.0  # MSE of log(1 + frames) per token
    pitch_weight: float = 0.1  # MSE of each token's normalised log F0 (model.pitch; FastPitch's weight)
    align_weight: float = 1.0  # forward-sum (CTC) loss of the alignment learner
    align_bin_weight: float = 1.0  # hard-vs-soft alignment agreement, from align_bin_start
    align_bin_start: int = 1000
    align_prior_sigma: float = 0.1  # Gaussian prior around the expected token positions; 0 = none
    # hold breath, filler and pause tokens to their annotated frames (prepare tts reads the corpus's
    # annotations.jsonl into the manifest's "anchors"): the prior's penalty in log units; 0 = off
    align_anchor: float = 0.0
    align_lr_scale: float = 3.0  # aligner lr / train.lr (demo corpus: forward-sum 2.2 at step 600, vs 4.8 at 1x)
    # mel patch discriminator (tts/adversarial.py), arch "durations": 0 = none
    adv_weight: float = 0.0
    adv_start: int = 1000  # steps of the regression losses alone before it joins
    adv_fm_weight: float = 1.0  # feature matching, relative to the regression losses
    adv_frames: int = 128  # the window of each utterance it judges

    def __post_init__(self) -> None:
        if self.guided_prior not in ("diagonal", "durations"):
            raise ValueError(f"loss.guided_prior must be 'diagonal' or 'durations', got {self.guided_prior!r}")
        if self.adv_weight < 0 or self.adv_fm_weight < 0 or self.adv_start < 0 or self.adv_frames < 8:
            raise ValueError("loss.adv_weight, adv_fm_weight and adv_start must be >= 0, adv_frames >= 8")


def tacotron_loss(out: dict, batch: dict, cfg: LossConfig, r: int, step: int) -> dict[str, torch.Tensor]:
    """Masked mel loss before/after postnet + weighted BCE on the gate + guided attention loss."""
    mels, mel_lens = batch["mels"], batch["mel_lens"]
    t = mels.shape[2]
    mel_pre, mel_post = _masked_mel_losses(out, batch, cfg)
    steps = -(-mel_lens // r)
    smask = sequence_mask(steps, t // r).float()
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


def _masked_mel_losses(out: dict, batch: dict, cfg: LossConfig) -> tuple[torch.Tensor, torch.Tensor]:
    mels, mel_lens = batch["mels"], batch["mel_lens"]
    _, nm, t = mels.shape
    mask = sequence_mask(mel_lens, t).unsqueeze(1).float()
    dist = F.l1_loss if cfg.mel == "l1" else F.mse_loss
    denom = mask.sum() * nm
    return ((dist(out["mel"], mels, reduction="none") * mask).sum() / denom,
            (dist(out["mel_post"], mels, reduction="none") * mask).sum() / denom)


def alignment_log_prior(token_pos: torch.Tensor, mel_lens: torch.Tensor, t_max: int, sigma: float) -> torch.Tensor:
    """(B, T, N) log prior of the aligner (up to a constant): a Gaussian in relative time,
    standard deviation `sigma`, around each token's expected centre (token_pos (B, N),
    fractions of the utterance, from TTSDataset.positions)."""
    t = (torch.arange(t_max, device=token_pos.device).view(1, -1, 1).float() + 0.5) / mel_lens.view(-1, 1, 1).float()
    return -((token_pos.unsqueeze(1) - t) ** 2) / (2 * sigma**2)


def anchor_log_prior(anchors: list[list[tuple[int, int, int]]], t_max: int, n_max: int, penalty: float,
                     device=None) -> torch.Tensor:
    """(B, T, N) log prior holding annotated tokens to their frames: for each (token n, first
    frame a, end frame b) of an item, -penalty on token n outside frames [a, b) and on every
    other token inside them (soft, so an annotation a frame off never makes the alignment
    impossible; an anchored first token also owns the frames before its span, which no other
    token can take). anchors: per item, from TTSDataset.collate's "anchors"."""
    out = torch.zeros(len(anchors), t_max, n_max, device=device)
    for k, item in enumerate(anchors):
        for n, a, b in item:
            a, b = (0 if n == 0 else max(0, min(a, t_max))), max(0, min(b, t_max))  # token 0 takes the lead-in
            if b <= a or n >= n_max:
                continue
            out[k, :, n] -= penalty
            out[k, a:b, :] -= penalty
            out[k, a:b, n] += 2 * penalty
    return out


def duration_model_loss(out: dict, batch: dict, cfg: LossConfig, step: int) -> dict[str, torch.Tensor]:
    """DurationTacotron: masked mel loss before/after the postnet, log-duration MSE (and, with
    the pitch path, per-token pitch MSE, and per-frame with model.pitch_frames), the
    aligner's forward-sum loss (CTC over the soft alignment with a blank) and, from
    `align_bin_start`, the binarisation loss pulling the soft alignment onto the hard one."""
    mel_pre, mel_post = _masked_mel_losses(out, batch, cfg)
    lens, mel_lens = batch["token_lens"], batch["mel_lens"]
    n = out["log_dur"].shape[1]
    tmask = sequence_mask(lens, n).float()
    target = torch.log1p(out["durations"])
    dur = (((out["log_dur"] - target) ** 2) * tmask).sum() / tmask.sum()
    logp = out["align_logp"]  # (B, T, N)
    blank = torch.full_like(logp[:, :, :1], -1.0)  # RAD-TTS's blank log-probability
    lp = torch.log_softmax(torch.cat([blank, logp], -1), -1).transpose(0, 1)  # (T, B, N + 1)
    targets = torch.arange(1, n + 1, device=lens.device).expand(len(lens), -1)
    ctc = F.ctc_loss(lp, targets, mel_lens, lens, blank=0, reduction="none", zero_infinity=True)
    ctc = (ctc / lens.float()).mean()
    hard = out["alignment"]
    binl = -(hard * logp.clamp_min(-1e3)).sum() / hard.sum()
    bw = cfg.align_bin_weight if step >= cfg.align_bin_start else 0.0
    loss = mel_pre + mel_post + cfg.duration_weight * dur + cfg.align_weight * ctc + bw * binl
    extra = {}
    if "pitch_pred" in out:  # the explicit F0 path: MSE of each token's normalised log F0
        pitch = (((out["pitch_pred"] - out["pitch_target"]) ** 2) * tmask).sum() / tmask.sum()
        loss = loss + cfg.pitch_weight * pitch
        extra["pitch"] = pitch.detach()
    if "frame_pitch_pred" in out:  # the contour within tokens (model.pitch_frames): MSE over the frames
        fmask = sequence_mask(mel_lens, out["frame_pitch_pred"].shape[1]).float()
        err = (out["frame_pitch_pred"] - out["frame_pitch_target"][:, : fmask.shape[1]]) ** 2
        contour = (err * fmask).sum() / fmask.sum()
        loss = loss + cfg.pitch_weight * contour
        extra["pitch_frames"] = contour.detach()
    return {"loss": loss, "mel_pre": mel_pre.detach(), "mel_post": mel_post.detach(), "duration": dur.detach(),
            "align": ctc.detach(), "align_bin": binl.detach(), **extra}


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
