"""The independent style measurement (evaluation/style_measure.py) on hand-made positions."""

import numpy as np
import pytest

from text2behaviour.core.errors import MotionError
from text2behaviour.evaluation import style_measure as sm

NAMES = ["Hips", "LeftUpLeg", "RightUpLeg", "LeftHand", "RightHand"]


def _pos(left: np.ndarray, right: np.ndarray, yaw: float = 0.0, root=(5.0, 90.0, -3.0)) -> np.ndarray:
    """Body-frame hand tracks (T, 3) -> world positions of NAMES, the body turned by yaw about Y."""
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    local = np.stack([np.zeros_like(left), np.broadcast_to([9.0, 0, 0], left.shape),
                      np.broadcast_to([-9.0, 0, 0], left.shape), left, right], 1)
    return local @ rot.T + np.asarray(root)


@pytest.mark.parametrize("yaw", [0.0, 1.1])
def test_height_radius_speed_and_symmetry(yaw):
    t = np.arange(80) / 20.0
    swing = 10.0 * np.sin(2 * np.pi * 1.0 * t)  # lateral, 20 pi cm/s peak
    left = np.stack([20.0 + swing, np.full_like(t, 12.0), np.full_like(t, 15.0)], -1)
    mirrored = left * [-1, 1, 1]
    f = sm.measure(_pos(left, mirrored, yaw), NAMES, 20.0)
    assert np.allclose(f[:, 0], 12.0)
    assert f[:, 3].min() > 0.999  # mirror images
    radius = np.hypot(left[:, 0], left[:, 2])
    assert f[40, 2] == pytest.approx(radius[1:80].mean(), rel=1e-9)  # 4 s (80 frames) centred on frame 40: 1..80
    assert f[40, 1] == pytest.approx(40.0, rel=0.05)  # mean |v| of 20 pi |cos| = 40 cm/s
    parallel = mirrored.copy()
    parallel[:, 0] = -20.0 + swing  # both hands move the same way sideways
    assert sm.measure(_pos(left, parallel, yaw), NAMES, 20.0)[:, 3].max() < -0.999
    still = mirrored.copy()
    still[:, 0] = -20.0
    assert np.abs(sm.measure(_pos(left, still, yaw), NAMES, 20.0)[:, 3]).max() < 1e-6


def test_hand_kinematics_and_quantiles():
    t = np.arange(10) / 10.0
    left = np.stack([30.0 * t, np.zeros_like(t), np.zeros_like(t)], -1)  # 30 cm/s, no jerk
    right = np.stack([-5.0 + 0 * t, (10.0 * t) ** 3 / 10.0, 0 * t], -1)  # y = 100 t^3: jerk 600 cm/s^3
    speed, jerk = sm.hand_kinematics(_pos(left, right), NAMES, 10.0)
    assert np.allclose(speed[:, 0], 30.0) and np.allclose(jerk[:, 0], 0.0, atol=1e-6)
    assert np.allclose(jerk[:, 1], 600.0)
    q = sm.Quantiles(np.arange(100.0)[:, None].repeat(4, 1))
    assert q.to_quantile(1, 25.0) == 0.25 and q.to_value(0, 0.5) == pytest.approx(49.5)


def test_missing_joints_are_named():
    with pytest.raises(MotionError, match="left hand"):
        sm.body_frame(np.zeros((3, 2, 3)), ["Hips", "Spine"])
