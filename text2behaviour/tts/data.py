"""Corpus preparation and the training dataset (training never phonemizes).

`prepare(corpus, out)` reads an LJSpeech-style corpus (metadata.csv with id|text[|text...] and
wavs/<id>.wav), runs the front end once and writes:
  out/manifest.jsonl   one line per utterance: id, text, normalized, tokens (symbols), mel, frames
                       (and pitch, and anchors when the corpus has annotations.jsonl: event_anchors)
  out/mels/<id>.npy    (n_mels, T) float32 natural-log mel (core MelSpec)
  out/pitch/<id>.npy   (T,) float32 log F0 per mel frame, NaN unvoiced (tts/pitch.py; unless pitch=False)
  out/stats.json       per-band mel mean/std, voiced log-F0 mean/std, counts, hours, MelSpec, front end
  out/symbols.json     the symbol table (list)
"""

from __future__ import annotations

import json
import os
import re
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.config import from_dict, to_dict
from text2behaviour.core.errors import AudioError, InputError, TextError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.io import ensure_dir, write_json_atomic, write_npy_atomic, write_text_atomic
from text2behaviour.tts.text.frontend import FrontendConfig, analyze, warm_cache
from text2behaviour.tts.text.symbols import SymbolTable, default_symbols

__all__ = ["prepare", "read_metadata", "write_prepared", "TTSDataset", "expected_durations", "duration_class",
           "read_annotations", "event_anchors"]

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


class _Writer:
    """Streams prepared utterances to disk: mel files as they come, running band sums for the
    statistics, one short manifest line each. Memory does not grow with the corpus's audio."""

    def __init__(self, out: Path, melspec: MelSpec) -> None:
        self.out, self.melspec = ensure_dir(out), melspec
        ensure_dir(out / "mels")
        self.total = np.zeros(melspec.n_mels)
        self.sq = np.zeros(melspec.n_mels)
        self.frames = 0
        self.pitch = np.zeros(3)  # voiced frames, sum and sum of squares of their log F0
        self.pitched = 0  # utterances with a pitch file
        self.lines: list[str] = []

    def add(self, it: dict, frames: int, band_sum: np.ndarray, band_sq: np.ndarray,
            pitch: np.ndarray | None = None) -> None:
        self.total += band_sum
        self.sq += band_sq
        self.frames += frames
        rec = {"id": it["id"], "text": it["text"], "normalized": it.get("normalized", it["text"]),
               "tokens": list(it["tokens"]), "mel": f"mels/{it['id']}.npy", "frames": int(frames)}
        if it.get("anchors"):
            rec["anchors"] = it["anchors"]
        if pitch is not None:
            self.pitch += pitch
            self.pitched += 1
            rec["pitch"] = f"pitch/{it['id']}.npy"
        self.lines.append(json.dumps(rec, ensure_ascii=False))

    def finish(self, frontend: FrontendConfig, symbols: SymbolTable, skipped: list[str]) -> dict:
        if not self.frames:
            raise InputError(f"{self.out}: nothing to write (every utterance was skipped)")
        mean = self.total / self.frames
        std = np.sqrt(np.maximum(self.sq / self.frames - mean**2, 1e-8))
        stats = {
            "utterances": len(self.lines), "frames": self.frames, "hours": self.frames / self.melspec.fps / 3600,
            "mel_mean": mean.round(6).tolist(), "mel_std": std.round(6).tolist(), "melspec": self.melspec.to_dict(),
            "frontend": to_dict(frontend), "skipped": len(skipped), "skipped_examples": skipped[:20],
        }
        n, total, sq = self.pitch
        if self.pitched == len(self.lines) and n > 1:  # every utterance has its pitch
            mu = total / n
            stats["pitch"] = {"voiced_frames": int(n), "log_f0_mean": round(float(mu), 6),
                              "log_f0_std": round(float(np.sqrt(max(sq / n - mu**2, 1e-8))), 6)}
        write_text_atomic(self.out / "manifest.jsonl", "".join(x + "\n" for x in self.lines))
        write_json_atomic(self.out / "symbols.json", symbols.to_list())
        write_json_atomic(self.out / "stats.json", stats)
        return stats


