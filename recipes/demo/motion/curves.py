"""Smooth curves of time: minimum-jerk keyframe interpolation, bumps and band-limited noise.

Every curve is a continuous function of time (seconds), so the same plan sampled at 20 or 60
fps gives the same motion. Minimum-jerk (quintic) segments start and end with zero velocity and
acceleration: positions are C2 and jerk is bounded by 60 * |step| / duration^3.
"""

from __future__ import annotations

import numpy as np

__all__ = ["min_jerk", "Keyframes", "bumps", "SmoothNoise"]


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Quintic ease 10s^3 - 15s^4 + 6s^5 of s clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class Keyframes:
    """A D-dimensional curve held constant between minimum-jerk moves.

    `move(t0, t1, value)`: hold the current value until t0, then move to `value`, arriving at t1.
    A move that would start before the previous one ended starts when it ends (and is dropped
    when no time of at least `min_dur` seconds is left for it). A move whose peak speed would
    exceed `v_max` (units per second) stops short, at the point reachable at that peak speed.
    """

    def __init__(self, start: np.ndarray, min_dur: float = 0.12, v_max: float = np.inf) -> None:
        self.times: list[float] = [0.0]
        self.values: list[np.ndarray] = [np.asarray(start, dtype=np.float64)]
        self.min_dur = min_dur
        self.v_max = v_max

    @property
    def end_time(self) -> float:
        return self.times[-1]

    @property
    def current(self) -> np.ndarray:
        return self.values[-1]

    def move(self, t0: float, t1: float, value: np.ndarray) -> bool:
        t0 = max(t0, self.times[-1])
        if t1 - t0 < self.min_dur:
            return False
        value = np.asarray(value, dtype=np.float64)
        step = value - self.values[-1]
        peak = 1.875 * float(np.linalg.norm(step)) / (t1 - t0)  # peak speed of a min-jerk move
        if peak > self.v_max:  # too fast for the time left: go part of the way
            value = self.values[-1] + step * (self.v_max / peak)
        if t0 > self.times[-1]:
            self.times.append(t0)
            self.values.append(self.values[-1])
        self.times.append(t1)
        self.values.append(value)
        return True

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """(N,) times in s -> (N, D) values."""
        t = np.asarray(t, dtype=np.float64)
        kt = np.asarray(self.times)
        kv = np.stack(self.values)
        i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 1)
        j = np.minimum(i + 1, len(kt) - 1)
        span = np.where(j > i, kt[j] - kt[i], 1.0)
        w = min_jerk((t - kt[i]) / span)
        w = np.where(j > i, w, 0.0)
        return kv[i] + (kv[j] - kv[i]) * w[:, None]


def bumps(t: np.ndarray, centres, amps, rise: float, fall: float) -> np.ndarray:
    """Sum of asymmetric minimum-jerk bumps: 0 -> amp over `rise` s ending at the centre, back
    to 0 over `fall` s. (N,) times -> (N,)."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(t)
    for c, a in zip(centres, amps, strict=True):
        up = min_jerk((t - (c - rise)) / rise)
        down = 1.0 - min_jerk((t - c) / fall)
        out += a * np.where(t < c, up, down)
    return out


class SmoothNoise:
    """Band-limited noise: a sum of sinusoids with random frequencies in [f_lo, f_hi] Hz and
    random phases, scaled to unit RMS. Deterministic in `rng`; (N,) times -> (N, dims)."""

    def __init__(self, rng: np.random.Generator, dims: int, f_lo: float, f_hi: float, n: int = 5) -> None:
        self.f = rng.uniform(f_lo, f_hi, (n, dims))
        self.ph = rng.uniform(0.0, 2 * np.pi, (n, dims))
        self.a = rng.uniform(0.5, 1.0, (n, dims))
        self.a /= np.sqrt((self.a**2).sum(0, keepdims=True) / 2.0)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None, None]
        return (self.a * np.sin(2 * np.pi * self.f * t + self.ph)).sum(1)
