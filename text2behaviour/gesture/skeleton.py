"""Skeleton (joint names, parents, offsets, channels) and forward kinematics (numpy and torch).

A skeleton lists joints parents-first (BVH order). End Sites are joints of their own with no
channels and `end_site=True`; they are named "<parent>_End" (BVH gives them no name).
Channels are BVH channel names ("Xposition", "Zrotation", ...). A joint has 0 or 3 rotation
channels and 0 or 3 position channels, in any order. Units of offsets and positions are the
file's (usually centimetres).

Forward kinematics: a joint's local translation is its position channels when it has them
(they replace the offset, as in common BVH exporters and Blender's importer), else its offset;
its local rotation is the intrinsic Euler rotation of its rotation channels, in channel order.
world_pos[j] = world_pos[parent] + world_rot[parent] @ local_translation[j];
world_rot[j] = world_rot[parent] @ local_rot[j].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from text2behaviour.core.config import DictMixin
from text2behaviour.core.errors import MotionError
from text2behaviour.gesture.rotations import euler_to_matrix

__all__ = ["Skeleton", "CHANNEL_NAMES", "canonical_channel", "local_transforms", "fk", "forward_kinematics"]

CHANNEL_NAMES = tuple(f"{a}{k}" for k in ("position", "rotation") for a in "XYZ")
_CANON = {c.lower(): c for c in CHANNEL_NAMES}


def canonical_channel(name: str) -> str | None:
    """'xROTATION' -> 'Xrotation'; None for an unknown channel name."""
    return _CANON.get(name.lower())


@dataclass
class Skeleton(DictMixin):
    """Joint hierarchy. offsets: (J, 3) float64; parents[j] < j, -1 for the root. Its dict form
    (to_dict / from_dict, core.config) is stored in gesture artifacts and prepared folders."""

    dict_name = "skeleton"

    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[list[str]]
    end_site: list[bool] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.names)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(n, 3)
        if not self.end_site:
            self.end_site = [False] * n
        if not (len(self.parents) == len(self.channels) == len(self.end_site) == n):
            raise MotionError("skeleton: names, parents, channels and end_site differ in length")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise MotionError(f"skeleton: duplicate joint name(s) {', '.join(dup)}")
        for j, p in enumerate(self.parents):
            if p >= j or p < -1 or (p == -1 and j != 0):
                raise MotionError(f"skeleton: joint {self.names[j]} has invalid parent index {p}")
        starts, k = [], 0
        for j, ch in enumerate(self.channels):
            canon = [canonical_channel(c) for c in ch]
            if None in canon:
                bad = ch[canon.index(None)]
                raise MotionError(f"skeleton: joint {self.names[j]} has unknown channel {bad!r}")
            self.channels[j] = canon
            nrot = sum(c.endswith("rotation") for c in canon)
            npos = len(canon) - nrot
            if nrot not in (0, 3) or npos not in (0, 3) or len(set(canon)) != len(canon):
                raise MotionError(
                    f"skeleton: joint {self.names[j]} needs 0 or 3 distinct rotation and position "
                    f"channels, got {' '.join(ch)}"
                )
            starts.append(k)
            k += len(canon)
        self._starts = starts
        self._n_channels = k
        self._index = {nm: i for i, nm in enumerate(self.names)}

    # ------------------------------------------------------------------ description
    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_channels(self) -> int:
        return self._n_channels

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise MotionError(f"skeleton has no joint {name!r}") from None

    def children(self, j: int) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p == j]

    def channel_start(self, j: int) -> int:
        return self._starts[j]

    def rotation_order(self, j: int) -> str | None:
        """Axis order of joint j's rotation channels ("ZXY"), None when it has none."""
        axes = "".join(c[0] for c in self.channels[j] if c.endswith("rotation"))
        return axes or None

    def rotation_columns(self, j: int) -> list[int]:
        """Motion-array columns of joint j's rotation channels, in channel (= order) order."""
        s = self._starts[j]
        return [s + i for i, c in enumerate(self.channels[j]) if c.endswith("rotation")]

    def position_columns(self, j: int) -> list[int]:
        """Motion-array columns of joint j's X, Y, Z position channels (sorted by axis)."""
        s = self._starts[j]
        cols = {c[0]: s + i for i, c in enumerate(self.channels[j]) if c.endswith("position")}
        return [cols[a] for a in "XYZ"] if cols else []

    def channel_labels(self) -> list[str]:
        return [f"{nm}.{c}" for nm, ch in zip(self.names, self.channels, strict=True) for c in ch]

    def rest_motion(self, n_frames: int = 1) -> np.ndarray:
        """(n_frames, n_channels) motion at the rest pose: zero rotations, positions = offsets."""
        m = np.zeros((n_frames, self.n_channels))
        for j in range(self.n_joints):
            cols = self.position_columns(j)
            if cols:
                m[:, cols] = self.offsets[j]
        return m

    def copy(self) -> Skeleton:
        return Skeleton.from_dict(self.to_dict())

    def fk(self, motion: Any) -> Any:
        """Joint world positions (..., J, 3) of a motion array (..., n_channels)."""
        return forward_kinematics(self, motion)


