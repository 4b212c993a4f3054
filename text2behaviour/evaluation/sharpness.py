"""How sharp a voice's spectrum is: the fine structure a regression-trained TTS tends to blur.

Both measures analyse the waveform on one fixed 256-band log-mel (MelSpec(n_mels=256) at
22 050 Hz, whatever the model's own representation), over the active frames (within 40 dB of
the loudest), so a model, its teacher and real speech are compared on the same footing:

- spectral_contrast_db: per frame, the standard deviation over bands of the log-mel minus its
  5-band moving average (harmonic peaks against the valleys between them), in dB, averaged;
- temporal_modulation_db: the mean absolute frame-to-frame change of each band, in dB
  (onsets, glottal and formant movement; a smoothed spectrum changes slowly).

The teacher's speech smoothed by one band or one frame loses both (tests/unit/test_evaluation_sharpness.py);
report a model's figures as ratios to its teacher's on the same sentences.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sharpness", "ANALYSIS_BANDS"]

ANALYSIS_BANDS = 256
_DB = 20 / np.log(10)  # natural-log magnitude -> dB


def _log_mel(wav: np.ndarray, sample_rate: int) -> np.ndarray:
    from text2behaviour.core.features import MelSpec

    spec = MelSpec(n_mels=ANALYSIS_BANDS)
    x = np.asarray(wav, dtype=np.float32)
    if sample_rate != spec.sample_rate:
        import librosa

        x = librosa.resample(x, orig_sr=sample_rate, target_sr=spec.sample_rate).astype(np.float32)
    return spec.mel_numpy(x).astype(np.float64)  # (bands, T) natural log


def sharpness(wav: np.ndarray, sample_rate: int) -> dict[str, float]:
    """{"spectral_contrast_db", "temporal_modulation_db", "active_frames"} of one waveform."""
    m = _log_mel(wav, sample_rate)
    if m.shape[1] < 3:
        return {"spectral_contrast_db": float("nan"), "temporal_modulation_db": float("nan"), "active_frames": 0}
    energy = np.log(np.exp(m).sum(0))
    active = energy >= energy.max() - 40 / _DB
    k = np.ones(5) / 5
    padded = np.pad(m, ((2, 2), (0, 0)), mode="edge")
    smooth = np.stack([np.convolve(padded[:, t], k, mode="valid") for t in range(m.shape[1])], axis=1)
    contrast = (m - smooth).std(axis=0)[active].mean() * _DB
    both = active[1:] & active[:-1]
    modulation = np.abs(np.diff(m, axis=1))[:, both].mean() * _DB if both.any() else float("nan")
    return {"spectral_contrast_db": float(contrast), "temporal_modulation_db": float(modulation),
            "active_frames": int(active.sum())}
