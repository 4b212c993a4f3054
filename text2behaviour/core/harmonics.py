"""Harmonic sharpening of a mel's linear magnitude before Griffin-Lim (issue 29).

A TTS trained by regression predicts a mel whose harmonics are smoothed (its harmonic-to-valley
contrast is about 0.75 of the teacher's), and Griffin-Lim turns the smoothed spectrum into a
buzz. The mel still says where the voice's pitch is, so the magnitude can be given its
harmonics back:

1. pitch: each frame's F0 by a harmonic sieve over the magnitude (log magnitude at k * f0 minus
   the mean of the valleys at (k +- 1/2) f0, averaged over the harmonics below SIEVE_HZ, for
   F0_CANDIDATES); the lowest candidate within KEEP of the best score is taken (a candidate at
   2 or 3 times the pitch scores as well as the pitch itself), voiced when the best score
   exceeds VOICED_SCORE and a neighbouring frame's pick lies within CONTINUITY (the chance peaks
   of a noise spectrum give a new pitch every frame); a median over 3 frames removes
   single-frame jumps;
2. comb: a voiced frame's magnitude is multiplied by (1 - a(f)) * sum_k g(f - k f0) + a(f), g a
   Gaussian of COMB_SIGMA_BINS bins and a(f) the aperiodic share, rising from 0.05 below 1 kHz to
   0.9 at 7 kHz;
3. level: the comb moves energy between bands, so each band is scaled back to the mel's, the
   band ratios smoothed over RATIO_SIGMA_BANDS bands (a ratio matched band by band would
   flatten the comb again where a band is narrower than a harmonic's spacing).

Each frame depends only on the frames within two of it (the continuity and the median), so
blocks with context agree with the whole signal. Frames with no harmonic structure (80-band
mels, unvoiced sounds, silence) come out unchanged. `harmonic_phase` (Griffin-Lim's init
"harmonic") starts the phase retrieval from harmonics that run on from frame to frame; that
phase is integrated from the first frame, so it is for a whole signal (offline), not for blocks
that must agree. Measured in docs/vocoder.md ("Harmonic sharpening").
"""

from __future__ import annotations

import functools

import numpy as np

from text2behaviour.core.features import MelSpec
from text2behaviour.core.filters import gaussian_smooth

__all__ = ["frame_f0", "sharpen", "harmonic_phase", "F0_CANDIDATES"]

F0_CANDIDATES = np.geomspace(60.0, 400.0, 192)
SIEVE_HZ = 2500.0  # harmonics the sieve sums (resolved by a 256-band mel)
KEEP = 0.85  # the lowest candidate scoring at least this share of the best is the pitch
VOICED_SCORE = 0.35  # mean peak-to-valley contrast, natural-log magnitude units
CONTINUITY = 0.05  # natural-log F0: a neighbour frame's pick within 5 %
COMB_SIGMA_BINS = 1.2
APERIODIC = (0.05, 0.9, 1000.0, 7000.0)  # share below f_lo, share above f_hi, f_lo, f_hi (Hz)
RATIO_SIGMA_BANDS = 2.0
LEVEL_ITERS = 2


@functools.lru_cache(maxsize=8)
def _sieve_weights(sample_rate: int, n_fft: int, width: int) -> np.ndarray:
    """(width, candidates) float64: the sieve score of every candidate is log magnitude @ this (a
    linear functional: the mean of the peaks at k f0, k = 1..K, minus the mean of the valleys on
    either side, each read by linear interpolation between bins)."""
    bin_hz = sample_rate / n_fft
    w = np.zeros((width, len(F0_CANDIDATES)))
    for c, f0 in enumerate(F0_CANDIDATES):
        k = np.arange(1, int(min(SIEVE_HZ, sample_rate / 2 - f0) / f0) + 1)
        valley = np.r_[k - 0.5, k[-1] + 0.5]  # (k - 1/2) f0 for k = 1..K+1: each inner one between two peaks
        vw = np.r_[0.5, np.ones(len(k) - 1), 0.5]
        for at, weight in ((k, np.ones(len(k))), (valley, -vw)):
            b = at * f0 / bin_hz
            i0 = np.clip(np.floor(b).astype(np.int64), 0, width - 2)
            fr = b - i0
            np.add.at(w[:, c], i0, weight * (1 - fr) / len(k))
            np.add.at(w[:, c], i0 + 1, weight * fr / len(k))
    return w


