"""HiFi-GAN generator (Kong, Kim & Bae 2020): inference module only (torch only).

Log-mel (B, n_mels, T) -> waveform (B, 1, T * prod(upsample_rates)) in [-1, 1]. The product
of the upsampling rates must equal the MelSpec hop (256 for the shared convention). Each
upsampling stage is a transposed convolution followed by a multi-receptive-field fusion
(the mean of several residual blocks with different kernels and dilations).

Presets: V1 (~13.9 M parameters, best quality), V2 (~0.93 M, V1's shape at 128 channels),
V3 (~1.46 M, three stages and the lighter residual block "2"). Training-side modules
(discriminators, losses) live in discriminators.py and losses.py, not here.

Weight norm is used while training; `remove_weight_norm()` folds it into plain weights for
release (exported artifacts hold the folded weights; load them with weight_norm=False).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils import parametrize
from torch.nn.utils.parametrizations import weight_norm as _weight_norm

from text2behaviour.core.config import DictMixin

__all__ = ["HiFiGANConfig", "HiFiGANGenerator", "PRESETS"]

LRELU_SLOPE = 0.1


@dataclass
class HiFiGANConfig(DictMixin):
    """Generator shape. Defaults are V1."""

    dict_name = "generator"

    n_mels: int = 80
    upsample_rates: list[int] = field(default_factory=lambda: [8, 8, 2, 2])
    upsample_kernel_sizes: list[int] = field(default_factory=lambda: [16, 16, 4, 4])
    upsample_initial_channel: int = 512
    resblock: str = "1"  # "1": 3 dilated conv pairs per block; "2": lighter, one conv per dilation
    resblock_kernel_sizes: list[int] = field(default_factory=lambda: [3, 7, 11])
    resblock_dilation_sizes: list[list[int]] = field(
        default_factory=lambda: [[1, 3, 5], [1, 3, 5], [1, 3, 5]]
    )

    def __post_init__(self) -> None:
        if len(self.upsample_rates) != len(self.upsample_kernel_sizes):
            raise ValueError("upsample_rates and upsample_kernel_sizes must have the same length")
        for u, k in zip(self.upsample_rates, self.upsample_kernel_sizes, strict=True):
            if u < 1 or k < u or (k - u) % 2:
                raise ValueError(
                    f"upsample kernel {k} with rate {u}: need kernel >= rate and an even difference "
                    "(so the output is exactly T * rate samples)"
                )
        if len(self.resblock_kernel_sizes) != len(self.resblock_dilation_sizes):
            raise ValueError("resblock_kernel_sizes and resblock_dilation_sizes must have the same length")
        if self.resblock not in ("1", "2"):
            raise ValueError(f"resblock must be '1' or '2', got {self.resblock!r}")
        if self.upsample_initial_channel < 2 ** len(self.upsample_rates):
            raise ValueError("upsample_initial_channel is too small for the number of stages")

    @property
    def hop_length(self) -> int:
        """Samples per mel frame = product of the upsampling rates."""
        h = 1
        for u in self.upsample_rates:
            h *= u
        return h

    @classmethod
    def preset(cls, name: str, **over) -> HiFiGANConfig:
        """'v1' | 'v2' | 'v3' (case-insensitive), optionally with fields replaced."""
        key = name.lower()
        if key not in PRESETS:
            raise ValueError(f"unknown HiFi-GAN preset {name!r}; choose one of {', '.join(PRESETS)}")
        return cls(**{**PRESETS[key], **over})


PRESETS: dict[str, dict] = {
    "v1": dict(
        upsample_rates=[8, 8, 2, 2],
        upsample_kernel_sizes=[16, 16, 4, 4],
        upsample_initial_channel=512,
        resblock="1",
        resblock_kernel_sizes=[3, 7, 11],
        resblock_dilation_sizes=[[1, 3, 5], [1, 3, 5], [1, 3, 5]],
    ),
    "v2": dict(
        upsample_rates=[8, 8, 2, 2],
        upsample_kernel_sizes=[16, 16, 4, 4],
        upsample_initial_channel=128,
        resblock="1",
        resblock_kernel_sizes=[3, 7, 11],
        resblock_dilation_sizes=[[1, 3, 5], [1, 3, 5], [1, 3, 5]],
    ),
    "v3": dict(
        upsample_rates=[8, 8, 4],
        upsample_kernel_sizes=[16, 16, 8],
        upsample_initial_channel=256,
        resblock="2",
        resblock_kernel_sizes=[3, 5, 7],
        resblock_dilation_sizes=[[1, 2], [2, 6], [3, 12]],
    ),
}


def _same_pad(kernel: int, dilation: int) -> int:
    return (kernel * dilation - dilation) // 2


def _init(m: nn.Module) -> None:
    if isinstance(m, (nn.Conv1d, nn.ConvTranspose1d)):
        nn.init.normal_(m.weight, 0.0, 0.01)  # small weights: the residual stacks start near identity


class ResBlock1(nn.Module):
    """Per dilation d: x + conv_1(lrelu(conv_d(lrelu(x)))). (B, C, L) -> (B, C, L)."""

    def __init__(self, channels: int, kernel: int, dilations: list[int]) -> None:
        super().__init__()
        self.convs1 = nn.ModuleList(
            nn.Conv1d(channels, channels, kernel, dilation=d, padding=_same_pad(kernel, d)) for d in dilations
        )
        self.convs2 = nn.ModuleList(
            nn.Conv1d(channels, channels, kernel, padding=_same_pad(kernel, 1)) for _ in dilations
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for c1, c2 in zip(self.convs1, self.convs2, strict=True):
            x = x + c2(F.leaky_relu(c1(F.leaky_relu(x, LRELU_SLOPE)), LRELU_SLOPE))
        return x


class ResBlock2(nn.Module):
    """Per dilation d: x + conv_d(lrelu(x)). (B, C, L) -> (B, C, L)."""

    def __init__(self, channels: int, kernel: int, dilations: list[int]) -> None:
        super().__init__()
        self.convs = nn.ModuleList(
            nn.Conv1d(channels, channels, kernel, dilation=d, padding=_same_pad(kernel, d)) for d in dilations
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for c in self.convs:
            x = x + c(F.leaky_relu(x, LRELU_SLOPE))
        return x


class HiFiGANGenerator(nn.Module):
    """(B, n_mels, T) natural-log mel -> (B, 1, T * hop) waveform in [-1, 1]."""

    def __init__(self, config: HiFiGANConfig, weight_norm: bool = True) -> None:
        super().__init__()
        self.config = config
        c0 = config.upsample_initial_channel
        self.conv_pre = nn.Conv1d(config.n_mels, c0, 7, padding=3)
        self.ups = nn.ModuleList()
        self.resblocks = nn.ModuleList()
        block = ResBlock1 if config.resblock == "1" else ResBlock2
        ch = c0
        for u, k in zip(config.upsample_rates, config.upsample_kernel_sizes, strict=True):
            # (k - u) / 2 padding makes each stage exactly u times longer.
            self.ups.append(nn.ConvTranspose1d(ch, ch // 2, k, u, padding=(k - u) // 2))
            ch //= 2
            for rk, rd in zip(config.resblock_kernel_sizes, config.resblock_dilation_sizes, strict=True):
                self.resblocks.append(block(ch, rk, list(rd)))
        self.conv_post = nn.Conv1d(ch, 1, 7, padding=3)
        self.ups.apply(_init)
        self.resblocks.apply(_init)
        self.conv_post.apply(_init)
        self._weight_norm = False
        if weight_norm:
            self.apply_weight_norm()

    @property
    def num_kernels(self) -> int:
        return len(self.config.resblock_kernel_sizes)

    def forward(self, mel: torch.Tensor) -> torch.Tensor:
        x = self.conv_pre(mel)
        k = self.num_kernels
        for i, up in enumerate(self.ups):
            x = up(F.leaky_relu(x, LRELU_SLOPE))
            # Multi-receptive-field fusion: mean of the stage's residual blocks.
            acc = self.resblocks[i * k](x)
            for j in range(1, k):
                acc = acc + self.resblocks[i * k + j](x)
            x = acc / k
        x = self.conv_post(F.leaky_relu(x))  # slope 0.01 before the output conv, as published
        return torch.tanh(x)

    def _convs(self):
        return [m for m in self.modules() if isinstance(m, (nn.Conv1d, nn.ConvTranspose1d))]

    def apply_weight_norm(self) -> None:
        if self._weight_norm:
            return
        for m in self._convs():
            _weight_norm(m, "weight")
        self._weight_norm = True

    def remove_weight_norm(self) -> None:
        """Fold weight norm into plain `weight` tensors (same outputs up to float rounding)."""
        if not self._weight_norm:
            return
        for m in self._convs():
            if parametrize.is_parametrized(m, "weight"):
                parametrize.remove_parametrizations(m, "weight", leave_parametrized=True)
            if not isinstance(m.weight, nn.Parameter):
                # Under torch.no_grad() the folded weight comes back as a plain tensor.
                w = m.weight.detach().clone()
                del m.weight
                m.weight = nn.Parameter(w)
        self._weight_norm = False

    @property
    def has_weight_norm(self) -> bool:
        return self._weight_norm
