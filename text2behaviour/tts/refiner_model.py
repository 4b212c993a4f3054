"""The mel refiner's torch module (tts/refiner.py has the numpy runtime and the design)."""

from __future__ import annotations

import math

import torch
from torch import nn

from text2behaviour.tts.refiner import RefinerConfig, euler_steps, uniform_times

__all__ = ["MelRefiner", "refine"]


class _Block(nn.Module):
    """Gated dilated conv (kernel 3); the flow time's embedding added before the gate; residual."""

    def __init__(self, c: int, d: int) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c, 2 * c, 3, padding=d, dilation=d)
        self.temb = nn.Linear(c, 2 * c)
        self.out = nn.Conv1d(c, c, 1)

    def forward(self, x: torch.Tensor, e: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        a, b = (self.conv(x) + self.temb(e)[:, :, None]).chunk(2, 1)
        return (x + self.out(torch.tanh(a) * torch.sigmoid(b))) * m


class MelRefiner(nn.Module):
    """(x_t, TTS mel c, t, mask) (B, n_mels, T), (B,), (B, 1, T) -> the clean mel's residual over c."""

    def __init__(self, cfg: RefinerConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or RefinerConfig()
        ch = cfg.channels
        self.inp = nn.Conv1d(2 * cfg.n_mels, ch, 1)
        self.t1, self.t2 = nn.Linear(64, ch), nn.Linear(ch, ch)
        self.blocks = nn.ModuleList([_Block(ch, d) for d in cfg.dilations])
        self.outp = nn.Conv1d(ch, cfg.n_mels, 1)
        nn.init.zeros_(self.outp.weight)  # starts as the identity: refining changes nothing
        nn.init.zeros_(self.outp.bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor, t: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        a = t[:, None] * 1000.0 * torch.exp(-math.log(1000.0) * torch.arange(32) / 32)[None]
        e = self.t2(nn.functional.silu(self.t1(torch.cat([a.sin(), a.cos()], 1))))
        h = self.inp(torch.cat([x, c], 1)) * m
        for blk in self.blocks:
            h = blk(h, e, m)
        return self.outp(h) * m


@torch.no_grad()
def refine(net: MelRefiner, mel: torch.Tensor, steps: int | None = None, sigma: float = 0.0,
           generator: torch.Generator | None = None, times: tuple[float, ...] | None = None) -> torch.Tensor:
    """(B, n_mels, T) normalised mels -> refined, by Euler steps from mel + sigma * noise at the
    flow times `times` (default: N = `steps` uniform ones, or the config's schedule)."""
    if times is None:
        times = net.cfg.schedule if steps is None else uniform_times(steps)
    x = mel if sigma == 0 else mel + sigma * torch.randn(mel.shape, generator=generator)
    m = torch.ones(mel.shape[0], 1, mel.shape[2])
    for t, factor in euler_steps(times):
        x = x + (mel + net(x, mel, torch.full((mel.shape[0],), float(t)), m) - x) * factor
    return x
