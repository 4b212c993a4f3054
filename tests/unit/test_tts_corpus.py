"""Spontaneous-corpus tools: breath detector on constructed annotated audio, filler tagging,
breath-group segmentation, transcript reading, resumable preparation."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.tts.corpus import (
    SegmentConfig,
    detect_breaths,
    event_scores,
    prepare_spontaneous,
    read_timed_words,
    segment_breath_groups,
    tag_fillers,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "recipes" / "demo"))


def _voiced(rng, sr, dur):
    """A syllable: harmonics of a gliding f0 with two formant-like peaks, rise-fall envelope."""
    n = int(dur * sr)
    t = np.arange(n) / sr
    f0 = rng.uniform(95, 160) * (1 + 0.1 * np.sin(2 * np.pi * rng.uniform(1, 3) * t))
    ph = 2 * np.pi * np.cumsum(f0) / sr
    f1, f2 = rng.uniform(300, 800), rng.uniform(1000, 2400)
    x = sum((np.exp(-((k * f0.mean() - f1) / 200) ** 2) + 0.5 * np.exp(-((k * f0.mean() - f2) / 300) ** 2) + 0.05)
            / k * np.sin(k * ph) for k in range(1, 30))
    return x * np.sin(np.pi * t / dur) ** 0.5


def _fricative(rng, sr, dur):
    n = int(dur * sr)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / sr)
    x = np.fft.irfft(spec * (f > rng.uniform(3500, 5000)), n)
    return x / (np.abs(x).max() + 1e-9) * np.hanning(n)


def speech_with_breaths(seed, sr=22050):
    """(wav, sr, breath spans): phrases of syllables and fricatives separated by pauses, most
    pauses holding an inhalation (recipes/demo/breath.py) 15-25 dB under the speech."""
    from breath import breath_noise

    rng = np.random.default_rng(seed)
    parts, spans, t = [], [], 0.0

    def add(x):
        nonlocal t
        parts.append(np.asarray(x, dtype=np.float64))
        t += len(x) / sr

    add(np.zeros(int(0.3 * sr)))
    for _ in range(rng.integers(3, 6)):
        if rng.random() < 0.8:
            b = breath_noise(rng, sr)
            level = 0.3 * 10 ** (-rng.uniform(15, 25) / 20)
            add(np.zeros(int(rng.uniform(0.05, 0.2) * sr)))
            spans.append((t, t + len(b) / sr))
            add(b * level)
            add(np.zeros(int(rng.uniform(0.05, 0.15) * sr)))
        else:
            add(np.zeros(int(rng.uniform(0.3, 0.6) * sr)))
        for _ in range(rng.integers(5, 14)):
            v = _voiced(rng, sr, rng.uniform(0.12, 0.3))
            add(0.3 * v / np.sqrt(np.mean(v ** 2)) * rng.uniform(0.5, 1.0))
            if rng.random() < 0.3:
                add(0.15 * _fricative(rng, sr, rng.uniform(0.06, 0.14)))
            if rng.random() < 0.2:
                add(np.zeros(int(rng.uniform(0.02, 0.08) * sr)))
    add(np.zeros(int(0.3 * sr)))
    x = np.concatenate(parts) + 3e-4 * rng.standard_normal(sum(len(p) for p in parts))
    return np.clip(x, -1, 1).astype(np.float32), sr, spans


def test_breath_detector_precision_recall_on_constructed_audio():
    det, tru = [], []
    for seed in range(6):
        wav, sr, truth = speech_with_breaths(seed)
        d = detect_breaths(wav, sr)
        det.append(d)
        tru.append(truth)
    s = [event_scores(d, t) for d, t in zip(det, tru, strict=True)]
    p = sum(x["precision"] * x["detected"] for x in s) / max(sum(x["detected"] for x in s), 1)
    r = sum(x["recall"] * x["true"] for x in s) / sum(x["true"] for x in s)
    assert p >= 0.85 and r >= 0.85, (p, r)


def test_breath_detector_ignores_speech_only_and_silence():
    rng = np.random.default_rng(0)
    sr = 16000
    speech = np.concatenate([0.3 * _voiced(rng, sr, 0.2) for _ in range(20)])
    assert detect_breaths(speech.astype(np.float32), sr) == []
    assert detect_breaths(np.zeros(sr * 2, np.float32), sr) == []


def test_event_scores():
    s = event_scores([(0, 1), (5, 6)], [(0.5, 1.5), (3, 4)])
    assert s["precision"] == 0.5 and s["recall"] == 0.5
    assert event_scores([], [])["f1"] == 1.0


def test_tag_fillers():
    tagged = tag_fillers(["so", "Uh,", "I", "um", "think", "erm", "hmm"])
    assert tagged == ["so", "[uh]", "I", "[um]", "think", "[um]", "[um]"]


def _words(spec):
    """'a:0-0.4 b:0.5-0.9' -> word dicts."""
    out = []
    for item in spec.split():
        w, span = item.split(":")
        a, b = span.split("-")
        out.append({"word": w, "start": float(a), "end": float(b)})
    return out


def test_segment_breath_groups_splits_at_breaths_and_pauses():
    w = _words("so:0.5-0.8 uh:0.9-1.3 we:1.4-1.6 went:1.7-2.0 home:2.1-2.6 "
               "and:3.4-3.6 then:3.7-4.0 it:4.05-4.2 rained:4.3-4.9 "
               "a:6.0-6.2 lot:6.3-7.3")
    groups = segment_breath_groups(w, breaths=[(2.8, 3.3)])
    assert [g["text"] for g in groups] == ["so [uh] we went home", "[breath] and then it rained", "a lot"]
    assert groups[1]["start"] == 2.8 and groups[1]["breath_before"]
    assert groups[0]["start"] == pytest.approx(0.4) and groups[0]["end"] == pytest.approx(2.7)
    for g in groups:
        assert 1.0 <= g["end"] - g["start"] <= 12.0 + 0.2


def test_segment_long_and_short_groups():
    # 30 words 0.45 s apart, no pause: 13.5 s must be split at the widest gap
    w = [{"word": f"w{i}", "start": i * 0.45, "end": i * 0.45 + 0.4} for i in range(30)]
    w[14]["end"] -= 0.1  # widest gap after word 14
    g = segment_breath_groups(w, [])
    assert len(g) == 2 and g[0]["words"] == 15
    # a short group (0.4 s) followed by a breath is merged with the next one, breath kept inside
    w = _words("hi:0-0.4 there:1.2-1.6 my:1.7-2.0 friend:2.1-2.6")
    g = segment_breath_groups(w, [(0.5, 1.0)], SegmentConfig(min_s=1.0))
    assert [x["text"] for x in g] == ["hi [breath] there my friend"]


def test_read_timed_words_formats(tmp_path):
    g = [{"alternatives": [{"transcript": "so um", "confidence": 0.9,
                            "words": [{"start_time": "0.100s", "end_time": "0.400s", "word": "so"},
                                      {"start_time": "0.500s", "end_time": "0.900s", "word": "um"}]}]}]
    (tmp_path / "a.json").write_text(json.dumps(g))
    assert read_timed_words(tmp_path / "a.json") == [{"word": "so", "start": 0.1, "end": 0.4},
                                                     {"word": "um", "start": 0.5, "end": 0.9}]
    (tmp_path / "b.tsv").write_text("0.1\t0.4\tso\n")
    assert read_timed_words(tmp_path / "b.tsv")[0]["word"] == "so"
    (tmp_path / "c.json").write_text("[{\"x\": 1}]")
    with pytest.raises(InputError, match="item 0"):
        read_timed_words(tmp_path / "c.json")
    with pytest.raises(InputError, match="not found"):
        read_timed_words(tmp_path / "missing.json")


def _recording(tmp_path, name, seed):
    from text2behaviour.core.audio import write_wav

    wav, sr, spans = speech_with_breaths(seed)
    write_wav(tmp_path / f"{name}.wav", wav, sr)
    # words: one per second of non-breath time
    words, t = [], 0.2
    dur = len(wav) / sr
    while t + 0.3 < dur:
        if not any(s - 0.1 < t + 0.3 and t < e + 0.1 for s, e in spans):
            words.append({"word": "um" if len(words) % 7 == 3 else f"w{len(words)}", "start": t, "end": t + 0.3})
        t += 0.4
    return {"id": name, "wav": str(tmp_path / f"{name}.wav"), "words": words}


def test_prepare_spontaneous_resumable_and_parallel(tmp_path):
    recs = [_recording(tmp_path, f"rec{i}", i) for i in range(3)]
    logs = []
    s1 = prepare_spontaneous(recs, tmp_path / "out", workers=2, log=logs.append)
    assert s1["segments"] > 3 and any("[3/3]" in x for x in logs)
    meta = (tmp_path / "out" / "metadata.csv").read_text().splitlines()
    assert len(meta) == s1["segments"] and all(len(x.split("|")) == 3 for x in meta)
    assert any("[breath]" in x for x in meta) and any("[um]" in x for x in meta)
    for line in (tmp_path / "out" / "segments.jsonl").read_text().splitlines():
        g = json.loads(line)
        assert 1.0 <= g["end"] - g["start"] <= 12.3
        assert (tmp_path / "out" / "wavs" / f"{g['id']}.wav").is_file()
    # resume: a finished recording is skipped; a removed one is redone identically
    (tmp_path / "out" / "parts" / "rec1.jsonl").unlink()
    logs.clear()
    s2 = prepare_spontaneous(recs, tmp_path / "out", log=logs.append)
    assert "2 of 3 recordings already done" in logs[0] and len([x for x in logs if "breath groups" in x]) == 1
    assert s2 == s1 and (tmp_path / "out" / "metadata.csv").read_text().splitlines() == meta
