"""Gesture metrics against hand-computed values on constructed motion; FGD behaviour."""

import numpy as np
import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.evaluation import gesture_metrics as gm
from text2behaviour.evaluation.fgd import (
    FGDConfig,
    FGDTask,
    FGDTrainConfig,
    chunk_frames,
    frechet_distance,
)
from text2behaviour.gesture.bvh import write_bvh
from text2behaviour.gesture.synthetic import synthetic_motion


def _line(fn, n=40, fps=10.0):
    """Two joints: joint 0 still, joint 1 at x = fn(t), t = k / fps."""
    t = np.arange(n) / fps
    p = np.zeros((n, 2, 3))
    p[:, 1, 0] = fn(t)
    return p


@pytest.mark.parametrize("fps", [10.0, 60.0])
def test_acceleration_and_jerk_of_polynomials(fps):
    acc = gm.acceleration(_line(lambda t: 1.5 * t**2, fps=fps), fps)  # x'' = 3
    np.testing.assert_allclose(acc, [0.0, 3.0], atol=1e-6)
    jer = gm.jerk(_line(lambda t: 0.5 * t**3, fps=fps), fps)  # x''' = 3
    np.testing.assert_allclose(jer, [0.0, 3.0], atol=1e-4)
    # a straight line at constant speed has neither
    np.testing.assert_allclose(gm.acceleration(_line(lambda t: 7 * t, fps=fps), fps), 0.0, atol=1e-6)


def test_joint_speeds_and_histogram_hand_computed():
    p = _line(lambda t: np.cumsum(np.r_[0, 0.01, 0.06, 0.07, 0.2])[: len(t)], n=5)
    sp = gm.joint_speeds(p)[:, 1]
    np.testing.assert_allclose(sp, [0.01, 0.06, 0.07, 0.2], atol=1e-12)
    np.testing.assert_allclose(gm.joint_speeds(p, fps=10.0)[:, 1], sp * 10)
    h, edges = gm.speed_histogram(sp, 0.05)
    np.testing.assert_allclose(h, [0.25, 0.5, 0.0, 0.0, 0.25])
    np.testing.assert_allclose(edges, np.arange(6) * 0.05)


def test_hand_peak_velocities_per_clip():
    a = np.zeros((5, 3, 3))
    a[:, 1, 0] = [0, 1, 3, 4, 4]  # joint 1 moves 1, 2, 1, 0 units per frame
    b = np.zeros((4, 3, 3))
    b[:, 2, 1] = [0, 0, 5, 5]  # joint 2 jumps 5 units once
    b[:, 0, 2] = [0, 9, 0, 9]  # joint 0 (not a hand) is ignored
    assert gm.hand_peak_velocities([a, b], 20.0, (1, 2)).tolist() == [40.0, 100.0]


def test_hellinger():
    rng = np.random.default_rng(0)
    h = rng.random(20)
    assert gm.hellinger(h, h) == 0.0
    assert gm.hellinger(h, 3 * h) == pytest.approx(0.0, abs=1e-7)  # normalised
    assert gm.hellinger([1, 0], [0, 1]) == pytest.approx(1.0)
    assert gm.hellinger([0.5, 0.5], [1.0]) == pytest.approx(np.sqrt(1 - np.sqrt(0.5)))
    with pytest.raises(InputError):
        gm.hellinger([0, 0], [1])


def test_diversity_and_groups():
    a = np.zeros((10, 3, 3))
    off = np.array([3.0, 4.0, 0.0])
    assert gm.diversity([a, a + off]) == pytest.approx(5.0)
    assert gm.diversity([a, a + off, a + 2 * off]) == pytest.approx((5 + 10 + 5) / 3)
    assert gm.diversity([a, a]) == 0.0
    g = gm.sample_groups(["u1", "u1_2", "u1_3", "u2", "clip_01", "clip_02"])
    assert g == {"u1": [0, 1, 2]}


def test_adherence():
    x = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
    r = gm.adherence(x, 2 * x + 1)
    assert r["pearson_r"] == pytest.approx(1.0) and r["slope"] == pytest.approx(2.0)
    assert r["mae"] == pytest.approx(np.mean(x + 1))
    assert np.isnan(gm.adherence(x, np.ones(5))["pearson_r"])


def test_resample_positions_linear():
    p = _line(lambda t: 2 * t, n=61, fps=60.0)
    q = gm.resample_positions(p, 60.0, 20.0)
    assert q.shape == (20, 2, 3)
    np.testing.assert_allclose(q[:, 1, 0], 2 * np.arange(20) / 20.0, atol=1e-12)


def test_frechet_distance_gaussians():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4000, 3))
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-6)
    # equal covariance, shifted mean: |d|^2
    assert frechet_distance(a, a + [1.0, 2.0, 0.0]) == pytest.approx(5.0, rel=1e-6)
    # 1-D: (mu1-mu2)^2 + (s1-s2)^2
    b = rng.normal(size=(4000, 1))
    assert frechet_distance(b, 3 * b) == pytest.approx(4 * b.mean() ** 2 + 4 * b.var(ddof=1), rel=1e-9)


def test_chunk_frames():
    x = np.arange(20, dtype=np.float32)[:, None]
    c = chunk_frames(x, 8, 4)
    assert c.shape == (4, 8, 1) and c[1, 0, 0] == 4
    assert chunk_frames(x[:5], 8, 4).shape == (0, 8, 1)


@pytest.fixture(scope="module")
def fgd_model(tmp_path_factory):
    import torch

    from text2behaviour.core.train import TrainConfig, Trainer
    from text2behaviour.evaluation.fgd import FGDModel

    root = tmp_path_factory.mktemp("fgd")
    for i in range(4):
        write_bvh(root / "bvh" / f"c{i}.bvh", synthetic_motion(200, fps=20, seed=i))
    cfg = FGDTrainConfig(model=FGDConfig(hidden=32, latent_channels=4),
                         train=TrainConfig(max_steps=120, batch_size=16, lr=3e-3, log_every=20, ckpt_every=120,
                                           eval_every=120))
    task = FGDTask(root / "bvh", cfg)
    before = task.evaluate(0, root)
    res = Trainer(task, cfg.train, root / "run", progress=False).fit()
    after = task.evaluate(120, root)
    lines = [before, after]
    from text2behaviour.core.checkpoints import load_checkpoint
    from text2behaviour.evaluation.fgd import export_checkpoint

    path = export_checkpoint(load_checkpoint(res.checkpoint), root / "fgd.safetensors")
    torch.set_num_threads(1)
    return FGDModel.from_artifact(path), lines, root


def test_fgd_training_reduces_loss(fgd_model):
    _, lines, _ = fgd_model
    before, after = lines
    assert after["eval_l1"] < 0.7 * before["eval_l1"]
    assert after["eval_velocity"] < before["eval_velocity"]


def test_fgd_self_near_zero_and_grows_with_noise(fgd_model):
    model, _, _ = fgd_model
    rng = np.random.default_rng(1)
    seqs = [synthetic_motion(300, fps=20, seed=10 + i).positions() for i in range(4)]
    feats = model.features(seqs, 20.0)
    assert feats.shape[1] == 4 * 7  # latent channels x (30 // 2 // 2)
    assert model.distance(seqs, seqs, 20.0) < 1e-6
    d = [model.distance(seqs, [s + rng.normal(0, sd, s.shape) for s in seqs], 20.0) for sd in (0.5, 2.0, 8.0)]
    assert 0 < d[0] < d[1] < d[2]
