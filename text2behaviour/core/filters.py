"""Numpy filters shared by the engines that must not import scipy at inference (DECISIONS 2026-12-15)."""

from __future__ import annotations

import numpy as np

__all__ = ["gaussian_smooth"]


def gaussian_smooth(x: np.ndarray, sigma: float, axis: int = 0) -> np.ndarray:
    """Zero-phase Gaussian filter of `x` along `axis` (standard deviation `sigma` samples, kernel
    cut at 4 sigma, edges repeated): scipy.ndimage.gaussian_filter1d(mode="nearest") in numpy,
    so inference does not import scipy (tests/unit/test_gesture_smoothing.py compares them)."""
    r = int(4.0 * sigma + 0.5)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    x = np.moveaxis(np.asarray(x), axis, -1)
    pad = np.concatenate([np.repeat(x[..., :1], r, -1), x, np.repeat(x[..., -1:], r, -1)], -1)
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * r + 1, axis=-1)
    return np.moveaxis(win @ k[::-1], -1, axis)
