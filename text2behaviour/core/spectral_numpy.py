"""Griffin-Lim in numpy: `mel_to_wav` of core/spectral.py without torch (the default vocoder path).

The same algorithm, framing and block plan as core/spectral.py (mel inversion by NNLS or the
pseudo-inverse, fast Griffin-Lim in blocks of `block` frames with exact context), computed on
time-major (T, F) arrays, bins contiguous, with numpy's float32 FFTs. The random initial phase
is torch.rand's draw from a generator seeded with config.seed (torch's CPU generator is
MT19937 with the reference seeding, and a float32 uniform is the low 24 bits of one 32-bit
output times 2^-24), so both paths start from the same phases and agree to float32 rounding
(tests/unit/test_spectral_numpy.py).
"""

from __future__ import annotations

import math

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.harmonics import frame_f0, harmonic_phase, sharpen
from text2behaviour.core.spectral import GriffinLimConfig, block_context, silence_threshold

__all__ = ["torch_uniform", "window", "window_envelope", "stft", "istft", "log_mel", "mel_to_linear", "griffin_lim",
           "griffin_lim_block", "active_spans", "mel_to_wav", "CHUNK", "SILENT_RUN"]

_TINY = np.float32(np.finfo(np.float32).tiny)


def torch_uniform(seed: int, n: int) -> np.ndarray:
    """The first n float32 values of torch.rand from torch.Generator().manual_seed(seed)."""
    raw = np.random.RandomState(seed & 0xFFFFFFFF).randint(0, 2**32, size=n, dtype=np.uint32)
    return (raw & np.uint32(0xFFFFFF)).astype(np.float32) * np.float32(2.0**-24)


def window(spec: MelSpec) -> np.ndarray:
    """(n_fft,) float32 periodic Hann(win_length), zero-padded to n_fft and centred (torch.stft's)."""
    n = spec.win_length
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    left = (spec.n_fft - n) // 2
    return np.pad(w, (left, spec.n_fft - n - left)).astype(np.float32)


def _overlap_add(frames: np.ndarray, hop: int) -> np.ndarray:
    """(T, n_fft) frames -> (n_fft + hop * (T - 1),) overlap-added signal."""
    t, n_fft = frames.shape
    if n_fft % hop == 0:
        r = n_fft // hop
        out = np.zeros((t + r - 1, hop), frames.dtype)
        slabs = frames.reshape(t, r, hop)
        for i in range(r):
            out[i : i + t] += slabs[:, i]
        return out.reshape(-1)
    out = np.zeros(n_fft + hop * (t - 1), frames.dtype)
    for i in range(t):
        out[i * hop : i * hop + n_fft] += frames[i]
    return out


def window_envelope(spec: MelSpec, t: int) -> np.ndarray:
    """(t * hop,) summed squared window, cut as istft cuts (core.spectral.window_envelope)."""
    w2 = window(spec) ** 2
    env = _overlap_add(np.broadcast_to(w2, (t, spec.n_fft)), spec.hop_length)
    return np.maximum(env[spec.pad : spec.pad + t * spec.hop_length], np.float32(1e-8))


def _frames(y: np.ndarray, spec: MelSpec) -> np.ndarray:
    """(samples,) -> (T, n_fft) frames of the padded signal (core.spectral._frame_padded's rule)."""
    if y.shape[0] < spec.min_samples:
        y = np.pad(y, (0, spec.min_samples - y.shape[0]))
    yp = np.pad(y, (spec.pad, spec.pad), mode="reflect")
    return np.lib.stride_tricks.sliding_window_view(yp, spec.n_fft)[:: spec.hop_length]


def stft(y: np.ndarray, spec: MelSpec) -> np.ndarray:
    """(samples,) float32 -> (T, n_fft // 2 + 1) complex STFT (core.spectral.stft, time-major)."""
    frames = _frames(np.asarray(y, np.float32), spec) * window(spec)
    return np.fft.rfft(frames, axis=-1, norm="forward") * np.float32(spec.n_fft)  # the fast path, see griffin_lim_block


