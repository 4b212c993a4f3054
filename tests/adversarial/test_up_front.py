"""Every option is checked before any synthesis: a bad value fails with exit 2 while the TTS
and the vocoder have not run (they are replaced by functions that fail the test)."""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core.errors import InputError
from text2behaviour.pipeline.options import SynthesisOptions
from text2behaviour.pipeline.style import read_style_curve, style_curve_points
from text2behaviour.pipeline.synthesizer import Synthesizer
from text2behaviour.tts.inference import TTS

from . import hostile

runner = CliRunner()
# the tiny gesture model's style controls are height, radius, speed, symmetry (quantiles 0..1)
LATE_BAD = "time,height\n0,0.5\n1,0.6\n2,0.7\n3,1.7\n"


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return hostile.tiny_models(tmp_path_factory.mktemp("upfront") / "models")


@pytest.fixture
def no_tts(monkeypatch):
    def ran(*a, **k):
        raise AssertionError("the TTS ran before the options were checked")

    monkeypatch.setattr(TTS, "synthesize", ran)


@pytest.mark.parametrize("content, message", [
    (LATE_BAD, "quantiles must lie in 0..1, got 0.5..1.7"),
    ("time,height\n0,0.5\n1,nan\n", r"c.csv:3: column 'height' must be finite"),
    ("time,height\n0,0.5\ninf,0.6\n", r"c.csv:3: column 'time' must be finite"),
    ("time,height,speed\n0,0.5,0.5\n1,0.5,-0.2\n", "'speed': quantiles must lie in 0..1, got -0.2..0.5"),
    ("time,height\n0,0.5\n1,0.5\n2,0.5\n0.5,0.5\n", "'time' must increase"),
    ("time,wiggle\n0,0.5\n", "unknown style curve 'wiggle'"),
])
def test_style_curve_values_fail_before_the_tts(models, tmp_path, no_tts, content, message):
    (tmp_path / "c.csv").write_text(content)
    r = runner.invoke(app, ["synth", "hello", "-o", str(tmp_path / "o"), "--models", str(models), "--no-video",
                            "--style-curve", str(tmp_path / "c.csv")])
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith("error: ") and len(r.stderr.splitlines()) == 1, r.stderr
    assert re.search(message, r.stderr), r.stderr
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_library_checks_every_curve_value_before_the_tts(models, tmp_path, no_tts):
    (tmp_path / "c.csv").write_text(LATE_BAD)
    s = Synthesizer.load(models)
    with pytest.raises(InputError, match="height.*0.5..1.7"):
        s.synthesize("hello", SynthesisOptions(style_curve=tmp_path / "c.csv", video=False))
    (tmp_path / "p.csv").write_text("time,height\n0,0.1\n9,123.0\n")  # physical: clamped, never an error
    with pytest.raises(AssertionError, match="the TTS ran"):
        s.synthesize("hello", SynthesisOptions(style_curve=tmp_path / "p.csv", style_units="physical", video=False))


def test_the_curve_file_is_checked_when_the_options_are_made(tmp_path):
    with pytest.raises(InputError, match="style curve file not found"):
        SynthesisOptions(style_curve=tmp_path / "none.csv")
    (tmp_path / "c.csv").write_text("time,height\n0,1\n1,x\n")
    with pytest.raises(InputError, match=r"c.csv:3: column 'height' is not a number$"):
        SynthesisOptions(style_curve=tmp_path / "c.csv")
    with pytest.raises(InputError, match="item 4: .*c.csv:3"):
        SynthesisOptions().with_item({"style_curve": str(tmp_path / "c.csv")}, "item 4")


def test_curve_with_a_bom_and_spaced_headers_reads_as_written(tmp_path):
    (tmp_path / "c.csv").write_bytes("\ufefftime, height\n0,0.2\n1,0.8\n".encode())
    t, vals = style_curve_points(tmp_path / "c.csv")
    assert t.tolist() == [0.0, 1.0] and vals["height"].tolist() == [0.2, 0.8]
    assert read_style_curve(tmp_path / "c.csv", 3, 2.0)["height"].tolist() == pytest.approx([0.2, 0.5, 0.8])


@pytest.mark.parametrize("argv, flag", [
    (["--seed", "-1"], "--seed"),
    (["--temperature", "1e30"], "--temperature"),
    (["--samples", "65"], "--samples"),
    (["--pace", "0"], "--pace"),
    (["--fps", "0"], "--fps"),
    (["--style", "height=1.5"], "height"),
    (["--style", "wiggle=0.5"], "wiggle"),
    (["--name", "a/b"], "output name"),
    (["--models", "/nonexistent/models"], "/nonexistent/models"),
])
def test_synth_options_fail_before_the_tts(models, tmp_path, no_tts, argv, flag):
    base = ["synth", "hello", "-o", str(tmp_path / "o"), "--no-video"]
    r = runner.invoke(app, base + (argv if "--models" in argv else ["--models", str(models), *argv]))
    assert r.exit_code == 2 and r.stderr.startswith("error: ") and flag in r.stderr, r.output


