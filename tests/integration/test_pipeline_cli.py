"""End to end through the CLI on tiny real models: synth, tts, gesture, render, batch, models."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from typer.testing import CliRunner

from text2behaviour.cli import app
from text2behaviour.core.audio import audio_info
from text2behaviour.gesture.bvh import read_bvh

from .pipeline_models import build_models

runner = CliRunner()


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return build_models(tmp_path_factory.mktemp("pipeline"))


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _synchronous(wav_path, bvh_path):
    dur = audio_info(wav_path)["duration_s"]
    b = read_bvh(bvh_path)
    assert abs(b.n_frames / b.fps - dur) <= 1.0 / b.fps, (b.n_frames, b.fps, dur)
    assert b.n_frames == round(dur * b.fps)
    return b


def test_synth_writes_four_synchronous_files(models, tmp_path):
    r = _run("synth", "So, uh, hello [breath] there, um, friend.", "-o", tmp_path, "--models", models,
             "--name", "hi", "--style", "height=0.8,speed=0.2", "--seed", "3", "--temperature", "0.7",
             "--smoothing", "0.5")
    assert r.exit_code == 0, r.output
    for ext in ("wav", "bvh", "json", "mp4"):
        assert (tmp_path / f"hi.{ext}").stat().st_size > 0
    b = _synchronous(tmp_path / "hi.wav", tmp_path / "hi.bvh")
    rec = json.loads((tmp_path / "hi.json").read_text())
    assert rec["text"].startswith("So, uh") and rec["seeds"] == [3] and rec["temperature"] == 0.7
    assert rec["smoothing"] == 0.5 and rec["options"]["smoothing"] == 0.5
    assert rec["style"]["values"] == {"height": 0.8, "speed": 0.2}
    kinds = [t["kind"] for t in rec["tokens"]]
    assert "breath" in kinds and kinds.count("filler") == 2
    assert all(t["start"] <= t["end"] for t in rec["tokens"])
    assert rec["n_frames"] == b.n_frames
    assert rec["models"]["tts"]["name"] and rec["models"]["gesture"]["name"]
    assert all(rec["models"][k]["path"].endswith(".safetensors") for k in ("tts", "gesture"))
    assert rec["models"]["tts"]["arch"] == "attention"  # the tiny test model; the shipped one is "durations"
    probe = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=codec_type,duration", "-of", "json",
                            str(tmp_path / "hi.mp4")], capture_output=True, text=True, check=True)
    streams = {s["codec_type"]: float(s["duration"]) for s in json.loads(probe.stdout)["streams"]}
    assert set(streams) == {"video", "audio"}
    assert abs(streams["video"] - rec["duration_s"]) <= 1.0 / b.fps + 1e-3
    assert not list(tmp_path.glob(".*"))  # no temporary files left


@pytest.mark.parametrize("text", ["Hi, you.", "Hello there, how are you today?",
                                  "One sentence here. [breath] And, um, another one, a little longer than the first."])
def test_synchrony_on_several_lengths(models, tmp_path, text):
    r = _run("synth", text, "-o", tmp_path, "--models", models, "--no-video", "--samples", "2")
    assert r.exit_code == 0, r.output
    _synchronous(tmp_path / "utt.wav", tmp_path / "utt.bvh")
    _synchronous(tmp_path / "utt.wav", tmp_path / "utt_2.bvh")
    a, b = read_bvh(tmp_path / "utt.bvh"), read_bvh(tmp_path / "utt_2.bvh")
    assert a.n_frames == b.n_frames > 0
    assert not np.allclose(a.motion, b.motion)  # two different samples for the one speech
    assert not (tmp_path / "utt.mp4").exists()


def test_speech_shorter_than_a_motion_frame_is_padded_to_one(models, monkeypatch):
    from text2behaviour.pipeline.synthesizer import Synthesizer

    s = Synthesizer.load(models)
    real = s.speak

    def tiny(*a, **k):
        out = real(*a, **k)
        out.wav = out.wav[:40]  # a few ms, as an untrained model can stop after one decoder step
        return out

    monkeypatch.setattr(s, "speak", tiny)
    res = s.synthesize("Hi.")
    assert res.motions.shape[1] == 1
    assert round(res.speech.duration_s * res.fps) == 1 and res.speech.wav[:40].any()


def test_long_text_from_file(models, tmp_path):
    # two paragraphs, several breath groups each (kept short: the tiny model is untrained and
    # speaks every chunk up to its length cap)
    para = "A first group, then a second. Another sentence follows.\n"
    f = tmp_path / "long.txt"
    f.write_text(para + "\n" + para)
    r = _run("synth", "--text-file", f, "-o", tmp_path / "o", "--models", models, "--no-video")
    assert r.exit_code == 0, r.output
    _synchronous(tmp_path / "o" / "utt.wav", tmp_path / "o" / "utt.bvh")


def test_tts_and_gesture_and_render_commands(models, tmp_path):
    r = _run("tts", "Hello, um, world.", "-o", tmp_path / "s.wav", "--models", models)
    assert r.exit_code == 0, r.output
    timings = json.loads((tmp_path / "s.json").read_text())
    assert timings["words"] and timings["sample_rate"] == 22050
    # a natural recording at another sample rate
    sr = 44100
    t = np.arange(int(1.37 * sr)) / sr
    sf.write(tmp_path / "rec.flac", (0.2 * np.sin(2 * np.pi * 180 * t) * (t % 0.4 < 0.25)).astype(np.float32), sr)
    r = _run("gesture", tmp_path / "rec.flac", "-o", tmp_path / "g", "--models", models, "--style", "speed=0.9")
    assert r.exit_code == 0, r.output
    _synchronous(tmp_path / "rec.flac", tmp_path / "g" / "rec.bvh")
    assert (tmp_path / "g" / "rec.mp4").exists()
    # a physical value beyond the training range is clamped, and the JSON says so
    r = _run("gesture", tmp_path / "rec.flac", "-o", tmp_path / "p", "--models", models, "--no-video",
             "--style-units", "physical", "--style", "height=1000000")
    assert r.exit_code == 0, r.output
    st = json.loads((tmp_path / "p" / "rec.json").read_text())["style"]
    assert st["clamped_from"] == {"height": 1000000.0} and st["values"]["height"] < 1000.0
    r = _run("render", tmp_path / "g" / "rec.bvh", "--audio", tmp_path / "rec.flac", "-o", tmp_path / "r.mp4")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "r.mp4").stat().st_size > 1000


def test_models_command_lists_artifacts(models):
    r = _run("models", "--models", models, "--json")
    assert r.exit_code == 0, r.output
    kinds = sorted(m["kind"] for m in json.loads(r.output) if "kind" in m and str(models) in m["path"])
    assert kinds == ["gesture", "tts"]


@pytest.mark.parametrize(
    "args, code, message",
    [
        (["synth", "   "], 2, "text is empty"),
        (["synth", "--text-file", "{tmp}/missing.txt"], 2, "missing.txt: text file not found"),
        (["tts", "hello", "-o", "{tmp}/x.mp3"], 2, "x.mp3: output must end in .wav"),
        (["synth", "hello", "-o", "{tmp}/afile/sub"], 6, "cannot create output folder"),  # an output error
        (["synth", "hello", "--style", "wiggle=0.5"], 2, "wiggle"),
        (["synth", "hello", "--style", "height=high"], 2, "not a number"),
        (["gesture", "{tmp}/afile"], 2, "not a readable audio file"),
        (["render", "{tmp}/afile", "-o", "{tmp}/x.mp4"], 2, "afile"),
        (["batch", "{tmp}/prompts.doc", "-o", "{tmp}/b"], 2, "prompt file not found"),
        (["synth", "hello", "--vocoder", "{tmp}/afile"], 3, "afile"),
    ],
)
def test_bad_inputs_give_one_line_errors(models, tmp_path, args, code, message):
    (tmp_path / "afile").write_text("not audio, not a model")
    argv = [a.format(tmp=tmp_path) for a in args]
    if argv[0] in ("synth", "tts", "gesture", "batch"):
        argv += ["--models", str(models)]
    if argv[0] == "synth" and "-o" not in argv:
        argv += ["-o", str(tmp_path / "out")]
    r = runner.invoke(app, argv)
    assert r.exit_code == code, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.output


def test_incompatible_models_are_refused(models, tmp_path):
    import dataclasses

    import torch

    from text2behaviour.core.features import MelSpec
    from text2behaviour.vocoder.hifigan import HiFiGANConfig, HiFiGANGenerator
    from text2behaviour.vocoder.train import export_checkpoint

    torch.manual_seed(0)
    spec = MelSpec(n_mels=64)
    cfg = HiFiGANConfig.preset("v3", n_mels=64)
    meta = json.dumps({"config": dataclasses.asdict(cfg), "melspec": spec.to_dict()})
    state = {"kind": "vocoder", "step": 0, "meta": meta,
             "modules": {"generator": HiFiGANGenerator(cfg, weight_norm=True).state_dict()}}
    path = export_checkpoint(state, tmp_path / "vocoder-64.safetensors")
    r = _run("synth", "hello", "-o", tmp_path / "o", "--models", models, "--vocoder", path)
    assert r.exit_code == 4, r.output
    assert "n_mels: 80 != 64" in r.output and len(r.output.strip().splitlines()) == 1


def _batch_files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != "summary.json"}


def test_batch_resumes_after_interrupt_with_identical_outputs(models, tmp_path):
    prompts = tmp_path / "p.jsonl"
    items = [{"id": "a", "text": "First, uh, prompt."}, {"id": "b", "text": "Second prompt [breath] here.", "seed": 4},
             {"id": "c", "text": "Third, um, one.", "style": "radius=0.9"},
             {"id": "bad", "text": "x", "style": "nope=1"}]
    prompts.write_text("\n".join(json.dumps(i) for i in items) + "\n")
    common = ["--models", str(models), "--no-video"]
    r = _run("batch", prompts, "-o", tmp_path / "full", *common)
    assert r.exit_code == 1  # one failing item is reported, the rest is written
    summary = json.loads((tmp_path / "full" / "summary.json").read_text())
    assert summary["done"] == ["a", "b", "c"] and [f["id"] for f in summary["failed"]] == ["bad"]
    assert "nope" in summary["failed"][0]["error"]

    # two worker processes: the same files, the summary in input order
    r = _run("batch", prompts, "-o", tmp_path / "jobs", *common, "--jobs", "2")
    assert r.exit_code == 1, r.output
    assert json.loads((tmp_path / "jobs" / "summary.json").read_text()) == summary
    assert _batch_files(tmp_path / "jobs") == _batch_files(tmp_path / "full")

    # interrupted run in a real process: SIGINT once the first item is finished
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "text2behaviour.cli", "batch", str(prompts), "-o", str(tmp_path / "part"), *common]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (tmp_path / "part" / "a.json").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    part = tmp_path / "part"
    names = {p.name for p in part.iterdir()}
    for stem in {n.split(".")[0] for n in names if not n.startswith(".")} - {"summary"}:
        if f"{stem}.json" in names:  # finished items are complete
            assert {f"{stem}.wav", f"{stem}.bvh"} <= names
    r = _run("batch", prompts, "-o", part, *common)
    summary = json.loads((part / "summary.json").read_text())
    assert "a" in summary["skipped"]
    assert _batch_files(part) == _batch_files(tmp_path / "full")


def test_commands_run_on_one_thread_unless_told(models, tmp_path):
    import torch

    try:
        torch.set_num_threads(2)
        r = _run("tts", "Hello.", "-o", tmp_path / "a.wav", "--models", models)
        assert r.exit_code == 0, r.output
        assert torch.get_num_threads() == 1
        r = _run("tts", "Hello.", "-o", tmp_path / "b.wav", "--models", models, "--threads", "2")
        assert r.exit_code == 0, r.output
        assert torch.get_num_threads() == 2
        # The same speech: two threads may sum float32 in another order (on an AMD EPYC the
        # samples differ by up to 1e-4 of the peak; same bytes on an Intel Xeon), nothing more.
        a, b = sf.read(tmp_path / "a.wav")[0], sf.read(tmp_path / "b.wav")[0]
        assert a.shape == b.shape and np.abs(a - b).max() <= 2e-3 * np.abs(a).max()
        r = _run("tts", "Hello.", "-o", tmp_path / "c.wav", "--models", models, "--threads", "0")
        assert r.exit_code == 2 and "--threads" in r.output
    finally:
        torch.set_num_threads(1)


_INFERENCE_IMPORTS = """
import sys, torch
n = torch.get_num_threads()
import text2behaviour.cli, text2behaviour.pipeline.synthesizer, text2behaviour.pipeline.threads
assert torch.get_num_threads() == n, "importing the package changed the thread count"
from text2behaviour.cli import main
sys.argv = ["t2b", "synth", "Hello there.", "-o", sys.argv[1], "--models", sys.argv[2], "--no-video"]
try:
    main()
