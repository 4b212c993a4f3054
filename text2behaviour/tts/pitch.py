"""Frame pitch for the TTS's explicit F0 path (FastPitch-style, per token).

    lf0 = frame_log_f0(audio, melspec)      # (T,) float32 natural-log Hz, NaN where unvoiced

One value per mel frame of `melspec` (core/features.py frames a signal of N samples into N // hop
frames, frame k centred on sample k * hop + hop / 2), from librosa's probabilistic YIN over
50-500 Hz (both RHVoice teachers and real adult speakers fall inside). `prepare tts` writes it
beside each mel (pitch/<id>.npy) with the corpus's voiced mean and standard deviation in
stats.json; training averages it over each token's frames (tts.layers.token_pitch; DurationTacotron with
`pitch = true`), and the model predicts that per-token pitch when it speaks.
"""

from __future__ import annotations

import numpy as np

from text2behaviour.core.features import MelSpec

__all__ = ["frame_log_f0", "FMIN", "FMAX"]

FMIN, FMAX = 50.0, 500.0


def frame_log_f0(audio: np.ndarray, melspec: MelSpec) -> np.ndarray:
    """(N,) float audio at melspec.sample_rate -> (N // hop,) float32 log F0, NaN when unvoiced."""
    import librosa

    hop = melspec.hop_length
    t = len(audio) // hop
    y = np.asarray(audio, dtype=np.float32)[hop // 2 :]  # pyin centres frame k on sample k * hop
    frame = max(melspec.n_fft, int(2.2 * melspec.sample_rate / FMIN))
    if len(y) < frame // 2 + 1:
        return np.full(t, np.nan, np.float32)
    f0, voiced, _ = librosa.pyin(y, fmin=FMIN, fmax=FMAX, sr=melspec.sample_rate, frame_length=frame,
                                 hop_length=hop, resolution=0.25, center=True)
    out = np.full(t, np.nan, np.float32)
    n = min(t, len(f0))
    f0 = np.where(voiced[:n], f0[:n], np.nan)
    out[:n] = np.log(f0).astype(np.float32)
    return out

