"""Rotations: Euler angles (all six Tait-Bryan orders, degrees), quaternions, exponential maps
and 3x3 matrices. Every function accepts numpy arrays or torch tensors with any leading batch
shape and returns the same kind.

Conventions (the BVH ones):
- Euler `order` is a string such as "ZXY" naming the axes in the order the channels appear;
  angles (..., 3) are in that order, in degrees, and the rotation is intrinsic:
  R = R_Z(a0) @ R_X(a1) @ R_Y(a2) (scipy's upper-case `from_euler("ZXY", ...)`).
- Matrices act on column vectors: v_parent = R @ v_child.
- Quaternions are (..., 4) scalar-first (w, x, y, z), unit norm.
- Exponential maps (..., 3) are axis * angle in radians (rotation vectors).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError

__all__ = [
    "ORDERS",
    "check_order",
    "axis_matrix",
    "euler_to_matrix",
    "matrix_to_euler",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_mul",
    "quat_conj",
    "quat_continuity",
    "quat_slerp",
    "expmap_to_quat",
    "quat_to_expmap",
    "expmap_to_matrix",
    "matrix_to_expmap",
    "unroll_expmap",
    "euler_to_expmap",
    "expmap_to_euler",
    "convert_euler",
]

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def check_order(order: str) -> str:
    o = order.upper()
    if o not in ORDERS:
        raise InputError(f"rotation order {order!r} is not one of {', '.join(ORDERS)}")
    return o


# ----------------------------------------------------------------------------- array shim


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def _stack(xs: list, axis: int, like: Any):
    if _is_torch(like):
        import torch

        return torch.stack(xs, dim=axis)
    return np.stack(xs, axis=axis)


def _lib(x: Any):
    if _is_torch(x):
        import torch

        return torch
    return np


def _asfloat(x: Any):
    if _is_torch(x):
        return x if x.is_floating_point() else x.float()
    return np.asarray(x, dtype=np.float64)


# ----------------------------------------------------------------------------- Euler


def axis_matrix(angle_rad: Any, axis: int):
    """(...,) angles in radians about axis 0/1/2 -> (..., 3, 3) rotation matrices."""
    lib = _lib(angle_rad)
    c, s = lib.cos(angle_rad), lib.sin(angle_rad)
    one, zero = lib.ones_like(c), lib.zeros_like(c)
    if axis == 0:
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == 1:
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return _stack([_stack(r, -1, c) for r in rows], -2, c)


def euler_to_matrix(angles_deg: Any, order: str):
    """(..., 3) intrinsic Euler angles in degrees, in `order` -> (..., 3, 3)."""
    order = check_order(order)
    a = _asfloat(angles_deg)
    if a.shape[-1] != 3:
        raise InputError(f"Euler angles must have a last dimension of 3, got shape {tuple(a.shape)}")
    r = a * (math.pi / 180.0)
    m = axis_matrix(r[..., 0], _AXIS[order[0]])
    m = m @ axis_matrix(r[..., 1], _AXIS[order[1]])
    return m @ axis_matrix(r[..., 2], _AXIS[order[2]])


def matrix_to_euler(mat: Any, order: str):
    """(..., 3, 3) rotation matrices -> (..., 3) intrinsic Euler angles (degrees) in `order`.

    The middle angle lies in [-90, 90]; at gimbal lock (|middle| = 90) the last angle is 0.
    """
    order = check_order(order)
    m = _asfloat(mat)
    lib = _lib(m)
    i, j, k = (_AXIS[c] for c in order)
    # parity +1 for cyclic orders (XYZ, YZX, ZXY), -1 for the others
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = lib.clip(s * m[..., i, k], -1.0, 1.0)
    beta = lib.arcsin(sb) if lib is np else lib.asin(sb)
    cos_b = lib.sqrt(lib.clip(m[..., i, i] ** 2 + m[..., i, j] ** 2, 0.0, None))
    regular = cos_b > 1e-7
    alpha = _atan2(lib, -s * m[..., j, k], m[..., k, k])
    gamma = _atan2(lib, -s * m[..., i, j], m[..., i, i])
    # gimbal lock: gamma = 0, alpha from the remaining 2x2 block
    alpha_gl = _atan2(lib, s * m[..., k, j], m[..., j, j])
    alpha = lib.where(regular, alpha, alpha_gl)
    gamma = lib.where(regular, gamma, lib.zeros_like(gamma))
    return _stack([alpha, beta, gamma], -1, m) * (180.0 / math.pi)


def _atan2(lib, y, x):
    return lib.arctan2(y, x) if lib is np else lib.atan2(y, x)


def convert_euler(angles_deg: Any, order_from: str, order_to: str):
    """Re-express Euler angles in another order (same rotation)."""
    if check_order(order_from) == check_order(order_to):
        return angles_deg
    return matrix_to_euler(euler_to_matrix(angles_deg, order_from), order_to)


# ----------------------------------------------------------------------------- quaternions


def quat_to_matrix(q: Any):
    """(..., 4) (w, x, y, z) quaternions (normalised here) -> (..., 3, 3)."""
    q = _asfloat(q)
    lib = _lib(q)
    n = lib.sqrt((q * q).sum(-1, keepdims=True)) if lib is np else q.norm(dim=-1, keepdim=True)
    q = q / n
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return _stack([_stack(r, -1, w) for r in rows], -2, w)


def matrix_to_quat(mat: Any):
    """(..., 3, 3) -> (..., 4) unit quaternions (w, x, y, z) with w >= 0 (Shepperd's method)."""
    m = _asfloat(mat)
    lib = _lib(m)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    # four candidate solutions; pick the numerically largest denominator per element
    cands = [
        _stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1, m),
        _stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0],
                m[..., 0, 2] + m[..., 2, 0]], -1, m),
        _stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22,
                m[..., 1, 2] + m[..., 2, 1]], -1, m),
        _stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                1 - m00 - m11 + m22], -1, m),
    ]
    diag = _stack([tr, m00, m11, m22], -1, m)
    if lib is np:
        best = np.argmax(diag, axis=-1)
        q = np.choose(best[..., None], cands)
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        return np.where(q[..., :1] < 0, -q, q)
    best = diag.argmax(dim=-1)
    allq = lib.stack(cands, dim=-2)  # (..., 4 cands, 4)
    q = lib.take_along_dim(allq, best[..., None, None].expand(*best.shape, 1, 4), dim=-2).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return lib.where(q[..., :1] < 0, -q, q)


