import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from text2behaviour.gesture import rotations as R

RNG = np.random.default_rng(0)
ANGLES = np.concatenate(
    [RNG.uniform(-180, 180, (200, 1)), RNG.uniform(-89.5, 89.5, (200, 1)), RNG.uniform(-180, 180, (200, 1))], 1
)


@pytest.mark.parametrize("order", R.ORDERS)
@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_euler_matches_scipy(order, backend):
    ref = Rotation.from_euler(order, ANGLES, degrees=True).as_matrix()
    a = ANGLES if backend == "numpy" else torch.tensor(ANGLES)
    m = R.euler_to_matrix(a, order)
    back = R.matrix_to_euler(ref if backend == "numpy" else torch.tensor(ref), order)
    m, back = np.asarray(m), np.asarray(back)
    assert np.abs(m - ref).max() < 1e-12
    assert np.abs(back - ANGLES).max() < 1e-9
    ref_angles = Rotation.from_matrix(ref).as_euler(order, degrees=True)
    assert np.abs(back - ref_angles).max() < 1e-6


@pytest.mark.parametrize("order", R.ORDERS)
def test_gimbal_lock_reconstructs_matrix(order):
    a = np.array([[30.0, 90.0, 10.0], [-20.0, -90.0, 40.0]])
    m = Rotation.from_euler(order, a, degrees=True).as_matrix()
    assert np.abs(R.euler_to_matrix(R.matrix_to_euler(m, order), order) - m).max() < 1e-9


def test_quaternions_and_expmaps_match_scipy():
    rot = Rotation.random(300, random_state=3)
    q = rot.as_quat(scalar_first=True)
    q[q[:, 0] < 0] *= -1
    m = rot.as_matrix()
    assert np.abs(R.matrix_to_quat(m) - q).max() < 1e-12
    assert np.abs(R.matrix_to_quat(torch.tensor(m)).numpy() - q).max() < 1e-12
    assert np.abs(R.quat_to_matrix(q) - m).max() < 1e-12
    assert np.abs(R.expmap_to_matrix(rot.as_rotvec()) - m).max() < 1e-12
    assert np.abs(R.matrix_to_expmap(m) - rot.as_rotvec()).max() < 1e-10
    # product: a*b applies b first
    a, b = Rotation.random(50, random_state=4), Rotation.random(50, random_state=5)
    qa, qb = a.as_quat(scalar_first=True), b.as_quat(scalar_first=True)
    assert np.abs(R.quat_to_matrix(R.quat_mul(qa, qb)) - (a * b).as_matrix()).max() < 1e-12


def test_slerp_matches_scipy():
    from scipy.spatial.transform import Slerp

    key = Rotation.random(2, random_state=7)
    ts = np.linspace(0, 1, 11)
    ref = Slerp([0, 1], key)(ts).as_matrix()
    q = key.as_quat(scalar_first=True)
    out = R.quat_slerp(np.broadcast_to(q[0], (11, 4)), np.broadcast_to(q[1], (11, 4)), ts)
    assert np.abs(R.quat_to_matrix(out) - ref).max() < 1e-10


def test_expmap_small_angles_are_finite():
    e = np.array([[0.0, 0.0, 0.0], [1e-9, 0, 0], [0, 1e-7, 1e-7]])
    q = R.expmap_to_quat(e)
    assert np.isfinite(q).all()
    assert np.abs(R.quat_to_expmap(q) - e).max() < 1e-12
    et = torch.zeros(2, 3, requires_grad=True)
    R.expmap_to_matrix(et).sum().backward()
    assert torch.isfinite(et.grad).all()


def test_unroll_expmap_removes_pi_jumps_and_keeps_rotations():
    # rotation about a fixed axis sweeping through 180 degrees: per-frame exp maps flip
    theta = np.linspace(2.5, 3.8, 40)
    axis = np.array([0.3, 0.5, 0.81])
    axis /= np.linalg.norm(axis)
    raw = R.matrix_to_expmap(Rotation.from_rotvec(theta[:, None] * axis).as_matrix())
    assert np.abs(np.diff(raw, axis=0)).max() > 1.0  # the jump is there
    un = R.unroll_expmap(raw)
    assert np.abs(np.diff(un, axis=0)).max() < 0.1
    assert np.abs(R.expmap_to_matrix(un) - R.expmap_to_matrix(raw)).max() < 1e-10
    assert np.abs(un - theta[:, None] * axis).max() < 1e-9


def test_bad_order_raises():
    from text2behaviour.core.errors import InputError

    with pytest.raises(InputError, match="XXY"):
        R.euler_to_matrix(np.zeros(3), "XXY")


def test_quat_continuity_flips_signs_only():
    rot = Rotation.from_rotvec(np.linspace(0, 6, 50)[:, None] * np.array([0.0, 0.6, 0.8]))
    q = rot.as_quat(scalar_first=True)
    q[q[:, 0] < 0] *= -1  # canonical w >= 0 makes the sequence jump
    rng = np.random.default_rng(0)
    q[rng.random(50) < 0.3] *= -1
    c = R.quat_continuity(q)
    assert ((c[1:] * c[:-1]).sum(-1) > 0).all()
    assert np.allclose(np.abs((c * q).sum(-1)), 1.0)
