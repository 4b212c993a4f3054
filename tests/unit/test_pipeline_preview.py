"""The mp4 preview's ffmpeg started before the motion exists (pipeline/preview.py): the same mp4
as the usual render, and nothing left behind when the run fails or the clip does not fit."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from text2behaviour.core.audio import write_wav
from text2behaviour.core.errors import InputError
from text2behaviour.pipeline import ffmpeg_video
from text2behaviour.pipeline.preview import PreviewEncoder
from text2behaviour.pipeline.render import StickFigureCanvas, render_stick_figure

from .test_pipeline_render import FPS, PARENTS, _motion, _probe, _yuv_frames

FFMPEG = shutil.which("ffmpeg")
SR = 16000


@pytest.fixture(autouse=True)
def _no_encoder_known_missing(monkeypatch):
    """Each test starts with no encoder remembered as missing (ffmpeg_video._MISSING)."""
    monkeypatch.setattr(ffmpeg_video, "_MISSING", set())


def _tone(seconds: float = 3.5) -> np.ndarray:
    return (0.2 * np.sin(2 * np.pi * 330 * np.arange(int(seconds * SR)) / SR)).astype(np.float32)


def _pcm(path) -> np.ndarray:
    out = subprocess.run(["ffmpeg", "-v", "error", "-i", f"file:{path}", "-map", "0:a", "-f", "f32le", "pipe:1"],
                         check=True, capture_output=True).stdout
    return np.frombuffer(out, np.float32)


@pytest.mark.parametrize("codec, fps, sr, frames", [
    ("mp3", FPS, SR, 30),
    ("aac", FPS, SR, 30),
    ("mp3", 20.0, 22050, 21),  # frames / fps x sr = 23152.5 samples: cut where -t cuts
    ("mp3", 30.0, 22050, 100),  # -t 3.3333
])
def test_a_preview_started_before_the_motion_writes_the_usual_mp4(tmp_path, monkeypatch, codec, fps, sr, frames):
    if codec == "aac":  # the fallback's encoder settings, in both paths
        monkeypatch.setitem(ffmpeg_video.AUDIO_CODECS, "mp3", ffmpeg_video.AUDIO_CODECS["aac"])
    pos = _motion(frames)
    tone = (0.2 * np.sin(2 * np.pi * 330 * np.arange(int(1.5 * frames / fps * sr)) / sr)).astype(np.float32)
    write_wav(tmp_path / "a.wav", tone, sr)
    ref = render_stick_figure(pos, PARENTS, fps, tmp_path / "ref.mp4", tmp_path / "a.wav", title="t")
    with PreviewEncoder(FFMPEG, tmp_path, 480, fps, sr) as enc:
        assert enc.proc.poll() is None  # started, waiting on its pipes
        assert enc.finish(pos, PARENTS, fps, tone, tmp_path / "pre.mp4", "t")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav", "pre.mp4", "ref.mp4"]
    a, b = _probe(ref), _probe(tmp_path / "pre.mp4")
    for k in ("codec_name", "sample_rate", "duration", "nb_read_frames"):
        assert a["audio"].get(k) == b["audio"].get(k) and a["video"].get(k) == b["video"].get(k), k
    assert b["audio"]["codec_name"] == codec and int(b["video"]["nb_read_frames"]) == frames
    assert float(b["audio"]["duration"]) == pytest.approx(frames / fps, abs=1e-3)  # -t's 4 decimals, ffmpeg's end
    assert np.array_equal(_yuv_frames(ref, 480, 480), _yuv_frames(tmp_path / "pre.mp4", 480, 480))
    assert np.array_equal(_pcm(ref), _pcm(tmp_path / "pre.mp4"))  # the same samples into the same encoder


@pytest.mark.parametrize("frames, fps, sr", [(21, 20.0, 22050), (100, 30.0, 22050), (7, 12.5, 44100), (3, 20.0, 22050)])
def test_the_cut_is_what_ffmpeg_keeps_under_t(tmp_path, frames, fps, sr):
    x = np.linspace(-0.5, 0.5, 2 * int(frames / fps * sr) + 10).astype(np.float32)
    write_wav(tmp_path / "a.wav", x, sr)
    cmd = ["ffmpeg", "-v", "error", "-i", f"file:{tmp_path / 'a.wav'}", "-t", f"{frames / fps:.4f}", "-f", "s16le",
           "pipe:1"]
    kept = len(subprocess.run(cmd, check=True, capture_output=True).stdout) // 2
    assert ffmpeg_video.cut_samples(frames, fps, sr) == kept


def test_a_process_without_stdin_and_stdout_still_sends_the_audio_on_its_own_pipe(tmp_path):
    """With fds 0 and 1 closed os.pipe() hands out exactly those: both ends are moved above 2, so
    ffmpeg's stdin is the frames and nothing printed reaches the audio."""
    code = ("import os, shutil\n"
            "from tests.unit.test_pipeline_preview import FPS, PARENTS, SR, PreviewEncoder, _motion, _tone\n"
            "assert os.pipe() == (0, 1)\nos.close(0); os.close(1)\n"
            f"t = _tone(2.0); p = PreviewEncoder(shutil.which('ffmpeg'), {str(tmp_path)!r}, 480, FPS, SR)\n"
            "try:\n    os.write(1, bytes(4000))  # something printed during the synthesis\n"
            "except OSError:\n    pass\n"
            f"assert p.finish(_motion(20), PARENTS, FPS, t, {str(tmp_path / 'v.mp4')!r}); p.close()\n")
    subprocess.run([sys.executable, "-c", code], check=True, preexec_fn=lambda: (os.close(0), os.close(1)),
                   cwd=Path(__file__).parents[2], stderr=subprocess.PIPE)
    write_wav(tmp_path / "a.wav", _tone(2.0), SR)
    ref = render_stick_figure(_motion(20), PARENTS, FPS, tmp_path / "ref.mp4", tmp_path / "a.wav")
    assert int(_probe(tmp_path / "v.mp4")["video"]["nb_read_frames"]) == 20
    assert np.array_equal(_pcm(tmp_path / "v.mp4"), _pcm(ref))


