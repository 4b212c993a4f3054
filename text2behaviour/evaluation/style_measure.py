"""An independent measurement of the four style quantities from joint positions.

This does not use `text2behaviour.gesture.style` (the code that made the model's training
inputs), so a model cannot look good by sharing a bug with it. Positions are the (frames, J, 3)
joint positions of a BVH (forward kinematics of the file, `BVH.positions()`), Y up. The body
frame comes from positions only: origin at the hips joint, lateral axis = the horizontal
direction from the right to the left hip (upper-leg) joint, so no root rotation is read.

Per frame, averaged over a centred window (4 s by default; at the clip ends over the frames
that exist):

- height:   mean over both hands of (hand Y - hips Y)
- speed:    mean over both hands of |body-frame hand velocity|
- radius:   mean over both hands of the horizontal distance from the hips' vertical axis
- symmetry: sum <v_L, M v_R> / sqrt(sum |v_L|^2 sum |v_R|^2) over the window, M negating the
            lateral component (1: mirror images, 0: unrelated or one hand still)

Also: hand speed (cm/s) and hand jerk magnitude (cm/s^3) per frame, for quality checks.
"""

from __future__ import annotations

import re

import numpy as np

from text2behaviour.core.errors import MotionError

__all__ = ["NAMES", "joint_index", "body_frame", "measure", "hand_kinematics", "window_mean", "Quantiles",
           "reference_clips"]

NAMES = ("height", "speed", "radius", "symmetry")


def joint_index(names: list[str], side: str, part: str) -> int:
    """Index of e.g. ('left', 'hand') in names: 'LeftHand', 'l_hand', 'left_wrist' ..."""
    words = {"hand": r"(hand|wrist)", "hip": r"(up_?leg|thigh|hip)"}[part]
    s = side[0]
    for pat in (rf"^{side}_?{words}$", rf"^{s}_?{words}$", rf"{side}.*{words}$"):
        for i, n in enumerate(names):
            if re.search(pat, n, re.I) and not re.search(r"thumb|index|middle|ring|pinky|finger|_end", n, re.I):
                return i
    raise MotionError(f"no {side} {part} joint among: {', '.join(names)}")


def body_frame(pos: np.ndarray, names: list[str]) -> np.ndarray:
    """(T, J, 3) world positions -> (T, 2, 3) left/right hand positions in the body frame
    (x lateral to the left, y up, z forward), origin at the root joint."""
    pos = np.asarray(pos, dtype=np.float64)
    li, ri = joint_index(names, "left", "hand"), joint_index(names, "right", "hand")
    lh, rh = joint_index(names, "left", "hip"), joint_index(names, "right", "hip")
    lat = pos[:, lh] - pos[:, rh]
    lat[:, 1] = 0.0
    lat /= np.maximum(np.linalg.norm(lat, axis=-1, keepdims=True), 1e-9)
    up = np.broadcast_to(np.array([0.0, 1.0, 0.0]), lat.shape)
    fwd = np.cross(lat, up)  # left x up = forward for a Y-up, +X-left character facing +Z
    rel = pos[:, [li, ri]] - pos[:, :1]
    return np.stack([np.einsum("tk,thk->th", a, rel) for a in (lat, up, fwd)], axis=-1)


def window_mean(x: np.ndarray, width: int) -> np.ndarray:
    """Centred running mean over `width` frames along axis 0 (shorter at the ends)."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    out = np.empty_like(x)
    lo_off, hi_off = (width - 1) // 2, width // 2
    for t in range(n):
        out[t] = x[max(0, t - lo_off): min(n, t + hi_off + 1)].mean(0)
    return out


def measure(pos: np.ndarray, names: list[str], fps: float, window_s: float = 4.0) -> np.ndarray:
    """(T, 4) height, speed, radius, symmetry per frame (see module docstring)."""
    h = body_frame(pos, names)
    if len(h) < 2:
        raise MotionError(f"need at least 2 frames to measure style, got {len(h)}")
    v = np.gradient(h, axis=0) * fps  # central differences (style.py uses backward ones)
    w = max(1, int(round(window_s * fps)))
    height = h[:, :, 1].mean(1)
    speed = np.linalg.norm(v, axis=-1).mean(1)
    radius = np.hypot(h[:, :, 0], h[:, :, 2]).mean(1)
    vr = v[:, 1] * np.array([-1.0, 1.0, 1.0])
    vl = v[:, 0]
    num = window_mean((vl * vr).sum(-1), w)
    den = np.sqrt(window_mean((vl * vl).sum(-1), w) * window_mean((vr * vr).sum(-1), w))
    sym = num / np.maximum(den, 1e-9)
    return np.stack([window_mean(height, w), window_mean(speed, w), window_mean(radius, w), sym], -1)


def hand_kinematics(pos: np.ndarray, names: list[str], fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame hand speed (T-1, 2) in cm/s and jerk magnitude (T-3, 2) in cm/s^3."""
    h = body_frame(pos, names)
    speed = np.linalg.norm(np.diff(h, axis=0), axis=-1) * fps
    jerk = np.linalg.norm(np.diff(h, 3, axis=0), axis=-1) * fps**3
    return speed, jerk


class Quantiles:
    """Empirical distribution of per-frame values of each quantity (e.g. the training motion)."""

    def __init__(self, values: np.ndarray) -> None:
        self.sorted = np.sort(np.asarray(values, dtype=np.float64), axis=0)  # (N, 4)

    def to_quantile(self, j: int, x) -> np.ndarray:
        col = self.sorted[:, j]
        return np.searchsorted(col, np.asarray(x, dtype=np.float64), side="left") / len(col)

    def to_value(self, j: int, q) -> np.ndarray:
        return np.quantile(self.sorted[:, j], q)


def reference_clips(folder, limit: int) -> list:
    """The BVH files of a motion corpus folder a style reference is built from: every k-th of
    them in name order, at most `limit` (benchmarks/style_adherence.py, recipes/demo/calibrate_style.py)."""
    from pathlib import Path

    files = sorted(Path(folder).glob("*.bvh"))
    return files[:: max(1, len(files) // limit)][:limit]
