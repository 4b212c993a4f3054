"""recipes/demo/calibrate_timing.py's choice: the largest of the three deviations (each in units of
issue 30's tolerance) is minimised, not their sum."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "recipes" / "demo"))
from calibrate_timing import deviations, score  # noqa: E402

TRAIN = {"r0": 0.42, "best_lag_s": -0.25, "speech_pause_ratio": 1.5}


def _set(r0, lag, ratio):
    return {"r0": r0, "best_lag_s": lag, "speech_pause_ratio": ratio}


def test_deviations_are_in_units_of_each_tolerance():
    d = deviations(_set(0.37, 0.05, 1.8), TRAIN)
    assert d == pytest.approx((0.5, 1.0, 1.0))


def test_the_worst_deviation_decides():
    lopsided = _set(0.36, -0.25, 1.56)  # r 0.06 off (0.6), ratio 4 % (0.2): sum 0.8, worst 0.6
    even = _set(0.38, -0.25, 1.65)  # r 0.04 off (0.4), ratio 10 % (0.5): sum 0.9, worst 0.5
    assert sum(deviations(lopsided, TRAIN)) < sum(deviations(even, TRAIN))
    assert score(even, TRAIN) < score(lopsided, TRAIN)
    assert score(_set(0.42, -0.25, 1.5), TRAIN) == 0.0

