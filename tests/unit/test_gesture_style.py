import numpy as np
import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.skeleton import Skeleton
from text2behaviour.gesture.style import (
    QuantileHistogram,
    StyleConfig,
    StyleQuantiles,
    moving_average,
    style_features,
)

POS = ["Xposition", "Yposition", "Zposition"]
ROT = ["Zrotation", "Xrotation", "Yrotation"]


def _two_hands(left, right, yaw_deg=0.0, root=(10.0, 90.0, -5.0), fps=20.0):
    """Root + two hands whose positions (in the body frame) are given directly."""
    sk = Skeleton(["Hips", "LeftHand", "RightHand"], [-1, 0, 0], np.zeros((3, 3)), [POS + ROT, POS, POS])
    T = len(left)
    m = np.zeros((T, 12))
    m[:, 0:3] = root
    m[:, 5] = yaw_deg  # Yrotation of the root (ZXY order: Z, X, Y)
    m[:, 6:9], m[:, 9:12] = left, right
    return BVH(sk, 1.0 / fps, m)


def test_style_on_constructed_motion():
    fps, T = 20.0, 200
    t = np.arange(T) / fps
    r, w, h = 30.0, 2.0, 25.0
    circ = np.stack([r * np.cos(w * t), np.full(T, h), r * np.sin(w * t)], -1)
    mirrored = circ * [-1, 1, 1]
    cfg = StyleConfig(window_s=2.0)
    for yaw in (0.0, 70.0):  # the body frame removes the heading
        s = style_features(_two_hands(circ, mirrored, yaw_deg=yaw), cfg)
        assert s.shape == (T, 4)
        assert np.allclose(s[:, 0], h)
        assert np.allclose(s[:, 2], r)
        assert np.abs(s[5:, 1] - r * w).max() < 0.1  # chord vs arc: r*w*(1 - O((w/fps)^2))
        assert np.allclose(s[:, 3], 1.0, atol=1e-6)
    # both hands moving sideways the same way: symmetry -1; one hand still: 0
    same = np.stack([20 + r * np.sin(w * t), np.full(T, h), np.full(T, 10.0)], -1)
    s = style_features(_two_hands(same, same + [-60, 0, 0]), cfg)
    assert np.allclose(s[:, 3], -1.0, atol=1e-6)
    still = np.tile([-20.0, h, 0.0], (T, 1))
    s = style_features(_two_hands(circ, still), cfg)
    assert np.abs(s[:, 3]).max() < 1e-3
    # speed: left circles at r*w, right still -> mean of the two
    assert np.abs(s[5:, 1] - r * w / 2).max() < 0.1


def test_moving_average_is_centred_and_keeps_constants():
    x = np.zeros(21)
    x[10] = 21.0
    ma = moving_average(x, 5)
    assert np.allclose(ma[8:13], 21 / 5) and ma[7] == 0 and ma[13] == 0
    assert np.allclose(moving_average(np.full(7, 3.0), 80), 3.0)


def test_quantiles_round_trip_and_histogram():
    rng = np.random.default_rng(1)
    x = np.stack([rng.normal(50, 10, 20000), rng.uniform(0, 1, 20000)], 1)
    q = StyleQuantiles.from_samples(["height", "symmetry"], x)
    assert q.to_physical("height", 0.5) == pytest.approx(np.median(x[:, 0]), rel=1e-3)
    v = np.array([40.0, 50.0, 65.0])
    assert np.allclose(q.to_physical("height", q.to_quantile("height", v)), v, atol=1e-6)
    with pytest.raises(InputError, match="unknown style 'size'.*height, symmetry"):
        q.to_quantile("size", 1.0)
    with pytest.raises(InputError, match="0..1"):
        q.to_physical("height", 1.5)
    h = QuantileHistogram(x.min(0), x.max(0))
    h.add(x[:10000])
    h.add(x[10000:])
    tab = h.table(np.array([0.15, 0.5, 0.85]))
    ref = np.quantile(x, [0.15, 0.5, 0.85], axis=0).T
    assert np.abs(tab - ref).max() < 0.05
    again = StyleQuantiles.from_dict(q.to_dict())
    assert again.to_physical("symmetry", 0.85) == pytest.approx(q.to_physical("symmetry", 0.85))
