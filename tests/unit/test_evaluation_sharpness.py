"""evaluation/sharpness.py: its measures fall when the spectrum is blurred, as a regression-trained
TTS blurs it, and they do not depend on the level or the sample rate of the input."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from text2behaviour.core.features import MelSpec
from text2behaviour.core.spectral import GriffinLimConfig, mel_to_wav
from text2behaviour.evaluation.sharpness import sharpness

SR = 22050


def _voiced(seconds=1.5, f0=130.0):
    """A vowel-like harmonic complex with vibrato and syllable-rate loudness changes."""
    t = np.arange(int(seconds * SR)) / SR
    phase = 2 * np.pi * np.cumsum(f0 * (1 + 0.03 * np.sin(2 * np.pi * 5 * t))) / SR
    env = 0.5 + 0.5 * np.sin(2 * np.pi * 4 * t) ** 2
    x = sum(np.sin(k * phase) / k for k in range(1, 40))
    return (0.1 * env * x).astype(np.float32)


@pytest.fixture(scope="module")
def resynth():
    spec = MelSpec(n_mels=256)
    mel = spec.mel_numpy(_voiced())
    gl = GriffinLimConfig(n_iter=16)
    return {name: mel_to_wav(m.astype(np.float32), spec, gl) for name, m in (
        ("sharp", mel), ("freq", gaussian_filter1d(mel, 1.0, axis=0)), ("time", gaussian_filter1d(mel, 1.0, axis=1)))}


def test_blurring_over_bands_lowers_the_contrast_and_over_frames_the_modulation(resynth):
    s = {k: sharpness(w, SR) for k, w in resynth.items()}
    assert s["freq"]["spectral_contrast_db"] < 0.8 * s["sharp"]["spectral_contrast_db"], s
    assert s["time"]["temporal_modulation_db"] < 0.9 * s["sharp"]["temporal_modulation_db"], s
    assert all(v["active_frames"] > 100 for v in s.values())


def test_level_and_sample_rate_do_not_change_it():
    import librosa

    x = _voiced()
    a = sharpness(x, SR)
    b = sharpness(0.25 * x, SR)
    c = sharpness(librosa.resample(x, orig_sr=SR, target_sr=24000), 24000)
    for k in ("spectral_contrast_db", "temporal_modulation_db"):
        assert b[k] == pytest.approx(a[k], rel=0.03)  # the log floor (1e-5) aside
        assert c[k] == pytest.approx(a[k], rel=0.05)


def test_too_short_is_nan_not_an_error():
    s = sharpness(np.zeros(300, np.float32), SR)
    assert s["active_frames"] == 0 and np.isnan(s["spectral_contrast_db"])
