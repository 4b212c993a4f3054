"""Griffin-Lim vocoder in torch: mel -> linear magnitude -> fast Griffin-Lim phase retrieval.

It inverts core.features.MelSpec exactly: the STFT here uses the same convention as
MelSpec.magnitude (reflect pad (n_fft - hop) / 2 on both sides, frames without centring), so
T mel frames give T * hop samples and re-analysing the output gives T frames aligned with
the input.

Steps
1. mel -> linear magnitude. The mel filter bank M (n_mels, F) is wide and short, so the
   inverse is under-determined; we take the non-negative least-squares solution of
   M S = exp(mel), S >= 0, with Lee-Seung multiplicative updates started from the
   normalised transpose (method "nnls"), or the clamped pseudo-inverse (method "pinv").
   Bins above fmax get zero energy (no mel band constrains them).
2. Fast Griffin-Lim (Perraudin, Balazs & Sondergaard 2013): alternate projections onto
   consistent spectrograms and onto the target magnitude, with momentum alpha ~ 0.99 on
   the consistent estimate. It reaches in ~30 iterations what plain Griffin-Lim needs 100+ for.
   Default iterations were chosen by measuring quality against time (docs/vocoder.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch

from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.vocoder.base import Vocoder

__all__ = [
    "GriffinLimConfig",
    "GriffinLimVocoder",
    "stft",
    "istft",
    "mel_to_linear",
    "griffin_lim",
    "spectral_convergence",
]


MAX_ITERS = 1000  # the quality sweep (docs/vocoder.md) flattens long before this


@dataclass(frozen=True)
class GriffinLimConfig:
    n_iter: int = 32  # chosen from the quality/time sweep in docs/vocoder.md
    momentum: float = 0.99  # 0 = plain Griffin-Lim
    inversion: Literal["nnls", "pinv"] = "nnls"
    nnls_iters: int = 8
    init: Literal["random", "zeros"] = "random"
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.n_iter, bool) or not isinstance(self.n_iter, int) or not 0 <= self.n_iter <= MAX_ITERS:
            raise InputError(f"griffinlim: iterations (--iters) must be a whole number in 0..{MAX_ITERS}, "
                             f"got {self.n_iter!r}")
        if not 0.0 <= self.momentum < 1.0:
            raise InputError(f"griffinlim: momentum must be in [0, 1), got {self.momentum}")
        if self.inversion not in ("nnls", "pinv"):
            raise InputError(f"griffinlim: inversion must be 'nnls' or 'pinv', got {self.inversion!r}")
        if self.init not in ("random", "zeros"):
            raise InputError(f"griffinlim: init must be 'random' or 'zeros', got {self.init!r}")
        if self.nnls_iters < 0:
            raise InputError(f"griffinlim: nnls_iters must be >= 0, got {self.nnls_iters}")


# ---------------------------------------------------------------------------- STFT pair


def _full_window(spec: MelSpec, device, dtype) -> torch.Tensor:
    """(n_fft,) Hann(win_length) zero-padded to n_fft, centred (as torch.stft pads it)."""
    w = torch.hann_window(spec.win_length, device=device, dtype=dtype)
    left = (spec.n_fft - spec.win_length) // 2
    return torch.nn.functional.pad(w, (left, spec.n_fft - spec.win_length - left))


def stft(x: torch.Tensor, spec: MelSpec) -> torch.Tensor:
    """(B, samples) waveform -> (B, n_fft//2+1, T) complex STFT, MelSpec.magnitude's framing."""
    pad = spec.pad
    mode = "reflect" if x.shape[-1] > pad else "constant"
    xp = torch.nn.functional.pad(x.unsqueeze(1), (pad, pad), mode=mode).squeeze(1)
    return torch.stft(
        xp,
        n_fft=spec.n_fft,
        hop_length=spec.hop_length,
        win_length=spec.win_length,
        window=torch.hann_window(spec.win_length, device=x.device, dtype=x.dtype),
        center=False,
        return_complex=True,
    )


def istft(z: torch.Tensor, spec: MelSpec) -> torch.Tensor:
    """(B, n_fft//2+1, T) complex STFT -> (B, T * hop) waveform (least-squares overlap-add).

    Inverse of `stft` for consistent spectrograms: frames are windowed, overlap-added and
    divided by the summed squared window, then the (n_fft - hop) / 2 padding is cut off.
    torch.istft refuses center=False with a Hann window (zero envelope at the edges), hence ours.
    """
    b, _, t = z.shape
    n_fft, hop = spec.n_fft, spec.hop_length
    rdtype = z.real.dtype
    win = _full_window(spec, z.device, rdtype)
    frames = torch.fft.irfft(z, n=n_fft, dim=1) * win[None, :, None]  # (B, n_fft, T)
    length = n_fft + hop * (t - 1)
    y = torch.nn.functional.fold(frames, (1, length), (1, n_fft), stride=(1, hop)).reshape(b, length)
    env = torch.nn.functional.fold(
        (win * win)[None, :, None].expand(1, n_fft, t), (1, length), (1, n_fft), stride=(1, hop)
    ).reshape(length)
    start = spec.pad
    y = y[:, start : start + t * hop]
    env = env[start : start + t * hop]
    return y / env.clamp_min(1e-8)


# ---------------------------------------------------------------------------- mel inversion


def mel_to_linear(
    mel: torch.Tensor,
    spec: MelSpec,
    inversion: str = "nnls",
    nnls_iters: int = 8,
) -> torch.Tensor:
    """(B, n_mels, T) natural-log mel -> (B, n_fft//2+1, T) non-negative STFT magnitude."""
    basis = spec._basis_tensor(mel.device, mel.dtype)  # (n_mels, F)
    target = torch.exp(mel)  # mel magnitude (or power when spec.power == 2)
    if inversion == "pinv":
        s = torch.linalg.pinv(basis) @ target
        s = s.clamp_min(0.0)
    elif inversion == "nnls":
        # Start from S = 1: the first update gives the normalised transpose M^T Y / (M^T M 1),
        # a smooth, positive estimate; later updates refine it towards the NNLS solution.
        cover = basis.sum(0)  # (F,)
        num = basis.t() @ target  # (B, F, T)
        s = torch.ones_like(num)
        for _ in range(nnls_iters + 1):
            # Lee-Seung update for min ||M S - Y||^2, S >= 0: stays non-negative by construction.
            s = s * num / (basis.t() @ (basis @ s)).clamp_min(1e-12)
        s = torch.where(cover[None, :, None] > 0, s, torch.zeros_like(s))
    else:
        raise InputError(f"griffinlim: inversion must be 'nnls' or 'pinv', got {inversion!r}")
    if spec.power != 1.0:
        s = s.clamp_min(0.0).pow(1.0 / spec.power)
    return s


# ---------------------------------------------------------------------------- phase retrieval


def griffin_lim(
    mag: torch.Tensor,
    spec: MelSpec,
    n_iter: int = 32,
    momentum: float = 0.99,
    init: str = "random",
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """(B, F, T) target STFT magnitude -> (B, T * hop) waveform whose STFT magnitude approaches it."""
    if init == "random":
        ph = torch.rand(mag.shape, generator=generator, dtype=mag.dtype).to(mag.device) * (2 * math.pi)
        c = torch.polar(torch.ones_like(mag), ph)
    else:
        c = torch.ones_like(mag, dtype=torch.complex64 if mag.dtype == torch.float32 else torch.complex128)
    t_prev = None
    for _ in range(n_iter):
        # Project onto the target magnitude, then onto consistent spectrograms.
        t = stft(istft(mag * _unit(c), spec), spec)
        c = t if t_prev is None or momentum == 0 else t + momentum * (t - t_prev)
        t_prev = t
    return istft(mag * _unit(c), spec)


def _unit(z: torch.Tensor) -> torch.Tensor:
    return z / z.abs().clamp_min(1e-12)


def spectral_convergence(target: torch.Tensor, estimate: torch.Tensor) -> torch.Tensor:
    """||S - S_hat||_F / ||S||_F per batch item, for (B, F, T) magnitudes -> (B,)."""
    dims = tuple(range(1, target.dim()))
    return torch.linalg.vector_norm(target - estimate, dim=dims) / torch.linalg.vector_norm(
        target, dim=dims
    ).clamp_min(1e-12)


# ---------------------------------------------------------------------------- vocoder


class GriffinLimVocoder(Vocoder):
    """Weight-free vocoder for any MelSpec; deterministic (seeded random initial phase)."""

    def __init__(
        self,
        melspec: MelSpec | None = None,
        config: GriffinLimConfig | None = None,
        device: str = "cpu",
        name: str = "griffinlim",
    ) -> None:
        super().__init__(melspec or MelSpec(), name, device)
        self.config = config or GriffinLimConfig()

    def describe(self) -> dict:
        d = super().describe()
        d.update(
            n_iter=self.config.n_iter,
            momentum=self.config.momentum,
            inversion=self.config.inversion,
        )
        return d

    def magnitude(self, mel: torch.Tensor) -> torch.Tensor:
        """(B, n_mels, T) log-mel -> (B, F, T) estimated linear magnitude."""
        return mel_to_linear(mel, self.melspec, self.config.inversion, self.config.nnls_iters)

    def _generate(self, mel: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        gen = torch.Generator().manual_seed(cfg.seed)
        mag = self.magnitude(mel)
        return griffin_lim(mag, self.melspec, cfg.n_iter, cfg.momentum, cfg.init, gen)
