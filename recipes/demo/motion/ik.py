"""Analytic two-bone IK (arms and legs) and the joint rotations that realise it.

Convention (matching text2behaviour.gesture.skeleton): a joint's world rotation maps its local
axes to world; local = parent_world^T @ world. A limb's rest pose has its upper bone along
`rest_dir` in the joint's local frame and flexes its middle joint about `rest_axis` (left arm:
+X and -Y, so the forearm folds forwards; legs: -Y and +X, so the shank folds backwards). The
middle joint only ever rotates by a non-negative angle about that axis: elbows and knees bend
the anatomical way and never hyper-extend.
"""

from __future__ import annotations

import numpy as np

from text2behaviour.gesture.rotations import expmap_to_matrix

__all__ = ["two_bone", "limb_rotations"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def two_bone(
    root: np.ndarray, target: np.ndarray, pole: np.ndarray, l1: float, l2: float, reach: float = 0.985
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve a two-bone chain.

    root, target, pole: (F, 3) world positions of the root joint, the wanted end position and a
    direction the middle joint should point to. Targets out of reach are pulled in to
    `reach * (l1 + l2)` (or out to |l1 - l2| + 1 cm).
    Returns middle (F,3), end (F,3), upper bone direction u1 (F,3), flexion axis n (F,3) and
    flexion angle theta (F,) in radians.
    """
    d_vec = target - root
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = _unit(d_vec)
    d = np.clip(d, abs(l1 - l2) + 1.0, reach * (l1 + l2))
    v = pole - (pole * u).sum(-1, keepdims=True) * u
    v = _unit(v)
    a = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
    h = np.sqrt(np.clip(l1 * l1 - a * a, 0.0, None))
    mid = root + a * u + h * v
    end = root + d * u
    u1 = _unit(mid - root)
    u2 = _unit(end - mid)
    n = _unit(np.cross(v, u))
    theta = np.arccos(np.clip((u1 * u2).sum(-1), -1.0, 1.0))
    return mid, end, u1, n, theta


def _basis(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 3) orthonormal x, y -> (..., 3, 3) matrix with columns x, y, x cross y."""
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def limb_rotations(
    parent_world: np.ndarray, u1: np.ndarray, n: np.ndarray, theta: np.ndarray,
    rest_dir: np.ndarray, rest_axis: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local rotations of a limb's upper and middle joints.

    parent_world: (F, 3, 3) world rotation of the upper joint's parent; u1, n, theta from
    two_bone. Returns (upper local (F,3,3), middle local (F,3,3), middle world (F,3,3)).
    """
    rest = _basis(np.asarray(rest_dir, float), np.asarray(rest_axis, float))
    # re-orthogonalise n against u1 (they are orthogonal up to rounding)
    n = _unit(n - (n * u1).sum(-1, keepdims=True) * u1)
    upper_world = _basis(u1, n) @ rest.T
    upper_local = np.swapaxes(parent_world, -1, -2) @ upper_world
    mid_local = expmap_to_matrix(np.asarray(rest_axis, float)[None] * theta[:, None])
    return upper_local, mid_local, upper_world @ mid_local
