import numpy as np
import pytest

from text2behaviour.core.errors import InputError


def _wav(seconds, sr, seed=0):
    return np.random.default_rng(seed).normal(0, 0.1, int(round(seconds * sr))).astype(np.float32)


@pytest.mark.parametrize("seconds, sr", [(1.0, 16000), (1.23, 22050), (0.52, 48000), (2.049, 44100)])
def test_output_length_equals_input_length(gm, seconds, sr):
    wav = _wav(seconds, sr)
    out = gm.sample(wav, sr, n_samples=2)
    assert out.shape == (2, round(len(wav) / sr * 20), gm.representation.dim)
    assert np.isfinite(out).all()
    bvh = gm.to_bvh(out[0])
    assert bvh.n_frames == out.shape[1] and bvh.skeleton.names == gm.skeleton.names


def test_seeded_sampling_is_deterministic(gm):
    wav = _wav(1.0, 16000)
    a = gm.sample(wav, 16000, seed=3, n_samples=3)
    b = gm.sample(wav, 16000, seed=3, n_samples=3)
    assert np.array_equal(a, b)
    c = gm.sample(wav, 16000, seed=4, n_samples=1)
    assert np.abs(a[0] - c[0]).max() > 1e-3
    # sample i of a batch is the single sample with seed + i (batching changes nothing)
    assert np.abs(a[1] - c[0]).max() < 1e-5
    # temperature 0 = the zero latent: identical across seeds and samples
    z0 = gm.sample(wav, 16000, temperature=0.0, seed=1, n_samples=2)
    z1 = gm.sample(wav, 16000, temperature=0.0, seed=9, n_samples=1)
    assert np.abs(z0[0] - z0[1]).max() < 1e-6 and np.abs(z0[0] - z1[0]).max() < 1e-6
    assert np.abs(z0[0] - a[0]).max() > 1e-3


def test_style_inputs_and_errors(gm):
    wav = _wav(1.0, 16000)
    n = 20
    base = gm.sample(wav, 16000, seed=0, style={"height": 0.5})
    hi = gm.sample(wav, 16000, seed=0, style={"height": 0.95, "speed": 0.2})
    assert np.abs(base - hi).max() > 1e-4
    # identity quantile table: physical value == quantile
    ph = gm.sample(wav, 16000, seed=0, style={"height": 0.95, "speed": 0.2}, style_units="physical")
    assert np.abs(ph - hi).max() < 1e-5
    curve = gm.sample(wav, 16000, seed=0, style_curve={"height": np.full(n, 0.95), "speed": np.full(n, 0.2)})
    assert np.abs(curve - hi).max() < 1e-5
    with pytest.raises(InputError, match="unknown style 'size'.*height, speed, radius, symmetry"):
        gm.sample(wav, 16000, style={"size": 0.5})
    with pytest.raises(InputError, match="expected 20"):
        gm.sample(wav, 16000, style_curve={"height": np.zeros(7)})
    with pytest.raises(InputError, match="0..1"):
        gm.sample(wav, 16000, style={"height": 1.5})
    assert gm.style_names == ["height", "speed", "radius", "symmetry"] and gm.fps == 20.0
    assert gm.sample(np.zeros(0, np.float32), 16000).shape[1] == 0


def test_physical_style_is_clamped_to_the_training_range(gm):
    # identity quantile table: the physical range is 0..1; beyond it the ends are used
    used, clamped = gm.clamp_style({"height": 7.0, "speed": -2.0, "radius": 0.25}, "physical")
    assert used == {"height": 1.0, "speed": 0.0, "radius": 0.25} and clamped == {"height": 7.0, "speed": -2.0}
    wav = _wav(1.0, 16000)
    far = gm.sample(wav, 16000, seed=0, style={"height": 7.0, "speed": -2.0}, style_units="physical")
    edge = gm.sample(wav, 16000, seed=0, style={"height": 1.0, "speed": 0.0}, style_units="physical")
    assert np.array_equal(far, edge)
    assert gm.clamp_style({"height": 0.3}) == ({"height": 0.3}, {})
    with pytest.raises(InputError, match="height.*0..1"):
        gm.clamp_style({"height": 1.5})
    with pytest.raises(InputError, match="unknown style 'size'"):
        gm.clamp_style({"size": 1.0}, "physical")


def test_smoothing_filters_over_time_only(gm):
    wav = _wav(2.0, 16000)
    raw = gm.sample(wav, 16000, seed=4, temperature=1.0, smoothing=0.0)
    sm = gm.sample(wav, 16000, seed=4, temperature=1.0, smoothing=1.0)
    assert sm.shape == raw.shape == (1, 40, raw.shape[2])
    jerk = [float(np.abs(np.diff(x[0], 3, axis=0)).mean()) for x in (raw, sm)]
    assert jerk[1] < 0.5 * jerk[0]
    assert np.allclose(sm.mean(1), raw.mean(1), atol=0.1 * raw.std())  # a low-pass keeps the level
    with pytest.raises(InputError, match="smoothing"):
        gm.sample(wav, 16000, smoothing=-1.0)
