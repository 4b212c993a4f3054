"""Speech analysis for the motion generator: energy, onsets, pitch, activity, beat candidates,
and the speech corpus' annotations (breaths, fillers, pauses as time spans in seconds).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import InputError

__all__ = ["Prosody", "Events", "analyse", "segments", "beat_candidates", "read_annotations"]

HOP_S = 0.01  # analysis hop (s): 100 frames per second


@dataclass
class Events:
    """Annotated spans (start, end) in seconds."""

    breaths: list[tuple[float, float]] = field(default_factory=list)
    fillers: list[tuple[float, float]] = field(default_factory=list)
    pauses: list[tuple[float, float]] = field(default_factory=list)

    def mask(self, kind: str, times: np.ndarray) -> np.ndarray:
        m = np.zeros(times.shape, bool)
        for s, e in getattr(self, kind):
            m |= (times >= s) & (times < e)
        return m


@dataclass
class Prosody:
    """Per analysis frame (rate = 1 / HOP_S): times (N,) s, energy_db (N,), onset (N,) in
    units of its 95th percentile, pitch (N,) semitones above the utterance median (0 unvoiced),
    voiced (N,) bool, active (N,) bool speech activity, prominence (N,) >= 0."""

    rate: float
    times: np.ndarray
    energy_db: np.ndarray
    onset: np.ndarray
    pitch: np.ndarray
    voiced: np.ndarray
    active: np.ndarray
    prominence: np.ndarray
    duration: float


def _close_gaps(mask: np.ndarray, max_gap: int, min_len: int) -> np.ndarray:
    m = mask.copy()
    segs = _runs(m)
    for (_s0, e0), (s1, _) in zip(segs[:-1], segs[1:], strict=True):
        if s1 - e0 <= max_gap:
            m[e0:s1] = True
    for s, e in _runs(m):
        if e - s < min_len:
            m[s:e] = False
    return m


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where mask is True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def analyse(wav: np.ndarray, sr: int, events: Events | None = None) -> Prosody:
    """Analyse a mono float waveform. Annotated breaths and pauses are never speech."""
    import librosa
    from scipy.ndimage import gaussian_filter1d

    wav = np.asarray(wav, dtype=np.float32)
    if wav.ndim != 1 or wav.size == 0:
        raise InputError(f"expected a non-empty mono waveform, got shape {wav.shape}")
    hop = max(1, int(round(sr * HOP_S)))
    rate = sr / hop
    n_fft = 1024 if sr <= 24000 else 2048
    rms = librosa.feature.rms(y=wav, frame_length=n_fft, hop_length=hop, center=True)[0]
    n = rms.shape[0]
    times = np.arange(n) / rate
    db = 20 * np.log10(np.maximum(rms, 1e-5))
    onset = librosa.onset.onset_strength(y=wav, sr=sr, hop_length=hop, n_fft=n_fft)[:n]
    onset = np.pad(onset, (0, n - onset.shape[0]))
    flat = librosa.feature.spectral_flatness(y=wav, n_fft=n_fft, hop_length=hop)[0][:n]
    f0 = librosa.yin(wav, fmin=65.0, fmax=400.0, sr=sr, frame_length=n_fft, hop_length=hop)[:n]

    ref = np.percentile(db, 95)
    active = (db > ref - 28.0) & (db > -60.0)
    voiced = active & (flat < 0.25)
    if events is not None:
        off = events.mask("breaths", times) | events.mask("pauses", times)
        active &= ~off
        voiced &= ~off
    active = _close_gaps(active, max_gap=int(0.12 * rate), min_len=int(0.08 * rate))
    voiced &= active

    o95 = np.percentile(onset[active], 95) if active.any() else 1.0
    onset_n = onset / max(o95, 1e-6)
    sm_db = gaussian_filter1d(db, 2.0)
    rise = np.clip(np.gradient(sm_db) * rate / 60.0, 0.0, None)  # dB/s in units of 60 dB/s
    semis = np.zeros(n)
    if voiced.sum() > 5:
        lf = 12 * np.log2(np.maximum(f0, 1.0))
        semis = np.where(voiced, lf - np.median(lf[voiced]), 0.0)
        semis = np.clip(gaussian_filter1d(semis, 3.0), -12, 12) * voiced
    level = np.clip((db - (ref - 28.0)) / 28.0, 0.0, 1.0)
    prom = 0.5 * onset_n + 0.3 * rise + 0.2 * np.clip(semis / 4.0, 0.0, 2.0)
    prom = gaussian_filter1d(prom, 3.0) * (0.4 + 0.6 * level) * active
    if events is not None:
        prom = prom * np.where(events.mask("fillers", times), 0.2, 1.0)
    return Prosody(rate, times, db, onset_n, semis, voiced, active, prom, wav.size / sr)


def segments(pros: Prosody) -> list[tuple[float, float]]:
    """Speech segments (start, end) in seconds."""
    return [(s / pros.rate, e / pros.rate) for s, e in _runs(pros.active)]


def beat_candidates(pros: Prosody, min_gap: float, threshold: float) -> list[tuple[float, float]]:
    """Prominence peaks (time s, strength) at least `min_gap` s apart and above `threshold`
    (in units of the utterance's 90th-percentile active prominence)."""
    from scipy.signal import find_peaks

    if not pros.active.any():
        return []
    ref = max(np.percentile(pros.prominence[pros.active], 90), 1e-6)
    p = pros.prominence / ref
    idx, _ = find_peaks(p, height=threshold, distance=max(1, int(min_gap * pros.rate)), prominence=0.1)
    return [(float(pros.times[i]), float(p[i])) for i in idx]


# ----------------------------------------------------------------------------- annotations

_KINDS = {"breath": "breaths", "breaths": "breaths", "filler": "fillers", "fillers": "fillers",
          "uh": "fillers", "um": "fillers", "pause": "pauses", "pauses": "pauses", "sil": "pauses",
          "silence": "pauses"}


def _span(x, where: str) -> tuple[float, float]:
    if isinstance(x, dict):
        for a, b in (("start", "end"), ("t0", "t1"), ("start_s", "end_s"), ("begin", "end"), ("from", "to")):
            if a in x and b in x:
                return float(x[a]), float(x[b])
        raise InputError(f"{where}: span {x!r} has no start/end fields")
    if isinstance(x, list | tuple) and len(x) >= 2:
        return float(x[0]), float(x[1])
    raise InputError(f"{where}: cannot read span {x!r}")


def _kind(label: str) -> str | None:
    lab = str(label).strip().strip("[]<>").lower()
    return _KINDS.get(lab) or next((v for k, v in _KINDS.items() if k in lab and len(k) > 2), None)


def parse_annotation(obj: dict, where: str) -> Events:
    """One annotations.jsonl record -> Events. Accepts per-kind lists (`breaths`, `fillers`,
    `pauses`: [[s, e], ...] or [{start, end}, ...]) or an event list (`events`/`spans`/...)
    of {type|kind|label|token, start, end}."""
    ev = Events()
    for key, val in obj.items():
        kind = _KINDS.get(key.lower())
        if kind and isinstance(val, list):
            getattr(ev, kind).extend(_span(x, f"{where} field {key}") for x in val)
    for key in ("events", "spans", "annotations", "tokens", "segments"):
        for x in obj.get(key, []) or []:
            if not isinstance(x, dict):
                continue
            label = next((x[k] for k in ("type", "kind", "label", "token", "text") if k in x), None)
            kind = _kind(label) if label is not None else None
            if kind:
                getattr(ev, kind).append(_span(x, f"{where} field {key}"))
    return ev


def read_annotations(path: str | Path) -> dict[str, Events]:
    """annotations.jsonl -> {utterance id: Events}; {} when the file does not exist."""
    p = Path(path)
    if not p.is_file():
        return {}
    out: dict[str, Events] = {}
    for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            raise InputError(f"{p}:{i}: not JSON ({e.msg})") from None
        uid = next((obj[k] for k in ("id", "utt", "utterance", "name") if k in obj), None)
        if uid is None:
            raise InputError(f"{p}:{i}: record has no 'id' field")
        out[str(uid)] = parse_annotation(obj, f"{p}:{i}")
    return out