def frame_f0(mag: np.ndarray, spec: MelSpec) -> np.ndarray:
    """(T, F) linear magnitude -> (T,) F0 in Hz of each frame, NaN where unvoiced (module docstring)."""
    t = mag.shape[0]
    if t == 0:
        return np.zeros(0)
    width = min(mag.shape[1], int(SIEVE_HZ * 1.5 * spec.n_fft / spec.sample_rate) + 3)  # the bins it reads
    score = np.log(np.asarray(mag[:, :width], np.float64) + 1e-6) @ _sieve_weights(spec.sample_rate, spec.n_fft,
                                                                                   width)
    best = score.max(axis=1)
    pick = np.log(F0_CANDIDATES[np.argmax(score >= KEEP * best[:, None], axis=1)])  # the lowest near the best
    # a pitch is a pitch only if a neighbour frame has it too (noise's chance peaks give a new one each frame)
    near = np.zeros(t, bool)
    near[1:] |= np.abs(pick[1:] - pick[:-1]) < CONTINUITY
    near[:-1] |= np.abs(pick[:-1] - pick[1:]) < CONTINUITY
    lf = np.where((best > VOICED_SCORE) & near & (mag.max(axis=1) > 0), pick, 0.0)
    padded = np.concatenate([lf[:1], lf, lf[-1:]])
    med = np.median(np.stack([padded[:-2], padded[1:-1], padded[2:]]), axis=0)
    return np.where((lf > 0) & (med > 0), np.exp(med), np.nan)


def sharpen(mag: np.ndarray, mel: np.ndarray, spec: MelSpec, f0: np.ndarray | None = None) -> np.ndarray:
    """(T, F) magnitude of the (n_mels, T) natural-log mel -> (T, F) magnitude (float32, or float64
    for a float64 magnitude) with the voiced frames' harmonics at f0 (Hz per frame, NaN unvoiced;
    default frame_f0), each band's level the mel's (module docstring). Unvoiced frames are
    returned unchanged."""
    x = np.asarray(mag, np.float32)
    f0 = frame_f0(x, spec) if f0 is None else np.asarray(f0, np.float64)
    v = np.flatnonzero(np.isfinite(f0))
    out = np.array(mag, np.result_type(mag, np.float32), copy=True)  # float64 stays float64 (streaming)
    if not len(v):
        return out
    bin_hz = spec.sample_rate / spec.n_fft
    freqs = np.arange(x.shape[1]) * bin_hz
    lo, hi, f_lo, f_hi = APERIODIC
    ap = lo + (hi - lo) * np.clip((freqs - f_lo) / (f_hi - f_lo), 0, 1)
    fv = f0[v][:, None]
    d = freqs[None, :] - np.maximum(np.round(freqs[None, :] / fv), 1) * fv  # to the nearest harmonic
    sig = COMB_SIGMA_BINS * bin_hz
    y = x[v] * ((1 - ap) * np.exp(-d * d / (2 * sig * sig)) + ap).astype(np.float32)
    basis = spec.mel_basis().astype(np.float32)  # (n_mels, F); float32 products (float64: 2x the time)
    target = np.exp(np.asarray(mel, np.float32)[:, v]).T  # (V, n_mels)
    weight = basis.sum(axis=0)
    weight[weight <= 0] = 1.0
    p = float(spec.power)  # the mel sums magnitude ** power
    for _ in range(LEVEL_ITERS):
        ratio = np.log(np.maximum(target / np.maximum((y ** p if p != 1 else y) @ basis.T, 1e-12), 1e-12)) / p
        ratio = np.exp(gaussian_smooth(ratio, RATIO_SIGMA_BANDS, axis=1)).astype(np.float32)  # over bands
        y *= (ratio @ basis) / weight
    out[v] = y
    return out


def harmonic_phase(phase: np.ndarray, f0: np.ndarray, spec: MelSpec) -> np.ndarray:
    """(T, F) initial phases for Griffin-Lim (radians; the random init) -> the same with each voiced
    frame's bins given the phase of their nearest harmonic k: k Phi(t) - pi j, Phi the fundamental's
    phase integrated over the frames from the first (2 pi f0 hop / sr per voiced frame) and pi j
    the Hann window's alternation from bin to bin. Griffin-Lim then starts from a signal whose
    harmonics already run continuously from frame to frame instead of from random phases."""
    out = np.array(phase, copy=True)  # its dtype kept: unvoiced frames exactly the random init
    f = np.where(np.isfinite(f0), f0, 0.0)[: out.shape[0]]
    v = np.flatnonzero(f > 0)
    if not len(v):
        return out
    fund = np.cumsum(2 * np.pi * f * spec.hop_length / spec.sample_rate)
    bins = np.arange(out.shape[1])
    k = np.maximum(np.round(bins[None, :] * (spec.sample_rate / spec.n_fft) / f[v, None]), 1)
    out[v] = np.mod(k * fund[v, None] - np.pi * bins[None, :], 2 * np.pi)
    return out
