"""Style features per frame from hand positions, and quantile <-> physical conversion.

Hand positions come from forward kinematics in the *body frame*: the root position is
subtracted and the root's heading (yaw about +Y) removed, so the features do not depend on
where the speaker stands or faces. With a mocap skeleton in centimetres (Y up):

- height   (cm): mean over both hands of the hand's height above the root (hips), averaged
                 over a centred window (default 4 s).
- speed    (cm/s): mean over both hands of the hand's speed |p_t - p_{t-1}| * fps, averaged.
- radius   (cm): mean over both hands of the horizontal distance from the vertical axis
                 through the root, averaged.
- symmetry (dimensionless, -1..1): over the same centred window, the cosine similarity of the
                 left-hand velocity trajectory and the mirrored right-hand velocity trajectory,
                 sum<v_L, M v_R> / sqrt(sum|v_L|^2 sum|v_R|^2), with M negating the lateral
                 axis. 1: the hands mirror each other, -1: they move in parallel (one pushes
                 left while the other pushes right is +1; both moving left is -1), 0: unrelated
                 or one hand still.

(StyleGestures used sums over both hands and right-hand height only; we use means of both
hands, which is the same up to a factor 2 for speed and radius. It never implemented
symmetry.)

Values live in two units: "physical" (above) and "quantile" (0..1 of the training
distribution). `StyleQuantiles` stores a table per feature for the conversion.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from text2behaviour.core.config import DictMixin
from text2behaviour.core.errors import ConfigError, InputError, MotionError
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.representation import heading
from text2behaviour.gesture.rotations import axis_matrix
from text2behaviour.gesture.skeleton import fk, local_transforms

__all__ = ["STYLE_NAMES", "UNITS", "StyleConfig", "StyleQuantiles", "QuantileHistogram",
           "find_hands", "body_frame_hands", "style_features", "moving_average", "style_to_input"]

STYLE_NAMES = ("height", "speed", "radius", "symmetry")
UNITS = {"height": "skeleton units (cm)", "speed": "skeleton units per second (cm/s)",
         "radius": "skeleton units (cm)", "symmetry": "cosine similarity, -1..1"}


@dataclass
class StyleConfig:
    """Which style controls are computed and conditioned on, and how."""

    names: list[str] = field(default_factory=lambda: ["height", "speed", "radius", "symmetry"])
    window_s: float = 4.0
    left_hand: str = ""  # joint name; "" finds it from the names
    right_hand: str = ""
    lateral_axis: int = 0  # 0 = X

    def __post_init__(self) -> None:
        bad = [n for n in self.names if n not in STYLE_NAMES]
        if bad:
            raise ConfigError(f"style.names: unknown style {bad[0]!r}; valid: {', '.join(STYLE_NAMES)}")
        if self.window_s <= 0:
            raise ConfigError(f"style.window_s must be positive, got {self.window_s}")


def find_hands(names: list[str], left: str = "", right: str = "") -> tuple[int, int]:
    """Indices of the left and right hand joints (given names, else the first joint named like
    left/right + hand or wrist, without finger words)."""

    def find(side: str, given: str) -> int:
        if given:
            if given not in names:
                raise MotionError(f"hand joint {given!r} not in the skeleton")
            return names.index(given)
        s = "l" if side == "left" else "r"
        pats = [rf"^{side}_?hand$", rf"{side}.*hand$", rf"{side}.*wrist", rf"^{s}_?(hand|wrist)$", rf"^{s}(hand|wrist)"]
        for pat in pats:
            for i, n in enumerate(names):
                if re.search(pat, n, re.I) and not re.search(r"thumb|index|middle|ring|pinky|finger|_end", n, re.I):
                    return i
        raise MotionError(f"cannot find the {side} hand joint; set style.{side}_hand (joints: {', '.join(names)})")

    return find("left", left), find("right", right)


def body_frame_hands(bvh: BVH, cfg: StyleConfig) -> np.ndarray:
    """(frames, 2, 3) left and right hand positions in the body frame (root at origin, heading 0)."""
    sk = bvh.skeleton
    li, ri = find_hands(sk.names, cfg.left_hand, cfg.right_hand)
    r, t = local_transforms(sk, bvh.motion)
    pos, rot = fk(sk.parents, r, t)
    yaw = heading(rot[:, 0])
    inv = axis_matrix(-yaw, 1)
    rel = pos[:, [li, ri]] - pos[:, :1]
    return np.einsum("tij,thj->thi", inv, rel)


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average along axis 0 over `width` frames; near the ends over the frames
    that exist (so a constant signal stays constant)."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    c = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    half_lo, half_hi = (width - 1) // 2, width // 2
    lo = np.clip(np.arange(n) - half_lo, 0, n)
    hi = np.clip(np.arange(n) + half_hi + 1, 0, n)
    cnt = (hi - lo).reshape(-1, *([1] * (x.ndim - 1)))
    return (c[hi] - c[lo]) / cnt


def style_features(bvh: BVH, cfg: StyleConfig | None = None) -> np.ndarray:
    """(frames, len(cfg.names)) style values in physical units (see module docstring)."""
    cfg = cfg or StyleConfig()
    hands = body_frame_hands(bvh, cfg)
    fps = bvh.fps
    width = max(1, int(round(cfg.window_s * fps)))
    vel = np.diff(hands, axis=0, prepend=hands[:1]) * fps  # (T, 2, 3)
    if len(hands) > 1:
        vel[0] = vel[1]
    up = 1
    lat = cfg.lateral_axis
    out = []
    for name in cfg.names:
        if name == "height":
            v = hands[:, :, up].mean(1)
        elif name == "speed":
            v = np.linalg.norm(vel, axis=-1).mean(1)
        elif name == "radius":
            horiz = [a for a in range(3) if a != up]
            v = np.linalg.norm(hands[:, :, horiz], axis=-1).mean(1)
        else:  # symmetry
            vl, vr = vel[:, 0], vel[:, 1].copy()
            vr[:, lat] *= -1
            num = moving_average((vl * vr).sum(-1), width)
            el = moving_average((vl * vl).sum(-1), width)
            er = moving_average((vr * vr).sum(-1), width)
            out.append(num / np.sqrt(el * er + 1e-12))
            continue
        out.append(moving_average(v, width))
    return np.stack(out, axis=-1)


def style_to_input(q: np.ndarray) -> np.ndarray:
    """Style quantiles (0..1) -> the model's style inputs (-1..1), float32."""
    return (2.0 * np.asarray(q, dtype=np.float32) - 1.0).astype(np.float32)


