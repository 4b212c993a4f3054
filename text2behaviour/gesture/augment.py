"""Augmentation and frame-rate conversion: left/right mirroring, phase-keeping integer
downsampling, resampling to any rate by slerp, and retiming to an exact frame count.

Mirroring reflects the motion in the plane normal to `axis` (default X, the lateral axis of
most mocap skeletons): positions negate that component, each rotation R becomes M R M with
M = diag(-1, 1, 1), i.e. Euler angles about the other two axes are negated, and the channels
of left and right joints are swapped. It assumes a left/right symmetric rest skeleton (as
mocap skeletons are). Mirroring twice gives back the input exactly.
"""

from __future__ import annotations

import math
import re

import numpy as np

from text2behaviour.core.errors import InputError, MotionError
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.rotations import (
    euler_to_matrix,
    matrix_to_euler,
    matrix_to_quat,
    quat_continuity,
    quat_slerp,
    quat_to_matrix,
)

__all__ = ["mirror_name", "lr_map", "mirror", "downsample_phases", "resample", "retime"]

# (side-A regex, side-A text) pairs with their side-B counterparts; tried in order on each name.
# Single letters count only as a whole token: "LHand", "l_wrist", "Arm.L", "Arm_R".
_RULES = [
    ("Left", "Right"), ("left", "right"), ("LEFT", "RIGHT"),
    (r"(?<![A-Za-z])L(?=[A-Z_.\d])", r"(?<![A-Za-z])R(?=[A-Z_.\d])"),
    (r"(?<![A-Za-z])l(?=[_.A-Z])", r"(?<![A-Za-z])r(?=[_.A-Z])"),
    (r"(?<=[_.])L(?![a-z])", r"(?<=[_.])R(?![a-z])"),
    (r"(?<=[_.])l(?![a-z])", r"(?<=[_.])r(?![a-z])"),
]
_TEXT = ["Left", "left", "LEFT", "L", "l", "L", "l"]
_OTHER = {"Left": "Right", "left": "right", "LEFT": "RIGHT", "L": "R", "l": "r"}


def mirror_name(name: str, names: set[str] | None = None) -> str:
    """The name of the joint on the other side ("LeftHand" <-> "RightHand", "l_wrist" <->
    "r_wrist", "Arm.L" <-> "Arm.R"); the name itself when none of the rules applies (or, when
    `names` is given, when the swapped name is not among them)."""
    for (pa, pb), ta in zip(_RULES, _TEXT, strict=True):
        tb = _OTHER[ta]
        for pat, repl in ((pa, tb), (pb, ta)):
            swapped, n = re.subn(pat, repl, name, count=1)
            if n and (names is None or swapped in names):
                return swapped
    return name


def lr_map(names: list[str], overrides: dict[str, str] | None = None) -> list[int]:
    """perm[j] = index of joint j's mirror partner (itself on the midline). `overrides` maps
    name -> partner name (both directions are set)."""
    idx = {n: i for i, n in enumerate(names)}
    pairs = {n: mirror_name(n, set(names)) for n in names}
    for a, b in (overrides or {}).items():
        if a not in idx or b not in idx:
            raise InputError(f"mirror override {a!r} -> {b!r} names an unknown joint")
        pairs[a], pairs[b] = b, a
    perm = [idx[pairs[n]] for n in names]
    for j, k in enumerate(perm):
        if perm[k] != j:
            raise MotionError(f"left/right map is not symmetric at joint {names[j]!r}")
    return perm


def mirror(bvh: BVH, axis: str = "X", overrides: dict[str, str] | None = None) -> BVH:
    """Mirrored copy of `bvh` (see module docstring)."""
    ax = "XYZ".index(axis.upper())
    sk = bvh.skeleton
    perm = lr_map(sk.names, overrides)
    src = bvh.motion
    out = src.copy()
    for j in range(sk.n_joints):
        k = perm[j]
        rc_j, rc_k = sk.rotation_columns(j), sk.rotation_columns(k)
        if len(rc_j) != len(rc_k) or len(sk.position_columns(j)) != len(sk.position_columns(k)):
            raise MotionError(f"joints {sk.names[j]} and {sk.names[k]} have different channels; cannot mirror")
        if rc_j:
            oj, ok = sk.rotation_order(j), sk.rotation_order(k)
            ang = src[:, rc_k]
            if oj == ok:
                sign = np.array([1.0 if c == "XYZ"[ax] else -1.0 for c in oj])
                out[:, rc_j] = ang * sign
            else:
                M = np.diag([-1.0 if i == ax else 1.0 for i in range(3)])
                out[:, rc_j] = matrix_to_euler(M @ euler_to_matrix(ang, ok) @ M, oj)
        pc_j, pc_k = sk.position_columns(j), sk.position_columns(k)
        if pc_j:
            p = src[:, pc_k].copy()
            p[:, ax] *= -1
            out[:, pc_j] = p
    return bvh.with_motion(out)


