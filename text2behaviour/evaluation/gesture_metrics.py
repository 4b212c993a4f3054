"""Gesture metrics on 3-D joint positions (GENEA numerical-evaluation conventions).

Positions are (frames, J, 3) in skeleton units (usually cm) at `fps` frames per second.

- acceleration  |x_{t+1} - 2 x_t + x_{t-1}| * fps^2          (units/s^2), mean over frames
- jerk          |x_{t+2} - 3 x_{t+1} + 3 x_t - x_{t-1}| * fps^3 (units/s^3), mean over frames
- joint speed   |x_t - x_{t-1}| (units per frame, GENEA 2020) or * fps (units/s); histograms
  with a fixed bin width (default 0.05 units/frame, as GENEA 2020) from 0, normalised to sum 1
- Hellinger distance  H(p, q) = sqrt(1 - sum_i sqrt(p_i q_i)), 0 for identical histograms, 1 for
  disjoint support
- diversity     mean over pairs of samples of the mean (over frames and joints) Euclidean
  distance between their positions: how different N samples for one input are (units)
- style adherence  per control: requested vs realised values over clips (Pearson r, slope,
  mean absolute error)
"""

from __future__ import annotations

import itertools
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError, MotionError

__all__ = ["Clip", "load_clips", "resample_positions", "acceleration", "jerk", "joint_speeds",
           "speed_histogram", "hand_peak_velocities", "hellinger", "diversity", "sample_groups", "adherence",
           "GENEA2020_BIN_WIDTH"]

GENEA2020_BIN_WIDTH = 0.05  # units per frame


@dataclass
class Clip:
    """One BVH file read for evaluation. positions (frames, J, 3) at fps; sidecar: NAME.json or {}."""

    name: str
    path: Path
    positions: np.ndarray
    fps: float
    joints: list[str]
    bvh: Any = None
    sidecar: dict = field(default_factory=dict)


def resample_positions(pos: np.ndarray, fps: float, target_fps: float) -> np.ndarray:
    """(T, J, 3) at fps -> (round(T * target/fps), J, 3) by linear interpolation in time."""
    pos = np.asarray(pos, dtype=np.float64)
    if abs(fps - target_fps) < 1e-9 or len(pos) < 2:
        return pos
    n = max(1, int(round(len(pos) * target_fps / fps)))
    src = np.arange(n) * fps / target_fps
    src = np.clip(src, 0, len(pos) - 1)
    lo = np.floor(src).astype(int)
    hi = np.minimum(lo + 1, len(pos) - 1)
    w = (src - lo)[:, None, None]
    return pos[lo] * (1 - w) + pos[hi] * w


def load_clips(folder: str | os.PathLike, fps: float | None = None, keep_bvh: bool = False) -> list[Clip]:
    """Every *.bvh under `folder` (sorted, recursive), positions resampled to `fps` when given."""
    from text2behaviour.gesture.bvh import read_bvh

    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: motion folder not found")
    files = sorted(root.rglob("*.bvh"))
    if not files:
        raise InputError(f"{root}: no .bvh files found")
    clips = []
    for p in files:
        b = read_bvh(p)
        pos = b.positions()
        f = b.fps
        if fps is not None:
            pos, f = resample_positions(pos, b.fps, fps), float(fps)
        side = p.with_suffix(".json")
        meta = {}
        if side.is_file():
            try:
                meta = json.loads(side.read_text(encoding="utf-8"))
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise InputError(f"{side}: not a JSON file") from None
        clips.append(Clip(p.stem, p, pos, f, list(b.skeleton.names), b if keep_bvh else None, meta))
    names = clips[0].joints
    for c in clips[1:]:
        if c.joints != names:
            raise MotionError(f"{c.path}: skeleton differs from {clips[0].path.name} (joint names)")
    return clips


def _check(pos: np.ndarray, need: int, what: str) -> np.ndarray:
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3:
        raise MotionError(f"{what}: positions must be (frames, joints, 3), got {pos.shape}")
    if len(pos) < need:
        raise MotionError(f"{what} needs at least {need} frames, got {len(pos)}")
    return pos


def acceleration(pos: np.ndarray, fps: float) -> np.ndarray:
    """(J,) mean acceleration magnitude per joint, units/s^2 (second differences * fps^2)."""
    p = _check(pos, 3, "acceleration")
    a = p[2:] - 2 * p[1:-1] + p[:-2]
    return np.linalg.norm(a, axis=-1).mean(0) * fps**2


def jerk(pos: np.ndarray, fps: float) -> np.ndarray:
    """(J,) mean jerk magnitude per joint, units/s^3 (third differences * fps^3)."""
    p = _check(pos, 4, "jerk")
    j = p[3:] - 3 * p[2:-1] + 3 * p[1:-2] - p[:-3]
    return np.linalg.norm(j, axis=-1).mean(0) * fps**3


