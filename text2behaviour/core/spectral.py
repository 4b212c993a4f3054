"""Spectral helpers for MelSpec (core/features.py): the STFT pair, mel inversion, Griffin-Lim.

They invert MelSpec exactly: the STFT here uses the same convention as MelSpec.magnitude
(reflect pad (n_fft - hop) / 2 on both sides, frames without centring), so T mel frames give
T * hop samples and re-analysing the output gives T frames aligned with the input. Used by
the Griffin-Lim vocoder (vocoder/griffinlim.py) and by TTS training's evaluation samples.

Steps of `mel_to_wav`
1. mel -> linear magnitude. The mel filter bank M (n_mels, F) is wide and short, so the
   inverse is under-determined; we take the non-negative least-squares solution of
   M S = exp(mel), S >= 0, with Lee-Seung multiplicative updates started from the
   normalised transpose (method "nnls"), or the clamped pseudo-inverse (method "pinv").
   Bins above fmax get zero energy (no mel band constrains them).
2. Fast Griffin-Lim (Perraudin, Balazs & Sondergaard 2013): alternate projections onto
   consistent spectrograms and onto the target magnitude, with momentum alpha ~ 0.99 on
   the consistent estimate. It reaches in ~30 iterations what plain Griffin-Lim needs 100+ for.
   Default iterations were chosen by measuring quality against time (docs/vocoder.md).
   It runs in blocks of bounded size with enough context that each block equals the
   whole-signal result (cost linear in length, no seam; see griffin_lim).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec

if TYPE_CHECKING:
    import torch

__all__ = [
    "GRIFFIN_LIM_NAMES",
    "is_griffin_lim",
    "GriffinLimConfig",
    "stft",
    "istft",
    "mel_to_linear",
    "silence_threshold",
    "griffin_lim",
    "block_context",
    "window_envelope",
    "mel_to_wav",
    "spectral_convergence",
]

# The spellings that select the Griffin-Lim vocoder (--vocoder, load_vocoder, batch items).
GRIFFIN_LIM_NAMES = ("griffinlim", "griffin-lim", "gl")


def is_griffin_lim(name: object) -> bool:
    """True for any spelling in GRIFFIN_LIM_NAMES (case-insensitive)."""
    return str(name).lower() in GRIFFIN_LIM_NAMES


MAX_ITERS = 1000  # the quality sweep (docs/vocoder.md) flattens long before this


@dataclass(frozen=True)
class GriffinLimConfig:
    n_iter: int = 32  # chosen from the quality/time sweep in docs/vocoder.md
    momentum: float = 0.99  # 0 = plain Griffin-Lim
    inversion: Literal["nnls", "pinv"] = "nnls"
    nnls_iters: int = 8
    init: Literal["random", "zeros", "harmonic"] = "random"  # harmonic: voiced frames from core/harmonics.py's
    # harmonic_phase (offline; a stream's blocks start from the seeded per-frame random phase)
    seed: int = 0
    block: int = 2048  # frames per Griffin-Lim block (plus context); the result does not depend on it (2048: about
    # 14 % less CPU than 1024 on a 3217-frame mel, measured interleaved: fewer context frames recomputed)
    floor_db: float | None = -90.0  # frames whose every bin is below a sine of this level (dBFS) are silence
    # (magnitude 0), which the numpy engine skips (docs/vocoder.md); None keeps every frame
    harmonics: bool = False  # give voiced frames their harmonics back before Griffin-Lim (core/harmonics.py;
    # for a TTS's smoothed mel, set by the TTS artifact's griffinlim.harmonics: an exact mel would lose by it)

    def __post_init__(self) -> None:
        if isinstance(self.n_iter, bool) or not isinstance(self.n_iter, int) or not 0 <= self.n_iter <= MAX_ITERS:
            raise InputError(f"griffinlim: iterations (--iters) must be a whole number in 0..{MAX_ITERS}, "
                             f"got {self.n_iter!r}")
        if not 0.0 <= self.momentum < 1.0:
            raise InputError(f"griffinlim: momentum must be in [0, 1), got {self.momentum}")
        if self.inversion not in ("nnls", "pinv"):
            raise InputError(
                f"griffinlim: inversion must be 'nnls' or 'pinv', got {self.inversion!r}"
            )
        if self.init not in ("random", "zeros", "harmonic"):
            raise InputError(f"griffinlim: init must be 'random', 'zeros' or 'harmonic', got {self.init!r}")
        if self.block < 1:
            raise InputError(f"griffinlim: block must be >= 1, got {self.block}")
        if not isinstance(self.harmonics, bool):
            raise InputError(f"griffinlim: harmonics must be true or false, got {self.harmonics!r}")
        if self.nnls_iters < 0:
            raise InputError(f"griffinlim: nnls_iters must be >= 0, got {self.nnls_iters}")
        if self.floor_db is not None and (isinstance(self.floor_db, bool) or not isinstance(self.floor_db, (int, float))
                                          or not -300 <= self.floor_db <= 0):
            raise InputError(f"griffinlim: floor_db must be a level in -300..0 dBFS or None, got {self.floor_db!r}")


# ---------------------------------------------------------------------------- STFT pair


def _full_window(spec: MelSpec, device, dtype) -> torch.Tensor:
    """(n_fft,) Hann(win_length) zero-padded to n_fft, centred (as torch.stft pads it)."""
    import torch

    w = spec._window(device, dtype)
    left = (spec.n_fft - spec.win_length) // 2
    return torch.nn.functional.pad(w, (left, spec.n_fft - spec.win_length - left))


def _overlap_add(frames: torch.Tensor, hop: int) -> torch.Tensor:
    """(B, n_fft, T) frames -> (B, n_fft + hop * (T - 1)) overlap-added signal.

    When hop divides n_fft (4 x 256 for MelSpec) this is n_fft / hop shifted additions of
    (T, hop) slabs, several times faster than torch.nn.functional.fold and summing in the same
    order (bit-identical); otherwise fold."""
    import torch

    b, n_fft, t = frames.shape
    if n_fft % hop:
        length = n_fft + hop * (t - 1)
        return torch.nn.functional.fold(frames, (1, length), (1, n_fft), stride=(1, hop)).reshape(b, length)
    r = n_fft // hop
    slabs = frames.reshape(b, r, hop, t).transpose(2, 3)  # (B, R, T, hop)
    out = frames.new_zeros(b, t + r - 1, hop)
    for i in range(r):
        out[:, i : i + t] += slabs[:, i]
    return out.reshape(b, (t + r - 1) * hop)


def window_envelope(spec: MelSpec, t: int, device=None, dtype=None) -> torch.Tensor:
    """(t * hop,) summed squared window of `t` frames, cut as istft cuts its output: the
    least-squares overlap-add divides by it. Constant for a given length, so Griffin-Lim
    computes it once, not every iteration."""
    import torch

    win = _full_window(spec, device, dtype or torch.float32)
    env = _overlap_add((win * win)[None, :, None].expand(1, spec.n_fft, t), spec.hop_length)[0]
    return env[spec.pad : spec.pad + t * spec.hop_length].clamp_min(1e-8)


def _frame_padded(x: torch.Tensor, spec: MelSpec) -> torch.Tensor:
    """(B, samples) -> the signal the STFT frames: zero-extended at the end to spec.min_samples
    when shorter, then reflect-padded by spec.pad on both sides."""
    import torch

    if x.shape[-1] < spec.min_samples:
        x = torch.nn.functional.pad(x, (0, spec.min_samples - x.shape[-1]))
    return torch.nn.functional.pad(x.unsqueeze(1), (spec.pad, spec.pad), mode="reflect").squeeze(1)


def stft(x: torch.Tensor, spec: MelSpec) -> torch.Tensor:
    """(B, samples) waveform -> (B, n_fft//2+1, T) complex STFT: the framing of MelSpec (which
    calls this). Reflect padding of spec.pad on both sides, frames without centring; a signal
    shorter than spec.min_samples is first zero-extended at the end to that length, so any
    input gives spec.num_frames(samples) >= 1 frames."""
    import torch

    return torch.stft(
        _frame_padded(x, spec),
        n_fft=spec.n_fft,
        hop_length=spec.hop_length,
        win_length=spec.win_length,
        window=spec._window(x.device, x.dtype),
        center=False,
        return_complex=True,
    )


def istft(z: torch.Tensor, spec: MelSpec, envelope: torch.Tensor | None = None) -> torch.Tensor:
    """(B, n_fft//2+1, T) complex STFT -> (B, T * hop) waveform (least-squares overlap-add).

    Inverse of `stft` for consistent spectrograms: frames are windowed, overlap-added and
    divided by the summed squared window (`envelope`; window_envelope(spec, T) when not
    given), then the (n_fft - hop) / 2 padding is cut off. torch.istft refuses center=False
    with a Hann window (zero envelope at the edges), hence ours.
    """
    import torch

    t = z.shape[-1]
    rdtype = z.real.dtype
    win = _full_window(spec, z.device, rdtype)
    frames = torch.fft.irfft(z, n=spec.n_fft, dim=1) * win[None, :, None]  # (B, n_fft, T)
    y = _overlap_add(frames, spec.hop_length)[:, spec.pad : spec.pad + t * spec.hop_length]
    env = window_envelope(spec, t, z.device, rdtype) if envelope is None else envelope
    return y / env


# ---------------------------------------------------------------------------- mel inversion


def silence_threshold(spec: MelSpec, db: float) -> float:
    """The STFT magnitude at which a sine of `db` dBFS peaks: its amplitude times a quarter of
    the window's length (a periodic Hann window sums to half its length, and a real sine
    puts half of that in its bin)."""
    return 10.0 ** (db / 20.0) * spec.win_length / 4


def mel_to_linear(
    mel: torch.Tensor,
    spec: MelSpec,
    inversion: str = "nnls",
    nnls_iters: int = 8,
    floor_db: float | None = None,
) -> torch.Tensor:
    """(B, n_mels, T) natural-log mel -> (B, n_fft//2+1, T) non-negative STFT magnitude.
    floor_db: frames whose every bin is below silence_threshold(spec, floor_db) become 0."""
    import torch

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
    if floor_db is not None:
        s = s.masked_fill(s.amax(dim=1, keepdim=True) < silence_threshold(spec, floor_db), 0.0)
    return s


# ---------------------------------------------------------------------------- phase retrieval


def block_context(spec: MelSpec, n_iter: int) -> int:
    """Frames of context a Griffin-Lim block needs on each side for its core to equal the
    whole-signal result: each iteration (istft then stft) lets a frame depend on frames up to
    ceil(n_fft / hop) away, so edge effects travel that far per iteration."""
    return -(-spec.n_fft // spec.hop_length) * (n_iter + 2)


def griffin_lim(
    mag: torch.Tensor,
    spec: MelSpec,
    n_iter: int = 32,
    momentum: float = 0.99,
    init: str = "random",
    generator: torch.Generator | None = None,
    block: int | None = 2048,
    f0: list | None = None,
) -> torch.Tensor:
    """(B, F, T) target STFT magnitude -> (B, T * hop) waveform whose STFT magnitude approaches it.

    Runs in blocks of `block` frames (None: the whole signal at once), each with
    block_context(spec, n_iter) frames of context on both sides that are computed and thrown
    away. Every step is local in time, so each block's core equals the whole-signal result
    (no seam) while the cost stays linear in length and the working memory bounded.
    """
    import torch

    if block is not None and block < 1:
        raise InputError(f"griffinlim: block must be positive, got {block}")
    if init in ("random", "harmonic"):
        # one draw for the whole signal, so the result does not depend on the block size
        ph = torch.rand(mag.shape, generator=generator, dtype=mag.dtype).to(mag.device) * (2 * math.pi)
        if init == "harmonic":  # voiced frames: core/harmonics.harmonic_phase (f0: per item, Hz, NaN unvoiced)
            from text2behaviour.core.harmonics import frame_f0, harmonic_phase

            f0 = f0 if f0 is not None else [frame_f0(m.T, spec) for m in mag.detach().cpu().numpy()]
            ph = torch.stack([torch.from_numpy(harmonic_phase(p.T, f, spec).T.copy()) for p, f in
                              zip(ph.detach().cpu().numpy(), f0, strict=True)]).to(mag.device, mag.dtype)
        c0 = torch.polar(torch.ones_like(mag), ph)
    else:
        cdtype = torch.complex64 if mag.dtype == torch.float32 else torch.complex128
        c0 = torch.ones_like(mag, dtype=cdtype)
    t = mag.shape[-1]
    if block is None or t <= block:
        return _griffin_lim_block(mag, c0, spec, n_iter, momentum)
    ctx, hop = block_context(spec, n_iter), spec.hop_length
    out = mag.new_empty(mag.shape[0], t * hop)
    for s in range(0, t, block):
        e = min(s + block, t)
        a, b = max(0, s - ctx), min(t, e + ctx)
        y = _griffin_lim_block(mag[..., a:b], c0[..., a:b], spec, n_iter, momentum)
        out[:, s * hop : e * hop] = y[:, (s - a) * hop : (e - a) * hop]
    return out


def _griffin_lim_block(mag: torch.Tensor, c: torch.Tensor, spec: MelSpec, n_iter: int,
                       momentum: float) -> torch.Tensor:
    """Fast Griffin-Lim on one block: (B, F, T) magnitude and initial spectrogram -> (B, T * hop).

    It works on (B, T, F) tensors with bins contiguous, the layout torch.stft computes in: the
    projections are then contiguous elementwise loops (with `mag` in its (B, F, T) layout they
    were strided over 513 bins, most of the time of an iteration), the FFTs run along the
    contiguous axis and overlap-add reshapes without a copy. Every value is computed by the
    same kernels as `stft(istft(mag * sgn(c)))`; tests/unit/test_vocoder_griffinlim.py holds
    it equal to that formulation."""
    import torch

    n_fft, hop = spec.n_fft, spec.hop_length
    t = mag.shape[-1]
    env = window_envelope(spec, t, mag.device, mag.dtype)  # once, not per iteration
    win = _full_window(spec, mag.device, mag.dtype)
    # (B, T, F, 2): each magnitude twice, against the (re, im) pairs of the phases; a real
    # product on contiguous tensors gives mag * sgn(c)'s values (sgn's imaginary part is 0)
    mag2 = mag.transpose(1, 2)[..., None].expand(*mag.shape[:1], t, mag.shape[1], 2).contiguous()

    def project(ph: torch.Tensor) -> torch.Tensor:
        """(B, T, F) unit phases -> (B, T * hop) waveform of magnitude mag (istft)."""
        x = torch.view_as_complex(torch.view_as_real(ph).mul_(mag2))
        frames = torch.fft.irfft(x, n=n_fft, dim=-1).mul_(win)  # (B, T, n_fft)
        y = _overlap_add(frames.transpose(1, 2), hop)  # its (T, hop) slabs are views of these frames
        return y[:, spec.pad : spec.pad + t * hop].div_(env)

    def analyse(y: torch.Tensor) -> torch.Tensor:
        """(B, T * hop) -> (B, T, F) STFT (torch.stft's framing, window product and transform)."""
        return torch.fft.rfft(_frame_padded(y, spec).unfold(-1, n_fft, hop) * win, dim=-1)

    ph = torch.sgn(c).transpose(1, 2).contiguous()  # the first phase in c's own layout, as before
    prev = None
    for _ in range(n_iter):
        # Project onto the target magnitude, then onto consistent spectrograms.
        est = analyse(project(ph))
        if prev is None or momentum == 0:
            c = est
        else:  # est + momentum * (est - prev), in place on (re, im) pairs: the same roundings
            c = torch.view_as_complex(torch.view_as_real(prev).neg_().add_(torch.view_as_real(est))
                                      .mul_(momentum).add_(torch.view_as_real(est)))
        prev = est
        ph = torch.sgn(c)
    return project(ph)


def mel_to_wav(mel, spec: MelSpec, config: GriffinLimConfig | None = None):
    """(B, n_mels, T) log-mel tensor -> (B, T * hop) waveform: mel inversion + Griffin-Lim.

    Deterministic: the random initial phase comes from a generator seeded with config.seed.
    A numpy (n_mels, T) mel gives a float32 numpy (T * hop,) waveform.
    """
    import torch

    cfg = config or GriffinLimConfig()
    if isinstance(mel, np.ndarray):
        with torch.no_grad():
            x = torch.from_numpy(np.ascontiguousarray(mel, dtype=np.float32))[None]
            return mel_to_wav(x, spec, cfg)[0].numpy().astype(np.float32)
    gen = torch.Generator().manual_seed(cfg.seed)
    mag = mel_to_linear(mel, spec, cfg.inversion, cfg.nnls_iters, cfg.floor_db)
    f0 = None
    if cfg.harmonics or cfg.init == "harmonic":  # the numpy pitch and sharpening, item by item (core/harmonics.py)
        from text2behaviour.core.harmonics import frame_f0, sharpen

        mags, mels = mag.detach().cpu().numpy(), mel.detach().cpu().numpy()
        f0 = [frame_f0(a.T, spec) for a in mags]
        if cfg.harmonics:
            mag = torch.stack([torch.from_numpy(sharpen(a.T, b, spec, f).T.copy()) for a, b, f in
                               zip(mags, mels, f0, strict=True)]).to(mag.device, mag.dtype)
    return griffin_lim(mag, spec, cfg.n_iter, cfg.momentum, cfg.init, gen, cfg.block, f0)


def spectral_convergence(target: torch.Tensor, estimate: torch.Tensor) -> torch.Tensor:
    """||S - S_hat||_F / ||S||_F per batch item, for (B, F, T) magnitudes -> (B,)."""
    import torch

    dims = tuple(range(1, target.dim()))
    return torch.linalg.vector_norm(target - estimate, dim=dims) / torch.linalg.vector_norm(
        target, dim=dims
    ).clamp_min(1e-12)
