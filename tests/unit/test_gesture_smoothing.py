"""The numpy Gaussian smoothing of sampled gesture features equals scipy's gaussian_filter1d."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from text2behaviour.core.filters import gaussian_smooth


@pytest.mark.parametrize("sigma", [0.5, 1.0, 2.7])
@pytest.mark.parametrize("n", [1, 3, 40])
def test_matches_scipy_nearest(sigma, n):
    x = np.random.default_rng(0).normal(size=(2, n, 5))
    ours = gaussian_smooth(x, sigma, axis=1)
    assert ours.shape == x.shape
    np.testing.assert_allclose(ours, gaussian_filter1d(x, sigma, axis=1, mode="nearest"), rtol=0, atol=1e-12)


def test_smooths_and_keeps_constants():
    x = np.zeros((50, 1))
    x[25] = 1.0
    y = gaussian_smooth(x, 1.0, axis=0)
    assert y[25, 0] < 0.5 and abs(y.sum() - 1.0) < 1e-12 and y[22, 0] > 0 and y[20, 0] == 0  # cut at 4 sigma
    np.testing.assert_allclose(gaussian_smooth(np.full((30, 2), 3.0), 2.0), 3.0, atol=1e-12)


@pytest.mark.parametrize("sigma, sizes", [(1.0, [2, 4, 1, 10, 0, 3]), (2.0, [1] * 7 + [20]), (0.5, [30])])
def test_stream_smoother_equals_smoothing_everything_at_once(sigma, sizes):
    from text2behaviour.gesture.smoothing import StreamSmoother

    x = np.random.default_rng(1).normal(size=(sum(sizes) + 5, 3))
    sm = StreamSmoother(sigma)
    parts, a = [], 0
    for k in sizes:
        out = sm.push(x[a : a + k])
        a += k
        assert sum(map(len, parts)) + len(out) == max(0, a - sm.lookahead)  # holds back `lookahead` frames
        parts.append(out)
    parts.append(sm.push(x[a:], final=True))
    assert sm.finished
    np.testing.assert_allclose(np.concatenate(parts), gaussian_smooth(x, sigma, axis=0), rtol=0, atol=1e-6)


def test_stream_smoother_without_smoothing_and_after_the_end():
    from text2behaviour.core.errors import InputError
    from text2behaviour.gesture.smoothing import StreamSmoother

    x = np.arange(12.0).reshape(6, 2)
    sm = StreamSmoother(0)
    assert sm.lookahead == 0
    np.testing.assert_array_equal(np.concatenate([sm.push(x[:4]), sm.push(x[4:], final=True)]), x)
    with pytest.raises(InputError, match="finished"):
        sm.push(x)
    with pytest.raises(InputError, match="smoothing"):
        StreamSmoother(-1)