class QuantileHistogram:
    """Bounded-memory quantiles: a fixed-bin histogram per feature between known min and max."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, bins: int = 8192) -> None:
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.maximum(np.asarray(hi, dtype=np.float64), self.lo + 1e-9)
        self.counts = np.zeros((self.lo.size, bins), dtype=np.int64)

    def add(self, x: np.ndarray) -> None:
        """x: (frames, features)."""
        b = self.counts.shape[1]
        idx = np.clip(((x - self.lo) / (self.hi - self.lo) * b).astype(np.int64), 0, b - 1)
        for f in range(self.lo.size):
            self.counts[f] += np.bincount(idx[:, f], minlength=b)

    def table(self, levels: np.ndarray) -> np.ndarray:
        """(features, len(levels)) values at the quantile levels (linear within a bin)."""
        b = self.counts.shape[1]
        out = np.empty((self.lo.size, len(levels)))
        for f in range(self.lo.size):
            cdf = np.concatenate([[0.0], np.cumsum(self.counts[f])]) / max(self.counts[f].sum(), 1)
            edges = self.lo[f] + (self.hi[f] - self.lo[f]) * np.arange(b + 1) / b
            out[f] = np.interp(levels, cdf, edges)
        return out


@dataclass
class StyleQuantiles(DictMixin):
    """Quantile tables of the training style values: values[i] at `levels` for names[i]."""

    dict_name = "style quantiles"
    names: list[str]
    levels: np.ndarray  # (L,) increasing 0..1, float64
    values: np.ndarray  # (S, L) non-decreasing per row, float64

    def __post_init__(self) -> None:
        self.names = list(self.names)
        self.levels = np.asarray(self.levels, dtype=np.float64)
        self.values = np.asarray(self.values, dtype=np.float64).reshape(len(self.names), self.levels.size)

    @classmethod
    def from_samples(cls, names: list[str], x: np.ndarray, n_levels: int = 101) -> StyleQuantiles:
        levels = np.linspace(0, 1, n_levels)
        return cls(list(names), levels, np.quantile(np.asarray(x, dtype=np.float64), levels, axis=0).T)

    def _row(self, name: str) -> np.ndarray:
        if name not in self.names:
            raise InputError(f"unknown style {name!r}; this model knows: {', '.join(self.names) or '(none)'}")
        return np.maximum.accumulate(self.values[self.names.index(name)])

    def to_physical(self, name: str, q: np.ndarray | float) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if np.any((q < 0) | (q > 1)) or not np.isfinite(q).all():
            raise InputError(f"style {name}: quantile values must lie in 0..1, got {q.min():.3g}..{q.max():.3g}")
        return np.interp(q, self.levels, self._row(name))

    def to_quantile(self, name: str, x: np.ndarray | float) -> np.ndarray:
        row = self._row(name)
        x = np.asarray(x, dtype=np.float64)
        if not np.isfinite(x).all():
            raise InputError(f"style {name}: values must be finite")
        # strictly increasing x-grid for interp: nudge ties by a negligible amount
        grid = row + np.arange(row.size) * 1e-12 * max(1.0, float(np.abs(row).max()))
        return np.interp(x, grid, self.levels)

