"""Corpus preparation and the training dataset (training never phonemizes).

`prepare(corpus, out)` reads an LJSpeech-style corpus (metadata.csv with id|text[|text...] and
wavs/<id>.wav), runs the front end once and writes:
  out/manifest.jsonl   one line per utterance: id, text, normalized, tokens (symbols), mel, frames
  out/mels/<id>.npy    (n_mels, T) float32 natural-log mel (core MelSpec)
  out/stats.json       per-band mel mean/std, counts, hours, MelSpec, front-end settings
  out/symbols.json     the symbol table (list)
"""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.errors import AudioError, InputError, TextError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.io import atomic_path, ensure_dir, write_json_atomic, write_text_atomic
from text2behaviour.tts.text.frontend import FrontendConfig, analyze, warm_cache
from text2behaviour.tts.text.symbols import SymbolTable, default_symbols

__all__ = ["prepare", "read_metadata", "write_prepared", "TTSDataset"]

_ID_RE = re.compile(r"^[\w.\-]+$")


def read_metadata(path: str | os.PathLike, text_column: int = 1) -> list[tuple[str, str]]:
    """metadata.csv (id|text|...) -> [(id, text)]. Raises InputError naming file and line."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: metadata.csv not found")
    out = []
    for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        cols = line.split("|")
        if len(cols) <= text_column or text_column < 1:
            raise InputError(f"{p}:{n}: expected id|text with the text in column {text_column}, got {line[:60]!r}")
        uid = cols[0].strip()
        if not _ID_RE.match(uid):
            raise InputError(f"{p}:{n}: utterance id {uid!r} is not a plain file name")
        out.append((uid, cols[text_column].strip()))
    if not out:
        raise InputError(f"{p}: no utterances")
    return out


def _save_npy(path: Path, arr: np.ndarray) -> None:
    with atomic_path(path, suffix=".npy") as tmp:
        with open(tmp, "wb") as f:
            np.save(f, arr)


def write_prepared(out: str | os.PathLike, items: list[dict], melspec: MelSpec, frontend: FrontendConfig,
                   symbols: SymbolTable | None = None, skipped: list[str] | None = None) -> dict:
    """Write manifest/mels/stats/symbols for items {id, text, normalized, tokens, mel: ndarray}."""
    out = ensure_dir(out)
    ensure_dir(out / "mels")
    symbols = symbols or default_symbols()
    total = np.zeros(melspec.n_mels)
    sq = np.zeros(melspec.n_mels)
    frames = 0
    lines = []
    for it in items:
        mel = np.asarray(it["mel"], dtype=np.float32)
        symbols.encode(it["tokens"])  # fail early on an unknown symbol
        rel = f"mels/{it['id']}.npy"
        _save_npy(out / rel, mel)
        total += mel.sum(axis=1, dtype=np.float64)
        sq += np.square(mel, dtype=np.float64).sum(axis=1)
        frames += mel.shape[1]
        lines.append(json.dumps({"id": it["id"], "text": it["text"], "normalized": it.get("normalized", it["text"]),
                                 "tokens": list(it["tokens"]), "mel": rel, "frames": int(mel.shape[1])}, ensure_ascii=False))
    if not frames:
        raise InputError(f"{out}: nothing to write (every utterance was skipped)")
    mean = total / frames
    std = np.sqrt(np.maximum(sq / frames - mean**2, 1e-8))
    stats = {
        "utterances": len(items), "frames": frames, "hours": frames / melspec.fps / 3600,
        "mel_mean": mean.round(6).tolist(), "mel_std": std.round(6).tolist(), "melspec": melspec.to_dict(),
        "frontend": frontend.__dict__, "skipped": len(skipped or []), "skipped_examples": (skipped or [])[:20],
    }
    write_text_atomic(out / "manifest.jsonl", "".join(x + "\n" for x in lines))
    write_json_atomic(out / "symbols.json", symbols.to_list())
    write_json_atomic(out / "stats.json", stats)
    return stats


def prepare(corpus: str | os.PathLike, out: str | os.PathLike, text_column: int = 1, breaths: str = "marked",
            fillers: str = "marked", voice: str = "en-us", limit: int | None = None,
            melspec: MelSpec | None = None) -> dict[str, Any]:
    """LJSpeech-style corpus -> prepared folder. Returns the statistics (with 'skipped')."""
    from text2behaviour.core.audio import read_audio

    corpus = Path(corpus)
    melspec = melspec or MelSpec()
    fe = FrontendConfig(breaths=breaths, fillers=fillers, voice=voice)
    rows = read_metadata(corpus / "metadata.csv", text_column)[: limit or None]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warm_cache([t for _, t in rows], voice=voice)  # one espeak batch
    items, skipped = [], []
    for uid, text in rows:
        wav = next((p for p in (corpus / "wavs" / f"{uid}.wav", corpus / f"{uid}.wav") if p.is_file()), None)
        if wav is None:
            skipped.append(f"{uid}: no wav")
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                utt = analyze(text, breaths=breaths, fillers=fillers, seed=0, voice=voice)
            audio, _ = read_audio(wav, sample_rate=melspec.sample_rate)
        except (TextError, AudioError) as e:
            skipped.append(f"{uid}: {e}")
            continue
        if len(audio) < melspec.n_fft:
            skipped.append(f"{uid}: audio too short")
            continue
        items.append({"id": uid, "text": text, "normalized": utt.normalized, "tokens": utt.symbols,
                      "mel": melspec.mel_numpy(audio)})
    return write_prepared(out, items, melspec, fe, skipped=skipped)


class TTSDataset:
    """A prepared folder: manifest, symbol table, stats; mels memory-mapped on demand."""

    def __init__(self, root: str | os.PathLike, max_frames: int = 1000, max_tokens: int = 300) -> None:
        self.root = Path(root)
        for name in ("manifest.jsonl", "stats.json", "symbols.json"):
            if not (self.root / name).is_file():
                raise InputError(f"{self.root}: not a prepared TTS folder (no {name}; run `t2b prepare tts`)")
        self.stats = json.loads((self.root / "stats.json").read_text(encoding="utf-8"))
        self.symbols = SymbolTable(json.loads((self.root / "symbols.json").read_text(encoding="utf-8")))
        self.melspec = MelSpec.from_dict(self.stats["melspec"])
        self.frontend = FrontendConfig(**self.stats.get("frontend", {}))
        items = [json.loads(x) for x in (self.root / "manifest.jsonl").read_text(encoding="utf-8").splitlines() if x]
        self.items = [it for it in items if it["frames"] <= max_frames and len(it["tokens"]) + 1 <= max_tokens]
        if not self.items:
            raise InputError(f"{self.root}: no utterance within data.max_frames={max_frames} / data.max_tokens={max_tokens}")
        self.ids = [self.symbols.encode(it["tokens"]) for it in self.items]
        self.order = sorted(range(len(self.items)), key=lambda i: self.items[i]["frames"])
        self.mean = np.asarray(self.stats["mel_mean"], dtype=np.float32)[:, None]
        self.std = np.asarray(self.stats["mel_std"], dtype=np.float32)[:, None]

    def __len__(self) -> int:
        return len(self.items)

    def mel(self, i: int) -> np.ndarray:
        """(n_mels, T) normalised mel of item i."""
        m = np.load(self.root / self.items[i]["mel"], mmap_mode="r")
        return (np.asarray(m, dtype=np.float32) - self.mean) / self.std

    def sample(self, generator, batch_size: int) -> list[int]:
        """Indices of a length-bucketed batch: consecutive items in frame order from a random start."""
        import torch

        n = len(self.order)
        b = min(batch_size, n)
        start = int(torch.randint(0, n - b + 1, (1,), generator=generator))
        return self.order[start : start + b]

    def collate(self, idx: list[int], r: int) -> dict:
        """ids (B, N), token_lens (B,), mels (B, n_mels, T) (T multiple of r), mel_lens (B,), gate (B, T/r)."""
        import torch

        mels = [self.mel(i) for i in idx]
        ids = [self.ids[i] for i in idx]
        n = max(len(x) for x in ids)
        t = max(m.shape[1] for m in mels)
        t = -(-t // r) * r
        pad = (np.log(self.melspec.log_floor) - self.mean[:, 0]) / self.std[:, 0]
        out_ids = torch.zeros(len(idx), n, dtype=torch.long)
        out_mel = torch.from_numpy(np.repeat(pad[None, :, None], len(idx), 0).repeat(t, 2).astype(np.float32))
        gate = torch.zeros(len(idx), t // r)
        for k, (x, m) in enumerate(zip(ids, mels, strict=False)):
            out_ids[k, : len(x)] = torch.tensor(x)
            out_mel[k, :, : m.shape[1]] = torch.from_numpy(m)
            gate[k, (m.shape[1] - 1) // r :] = 1.0  # the step holding the last frame, and after
        return {"ids": out_ids, "token_lens": torch.tensor([len(x) for x in ids]), "mels": out_mel,
                "mel_lens": torch.tensor([m.shape[1] for m in mels]), "gate": gate, "idx": list(idx)}
