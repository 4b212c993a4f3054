"""The one mel-spectrogram convention (MelSpec) and frame/second helpers.

MelSpec follows the HiFi-GAN convention shared by Tacotron 2, HiFi-GAN, Matcha-TTS and
Diff-TTSG: 22 050 Hz, n_fft 1024, hop 256, win 1024, 80 Slaney mel bands 0-8000 Hz, STFT
magnitude (not power), natural log clamped at 1e-5. The signal is reflect-padded by
(n_fft - hop) / 2 on both sides and framed without centring, so a signal of N samples gives
N // hop frames and frame k covers the samples around k * hop + hop / 2.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from text2behaviour.core.config import DictMixin
from text2behaviour.core.errors import IncompatibleError, InputError

__all__ = [
    "MelSpec",
    "frames_to_seconds",
    "seconds_to_frames",
    "frame_times",
    "num_frames",
    "mel_filterbank",
    "hz_to_mel",
    "mel_to_hz",
]


def frames_to_seconds(frames: float | np.ndarray, fps: float) -> float | np.ndarray:
    """Frame index (or count) at `fps` frames per second -> seconds."""
    if fps <= 0:
        raise InputError(f"fps must be positive, got {fps}")
    return frames / fps


def seconds_to_frames(seconds: float | np.ndarray, fps: float) -> int | np.ndarray:
    """Seconds -> nearest frame index at `fps` (round half to even, as numpy does)."""
    if fps <= 0:
        raise InputError(f"fps must be positive, got {fps}")
    out = np.rint(np.asarray(seconds, dtype=np.float64) * fps).astype(np.int64)
    return int(out) if out.ndim == 0 else out


def num_frames(duration_s: float, fps: float) -> int:
    """Frames that cover an utterance of `duration_s` seconds: round(D * fps) (the synchrony
    contract of docs/ARCHITECTURE.md)."""
    return int(round(duration_s * fps))


def frame_times(n: int, fps: float) -> np.ndarray:
    """(n,) timestamps t_k = k / fps in seconds."""
    return np.arange(n, dtype=np.float64) / fps


# Slaney's Auditory Toolbox mel scale: linear below 1 kHz (200/3 Hz per mel), logarithmic above
# (27 mels per factor 6.4). Written out here so that inference needs no librosa (whose import
# pulls in scipy.signal and numba); tests/unit/test_core_features.py checks it against librosa.
_F_SP = 200.0 / 3
_MIN_LOG_HZ = 1000.0
_MIN_LOG_MEL = _MIN_LOG_HZ / _F_SP
_LOGSTEP = math.log(6.4) / 27.0


def hz_to_mel(hz: float | np.ndarray, htk: bool = False) -> np.ndarray:
    """Frequencies in Hz -> mels (Slaney's scale, or HTK's 2595 log10(1 + f / 700))."""
    f = np.asarray(hz, dtype=np.float64)
    if htk:
        return 2595.0 * np.log10(1.0 + f / 700.0)
    log_part = _MIN_LOG_MEL + np.log(np.maximum(f, _MIN_LOG_HZ) / _MIN_LOG_HZ) / _LOGSTEP
    return np.where(f >= _MIN_LOG_HZ, log_part, f / _F_SP)


def mel_to_hz(mels: float | np.ndarray, htk: bool = False) -> np.ndarray:
    """Mels -> frequencies in Hz (inverse of hz_to_mel)."""
    m = np.asarray(mels, dtype=np.float64)
    if htk:
        return 700.0 * (10.0 ** (m / 2595.0) - 1.0)
    log_part = _MIN_LOG_HZ * np.exp(_LOGSTEP * (np.maximum(m, _MIN_LOG_MEL) - _MIN_LOG_MEL))
    return np.where(m >= _MIN_LOG_MEL, log_part, _F_SP * m)


def mel_filterbank(sr: float, n_fft: int, n_mels: int, fmin: float = 0.0, fmax: float | None = None,
                   htk: bool = False, norm: str | None = "slaney") -> np.ndarray:
    """(n_mels, n_fft // 2 + 1) float32 triangular mel filter bank, the same numbers as
    librosa.filters.mel (same operations in the same precision): triangles between
    n_mels + 2 points evenly spaced in mels from fmin to fmax (default sr / 2), each divided by
    its width in Hz / 2 when norm is "slaney" (constant energy per band), peak 1 when None."""
    if norm not in ("slaney", None):
        raise InputError(f"mel filter bank: norm must be 'slaney' or None, got {norm!r}")
    fmax = float(sr) / 2 if fmax is None else fmax
    fftfreqs = np.fft.rfftfreq(n=n_fft, d=1.0 / sr)
    mel_f = mel_to_hz(np.linspace(hz_to_mel(fmin, htk), hz_to_mel(fmax, htk), n_mels + 2), htk)
    fdiff = np.diff(mel_f)
    ramps = np.subtract.outer(mel_f, fftfreqs)
    lower = -ramps[:-2] / fdiff[:-1, None]
    upper = ramps[2:] / fdiff[1:, None]
    weights = np.maximum(0, np.minimum(lower, upper)).astype(np.float32)
    if norm == "slaney":
        weights *= (2.0 / (mel_f[2 : n_mels + 2] - mel_f[:n_mels]))[:, None]
    return weights


@dataclass(frozen=True)
class MelSpec(DictMixin):
    """Mel-spectrogram analysis settings; stored in every artifact that makes or eats mels."""

    dict_name = "MelSpec"

    sample_rate: int = 22050
    n_fft: int = 1024
    hop_length: int = 256
    win_length: int = 1024
    n_mels: int = 80
    fmin: float = 0.0
    fmax: float = 8000.0
    power: float = 1.0  # 1 = magnitude (HiFi-GAN), 2 = power
    log_floor: float = 1e-5
    mel_scale: str = "slaney"  # "slaney" or "htk"
    mel_norm: str | None = "slaney"

    def __post_init__(self) -> None:
        for name, hi in (("sample_rate", 384_000), ("n_fft", 65_536), ("hop_length", 65_536),
                         ("win_length", 65_536), ("n_mels", 512)):
            v = getattr(self, name)
            if type(v) is not int or not 0 < v <= hi:
                raise InputError(f"MelSpec: {name} must be a whole number in 1..{hi}, got {v!r}")
        for name in ("fmin", "fmax", "power", "log_floor"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"MelSpec: {name} must be a finite number, got {v!r}")
        if not (0 <= self.fmin < self.fmax) or self.power <= 0 or self.log_floor <= 0:
            raise InputError("MelSpec: needs 0 <= fmin < fmax, power > 0 and log_floor > 0")
        if self.win_length > self.n_fft:
            raise InputError(f"MelSpec: win_length {self.win_length} > n_fft {self.n_fft}")
        if self.fmax > self.sample_rate / 2:
            raise InputError(
                f"MelSpec: fmax {self.fmax} is above the Nyquist frequency {self.sample_rate / 2}"
            )
        if self.mel_scale not in ("slaney", "htk"):
            raise InputError(f"MelSpec: mel_scale must be 'slaney' or 'htk', got {self.mel_scale!r}")
        for name in ("sample_rate", "n_fft", "hop_length", "win_length", "n_mels"):
            if getattr(self, name) <= 0:
                raise InputError(f"MelSpec: {name} must be positive")

    # ----------------------------------------------------------------- description
    @property
    def fps(self) -> float:
        """Mel frames per second (86.13 for the default)."""
        return self.sample_rate / self.hop_length

    @property
    def pad(self) -> int:
        return (self.n_fft - self.hop_length) // 2

    @property
    def min_samples(self) -> int:
        """Shorter signals are zero-extended at the end to this many samples before framing:
        reflect padding needs more samples than the pad, and a frame needs a hop's worth."""
        return max(self.pad + 1, self.hop_length)

    def num_frames(self, n_samples: int) -> int:
        """Frames produced for a signal of `n_samples` samples (n // hop, at least 1)."""
        n = max(n_samples, self.min_samples)
        return (n + 2 * self.pad - self.n_fft) // self.hop_length + 1

    def diff(self, other: MelSpec) -> list[str]:
        """Names of fields that differ, each as 'name: mine != theirs'."""
        out = []
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if a != b and not (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b)):
                out.append(f"{f.name}: {a!r} != {b!r}")
        return out

    def check_compatible(self, other: MelSpec, mine: str = "this", theirs: str = "other") -> None:
        """Raise IncompatibleError naming every differing field."""
        d = self.diff(other)
        if d:
            raise IncompatibleError(f"MelSpec of {mine} and {theirs} differ: " + "; ".join(d))

    # ----------------------------------------------------------------- maths
    def mel_basis(self) -> np.ndarray:
        """(n_mels, n_fft // 2 + 1) float32 mel filter bank (librosa's numbers, see mel_filterbank):
        a copy of the one computed on the first call (2 ms; Griffin-Lim asks on every block)."""
        cache = _BASIS_CACHE.setdefault(self, {})
        if "numpy" not in cache:
            cache["numpy"] = mel_filterbank(self.sample_rate, self.n_fft, self.n_mels, self.fmin, self.fmax,
                                            htk=self.mel_scale == "htk", norm=self.mel_norm)
        return cache["numpy"].copy()

    def _basis_tensor(self, device, dtype):
        import torch

        key = (str(device), str(dtype))
        cache = _BASIS_CACHE.setdefault(self, {})
        if key not in cache:
            cache[key] = torch.from_numpy(self.mel_basis()).to(device=device, dtype=dtype)
        return cache[key]

    def _window(self, device, dtype):
        import torch

        key = ("win", str(device), str(dtype))
        cache = _BASIS_CACHE.setdefault(self, {})
        if key not in cache:
            cache[key] = torch.hann_window(self.win_length, device=device, dtype=dtype)
        return cache[key]

    def magnitude(self, wav):
        """(B, samples) or (samples,) waveform tensor -> (B, n_fft//2+1, T) STFT magnitude**power
        (framing and the short-input rule: core.spectral.stft)."""
        import torch

        from text2behaviour.core.spectral import stft  # spectral imports this module

        x = torch.as_tensor(wav)
        if not x.is_floating_point():
            x = x.float()
        squeeze = x.dim() == 1
        if squeeze:
            x = x.unsqueeze(0)
        if x.dim() != 2:
            raise InputError(f"MelSpec: expected (B, samples) waveform, got shape {tuple(x.shape)}")
        spec = stft(x, self)
        # sqrt(re^2 + im^2 + eps) as in HiFi-GAN keeps the gradient finite at zero magnitude.
        mag = torch.sqrt(spec.real.square() + spec.imag.square() + 1e-9)
        if self.power != 1.0:
            mag = mag.pow(self.power)
        return mag.squeeze(0) if squeeze else mag

    def mel(self, wav):
        """(B, samples) float waveform in [-1, 1] at `sample_rate` -> (B, n_mels, T) natural-log mel.

        Works on any device/dtype; a 1-D input gives (n_mels, T). T = num_frames(samples).
        """
        mag = self.magnitude(wav)
        mel = self._basis_tensor(mag.device, mag.dtype) @ mag
        return self.log(mel)

    def log(self, x):
        import torch

        return torch.log(torch.clamp(x, min=self.log_floor))

    def mel_numpy(self, wav: np.ndarray) -> np.ndarray:
        """Convenience: (samples,) numpy -> (n_mels, T) float32 numpy."""
        import torch

        with torch.no_grad():
            return self.mel(torch.from_numpy(np.ascontiguousarray(wav, dtype=np.float32))).numpy()


# Filter banks and windows keyed by the (frozen, hashable) MelSpec; built on first use.
_BASIS_CACHE: dict[MelSpec, dict[tuple | str, Any]] = {}  # "numpy": the bank; (device, dtype): tensors
