"""The demo humanoid: 27 joints (6 End Sites), centimetres, Y up, facing +Z, left = +X.

Rest pose is a T-pose (arms along +-X, legs straight down). Hips carry six channels
(Xposition Yposition Zposition Zrotation Xrotation Yrotation), every other joint three rotation
channels in ZXY order. Standing height 172 cm; arm (shoulder to wrist) 55 cm; leg 87 cm.
"""

from __future__ import annotations

import numpy as np

from text2behaviour.gesture.skeleton import Skeleton

__all__ = ["demo_skeleton", "HIPS_HEIGHT", "ARM", "LEG"]

HIPS_HEIGHT = 95.0
ARM = (29.0, 26.0)  # upper arm, forearm (cm)
LEG = (44.0, 43.0)  # thigh, shank (cm)

_SPEC = [  # name, parent, offset (cm)
    ("Hips", None, (0.0, HIPS_HEIGHT, 0.0)),
    ("Spine", "Hips", (0.0, 9.0, -1.0)),
    ("Spine1", "Spine", (0.0, 10.0, 0.0)),
    ("Spine2", "Spine1", (0.0, 10.0, 1.0)),
    ("Neck", "Spine2", (0.0, 20.0, 0.0)),
    ("Head", "Neck", (0.0, 10.0, 1.0)),
    ("Head_End", "Head", (0.0, 18.0, 0.0)),
    ("LeftShoulder", "Spine2", (3.0, 16.0, 0.0)),
    ("LeftArm", "LeftShoulder", (14.0, 2.0, -1.0)),
    ("LeftForeArm", "LeftArm", (ARM[0], 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (ARM[1], 0.0, 0.0)),
    ("LeftHand_End", "LeftHand", (10.0, 0.0, 0.0)),
    ("RightShoulder", "Spine2", (-3.0, 16.0, 0.0)),
    ("RightArm", "RightShoulder", (-14.0, 2.0, -1.0)),
    ("RightForeArm", "RightArm", (-ARM[0], 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-ARM[1], 0.0, 0.0)),
    ("RightHand_End", "RightHand", (-10.0, 0.0, 0.0)),
    ("LeftUpLeg", "Hips", (9.0, -3.0, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -LEG[0], 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -LEG[1], 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -4.0, 12.0)),
    ("LeftToeBase_End", "LeftToeBase", (0.0, -1.0, 6.0)),
    ("RightUpLeg", "Hips", (-9.0, -3.0, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -LEG[0], 0.0)),
    ("RightFoot", "RightLeg", (0.0, -LEG[1], 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -4.0, 12.0)),
    ("RightToeBase_End", "RightToeBase", (0.0, -1.0, 6.0)),
]


def demo_skeleton() -> Skeleton:
    """A fresh copy of the demo humanoid (see module docstring)."""
    names = [s[0] for s in _SPEC]
    end = [n.endswith("_End") for n in names]
    rot = ["Zrotation", "Xrotation", "Yrotation"]
    channels = [
        (["Xposition", "Yposition", "Zposition", *rot]) if i == 0 else ([] if end[i] else list(rot))
        for i in range(len(names))
    ]
    return Skeleton(
        names=names,
        parents=[-1 if p is None else names.index(p) for _, p, _ in _SPEC],
        offsets=np.array([o for _, _, o in _SPEC], dtype=np.float64),
        channels=channels,
        end_site=end,
    )