except SystemExit as e:
    assert not e.code, e.code
heavy = sorted(m for m in ("librosa", "matplotlib", "scipy", "numba", "PIL", "torch._dynamo", "sympy")
               if m in sys.modules)
print("HEAVY", heavy)
"""


def test_synth_does_not_import_librosa_or_plotting(models, tmp_path):
    """Nor torch._dynamo and sympy (~1 s of CPU), which building a model on the meta device pulls in."""
    r = subprocess.run([sys.executable, "-c", _INFERENCE_IMPORTS, str(tmp_path), str(models)],
                       capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "HEAVY []" in r.stdout, r.stdout
    assert (tmp_path / "utt.wav").exists()


_NO_TORCH = """
import sys
from text2behaviour.cli import main
for argv in (["synth", "Hello.", "-o", sys.argv[1], "--no-video"], ["tts", "Hello there.", "-o", sys.argv[2]],
             ["vocode", sys.argv[2], "-o", sys.argv[2] + ".copy.wav"]):
    sys.argv = ["t2b", *argv]
    try:
        main()
    except SystemExit as e:
        assert not e.code, e.code
print("TORCH", "torch" in sys.modules)
"""


def test_synth_and_tts_with_the_defaults_never_import_torch(tmp_path):
    """The shipped models run on the numpy engines (tts/runtime.py, core/spectral_numpy.py,
    gesture/runtime.py): a cold `t2b synth` / `t2b tts` (and Griffin-Lim `t2b vocode`) pays no
    torch import."""
    from text2behaviour.core.model_lookup import SHIPPED_MODELS

    if not (SHIPPED_MODELS / "tts-demo.safetensors").is_file():
        pytest.skip("no shipped models")
    env = {k: v for k, v in os.environ.items() if k != "T2B_MODELS"}
    r = subprocess.run([sys.executable, "-c", _NO_TORCH, str(tmp_path / "s"), str(tmp_path / "t.wav")],
                       capture_output=True, text=True, env={**env, "OMP_NUM_THREADS": "1"}, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "TORCH False" in r.stdout, r.stdout
    assert (tmp_path / "s" / "utt.bvh").exists() and (tmp_path / "t.wav.copy.wav").exists()


def test_synth_and_batch_encode_through_an_ffmpeg_started_beside_the_synthesis(models, tmp_path, monkeypatch):
    """The mp4 comes from the ffmpeg started before the synthesis (pipeline/preview.py): the usual
    render is never called; a batch item that fails leaves no ffmpeg and no file behind."""
    from text2behaviour.pipeline import outputs

    def usual(*a, **k):
        raise AssertionError("the usual render ran")

    monkeypatch.setattr(outputs, "render_bvh", usual)
    r = _run("synth", "Hello there, friend.", "-o", tmp_path / "s", "--models", models, "--name", "hi")
    assert r.exit_code == 0, r.output
    probe = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=codec_name,duration", "-of", "json",
                            str(tmp_path / "s" / "hi.mp4")], capture_output=True, text=True, check=True)
    streams = json.loads(probe.stdout)["streams"]
    d = json.loads((tmp_path / "s" / "hi.json").read_text())
    assert [s["codec_name"] for s in streams] == ["h264", "mp3"]
    assert float(streams[0]["duration"]) == pytest.approx(d["motion_s"], abs=1e-6)  # every frame
    # the speech: ffmpeg 5.1 records a few samples less where audio ends before the cut (AAC too)
    assert float(streams[1]["duration"]) == pytest.approx(min(d["duration_s"], d["motion_s"]), abs=1e-3)
    prompts = tmp_path / "p.jsonl"
    prompts.write_text(json.dumps({"id": "a", "text": "First, uh, prompt."}) + "\n"
                       + json.dumps({"id": "bad", "text": "x", "style": "nope=1"}) + "\n")
    r = _run("batch", prompts, "-o", tmp_path / "b", "--models", models)
    assert r.exit_code == 1, r.output
    assert (tmp_path / "b" / "a.mp4").stat().st_size > 0 and not (tmp_path / "b" / "bad.json").exists()
    assert not list((tmp_path / "b").glob(".*")) and not list((tmp_path / "s").glob(".*"))
    children = [Path(f"/proc/{pid}/comm") for t in Path("/proc/self/task").iterdir()
                for pid in (t / "children").read_text().split()]
    assert not [c for c in children if c.exists() and c.read_text().strip() == "ffmpeg"]
    # two spawned workers, each starting its items' ffmpeg beside their synthesis
    r = _run("batch", prompts, "-o", tmp_path / "j", "--models", models, "--jobs", "2")
    assert r.exit_code == 1, r.output
    assert (tmp_path / "j" / "a.mp4").stat().st_size > 0 and not list((tmp_path / "j").glob(".*"))


def test_gesture_for_recordings_encodes_through_an_ffmpeg_started_beside_the_sampling(models, tmp_path, monkeypatch):
    """t2b gesture, for one recording and for a folder: the mp4 comes from the ffmpeg started with
    the recording before the sampling (the usual render is never called), cut to the motion."""
    from text2behaviour.pipeline import outputs

    def usual(*a, **k):
        raise AssertionError("the usual render ran")

    monkeypatch.setattr(outputs, "render_bvh", usual)
    sr = 44100
    t = np.arange(int(1.37 * sr)) / sr
    (tmp_path / "in").mkdir()
    for name in ("a", "b"):
        sf.write(tmp_path / "in" / f"{name}.flac", (0.2 * np.sin(2 * np.pi * 180 * t)).astype(np.float32), sr)
    r = _run("gesture", tmp_path / "in" / "a.flac", "-o", tmp_path / "one", "--models", models)
    assert r.exit_code == 0, r.output
    r = _run("gesture", tmp_path / "in", "-o", tmp_path / "many", "--models", models, "--fps", "30")
    assert r.exit_code == 0, r.output
    for mp4 in (tmp_path / "one" / "a.mp4", tmp_path / "many" / "a.mp4", tmp_path / "many" / "b.mp4"):
        b = read_bvh(mp4.with_suffix(".bvh"))
        probe = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=codec_name,duration", "-of", "json",
                                str(mp4)], capture_output=True, text=True, check=True)
        streams = json.loads(probe.stdout)["streams"]
        assert [s["codec_name"] for s in streams] == ["h264", "mp3"]
        assert all(float(s["duration"]) == pytest.approx(b.n_frames / b.fps, abs=1e-3) for s in streams), streams
    assert not list((tmp_path / "one").glob(".*")) and not list((tmp_path / "many").glob(".*"))
