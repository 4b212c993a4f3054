"""The shipped models' outputs (TTS mel + timings, Griffin-Lim wav, gesture samples and BVH
channels) equal the committed fixture: refactors must not change what users get.

The outputs are those of the default engines (numpy: tts/runtime.py, core/spectral_numpy.py,
gesture/runtime.py). Bit-identical on a machine that has its own file in
tests/fixtures/shipped_outputs/ (same numpy and CPU model). Elsewhere another CPU sums float32
in another order, so the arrays are compared within a fraction of each array's range: 1e-4 of
it for the mels, timings and motion (measured across an Intel Xeon and an AMD EPYC: up to 3e-5;
numpy against torch engines: 4e-5), 5e-3 for the Griffin-Lim waveform, whose 32 phase-retrieval
iterations amplify float32 rounding: a 6e-6 mel difference became 4e-4 of the 0.41 peak across
those CPUs on the torch engines, and the numpy engines differ from the torch ones by 2.4e-3 to
3.5e-3 of it. Any change of model or code moves them by orders of magnitude more (a retrained
model by O(1) of the range). Add a machine, or regenerate after an intended change, with
`.venv/bin/python -m tests.integration.shipped_outputs` (see that module)."""

import numpy as np
import pytest

from tests.integration.shipped_outputs import FIXTURES, MODELS, compute, reference

KEYS = ["mel0", "timings0", "mel1", "timings1", "wav0", "motion", "bvh"]
TOL = {"wav0": 5e-3}  # fraction of the array's peak, across machines only
DEFAULT_TOL = 1e-4


@pytest.fixture(scope="module")
def pinned():
    if not (MODELS / "tts-demo.safetensors").is_file() or not (MODELS / "gesture-demo.safetensors").is_file():
        pytest.skip("no shipped models in this checkout")
    ref, own = reference()
    return ref, own, compute()


@pytest.mark.parametrize("key", KEYS)
def test_shipped_outputs_match_the_fixture(pinned, key):
    ref, own, now = pinned
    want, got = ref[key], now[key]
    assert got.shape == want.shape, f"{key}: shape {got.shape} != {want.shape}"
    diff = float(np.abs(got - want).max())
    if own:
        assert diff == 0, f"{key}: max |diff| {diff:.3g} (must be 0 on the machine that wrote the fixture)"
    else:
        bound = TOL.get(key, DEFAULT_TOL) * float(np.abs(want).max())
        assert diff <= bound, f"{key}: max |diff| {diff:.3g} > {bound:.3g} (machine {ref['fingerprint']} wrote it)"


def test_fixtures_cover_breaths_fillers_and_motion():
    files = sorted(FIXTURES.glob("*.npz"))
    assert files
    for path in files:
        with np.load(path) as ref:
            assert set(ref.files) >= {*KEYS, "fingerprint"}, path.name
            assert ref["wav0"].size == ref["mel0"].shape[1] * 256  # T mel frames -> T * hop samples
            assert ref["motion"].shape[:2] == (2, 40) and not np.array_equal(ref["motion"][0], ref["motion"][1])
