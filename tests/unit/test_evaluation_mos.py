"""Distill-MOS naturalness (evaluation/mos.py) on real recorded speech (Debian
pocketsphinx-testdata LibriVox clips) and on degraded copies of it; the missing-package error."""

import importlib.util
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core.audio import read_audio, resample
from text2behaviour.core.errors import DependencyError
from text2behaviour.core.model_lookup import SHIPPED_MODELS as SHIPPED
from text2behaviour.evaluation import mos

CLIPS = mos.librivox_clips()


def _degrade(x: np.ndarray, snr_db: float, seed: int = 0) -> np.ndarray:
    noise = np.random.default_rng(seed).standard_normal(len(x)).astype(np.float32)
    noise *= np.sqrt(np.mean(x ** 2) / np.mean(noise ** 2)) * 10 ** (-snr_db / 20)
    return x + noise


@pytest.mark.parametrize("clip", [0, 1])
@pytest.mark.skipif(not mos.available() or not CLIPS, reason="needs distillmos and pocketsphinx-testdata")
def test_mos_ranks_clean_above_degraded(clip):
    wav, sr = read_audio(CLIPS[clip][0])
    clean, mild, noisy = mos.score_many([(wav, sr), (_degrade(wav, 20.0), sr), (_degrade(wav, 0.0), sr)])
    clipped = mos.score(np.clip(wav * 30, -0.2, 0.2), sr)  # hard clipping, ~29 dB over the peak
    assert clean > mild > noisy
    assert clean - noisy >= 1.0 and clean - clipped >= 0.5
    assert 1.0 <= noisy and clean <= 5.0


@pytest.mark.skipif(not mos.available() or not CLIPS, reason="needs distillmos and pocketsphinx-testdata")
def test_mos_any_rate_and_silence():
    wav, sr = read_audio(CLIPS[1][0])
    a = mos.score(wav, sr)
    b = mos.score(resample(wav, sr, 22050), 22050)  # resampled back to 16 kHz inside
    assert abs(a - b) < 0.05
    assert mos.score(np.zeros(sr, np.float32), sr) == 1.0 and mos.score(np.zeros(0), sr) == 1.0


def test_librivox_clips_parse(tmp_path):
    (tmp_path / "a.wav").write_bytes(b"")
    (tmp_path / "transcription").write_text("<s> he was  here </s> (a)\n<s> gone </s> (missing)\n")
    assert mos.librivox_clips(str(tmp_path)) == [(str(tmp_path / "a.wav"), "he was here")]
    assert mos.librivox_clips(str(tmp_path / "none")) == []


def test_missing_package_is_one_line(monkeypatch, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "distillmos" else real(n, *a))
    monkeypatch.setattr(mos, "_MODEL", None)
    assert not mos.available()
    with pytest.raises(DependencyError, match=r"needs distillmos: pip install --no-deps distillmos"):
        mos.score(np.ones(100, np.float32), 16000)
    (tmp_path / "p.txt").write_text("Yes.\n")
    r = CliRunner().invoke(app, ["evaluate", "tts", "--models", str(SHIPPED), "--prompts",
                                 str(tmp_path / "p.txt"), "--mos", "-o", str(tmp_path / "rep")])
    assert r.exit_code == DependencyError.exit_code
    assert r.output.strip().count("\n") == 0 and "--mos needs distillmos" in r.output
    assert not (tmp_path / "rep").exists()


@pytest.mark.skipif(not mos.available() or not CLIPS, reason="needs distillmos and pocketsphinx-testdata")
def test_evaluate_tts_reports_mos_for_system_and_references(tmp_path):
    refs = tmp_path / "refs"
    refs.mkdir()
    wav, sr = read_audio(CLIPS[1][0])
    for name, x in (("clean", wav), ("noisy", _degrade(wav, 0.0))):
        from text2behaviour.core.audio import write_wav

        write_wav(refs / f"{name}.wav", x, sr)
    (refs / "clean.txt").write_text(CLIPS[1][1])
    (tmp_path / "p.txt").write_text("Yes.\nThank you.\n")
    out = tmp_path / "rep"
    r = CliRunner().invoke(app, ["evaluate", "tts", "--models", str(SHIPPED), "--prompts", str(tmp_path / "p.txt"),
                                 "--references", str(refs), "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    items = rep["models"]["tts-demo"]["items"]
    assert all(1.0 <= it["mos"] <= 5.0 and 1.0 <= it["mos_raw"] <= 5.0 for it in items)
    assert rep["models"]["tts-demo"]["summary"]["mos_mean"] == pytest.approx(np.mean([it["mos"] for it in items]))
    ref = {it["file"]: it for it in rep["references"]["items"]}
    assert ref["clean.wav"]["mos"] > ref["noisy.wav"]["mos"] + 1.0
    if rep["wer_measured"]:  # WER only where a transcript lies beside the recording
        assert "hyp" in ref["clean.wav"] and "hyp" not in ref["noisy.wav"]
        s = rep["references"]["summary"]
        from text2behaviour.evaluation.asr import wer

        assert s["wer_files"] == 1 and s["wer"] == wer([CLIPS[1][1]], [ref["clean.wav"]["hyp"]]) < 0.5
    md = (out / "report.md").read_text()
    assert "## Reference recordings" in md and "| clean.wav |" in md and "Distill-MOS per prompt" in md
    assert "MOS raw" in md and "-85 dBFS dither" in md


def test_dither_is_fixed_and_at_minus_85_dbfs():
    x = np.zeros(48000, np.float32)
    a, b = mos.dither(x), mos.dither(x)
    assert np.array_equal(a, b) and not np.array_equal(a, mos.dither(x, seed=1))
    rms_db = 20 * np.log10(np.sqrt(np.mean(a.astype(np.float64) ** 2)))
    assert abs(rms_db - mos.DITHER_DBFS) < 0.2
    y = np.linspace(-0.5, 0.5, 1000, dtype=np.float32)
    assert np.abs(mos.dither(y) - y).max() < 1e-3  # inaudible beside speech


@pytest.mark.skipif(not mos.available() or not CLIPS, reason="needs distillmos and pocketsphinx-testdata")
def test_dither_lifts_digital_silence_not_speech():
    """Speech with exact-zero pauses scores lower raw than dithered; a clip with its own noise
    floor barely moves (the dither is 60 dB under its speech)."""
    wav, sr = read_audio(CLIPS[0][0])
    gated = wav.copy()
    frame = sr // 50
    for i in range(0, len(gated) - frame, frame):  # a crude gate: quiet 20 ms frames become zeros
        if np.sqrt(np.mean(gated[i:i + frame] ** 2)) < 0.02 * np.abs(wav).max():
            gated[i:i + frame] = 0.0
    dithered, raw = mos.score_with_raw(gated, sr)
    assert dithered > raw + 0.3  # measured: 3.54 against 2.85
    d, r = mos.score_with_raw(wav, sr)
    assert abs(d - r) < 0.1
