"""An adversarial term on mel-spectrogram patches (training-side, not in the models).

A regression loss (L1 on the log-mel) gives the mean of what the data allows, which blurs the
fine structure (harmonics, onsets) that Griffin-Lim needs to sound natural: the teacher's
256-band mel smoothed by one band or one frame loses 0.5-1 Distill-MOS (docs/DECISIONS.md). A
small least-squares patch discriminator over windows of the log-mel, treated as a one-channel
image, pushes the TTS's output towards the teacher's texture. It is cheap on a CPU (a few 2-D
convolutions at stride 2 over 128-frame windows), unlike a waveform GAN, and only the TTS's
weights are exported.

    [loss]
    adv_weight = 0.1      # 0: no discriminator (the default)
    adv_start = 1000      # steps of the regression loss alone first (the aligner settles)
    adv_fm_weight = 1.0   # feature matching (L1 between the discriminator's feature maps)
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["MelPatchDiscriminator", "mel_windows", "discriminator_loss", "generator_loss"]


class MelPatchDiscriminator(nn.Module):
    """(B, n_mels, T) normalised log-mels -> a list of feature maps, the last (B, 1, F', T')
    the patch scores (real: 1, generated: 0, least squares)."""

    def __init__(self, channels: tuple[int, ...] = (16, 32, 64, 64), slope: float = 0.2) -> None:
        super().__init__()
        layers, c_in = [], 1
        for c in channels:
            layers.append(nn.Sequential(nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.LeakyReLU(slope)))
            c_in = c
        self.layers = nn.ModuleList(layers)
        self.out = nn.Conv2d(c_in, 1, 3, padding=1)

    def forward(self, mel: torch.Tensor) -> list[torch.Tensor]:
        x = mel.unsqueeze(1)
        feats = []
        for layer in self.layers:
            x = layer(x)
            feats.append(x)
        feats.append(self.out(x))
        return feats


def mel_windows(real: torch.Tensor, fake: torch.Tensor, lens: torch.Tensor, frames: int) -> tuple[torch.Tensor,
                                                                                                   torch.Tensor]:
    """The same random `frames`-frame window of each item of real and generated (B, n_mels, T)
    mels, within the item's length `lens` (B,); frames past an item's end are zero in both
    (torch's global generator: the trainer seeds it per step)."""
    b, _, t = real.shape
    w = min(frames, t)
    starts = (torch.rand(b) * (lens.cpu().clamp(min=w) - w + 1).float()).long().clamp(max=t - w)
    idx = (starts.view(-1, 1) + torch.arange(w).view(1, -1)).to(real.device)  # (B, w)
    valid = (idx < lens.view(-1, 1)).unsqueeze(1).to(real.dtype)
    pick = idx.unsqueeze(1).expand(-1, real.shape[1], -1)
    return real.gather(2, pick) * valid, fake.gather(2, pick) * valid


def discriminator_loss(disc: MelPatchDiscriminator, real: torch.Tensor, fake: torch.Tensor) -> torch.Tensor:
    """Least squares: real patches towards 1, generated (detached) towards 0."""
    r, f = disc(real)[-1], disc(fake.detach())[-1]
    return ((r - 1) ** 2).mean() + (f**2).mean()


def generator_loss(disc: MelPatchDiscriminator, real: torch.Tensor, fake: torch.Tensor) -> tuple[torch.Tensor,
                                                                                                 torch.Tensor]:
    """(adversarial, feature matching): generated patches towards 1; L1 between the
    discriminator's feature maps of generated and real windows (the real ones without gradient)."""
    with torch.no_grad():
        rf = disc(real)
    ff = disc(fake)
    adv = ((ff[-1] - 1) ** 2).mean()
    fm = sum((a - b).abs().mean() for a, b in zip(ff[:-1], rf[:-1], strict=True)) / (len(ff) - 1)
    return adv, fm
