"""Each corpus recipe on a small generated fixture in exactly its published layout."""

import json

import numpy as np
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core.audio import resample, write_wav
from text2behaviour.gesture.bvh import write_bvh
from text2behaviour.gesture.synthetic import synthetic_corpus, synthetic_motion

from ..unit.test_tts_corpus import speech_with_breaths

runner = CliRunner()
WORDS = "so I think that we went home and then uh it was fine you know the day was long um right".split()


def _genea(root, n=2):
    base = root / "GENEA_2020" / "Training_data"
    for sub in ("Audio", "Motion", "Transcripts"):
        (base / sub).mkdir(parents=True)
    for i in range(n):
        name = f"Recording_{i + 1:03d}"
        wav, sr, spans = speech_with_breaths(i)
        write_wav(base / "Audio" / f"{name}.wav", resample(wav, sr, 48000), 48000)
        dur = len(wav) / sr
        write_bvh(base / "Motion" / f"{name}.bvh", synthetic_motion(int(dur * 60), fps=60.0, seed=i))
        words, t = [], 0.3
        while t + 0.3 < dur:
            if not any(s - 0.1 < t + 0.3 and t < e + 0.1 for s, e in spans):
                words.append({"start_time": f"{t:.3f}s", "end_time": f"{t + 0.3:.3f}s",
                              "word": WORDS[len(words) % len(WORDS)]})
            t += 0.4
        results = [{"alternatives": [{"transcript": " ".join(w["word"] for w in words[k:k + 8]), "confidence": 0.9,
                                      "words": words[k:k + 8]}]} for k in range(0, len(words), 8)]
        (base / "Transcripts" / f"{name}.json").write_text(json.dumps(results))
    return root / "GENEA_2020"


def test_genea_recipe(tmp_path):
    corpus = _genea(tmp_path)
    out = tmp_path / "out"
    args = ["prepare", "genea", str(corpus), "-o", str(out), "--config", "recipes/genea2020/gesture_data.toml"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    man = [json.loads(x) for x in (out / "gesture" / "manifest.jsonl").read_text().splitlines()]
    assert len(man) == 2 * 3 * 2  # recordings x phases (60 -> 20 fps) x mirror
    assert {m["phase"] for m in man} == {0, 1, 2}
    stats = json.loads((out / "gesture" / "stats.json").read_text())
    assert stats["fps"] == 20.0
    segs = [json.loads(x) for x in (out / "speech" / "segments.jsonl").read_text().splitlines()]
    assert segs and all(1.0 <= s["end"] - s["start"] <= 12.3 for s in segs)
    assert any(s["text"].startswith("[breath] ") for s in segs) and any("[uh]" in s["text"] for s in segs)
    tts = [json.loads(x) for x in (out / "tts" / "manifest.jsonl").read_text().splitlines()]
    assert len(tts) == len(segs) and any("[breath]" in t["tokens"] for t in tts)
    # resumable: a second run redoes no recording of the speech part
    r = runner.invoke(app, args + ["--no-tts"])
    assert r.exit_code == 0 and "2 of 2 recordings already done" in r.output


def test_genea_recipe_bad_folder(tmp_path):
    (tmp_path / "x").mkdir()
    r = runner.invoke(app, ["prepare", "genea", str(tmp_path / "x"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "no Audio/ folder" in r.output and len(r.output.strip().splitlines()) == 1


def test_zeggs_recipe(tmp_path):
    src = tmp_path / "gen"
    synthetic_corpus(src, n_clips=3, seconds=2.0, fps=60.0)
    corpus = tmp_path / "zeggs" / "original"
    corpus.mkdir(parents=True)
    names = ["001_Neutral_0_x_1_0", "015_Happy_0_x_1_0", "002_Neutral_1_x_1_0"]
    for i, n in enumerate(names):
        for ext in ("bvh", "wav"):
            (src / f"clip_{i:02d}.{ext}").rename(corpus / f"{n}.{ext}")
    out = tmp_path / "out"
    r = runner.invoke(app, ["prepare", "zeggs", str(corpus), "-o", str(out),
                            "--config", "recipes/zeggs/gesture_data.toml"])
    assert r.exit_code == 0, r.output
    assert "2 styles (Happy, Neutral)" in r.output
    styles = json.loads((out / "styles.json").read_text())
    assert styles["Neutral"]["clips"] == 2 * styles["Happy"]["clips"] == 2 * 3 * 2
    man = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert {m["style_label"] for m in man if "015_Happy" in m["bvh"]} == {"Happy"}
    (corpus / "badname.bvh").write_bytes((corpus / f"{names[0]}.bvh").read_bytes())
    (corpus / "badname.wav").write_bytes((corpus / f"{names[0]}.wav").read_bytes())
    r = runner.invoke(app, ["prepare", "zeggs", str(corpus), "-o", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "badname: file name has no style label" in r.output


def test_ljspeech_recipe(tmp_path):
    root = tmp_path / "LJSpeech-1.1"
    (root / "wavs").mkdir(parents=True)
    rows = [("LJ001-0001", "Printing, in the only sense with which we are at present concerned,",
             "Printing, in the only sense with which we are at present concerned,"),
            ("LJ001-0002", "in being comparatively modern, 1st of all.",
             "in being comparatively modern, first of all.")]
    rng = np.random.default_rng(0)
    for uid, _, _ in rows:
        write_wav(root / "wavs" / f"{uid}.wav", (0.1 * rng.standard_normal(22050)).astype(np.float32), 22050)
    (root / "metadata.csv").write_text("".join("|".join(r) + "\n" for r in rows), encoding="utf-8")
    r = runner.invoke(app, ["prepare", "tts", str(root), "-o", str(tmp_path / "out"), "--text-column", "2"])
    assert r.exit_code == 0, r.output
    man = [json.loads(x) for x in (tmp_path / "out" / "manifest.jsonl").read_text().splitlines()]
    assert [m["id"] for m in man] == ["LJ001-0001", "LJ001-0002"] and "first" in man[1]["text"]
    assert all((tmp_path / "out" / m["mel"]).is_file() for m in man)


def test_every_recipe_tts_config_builds_its_model():
    """The TOML files the recipes and docs point at resolve to a model (no stale keys)."""
    from pathlib import Path

    from text2behaviour.tts.model import DurationTacotron, Tacotron
    from text2behaviour.tts.train import load_train_config

    root = Path(__file__).resolve().parents[2] / "recipes"
    configs = sorted(p for p in root.glob("*/tts*.toml"))
    assert {p.name for p in configs} >= {"tts.toml", "tts_durations.toml", "tts_small.toml"}
    for p in configs:
        cfg = load_train_config(p)
        model = cfg.tts_arch.model_cls(cfg.model_config(170, 80))
        assert isinstance(model, DurationTacotron if cfg.arch == "durations" else Tacotron), p
        assert 1e6 < model.num_parameters() < 6e6, (p, model.num_parameters())
