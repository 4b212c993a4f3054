"""Tacotron building blocks: conv stacks, prenet, location-sensitive and dynamic convolution attention.

Shapes: B batch, N input tokens, D feature dims. Attention modules share one signature:
    forward(query (B, Dq), memory (B, N, Dm), keys (B, N, A) | None, prev (B, N), cum (B, N),
            mask (B, N) bool, True at real tokens) -> (context (B, Dm), weights (B, N))
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["ConvBlock", "Prenet", "LocationSensitiveAttention", "DynamicConvAttention", "beta_binomial"]

_NEG = -1e4  # large negative for masked energies (finite: keeps softmax gradients clean)


class ConvBlock(nn.Module):
    """Conv1d + BatchNorm + activation + dropout over (B, C, T), length preserving."""

    def __init__(self, c_in: int, c_out: int, kernel: int, activation: str = "relu", dropout: float = 0.5) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2)
        self.norm = nn.BatchNorm1d(c_out)
        self.act = {"relu": nn.ReLU(), "tanh": nn.Tanh(), "none": nn.Identity()}[activation]
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dropout(self.act(self.norm(self.conv(x))))


class Prenet(nn.Module):
    """Linear+ReLU layers with dropout that stays on at inference (Tacotron 2): (B, D) -> (B, dims[-1])."""

    def __init__(self, d_in: int, dims: list[int], dropout: float = 0.5, always_dropout: bool = True) -> None:
        super().__init__()
        sizes = [d_in, *dims]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=False))
        self.p = dropout
        self.always = always_dropout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for lin in self.layers:
            x = F.dropout(F.relu(lin(x)), self.p, training=self.training or self.always)
        return x


def _masked_softmax(energy: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return torch.softmax(energy.masked_fill(~mask, _NEG), dim=-1)


class LocationSensitiveAttention(nn.Module):
    """Content + location attention over previous and cumulative weights (Chorowski et al.)."""

    uses_keys = True

    def __init__(self, query_dim: int, memory_dim: int, att_dim: int, n_filters: int, kernel: int) -> None:
        super().__init__()
        self.query = nn.Linear(query_dim, att_dim, bias=False)
        self.key = nn.Linear(memory_dim, att_dim, bias=False)
        self.loc_conv = nn.Conv1d(2, n_filters, kernel, padding=kernel // 2, bias=False)
        self.loc = nn.Linear(n_filters, att_dim, bias=False)
        self.v = nn.Linear(att_dim, 1, bias=True)

    def keys(self, memory: torch.Tensor) -> torch.Tensor:
        """(B, N, Dm) -> (B, N, A), computed once per utterance."""
        return self.key(memory)

    def forward(self, query, memory, keys, prev, cum, mask):
        loc = self.loc(self.loc_conv(torch.stack([prev, cum], dim=1)).transpose(1, 2))
        energy = self.v(torch.tanh(self.query(query).unsqueeze(1) + keys + loc)).squeeze(-1)
        w = _masked_softmax(energy, mask)
        return torch.bmm(w.unsqueeze(1), memory).squeeze(1), w


def beta_binomial(taps: int, alpha: float, beta: float) -> torch.Tensor:
    """(taps,) beta-binomial pmf with n = taps - 1: the DCA prior's expected forward move."""
    n = taps - 1
    k = torch.arange(taps, dtype=torch.float64)
    lg = torch.lgamma
    logp = (lg(torch.tensor(n + 1.0)) - lg(k + 1) - lg(n - k + 1) + lg(k + alpha) + lg(n - k + beta)
            - lg(torch.tensor(n + alpha + beta)) + lg(torch.tensor(alpha + beta)) - lg(torch.tensor(alpha))
            - lg(torch.tensor(beta)))
    return logp.exp().float()


class DynamicConvAttention(nn.Module):
    """Dynamic convolution attention (Battenberg et al. 2020): location-only, with a causal prior.

    Static filters over the previous weights, filters predicted from the query, and a fixed
    beta-binomial prior that only lets attention move forward: it aligns early and does not
    lose its place on long inputs.
    """

    uses_keys = False

    def __init__(self, query_dim: int, att_dim: int, static_filters: int = 8, static_taps: int = 21,
                 dynamic_filters: int = 8, dynamic_taps: int = 21, prior_taps: int = 11,
                 alpha: float = 0.1, beta: float = 0.9) -> None:
        super().__init__()
        self.static = nn.Conv1d(1, static_filters, static_taps, padding=static_taps // 2, bias=False)
        self.static_proj = nn.Linear(static_filters, att_dim, bias=True)
        self.dyn_mlp = nn.Sequential(nn.Linear(query_dim, 128), nn.Tanh(), nn.Linear(128, dynamic_filters * dynamic_taps, bias=False))
        self.dyn_proj = nn.Linear(dynamic_filters, att_dim, bias=False)
        self.v = nn.Linear(att_dim, 1, bias=False)
        self.nf, self.taps = dynamic_filters, dynamic_taps
        # causal prior: flipped so that conv1d moves mass from token n to n + k with pmf[k]
        self.register_buffer("prior", beta_binomial(prior_taps, alpha, beta).flip(0).view(1, 1, -1), persistent=False)

    def keys(self, memory: torch.Tensor) -> None:
        return None

    def forward(self, query, memory, keys, prev, cum, mask):
        b, n = prev.shape
        fs = self.static_proj(self.static(prev.unsqueeze(1)).transpose(1, 2))  # (B, N, A)
        filt = self.dyn_mlp(query).view(b * self.nf, 1, self.taps)
        fd = F.conv1d(prev.view(1, b, n), filt, padding=self.taps // 2, groups=b).view(b, self.nf, n)
        fd = self.dyn_proj(fd.transpose(1, 2))
        energy = self.v(torch.tanh(fs + fd)).squeeze(-1)
        k = self.prior.shape[-1]
        p = F.conv1d(F.pad(prev.unsqueeze(1), (k - 1, 0)), self.prior).squeeze(1)
        energy = energy + torch.log(p.clamp_min(1e-6))
        w = _masked_softmax(energy, mask)
        return torch.bmm(w.unsqueeze(1), memory).squeeze(1), w


def init_weights(initial: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, N) attention at step 0: all mass on the first token."""
    w = torch.zeros_like(initial)
    w[:, 0] = 1.0
    return w * mask


def guided_attention_weights(n_tokens: torch.Tensor, n_steps: torch.Tensor, n_max: int, t_max: int, sigma: float,
                             positions: torch.Tensor | None = None) -> torch.Tensor:
    """(B, T, N) penalty W[t, n] = 1 - exp(-(p_n - t/T)^2 / (2 sigma^2)), zero outside each item.

    p_n is where token n is expected in the utterance as a fraction of its length: n/N (the
    diagonal) by default, or `positions` (B, N) when given (e.g. from expected token durations,
    so that a long breath or filler bends the path instead of being skipped)."""
    t = torch.arange(t_max, device=n_tokens.device).view(1, -1, 1).float()
    n = torch.arange(n_max, device=n_tokens.device).view(1, 1, -1).float()
    tn = n_steps.view(-1, 1, 1).float()
    nn_ = n_tokens.view(-1, 1, 1).float()
    p = n / nn_ if positions is None else positions[:, :n_max].to(t.device).float().unsqueeze(1)
    w = 1.0 - torch.exp(-((p - t / tn) ** 2) / (2 * sigma**2))
    valid = (t < tn) & (n < nn_)
    return w * valid


