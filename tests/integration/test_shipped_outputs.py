"""The shipped models' outputs (TTS mel + timings, Griffin-Lim wav, gesture samples and BVH
channels) equal the committed fixture: refactors must not change what users get.

Bit-identical on a machine whose fingerprint (torch, numpy, CPU model) matches the one that
wrote the fixture; elsewhere (another CPU sums float32 in another order, and 40 recurrent
gesture frames carry the difference along) within rtol = atol = 1e-4, still far below any
change of model or code (a retrained model moves them by O(1)).
Regenerate with `.venv/bin/python -m tests.integration.shipped_outputs`
only for an intended change (see that module)."""

import numpy as np
import pytest

from tests.integration.shipped_outputs import FIXTURE, MODELS, compute, fingerprint

TOL = 1e-4  # across machines only


@pytest.fixture(scope="module")
def pinned():
    if not (MODELS / "tts-demo.safetensors").is_file() or not (MODELS / "gesture-demo.safetensors").is_file():
        pytest.skip("no shipped models in this checkout")
    ref = np.load(FIXTURE)
    return ref, compute()


@pytest.mark.parametrize("key", ["mel0", "timings0", "mel1", "timings1", "wav0", "motion", "bvh"])
def test_shipped_outputs_match_the_fixture(pinned, key):
    ref, now = pinned
    want, got = ref[key], now[key]
    assert got.shape == want.shape, f"{key}: shape {got.shape} != {want.shape}"
    if str(ref["fingerprint"]) == fingerprint():
        assert np.array_equal(got, want), f"{key}: max |diff| {np.abs(got - want).max():.3g} (must be 0 here)"
    else:
        np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL, err_msg=key)


def test_fixture_covers_breaths_fillers_and_motion():
    ref = np.load(FIXTURE)
    assert set(ref.files) >= {"mel0", "mel1", "wav0", "motion", "bvh", "fingerprint"}
    assert ref["wav0"].size == ref["mel0"].shape[1] * 256  # T mel frames -> T * hop samples
    assert ref["motion"].shape[:2] == (2, 40) and not np.array_equal(ref["motion"][0], ref["motion"][1])
