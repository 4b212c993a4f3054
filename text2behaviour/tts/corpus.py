"""Spontaneous-speech corpus tools: breath detection, filler tagging, breath-group segmentation
and a resumable, parallel preparation of long recordings into an LJSpeech-layout corpus.

Breath detector (rule-based, 20 decisions per second): frames of 100 ms every 50 ms (audio
resampled to 16 kHz). A frame is breath-like when it is
- audible but well under speech: level above max(-70 dBFS, noise floor + 6 dB) and at least
  `below_speech_db` under the file's speech level (95th percentile of frame levels);
- noisy: zero-crossing rate >= `min_zcr` and spectral flatness (300-6000 Hz) >= `min_flatness`;
- not a fricative: spectral centroid <= `max_centroid_hz` (s/sh energy sits above ~4 kHz,
  inhalation noise around 0.5-3.5 kHz) and not voiced (energy below 300 Hz is a small share).
Runs of breath-like frames (gaps of one frame closed) lasting `min_s`..`max_s` are breaths.

Breath groups: words (with start/end seconds) are split at breaths and at pauses of at least
`min_pause_s`; groups over `max_s` are split at their widest inter-word gap, groups under
`min_s` are merged with a neighbour (a breath between them becomes a [breath] token).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.io import atomic_path, ensure_dir, write_json_atomic, write_text_atomic
from text2behaviour.tts.text.markup import FILLER_WORDS

__all__ = ["BreathConfig", "breath_features", "detect_breaths", "event_scores", "tag_fillers",
           "SegmentConfig", "segment_breath_groups", "read_timed_words", "recording_words",
           "prepare_spontaneous"]

RATE = 16000
HOP = RATE // 20  # 20 decisions per second


@dataclass
class BreathConfig:
    below_speech_db: float = 10.0
    min_zcr: float = 0.12
    min_flatness: float = 0.08
    max_centroid_hz: float = 3200.0
    max_low_ratio: float = 0.25  # share of 50-6000 Hz energy below 300 Hz
    min_s: float = 0.25
    max_s: float = 1.5


def breath_features(wav: np.ndarray, sr: int) -> dict[str, np.ndarray]:
    """Per 50 ms decision frame: db (dBFS), zcr (crossings per sample), flatness (0..1),
    centroid (Hz), low_ratio (0..1). Frame k covers [k*0.05 - 0.025, k*0.05 + 0.075) s."""
    from text2behaviour.core.audio import resample

    x = resample(np.asarray(wav, dtype=np.float32), sr, RATE).astype(np.float64)
    n = int(np.ceil(len(x) / HOP))
    win = 2 * HOP
    pad = np.pad(x, (HOP // 2, win + HOP))
    idx = np.arange(n)[:, None] * HOP + np.arange(win)[None, :]
    fr = pad[idx]  # (n, win)
    db = 10 * np.log10(np.mean(fr * fr, axis=1) + 1e-12)
    zcr = np.mean(np.abs(np.diff(np.signbit(fr), axis=1)), axis=1)
    spec = np.abs(np.fft.rfft(fr * np.hanning(win), axis=1)) ** 2 + 1e-12
    f = np.fft.rfftfreq(win, 1.0 / RATE)
    band = (f >= 300) & (f <= 6000)
    sb = spec[:, band]
    flat = np.exp(np.mean(np.log(sb), axis=1)) / np.mean(sb, axis=1)
    cen = (spec[:, band] * f[band]).sum(1) / sb.sum(1)
    wide = (f >= 50) & (f <= 6000)
    low = spec[:, (f >= 50) & (f < 300)].sum(1) / spec[:, wide].sum(1)
    return {"db": db, "zcr": zcr, "flatness": flat, "centroid": cen, "low_ratio": low}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.r_[False, mask, False].astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def detect_breaths(wav: np.ndarray, sr: int, cfg: BreathConfig | None = None) -> list[tuple[float, float]]:
    """Breath intervals (start_s, end_s) of a mono waveform (rules in the module docstring)."""
    cfg = cfg or BreathConfig()
    ft = breath_features(wav, sr)
    db = ft["db"]
    if len(db) < 3:
        return []
    speech = np.percentile(db, 95)
    floor = max(-70.0, np.percentile(db, 5) + 6.0)
    m = ((db > floor) & (db < speech - cfg.below_speech_db) & (ft["zcr"] >= cfg.min_zcr)
         & (ft["flatness"] >= cfg.min_flatness) & (ft["centroid"] <= cfg.max_centroid_hz)
         & (ft["low_ratio"] <= cfg.max_low_ratio))
    for a, b in _runs(~m):  # close one-frame gaps
        if b - a == 1 and a > 0 and b < len(m):
            m[a] = True
    step = HOP / RATE
    out = []
    for a, b in _runs(m):
        dur = (b - a) * step
        if cfg.min_s <= dur + 1e-9 <= cfg.max_s:
            out.append((round(a * step, 3), round(b * step, 3)))
    return out


def event_scores(detected: list[tuple[float, float]], truth: list[tuple[float, float]]) -> dict[str, float]:
    """Event-level precision/recall/F1: a detection is correct when it overlaps a true event;
    a true event is found when some detection overlaps it."""
    def hit(a, bs):
        return any(min(a[1], b[1]) > max(a[0], b[0]) for b in bs)

    tp_d = sum(hit(d, truth) for d in detected)
    tp_t = sum(hit(t, detected) for t in truth)
    p = tp_d / len(detected) if detected else 1.0
    r = tp_t / len(truth) if truth else 1.0
    return {"precision": p, "recall": r, "f1": 2 * p * r / (p + r) if p + r else 0.0,
            "detected": len(detected), "true": len(truth)}


_FILLERS = {**FILLER_WORDS, "uhh": "uh", "ah": "uh", "eh": "uh", "umm": "um", "mm": "um", "hmm": "um", "mhm": "um"}


def tag_fillers(words: list[str]) -> list[str]:
    """Transcript words -> the same words with filler words as [uh]/[um] tokens."""
    out = []
    for w in words:
        key = re.sub(r"[^a-z]", "", w.lower())
        out.append(f"[{_FILLERS[key]}]" if key in _FILLERS else w)
    return out


@dataclass
class SegmentConfig:
    min_s: float = 1.0
    max_s: float = 12.0
    min_pause_s: float = 0.3
    breath_lead_s: float = 0.6  # a breath ending this close before a group's first word opens it
    pad_s: float = 0.1


def segment_breath_groups(words: list[dict], breaths: list[tuple[float, float]],
                          cfg: SegmentConfig | None = None) -> list[dict[str, Any]]:
    """words [{word, start, end}] (seconds, in order) -> groups {start, end, text, words,
    breath_before}. Text has fillers tagged and [breath] where a merged breath lies inside."""
    cfg = cfg or SegmentConfig()
    words = [w for w in words if w["end"] > w["start"] >= 0]
    if not words:
        return []

    def breath_in(a: float, b: float) -> bool:
        return any(min(b, e) > max(a, s) for s, e in breaths)

    runs: list[list[int]] = [[0]]
    kinds: list[str] = []  # what separates run k from run k + 1: "breath" | "pause"
    for i in range(1, len(words)):
        a, b = words[i - 1]["end"], words[i]["start"]
        if breath_in(a - 0.05, b + 0.05) or b - a >= cfg.min_pause_s:
            kinds.append("breath" if breath_in(a - 0.05, b + 0.05) else "pause")
            runs.append([])
        runs[-1].append(i)

    def dur(r):
        return words[r[-1]]["end"] - words[r[0]]["start"]

    def split(r):  # at the widest gap until every piece fits
        if dur(r) <= cfg.max_s or len(r) < 2:
            return [r] if dur(r) <= cfg.max_s else []
        gaps = [words[r[k + 1]]["start"] - words[r[k]]["end"] for k in range(len(r) - 1)]
        k = int(np.argmax(gaps)) + 1
        return split(r[:k]) + split(r[k:])

    groups: list[list[int]] = []
    for r in runs:
        groups += split(r)
    merged: list[list[int]] = []
    for g in groups:
        if merged and (dur(merged[-1]) < cfg.min_s or dur(g) < cfg.min_s) and \
                words[g[-1]]["end"] - words[merged[-1][0]]["start"] <= cfg.max_s:
            merged[-1] = merged[-1] + g
        else:
            merged.append(g)
    out = []
    for g in merged:
        if dur(g) < cfg.min_s:
            continue
        first, last = words[g[0]], words[g[-1]]
        prev_end = words[g[0] - 1]["end"] if g[0] > 0 else 0.0
        next_start = words[g[-1] + 1]["start"] if g[-1] + 1 < len(words) else last["end"] + cfg.pad_s
        lead = [(s, e) for s, e in breaths
                if prev_end <= s and first["start"] - cfg.breath_lead_s <= e <= first["start"] + 0.05]
        start = lead[0][0] if lead else max(prev_end, first["start"] - cfg.pad_s)
        tokens = []
        for k, i in enumerate(g):
            if k and breath_in(words[i - 1]["end"] - 0.05, words[i]["start"] + 0.05):
                tokens.append("[breath]")
            tokens.append(words[i]["word"])
        text = " ".join(tag_fillers(tokens))
        end = min(last["end"] + cfg.pad_s, next_start)
        out.append({"start": round(float(max(start, 0.0)), 3), "end": round(float(end), 3),
                    "text": ("[breath] " if lead else "") + text, "words": len(g), "breath_before": bool(lead)})
    return out


def read_timed_words(path: str | os.PathLike) -> list[dict]:
    """Word timings from a transcript file -> [{word, start, end}] seconds. Formats: Google
    Cloud ASR JSON as in GENEA 2020 / Trinity ([{"alternatives": [{"words": [{"word",
    "start_time": "1.2s", "end_time": "1.5s"}]}]}]), a JSON list of {word, start, end}, or TSV
    lines `start<TAB>end<TAB>word`."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: transcript not found")
    text = p.read_text(encoding="utf-8")

    def sec(v, where):
        try:
            return float(str(v).rstrip("s"))
        except ValueError:
            raise InputError(f"{p}: {where}: time {v!r} is not a number of seconds") from None

    out = []
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(f"{p}: not valid JSON ({e.msg} at line {e.lineno})") from None
        items = data.get("results", data) if isinstance(data, dict) else data
        for k, it in enumerate(items):
            if isinstance(it, dict) and "alternatives" in it:
                for w in (it["alternatives"] or [{}])[0].get("words", []):
                    out.append({"word": w["word"], "start": sec(w["start_time"], f"item {k}"),
                                "end": sec(w["end_time"], f"item {k}")})
            elif isinstance(it, dict) and {"word", "start", "end"} <= set(it):
                out.append({"word": it["word"], "start": sec(it["start"], f"item {k}"),
                            "end": sec(it["end"], f"item {k}")})
            else:
                raise InputError(f"{p}: item {k} has neither 'alternatives' nor word/start/end")
    else:
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                cols = line.split("\t")
                if len(cols) < 3:
                    raise InputError(f"{p}:{n}: expected start<TAB>end<TAB>word")
                out.append({"word": cols[2].strip(), "start": sec(cols[0], f"line {n}"),
                            "end": sec(cols[1], f"line {n}")})
    return sorted(out, key=lambda w: w["start"])


