"""Vocos-style generator (Siuzdak 2023): a ConvNeXt backbone at the mel frame rate and an
inverse-STFT head. Inference module (torch + core.spectral's ISTFT).

Log-mel (B, n_mels, T) -> waveform (B, 1, T * hop). All layers run at the frame rate (86 fps
at 22050 Hz / hop 256), not the sample rate as in HiFi-GAN, so it is cheap on a CPU; the
head predicts, per frame, log-magnitude and phase of an n_fft STFT frame, and the waveform is
their inverse STFT with the MelSpec framing (core.spectral.istft: reflect pad
(n_fft - hop) / 2, no centring), so T frames give exactly T * hop samples.

Backbone: Conv1d(n_mels -> dim, 7) + LayerNorm, then `layers` ConvNeXt blocks (depthwise
Conv1d k=7, LayerNorm, Linear dim -> intermediate, GELU, Linear back, layer scale, residual),
LayerNorm. Head: Linear(dim -> n_fft + 2) = log|S| (clamped so |S| <= 100) and phase angle.
The published 22/24 kHz model is dim 512, intermediate 1536, 8 layers (13.5 M parameters);
the default here is narrower for CPU speed. It is trained as a GAN with the HiFi-GAN
discriminators and losses (vocoder/train.py, `architecture = "vocos"`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from text2behaviour.core.config import DictMixin
from text2behaviour.core.features import MelSpec
from text2behaviour.core.spectral import istft

__all__ = ["VocosConfig", "VocosGenerator"]

MAX_LOG_MAG = math.log(100.0)


@dataclass
class VocosConfig(DictMixin):
    dict_name = "generator"

    n_mels: int = 80
    n_fft: int = 1024
    hop: int = 256
    win_length: int = 1024
    dim: int = 384
    intermediate: int = 1152
    layers: int = 8
    kernel: int = 7
    layer_scale: float = 0.125  # 1 / layers, as published

    def __post_init__(self) -> None:
        if self.n_fft < self.win_length or self.win_length < self.hop or self.hop < 1:
            raise ValueError(f"need n_fft >= win_length >= hop >= 1, got {self.n_fft}, {self.win_length}, {self.hop}")
        if (self.n_fft - self.hop) % 2:
            raise ValueError(f"n_fft - hop must be even (symmetric framing), got {self.n_fft} - {self.hop}")
        if self.kernel % 2 == 0 or self.layers < 0 or self.dim < 1 or self.intermediate < 1:
            raise ValueError("kernel must be odd; layers >= 0; dim, intermediate >= 1")

    @property
    def hop_length(self) -> int:  # the name the vocoder wrapper checks against the MelSpec
        return self.hop


class ConvNeXtBlock(nn.Module):
    def __init__(self, dim: int, intermediate: int, kernel: int, layer_scale: float) -> None:
        super().__init__()
        self.dwconv = nn.Conv1d(dim, dim, kernel, padding=kernel // 2, groups=dim)
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.pw1 = nn.Linear(dim, intermediate)
        self.pw2 = nn.Linear(intermediate, dim)
        self.gamma = nn.Parameter(torch.full((dim,), float(layer_scale)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, dim, T)
        y = self.dwconv(x).transpose(1, 2)  # (B, T, dim)
        y = self.pw2(nn.functional.gelu(self.pw1(self.norm(y))))
        return x + (self.gamma * y).transpose(1, 2)


class VocosGenerator(nn.Module):
    """(B, n_mels, T) natural-log mel -> (B, 1, T * hop) waveform."""

    def __init__(self, config: VocosConfig) -> None:
        super().__init__()
        c = self.config = config
        self.embed = nn.Conv1d(c.n_mels, c.dim, c.kernel, padding=c.kernel // 2)
        self.norm_in = nn.LayerNorm(c.dim, eps=1e-6)
        self.blocks = nn.ModuleList(ConvNeXtBlock(c.dim, c.intermediate, c.kernel, c.layer_scale)
                                    for _ in range(c.layers))
        self.norm_out = nn.LayerNorm(c.dim, eps=1e-6)
        self.head = nn.Linear(c.dim, c.n_fft + 2)
        # the STFT frame of the head (istft reads only its framing fields)
        self.frame = MelSpec(n_fft=c.n_fft, hop_length=c.hop, win_length=c.win_length, n_mels=c.n_mels)
        for m in self.modules():
            if isinstance(m, (nn.Conv1d, nn.Linear)):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)

    def spectrum(self, mel: torch.Tensor) -> torch.Tensor:
        """(B, n_mels, T) -> (B, n_fft // 2 + 1, T) complex STFT of the output."""
        x = self.norm_in(self.embed(mel).transpose(1, 2)).transpose(1, 2)
        for b in self.blocks:
            x = b(x)
        h = self.head(self.norm_out(x.transpose(1, 2))).transpose(1, 2)  # (B, n_fft + 2, T)
        log_mag, phase = h.chunk(2, dim=1)
        mag = torch.exp(log_mag.clamp(max=MAX_LOG_MAG))
        return torch.complex(mag * torch.cos(phase), mag * torch.sin(phase))

    def forward(self, mel: torch.Tensor) -> torch.Tensor:
        return istft(self.spectrum(mel), self.frame).unsqueeze(1)

    # weight norm is not used: the no-ops keep the HiFi-GAN training/export code paths uniform
    def apply_weight_norm(self) -> None:
        return None

    def remove_weight_norm(self) -> None:
        return None
