"""t2b evaluate tts on a tiny real (2-step) TTS artifact; TTS metric functions on constructed inputs."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.evaluation import tts_metrics as tm
from text2behaviour.evaluation.asr import edit_distance, norm_words, wer

runner = CliRunner()


def test_alignment_health_constructed():
    a = np.zeros((6, 4))
    for t, j in enumerate([0, 1, 1, 2, 1, 3]):  # one step back (2 -> 1)
        a[t, j] = 1.0
    a = np.concatenate([a, np.zeros((3, 4))])  # trailing silence rows are ignored
    h = tm.alignment_health(a, [{"tokens": 3, "coverage": 1.0, "stopped": True},
                                {"tokens": 1, "coverage": 0.0, "stopped": False}], finished=False)
    assert h["monotonicity"] == pytest.approx(4 / 5) and h["max_backward_jump"] == 1
    assert h["coverage"] == pytest.approx(0.75) and h["chunks_stopped"] == 1 and not h["stop_success"]


def test_durations_and_realisation_constructed():
    sr = 16000
    rng = np.random.default_rng(0)
    speech = 0.3 * np.sin(2 * np.pi * 150 * np.arange(sr) / sr)
    breath = 0.02 * rng.standard_normal(sr // 2)  # about -34 dBFS vs -13.5 dBFS speech
    wav = np.concatenate([speech, breath, speech[: sr // 2], np.zeros(sr // 20)]).astype(np.float32)
    toks = [{"kind": "phone", "start": 0.0, "end": 0.5}, {"kind": "phone", "start": 0.5, "end": 1.0},
            {"kind": "breath", "start": 1.0, "end": 1.5}, {"kind": "filler", "start": 1.5, "end": 2.0},
            {"kind": "breath", "start": 2.0, "end": 2.05}]  # too short to count
    d = tm.duration_stats(toks, 2.05)
    assert d["phone"] == {"count": 2, "mean_s": 0.5, "total_s": 1.0} and d["phones_per_s"] == 2.0
    r = tm.realisation(wav, sr, toks)
    assert r["breaths"] == 2 and r["breaths_realised"] == 1 and r["fillers_realised"] == 1
    assert r["speech_level_db"] == pytest.approx(20 * np.log10(0.3 / np.sqrt(2)), abs=0.01)


def test_wer_helpers():
    assert norm_words("So, uh, [breath] I'm HERE.") == ["so", "i'm", "here"]
    assert edit_distance(["a", "b", "c"], ["a", "x", "c", "d"]) == 2
    assert wer(["the cat sat", "hello"], ["the cat", "hello there"]) == pytest.approx(2 / 4)


def test_evaluate_tts_cli(tmp_path):
    from text2behaviour.core.checkpoints import load_checkpoint
    from text2behaviour.tts.train import export_checkpoint, train

    from .pipeline_models import TTS_TINY
    from .tts_synthetic import write_synthetic

    write_synthetic(tmp_path / "data")
    res = train(None, tmp_path / "data", tmp_path / "run", TTS_TINY, progress=False)
    (tmp_path / "models").mkdir()
    export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "models" / "tts-tiny.safetensors")
    (tmp_path / "prompts.txt").write_text("# test prompts\nHello [breath] um there.\nYes.\n")
    out = tmp_path / "rep"
    r = runner.invoke(app, ["evaluate", "tts", "--models", str(tmp_path / "models"), "--prompts",
                            str(tmp_path / "prompts.txt"), "--no-wer", "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)["tts-tiny"]
    assert "prompts" not in r.stderr  # progress is for terminals only (CliRunner's stderr is not one)
    from text2behaviour.evaluation.tts_report import evaluate_tts

    shown: list[str] = []
    evaluate_tts(tmp_path / "models", tmp_path / "prompts.txt", tmp_path / "rep2", wer=False, log=shown.append)
    assert "tts-tiny: 1/2 prompts" in shown and "tts-tiny: 2/2 prompts" in shown  # the progress the CLI shows
    assert s["prompts"] == 2 and 0 <= s["stop_success_rate"] <= 1 and 0 <= s["monotonicity_mean"] <= 1
    assert s["breaths"] == 1 and s["fillers"] == 1 and "wer" not in s
    rep = json.loads((out / "report.json").read_text())
    assert len(rep["models"]["tts-tiny"]["items"]) == 2
    assert (out / "alignment_tts-tiny.png").is_file() and (out / "phone_durations.png").is_file()
    assert "| tts-tiny | griffinlim |" in (out / "report.md").read_text()


def test_wer_scores_the_normalised_text_and_reports_the_raw_one():
    from text2behaviour.evaluation.tts_metrics import summarise

    base = {"alignment": {"stop_success": True, "monotonicity": 1.0, "coverage": 1.0},
            "durations": {"duration_s": 1.0, "phones_per_s": 10.0, "phone": {"count": 1, "mean_s": 0.1}},
            "realisation": {"breaths": 0, "breaths_realised": 0, "fillers": 0, "fillers_realised": 0}}
    items = [{**base, "ref": "I paid five dollars.", "ref_raw": "I paid $5.", "hyp": "i paid five dollars"},
             {**base, "ref": "at three p m", "ref_raw": "at 3pm", "hyp": "at three p m"}]
    s = summarise(items)
    assert s["wer"] == 0.0
    # raw: "i paid 5" vs "i paid five dollars" (1 sub + 1 ins), "at 3pm" vs "at three p m" (1 sub + 2 ins)
    assert s["wer_raw"] == pytest.approx(5 / 5)