def istft(z: np.ndarray, spec: MelSpec, envelope: np.ndarray | None = None) -> np.ndarray:
    """(T, F) complex STFT -> (T * hop,) least-squares overlap-add (core.spectral.istft)."""
    t, hop = z.shape[0], spec.hop_length
    frames = np.fft.irfft(z, n=spec.n_fft, axis=-1)
    frames *= window(spec)
    y = _overlap_add(frames, hop)[spec.pad : spec.pad + t * hop]
    return y / (window_envelope(spec, t) if envelope is None else envelope)


def log_mel(y: np.ndarray, spec: MelSpec) -> np.ndarray:
    """(samples,) waveform -> (n_mels, T) float32 natural-log mel: MelSpec.mel_numpy in numpy
    (magnitude sqrt(re^2 + im^2 + 1e-9) ** power, Slaney bank, log floored at log_floor)."""
    z = stft(y, spec)
    mag = np.sqrt(z.real * z.real + z.imag * z.imag + np.float32(1e-9))
    if spec.power != 1.0:
        mag = mag ** np.float32(spec.power)
    mel = spec.mel_basis() @ mag.T
    return np.log(np.maximum(mel, np.float32(spec.log_floor))).astype(np.float32, copy=False)


def mel_to_linear(mel: np.ndarray, spec: MelSpec, inversion: str = "nnls", nnls_iters: int = 8,
                  floor_db: float | None = None, dtype=np.float32) -> np.ndarray:
    """(n_mels, T) natural-log mel -> (T, F) float32 non-negative magnitude (core.spectral.mel_to_linear;
    floor_db: frames whose every bin is below silence_threshold(spec, floor_db) become 0).

    dtype float64 computes the products in double precision: BLAS rounds a frame's float32
    result differently depending on how many frames the product holds, which Griffin-Lim's
    iterations amplify, so the streaming vocoder (blocks of varying extent that must agree
    frame for frame) asks for it; the one-block offline path keeps float32 (half the time)."""
    basis = spec.mel_basis().astype(dtype)  # (n_mels, F)
    target = np.exp(np.asarray(mel, dtype)).T  # (T, n_mels)
    if inversion == "pinv":
        rtol = np.finfo(np.float32).eps * max(basis.shape)  # torch.linalg.pinv's default cut-off
        s = np.maximum(target @ np.linalg.pinv(basis.astype(np.float64), rtol=rtol).T.astype(dtype), 0)
    elif inversion == "nnls":
        num = target @ basis  # (T, F)
        s, den = np.ones_like(num), np.empty_like(num)
        for _ in range(nnls_iters + 1):  # Lee-Seung updates from S = 1, in place
            np.matmul(s @ basis.T, basis, out=den)
            np.maximum(den, dtype(1e-12), out=den)
            np.divide(num, den, out=den)
            s *= den
        s[:, basis.sum(0) <= 0] = 0
    else:
        raise InputError(f"griffinlim: inversion must be 'nnls' or 'pinv', got {inversion!r}")
    if spec.power != 1.0:
        s = np.maximum(s, 0) ** dtype(1.0 / spec.power)
    if floor_db is not None:
        s[s.max(axis=1) < silence_threshold(spec, floor_db)] = 0
    return s.astype(np.float32, copy=False)


CHUNK = 192  # frames per tile of griffin_lim_block (interleaved A/B on 2 184 frames: 128-384 within 3 %, 192 best)
SILENT_RUN = 16  # zero-magnitude frames in a row at which griffin_lim_block splits its work


