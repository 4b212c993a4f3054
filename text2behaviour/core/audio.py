"""Audio I/O: read (mono float32), resample, and write wav atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import AudioError
from text2behaviour.core.io import write_bytes_atomic

__all__ = ["read_audio", "resample", "write_wav", "wav_bytes", "audio_info"]


def audio_info(path: str | os.PathLike) -> dict:
    """Sample rate, channels, frames, duration and format of an audio file."""
    import soundfile as sf

    p = Path(path)
    _check_file(p)
    try:
        info = sf.info(str(p))
    except Exception as e:  # soundfile raises LibsndfileError / RuntimeError
        raise AudioError(f"{p}: not a readable audio file ({_short(e)})") from e
    return {
        "path": str(p),
        "sample_rate": int(info.samplerate),
        "channels": int(info.channels),
        "frames": int(info.frames),
        "duration_s": float(info.frames) / info.samplerate if info.samplerate else 0.0,
        "format": info.format,
        "subtype": info.subtype,
    }


def read_audio(path: str | os.PathLike, sample_rate: int | None = None) -> tuple[np.ndarray, int]:
    """Read wav/flac/ogg (anything libsndfile reads) -> ((samples,) float32 mono, sample_rate).

    Channels are averaged. When `sample_rate` is given the signal is resampled to it.
    """
    import soundfile as sf

    p = Path(path)
    _check_file(p)
    try:
        data, sr = sf.read(str(p), dtype="float32", always_2d=True)
    except Exception as e:
        raise AudioError(f"{p}: not a readable audio file ({_short(e)})") from e
    if data.shape[0] == 0:
        raise AudioError(f"{p}: audio file is empty (0 samples)")
    wav = data.mean(axis=1).astype(np.float32)
    if not np.all(np.isfinite(wav)):
        raise AudioError(f"{p}: audio contains NaN or infinite samples")
    if sample_rate is not None and sample_rate != sr:
        wav = resample(wav, sr, sample_rate)
        sr = sample_rate
    return wav, int(sr)


def resample(wav: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    """(samples,) float32 at sr_in -> float32 at sr_out (soxr high quality)."""
    if sr_in == sr_out:
        return np.asarray(wav, dtype=np.float32)
    if sr_in <= 0 or sr_out <= 0:
        raise AudioError(f"invalid sample rates {sr_in} -> {sr_out}")
    import soxr

    return soxr.resample(np.asarray(wav, dtype=np.float32), sr_in, sr_out, quality="HQ").astype(
        np.float32
    )


def wav_bytes(wav: np.ndarray, sample_rate: int, subtype: str = "PCM_16", where: str = "wav") -> bytes:
    """A mono (samples,) float waveform as the bytes of a wav file. Values are clipped to [-1, 1]."""
    import io

    import soundfile as sf

    x = np.asarray(wav, dtype=np.float32).reshape(-1)
    if not np.all(np.isfinite(x)):
        raise AudioError(f"{where}: refusing to write a waveform with NaN or infinite samples")
    buf = io.BytesIO()
    sf.write(buf, np.clip(x, -1.0, 1.0), int(sample_rate), format="WAV", subtype=subtype)
    return buf.getvalue()


def write_wav(path: str | os.PathLike, wav: np.ndarray, sample_rate: int, subtype: str = "PCM_16") -> Path:
    """Write a mono (samples,) float waveform as wav, atomically. Values are clipped to [-1, 1]."""
    return write_bytes_atomic(path, wav_bytes(wav, sample_rate, subtype, where=str(path)))


def _check_file(p: Path) -> None:
    if not p.exists():
        raise AudioError(f"{p}: file not found")
    if p.is_dir():
        raise AudioError(f"{p}: is a folder, not an audio file")
    if p.stat().st_size == 0:
        raise AudioError(f"{p}: file is empty (0 bytes)")


def _short(e: Exception) -> str:
    msg = str(e).strip().splitlines()
    return msg[-1] if msg else type(e).__name__
