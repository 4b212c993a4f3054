"""The stick-figure preview: what each frame shows, and the mp4 ffmpeg writes from the frames."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from text2behaviour.core.errors import InputError
from text2behaviour.pipeline import ffmpeg_video
from text2behaviour.pipeline import render as render_module
from text2behaviour.pipeline.render import (
    BONE_RGB,
    JOINT_RGB,
    StickFigureCanvas,
    project,
    render_stick_figure,
)

PARENTS = [-1, 0, 1, 1]  # root, neck, head, hand (the hand swings about the neck)
FPS = 10.0


@pytest.fixture(autouse=True)
def _no_encoder_known_missing(monkeypatch):
    """Each test starts with no encoder remembered as missing (ffmpeg_video._MISSING)."""
    monkeypatch.setattr(ffmpeg_video, "_MISSING", set())


def _motion(frames: int = 20) -> np.ndarray:
    t = np.arange(frames) / FPS
    pos = np.zeros((frames, 4, 3))
    pos[:, 1] = (0.0, 1.0, 0.0)
    pos[:, 2] = (0.0, 1.5, 0.0)
    a = np.pi * t  # half a turn per second
    pos[:, 3, 0], pos[:, 3, 1] = 0.6 * np.cos(a), 1.0 + 0.6 * np.sin(a)
    return pos


def _near(rgb, colour, tol=8):
    return np.abs(rgb.astype(int) - np.array(colour)).max() <= tol


def test_frame_shows_bones_joints_ground_and_text():
    pos = _motion()
    xy = project(pos)
    c = StickFigureCanvas(xy, PARENTS, (480, 480), title="clip")
    img = c.rgb(xy[0], 0.0)
    assert img.shape == (480, 480, 3) and img.dtype == np.uint8
    px = np.rint(c.pixels(xy[0])).astype(int)
    for x, y in px:  # every joint is a red dot
        assert _near(img[y, x], JOINT_RGB), (x, y, img[y, x])
    mid = np.rint((c.pixels(xy[0, 1]) + c.pixels(xy[0, 2])) / 2).astype(int)  # neck-head bone
    assert _near(img[mid[1], mid[0]], BONE_RGB), img[mid[1], mid[0]]
    ground = c.ground_row
    assert abs(ground - c.pixels(np.array([0.0, xy[..., 1].min()]))[1]) <= 0.5
    assert np.abs(img[ground, 10].astype(int) - 153).max() <= 8  # grey ground line, full width
    assert (img[ground - 3, 10] > 245).all() and (img[ground + 3, 10] > 245).all()
    top = img[: int(0.1 * 480)]
    assert (top[:, :240].min(-1) < 80).sum() > 20  # the title, top left
    assert (top[:, 240:].min(-1) < 80).sum() > 20  # the clock, top right
    away = np.delete(img[:, 400:], np.arange(ground - 2, ground + 3), axis=0)[int(0.1 * 480):]
    assert (away > 245).all()  # nothing else drawn away from the figure
    untitled = StickFigureCanvas(xy, PARENTS, (480, 480)).rgb(xy[0], 0.0)
    assert (untitled[: int(0.1 * 480), :240] > 245).all()


def test_view_keeps_the_whole_motion_inside_the_frame_and_centred():
    xy = project(_motion(40) * 100.0 + 7.0)  # any unit, any offset
    c = StickFigureCanvas(xy, PARENTS, (640, 480))
    px = c.pixels(xy.reshape(-1, 2))
    assert (px[:, 0] > 0).all() and (px[:, 0] < 640).all() and (px[:, 1] > 0).all() and (px[:, 1] < 480).all()
    lo, hi = px.min(0), px.max(0)
    assert np.allclose((lo + hi) / 2, (320, 240), atol=1e-6)
    assert np.isclose((hi - lo).max(), 480 / 1.2, rtol=1e-6)  # 20 % margin on the longer side


def _probe(path):
    out = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-show_streams", "-of", "json", f"file:{path}"],
                         check=True, capture_output=True, text=True).stdout
    return {s["codec_type"]: s for s in json.loads(out)["streams"]}


def _decode(path, w, h):
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", f"file:{path}", "-f", "rawvideo", "-pix_fmt", "rgb24",
                          "pipe:1"], check=True, capture_output=True).stdout
    assert len(raw) % (w * h * 3) == 0
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3)


def test_mp4_has_every_frame_and_the_audio_and_moves_where_the_skeleton_moves(tmp_path):
    pos = _motion(20)
    sr = 16000
    sf.write(tmp_path / "a:b.wav", 0.1 * np.sin(2 * np.pi * 220 * np.arange(2 * sr) / sr), sr)
    out = render_stick_figure(pos, PARENTS, FPS, tmp_path / "v:1.mp4", tmp_path / "a:b.wav", title="t")
    assert out.exists() and not list(tmp_path.glob(".*.tmp"))
    streams = _probe(out)
    assert int(streams["video"]["nb_read_frames"]) == 20
    assert (streams["video"]["width"], streams["video"]["height"]) == (480, 480)
    assert abs(float(streams["video"]["duration"]) - 2.0) < 1e-3 and "audio" in streams
    frames = _decode(out, 480, 480).astype(int)
    assert len(frames) == 20
    c = StickFigureCanvas(project(pos), PARENTS, (480, 480), title="t")
    diff = np.abs(frames[0] - frames[10]).max(-1) > 60
    diff[: int(0.1 * 480)] = False  # the clock changes too
    ys, xs = np.nonzero(diff)
    assert len(ys) > 100
    # every change lies within reach of the swinging hand bone (neck -> hand, 0.6 long)
    neck = c.pixels(project(pos)[0, 1])
    reach = 0.6 * c._scale + 6
    assert (np.hypot(xs - neck[0], ys - neck[1]) <= reach).all()
    head = np.rint(c.pixels(project(pos)[0, 2])).astype(int)  # the head holds still
    assert np.abs(frames[0, head[1], head[0]] - frames[10, head[1], head[0]]).max() <= 12
    for f in (0, 5, 10, 15):  # the hand dot sits where the motion puts it, frame by frame
        hx, hy = np.rint(c.pixels(project(pos)[f, 3])).astype(int)
        assert _near(frames[f, hy, hx], JOINT_RGB, tol=40), (f, frames[f, hy, hx])


@pytest.mark.parametrize("bad, match", [
    (np.zeros((0, 4, 3)), "shape"),
    (np.full((3, 4, 3), np.nan), "NaN"),
])
def test_bad_positions_are_refused(tmp_path, bad, match):
    with pytest.raises(InputError, match=match):
        render_stick_figure(bad, PARENTS, FPS, tmp_path / "x.mp4")
    with pytest.raises(InputError, match="parents"):
        render_stick_figure(_motion(3), [-1, 0], FPS, tmp_path / "x.mp4")
    with pytest.raises(InputError, match="even"):
        render_stick_figure(_motion(3), PARENTS, FPS, tmp_path / "x.mp4", size=(481, 480))


def _straightforward_frame(c, xy, seconds):
    """The frame drawn the plain way (what StickFigureCanvas.frame optimises): a fresh copy of
    the background, the figure, chroma by a nearest-neighbour halving of the whole luma plane,
    then the title and clock on luma."""
    from PIL import Image, ImageDraw

    img = c._background.copy()
    d = ImageDraw.Draw(img)
    px = c.pixels(xy).tolist()
    for p, j in c._bones:
        d.line((*px[p], *px[j]), fill=c._luma[BONE_RGB], width=c._bone_w)
    for x, y in px:
        d.ellipse((x - c._dot_r, y - c._dot_r, x + c._dot_r, y + c._dot_r), fill=c._luma[JOINT_RGB])
    sub = img.resize((c.w // 2, c.h // 2), Image.Resampling.NEAREST, reducing_gap=None)
    if c._title:
        d.text((0.02 * c.w, c._text_y), c._title, fill=c._text_luma, font=c._font, anchor="la")
    d.text((c.w - 0.02 * c.w, c._text_y), f"{seconds:5.2f} s", fill=c._text_luma, font=c._font, anchor="ra")
    return img.tobytes() + sub.point(c._lut_cb).tobytes() + sub.point(c._lut_cr).tobytes()


@pytest.mark.parametrize("core", [True, False], ids=["pillow-core", "imagedraw"])
@pytest.mark.parametrize("size, title, wide, on_background", [
    ((480, 480), "clip", False, False), ((480, 480), "clip", True, True), ((480, 480), None, False, False),
    ((640, 480), "a title", True, True), ((320, 480), "t", False, True), ((96, 96), "title", True, True),
    ((96, 96), "title", False, False)])
def test_frame_buffer_equals_the_straightforward_drawing(size, title, wide, on_background, core):
    pos = _motion(20)
    pos[:, 3, 2] = 0.3 * np.sin(np.arange(20))  # some depth, so the view rotation matters too
    if wide:  # a wide motion leaves room above the figure: the title is drawn on the background once
        pos[..., 0] *= 3.0
    xy = project(pos)
    c = StickFigureCanvas(xy, PARENTS, size, title=title)
    assert c._shapes is not None  # the installed Pillow passes the check: both ways are tested
    if not core:
        c._shapes = None
    for f in (0, 3, 7, 12, 19):
        assert bytes(c.frame(xy[f], f / FPS)) == _straightforward_frame(c, xy[f], f / FPS), f
    assert c._title_drawn == on_background  # both ways of drawing the title are covered


def _yuv_frames(path, w, h):
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", f"file:{path}", "-f", "rawvideo", "-pix_fmt", "yuv420p",
                          "pipe:1"], check=True, capture_output=True).stdout
    n = w * h * 3 // 2
    assert len(raw) % n == 0
    return np.frombuffer(raw, np.uint8).reshape(-1, n)


def _top_level_boxes(path):
    data, boxes, i = path.read_bytes(), [], 0
    while i + 8 <= len(data):
        size = int.from_bytes(data[i : i + 4], "big")
        boxes.append(data[i + 4 : i + 8].decode("latin-1"))
        if size == 1:
            size = int.from_bytes(data[i + 8 : i + 16], "big")
        assert size >= 8, (boxes, size)
        i += size
    return boxes


def _audio_check(out: Path, tone: np.ndarray, sr: int, seconds: float, frame: int) -> float:
    """The decoded audio against the tone it encodes: whole codec frames of `frame` samples at
    most beyond the motion's end (the edit list cuts the rest); returns (gain, SNR in dB) over
    the motion, the SNR of the decoded audio against the tone at that best-fitting gain."""
    pcm = subprocess.run(["ffmpeg", "-v", "error", "-i", f"file:{out}", "-map", "0:a", "-f", "f32le", "pipe:1"],
                         check=True, capture_output=True).stdout
    dec = np.frombuffer(pcm, np.float32)
    n = int(seconds * sr)
    assert 0 <= len(dec) - n < 2 * frame, len(dec)
    dec, ref = dec[:n], tone[:n]
    gain = float(np.dot(dec, ref) / np.dot(ref, ref))
    return gain, float(10 * np.log10(np.sum((gain * ref) ** 2) / np.sum((dec - gain * ref) ** 2)))


def test_mp4_layout_frame_count_durations_and_picture(tmp_path):
    """What every player needs: one H.264 constrained-baseline yuv420p stream with every frame,
    one MP3 stream as long as the video and aligned with it, the index (moov) before the media,
    and frames that decode to the drawn ones."""
    frames, sr = 30, 16000
    pos = _motion(frames)
    tone = 0.2 * np.sin(2 * np.pi * 330 * np.arange(int(3.5 * sr)) / sr)  # longer than the motion: cut
    sf.write(tmp_path / "a.wav", tone, sr)
    out = render_stick_figure(pos, PARENTS, FPS, tmp_path / "v.mp4", tmp_path / "a.wav", title="t")
    probe = json.loads(subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-show_streams", "-show_format",
                                       "-of", "json", f"file:{out}"], check=True, capture_output=True,
                                      text=True).stdout)
    streams = probe["streams"]
    assert [s["codec_type"] for s in streams] == ["video", "audio"]
    v, a = streams
    assert (v["codec_name"], v["profile"], v["pix_fmt"]) == ("h264", "Constrained Baseline", "yuv420p")
    assert int(v["nb_read_frames"]) == frames and v["r_frame_rate"] == "10/1"
    assert (a["codec_name"], int(a["sample_rate"]), a["channels"]) == ("mp3", sr, 1)
    assert float(v["duration"]) == pytest.approx(frames / FPS, abs=1e-6)
    assert float(a["duration"]) == pytest.approx(frames / FPS, abs=1e-6)  # the audio, cut to the motion
    assert "mp4" in probe["format"]["format_name"].split(",")
    boxes = _top_level_boxes(out)
    assert boxes[0] == "ftyp" and boxes.index("moov") < boxes.index("mdat"), boxes  # faststart
    # the audio decodes to the tone, aligned: LAME's delay is in the edit list (576-sample frames at 16 kHz)
    gain, snr = _audio_check(out, tone, sr, frames / FPS, 576)
    assert 0.94 < gain < 1.01 and snr > 40, (gain, snr)  # LAME scales by 0.95; 75 dB measured, 18 one sample off
    # the picture: each decoded frame against the frame the canvas drew (Y, Cb and Cr bytes)
    c = StickFigureCanvas(project(pos), PARENTS, (480, 480), title="t")
    drawn = np.stack([np.frombuffer(bytes(c.frame(project(pos)[f], f / FPS)), np.uint8) for f in range(frames)])
    got = _yuv_frames(out, 480, 480)
    assert got.shape == drawn.shape
    mse = np.mean((got.astype(float) - drawn) ** 2, axis=1)
    assert (10 * np.log10(255**2 / np.maximum(mse, 1e-12)) > 50).all(), mse  # 61 dB measured


def test_an_ffmpeg_without_lame_gets_aac_audio(tmp_path, monkeypatch):
    """Where ffmpeg lacks the MP3 encoder (here: its name replaced by one no ffmpeg has), the
    render runs again with AAC, aligned and cut to the motion as well."""
    monkeypatch.setitem(ffmpeg_video.AUDIO_CODECS, "mp3", ["-c:a", "libnosuchmp3", "-b:a", "96k"])
    frames, sr = 20, 16000
    tone = 0.2 * np.sin(2 * np.pi * 330 * np.arange(3 * sr) / sr)
    sf.write(tmp_path / "a.wav", tone, sr)
    out = render_stick_figure(_motion(frames), PARENTS, FPS, tmp_path / "v.mp4", tmp_path / "a.wav")
    a = _probe(out)["audio"]
    assert (a["codec_name"], a["profile"]) == ("aac", "LC")
    assert float(a["duration"]) == pytest.approx(frames / FPS, abs=1e-6)
    gain, snr = _audio_check(out, tone, sr, frames / FPS, 1024)
    assert 0.99 < gain < 1.01 and snr > 40, (gain, snr)  # 67 dB measured
    assert [p.name for p in tmp_path.iterdir()] == ["a.wav", "v.mp4"]  # no file left by the first try
    starts = []
    real = render_module.subprocess.Popen
    monkeypatch.setattr(render_module.subprocess, "Popen", lambda cmd, **kw: starts.append(cmd) or real(cmd, **kw))
    render_stick_figure(_motion(frames), PARENTS, FPS, tmp_path / "w.mp4", tmp_path / "a.wav")
    assert len(starts) == 1 and "aac" in starts[0]  # the missing encoder is not tried again


def test_an_unknown_encoder_error_names_the_file(tmp_path, monkeypatch):
    """Without any of the audio encoders, one line naming the output and ffmpeg's reason."""
    for codec in ffmpeg_video.AUDIO_CODECS:
        monkeypatch.setitem(ffmpeg_video.AUDIO_CODECS, codec, ["-c:a", f"libnosuch{codec}"])
    sf.write(tmp_path / "a.wav", np.zeros(16000), 16000)
    with pytest.raises(render_module.DependencyError, match=r"v\.mp4.*libnosuchaac"):
        render_stick_figure(_motion(10), PARENTS, FPS, tmp_path / "v.mp4", tmp_path / "a.wav")
    assert [p.name for p in tmp_path.iterdir()] == ["a.wav"]