PAUSES = "Hi. " + "[pause=10] " * 1200  # issue 33: 13 kB of text, 12 000 s of silence


@pytest.fixture
def no_decoding(monkeypatch):
    def ran(*a, **k):
        raise AssertionError("the TTS decoded before the output limits were checked")

    monkeypatch.setattr(TTS, "decode", ran)


@pytest.mark.parametrize("text, argv, env, message", [
    (PAUSES, [], {}, r"about 12001 s of audio \(12000 s of it pauses\), more than the limit of 7200 s .*"
                     r"T2B_MAX_OUTPUT_S\)$"),
    ("Hi. " + "[pause=10] " * 300, ["--fps", "1000"], {}, r"limit of 432 s for one synthesis with 1 sample\(s\) "
                                                           r"at 1000 fps \(at most 432000 motion frames"),
    ("Hi. " + "[pause=10] " * 40, ["--samples", "64"], {}, "64 sample"),
    ("Hello there, how are you?", ["--pace", "0.25"], {"T2B_MAX_OUTPUT_S": "5"}, "limit of 5 s"),
])
def test_output_duration_fails_before_any_decoding(models, tmp_path, monkeypatch, no_decoding, text, argv, env,
                                                    message):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    r = runner.invoke(app, ["synth", text, "-o", str(tmp_path / "o"), "--models", str(models), "--no-video", *argv])
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith("error: ") and len(r.stderr.splitlines()) == 1, r.stderr
    assert re.search(message, r.stderr.strip()), r.stderr


def test_the_library_and_tts_alone_check_the_output_duration(models, no_decoding):
    s = Synthesizer.load(models)
    with pytest.raises(InputError, match="more than the limit of 7200 s"):
        s.synthesize(PAUSES, SynthesisOptions(video=False))
    with pytest.raises(InputError, match="more than the limit of 7200 s"):
        s.speak(PAUSES)
    with pytest.raises(InputError, match="more than the limit of 7200 s"):
        list(s.tts.stream(PAUSES))  # what the server's stream plans
    with pytest.raises(InputError, match="at 1000 fps"):
        s.synthesize("Hi. " + "[pause=10] " * 300, SynthesisOptions(video=False, fps=1000))


def test_a_recording_over_the_limit_fails_before_it_is_read(models, tmp_path, monkeypatch):
    import text2behaviour.core.audio as audio

    def read(*a, **k):
        raise AssertionError("the recording was read before the output limits were checked")

    monkeypatch.setattr(audio, "read_audio", read)
    (tmp_path / "in").mkdir()
    hostile.long_wav_header(tmp_path / "in" / "long.wav", 3 * 3600)
    r = runner.invoke(app, ["gesture", str(tmp_path / "in" / "long.wav"), "-o", str(tmp_path / "g"), "--models",
                            str(models), "--no-video"])
    assert r.exit_code == 2 and "long.wav: the recording lasts 10800 s of audio, more than the limit of 7200 s" in \
        r.stderr, r.output
    r = runner.invoke(app, ["gesture", str(tmp_path / "in"), "-o", str(tmp_path / "g"), "--models", str(models),
                            "--no-video"])  # a folder run: that item fails, with the same line
    assert r.exit_code == 1 and "failed long: " in r.stderr and "10800 s" in r.stderr, r.output
    assert not list((tmp_path / "g").glob("long.*"))


@pytest.mark.parametrize("v", ["0.001", "1e-300", "1000.5", "nan"])
def test_fps_extremes_fail_before_the_tts(models, tmp_path, no_tts, v):
    r = runner.invoke(app, ["synth", "hi", "-o", str(tmp_path / "o"), "--models", str(models), "--no-video",
                            "--fps", v])
    assert r.exit_code == 2 and r.stderr.startswith("error: --fps must be a frame rate between 1/60"), r.output


@pytest.mark.parametrize("content", [
    "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:SECRET:/usr/sbin\n",
    "SECRET,token\n1,2\n",
    "time,height\n0,SECRET\n",
    "time,height\n0,0.5\nSECRET,0.6\n",
    "time\nSECRET\n",
    "\x00\x01SECRET\x02",
])
def test_style_curve_errors_name_the_file_and_the_problem_never_its_text(models, tmp_path, no_tts, content):
    """issue 33: --style-curve /etc/passwd printed its first line. The messages name the file, row and
    the columns of a file that has a 'time' column (a curve), never a cell or another file's line."""
    (tmp_path / "c.csv").write_text(content)
    r = runner.invoke(app, ["synth", "hi", "-o", str(tmp_path / "o"), "--models", str(models), "--no-video",
                            "--style-curve", str(tmp_path / "c.csv")])
    assert r.exit_code == 2 and r.stderr.startswith(f"error: {tmp_path / 'c.csv'}"), r.output
    assert "SECRET" not in r.stderr and "root:x" not in r.stderr, r.stderr
