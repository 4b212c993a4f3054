"""Issue 31's viseme targets on the shipped models (text2behaviour/assets/models) and real
sentences: visemes cover >= 90 % of the speech, every bilabial (p, b, m) lies inside a PP viseme
within 30 ms, pauses of 200 ms or more are sil; checked on the TTS's own timings and, where
pocketsphinx is installed, against an independent forced alignment of the synthesised audio.
Also `--lipsync arkit` and `t2b gesture REC.wav --transcript TEXT` end to end."""

import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.pipeline.synthesizer import Synthesizer
from text2behaviour.tts import align
from text2behaviour.tts.visemes import ARKIT_NAMES, STRESS_LEVELS, check_visemes, token_visemes

from ..output_schema import check
from .shipped_outputs import MODELS

SENTENCES = [
    "Hello there. My mother bought apples, um, from the market.",
    "Please bring a big blue umbrella; the weather may be bad by Tuesday afternoon.",
    "So, uh, I was thinking about this the other day. [breath] And, um, it really is quite simple, you know.",
    "Peter Piper picked a peck of pickled peppers. [pause=0.5] Maybe more.",
    "We met a famous member of the Parliament in Cambridge at a summer banquet.",
]
BILABIALS = ("p", "b", "m", "m̩")
TOL_S = 0.03
runner = CliRunner()

pytestmark = pytest.mark.skipif(not (MODELS / "tts-demo.safetensors").is_file(), reason="no shipped models")


@pytest.fixture(scope="module")
def spoken():
    s = Synthesizer.load(need=("tts", "vocoder"))
    return [s.speak(t) for t in SENTENCES]


def _overlap(vis, a, b, keep):
    return sum(max(0.0, min(b, v["end"]) - max(a, v["start"])) for v in vis if keep(v["viseme"]))


def _audio_silences(wav, sr, min_s=0.2, db=-45.0):
    hop = sr // 100
    n = len(wav) // hop
    rms = np.sqrt(np.mean(wav[: n * hop].reshape(n, hop).astype(np.float64) ** 2, axis=1) + 1e-12)
    quiet = np.concatenate([[False], 20 * np.log10(rms) < db, [False]])
    edges = np.flatnonzero(np.diff(quiet.astype(int)))
    return [(a / 100, b / 100) for a, b in zip(edges[::2], edges[1::2], strict=True) if (b - a) / 100 >= min_s]


def test_visemes_meet_the_targets_on_the_tts_timings(spoken):
    sil_fractions = []
    for text, sp in zip(SENTENCES, spoken, strict=True):
        vis = sp.visemes
        check_visemes(vis, sp.duration_s)  # contiguous over [0, duration], Oculus names only
        toks = sp.tokens
        assert not any(t["symbol"] in STRESS_LEVELS for t in toks) and any("stress" in t for t in toks), text
        for a, b in zip(toks, toks[1:], strict=False):  # no untimed gap: the chunk gaps are pause tokens
            assert b["start"] - a["end"] <= 1e-3, (text, a, b)
        # coverage: speech time under the phone's own viseme (/h/ and glottal stops have none)
        speech = [t for t in toks if t["kind"] in ("phone", "filler") and t["end"] > t["start"]
                  and set(token_visemes(t["symbol"], t["kind"])) - {"next"}]
        own = sum(_overlap(vis, t["start"], t["end"], set(token_visemes(t["symbol"], t["kind"])).__contains__)
                  for t in speech)
        assert own / sum(t["end"] - t["start"] for t in speech) >= 0.9, text
        bil = [t for t in toks if t["symbol"] in BILABIALS]
        for t in bil:
            assert any(v["viseme"] == "PP" and v["start"] <= t["start"] + TOL_S and v["end"] >= t["end"] - TOL_S
                       for v in vis), (text, t)
        pauses = [t for t in toks if t["kind"] in ("pause", "breath") and t["end"] - t["start"] >= 0.2]
        for t in pauses:
            a, b = t["start"] + TOL_S, t["end"] - TOL_S
            assert _overlap(vis, a, b, lambda v: v == "sil") == pytest.approx(b - a), (text, t)
        # silences in the audio itself (under -45 dB for 200 ms): the timings put sil there too
        for a, b in _audio_silences(sp.wav, sp.sample_rate):
            sil_fractions.append(_overlap(vis, a + TOL_S, b - TOL_S, lambda v: v == "sil") / (b - a - 2 * TOL_S))
    assert sum(t["symbol"] in BILABIALS for sp in spoken for t in sp.tokens) >= 40
    assert sum(t["kind"] == "pause" for sp in spoken for t in sp.tokens) >= 5
    assert len(sil_fractions) >= 8 and np.mean(sil_fractions) >= 0.8, sil_fractions