def _band_stats(mel: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    return mel.shape[1], mel.sum(axis=1, dtype=np.float64), np.square(mel, dtype=np.float64).sum(axis=1)


def _pitch_stats(lf0: np.ndarray) -> np.ndarray:
    v = lf0[np.isfinite(lf0)].astype(np.float64)
    return np.array([len(v), v.sum(), np.square(v).sum()])


def write_prepared(out: str | os.PathLike, items: Iterable[dict], melspec: MelSpec, frontend: FrontendConfig,
                   symbols: SymbolTable | None = None, skipped: list[str] | None = None) -> dict:
    """Write manifest/mels/stats/symbols for items {id, text, normalized, tokens, mel: ndarray
    [, pitch: (T,) log F0 ndarray, NaN unvoiced]} (any iterable)."""
    symbols = symbols or default_symbols()
    w = _Writer(Path(out), melspec)
    for it in items:
        mel = np.asarray(it["mel"], dtype=np.float32)
        symbols.encode(it["tokens"])  # fail early on an unknown symbol
        write_npy_atomic(w.out / "mels" / f"{it['id']}.npy", mel)
        p = None
        if it.get("pitch") is not None:
            lf0 = np.asarray(it["pitch"], dtype=np.float32)
            if lf0.shape != (mel.shape[1],):
                raise InputError(f"{it['id']}: pitch has shape {lf0.shape}, the mel {mel.shape[1]} frames")
            write_npy_atomic(ensure_dir(w.out / "pitch") / f"{it['id']}.npy", lf0)
            p = _pitch_stats(lf0)
        w.add(it, *_band_stats(mel), p)
    return w.finish(frontend, symbols, skipped or [])


_EVENT_TOKENS = {"breath": lambda s: s == "[breath]", "pause": lambda s: s.startswith("[pause"),
                 "filler": lambda s: s in ("[uh]", "[um]")}


def read_annotations(corpus: Path) -> dict[str, list[dict]]:
    """corpus/annotations.jsonl (the demo recipe's: per utterance, its breath, filler and pause
    spans in seconds) -> {id: events}; {} when the corpus has none."""
    p = corpus / "annotations.jsonl"
    if not p.is_file():
        return {}
    out = {}
    for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip():
            try:
                rec = json.loads(line)
                out[rec["id"]] = rec.get("events", [])
            except (ValueError, KeyError, TypeError) as e:
                raise InputError(f"{p}:{n}: not an annotation record ({e})") from None
    return out


def event_anchors(tokens: list[str], events: list[dict], fps: float) -> list[list[int]] | None:
    """[[token index, first frame, end frame], ...] for the breath, filler and pause tokens, matched
    in order to the annotated events of the same type (a filler's word too); None when the two
    sequences disagree (the utterance then trains without anchors)."""
    idx = [i for i, s in enumerate(tokens) if any(f(s) for f in _EVENT_TOKENS.values())]
    evs = [e for e in events if e.get("type") in _EVENT_TOKENS]
    if len(idx) != len(evs):
        return None
    out = []
    for i, e in zip(idx, evs, strict=True):
        if not _EVENT_TOKENS[e["type"]](tokens[i]):
            return None
        if e["type"] == "filler" and e.get("token") and tokens[i] != f"[{e['token']}]":
            return None
        try:
            a, b = int(round(float(e["start"]) * fps)), int(round(float(e["end"]) * fps))
        except (KeyError, TypeError, ValueError):  # a malformed event: no anchors rather than wrong ones
            return None
        if b > a:
            out.append([i, a, b])
    return out


def _mel_job(job: tuple[str, str, str | None, dict, tuple | None]) -> tuple | str:
    """(wav path, mel path, pitch path or None, MelSpec dict, the cached mel's band statistics
    or None to make the mel) -> (frames, band sum, band sum of squares, pitch statistics or
    None) of what it wrote or reused, or an error."""
    from text2behaviour.core.audio import read_audio
    from text2behaviour.tts.pitch import frame_log_f0

    wav, dest, pitch_dest, spec, stats = job
    melspec = MelSpec.from_dict(spec)
    try:
        audio, _ = read_audio(wav, sample_rate=melspec.sample_rate)
    except AudioError as e:
        return str(e)
    if len(audio) < melspec.n_fft:
        return "audio too short"
    if stats is None:
        mel = melspec.mel_numpy(audio)
        write_npy_atomic(Path(dest), mel)
        stats = _band_stats(mel)
    if pitch_dest is None:
        return (*stats, None)
    lf0 = frame_log_f0(audio, melspec)[: stats[0]]
    lf0 = np.pad(lf0, (0, stats[0] - len(lf0)), constant_values=np.nan)
    write_npy_atomic(Path(pitch_dest), lf0)
    return (*stats, _pitch_stats(lf0))


def _cached_mel(path: Path, n_mels: int) -> tuple[int, np.ndarray, np.ndarray] | None:
    try:
        mel = np.load(path, mmap_mode="r")
    except (OSError, ValueError):
        return None
    if mel.ndim != 2 or mel.shape[0] != n_mels or mel.shape[1] < 1:
        return None
    return _band_stats(np.asarray(mel, dtype=np.float32))


def _cached_pitch(path: Path, frames: int) -> np.ndarray | None:
    try:
        lf0 = np.load(path)
    except (OSError, ValueError):
        return None
    return _pitch_stats(lf0) if lf0.shape == (frames,) else None


def prepare(corpus: str | os.PathLike, out: str | os.PathLike, text_column: int = 1, breaths: str = "marked",
            fillers: str = "marked", voice: str = "en-us", limit: int | None = None,
            melspec: MelSpec | None = None, jobs: int = 1, log: Callable[[str], None] | None = None,
            pitch: bool = True) -> dict[str, Any]:
    """LJSpeech-style corpus -> prepared folder. Returns the statistics (with 'skipped').

    Streams: mels (and, with `pitch`, each mel frame's log F0) go to disk as they are made
    (memory holds one utterance per worker plus the manifest text). Resumable: mels already
    written with the same MelSpec (recorded in out/mels/melspec.json) are reused, and so are
    pitch files of their length. `jobs` processes compute them in parallel; `log(msg)` reports
    progress.
    """
    corpus = Path(corpus)
    melspec = melspec or MelSpec()
    fe = FrontendConfig(breaths=breaths, fillers=fillers, voice=voice)
    rows = read_metadata(corpus / "metadata.csv", text_column)[: limit or None]
    symbols = default_symbols()
    notes = read_annotations(corpus)
    w = _Writer(Path(out), melspec)
    if pitch:
        ensure_dir(w.out / "pitch")
    spec = melspec.to_dict()
    stamp = w.out / "mels" / "melspec.json"
    reuse = stamp.is_file() and json.loads(stamp.read_text(encoding="utf-8")) == spec
    write_json_atomic(stamp, spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warm_cache([t for _, t in rows], voice=voice)  # one espeak batch
    entries, skipped = [], []  # (item, cached band statistics or None, mel job or None), in corpus order
    for uid, text in rows:
        wav = next((p for p in (corpus / "wavs" / f"{uid}.wav", corpus / f"{uid}.wav") if p.is_file()), None)
        if wav is None:
            skipped.append(f"{uid}: no wav")
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                utt = analyze(text, breaths=breaths, fillers=fillers, seed=0, voice=voice)
            symbols.encode(utt.symbols)
        except TextError as e:
            skipped.append(f"{uid}: {e}")
            continue
        it = {"id": uid, "text": text, "normalized": utt.normalized, "tokens": utt.symbols}
        if uid in notes:
            it["anchors"] = event_anchors(utt.symbols, notes[uid], melspec.fps)
        dest = w.out / "mels" / f"{uid}.npy"
        pdest = w.out / "pitch" / f"{uid}.npy" if pitch else None
        cached = _cached_mel(dest, melspec.n_mels) if reuse else None
        if cached is not None:
            p = _cached_pitch(pdest, cached[0]) if pdest else None
            if pdest is None or p is not None:
                entries.append((it, (*cached, p), None))
                continue
        entries.append((it, None, (str(wav), str(dest), str(pdest) if pdest else None, spec, cached)))
    jobs_todo = [j for _, _, j in entries if j]
    if log and len(jobs_todo) < len(entries):
        log(f"resuming: {len(entries) - len(jobs_todo)} of {len(entries)} utterances already written")
    results = _map(_mel_job, jobs_todo, jobs)
    done = 0
    for it, cached, job in entries:
        res = cached if job is None else next(results)
        if isinstance(res, str):
            skipped.append(f"{it['id']}: {res}")
        else:
            w.add(it, *res)
        if job is not None:
            done += 1
            if log and (done % 200 == 0 or done == len(jobs_todo)):
                log(f"[{done}/{len(jobs_todo)}] {'mels and pitch' if pitch else 'mels'}")
    return w.finish(fe, symbols, skipped)


def _map(fn: Callable, jobs: list, workers: int) -> Iterator:
    """fn over jobs in order, in `workers` processes when there is more than one."""
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as ex:
            yield from ex.map(fn, jobs, chunksize=8)
    else:
        yield from map(fn, jobs)


END_CLASS = "<end>"


def duration_class(symbol: str) -> str:
    """The duration class of a token: markup tokens, punctuation, stress, space, end, each on
    its own; every phone shares the class 'phone'."""
    if symbol.startswith("[") or symbol in " ˈˌ,.!?;:—…" or symbol == END_CLASS:
        return symbol
    return "phone"


def expected_durations(tokens: list[list[str]], frames: list[int]) -> dict[str, float]:
    """Mean frames per duration class, by non-negative least squares over the corpus:
    frames_u ~ sum over classes of count(u, class) x duration(class). A breath or a filler
    lasts many phones; a stress mark lasts nothing."""
    from scipy.optimize import nnls

    classes = sorted({duration_class(t) for toks in tokens for t in toks} | {END_CLASS})
    col = {c: j for j, c in enumerate(classes)}
    a = np.zeros((len(tokens), len(classes)))
    for u, toks in enumerate(tokens):
        for t in [*toks, END_CLASS]:
            a[u, col[duration_class(t)]] += 1
    d, _ = nnls(a, np.asarray(frames, dtype=np.float64))
    return {c: float(d[col[c]]) for c in classes}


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
        self.frontend = from_dict(FrontendConfig, self.stats.get("frontend", {}), "frontend")
        items = [json.loads(x) for x in (self.root / "manifest.jsonl").read_text(encoding="utf-8").splitlines() if x]
        self.items = [it for it in items if it["frames"] <= max_frames and len(it["tokens"]) + 1 <= max_tokens]
        if not self.items:
            raise InputError(f"{self.root}: no utterance within data.max_frames={max_frames} / "
                             f"data.max_tokens={max_tokens}")
        self.ids = [self.symbols.encode(it["tokens"]) for it in self.items]
        self.order = sorted(range(len(self.items)), key=lambda i: self.items[i]["frames"])
        self.mean = np.asarray(self.stats["mel_mean"], dtype=np.float32)[:, None]
        self.std = np.asarray(self.stats["mel_std"], dtype=np.float32)[:, None]
        self.durations = expected_durations([it["tokens"] for it in self.items], [it["frames"] for it in self.items])
        self.positions = [self._positions(it["tokens"]) for it in self.items]  # once, not per batch
        ps = self.stats.get("pitch")
        self.has_pitch = ps is not None and all("pitch" in it for it in self.items)
        self.pitch_stats = (float(ps["log_f0_mean"]), float(ps["log_f0_std"])) if self.has_pitch else None

    def __len__(self) -> int:
        return len(self.items)

    def mel(self, i: int) -> np.ndarray:
        """(n_mels, T) normalised mel of item i."""
        m = np.load(self.root / self.items[i]["mel"], mmap_mode="r")
        return (np.asarray(m, dtype=np.float32) - self.mean) / self.std

    def pitch(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(T,) normalised log F0 of item i and its (T,) voiced 0/1 mask. Unvoiced frames carry
        the contour linearly interpolated between the voiced frames beside them (held flat
        before the first and after the last; 0 with none voiced): a continuous contour for
        `model.pitch_frames`, which per-token pitch ignores (it averages voiced frames only)."""
        lf0 = np.load(self.root / self.items[i]["pitch"])
        voiced = np.isfinite(lf0)
        mu, sd = self.pitch_stats
        norm = np.zeros(len(lf0), np.float32)
        if voiced.any():
            at = np.flatnonzero(voiced)
            norm[:] = np.interp(np.arange(len(lf0)), at, (lf0[at] - mu) / sd)
        return norm, voiced.astype(np.float32)

    def sample(self, generator, batch_size: int) -> list[int]:
        """Indices of a length-bucketed batch: consecutive items in frame order from a random start."""
        import torch

        n = len(self.order)
        b = min(batch_size, n)
        start = int(torch.randint(0, n - b + 1, (1,), generator=generator))
        return self.order[start : start + b]

    def _positions(self, tokens: list[str]) -> np.ndarray:
        """(N,) expected centre of each token (end symbol included) as a fraction of the
        utterance, from the corpus-wide expected durations (`expected_durations`)."""
        toks = [*tokens, END_CLASS]
        d = np.array([self.durations.get(duration_class(t), 0.0) for t in toks]) + 1e-3
        c = np.cumsum(d)
        return ((c - d / 2) / c[-1]).astype(np.float32)

    def collate(self, idx: list[int], r: int) -> dict:
        """ids (B, N), token_lens (B,), mels (B, n_mels, T) (T multiple of r), mel_lens (B,), gate (B, T/r);
        with pitch files, pitch and voiced (B, T) (`pitch`); anchors: per item, the manifest's
        [token, first frame, end frame] of its annotated events ([] without)."""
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
        pos = torch.zeros(len(idx), n)
        for k, (x, m) in enumerate(zip(ids, mels, strict=False)):
            out_ids[k, : len(x)] = torch.tensor(x)
            pos[k, : len(x)] = torch.from_numpy(self.positions[idx[k]])
            out_mel[k, :, : m.shape[1]] = torch.from_numpy(m)
            gate[k, (m.shape[1] - 1) // r :] = 1.0  # the step holding the last frame, and after
        out = {"ids": out_ids, "token_lens": torch.tensor([len(x) for x in ids]), "mels": out_mel,
               "mel_lens": torch.tensor([m.shape[1] for m in mels]), "gate": gate, "token_pos": pos,
               "idx": list(idx), "anchors": [self.items[i].get("anchors") or [] for i in idx]}
        if self.has_pitch:
            out["pitch"], out["voiced"] = torch.zeros(len(idx), t), torch.zeros(len(idx), t)
            for k, i in enumerate(idx):
                p, v = self.pitch(i)
                out["pitch"][k, : len(p)], out["voiced"][k, : len(v)] = torch.from_numpy(p), torch.from_numpy(v)
        return out