def active_spans(mag: np.ndarray, reach: int, run: int = SILENT_RUN) -> list[tuple[int, int]]:
    """Frame ranges [a, b) of a (T, F) magnitude that hold all its nonzero frames, split at runs
    of at least `run` zero frames (none at the ends), each widened by up to `reach` zero frames
    on both sides; [] when every frame is zero."""
    idx = np.flatnonzero(mag.any(axis=1))
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > run) + 1
    starts, ends = idx[np.r_[0, cut]], idx[np.r_[cut - 1, idx.size - 1]] + 1
    t = mag.shape[0]
    return [(max(0, int(a) - reach), min(t, int(b) + reach)) for a, b in zip(starts, ends, strict=True)]


def griffin_lim_block(mag: np.ndarray, ph: np.ndarray, spec: MelSpec, n_iter: int, momentum: float,
                      chunk: int = CHUNK) -> np.ndarray:
    """Fast Griffin-Lim on one block: (T, F) magnitude and initial phases -> (T * hop,).

    Frames of zero magnitude (silence: mel_to_linear's floor_db) project to zero in every
    iteration, so they add nothing to the signal; a frame's samples meet only the frames up to
    r - 1 = n_fft / hop - 1 away, so across r - 1 zero frames nothing passes from one side to
    the other. The work is therefore split at runs of max(SILENT_RUN, 2 (r - 1)) or more zero
    frames and trimmed at the block's ends, each part computed with r - 1 zero frames either
    side, which hold its frames' tails; the zero frames between the parts are not computed.
    Where a part's window envelope or reflect padding differs from the whole block's (its first
    and last r - 1 frames' reach), its signal is 0 in both, and no nonzero frame reads it, so the
    result is bit-identical to computing the whole block (tests/unit/test_spectral_numpy.py)."""
    t, hop, n_fft = mag.shape[0], spec.hop_length, spec.n_fft
    if n_fft % hop or 2 * spec.pad != n_fft - hop:  # the tiled loop's framing, which the argument assumes
        return _griffin_lim_tiled(mag, ph, spec, n_iter, momentum, chunk)
    reach = n_fft // hop - 1
    spans = active_spans(mag, reach, max(SILENT_RUN, 2 * reach))
    if spans == [(0, t)]:
        return _griffin_lim_tiled(mag, ph, spec, n_iter, momentum, chunk)
    out = np.zeros(t * hop, np.float32)
    for a, b in spans:  # disjoint: the runs between them are at least 2 reach long
        out[a * hop : b * hop] = _griffin_lim_tiled(mag[a:b], ph[a:b], spec, n_iter, momentum, chunk)
    return out