# ----------------------------------------------------------------------------- kinematics


def local_transforms(skel: Skeleton, motion: Any) -> tuple[Any, Any]:
    """Motion (..., n_channels) numpy or torch -> local rotations (..., J, 3, 3), translations (..., J, 3)."""
    torch_in = type(motion).__module__.startswith("torch")
    if torch_in:
        import torch

        m = motion if motion.is_floating_point() else motion.float()
        eye = torch.eye(3, dtype=m.dtype, device=m.device)
        off = torch.as_tensor(skel.offsets, dtype=m.dtype, device=m.device)
    else:
        m = np.asarray(motion, dtype=np.float64)
        eye, off = np.eye(3), skel.offsets
    if m.shape[-1] != skel.n_channels:
        raise MotionError(f"motion has {m.shape[-1]} channels, the skeleton {skel.n_channels}")
    lead = m.shape[:-1]
    rots, trans = [], []
    for j in range(skel.n_joints):
        rc = skel.rotation_columns(j)
        if rc:
            rots.append(euler_to_matrix(m[..., rc], skel.rotation_order(j)))
        else:
            rots.append(eye.expand(*lead, 3, 3) if torch_in else np.broadcast_to(eye, (*lead, 3, 3)))
        pc = skel.position_columns(j)
        if pc:
            trans.append(m[..., pc])
        else:
            trans.append(off[j].expand(*lead, 3) if torch_in else np.broadcast_to(off[j], (*lead, 3)))
    if torch_in:
        return torch.stack(rots, -3), torch.stack(trans, -2)
    return np.stack(rots, -3), np.stack(trans, -2)


def fk(parents: list[int], rotations: Any, translations: Any) -> tuple[Any, Any]:
    """Batched forward kinematics.

    rotations (..., J, 3, 3) local; translations (..., J, 3) local (offsets or position channels).
    Returns world positions (..., J, 3) and world rotations (..., J, 3, 3); numpy or torch in = out.
    """
    torch_in = type(rotations).__module__.startswith("torch")
    pos, rot = [], []
    for j, p in enumerate(parents):
        r, t = rotations[..., j, :, :], translations[..., j, :]
        if p < 0:
            pos.append(t)
            rot.append(r)
        else:
            pr = rot[p]
            pos.append(pos[p] + (pr @ t[..., None])[..., 0])
            rot.append(pr @ r)
    if torch_in:
        import torch

        return torch.stack(pos, -2), torch.stack(rot, -3)
    return np.stack(pos, -2), np.stack(rot, -3)


def forward_kinematics(skel: Skeleton, motion: Any) -> Any:
    """Motion (..., n_channels) in BVH channel order -> joint world positions (..., J, 3).

    Works on numpy arrays and torch tensors (differentiable) with any batch shape; End Sites
    included, so a stick figure can be drawn by joining each joint to skel.parents[j].
    """
    r, t = local_transforms(skel, motion)
    return fk(skel.parents, r, t)[0]