def test_picture_does_not_depend_on_the_encoder_threads(tmp_path, monkeypatch):
    pos = _motion(12)
    got = []
    for threads in (1, 0):
        monkeypatch.setattr(render_module, "x264_threads", lambda t=threads: t)
        out = render_stick_figure(pos, PARENTS, FPS, tmp_path / f"t{threads}.mp4")
        assert [s["codec_type"] for s in _probe(out).values()] == ["video"]
        got.append(_yuv_frames(out, 480, 480))
    assert got[0].shape[0] == 12 and np.array_equal(got[0], got[1])


@pytest.mark.parametrize("cores, others, threads", [(2, 0, 1), (2, 1, 1), (2, 3, 1), (1, 0, 1), (3, 0, 0), (4, 1.5, 1),
                                                    (16, 4, 0), (16, 15, 1)])
def test_encoder_threads_follow_the_spare_cores(monkeypatch, cores, others, threads):
    monkeypatch.setattr(ffmpeg_video.os, "sched_getaffinity", lambda _pid: set(range(cores)), raising=False)
    monkeypatch.setattr(ffmpeg_video, "others_running", lambda: float(others))
    assert ffmpeg_video.x264_threads() == threads
    cmd = ffmpeg_video.ffmpeg_command("ffmpeg", (480, 480), 20.0, 40, Path("/o.mp4"), None, threads)
    assert cmd[cmd.index("-threads") + 1] == str(threads) and cmd[-1] == "file:/o.mp4"