def _griffin_lim_tiled(mag: np.ndarray, ph: np.ndarray, spec: MelSpec, n_iter: int, momentum: float,
                       chunk: int = CHUNK) -> np.ndarray:
    """Fast Griffin-Lim on one block, every frame computed: (T, F) magnitude and initial phases -> (T * hop,).

    Each iteration: project onto the target magnitude (c * mag / |c|, torch.sgn's phase with 0
    where c is 0), istft, stft, momentum; the analysis FFT with norm="forward" (the spectrum /
    n_fft): numpy's pocketfft is several times slower on its unscaled path, and neither the phase
    nor the linear momentum step depends on that scale. Every pass runs over equal tiles of about `chunk`
    frames, so that a tile goes through all its steps while it is in cache (whole-block arrays of
    2 000 frames are 4-9 MB each, and one pass over each per step was memory-bound): the
    projection, irfft and window of a tile, then its overlap-add (each output hop summed in the
    same order as _overlap_add, from the tile's frames and the three before it) and envelope
    division, written into one buffer that is the reflect-padded istft; then per tile the
    windowed frames of that buffer, rfft and momentum. The same operations on the same values as
    _griffin_lim_block_plain: bit-identical (tests/unit/test_spectral_numpy.py)."""
    t, hop, n_fft, pad = mag.shape[0], spec.hop_length, spec.n_fft, spec.pad
    r = n_fft // hop
    if n_fft % hop or r < 2 or 2 * pad != n_fft - hop or t * hop <= pad or chunk < r:
        return _griffin_lim_block_plain(mag, ph, spec, n_iter, momentum)
    n_sig, m = t * hop, np.float32(momentum)
    c = max(r, -(-t // max(1, round(t / chunk))))  # equal tiles of about `chunk` frames: no short last one
    env, win = window_envelope(spec, t), window(spec)
    buf = np.empty(n_sig + 2 * pad, np.float32)  # overlap-add of all frames = the istft, reflect-padded
    hops = buf.reshape(t + r - 1, hop)
    analysis = np.lib.stride_tricks.sliding_window_view(buf, n_fft)[::hop]  # (T, n_fft) frames of buf
    fr = np.zeros((c + r - 1, n_fft), np.float32)  # a tile's frames after the last r - 1 of the tile before
    parts = fr.reshape(c + r - 1, r, hop)
    scale, proj = np.empty((c, mag.shape[1]), np.float32), np.empty((c, mag.shape[1]), np.complex64)
    cur, other = np.array(ph, np.complex64, order="C"), np.empty(mag.shape, np.complex64)

    def overlap_add(k: int, n: int) -> None:
        """Output hops [k, k + n) from fr (row j = frame k - r + 1 + j), divided by the envelope."""
        out = hops[k : k + n]
        np.add(parts[r - 1 : r - 1 + n, 0], parts[r - 2 : r - 2 + n, 1], out=out)
        for i in range(2, r):
            out += parts[r - 1 - i : r - 1 - i + n, i]
        lo, hi = max(k * hop, pad), min((k + n) * hop, pad + n_sig)
        if hi > lo:
            buf[lo:hi] /= env[lo - pad : hi - pad]
        fr[: r - 1] = fr[n : n + r - 1]

    def istft(z: np.ndarray) -> None:
        """buf = the reflect-padded istft of z's phases with magnitude mag."""
        fr[: r - 1] = 0
        for a in range(0, t, c):
            n = min(c, t - a)
            s = scale[:n]
            np.abs(z[a : a + n], out=s)
            s += _TINY  # = max(|z|, tiny) unless 0 < |z| < 2^-102
            np.divide(mag[a : a + n], s, out=s)
            np.multiply(z[a : a + n], s, out=proj[:n])
            frames = fr[r - 1 : r - 1 + n]
            np.fft.irfft(proj[:n], n=n_fft, axis=-1, out=frames)
            frames *= win
            overlap_add(a, n)
        fr[r - 1 : 2 * (r - 1)] = 0
        overlap_add(t, r - 1)
        buf[:pad] = buf[2 * pad : pad : -1]  # np.pad's "reflect" (n_sig > pad)
        buf[pad + n_sig :] = buf[pad + n_sig - 2 : n_sig - 2 : -1]

    for it in range(n_iter):
        istft(cur)
        est = cur  # istft is done with cur's buffer
        for a in range(0, t, c):
            n = min(c, t - a)
            frames, e = fr[:n], est[a : a + n]
            np.multiply(analysis[a : a + n], win, out=frames)
            np.fft.rfft(frames, axis=-1, norm="forward", out=e)
            p = other[a : a + n]
            if it == 0 or momentum == 0:
                np.copyto(p, e)
            else:  # est + momentum * (est - prev), into prev's buffer
                np.subtract(e, p, out=p)
                p *= m
                p += e
        cur, other = other, est
    istft(cur)
    return buf[pad : pad + n_sig].copy()


def _griffin_lim_block_plain(mag: np.ndarray, ph: np.ndarray, spec: MelSpec, n_iter: int,
                             momentum: float) -> np.ndarray:
    """griffin_lim_block's steps on whole-block arrays, for any framing (the tiled loop needs
    hop | n_fft): the reference the tiled loop is tested bit-identical to."""
    t, hop, n_fft = mag.shape[0], spec.hop_length, spec.n_fft
    env, win = window_envelope(spec, t), window(spec)
    m = np.float32(momentum)
    frames = np.empty((t, n_fft), np.float32)
    scale = np.empty(mag.shape, np.float32)
    cur, spare = np.array(ph, np.complex64, order="C"), np.empty(mag.shape, np.complex64)  # + prev: 3 spectra

    def project(c: np.ndarray) -> np.ndarray:
        """(T, F) spectrum (overwritten) -> waveform with its phases and magnitude mag (istft)."""
        np.abs(c, out=scale)
        np.add(scale, _TINY, out=scale)  # = max(|c|, tiny) unless 0 < |c| < 2^-102
        np.divide(mag, scale, out=scale)
        np.multiply(c, scale, out=c)  # a real factor: the same values as scaling (re, im) each
        np.fft.irfft(c, n=n_fft, axis=-1, out=frames)
        np.multiply(frames, win, out=frames)
        y = _overlap_add(frames, hop)[spec.pad : spec.pad + t * hop]
        y /= env
        return y

    prev = None
    for _ in range(n_iter):
        np.multiply(_frames(project(cur), spec), win, out=frames)
        est = cur  # project is done with cur's buffer
        np.fft.rfft(frames, axis=-1, norm="forward", out=est)
        if prev is None or momentum == 0:
            cur = spare if prev is None else prev
            np.copyto(cur, est)
        else:  # est + momentum * (est - prev), into prev's buffer
            cur = np.subtract(est, prev, out=prev)
            cur *= m
            cur += est
        prev = est
    return project(cur)


def griffin_lim(mag: np.ndarray, spec: MelSpec, n_iter: int = 32, momentum: float = 0.99, init: str = "random",
                seed: int = 0, block: int | None = 2048, f0: np.ndarray | None = None) -> np.ndarray:
    """(T, F) target magnitude -> (T * hop,) float32 waveform (core.spectral.griffin_lim: blocks
    of `block` frames with block_context frames of context each side, no seam)."""
    if block is not None and block < 1:
        raise InputError(f"griffinlim: block must be positive, got {block}")
    t, f = mag.shape
    if init in ("random", "harmonic"):  # one (F, T) draw for the whole signal, as torch.rand(mag.shape) there
        ang = torch_uniform(seed, f * t).reshape(f, t).T * np.float32(2 * math.pi)
        if init == "harmonic":  # voiced frames: harmonics running on from frame to frame (f0: Hz, NaN unvoiced)
            ang = harmonic_phase(ang, frame_f0(mag, spec) if f0 is None else f0, spec)
        c0 = np.ascontiguousarray(np.cos(ang) + 1j * np.sin(ang), dtype=np.complex64)
    else:
        c0 = np.ones((t, f), np.complex64)
    if block is None or t <= block:
        return griffin_lim_block(mag, c0, spec, n_iter, momentum)
    ctx, hop = block_context(spec, n_iter), spec.hop_length
    out = np.empty(t * hop, np.float32)
    for s in range(0, t, block):
        e = min(s + block, t)
        a, b = max(0, s - ctx), min(t, e + ctx)
        y = griffin_lim_block(mag[a:b], c0[a:b], spec, n_iter, momentum)
        out[s * hop : e * hop] = y[(s - a) * hop : (e - a) * hop]
    return out


def mel_to_wav(mel: np.ndarray, spec: MelSpec, config: GriffinLimConfig | None = None) -> np.ndarray:
    """(n_mels, T) log-mel -> (T * hop,) float32 waveform: core.spectral.mel_to_wav in numpy."""
    cfg = config or GriffinLimConfig()
    mag = mel_to_linear(mel, spec, cfg.inversion, cfg.nnls_iters, cfg.floor_db)
    f0 = frame_f0(mag, spec) if cfg.harmonics or cfg.init == "harmonic" else None
    if cfg.harmonics:
        mag = sharpen(mag, mel, spec, f0)
    return griffin_lim(mag, spec, cfg.n_iter, cfg.momentum, cfg.init, cfg.seed, cfg.block, f0).astype(np.float32)
