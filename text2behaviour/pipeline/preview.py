"""The mp4 preview's ffmpeg, started before the motion exists.

ffmpeg spends about 0.1 s loading its libraries before it reads a frame: as long as encoding
a 4 s clip. Started when the synthesis starts (`start_preview`), that start-up runs on the
other core while the speech and the motion are made; ffmpeg then waits, idle, for the first
frame on its stdin (opening the audio pipe, the encoders and the output only once frames
come), until `PreviewEncoder.finish` draws the frames into it and sends the speech as raw
16-bit PCM: the samples of NAME.wav, cut where the usual render's `-t` cuts them. The mp4 is
the one render.render_stick_figure writes from the files (tested). Where the clip does not
fit what ffmpeg was started with, or ffmpeg lacks the audio encoder, `finish` returns False
and the caller renders the usual way. For gesture on a recording (`start_gesture_preview`)
the frame count is known from the recording's length, so ffmpeg reads and cuts the file
itself, exactly as the usual render does.

A process that forks without exec while a PreviewEncoder is open (fork-context
multiprocessing) keeps a copy of the audio pipe's write end, so ffmpeg would wait for more
audio: finish or close it first. The CLI's batch workers are spawned, not forked.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import subprocess
from pathlib import Path

import numpy as np

from text2behaviour.core.audio import pcm16_bytes
from text2behaviour.core.errors import InputError
from text2behaviour.core.io import TMP_PREFIX
from text2behaviour.pipeline.ffmpeg_video import (
    audio_codecs,
    check_ffmpeg,
    codecs_at,
    cut_samples,
    encode_frames,
    ffmpeg_command,
    missing_encoder,
    x264_threads,
)

__all__ = ["PreviewEncoder", "start_preview", "start_gesture_preview"]


class PreviewEncoder:
    """One mp4's ffmpeg, started for frames of size x size at `fps`, writing a temporary file in
    `folder` (named as core.io's temporary files, so a killed run's is removed by the next). The
    sound: mono audio at `sample_rate`, sent by `finish` through a pipe (the speech does not
    exist yet); or `audio_file`, a recording that ffmpeg reads and cuts to `frames` / fps, as
    the usual render does (gesture for a recording, whose frame count its length fixes). A
    context manager: leaving it unfinished (an error in the synthesis) stops ffmpeg and removes
    its file."""

    def __init__(self, ffmpeg: str, folder: str | os.PathLike, size: int, fps: float, sample_rate: int | None = None,
                 audio_file: str | os.PathLike | None = None, frames: int | None = None) -> None:
        if (sample_rate is None) == (audio_file is None) or (audio_file is not None and frames is None):
            raise ValueError("PreviewEncoder: give sample_rate, or audio_file and frames")
        self.size, self.fps = int(size), float(fps)
        self.sample_rate = None if sample_rate is None else int(sample_rate)
        self.frames = frames
        self.path = Path(folder).resolve() / f"{TMP_PREFIX}{os.getpid()}.{secrets.token_hex(4)}.preview.mp4"
        self._audio: int | None = None
        self._waiting = True  # not finished yet
        if audio_file is not None:
            audio = Path(audio_file).resolve()
            self.codec = audio_codecs(audio)[0]
            cmd = ffmpeg_command(ffmpeg, (self.size, self.size), self.fps, frames, self.path, audio, x264_threads(),
                                 self.codec)
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            return
        self.codec = codecs_at(self.sample_rate)[0]
        read, write = os.pipe()
        try:
            read = _above_stdio(read)
            write = _above_stdio(write)
            cmd = ffmpeg_command(ffmpeg, (self.size, self.size), self.fps, None, self.path,
                                 (read, self.sample_rate), x264_threads(), self.codec)
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE, pass_fds=(read,))
        except BaseException:
            os.close(write)
            raise
        finally:
            os.close(read)
        self._audio = write

    def fits(self, fps: float, size: int, sample_rate: int | None = None, frames: int | None = None) -> bool:
        """Whether a clip at fps / size (with audio at sample_rate, or of `frames` frames, for the
        two kinds of sound) is what this ffmpeg was started for, and it still waits."""
        return (self._waiting and self.proc.poll() is None and abs(fps - self.fps) < 1e-9 and int(size) == self.size
                and (self.frames is None or frames == self.frames)
                and (self.sample_rate is None or sample_rate == self.sample_rate))

    def finish(self, positions: np.ndarray, parents: list[int], fps: float, wav: np.ndarray | None,
               out_path: str | os.PathLike, title: str = "") -> bool:
        """render_stick_figure's mp4 of (frames, J, 3) `positions` at `fps`, with `wav` (float
        mono at sample_rate, cut to frames / fps; None with an audio file) as its sound, moved to
        `out_path` (in the same folder); True when done, False (nothing written) when this ffmpeg
        cannot make it (the clip does not fit, or it lacks the audio encoder): the caller renders
        the usual way, which also gives the errors for bad positions."""
        from text2behaviour.pipeline.render import StickFigureCanvas, checked_positions, project

        try:
            pos = checked_positions(positions, parents)
        except InputError:
            return False
        if not self.fits(fps, self.size, self.sample_rate, pos.shape[0]) or (wav is None) != (self._audio is None):
            return False
        self._waiting = False
        xy = project(pos)
        audio = None
        if self._audio is not None:
            n = cut_samples(pos.shape[0], self.fps, self.sample_rate)
            audio, self._audio = (self._audio, pcm16_bytes(np.asarray(wav, dtype=np.float32)[:n])), None
        try:
            canvas = StickFigureCanvas(xy, parents, (self.size, self.size), title)
        except BaseException:
            if audio is not None:
                os.close(audio[0])
            raise
        rc, err = encode_frames(self.proc, canvas, xy, self.fps, audio)
        if rc != 0 and missing_encoder(err, self.codec):
            return False
        check_ffmpeg(rc, err, out_path)
        os.replace(self.path, out_path)
        return True

    def close(self) -> None:
        """Stop ffmpeg if it still runs and remove its file (nothing once finished)."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        for stream in (self.proc.stdin, self.proc.stderr):
            with contextlib.suppress(OSError):
                stream.close()
        if self._audio is not None:
            os.close(self._audio)
            self._audio = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def __enter__(self) -> PreviewEncoder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _above_stdio(fd: int) -> int:
    """fd itself, or (in a process run with stdin, stdout or stderr closed, where os.pipe hands
    out 0-2) a close-on-exec copy at 3 or above, the original then closed (left open if the copy
    fails): Popen gives ffmpeg its stdin and stderr on 0 and 2, and anything printed to 1 or 2
    must not reach the audio."""
    if fd >= 3:
        return fd
    import fcntl  # POSIX, as start_preview ensures

    high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 3)
    os.close(fd)
    return high