def joint_speeds(pos: np.ndarray, fps: float | None = None) -> np.ndarray:
    """(T-1, J) speeds: |x_t - x_{t-1}| in units per frame, or units/s when fps is given."""
    p = _check(pos, 2, "speed")
    v = np.linalg.norm(np.diff(p, axis=0), axis=-1)
    return v * fps if fps is not None else v


def hand_peak_velocities(clips: list[np.ndarray], fps: float, hands: tuple[int, int]) -> np.ndarray:
    """Per clip (each (T, J, 3)), the largest speed of either hand joint (units/s): how fast the
    strokes of each of N samples get (the seed's 'hand peak velocities')."""
    return np.array([float(joint_speeds(_check(c, 2, "peak velocity")[:, list(hands)], fps).max()) for c in clips])


def speed_histogram(speeds: np.ndarray, bin_width: float = GENEA2020_BIN_WIDTH,
                    max_speed: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Normalised histogram (sums to 1) of speeds with bins [k w, (k+1) w) from 0 up to
    max_speed (default: the largest speed). Speeds >= max_speed land in the last bin.
    Returns (probabilities (B,), edges (B+1,))."""
    if bin_width <= 0:
        raise InputError(f"bin width must be positive, got {bin_width}")
    s = np.asarray(speeds, dtype=np.float64).ravel()
    if s.size == 0:
        raise MotionError("speed histogram of no frames")
    top = float(s.max()) if max_speed is None else float(max_speed)
    nb = max(1, int(np.floor(top / bin_width)) + 1)
    idx = np.minimum((s / bin_width).astype(np.int64), nb - 1)
    h = np.bincount(idx, minlength=nb).astype(np.float64)
    return h / h.sum(), np.arange(nb + 1) * bin_width


def hellinger(p: np.ndarray, q: np.ndarray) -> float:
    """Hellinger distance between two histograms (each normalised here; the shorter is
    zero-padded to the longer). 0 for identical, 1 for disjoint distributions."""
    p = np.asarray(p, dtype=np.float64).ravel()
    q = np.asarray(q, dtype=np.float64).ravel()
    n = max(p.size, q.size)
    p, q = np.pad(p, (0, n - p.size)), np.pad(q, (0, n - q.size))
    if p.sum() <= 0 or q.sum() <= 0 or (p < 0).any() or (q < 0).any():
        raise InputError("Hellinger distance needs two non-negative, non-empty histograms")
    p, q = p / p.sum(), q / q.sum()
    # sqrt(1 - sum sqrt(pq)) written as (1/sqrt2) |sqrt p - sqrt q|: no cancellation, exactly 0 for p == q
    return float(min(1.0, np.sqrt(0.5 * np.square(np.sqrt(p) - np.sqrt(q)).sum())))


def diversity(samples: list[np.ndarray]) -> float:
    """Mean over pairs of the mean per-frame, per-joint Euclidean distance between samples
    (each (T, J, 3); cut to the shortest). 0 when all samples are equal."""
    if len(samples) < 2:
        raise InputError("diversity needs at least 2 samples for one input")
    t = min(len(s) for s in samples)
    xs = [np.asarray(s, dtype=np.float64)[:t] for s in samples]
    d = [np.linalg.norm(a - b, axis=-1).mean() for a, b in itertools.combinations(xs, 2)]
    return float(np.mean(d))


_SAMPLE_RE = re.compile(r"^(.*)_(\d+)$")


def sample_groups(names: list[str]) -> dict[str, list[int]]:
    """Group clip names into samples of one input: NAME, NAME_2, NAME_3 ... (t2b synth
    --samples) -> {NAME: [indices]}; only groups with 2 or more members."""
    present = set(names)
    groups: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        m = _SAMPLE_RE.match(n)
        base = m.group(1) if m and m.group(1) in present and int(m.group(2)) >= 2 else n
        groups.setdefault(base, []).append(i)
    return {k: v for k, v in groups.items() if len(v) >= 2}


def adherence(requested: np.ndarray, realised: np.ndarray) -> dict[str, float]:
    """Requested vs realised values of one control over clips: Pearson r (nan when either is
    constant), least-squares slope of realised on requested, mean absolute error, count."""
    x = np.asarray(requested, dtype=np.float64)
    y = np.asarray(realised, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise InputError(f"adherence: requested {x.shape} and realised {y.shape} must be equal 1-D")
    out = {"n": int(x.size), "mae": float(np.abs(x - y).mean()) if x.size else float("nan")}
    if x.size >= 2 and x.std() > 0 and y.std() > 0:
        out["pearson_r"] = float(np.corrcoef(x, y)[0, 1])
    else:
        out["pearson_r"] = float("nan")
    out["slope"] = float(np.polyfit(x, y, 1)[0]) if x.size >= 2 and x.std() > 0 else float("nan")
    return out
