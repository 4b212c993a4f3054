"""Glow-style flow layers for MoGlow: ActNorm, invertible 1x1 (LU) and a recurrent affine coupling.

All layers map x -> z ("forward", the normalising direction used for the likelihood) and back
("reverse", used for sampling). Inputs are (B, T, D) sequences; every forward returns the
per-frame log-determinant (B, T) so that log p(x_t | ...) = log p(z_t) + sum of log-dets.
Recurrent state is explicit: passed in, returned, never kept on the module.
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["ActNorm", "InvConv1x1", "AffineCoupling", "FlowStep"]


class ActNorm(nn.Module):
    """z = (x + bias) * exp(logs), per channel. Data-initialised on the first training batch so
    that z has zero mean and unit variance; the `initialised` flag is a buffer, so it travels
    with the state dict (a loaded model is never re-initialised)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.bias = nn.Parameter(torch.zeros(dim))
        self.logs = nn.Parameter(torch.zeros(dim))
        self.register_buffer("initialised", torch.zeros((), dtype=torch.uint8))
        # Python copy of the flag once known to be set: torch.compile then need not read the
        # buffer (a graph break) in every forward; loading a state dict makes it unknown again
        self._known_initialised = False
        self.register_load_state_dict_post_hook(lambda m, _keys: setattr(m, "_known_initialised", False))

    @torch.no_grad()
    def _init(self, x: torch.Tensor) -> None:
        flat = x.reshape(-1, x.shape[-1]).double()
        moments = torch.stack([torch.full_like(flat[0], flat.shape[0]), flat.sum(0), (flat * flat).sum(0)])
        dist = torch.distributed
        if dist.is_available() and dist.is_initialized():
            # data-parallel: every rank must start from the same statistics (of all ranks'
            # batches), or the replicas diverge from the first step
            dist.all_reduce(moments)
        n, s1, s2 = moments
        mean = s1 / n
        std = torch.sqrt((s2 / n - mean * mean).clamp_min(0.0)) if float(n[0]) > 1 else torch.ones_like(mean)
        mean, std = mean.to(x.dtype), std.to(x.dtype)
        self.bias.copy_(-mean)
        self.logs.copy_(-torch.log(std.clamp_min(1e-6)))
        self.initialised.fill_(1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.training and not self._known_initialised:
            if not bool(self.initialised):
                self._init(x)
            self._known_initialised = True
        z = (x + self.bias) * torch.exp(self.logs)
        return z, self.logs.sum().expand(x.shape[:-1])

    def reverse(self, z: torch.Tensor) -> torch.Tensor:
        if self.training or torch.is_grad_enabled():
            return z * torch.exp(-self.logs) - self.bias
        # streaming inference: reuse exp(-logs) until the parameters change (as InvConv1x1)
        key = (self.logs._version, self.bias._version, z.device, z.dtype)
        cache = getattr(self, "_rev_cache", None)
        if cache is None or cache[0] != key:
            cache = (key, torch.exp(-self.logs).to(z.dtype), self.bias.to(z.dtype))
            self._rev_cache = cache
        return z * cache[1] - cache[2]


class InvConv1x1(nn.Module):
    """z = x @ W^T with W = P L (U + diag(sign * exp(log_s))), LU-decomposed (Glow); P and sign
    fixed, initialised from a random rotation. log|det W| = sum(log_s)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        # on the CPU whatever the default device: artifacts.build_model builds a shape-only ghost
        # on "meta", where QR, LU and sign run Python references that import torch._dynamo
        w = torch.linalg.qr(torch.randn(dim, dim, device="cpu"))[0]
        p, lower, upper = torch.linalg.lu(w)
        s = torch.diagonal(upper)
        self.register_buffer("perm", p)
        self.register_buffer("sign_s", torch.sign(s))
        self.register_buffer("lower_mask", torch.tril(torch.ones(dim, dim, device="cpu"), -1))
        self.register_buffer("eye", torch.eye(dim, device="cpu"))
        self.lower = nn.Parameter(lower)
        self.upper = nn.Parameter(torch.triu(upper, 1))
        self.log_s = nn.Parameter(torch.log(torch.abs(s)))

    def weight(self) -> torch.Tensor:
        lower = self.lower * self.lower_mask + self.eye
        upper = self.upper * self.lower_mask.T + torch.diag(self.sign_s * torch.exp(self.log_s))
        return self.perm @ lower @ upper

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return x @ self.weight().T, self.log_s.sum().expand(x.shape[:-1])

    def reverse(self, z: torch.Tensor) -> torch.Tensor:
        if self.training or torch.is_grad_enabled():
            return z @ torch.linalg.inv(self.weight()).T
        # streaming inference calls this once per frame: reuse the inverse until a parameter
        # changes (optimiser steps and load_state_dict bump the tensors' version counters)
        key = (self.lower._version, self.upper._version, self.log_s._version, z.device, z.dtype)
        cache = getattr(self, "_inv_cache", None)
        if cache is None or cache[0] != key:
            cache = (key, torch.linalg.inv(self.weight()).T.to(z.dtype))
            self._inv_cache = cache
        return z @ cache[1]


class AffineCoupling(nn.Module):
    """Split x = (x1, x2); h = Linear(RNN([x1, cond])); shift = h[0::2], scale =
    sigmoid(h[1::2] + 2) + 1e-6; z2 = (x2 + shift) * scale; z1 = x1. The output layer starts at
    zero, so the step starts close to identity (scale = sigmoid(2) everywhere).

    State: GRU -> (layers, B, hidden) tensor; LSTM -> (h, c) tuple of those; None = zeros.
    """

    def __init__(self, dim: int, cond_dim: int, hidden: int, layers: int = 1, rnn: str = "gru") -> None:
        super().__init__()
        if dim < 2:
            raise ValueError("coupling needs at least 2 channels")
        self.d1 = dim // 2
        self.d2 = dim - self.d1
        cls = {"gru": nn.GRU, "lstm": nn.LSTM}[rnn]
        self.rnn = cls(self.d1 + cond_dim, hidden, num_layers=layers, batch_first=True)
        self.out = nn.Linear(hidden, 2 * self.d2)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def _params(self, x1: torch.Tensor, cond: torch.Tensor, state):
        inp = torch.cat([x1, cond], dim=-1)
        r = self.rnn
        if (isinstance(r, nn.GRU) and r.num_layers == 1 and inp.shape[1] == 1 and state is not None
                and not torch.is_grad_enabled()):
            # one streaming step: the GRU cell itself, without nn.GRU's per-call set-up
            h1 = torch.gru_cell(inp[:, 0], state[0], r.weight_ih_l0, r.weight_hh_l0, r.bias_ih_l0, r.bias_hh_l0)
            h, state = h1[:, None], h1[None]
        else:
            h, state = r(inp, state)
        h = self.out(h)
        shift, raw = h[..., 0::2], h[..., 1::2]
        scale = torch.sigmoid(raw + 2.0) + 1e-6
        return shift, scale, state

    def forward(self, x: torch.Tensor, cond: torch.Tensor, state=None):
        x1, x2 = x[..., : self.d1], x[..., self.d1 :]
        shift, scale, state = self._params(x1, cond, state)
        z2 = (x2 + shift) * scale
        return torch.cat([x1, z2], dim=-1), torch.log(scale).sum(-1), state

    def reverse(self, z: torch.Tensor, cond: torch.Tensor, state=None):
        z1, z2 = z[..., : self.d1], z[..., self.d1 :]
        shift, scale, state = self._params(z1, cond, state)
        return torch.cat([z1, z2 / scale - shift], dim=-1), state


class FlowStep(nn.Module):
    """ActNorm -> invertible 1x1 -> affine coupling."""

    def __init__(self, dim: int, cond_dim: int, hidden: int, layers: int = 1, rnn: str = "gru") -> None:
        super().__init__()
        self.actnorm = ActNorm(dim)
        self.invconv = InvConv1x1(dim)
        self.coupling = AffineCoupling(dim, cond_dim, hidden, layers, rnn)

    def forward(self, x: torch.Tensor, cond: torch.Tensor, state=None):
        x, ld1 = self.actnorm(x)
        x, ld2 = self.invconv(x)
        x, ld3, state = self.coupling(x, cond, state)
        return x, ld1 + ld2 + ld3, state

    def reverse(self, z: torch.Tensor, cond: torch.Tensor, state=None):
        z, state = self.coupling.reverse(z, cond, state)
        return self.actnorm.reverse(self.invconv.reverse(z)), state


LOG_2PI = math.log(2 * math.pi)