def start_preview(synth, options, folder: str | os.PathLike):
    """A PreviewEncoder for the mp4 of a synthesis with these options into `folder` (which
    exists), as a context manager; one yielding None where there is no video to make, no
    ffmpeg, no gesture model or vocoder, no way to hand ffmpeg a second pipe (not POSIX), or
    no pipe or process to spare."""
    vocoder = getattr(synth, "vocoder", None)
    if vocoder is None:
        return contextlib.nullcontext(None)  # the synthesis gives the error
    return _started(synth, options, folder, sample_rate=vocoder.sample_rate)


def start_gesture_preview(synth, options, folder: str | os.PathLike, audio_file: str | os.PathLike, audio_s: float):
    """start_preview for gesture on a recording of audio_s seconds, whose mp4 muxes the file."""
    from text2behaviour.core.features import num_frames

    gesture = getattr(synth, "gesture_model", None)
    if gesture is None:
        return contextlib.nullcontext(None)
    frames = max(1, num_frames(audio_s, options.fps or gesture.fps))  # outputs.motion_bvhs' count
    return _started(synth, options, folder, audio_file=audio_file, frames=frames)


def _started(synth, options, folder, **sound):
    ffmpeg = shutil.which("ffmpeg")
    gesture = getattr(synth, "gesture_model", None)
    if not options.video or ffmpeg is None or os.name != "posix" or gesture is None:
        return contextlib.nullcontext(None)  # the synthesis or the usual render gives any error
    try:
        return PreviewEncoder(ffmpeg, folder, options.video_size, options.fps or gesture.fps, **sound)
    except OSError:  # no pipe or process to spare: the usual render, later
        return contextlib.nullcontext(None)