def test_others_running_reads_the_fewest_of_its_looks(monkeypatch):
    seen = iter(["2.51 2.73 2.28 4/133 7238\n", "2.51 2.73 2.28 2/133 7238\n", "2.51 2.73 2.28 3/133 7239\n"])

    class Loadavg:
        def __enter__(self):
            return self

        def __exit__(self, *a):
            return False

        def read(self):
            return next(seen)

    monkeypatch.setattr("builtins.open", lambda path, *a, **k: Loadavg() if path == "/proc/loadavg" else None)
    assert ffmpeg_video.others_running(gap_s=0) == 1.0  # 2 running, this process one of them

    def missing(*a, **k):
        raise FileNotFoundError("/proc/loadavg")

    monkeypatch.setattr("builtins.open", missing)
    monkeypatch.setattr(ffmpeg_video.os, "getloadavg", lambda: (2.5, 2.0, 1.0))
    assert ffmpeg_video.others_running(gap_s=0) == 1.5


def test_a_failure_while_drawing_stops_ffmpeg_and_leaves_no_file(tmp_path, monkeypatch):
    class Broken(StickFigureCanvas):
        def frame(self, xy, seconds):
            if seconds > 0.25:
                raise InputError("render: broken frame")
            return super().frame(xy, seconds)

    monkeypatch.setattr(render_module, "StickFigureCanvas", Broken)
    with pytest.raises(InputError, match="broken frame"):
        render_stick_figure(_motion(10), PARENTS, FPS, tmp_path / "x.mp4")
    assert list(tmp_path.iterdir()) == []