@pytest.mark.skipif(not align.available(), reason="pocketsphinx is not installed")
def test_bilabials_of_an_independent_alignment_fall_in_pp_visemes(spoken):
    """pocketsphinx's phones of the synthesised audio (not the TTS's timings): the centre of
    nearly every bilabial it finds lies in a PP viseme, within 30 ms."""
    hits = total = 0
    for text, sp in zip(SENTENCES, spoken, strict=True):
        tokens, _ = align.align_phones(sp.wav, sp.sample_rate, re.sub(r"\[[^\]]*\]", " ", text))
        for t in tokens:
            if t["symbol"] in BILABIALS:
                c = (t["start"] + t["end"]) / 2
                total += 1
                hits += any(v["viseme"] == "PP" and v["start"] - TOL_S <= c <= v["end"] + TOL_S for v in sp.visemes)
    assert total >= 35 and hits / total >= 0.85, (hits, total)


def test_synth_lipsync_arkit_at_the_motion_rate(tmp_path):
    r = runner.invoke(app, ["synth", SENTENCES[3], "-o", str(tmp_path), "--name", "p", "--no-video", "--fps", "30",
                            "--lipsync", "arkit"])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "p.json").read_text())
    check(rec, "synth_record")
    ls = rec["lipsync"]
    assert ls["format"] == "arkit" and ls["fps"] == 30 and ls["n_frames"] == rec["n_frames"] == len(ls["weights"])
    assert ls["names"] == list(ARKIT_NAMES) and rec["options"]["lipsync"] == "arkit"
    w = np.asarray(ls["weights"])
    jaw, press = ARKIT_NAMES.index("jawOpen"), ARKIT_NAMES.index("mouthPressLeft")
    closed = [w[min(len(w) - 1, round((t["start"] + t["end"]) / 2 * 30))] for t in rec["tokens"]
              if t["symbol"] in BILABIALS]
    assert len(closed) >= 8 and max(f[jaw] for f in closed) < 0.3 and np.mean([f[press] for f in closed]) > 0.2
    # and open on the vowels: well above the bilabials' 0.3 (this sentence's widest vowel, a short
    # "aa" of target 0.65 smoothed by the 30 ms co-articulation Gaussian, peaks at 0.49-0.55
    # depending on the TTS's durations)
    assert w[:, jaw].max() > 0.45
    assert np.abs(np.diff(w[:, jaw])).max() < 0.35  # ramps, never a jump from shut to wide open
    bad = runner.invoke(app, ["synth", "Hi.", "-o", str(tmp_path), "--no-video", "--lipsync", "rhubarb"])
    assert bad.exit_code == 2 and "--lipsync must be arkit, got 'rhubarb'" in bad.output


@pytest.mark.skipif(not align.available(), reason="pocketsphinx is not installed")
def test_gesture_transcript_gives_visemes_by_forced_alignment(spoken, tmp_path):
    import soundfile as sf

    sp = spoken[0]
    wav = tmp_path / "rec.wav"
    sf.write(wav, sp.wav, sp.sample_rate)
    text = "Hello there. My mother bought apples, um, from the market."
    r = runner.invoke(app, ["gesture", str(wav), "-o", str(tmp_path / "g"), "--no-video", "--transcript", text,
                            "--lipsync", "arkit"])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "g" / "rec.json").read_text())
    check(rec, "gesture_record")
    assert rec["transcript"] == text and [w["text"] for w in rec["words"]][:3] == ["hello", "there", "my"]
    check_visemes(rec["visemes"], rec["duration_s"])
    assert len(rec["lipsync"]["weights"]) == rec["n_frames"]
    # its PP visemes sit on the TTS's bilabials (the recording is the TTS's own speech)
    bil = [t for t in sp.tokens if t["symbol"] in BILABIALS]
    near = [any(v["viseme"] == "PP" and v["start"] - 0.05 <= (t["start"] + t["end"]) / 2 <= v["end"] + 0.05
                for v in rec["visemes"]) for t in bil]
    assert sum(near) >= len(bil) - 1, (near, bil)
    for args, msg in ((["--lipsync", "arkit"], "--lipsync needs --transcript"),
                      (["--transcript", "[breath] ..."], "transcript has no words")):
        bad = runner.invoke(app, ["gesture", str(wav), "-o", str(tmp_path / "h"), "--no-video", *args])
        assert bad.exit_code == 2 and msg in bad.output and "Traceback" not in bad.output, bad.output
        assert len(bad.output.strip().splitlines()) == 1, bad.output
    bad = runner.invoke(app, ["gesture", str(tmp_path), "-o", str(tmp_path / "h"), "--transcript", "hi"])
    assert bad.exit_code == 2 and "--transcript is for one recording" in bad.output
