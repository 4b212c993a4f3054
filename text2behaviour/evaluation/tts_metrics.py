"""TTS metrics on one synthesis (tts.inference.TTSOutput + its waveform).

- alignment health: monotonicity (share of consecutive speech frames whose attention argmax
  does not move backwards), max backward jump (tokens), coverage (share of tokens, end symbol
  excluded, that the attention reached: per chunk, token-weighted), stop success (every chunk
  stopped on its own with full coverage, TTSOutput.finished)
- durations: total seconds, per token kind (phone, breath, filler, pause) count and mean
  seconds, phones per second of phone time, longest single token
- breath and filler realisation (needs the waveform): a breath token counts as realised when
  its span is >= 0.1 s and its level lies between -65 dBFS and 6 dB below the utterance's
  phone level (audible but quieter than speech); a filler when >= 0.1 s and no more than
  12 dB below the phone level (voiced)
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["alignment_health", "duration_stats", "realisation", "level_db", "mos_mean", "summarise"]

MIN_EVENT_S = 0.1


def alignment_health(alignment: np.ndarray, chunks: list[dict], finished: bool) -> dict[str, Any]:
    """alignment: the attended token per output frame (T,) with -1 in silences
    (TTSOutput.frame_token), or a dense (T, N) attention whose silent rows are all zero."""
    a = np.asarray(alignment)
    if a.ndim == 2:
        a = np.where(a.sum(1) > 0, a.argmax(1), -1) if a.size else np.zeros(0, np.int64)
    pos = a[a >= 0]
    if len(pos) >= 2:
        step = np.diff(pos)
        mono = float((step >= 0).mean())
        back = int(max(0, -step.min()))
    else:
        mono, back = 1.0, 0
    n = sum(c["tokens"] for c in chunks)
    cov = sum(c["coverage"] * c["tokens"] for c in chunks) / n if n else 1.0
    return {"monotonicity": mono, "max_backward_jump": back, "coverage": float(cov),
            "chunks": len(chunks), "chunks_stopped": sum(bool(c["stopped"]) for c in chunks),
            "stop_success": bool(finished)}


def duration_stats(tokens: list[dict], duration_s: float) -> dict[str, Any]:
    """tokens: [{kind, start, end}] in seconds."""
    out: dict[str, Any] = {"duration_s": float(duration_s)}
    for kind in ("phone", "breath", "filler", "pause"):
        d = [t["end"] - t["start"] for t in tokens if t["kind"] == kind]
        out[kind] = {"count": len(d), "mean_s": float(np.mean(d)) if d else 0.0, "total_s": float(np.sum(d))}
    ph = out["phone"]
    out["phones_per_s"] = ph["count"] / ph["total_s"] if ph["total_s"] > 0 else 0.0
    out["longest_token_s"] = float(max((t["end"] - t["start"] for t in tokens), default=0.0))
    return out


def level_db(x: np.ndarray) -> float:
    """RMS level in dBFS (-180 for silence)."""
    x = np.asarray(x, dtype=np.float64)
    return float(20 * np.log10(np.sqrt(np.mean(x * x)) + 1e-9)) if x.size else -180.0


def realisation(wav: np.ndarray, sample_rate: int, tokens: list[dict]) -> dict[str, Any]:
    """Realised breaths and fillers (rules in the module docstring)."""

    def cut(t):
        return wav[int(t["start"] * sample_rate): int(t["end"] * sample_rate)]

    speech = [cut(t) for t in tokens if t["kind"] == "phone"]
    speech = [s for s in speech if s.size]
    level = level_db(np.concatenate(speech)) if speech else -180.0
    out = {"speech_level_db": level, "breaths": 0, "breaths_realised": 0, "fillers": 0, "fillers_realised": 0}
    for t in tokens:
        dur = t["end"] - t["start"]
        if t["kind"] == "breath":
            out["breaths"] += 1
            out["breaths_realised"] += int(dur >= MIN_EVENT_S and -65 <= level_db(cut(t)) <= level - 6)
        elif t["kind"] == "filler":
            out["fillers"] += 1
            out["fillers_realised"] += int(dur >= MIN_EVENT_S and level_db(cut(t)) >= level - 12)
    return out


def mos_mean(items: list[dict[str, Any]], key: str = "mos") -> float | None:
    """Mean of the items' Distill-MOS ("mos": dithered; "mos_raw": undithered, evaluation/mos.py),
    None when any item lacks one."""
    if not items or not all(key in it for it in items):
        return None
    return float(np.mean([it[key] for it in items]))


def summarise(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-prompt results (keys alignment, durations, realisation[, hyp, ref (normalised text),
    ref_raw (the prompt)]) -> model summary (wer against ref, wer_raw against ref_raw)."""
    n = len(items)
    if not n:
        return {"prompts": 0}
    al = [it["alignment"] for it in items]
    du = [it["durations"] for it in items]
    re_ = [it["realisation"] for it in items]
    b, bn = sum(r["breaths_realised"] for r in re_), sum(r["breaths"] for r in re_)
    f, fn = sum(r["fillers_realised"] for r in re_), sum(r["fillers"] for r in re_)
    out = {
        "prompts": n,
        "stop_success_rate": sum(a["stop_success"] for a in al) / n,
        "monotonicity_mean": float(np.mean([a["monotonicity"] for a in al])),
        "coverage_mean": float(np.mean([a["coverage"] for a in al])),
        "duration_s_total": float(sum(d["duration_s"] for d in du)),
        "duration_s_mean": float(np.mean([d["duration_s"] for d in du])),
        "phones_per_s_mean": float(np.mean([d["phones_per_s"] for d in du])),
        "phone_mean_s": float(np.mean([d["phone"]["mean_s"] for d in du if d["phone"]["count"]] or [0.0])),
        "breaths": bn, "breath_rate": b / bn if bn else None,
        "fillers": fn, "filler_rate": f / fn if fn else None,
    }
    for key in ("mos", "mos_raw"):
        if all(key in it for it in items):
            out[f"{key}_mean"] = mos_mean(items, key)
    if all("hyp" in it for it in items):
        from text2behaviour.evaluation.asr import wer

        out["wer"] = wer([it["ref"] for it in items], [it["hyp"] for it in items])
        if all("ref_raw" in it for it in items):
            out["wer_raw"] = wer([it["ref_raw"] for it in items], [it["hyp"] for it in items])
    return out