def test_core_drawing_calls_are_used_only_when_they_draw_what_imagedraw_draws(monkeypatch):
    from PIL import ImageDraw

    c = StickFigureCanvas(project(_motion(5)), PARENTS, (96, 96))
    assert render_module._core_shapes(c._draw, c._bone_w, c._dot_r) is not None
    assert render_module._core_shapes(object(), c._bone_w, c._dot_r) is None  # no drawing core
    real_line = ImageDraw.ImageDraw.line

    def thicker(self, xy, fill=None, width=1, joint=None):  # ImageDraw no longer what the core draws
        return real_line(self, xy, fill, width + 1, joint)

    monkeypatch.setattr(ImageDraw.ImageDraw, "line", thicker)
    assert render_module._core_shapes(c._draw, c._bone_w, c._dot_r) is None


@pytest.mark.parametrize("sr, channels, codec, rate_out, channels_out", [
    (8000, 1, "aac", 8000, 1),  # MP4 carries no MP3 below 16 kHz
    (12000, 1, "aac", 12000, 1),
    (16000, 1, "mp3", 16000, 1),
    (44100, 2, "mp3", 44100, 2),
    (96000, 1, "mp3", 48000, 1),  # ffmpeg resamples to MP3's highest rate
])
def test_audio_of_any_rate_is_muxed_and_cut_to_the_motion(tmp_path, sr, channels, codec, rate_out, channels_out):
    tone = 0.2 * np.sin(2 * np.pi * 330 * np.arange(3 * sr) / sr)
    sf.write(tmp_path / "a.wav", np.stack([tone] * channels, -1) if channels > 1 else tone, sr)
    out = render_stick_figure(_motion(20), PARENTS, FPS, tmp_path / "v.mp4", tmp_path / "a.wav")
    a = _probe(out)["audio"]
    assert (a["codec_name"], int(a["sample_rate"]), a["channels"]) == (codec, rate_out, channels_out)
    assert float(a["duration"]) == pytest.approx(20 / FPS, abs=1e-6)
    assert ffmpeg_video.audio_codecs(tmp_path / "a.wav") == (["aac"] if codec == "aac" else ["mp3", "aac"])


def test_an_ffmpeg_that_writes_much_to_stderr_before_reading_does_not_hang(tmp_path):
    """ffmpeg's stderr is read while the frames are written: a process that writes 1 MB of
    errors (a damaged recording's) before it reads its stdin neither blocks nor is blocked."""
    import sys
    import threading

    code = "import sys; sys.stderr.write('decode error\\\\n' * 80000); sys.stderr.flush(); sys.stdin.buffer.read()"
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    xy = project(_motion(40))
    canvas = StickFigureCanvas(xy, PARENTS, (480, 480))
    got = []
    t = threading.Thread(target=lambda: got.append(ffmpeg_video.encode_frames(proc, canvas, xy, FPS)), daemon=True)
    t.start()
    t.join(60)
    if t.is_alive():
        proc.kill()
        pytest.fail("encode_frames hung")
    rc, err = got[0]
    assert rc == 0 and err.count("decode error") == 80000
