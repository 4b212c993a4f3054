"""Forced alignment of plain transcripts (pocketsphinx) on audio with known word boundaries:
flite speaks each word alone; the words are joined with known silences."""

import shutil
import subprocess

import numpy as np
import pytest
import soundfile as sf

from text2behaviour.core.errors import InputError
from text2behaviour.tts import align

pytestmark = [
    pytest.mark.skipif(shutil.which("flite") is None, reason="flite (apt) is not installed"),
    pytest.mark.skipif(not align.available(), reason="pocketsphinx is not installed"),
]

WORDS = "the zorblat said five hundred people walked into the garden yesterday".split()


def _word(tmp_path, w: str) -> tuple[np.ndarray, int]:
    f = tmp_path / f"{w}.wav"
    subprocess.run(["flite", "-t", w, "-o", str(f)], check=True)
    x, sr = sf.read(f, dtype="float32")
    loud = np.flatnonzero(np.abs(x) > 0.02)
    return x[loud[0]: loud[-1] + 1], sr


def _recording(tmp_path, gaps=(0.25, 0.1, 0.4)):
    parts, truth, t = [], [], 0.5
    for k, w in enumerate(WORDS):
        x, sr = _word(tmp_path, w)
        gap = gaps[k % len(gaps)]
        parts += [np.zeros(int(sr * (t if k == 0 else gap)), np.float32), x]
        start = sum(len(p) for p in parts[:-1]) / sr
        truth.append((w, start, start + len(x) / sr))
    parts.append(np.zeros(int(sr * 0.5), np.float32))
    return np.concatenate(parts), sr, truth


def test_word_boundaries_within_50_ms(tmp_path):
    wav, sr, truth = _recording(tmp_path)
    got = align.force_align(wav, sr, "The zorblat said 500 people walked into the garden yesterday.")
    assert [g["word"] for g in got] == [w for w, _, _ in truth]  # "500" spelled out, OOV "zorblat" aligned
    err_start = [abs(g["start"] - s) for g, (_, s, _) in zip(got, truth, strict=True)]
    err_end = [abs(g["end"] - e) for g, (_, _, e) in zip(got, truth, strict=True)]
    assert np.median(err_start) < 0.05 and np.median(err_end) < 0.05, (err_start, err_end)
    assert all(a["end"] <= b["start"] + 1e-6 for a, b in zip(got, got[1:], strict=False))


def test_alignment_errors_are_one_line(tmp_path):
    wav, sr, _ = _recording(tmp_path)
    with pytest.raises(InputError, match="no words"):
        align.force_align(wav, sr, "[breath] ...")
    assert align.ipa_to_arpabet(["z", "ˈ", "ɔːɹ", "b", "l", "æ", "t"]) == "Z AO R B L AE T"


def test_prepare_recordings_with_plain_transcript(tmp_path):
    from text2behaviour.pipeline.corpora import prepare_recordings

    wav, sr, truth = _recording(tmp_path, gaps=(0.2, 0.2, 0.2, 0.2, 0.2, 1.0))
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    sf.write(corpus / "talk.wav", wav, sr)
    (corpus / "talk.txt").write_text("The zorblat said five hundred\npeople walked into the garden yesterday.\n")
    s = prepare_recordings(corpus, tmp_path / "out", tts=False)
    assert s["recordings"] == 1 and s["speech_segments"] >= 1
    meta = (tmp_path / "out" / "speech" / "metadata.csv").read_text().split()
    assert "zorblat" in " ".join(meta).lower() and "yesterday" in " ".join(meta).lower()
    (corpus / "other.wav").write_bytes((corpus / "talk.wav").read_bytes())
    with pytest.raises(InputError, match="other.wav: no transcript"):
        prepare_recordings(corpus, tmp_path / "out2", tts=False)
