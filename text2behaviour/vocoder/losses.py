"""Vocoder training losses: least-squares GAN, feature matching, mel L1, multi-resolution STFT.

All take waveforms (B, L) or (B, 1, L) in [-1, 1] or discriminator outputs and return
scalar tensors. Used only by train.py.
"""

from __future__ import annotations

import torch
from torch import nn

from text2behaviour.core.features import MelSpec

__all__ = [
    "discriminator_loss",
    "generator_adversarial_loss",
    "feature_matching_loss",
    "mel_l1_loss",
    "MultiResolutionSTFTLoss",
]


def discriminator_loss(real: list[torch.Tensor], fake: list[torch.Tensor]) -> torch.Tensor:
    """LSGAN: sum over sub-discriminators of mean (1 - D(y))^2 + mean D(G(x))^2."""
    total = real[0].new_zeros(())
    for r, g in zip(real, fake, strict=True):
        total = total + torch.mean((1 - r) ** 2) + torch.mean(g**2)
    return total


def generator_adversarial_loss(fake: list[torch.Tensor]) -> torch.Tensor:
    """LSGAN generator term: sum of mean (1 - D(G(x)))^2."""
    total = fake[0].new_zeros(())
    for g in fake:
        total = total + torch.mean((1 - g) ** 2)
    return total


def feature_matching_loss(real: list[list[torch.Tensor]], fake: list[list[torch.Tensor]]) -> torch.Tensor:
    """Sum of mean |D_l(y) - D_l(G(x))| over every layer of every sub-discriminator."""
    total = None
    for rs, gs in zip(real, fake, strict=True):
        for r, g in zip(rs, gs, strict=True):
            t = torch.mean(torch.abs(r.detach() - g))
            total = t if total is None else total + t
    return total if total is not None else torch.zeros(())


def mel_l1_loss(spec: MelSpec, y_hat: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean |log-mel(y_hat) - log-mel(y)| with the model's own MelSpec; (B, L) waveforms."""
    return torch.mean(torch.abs(spec.mel(y_hat.reshape(y_hat.shape[0], -1)) - spec.mel(y.reshape(y.shape[0], -1))))


class MultiResolutionSTFTLoss(nn.Module):
    """Spectral convergence + log-magnitude L1, averaged over several STFT resolutions.

    resolutions: (n_fft, hop, win) triples. Returns (sc, log_mag), both scalars.
    """

    def __init__(self, resolutions: list[tuple[int, int, int]] | list[list[int]]) -> None:
        super().__init__()
        self.resolutions = [tuple(int(v) for v in r) for r in resolutions]

    def _mag(self, x: torch.Tensor, n_fft: int, hop: int, win: int) -> torch.Tensor:
        window = torch.hann_window(win, device=x.device, dtype=x.dtype)
        z = torch.stft(x, n_fft, hop, win, window=window, center=True, return_complex=True)
        return torch.sqrt(z.real.square() + z.imag.square() + 1e-7)

    def forward(self, y_hat: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y_hat = y_hat.reshape(y_hat.shape[0], -1)
        y = y.reshape(y.shape[0], -1)
        sc = y.new_zeros(())
        mag = y.new_zeros(())
        for n_fft, hop, win in self.resolutions:
            a, b = self._mag(y_hat, n_fft, hop, win), self._mag(y, n_fft, hop, win)
            sc = sc + torch.linalg.vector_norm(b - a) / torch.linalg.vector_norm(b).clamp_min(1e-7)
            mag = mag + torch.mean(torch.abs(torch.log(b) - torch.log(a)))
        n = len(self.resolutions)
        return sc / n, mag / n
