"""Tacotron building blocks: conv stacks, prenet, location-sensitive and dynamic convolution
attention; for the durations decoder, the alignment learner, monotonic alignment search and
length regulation.

Shapes: B batch, N input tokens, D feature dims. Attention modules share one signature:
    forward(query (B, Dq), memory (B, N, Dm), keys (B, N, A) | None, prev (B, N), cum (B, N),
            mask (B, N) bool, True at real tokens) -> (context (B, Dm), weights (B, N))
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["ConvBlock", "Prenet", "LocationSensitiveAttention", "DynamicConvAttention", "beta_binomial",
           "AlignmentLearner", "monotonic_alignment", "expand_by_durations", "sequence_mask", "token_pitch"]

_NEG = -1e4  # large negative for masked energies (finite: keeps softmax gradients clean)


def sequence_mask(lengths: torch.Tensor, n: int) -> torch.Tensor:
    """(B,) lengths -> (B, n) bool, True at positions < length (on the lengths' device)."""
    return torch.arange(n, device=lengths.device)[None] < lengths[:, None]


class ConvBlock(nn.Module):
    """Conv1d + BatchNorm + activation + dropout over (B, C, T), length preserving."""

    def __init__(self, c_in: int, c_out: int, kernel: int, activation: str = "relu", dropout: float = 0.5,
                 dilation: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, kernel, padding=dilation * (kernel // 2), dilation=dilation)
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
        self.dyn_mlp = nn.Sequential(nn.Linear(query_dim, 128), nn.Tanh(),
                                     nn.Linear(128, dynamic_filters * dynamic_taps, bias=False))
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




class AlignmentLearner(nn.Module):
    """Unsupervised text-to-mel alignment (the RAD-TTS / "one TTS alignment" aligner).

    Keys from token embeddings, queries from mel frames; the soft alignment is a softmax over
    tokens of the negative squared distance (B, T, N), plus a log prior. Trained with the
    forward-sum (CTC) loss; monotonic_alignment turns it into hard durations.
    """

    def __init__(self, n_mels: int, text_dim: int, dim: int = 80, temperature: float = 0.0005,
                 channels: int | None = None) -> None:
        """channels: width of the query network (default n_mels; a fine mel needs no wider one)."""
        super().__init__()
        c = channels or n_mels
        self.key = nn.Sequential(nn.Conv1d(text_dim, 2 * text_dim, 3, padding=1), nn.ReLU(),
                                 nn.Conv1d(2 * text_dim, dim, 1))
        self.query = nn.Sequential(nn.Conv1d(n_mels, 2 * c, 3, padding=1), nn.ReLU(),
                                   nn.Conv1d(2 * c, c, 1), nn.ReLU(), nn.Conv1d(c, dim, 1))
        self.temperature = temperature

    def forward(self, mels: torch.Tensor, text: torch.Tensor, mask: torch.Tensor,
                log_prior: torch.Tensor | None = None) -> torch.Tensor:
        """mels (B, n_mels, T), text (B, N, text_dim), mask (B, N) -> log soft alignment (B, T, N)."""
        k = self.key(text.transpose(1, 2))  # (B, A, N)
        q = self.query(mels)  # (B, A, T)
        # squared distance as |q|^2 + |k|^2 - 2 q.k: a (B, A, T, N) difference tensor is hundreds of MB
        dist = q.pow(2).sum(1).unsqueeze(2) + k.pow(2).sum(1).unsqueeze(1) - 2 * torch.bmm(q.transpose(1, 2), k)
        energy = -self.temperature * dist
        if log_prior is not None:
            energy = energy + log_prior
        return torch.log_softmax(energy.masked_fill(~mask.unsqueeze(1), _NEG), dim=-1)


@torch.no_grad()
def monotonic_alignment(logp: torch.Tensor, t_lens: torch.Tensor, n_lens: torch.Tensor) -> torch.Tensor:
    """Monotonic alignment search (Glow-TTS): the most probable path that visits every token in
    order, each for >= 1 frame. logp (B, T, N) -> hard (B, T, N) one-hot rows (zero past t_lens).
    Needs t_lens >= n_lens. Vectorised over the batch; one loop over frames."""
    b, t, n = logp.shape
    neg = torch.finfo(logp.dtype).min / 4
    lp = logp.detach().float().cpu()
    q = torch.full((b, n), neg)
    q[:, 0] = lp[:, 0, 0]
    moved = torch.zeros(b, t, n, dtype=torch.bool)  # came from token j - 1 at frame i
    for i in range(1, t):
        shifted = torch.cat([torch.full((b, 1), neg), q[:, :-1]], dim=1)
        moved[:, i] = shifted > q
        q = torch.maximum(q, shifted) + lp[:, i]
    mv = moved.numpy()
    hard = torch.zeros(b, t, n)
    h = hard.numpy()  # shares memory: filled in place
    for k in range(b):
        j = int(n_lens[k]) - 1
        for i in range(int(t_lens[k]) - 1, -1, -1):
            h[k, i, j] = 1.0
            if j > 0 and (mv[k, i, j] or i == j):
                j -= 1
    return hard.to(logp.device)


def expand_by_durations(memory: torch.Tensor, durations: torch.Tensor, t_max: int | None = None
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Length regulation. memory (B, N, D), durations (B, N) integer frames ->
    (B, T, D) frames (each token repeated for its duration, zeros past the end),
    (B, T, 2) position features: progress through the token (0..1) and log(1 + its duration),
    and (B, T) bool, True at frames within the utterance."""
    d = durations.long().clamp_min(0)
    ends = d.cumsum(1)  # (B, N)
    t = int(ends[:, -1].max()) if t_max is None else t_max
    frames = torch.arange(t, device=memory.device).view(1, -1)
    idx = torch.searchsorted(ends, frames.expand(d.shape[0], -1).contiguous(), right=True)  # token of each frame
    valid = idx < d.shape[1]
    idx = idx.clamp_max(d.shape[1] - 1)
    out = torch.gather(memory, 1, idx.unsqueeze(-1).expand(-1, -1, memory.shape[2])) * valid.unsqueeze(-1)
    dur = torch.gather(d, 1, idx).float()
    start = torch.gather(ends, 1, idx).float() - dur
    prog = (frames - start + 0.5) / dur.clamp_min(1.0)
    pos = torch.stack([prog, torch.log1p(dur)], -1) * valid.unsqueeze(-1)
    return out, pos, valid


def token_pitch(frame_pitch: torch.Tensor, voiced: torch.Tensor, alignment: torch.Tensor) -> torch.Tensor:
    """Mean normalised pitch of each token over its voiced frames, 0 where it has none.

    frame_pitch (B, T) normalised log F0 (any value where unvoiced), voiced (B, T) 0/1,
    alignment (B, T, N) hard 0/1 -> (B, N)."""
    w = alignment * voiced.unsqueeze(-1)
    return (w * frame_pitch.unsqueeze(-1)).sum(1) / w.sum(1).clamp_min(1.0)
