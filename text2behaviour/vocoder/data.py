"""Vocoder training data: random segments cut on the fly.

Two layouts of a data folder:
- "wav": audio files (wav/flac/ogg, searched recursively). Each is resampled once to the
  MelSpec rate into a cache of float32 .npy files (memory-mapped, so a large corpus never
  sits in RAM) with a manifest.jsonl; or read straight from the files when caching is off.
  Inputs are the MelSpec mels of the segments themselves (copy synthesis).
- "pairs": fine-tuning on teacher-forced TTS mels. NAME.npy holds a (n_mels, T) log-mel that
  a TTS model produced with teacher forcing for NAME.wav; the generator learns to map the
  TTS mel to the real audio (wav length must be T * hop within a few frames).

Batches are drawn from a torch.Generator, so step s always sees the same segments.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from text2behaviour.core.audio import read_audio
from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.io import ensure_dir, write_text_atomic

__all__ = ["AUDIO_SUFFIXES", "find_audio", "detect_mode", "SegmentDataset", "open_dataset"]

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg")
_MAX_FRAME_MISMATCH = 4  # frames a TTS mel may differ from len(wav) // hop (padding differences)


def find_audio(folder: str | os.PathLike) -> list[Path]:
    d = Path(folder)
    if not d.is_dir():
        raise InputError(f"{d}: data folder not found")
    files = sorted(p for p in d.rglob("*") if p.suffix.lower() in AUDIO_SUFFIXES and p.is_file())
    return [p for p in files if not any(part.startswith(".") for part in p.relative_to(d).parts)]


def _pairs(folder: Path) -> list[tuple[Path, Path]]:
    out = []
    for npy in sorted(folder.rglob("*.npy")):
        for suf in AUDIO_SUFFIXES:
            wav = npy.with_suffix(suf)
            if wav.is_file():
                out.append((npy, wav))
                break
    return out


def detect_mode(folder: str | os.PathLike, mode: str = "auto") -> str:
    """'pairs' when the folder holds NAME.npy beside NAME.wav (and mode is auto), else 'wav'."""
    if mode not in ("auto", "wav", "pairs"):
        raise InputError(f"data_mode must be auto, wav or pairs, got {mode!r}")
    if mode != "auto":
        return mode
    return "pairs" if _pairs(Path(folder)) else "wav"


@dataclass
class _Item:
    name: str
    wav: np.ndarray  # (samples,) float32 at the MelSpec rate (possibly memory-mapped)
    mel: np.ndarray | None = None  # (n_mels, T) for pairs


class SegmentDataset:
    """Random (mel, wav) training segments from a list of utterances."""

    def __init__(self, items: list[_Item], spec: MelSpec, segment_size: int, mode: str) -> None:
        if not items:
            raise InputError("no training utterances")
        if segment_size % spec.hop_length:
            raise InputError(f"segment_size {segment_size} must be a multiple of hop {spec.hop_length}")
        self.items, self.spec, self.segment_size, self.mode = items, spec, segment_size, mode
        self.lengths = torch.tensor([float(max(len(it.wav), 1)) for it in items])

    def __len__(self) -> int:
        return len(self.items)

    @property
    def seconds(self) -> float:
        return float(self.lengths.sum()) / self.spec.sample_rate

    def batch(self, batch_size: int, generator: torch.Generator, device: str = "cpu"):
        """-> (mel (B, n_mels, S / hop), wav (B, S)); files drawn in proportion to their length."""
        return self.load(self.draw(batch_size, generator), device)

    def draw(self, batch_size: int, generator: torch.Generator) -> list[tuple[int, int]]:
        """(file index, first frame) of each segment of a batch."""
        hop, seg = self.spec.hop_length, self.segment_size
        idx = torch.multinomial(self.lengths, batch_size, replacement=True, generator=generator)
        out = []
        for i in idx.tolist():
            room = max(len(self.items[i].wav) // hop - seg // hop, 0)
            out.append((i, int(torch.randint(room + 1, (1,), generator=generator))))
        return out

    def load(self, picks: list[tuple[int, int]], device: str | torch.device = "cpu"):
        """The segments `picks` (from `draw`) as (mel (B, n_mels, S / hop), wav (B, S))."""
        hop, seg = self.spec.hop_length, self.segment_size
        wavs, mels = [], []
        for i, f0 in picks:
            it = self.items[i]
            w = np.zeros(seg, np.float32)
            piece = np.asarray(it.wav[f0 * hop : f0 * hop + seg], dtype=np.float32)
            w[: len(piece)] = piece
            wavs.append(w)
            if it.mel is not None:
                m = np.full((self.spec.n_mels, seg // hop), np.log(self.spec.log_floor), np.float32)
                part = np.asarray(it.mel[:, f0 : f0 + seg // hop], dtype=np.float32)
                m[:, : part.shape[1]] = part
                mels.append(m)
        wav = torch.from_numpy(np.stack(wavs)).to(device)
        if mels:
            mel = torch.from_numpy(np.stack(mels)).to(device)
        else:
            mel = self.spec.mel(wav)
        return mel, wav


def _cached_wavs(files: list[Path], spec: MelSpec, cache_dir: Path | None, root: Path) -> list[_Item]:
    """Resample each file once into cache_dir (reused while size and mtime match)."""
    if cache_dir is None:
        return [_Item(p.stem, read_audio(p, spec.sample_rate)[0]) for p in files]
    ensure_dir(cache_dir)
    man_path = cache_dir / "manifest.jsonl"
    old = {}
    if man_path.exists():
        for line in man_path.read_text(encoding="utf-8").splitlines():
            try:
                r = json.loads(line)
                old[r["source"]] = r
            except (json.JSONDecodeError, KeyError):
                continue
    items, rows = [], []
    for i, p in enumerate(files):
        st = p.stat()
        key = str(p.resolve())
        r = old.get(key)
        npy = cache_dir / f"{i:06d}-{p.stem[:40]}.npy"
        if not (r and r["size"] == st.st_size and r["mtime"] == st.st_mtime and r["sr"] == spec.sample_rate
                and (cache_dir / r["file"]).exists()):
            wav, _ = read_audio(p, spec.sample_rate)
            tmp = npy.with_suffix(".tmp.npy")
            np.save(tmp, wav.astype(np.float32))
            os.replace(tmp, npy)
            r = {"source": key, "file": npy.name, "size": st.st_size, "mtime": st.st_mtime,
                 "sr": spec.sample_rate, "samples": int(len(wav)), "rel": str(p.relative_to(root))}
        rows.append(r)
        items.append(_Item(p.stem, np.load(cache_dir / r["file"], mmap_mode="r")))
    text = "".join(json.dumps(r) + "\n" for r in rows)
    if not man_path.exists() or man_path.read_text(encoding="utf-8") != text:  # a warm cache is only read
        write_text_atomic(man_path, text)
    return items


def _pair_items(pairs: list[tuple[Path, Path]], spec: MelSpec) -> list[_Item]:
    items = []
    for npy, wavp in pairs:
        try:
            mel = np.load(npy, mmap_mode="r")
        except (ValueError, OSError) as e:
            raise InputError(f"{npy}: not a readable .npy mel ({e})") from e
        if mel.ndim != 2 or mel.shape[0] != spec.n_mels:
            raise InputError(f"{npy}: expected a ({spec.n_mels}, T) log-mel, got shape {tuple(mel.shape)}")
        wav, _ = read_audio(wavp, spec.sample_rate)
        n = len(wav) // spec.hop_length
        if abs(n - mel.shape[1]) > _MAX_FRAME_MISMATCH:
            raise InputError(
                f"{npy}: {mel.shape[1]} mel frames but {wavp.name} has {n} frames of audio "
                f"(hop {spec.hop_length}); the mel must be teacher-forced on this recording"
            )
        t = min(n, mel.shape[1])
        items.append(_Item(npy.stem, wav[: t * spec.hop_length], np.asarray(mel[:, :t], np.float32)))
    return items


def open_dataset(
    folder: str | os.PathLike,
    spec: MelSpec,
    segment_size: int,
    mode: str = "auto",
    cache_dir: str | os.PathLike | None = None,
    valid_files: int = 1,
) -> tuple[SegmentDataset, list[_Item]]:
    """-> (training segments, held-out utterances). Holds out the last `valid_files` files
    when at least two files would remain for training; otherwise validates on training files."""
    root = Path(folder)
    mode = detect_mode(root, mode)
    if mode == "pairs":
        pairs = _pairs(root)
        if not pairs:
            raise InputError(f"{root}: no NAME.npy + NAME.wav pairs found (data_mode = pairs)")
        items = _pair_items(pairs, spec)
    else:
        files = find_audio(root)
        if not files:
            raise InputError(f"{root}: no audio files ({', '.join(AUDIO_SUFFIXES)}) found")
        items = _cached_wavs(files, spec, Path(cache_dir) if cache_dir else None, root)
    if valid_files > 0 and len(items) - valid_files >= 2:
        train, valid = items[:-valid_files], items[-valid_files:]
    else:
        train, valid = items, items[:1]
    return SegmentDataset(train, spec, segment_size, mode), valid
