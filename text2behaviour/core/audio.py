"""Audio I/O: read (mono float32), resample, and write wav atomically."""

from __future__ import annotations

import io
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import AudioError
from text2behaviour.core.io import atomic_path, write_bytes_atomic

__all__ = ["read_audio", "resample", "write_wav", "wav_bytes", "pcm16_bytes", "audio_info", "MAX_SAMPLE"]

# Largest sample magnitude read (full scale is 1): a float file beyond it is not audio, and its
# squares overflow float32 in every feature computed from it
MAX_SAMPLE = 1000.0


def audio_info(path: str | os.PathLike) -> dict:
    """Sample rate, channels, frames, duration and format of an audio file."""
    import soundfile as sf

    p = Path(path)
    _check_file(p)
    try:
        info = sf.info(os.fsencode(p))  # bytes: a name with undecodable bytes opens too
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
        data, sr = sf.read(os.fsencode(p), dtype="float32", always_2d=True)
    except Exception as e:
        raise AudioError(f"{p}: not a readable audio file ({_short(e)})") from e
    if data.shape[0] == 0:
        raise AudioError(f"{p}: audio file is empty (0 samples)")
    wav = data.mean(axis=1).astype(np.float32)
    if not np.all(np.isfinite(wav)):
        raise AudioError(f"{p}: audio contains NaN or infinite samples")
    peak = float(np.max(np.abs(wav)))
    if peak > MAX_SAMPLE:
        raise AudioError(f"{p}: samples reach {peak:.3g}, beyond the +-{MAX_SAMPLE:g} a float file may hold "
                         "(full scale is 1)")
    _warn_if_truncated(p, len(data), int(sr))
    if sample_rate is not None and sample_rate != sr:
        wav = resample(wav, sr, sample_rate)
        sr = sample_rate
    return wav, int(sr)


def _warn_if_truncated(p: Path, frames: int, sr: int) -> None:
    """A warning naming the file when a RIFF/WAVE's data chunk says more audio than the file
    holds (a copy cut short: libsndfile reads what is there without a word)."""
    try:
        with open(os.fsencode(p), "rb") as f:
            head = f.read(65536)
            size = os.fstat(f.fileno()).st_size
    except OSError:
        return
    if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
        return
    pos, block = 12, None
    while pos + 8 <= len(head):
        cid, n = head[pos:pos + 4], struct.unpack("<I", head[pos + 4:pos + 8])[0]
        if cid == b"fmt " and pos + 22 <= len(head):
            block = struct.unpack("<H", head[pos + 20:pos + 22])[0]
        if cid == b"data":
            if block and n not in (0, 0xFFFFFFFF) and n > size - (pos + 8) + block:  # 0 / ~0: a streamed wav
                warnings.warn(f"{p}: truncated wav: its header says {n // block / sr:.2f} s of audio, the file "
                              f"holds {frames / sr:.2f} s", stacklevel=3)
            return
        pos += 8 + n + (n & 1)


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


_BLOCK = 1 << 18  # samples converted at a time when writing: memory does not grow with the length


def _pcm16(x: np.ndarray) -> bytes:
    """float samples -> little-endian 16-bit PCM bytes, exactly as libsndfile converts them
    (clip to [-1, 1], round x * 2^31 to a 32-bit integer, keep its top 16 bits)."""
    y = np.rint(np.clip(x, -1.0, 1.0).astype(np.float64) * 2147483648.0)
    return (np.clip(y, -2147483648.0, 2147483647.0).astype(np.int64) >> 16).astype("<i2").tobytes()


def pcm16_bytes(wav: np.ndarray) -> bytes:
    """A float waveform as the 16-bit PCM bytes write_wav writes (converted block by block)."""
    x = np.asarray(wav, dtype=np.float32).reshape(-1)
    return b"".join(_pcm16(x[s : s + _BLOCK]) for s in range(0, len(x), _BLOCK))


def _checked(wav: np.ndarray, sample_rate: int, where: str) -> np.ndarray:
    x = np.asarray(wav, dtype=np.float32).reshape(-1)
    for s in range(0, len(x), _BLOCK):
        if not np.isfinite(x[s : s + _BLOCK]).all():
            raise AudioError(f"{where}: refusing to write a waveform with NaN or infinite samples")
    if int(sample_rate) < 1:
        raise AudioError(f"{where}: invalid sample rate {sample_rate}")
    return x


def _write_pcm16(f, x: np.ndarray, sample_rate: int) -> None:
    """A 16-bit mono wav of x into the binary file object f, block by block."""
    import wave

    with wave.open(f, "wb") as w:  # closing the writer leaves f open
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(sample_rate))
        w.setnframes(len(x))
        for s in range(0, len(x), _BLOCK):
            w.writeframesraw(_pcm16(x[s : s + _BLOCK]))


def wav_bytes(wav: np.ndarray, sample_rate: int, subtype: str = "PCM_16", where: str = "wav") -> bytes:
    """A mono (samples,) float waveform as the bytes of a wav file. Values are clipped to [-1, 1]."""
    x = _checked(wav, sample_rate, where)
    buf = io.BytesIO()
    if subtype == "PCM_16":
        _write_pcm16(buf, x, sample_rate)
    else:
        import soundfile as sf

        sf.write(buf, np.clip(x, -1.0, 1.0), int(sample_rate), format="WAV", subtype=subtype)
    return buf.getvalue()


def write_wav(path: str | os.PathLike, wav: np.ndarray, sample_rate: int, subtype: str = "PCM_16") -> Path:
    """Write a mono (samples,) float waveform as wav, atomically and fsynced. Values are clipped
    to [-1, 1]. 16-bit PCM (the default) is converted and written in blocks, so writing an
    hour of audio needs no second copy of it."""
    if subtype != "PCM_16":
        return write_bytes_atomic(path, wav_bytes(wav, sample_rate, subtype, where=str(path)))
    x = _checked(wav, sample_rate, str(path))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            _write_pcm16(f, x, sample_rate)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def _check_file(p: Path) -> None:
    if not p.exists():
        raise AudioError(f"{p}: file not found")
    if p.is_dir():
        raise AudioError(f"{p}: is a folder, not an audio file")
    if p.stat().st_size == 0:
        raise AudioError(f"{p}: file is empty (0 bytes)")


def _short(e: Exception) -> str:
    if isinstance(getattr(e, "error_string", None), str):  # libsndfile's own words, without the (bytes) name
        return e.error_string.strip() or type(e).__name__
    msg = str(e).strip().splitlines()
    return msg[-1] if msg else type(e).__name__
