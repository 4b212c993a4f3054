"""The shipped models' outputs (TTS mel + timings, Griffin-Lim wav, gesture samples and BVH
channels) match the committed fixture: refactors must not change what users get.

No comparison here is bit-exact across machines: two VMs that report the same CPU name and run
the same torch and numpy can still sum float32 in another order (a fresh AMD EPYC VM differed
from the fixture's AMD EPYC VM by 1.4e-14 in the BVH channels). Each array is judged within a
tolerance, a fraction of its own peak, set between two measured bounds:

- below it, the largest differences seen for the same code and models (SEEN: across machines,
  recorded; across the numpy and torch engines, measured again by every run here);
- above it, the smallest real change (CHANGES: another seed, a Griffin-Lim iteration fewer, one
  optimiser step of 1e-5 on every weight), each of which the pin must still catch.

Exactness stays where it is guaranteed: the same process computing twice.
Regenerate after an intended change with `.venv/bin/python -m tests.integration.shipped_outputs`."""

import numpy as np
import pytest

from tests.integration.shipped_outputs import FIXTURE, MODELS, compute, perturbed_artifact, reference

KEYS = ["mel0", "timings0", "marks0", "visemes0", "mel1", "timings1", "marks1", "visemes1", "wav0", "motion", "bvh"]

# Tolerance: max |difference| as a fraction of the fixture array's peak |value|.
TOL = {"mel0": 1e-4, "mel1": 1e-4, "timings0": 1e-4, "timings1": 1e-4, "wav0": 5e-3, "motion": 1e-4, "bvh": 1e-4,
       "marks0": 1e-4, "marks1": 1e-4, "visemes0": 1e-4, "visemes1": 1e-4}  # marks, visemes: the timings' own

# Largest differences seen across machines, same code and models, fraction of peak:
# Intel Xeon against AMD EPYC (session 7; mels, timings and motion up to 3e-5; the waveform 4e-4
# there on the torch engines, from a 6e-6 mel difference that 32 Griffin-Lim iterations amplify)
# and two AMD EPYC VMs (2026-12-24: 1.1e-16 in the BVH, 0 elsewhere).
SEEN_ACROSS_MACHINES = {"mel0": 3e-5, "mel1": 3e-5, "timings0": 3e-5, "timings1": 3e-5, "wav0": 4e-4,
                        "motion": 3e-5, "bvh": 3e-5, "marks0": 3e-5, "marks1": 3e-5, "visemes0": 3e-5,
                        "visemes1": 3e-5}  # marks and visemes: functions of the timings, as seen for them
# Measured 2026-12-24 (numpy against torch engines, one machine): mels 5e-7 and 1e-6, timings 0,
# wav0 2.6e-3, motion and BVH 2.8e-5. test_tolerances_hold_across_engines measures it each run.

# The real changes each tolerance must catch, with the keys they move (fraction of peak measured
# 2026-12-24): a gesture seed 8 for 7 (0.57), 31 Griffin-Lim iterations for 32 (3.4e-2), every
# TTS weight moved by +-1e-5 (the 256-band TTS: mels 9.2e-4, wav 5.2e-2; the 80-band one before
# it 2.7e-4 / 6.3e-4, 0.32), every gesture weight by +-1e-5 (9.4e-3), every TTS weight by +-4e-3
# (token boundaries move by a frame: timings 7.2e-3 / 5.0e-3 on the 2026-12-25 TTS, the mels change length).
CHANGES = {
    "gesture seed": ({"gesture_seed": 8}, ["motion", "bvh"]),
    "Griffin-Lim 31 iterations": ({"n_iter": 31}, ["wav0"]),
    "TTS weights +-1e-5": ({"tts_step": 1e-5}, ["mel0", "mel1", "wav0"]),
    "gesture weights +-1e-5": ({"gesture_step": 1e-5}, ["motion", "bvh"]),
    # large enough to move a rounded duration in both sentences (1e-3 moved sentence 0's only on
    # the 2026-12-25 TTS; 2e-3 no longer moved sentence 1's once its "um" lasts its minimum,
    # InferenceConfig.min_token_s)
    "TTS weights +-4e-3": ({"tts_step": 4e-3}, ["mel0", "mel1", "timings0", "timings1", "marks0", "marks1",
                                                "visemes0", "visemes1", "wav0"]),
}


def deviation(got: np.ndarray, want: np.ndarray) -> float:
    """max |got - want| / max |want| (inf when the shapes differ)."""
    if got.shape != want.shape:
        return float("inf")
    return float(np.abs(got - want).max() / max(float(np.abs(want).max()), 1e-30))


@pytest.fixture(scope="module")
def pinned():
    if not (MODELS / "tts-demo.safetensors").is_file() or not (MODELS / "gesture-demo.safetensors").is_file():
        pytest.skip("no shipped models in this checkout")
    return reference(), compute()


@pytest.mark.parametrize("key", KEYS)
def test_shipped_outputs_match_the_fixture(pinned, key):
    ref, now = pinned
    want, got = ref[key], now[key]
    assert got.shape == want.shape, f"{key}: shape {got.shape} != {want.shape}"
    dev = deviation(got, want)
    assert dev <= TOL[key], f"{key}: max |diff| {dev:.3g} of peak > {TOL[key]:.3g} (fixture: {ref['fingerprint']})"


def test_the_same_process_computes_the_same_bits(pinned):
    _, now = pinned
    again = compute()
    for key in KEYS:
        assert np.array_equal(again[key], now[key]), key


def test_tolerances_sit_above_every_difference_seen():
    for key in KEYS:
        assert TOL[key] >= 3 * SEEN_ACROSS_MACHINES[key], key  # a margin of 3x at least


def test_tolerances_hold_across_engines(pinned):
    """The torch engines sum in another order than the numpy ones: a real float-order change that
    the pin must let through (the cross-machine differences seen are smaller still)."""
    _, now = pinned
    other = compute(engine="torch")
    for key in KEYS:
        dev = deviation(other[key], now[key])
        assert dev <= TOL[key], f"{key}: torch engine differs by {dev:.3g} of the peak (tolerance {TOL[key]})"


@pytest.mark.parametrize("name", list(CHANGES))
def test_tolerances_catch_a_real_change(pinned, tmp_path, name):
    _, now = pinned
    variant, keys = CHANGES[name]
    variant = dict(variant)
    for kind, model in (("tts", "tts-demo"), ("gesture", "gesture-demo")):
        step = variant.pop(f"{kind}_step", None)
        if step is not None:
            variant[f"{kind}_path"] = perturbed_artifact(MODELS / f"{model}.safetensors",
                                                         tmp_path / f"{model}.safetensors", step=step)
    changed = compute(**variant)
    for key in keys:
        dev = deviation(changed[key], now[key])
        assert dev > 2 * TOL[key], f"{name}: {key} moved by only {dev:.3g} of the peak (tolerance {TOL[key]})"
    for key in set(KEYS) - set(keys):  # and nothing else moves: the pin names the stage that changed
        assert np.array_equal(changed[key], now[key]), f"{name}: {key} moved"


def test_fixture_covers_breaths_fillers_and_motion():
    with np.load(FIXTURE) as ref:
        assert set(ref.files) >= {*KEYS, "fingerprint"}
        assert ref["wav0"].size == ref["mel0"].shape[1] * 256  # T mel frames -> T * hop samples
        assert ref["motion"].shape[:2] == (2, 40) and not np.array_equal(ref["motion"][0], ref["motion"][1])