def downsample_phases(bvh: BVH, factor: int) -> list[tuple[float, BVH]]:
    """Integer downsampling keeping every phase: [(start_time_s, bvh[k::factor]) for k < factor].

    Each phase is a valid clip at fps / factor; its first frame is at start_time_s in the
    original clip (use it to align audio features)."""
    if factor < 1:
        raise InputError(f"downsampling factor must be >= 1, got {factor}")
    return [(k * bvh.frame_time, bvh.with_motion(bvh.motion[k::factor], bvh.frame_time * factor))
            for k in range(factor)]


def resample(bvh: BVH, fps: float) -> BVH:
    """Resample to `fps`. An integer ratio keeps phase 0 (no interpolation); any other rate
    interpolates rotations by quaternion slerp and positions linearly at t_k = k / fps for
    all t_k within the clip (floor((n - 1) * fps / fps_in) + 1 frames)."""
    _check_fps(fps)
    ratio = bvh.fps / fps
    if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
        return downsample_phases(bvh, int(round(ratio)))[0][1] if round(ratio) > 1 else bvh.copy()
    if bvh.n_frames < 2:
        return bvh.with_motion(bvh.motion.copy(), 1.0 / fps)
    n_out = int(math.floor((bvh.n_frames - 1) / ratio + 1e-9)) + 1
    return bvh.with_motion(_interpolate(bvh, np.arange(n_out) * ratio), 1.0 / fps)


def retime(bvh: BVH, fps: float, n_frames: int | None = None) -> BVH:
    """The same motion at `fps` with an exact frame count: `n_frames`, by default
    round(duration * fps) (duration = frames / fps_in, the synchrony rule of every output).

    Frame k shows time t_k = k / fps: rotations by quaternion slerp, positions linearly,
    between the two input frames around t_k; times past the last input frame hold its pose.
    When every t_k falls on an input frame (equal rates, integer downsampling) the frames are
    copied exactly, so retime(bvh, bvh.fps) is bvh."""
    _check_fps(fps)
    n = int(round(bvh.duration * fps)) if n_frames is None else int(n_frames)
    if n < 1:
        raise InputError(f"retiming {bvh.n_frames} frames to {fps:g} fps leaves no frame")
    u = np.minimum(np.arange(n) * (bvh.fps / fps), bvh.n_frames - 1)
    snapped = np.round(u)
    u = np.where(np.abs(u - snapped) < 1e-9, snapped, u)
    return bvh.with_motion(_interpolate(bvh, u), 1.0 / fps)


def _check_fps(fps: float) -> None:
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number, got {fps!r}")


def _interpolate(bvh: BVH, u: np.ndarray) -> np.ndarray:
    """Motion channels at fractional input-frame positions u (0 <= u <= n - 1): slerp for
    rotations, linear for positions. When every u is whole the frames are copied as they are
    (no Euler round trip); otherwise every frame goes through the same conversion, so that
    Euler angles stay in one consistent range."""
    sk, n = bvh.skeleton, bvh.n_frames
    if n == 1 or np.all(u == np.round(u)):
        return bvh.motion[np.round(u).astype(int)].copy()
    i0 = np.minimum(np.floor(u).astype(int), n - 2)
    w = u - i0
    out = np.empty((len(u), sk.n_channels))
    for j in range(sk.n_joints):
        rc = sk.rotation_columns(j)
        if rc:
            order = sk.rotation_order(j)
            q = quat_continuity(matrix_to_quat(euler_to_matrix(bvh.motion[:, rc], order)))
            qi = quat_slerp(q[i0], q[i0 + 1], w)
            out[:, rc] = matrix_to_euler(quat_to_matrix(qi), order)
        pc = sk.position_columns(j)
        if pc:
            p = bvh.motion[:, pc]
            out[:, pc] = p[i0] * (1 - w[:, None]) + p[i0 + 1] * w[:, None]
    return out
