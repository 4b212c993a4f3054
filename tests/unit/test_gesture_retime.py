"""retime(): output frame rates with an exact frame count, checked against scipy's Slerp and
numpy's linear interpolation (an independent implementation)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from text2behaviour.core.errors import InputError
from text2behaviour.gesture.augment import retime
from text2behaviour.gesture.synthetic import synthetic_motion


@pytest.mark.parametrize("fps_in,fps_out,n", [(20, 30, 42), (20, 29.97, 40), (60, 25, 37), (20, 12.5, 33)])
def test_retime_matches_scipy_slerp_and_linear_positions(fps_in, fps_out, n):
    b = synthetic_motion(n, fps=fps_in, seed=3, amplitude=150)
    r = retime(b, fps_out)
    n_out = int(round(n / fps_in * fps_out))
    assert r.n_frames == n_out and abs(r.fps - fps_out) < 1e-9
    t_in = np.arange(n) / fps_in
    t_out = np.minimum(np.arange(n_out) / fps_out, t_in[-1])  # past the last frame: hold it
    for joint in ("LeftArm", "Head", "RightForeArm"):
        j = b.skeleton.index(joint)
        ref = Slerp(t_in, Rotation.from_matrix(b.rotation_matrices()[:, j]))(t_out).as_matrix()
        assert np.abs(r.rotation_matrices()[:, j] - ref).max() < 1e-8
    for axis in range(3):
        rp = np.interp(t_out, t_in, b.get_root_position()[:, axis])
        assert np.abs(r.get_root_position()[:, axis] - rp).max() < 1e-9
    # the durations agree within one output frame
    assert abs(r.duration - b.duration) <= 0.5 / fps_out + 1e-12


def test_retime_exact_frames_and_counts():
    b = synthetic_motion(30, fps=20, seed=5, amplitude=200)
    assert np.array_equal(retime(b, 20).motion, b.motion)
    assert np.array_equal(retime(b, 10).motion, b.motion[::2])
    assert retime(b, 30, n_frames=50).n_frames == 50  # an explicit count wins
    one = synthetic_motion(1, fps=20, seed=1)
    assert np.array_equal(retime(one, 60).motion, np.repeat(one.motion, 3, axis=0))
    for bad in (0, -5, float("nan"), float("inf")):
        with pytest.raises(InputError, match="fps"):
            retime(b, bad)
    with pytest.raises(InputError, match="no frame"):
        retime(b, 0.01)
