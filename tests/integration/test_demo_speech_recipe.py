"""The demo speech recipe builds a tiny LJSpeech-style corpus whose annotations match its audio."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "recipes" / "demo" / "make_speech.py"

sys.path.insert(0, str(ROOT / "recipes" / "demo"))
from render import FILLER_S, filler_stretch, level_match  # noqa: E402
from spontaneous import Event  # noqa: E402
from teachers import DEFAULT_TEACHER, missing  # noqa: E402

pytestmark = [
    pytest.mark.skipif(missing(DEFAULT_TEACHER) is not None, reason=str(missing(DEFAULT_TEACHER))),
    pytest.mark.skipif(not os.path.exists("/usr/share/wordnet/data.noun"),
                       reason="text source missing: apt-get update && apt-get install -y wordnet-base"),
]


def _db(x: np.ndarray) -> float:
    return float(20 * np.log10(np.sqrt(np.mean(np.asarray(x, np.float64) ** 2)) + 1e-12))


def _seg(wav: np.ndarray, sr: int, span: dict) -> np.ndarray:
    return wav[int(span["start"] * sr):int(span["end"] * sr)]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("speech")
    cmd = [sys.executable, str(SCRIPT), "--out", str(out), "--hours", "1", "--seed", "0", "--max-utts", "3",
           "--filler-rate", "0.9", "--breath-at-start", "1.0"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return out


def test_layout_and_agreement(corpus: Path) -> None:
    meta = [line.split("|") for line in (corpus / "metadata.csv").read_text().splitlines()]
    anns = [json.loads(x) for x in (corpus / "annotations.jsonl").read_text().splitlines()]
    assert len(meta) == len(anns) == 3 and all(len(m) == 2 for m in meta)
    assert sorted(p.name for p in (corpus / "wavs").iterdir()) == sorted(f"{m[0]}.wav" for m in meta)
    for (uid, text), ann in zip(meta, anns, strict=True):
        assert ann["id"] == uid and ann["text"] == text
        wav, sr = sf.read(corpus / "wavs" / f"{uid}.wav")
        assert sr == 22050 and wav.ndim == 1
        assert abs(len(wav) / sr - ann["duration"]) < 1e-3 and 1.0 <= ann["duration"] <= 12.0
        # every markup token in the text has a span, in order
        toks = re.findall(r"\[breath\]|\[pause(?:=[0-9.]+)?\]|\buh\b|\bum\b", text)
        kinds = [{"[breath]": "breath"}.get(t, "pause" if t.startswith("[pause") else "filler") for t in toks]
        events = sorted(ann["events"], key=lambda e: e["start"])
        assert [e["type"] for e in events] == kinds
        for t, e in zip(toks, events, strict=True):
            assert 0.0 <= e["start"] < e["end"] <= ann["duration"]
            if e["type"] == "filler":
                assert e["token"] == t
            if t.startswith("[pause="):
                assert abs((e["end"] - e["start"]) - float(t[7:-1])) < 2e-3


def test_fillers_and_breaths_present(corpus: Path) -> None:
    anns = [json.loads(x) for x in (corpus / "annotations.jsonl").read_text().splitlines()]
    assert all(a["events"][0]["type"] == "breath" for a in anns)  # --breath-at-start 1.0
    fillers = [e for a in anns for e in a["events"] if e["type"] == "filler"]
    assert fillers and all(re.search(rf"\b{e['token']}\b", a["text"]) for a in anns for e in a["events"]
                           if e["type"] == "filler")


def test_filler_durations_realistic(corpus: Path) -> None:
    fillers = [e for line in (corpus / "annotations.jsonl").read_text().splitlines()
               for e in json.loads(line)["events"] if e["type"] == "filler"]
    assert fillers
    for e in fillers:  # drawn from FILLER_S, realised within ~0.1 s of it by the teacher
        lo, hi = FILLER_S[e["token"]]
        assert lo - 0.08 <= e["end"] - e["start"] <= hi + 0.15, e


def test_filler_stretch_inverts_the_teacher_length_law() -> None:
    assert filler_stretch("uh", 0.45, {"uh": (0.3, 1.0)}) == pytest.approx(1.5)
    assert filler_stretch("uh", 0.45, {"uh": (0.3, 2.0)}) == pytest.approx(1.5 ** 0.5)
    assert filler_stretch("um", 0.2, {"um": (1.2, 1.0)}) == pytest.approx(0.3)  # clamped


def test_level_match_brings_chunks_to_the_word_median() -> None:
    ev = [Event("words", "a b"), Event("filler", "uh"), Event("words", "c"), Event("breath"), Event("words", "d")]
    ch = [np.full(100, v, np.float32) for v in (0.1, 0.4, 0.1, 0.0, 0.011)]
    out = level_match(ev, ch)
    assert np.allclose(out[0], 0.1) and np.allclose(out[2], 0.1)  # already at the median
    assert np.allclose(out[1], 0.4 / 10 ** (6 / 20))  # -12 dB wanted, -6 dB allowed
    assert np.allclose(out[4], 0.011 * 10 ** (6 / 20))  # +19 dB wanted, +6 dB allowed
    assert out[3] is ch[3]


def test_breath_energy_between_silence_and_speech(corpus: Path) -> None:
    for line in (corpus / "annotations.jsonl").read_text().splitlines():
        ann = json.loads(line)
        wav, sr = sf.read(corpus / "wavs" / f"{ann['id']}.wav")
        silence = _db(wav[: int(0.04 * sr)])  # lead-in before the first event
        speech = _db(np.concatenate([_seg(wav, sr, p) for p in ann["phrases"]]))
        for e in ann["events"]:
            if e["type"] == "breath":
                b = _db(_seg(wav, sr, e))
                assert b > silence + 30.0, (b, silence)
                assert speech - 30.0 < b < speech - 8.0, (b, speech)


def test_heldout_disjoint_from_training(corpus: Path) -> None:
    held = (corpus / "heldout.txt").read_text().splitlines()
    assert len(held) == 50 and len(set(held)) == 50
    used = {s for line in (corpus / "annotations.jsonl").read_text().splitlines()
            for s in json.loads(line)["sentences"]}
    assert not used & set(held)


def test_resume_skips_done(corpus: Path) -> None:
    before = {p.name: p.stat().st_mtime_ns for p in (corpus / "wavs").iterdir()}
    cmd = [sys.executable, str(SCRIPT), "--out", str(corpus), "--hours", "1", "--seed", "0", "--max-utts", "3",
           "--filler-rate", "0.9", "--breath-at-start", "1.0"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert {p.name: p.stat().st_mtime_ns for p in (corpus / "wavs").iterdir()} == before