def test_an_unfinished_preview_stops_ffmpeg_and_leaves_no_file(tmp_path):
    with pytest.raises(RuntimeError, match="synthesis failed"):
        with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR) as enc:
            raise RuntimeError("synthesis failed")
    assert enc.proc.returncode is not None and list(tmp_path.iterdir()) == []


def test_a_failure_while_drawing_stops_ffmpeg_and_removes_what_it_wrote(tmp_path, monkeypatch):
    real, seen = StickFigureCanvas.frame, []

    def frame(self, xy, seconds):
        seen.append(seconds)
        if len(seen) > 150:
            assert enc.path.exists()  # ffmpeg has its output open: close() must remove it
            raise InputError("render: broken frame")
        return real(self, xy, seconds)

    monkeypatch.setattr(StickFigureCanvas, "frame", frame)
    with pytest.raises(InputError, match="broken frame"):
        with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR) as enc:
            enc.finish(_motion(200), PARENTS, FPS, _tone(20.0), tmp_path / "x.mp4")
    assert enc.proc.returncode is not None and list(tmp_path.iterdir()) == []


def test_a_clip_that_does_not_fit_is_left_to_the_usual_render(tmp_path):
    pos, tone = _motion(10), _tone(1.0)
    with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR) as enc:
        assert not enc.fits(FPS * 2, 480, SR) and not enc.fits(FPS, 320, SR) and not enc.fits(FPS, 480, 22050)
        assert not enc.finish(pos, PARENTS, FPS * 2, tone, tmp_path / "x.mp4")  # another frame rate
        assert not enc.finish(pos[..., :2], PARENTS, FPS, tone, tmp_path / "x.mp4")  # not (frames, J, 3)
        assert enc.fits(FPS, 480, SR)  # still waiting: the caller may still use it
    assert list(tmp_path.iterdir()) == []


def test_an_ffmpeg_without_the_encoder_is_left_to_the_usual_render(tmp_path, monkeypatch):
    monkeypatch.setitem(ffmpeg_video.AUDIO_CODECS, "mp3", ["-c:a", "libnosuchmp3"])
    with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR) as enc:
        assert not enc.finish(_motion(10), PARENTS, FPS, _tone(1.0), tmp_path / "x.mp4")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("sr, channels", [(44100, 2), (16000, 1)])
def test_a_preview_for_a_recording_reads_and_cuts_the_file_as_the_usual_render(tmp_path, sr, channels):
    """Gesture for a recording: ffmpeg started with the recording itself and the frame count its
    length fixes; the mp4 is the usual render's, and a clip of another length is left to it."""
    pos, frames = _motion(27), 27
    t = (0.2 * np.sin(2 * np.pi * 330 * np.arange(int(3.1 * sr)) / sr)).astype(np.float32)
    sf.write(tmp_path / "rec.wav", np.stack([t] * channels, -1) if channels > 1 else t, sr)
    ref = render_stick_figure(pos, PARENTS, FPS, tmp_path / "ref.mp4", tmp_path / "rec.wav")
    with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, audio_file=tmp_path / "rec.wav", frames=frames) as enc:
        assert not enc.fits(FPS, 480, frames=frames + 1)
        assert not enc.finish(pos[:-1], PARENTS, FPS, None, tmp_path / "x.mp4")  # one frame short
        assert not enc.finish(pos, PARENTS, FPS, t, tmp_path / "x.mp4")  # a wav to send: not this kind
        assert enc.finish(pos, PARENTS, FPS, None, tmp_path / "pre.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pre.mp4", "rec.wav", "ref.mp4"]
    a, b = _probe(ref), _probe(tmp_path / "pre.mp4")
    for k in ("codec_name", "sample_rate", "channels", "duration"):
        assert a["audio"].get(k) == b["audio"].get(k), k
    assert np.array_equal(_yuv_frames(ref, 480, 480), _yuv_frames(tmp_path / "pre.mp4", 480, 480))
    assert np.array_equal(_pcm(ref), _pcm(tmp_path / "pre.mp4"))


def test_a_preview_needs_one_kind_of_sound(tmp_path):
    with pytest.raises(ValueError, match="sample_rate, or audio_file and frames"):
        PreviewEncoder(FFMPEG, tmp_path, 480, FPS)
    with pytest.raises(ValueError, match="sample_rate, or audio_file and frames"):
        PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR, audio_file=tmp_path / "a.wav", frames=3)
    with pytest.raises(ValueError, match="sample_rate, or audio_file and frames"):
        PreviewEncoder(FFMPEG, tmp_path, 480, FPS, audio_file=tmp_path / "a.wav")
    assert list(tmp_path.iterdir()) == []