def recording_words(transcript: str | os.PathLike, wav: np.ndarray, sr: int) -> list[dict]:
    """Word timings of one recording: read from a timed transcript (.json, .tsv), or for a plain
    .txt transcript by pocketsphinx forced alignment (tts.align; optional extra `eval`)."""
    p = Path(transcript)
    if p.suffix.lower() != ".txt":
        return read_timed_words(p)
    if not p.is_file():
        raise InputError(f"{p}: transcript not found")
    from text2behaviour.tts.align import force_align

    try:
        return force_align(wav, sr, p.read_text(encoding="utf-8"))
    except InputError as e:
        raise InputError(f"{p}: {e}") from None


def _one(args: tuple) -> tuple[str, int]:
    """Worker: one recording -> wavs/<id>_NNN.wav + parts/<id>.jsonl (written last: the done mark)."""
    rec, out, sr, bcfg, scfg = args
    from text2behaviour.core.audio import read_audio, write_wav

    out = Path(out)
    wav, _ = read_audio(rec["wav"], sample_rate=sr)
    words = rec["words"] if rec.get("words") is not None else recording_words(rec["transcript"], wav, sr)
    breaths = detect_breaths(wav, sr, bcfg)
    lines = []
    for k, g in enumerate(segment_breath_groups(words, breaths, scfg)):
        uid = f"{rec['id']}_{k:03d}"
        write_wav(out / "wavs" / f"{uid}.wav", wav[int(g["start"] * sr): int(g["end"] * sr)], sr)
        lines.append(json.dumps({"id": uid, "recording": rec["id"], **g}, ensure_ascii=False))
    write_text_atomic(out / "parts" / f"{rec['id']}.jsonl", "".join(x + "\n" for x in lines))
    write_json_atomic(out / "parts" / f"{rec['id']}.breaths.json", breaths)
    return rec["id"], len(lines)


