import numpy as np
import pytest
import torch

from text2behaviour.gesture.bvh import parse_bvh
from text2behaviour.gesture.skeleton import Skeleton, forward_kinematics
from text2behaviour.gesture.synthetic import humanoid_skeleton, synthetic_motion

CHAIN = """HIERARCHY
ROOT Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT A
  {
    OFFSET 0 2 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 1 0 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.05
0 0 0 0 0 0 0 0 0
5 1 2 90 0 0 0 0 0
0 0 0 0 0 0 90 0 0
"""


def test_fk_against_hand_computed_poses():
    b = parse_bvh(CHAIN)
    p = b.positions()
    assert p.shape == (3, 3, 3)
    # rest: A at (0,2,0), end at (1,2,0)
    assert np.allclose(p[0], [[0, 0, 0], [0, 2, 0], [1, 2, 0]])
    # root at (5,1,2) turned +90 deg about Z: local +Y -> -X, local +X -> +Y
    assert np.allclose(p[1], [[5, 1, 2], [3, 1, 2], [3, 2, 2]], atol=1e-12)
    # A turned +90 about Z: its end offset (1,0,0) -> (0,1,0)
    assert np.allclose(p[2], [[0, 0, 0], [0, 2, 0], [0, 3, 0]], atol=1e-12)


def test_fk_torch_matches_numpy_and_is_batched():
    b = synthetic_motion(12, seed=3, amplitude=90)
    ref = forward_kinematics(b.skeleton, b.motion)
    batch = torch.tensor(np.stack([b.motion, b.motion[::-1].copy()]))
    out = forward_kinematics(b.skeleton, batch)
    assert out.shape == (2, 12, b.skeleton.n_joints, 3)
    assert np.abs(out[0].numpy() - ref).max() < 1e-9
    assert np.abs(out[1].numpy() - ref[::-1]).max() < 1e-9
    # bone lengths are preserved
    sk = b.skeleton
    for j in range(1, sk.n_joints):
        length = np.linalg.norm(ref[:, j] - ref[:, sk.parents[j]], axis=-1)
        assert np.allclose(length, np.linalg.norm(sk.offsets[j]))


def test_fk_torch_is_differentiable():
    sk = humanoid_skeleton()
    m = torch.zeros(4, sk.n_channels, requires_grad=True)
    forward_kinematics(sk, m)[..., sk.index("LeftHand_End"), 1].sum().backward()
    assert m.grad.abs().sum() > 0


def test_skeleton_dict_round_trip_and_validation():
    sk = humanoid_skeleton("XYZ")
    d = sk.to_dict()
    sk2 = Skeleton.from_dict(d)
    assert sk2.to_dict() == d
    assert sk2.rotation_order(sk2.index("LeftArm")) == "XYZ"
    from text2behaviour.core.errors import MotionError

    with pytest.raises(MotionError, match="parent"):
        Skeleton(["a", "b"], [-1, 1], np.zeros((2, 3)), [[], []])
    with pytest.raises(MotionError, match="rotation"):
        Skeleton(["a"], [-1], np.zeros((1, 3)), [["Xrotation", "Yrotation"]])
