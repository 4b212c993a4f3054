"""The mp4 preview's ffmpeg started before the motion exists (pipeline/preview.py): the same mp4
as the usual render, and nothing left behind when the run fails or the clip does not fit."""

import shutil
import subprocess

import numpy as np
import pytest

from text2behaviour.core.audio import write_wav
from text2behaviour.pipeline import ffmpeg_video
from text2behaviour.pipeline.preview import PreviewEncoder
from text2behaviour.pipeline.render import render_stick_figure

from .test_pipeline_render import FPS, PARENTS, _motion, _probe, _yuv_frames

FFMPEG = shutil.which("ffmpeg")
SR = 16000


def _tone(seconds: float = 3.5) -> np.ndarray:
    return (0.2 * np.sin(2 * np.pi * 330 * np.arange(int(seconds * SR)) / SR)).astype(np.float32)


def _pcm(path) -> np.ndarray:
    out = subprocess.run(["ffmpeg", "-v", "error", "-i", f"file:{path}", "-map", "0:a", "-f", "f32le", "pipe:1"],
                         check=True, capture_output=True).stdout
    return np.frombuffer(out, np.float32)


@pytest.mark.parametrize("codec", ["mp3", "aac"])
def test_a_preview_started_before_the_motion_writes_the_usual_mp4(tmp_path, monkeypatch, codec):
    if codec == "aac":  # the fallback's encoder settings, in both paths
        monkeypatch.setitem(ffmpeg_video.AUDIO_CODECS, "mp3", ffmpeg_video.AUDIO_CODECS["aac"])
    pos, tone = _motion(30), _tone()
    write_wav(tmp_path / "a.wav", tone, SR)
    ref = render_stick_figure(pos, PARENTS, FPS, tmp_path / "ref.mp4", tmp_path / "a.wav", title="t")
    with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR) as enc:
        assert enc.proc.poll() is None  # started, waiting on its pipes
        assert enc.finish(pos, PARENTS, FPS, tone, tmp_path / "pre.mp4", "t")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav", "pre.mp4", "ref.mp4"]
    a, b = _probe(ref), _probe(tmp_path / "pre.mp4")
    for k in ("codec_name", "sample_rate", "duration", "nb_read_frames"):
        assert a["audio"].get(k) == b["audio"].get(k) and a["video"].get(k) == b["video"].get(k), k
    assert b["audio"]["codec_name"] == codec and float(b["audio"]["duration"]) == pytest.approx(3.0, abs=1e-6)
    assert np.array_equal(_yuv_frames(ref, 480, 480), _yuv_frames(tmp_path / "pre.mp4", 480, 480))
    assert np.array_equal(_pcm(ref), _pcm(tmp_path / "pre.mp4"))  # the same samples into the same encoder


def test_an_unfinished_preview_stops_ffmpeg_and_leaves_no_file(tmp_path):
    with pytest.raises(RuntimeError, match="synthesis failed"):
        with PreviewEncoder(FFMPEG, tmp_path, 480, FPS, SR) as enc:
            raise RuntimeError("synthesis failed")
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
