"""Render planned spontaneous utterances to audio with the teacher.

Each words/filler event is synthesised as its own chunk (fillers slowed down, so "uh"
becomes a lengthened hesitation), trimmed of its edge silence, resampled to 22050 Hz and
placed on a timeline with breaths (inhalation noise) and pauses (silence). The time span
of every breath, filler, pause and phrase is known exactly from the placement.
"""

from __future__ import annotations

import numpy as np
from breath import breath_noise
from spontaneous import DEFAULT_PAUSE_S, Event, Plan, to_text
from teachers import Teacher

SR = 22050
TARGET_DBFS = -20.0  # active-speech RMS after normalisation
MAX_S, MIN_S = 12.0, 1.0


def _trim(x: np.ndarray, sr: int, floor_db: float = 40.0) -> np.ndarray:
    """Cut leading/trailing silence (10 ms frames > floor_db below the peak frame), 20 ms margin."""
    hop = max(sr // 100, 1)
    n = len(x) // hop
    if n == 0:
        return x
    e = np.sqrt(np.mean(x[: n * hop].reshape(n, hop) ** 2, axis=1)) + 1e-9
    db = 20 * np.log10(e / e.max())
    on = np.flatnonzero(db > -floor_db)
    a = max(on[0] * hop - 2 * hop, 0)
    b = min((on[-1] + 1) * hop + 2 * hop, len(x))
    y = x[a:b].copy()
    f = min(int(0.005 * sr), len(y) // 2)
    if f:
        ramp = np.linspace(0, 1, f, dtype=np.float32)
        y[:f] *= ramp
        y[-f:] *= ramp[::-1]
    return y


def synth_chunks(plans: list[Plan], teacher: Teacher, seed: int) -> list[list[np.ndarray]]:
    """For each plan, one 22050 Hz trimmed waveform per words/filler event (others: empty)."""
    import soxr

    phrases, stretch, where = [], [], []
    for p_i, plan in enumerate(plans):
        rng = np.random.default_rng([seed, int(plan.uid.rsplit("_", 1)[-1]), 1])
        rate = float(rng.uniform(0.95, 1.1))  # per-utterance speaking-rate jitter
        for e_i, ev in enumerate(plan.events):
            if ev.kind in ("words", "filler"):
                phrases.append(ev.text.rstrip(",").lower() if ev.kind == "filler" else ev.text)
                stretch.append(float(rng.uniform(1.6, 2.4)) if ev.kind == "filler" else rate)
                where.append((p_i, e_i))
    out = [[np.zeros(0, np.float32) for _ in plan.events] for plan in plans]
    for (p_i, e_i), (wav, sr) in zip(where, teacher.synth(phrases, stretch), strict=True):
        y = soxr.resample(wav, sr, SR) if sr != SR else wav
        out[p_i][e_i] = _trim(np.asarray(y, np.float32), SR)
    return out


def _sentence_ends(events: list[Event]) -> list[int]:
    return [i for i, e in enumerate(events) if e.kind == "words" and e.text.endswith((".", "?", "!"))]


def assemble(plan: Plan, chunks: list[np.ndarray], seed: int) -> tuple[np.ndarray, dict]:
    """Timeline for one utterance -> (float32 wav at 22050 Hz, annotation dict)."""
    events = list(plan.events)
    while True:
        wav, ann = _place(plan.uid, events, chunks, seed)
        ends = _sentence_ends(events)
        if ann["duration"] <= MAX_S or len(ends) < 2:
            return wav, ann
        events = events[: ends[-2] + 1]  # drop the last sentence and try again


def _place(uid: str, events: list[Event], chunks: list[np.ndarray], seed: int) -> tuple[np.ndarray, dict]:
    rng = np.random.default_rng([seed, int(uid.rsplit("_", 1)[-1]), 2])
    speech = [c for e, c in zip(events, chunks, strict=False) if e.kind in ("words", "filler") and len(c)]
    speech_rms = float(np.sqrt(np.mean(np.concatenate(speech) ** 2))) if speech else 0.1
    parts: list[np.ndarray] = []
    spans: list[dict] = []
    phrases: list[dict] = []
    t = 0

    def add(x: np.ndarray) -> tuple[float, float]:
        nonlocal t
        parts.append(x.astype(np.float32))
        a = t
        t += len(x)
        return a / SR, t / SR

    def gap(lo: float, hi: float) -> None:
        add(np.zeros(int(rng.uniform(lo, hi) * SR), np.float32))

    gap(0.05, 0.15)
    prev = None
    for ev, ch in zip(events, chunks, strict=False):
        if ev.kind == "breath":
            if prev is not None:
                gap(0.08, 0.2)
            level = speech_rms * 10 ** (-rng.uniform(14.0, 22.0) / 20)
            a, b = add(breath_noise(rng, SR) * level)
            spans.append({"type": "breath", "start": round(a, 4), "end": round(b, 4)})
            gap(0.05, 0.12)
        elif ev.kind == "pause":
            dur = ev.pause_s if ev.pause_s is not None else DEFAULT_PAUSE_S
            a, b = add(np.zeros(int(round(dur * SR)), np.float32))
            span = {"type": "pause", "start": round(a, 4), "end": round(b, 4)}
            span["requested"] = ev.pause_s
            spans.append(span)
        else:
            if prev in ("words", "filler"):
                sentence_break = prev == "words" and ev.kind == "words"
                gap(0.15, 0.3) if sentence_break else gap(0.04, 0.12)
            a, b = add(ch)
            if ev.kind == "filler":
                spans.append({"type": "filler", "token": ev.text.rstrip(",").lower(),
                              "start": round(a, 4), "end": round(b, 4)})
            else:
                phrases.append({"text": ev.text, "start": round(a, 4), "end": round(b, 4)})
        prev = ev.kind
    gap(0.1, 0.2)
    wav = np.concatenate(parts)
    if len(wav) < MIN_S * SR:
        wav = np.concatenate([wav, np.zeros(int(MIN_S * SR) - len(wav), np.float32)])
    # active-speech loudness normalisation, then a peak guard
    gain = 10 ** (TARGET_DBFS / 20) / max(speech_rms, 1e-6)
    wav = wav * gain
    peak = float(np.abs(wav).max())
    if peak > 0.95:
        wav *= 0.95 / peak
    wav += rng.standard_normal(len(wav)).astype(np.float32) * 3e-5  # faint noise floor, no digital zero
    ann = {"id": uid, "text": to_text(events), "duration": round(len(wav) / SR, 4),
           "events": spans, "phrases": phrases}
    return wav.astype(np.float32), ann
