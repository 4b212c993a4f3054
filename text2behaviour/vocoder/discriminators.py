"""HiFi-GAN discriminators (training only; never exported).

Multi-period discriminator (MPD): for each period p the waveform is folded into a
(L / p, p) image and judged by 2-D convolutions with (k, 1) kernels, so each sub-discriminator
sees samples p apart (periodic structure, e.g. pitch). Multi-scale discriminator (MSD): 1-D
convolutional stacks on the raw waveform and on 2x and 4x average-pooled copies; the first
uses spectral norm, the others weight norm.

Every sub-discriminator returns (logits (B, N), feature maps [list of tensors]) for the
least-squares adversarial loss and the feature-matching loss.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.parametrizations import spectral_norm, weight_norm

__all__ = ["PeriodDiscriminator", "MultiPeriodDiscriminator", "ScaleDiscriminator", "MultiScaleDiscriminator"]

LRELU_SLOPE = 0.1


def _conv_stack(convs: nn.ModuleList, conv_post: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """Leaky-ReLU conv stack of both discriminators -> (flattened logits, every layer's feature map)."""
    feats = []
    for conv in convs:
        x = F.leaky_relu(conv(x), LRELU_SLOPE)
        feats.append(x)
    x = conv_post(x)
    feats.append(x)
    return x.flatten(1), feats


class PeriodDiscriminator(nn.Module):
    """(B, 1, L) waveform -> logits (B, N) and 6 feature maps, looking at period `period`."""

    def __init__(self, period: int, width: int = 32, kernel: int = 5, stride: int = 3) -> None:
        super().__init__()
        self.period = period
        chans = [1, width, 4 * width, 16 * width, 32 * width, 32 * width]
        pad = (kernel - 1) // 2
        self.convs = nn.ModuleList()
        for i in range(5):
            s = stride if i < 4 else 1
            self.convs.append(weight_norm(nn.Conv2d(chans[i], chans[i + 1], (kernel, 1), (s, 1), padding=(pad, 0))))
        self.conv_post = weight_norm(nn.Conv2d(chans[-1], 1, (3, 1), 1, padding=(1, 0)))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        b, c, n = x.shape
        if n % self.period:
            # reflect-pad to a multiple of the period (constant when the clip is shorter than the pad)
            extra = self.period - n % self.period
            x = F.pad(x, (0, extra), mode="reflect" if n > extra else "constant")
            n += extra
        x = x.view(b, c, n // self.period, self.period)
        return _conv_stack(self.convs, self.conv_post, x)


class MultiPeriodDiscriminator(nn.Module):
    def __init__(self, periods: list[int] | tuple[int, ...] = (2, 3, 5, 7, 11), width: int = 32) -> None:
        super().__init__()
        self.discriminators = nn.ModuleList(PeriodDiscriminator(p, width) for p in periods)

    def forward(self, y: torch.Tensor) -> tuple[list[torch.Tensor], list[list[torch.Tensor]]]:
        """(B, 1, L) -> ([logits per period], [feature maps per period])."""
        outs, feats = [], []
        for d in self.discriminators:
            o, f = d(y)
            outs.append(o)
            feats.append(f)
        return outs, feats


class ScaleDiscriminator(nn.Module):
    """(B, 1, L) -> logits (B, N) and 8 feature maps (grouped strided 1-D convolutions)."""

    def __init__(self, width: int = 128, use_spectral_norm: bool = False) -> None:
        super().__init__()
        norm = spectral_norm if use_spectral_norm else weight_norm
        w = width
        # (in, out, kernel, stride, groups, padding) as in the published MSD, scaled by width/128
        spec = [
            (1, w, 15, 1, 1, 7),
            (w, w, 41, 2, 4, 20),
            (w, 2 * w, 41, 2, 16, 20),
            (2 * w, 4 * w, 41, 4, 16, 20),
            (4 * w, 8 * w, 41, 4, 16, 20),
            (8 * w, 8 * w, 41, 1, 16, 20),
            (8 * w, 8 * w, 5, 1, 1, 2),
        ]
        self.convs = nn.ModuleList(norm(nn.Conv1d(i, o, k, s, groups=g, padding=p)) for i, o, k, s, g, p in spec)
        self.conv_post = norm(nn.Conv1d(8 * w, 1, 3, 1, padding=1))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        return _conv_stack(self.convs, self.conv_post, x)


class MultiScaleDiscriminator(nn.Module):
    def __init__(self, scales: int = 3, width: int = 128) -> None:
        super().__init__()
        if width % 16:
            raise ValueError(f"MSD width must be a multiple of 16 (grouped convolutions), got {width}")
        self.discriminators = nn.ModuleList(
            ScaleDiscriminator(width, use_spectral_norm=(i == 0)) for i in range(scales)
        )
        self.pool = nn.AvgPool1d(4, 2, padding=2)

    def forward(self, y: torch.Tensor) -> tuple[list[torch.Tensor], list[list[torch.Tensor]]]:
        """(B, 1, L) -> ([logits per scale], [feature maps per scale])."""
        outs, feats = [], []
        for i, d in enumerate(self.discriminators):
            if i:
                y = self.pool(y)
            o, f = d(y)
            outs.append(o)
            feats.append(f)
        return outs, feats