def prepare_spontaneous(recordings: Iterable[dict], out_dir: str | os.PathLike, sample_rate: int = 22050,
                        workers: int = 1, breath: BreathConfig | None = None, segment: SegmentConfig | None = None,
                        log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Long recordings {id, wav, words | transcript (.json/.tsv timed, .txt plain)} -> LJSpeech layout under out_dir
    (wavs/, metadata.csv id|text|text, segments.jsonl, summary.json), ready for
    `t2b prepare tts`. Resumable (finished recordings have parts/<id>.jsonl and are skipped),
    parallel over recordings (`workers` processes); memory is one recording at a time."""
    recs = list(recordings)
    ids = [r["id"] for r in recs]
    if len(set(ids)) != len(ids):
        raise InputError("recording ids must be unique")
    out = ensure_dir(out_dir)
    ensure_dir(out / "wavs")
    ensure_dir(out / "parts")
    todo = [r for r in recs if not (out / "parts" / f"{r['id']}.jsonl").is_file()]
    if log and len(todo) < len(recs):
        log(f"resuming: {len(recs) - len(todo)} of {len(recs)} recordings already done")
    jobs = [(r, str(out), sample_rate, breath or BreathConfig(), segment or SegmentConfig()) for r in todo]
    done = len(recs) - len(todo)
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for rid, n in ex.map(_one, jobs):
                done += 1
                if log:
                    log(f"[{done}/{len(recs)}] {rid}: {n} breath groups")
    else:
        for j in jobs:
            rid, n = _one(j)
            done += 1
            if log:
                log(f"[{done}/{len(recs)}] {rid}: {n} breath groups")
    n_seg = 0
    total = 0.0
    with atomic_path(out / "metadata.csv", suffix=".csv") as tm, \
            atomic_path(out / "segments.jsonl", suffix=".jsonl") as ts, \
            open(tm, "w", encoding="utf-8") as meta, open(ts, "w", encoding="utf-8") as seg:
        for rid in ids:  # streamed from the parts: memory does not grow with the corpus
            with open(out / "parts" / f"{rid}.jsonl", encoding="utf-8") as part:
                for line in part:
                    g = json.loads(line)
                    meta.write(f"{g['id']}|{g['text']}|{g['text']}\n")
                    seg.write(line)
                    n_seg += 1
                    total += g["end"] - g["start"]
    summary = {"recordings": len(recs), "segments": n_seg, "hours": total / 3600, "sample_rate": sample_rate,
               "breath": asdict(breath or BreathConfig()), "segment": asdict(segment or SegmentConfig())}
    write_json_atomic(out / "summary.json", summary)
    return summary
