"""Speech control features for the gesture model, computed from a waveform at the motion frame
timestamps t_k = offset + k / fps (the same function for natural and vocoded audio:
docs/ARCHITECTURE.md).

The waveform (any sample rate) is resampled to `ControlConfig.sample_rate`; frame k is the
Hann-windowed n_fft samples centred on round(t_k * sr) (zero beyond the signal, so there is
always a frame for every motion frame). Features per frame:
- `n_mels` log-mel bands: natural log of the mel-filtered STFT magnitude, floored at
  `log_floor` (silence gives log(floor), never -inf);
- optional log RMS energy of the windowed frame (same floor);
- optional pitch: log2(f0 / 100 Hz) from YIN where the frame's energy is above
  `voicing_db` relative to the loudest frame (and above an RMS of 1e-4), else 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from text2behaviour.core.config import DictMixin
from text2behaviour.core.errors import AudioError, ConfigError
from text2behaviour.core.features import mel_filterbank

__all__ = ["ControlConfig", "speech_features", "resample_period", "silence_features", "context_windows"]

_CHUNK = 2048  # frames analysed at once: bounds memory for long recordings


@dataclass(frozen=True)
class ControlConfig(DictMixin):
    dict_name = "control"

    n_mels: int = 27
    sample_rate: int = 16000
    n_fft: int = 1024
    fmin: float = 0.0
    fmax: float = 8000.0
    log_floor: float = 1e-5
    energy: bool = False
    pitch: bool = False
    voicing_db: float = -40.0
    # context frames before / after the current one. The model's MoGlowConfig.control_past /
    # control_future (and its control_window = past + 1 + future) are the ones used: training
    # and default_meta copy them here so the stored metadata agrees.
    past: int = 5
    future: int = 20  # look-ahead (1 s at 20 fps)

    def __post_init__(self) -> None:
        if self.fmax > self.sample_rate / 2:
            raise ConfigError(f"control.fmax {self.fmax} is above Nyquist ({self.sample_rate / 2})")
        for name in ("n_mels", "sample_rate", "n_fft"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"control.{name} must be positive")
        if self.past < 0 or self.future < 0:
            raise ConfigError("control.past and control.future must be >= 0")

    @property
    def n_features(self) -> int:
        return self.n_mels + int(self.energy) + int(self.pitch)


_MEL_CACHE: dict[ControlConfig, np.ndarray] = {}


def _mel_basis(cfg: ControlConfig) -> np.ndarray:
    if cfg not in _MEL_CACHE:
        _MEL_CACHE[cfg] = mel_filterbank(cfg.sample_rate, cfg.n_fft, cfg.n_mels, cfg.fmin, cfg.fmax)
    return _MEL_CACHE[cfg]


def speech_features(
    wav: np.ndarray,
    sr: int,
    fps: float = 20.0,
    cfg: ControlConfig | None = None,
    n_frames: int | None = None,
    offset_s: float = 0.0,
    first: int = 0,
    start: int = 0,
) -> np.ndarray:
    """(samples,) waveform at `sr` Hz -> (n_frames, cfg.n_features) float32 at `fps`.

    n_frames defaults to round(len(wav) / sr * fps) (the motion length for that audio).
    first, start: the frames are frames first.. of a take of which `wav` is the part from sample
    `start` on (a multiple of resample_period(sr, cfg)), so a stream analyses only the audio near
    its new frames and gets what analysing the whole take gives, up to the resampler's float
    rounding, away from the part's start (RESAMPLE_MARGIN_S in gesture/stream.py). Not for a
    pitch feature (its tracker frames the whole signal).
    """
    cfg = cfg or ControlConfig()
    x = np.asarray(wav, dtype=np.float32)
    if x.ndim == 2:
        x = x.mean(axis=1) if x.shape[1] < x.shape[0] else x.mean(axis=0)
    if x.ndim != 1:
        raise AudioError(f"expected a mono waveform, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise AudioError("waveform contains NaN or infinite samples")
    if sr <= 0 or fps <= 0:
        raise AudioError(f"sample rate and fps must be positive (sr={sr}, fps={fps})")
    if n_frames is None:
        n_frames = int(round(len(x) / sr * fps))
    if start % resample_period(sr, cfg) or (start and cfg.pitch):
        raise AudioError(f"a part from sample {start} cannot be analysed alone (resampling period "
                         f"{resample_period(sr, cfg)}{', pitch feature' if cfg.pitch else ''})")
    if sr != cfg.sample_rate and len(x):
        import soxr

        x = soxr.resample(x, sr, cfg.sample_rate).astype(np.float32, copy=False)
    sra = cfg.sample_rate
    half = cfg.n_fft // 2
    win = np.hanning(cfg.n_fft + 1)[:-1].astype(np.float32)
    basis = _mel_basis(cfg)
    centres = np.rint((offset_s + (first + np.arange(n_frames)) / fps) * sra).astype(np.int64) - start * sra // sr
    out = np.empty((n_frames, cfg.n_features), dtype=np.float32)
    rms_all = np.empty(n_frames, dtype=np.float32)
    ar = np.arange(cfg.n_fft) - half
    src = x if len(x) else np.zeros(1, np.float32)
    for s in range(0, n_frames, _CHUNK):
        c = np.clip(centres[s : s + _CHUNK], -half, len(x) + half)
        q = c[:, None] + ar[None, :]  # sample indices; zeros outside the signal (no padded copy of it)
        frames = np.where((q >= 0) & (q < len(x)), src[q.clip(0, len(src) - 1)], np.float32(0)) * win
        mag = np.abs(np.fft.rfft(frames, axis=-1)).astype(np.float32)
        out[s : s + _CHUNK, : cfg.n_mels] = np.log(np.maximum(mag @ basis.T, cfg.log_floor))
        rms_all[s : s + _CHUNK] = np.sqrt((frames**2).mean(-1))
    k = cfg.n_mels
    if cfg.energy:
        out[:, k] = np.log(np.maximum(rms_all, cfg.log_floor))
        k += 1
    if cfg.pitch:
        out[:, k] = _pitch(x, sra, centres, rms_all, cfg)
    return out


def resample_period(sr: int, cfg: ControlConfig) -> int:
    """Input samples per whole number of resampled ones (a part of a take that starts at a
    multiple of it resamples onto the same grid as the whole take)."""
    return sr // math.gcd(int(sr), int(cfg.sample_rate))


def _pitch(x: np.ndarray, sr: int, centres: np.ndarray, rms: np.ndarray, cfg: ControlConfig) -> np.ndarray:
    if len(x) < cfg.n_fft or len(centres) == 0:
        return np.zeros(len(centres), np.float32)
    import librosa

    hop = max(1, sr // 100)
    f0 = librosa.yin(x, fmin=60.0, fmax=500.0, sr=sr, frame_length=cfg.n_fft, hop_length=hop, center=True)
    t = np.arange(len(f0)) * hop
    f = np.interp(centres, t, f0)
    ref = max(float(rms.max()), cfg.log_floor)
    voiced = (20 * np.log10(np.maximum(rms, cfg.log_floor) / ref) > cfg.voicing_db) & (rms > 1e-4)
    return np.where(voiced, np.log2(np.maximum(f, 1.0) / 100.0), 0.0).astype(np.float32)


def silence_features(cfg: ControlConfig | None = None) -> np.ndarray:
    """(n_features,) the feature vector of digital silence (used to pad beyond the audio)."""
    cfg = cfg or ControlConfig()
    v = [np.log(cfg.log_floor)] * cfg.n_mels
    if cfg.energy:
        v.append(np.log(cfg.log_floor))
    if cfg.pitch:
        v.append(0.0)
    return np.asarray(v, dtype=np.float32)


def context_windows(feats: np.ndarray, past: int, future: int, pad: np.ndarray | None = None) -> np.ndarray:
    """(T, C) -> (T, past + 1 + future, C): window k holds frames k - past .. k + future, with
    `pad` (C,) (default zeros) before the start and after the end, so every frame has a window
    (no look-ahead truncation)."""
    f = np.asarray(feats)
    T, C = f.shape
    p = np.zeros(C, f.dtype) if pad is None else np.asarray(pad, f.dtype)
    full = np.concatenate([np.broadcast_to(p, (past, C)), f, np.broadcast_to(p, (future, C))])
    # a read-only view of the padded features (T + past + future rows), not a (T, W, C) copy
    return np.lib.stride_tricks.sliding_window_view(full, past + 1 + future, axis=0).transpose(0, 2, 1)