def quat_conj(q: Any):
    q = _asfloat(q)
    return _stack([q[..., 0], -q[..., 1], -q[..., 2], -q[..., 3]], -1, q)


def quat_mul(a: Any, b: Any):
    """Hamilton product a * b of (..., 4) quaternions (rotation b first, then a)."""
    a, b = _asfloat(a), _asfloat(b)
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return _stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
        aw,
    )


def quat_continuity(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along `axis` (time) so consecutive quaternions have a positive dot product."""
    q = np.moveaxis(np.array(q, dtype=np.float64), axis, 0)
    if q.shape[0] < 2:
        return np.moveaxis(q, 0, axis)
    # the sign of frame t relative to the input is the product of the flips up to t
    step = np.where((q[1:] * q[:-1]).sum(-1) < 0, -1.0, 1.0)
    sign = np.concatenate([np.ones((1, *step.shape[1:])), np.cumprod(step, axis=0)])
    return np.moveaxis(q * sign[..., None], 0, axis)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation between (..., 4) quaternions at fraction t (broadcast), shortest arc."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None] if np.ndim(t) else np.float64(t)
    d = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d).clip(0.0, 1.0)
    theta = np.arccos(d)
    sin_t = np.sin(theta)
    small = sin_t < 1e-8
    safe = np.where(small, 1.0, sin_t)
    w0 = np.where(small, 1 - t, np.sin((1 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ----------------------------------------------------------------------------- exp maps


def expmap_to_quat(e: Any):
    """(..., 3) rotation vectors (radians) -> (..., 4) (w, x, y, z)."""
    e = _asfloat(e)
    lib = _lib(e)
    t2 = (e * e).sum(-1)
    small = t2 < 1e-12
    # sqrt and sin(theta/2)/theta are replaced by their Taylor series near zero so values and
    # gradients stay finite at the identity rotation
    theta = lib.sqrt(lib.where(small, lib.ones_like(t2), t2))
    k = lib.where(small, 0.5 - t2 / 48.0, lib.sin(theta / 2) / theta)
    c = lib.where(small, 1.0 - t2 / 8.0, lib.cos(theta / 2))
    return _stack([c, e[..., 0] * k, e[..., 1] * k, e[..., 2] * k], -1, e)


def quat_to_expmap(q: Any):
    """(..., 4) unit quaternions -> (..., 3) rotation vectors with angle in [0, pi]."""
    q = _asfloat(q)
    lib = _lib(q)
    q = lib.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = lib.sqrt((v * v).sum(-1))
    theta = 2 * _atan2(lib, s, q[..., 0])
    safe = lib.where(s < 1e-9, lib.ones_like(s), s)
    k = lib.where(s < 1e-9, 2.0 + lib.zeros_like(s), theta / safe)
    return v * k[..., None]


def expmap_to_matrix(e: Any):
    return quat_to_matrix(expmap_to_quat(e))


def matrix_to_expmap(m: Any):
    return quat_to_expmap(matrix_to_quat(m))


def unroll_expmap(e: np.ndarray, axis: int = 0) -> np.ndarray:
    """Make a sequence of rotation vectors continuous along `axis` (time).

    A rotation vector r of angle theta equals r' = r * (theta - 2 pi k) / theta for any integer k;
    for each frame choose the equivalent closest to the previous frame. Removes the jumps at
    theta = pi that a per-frame conversion produces, so networks see smooth trajectories.
    """
    e = np.array(e, dtype=np.float64)
    e = np.moveaxis(e, axis, 0)
    if e.shape[0] < 2:
        return np.moveaxis(e, 0, axis)
    theta = np.sqrt((e * e).sum(-1, keepdims=True))  # (T, ..., 1)
    unit = np.where(theta > 1e-9, e / np.where(theta > 1e-9, theta, 1.0), 0.0)
    ks = (2 * np.pi * np.arange(-2, 3)).reshape(5, *([1] * (e.ndim - 1)), 1)
    for t in range(1, e.shape[0]):
        cands = unit[t][None] * (theta[t][None] + ks)  # (5, ..., 3): k = -2..2
        d = ((cands - e[t - 1][None]) ** 2).sum(-1)  # (5, ...)
        d[2] -= 1e-12  # keep the frame's own value on ties
        best = np.argmin(d, axis=0)
        e[t] = np.take_along_axis(cands, best[None, ..., None], axis=0)[0]
    return np.moveaxis(e, 0, axis)


def euler_to_expmap(angles_deg: Any, order: str):
    return matrix_to_expmap(euler_to_matrix(angles_deg, order))


def expmap_to_euler(e: Any, order: str):
    return matrix_to_euler(expmap_to_matrix(e), order)
