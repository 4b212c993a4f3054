"""The ffmpeg side of the mp4 preview (pipeline/render.py draws the frames): the command that
encodes piped yuv420p frames and the audio to H.264 + MP3 (AAC where ffmpeg lacks LAME) in mp4,
feeding a running ffmpeg and reading its exit, how many threads x264 gets, and the pipe's size."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from text2behaviour.core.errors import DependencyError, OutputError

__all__ = ["AUDIO_CODECS", "audio_codecs", "codecs_at", "check_ffmpeg", "cut_samples", "encode_frames",
           "ffmpeg_command", "grow_pipe", "missing_encoder", "x264_threads", "others_running"]

# The preview's audio encoders, the default first (docs/DECISIONS.md, "The mp4 preview is
# 480x480 H.264 + MP3"). MP3 by LAME at its quality 7, 96 kb/s: under half the CPU of ffmpeg's
# own AAC encoder with its `fast` coder at 64 kb/s, and a spectrum closer to the wav's
# (log-spectral distance 2.85 against 4.0 dB on the TTS's speech). AAC is kept for audio below
# 16 kHz and for an ffmpeg built without LAME.
AUDIO_CODECS = {
    "mp3": ["-c:a", "libmp3lame", "-compression_level", "7", "-b:a", "96k"],
    "aac": ["-c:a", "aac", "-aac_coder", "fast", "-b:a", "64k"],
}


def ffmpeg_command(ffmpeg: str, size: tuple[int, int], fps: float, frames: int | None, out: Path,
                   audio: Path | tuple[int, int] | None, threads: int = 0, audio_codec: str = "mp3") -> list[str]:
    """The ffmpeg command that encodes raw yuv420p frames from stdin (and the audio) to mp4.

    audio: a file, or (fd, sample rate) for raw 16-bit mono PCM on that inherited pipe.
    frames: the clip's frame count, which cuts the video and the audio to frames / fps seconds;
    None where the inputs end with the clip (the caller sends exactly the clip).

    Set for a preview (benchmarks/render_speed.py measures each part): x264 `ultrafast`
    (constrained baseline, what every player decodes) at a constant quantiser of 16 on
    `threads` threads (0: x264's choice, frame threads over every core), the audio as
    AUDIO_CODECS[audio_codec], `faststart` (the index first, for browsers). The constant
    quantiser spares x264 the frame-cost lookahead of its default CRF 23 (a half-size copy of
    every frame, about a sixth of its instructions) at the same picture quality and size on the
    stick figure (PSNR 59.6 against 58.9 dB, 821 against 810 KB for 20 s). The decoded picture
    does not depend on the thread count. file: URLs so that a path with a colon is never read
    as a protocol or option."""
    w, h = size
    # With two inputs ffmpeg reads each in its own thread, through a queue of frames: a long one
    # (about 32 MiB) lets the drawing run ahead instead of waking ffmpeg for every frame.
    queue = min(128, max(8, (32 << 20) // (w * h * 3 // 2)))
    cmd = [ffmpeg, "-y", "-nostdin", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "yuv420p",
           "-s", f"{w}x{h}", "-r", f"{fps}", "-thread_queue_size", str(queue), "-i", "pipe:0"]
    if isinstance(audio, tuple):
        cmd += ["-f", "s16le", "-ar", str(int(audio[1])), "-ac", "1", "-i", f"pipe:{int(audio[0])}"]
    elif audio is not None:
        cmd += ["-i", _file_url(audio)]
    if audio is not None:
        cmd += [*AUDIO_CODECS[audio_codec], "-map", "0:v", "-map", "1:a"]
    cmd += ["-c:v", "libx264", "-preset", "ultrafast", "-qp", "16", "-threads", str(int(threads)),
            "-movflags", "+faststart"]
    cut = ["-t", f"{frames / fps:.4f}"] if frames is not None else []  # what it keeps: cut_samples
    return cmd + cut + ["-f", "mp4", _file_url(out)]


def audio_codecs(audio: Path | None) -> list[str]:
    """The AUDIO_CODECS to try in turn for this audio file: MP3, then AAC (for an ffmpeg without
    LAME). AAC alone below 16 kHz: MP4 carries no MP3 at 8-12 kHz (MPEG-2.5). Above 48 kHz
    ffmpeg resamples to 48 kHz for MP3. A file soundfile cannot read is left to ffmpeg."""
    if audio is None:
        return ["mp3"]
    try:
        import soundfile as sf

        rate = sf.info(str(audio)).samplerate
    except Exception:  # soundfile raises LibsndfileError / RuntimeError; ffmpeg may still read it
        return _known(list(AUDIO_CODECS))
    return codecs_at(rate)


def codecs_at(sample_rate: int) -> list[str]:
    """audio_codecs for audio at this sample rate."""
    return _known(list(AUDIO_CODECS) if sample_rate >= 16000 else ["aac"])


# Encoders this process's ffmpeg was found to lack (missing_encoder): not tried again, so a
# batch on an ffmpeg without LAME starts one ffmpeg per item, not two. (Per process, not per
# ffmpeg binary: a process whose PATH gains another ffmpeg keeps AAC.)
_MISSING: set[str] = set()


def _known(codecs: list[str]) -> list[str]:
    return [c for c in codecs if AUDIO_CODECS[c][1] not in _MISSING] or codecs[-1:]


def cut_samples(frames: int, fps: float, sample_rate: int) -> int:
    """How many audio samples ffmpeg keeps of a longer input under ffmpeg_command's
    `-t frames / fps` (printed to 4 decimals, then rounded to samples half away from zero), at a
    rate the encoder takes as it is (ffmpeg cuts after resampling; the voices are 16-48 kHz)."""
    us = int(round(float(f"{frames / fps:.4f}") * 1_000_000))
    return (2 * us * int(sample_rate) + 1_000_000) // 2_000_000


def missing_encoder(stderr: str, codec: str) -> bool:
    """Whether ffmpeg refused to run because it lacks `codec`'s audio encoder (its message, in
    ffmpeg 5 to 8: "Unknown encoder 'libmp3lame'"); remembered for the process's later clips."""
    encoder = AUDIO_CODECS[codec][1]
    if f"Unknown encoder '{encoder}'" not in stderr:
        return False
    _MISSING.add(encoder)
    return True


def encode_frames(proc, canvas, xy, fps: float, audio: tuple[int, bytes] | None = None) -> tuple[int, str]:
    """Draw every frame of xy ((frames, J, 2) projected positions) with `canvas` (a
    render.StickFigureCanvas) into the running ffmpeg `proc` (its stdin), and where `audio`
    is (fd, bytes) write the bytes to that pipe from a second thread (ffmpeg reads its two
    inputs side by side, so neither write may wait for the other); ffmpeg's stderr is read by a
    third as it comes (a damaged recording's decode errors could fill the pipe and stop ffmpeg).
    Returns (exit code, stderr). Any error while drawing or waiting stops ffmpeg and is raised."""
    threads = []
    if audio is not None:
        threads.append(threading.Thread(target=_write_pipe, args=audio, daemon=True))
    err: list[bytes] = []
    threads.append(threading.Thread(target=lambda: err.append(proc.stderr.read()), daemon=True))
    for t in threads:
        t.start()
    try:
        try:
            grow_pipe(proc.stdin)
            for f in range(xy.shape[0]):
                proc.stdin.write(canvas.frame(xy[f], f / fps))
            proc.stdin.close()
        except BrokenPipeError:
            pass
        rc = proc.wait()
    except BaseException:  # drawing failed, or an interrupt while ffmpeg finishes
        proc.kill()
        proc.wait()
        raise
    finally:
        for t in threads:
            t.join()  # done, or their ffmpeg is gone: the pipes end
    return rc, b"".join(err).decode(errors="replace")


def _write_pipe(fd: int, data: bytes) -> None:
    """All of `data` to the pipe `fd`, then close it (ffmpeg's end of input); a closed reader ends it."""
    try:
        with open(fd, "wb", closefd=True) as f:
            f.write(data)
    except (BrokenPipeError, OSError):
        pass


def check_ffmpeg(rc: int, err: str, out_path) -> None:
    """ffmpeg's exit as the one-line error a user gets: OutputError for a full disk,
    DependencyError naming the file and ffmpeg's last line otherwise. ffmpeg 5.1 exits 0 when it
    cannot write the mp4's index at the end (a full disk), leaving a file no player opens: its
    "Error writing trailer" / "Error closing file" lines count as a failure too. (Not -xerror,
    which would also stop at a damaged frame of a user's audio file that ffmpeg skips.)"""
    if rc == 0 and ("Error writing trailer" in err or "Error closing file" in err):
        rc = 1
    if rc != 0:
        if "No space left on device" in err:
            raise OutputError(f"no space left on device writing {out_path}")
        msg = err.strip().splitlines()[-1] if err.strip() else f"exit code {rc}"
        raise DependencyError(f"ffmpeg failed writing {out_path}: {msg}")


def x264_threads() -> int:
    """0 (x264's frame threads on every core) when three cores are free for this render, else 1.

    The encoder runs beside the drawing, and ffmpeg's main thread (reading the frames, the audio
    encoder, muxing) beside both. Frame threads can pay off only with a core to spare beyond
    those two: on this project's 2-core machine, idle, one x264 thread took 0.92-1.02x the wall
    time of frame threads and 0.90-0.96x the CPU in five interleaved A/Bs (docs/performance.md,
    session 8), and with the cores taken by other work frame threads only add hand-offs.
    Free = the cores less the processes running besides this one (`others_running`)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return 0 if cores - others_running() >= 3 else 1


def others_running(looks: int = 3, gap_s: float = 0.002) -> float:
    """How many processes run besides this one now: the fewest of `looks` readings of the
    running count in /proc/loadavg (which counts the reader), `gap_s` apart, so that a passing
    process is not taken for load; where that file is missing, the 1-minute load average less
    one (this process)."""
    counts = []
    for k in range(looks):
        try:
            with open("/proc/loadavg") as f:
                counts.append(int(f.read().split()[3].split("/")[0]) - 1)
        except (OSError, IndexError, ValueError):
            break
        if k + 1 < looks:
            time.sleep(gap_s)
    if counts:
        return float(min(counts))
    try:
        return max(0.0, os.getloadavg()[0] - 1)
    except (AttributeError, OSError):
        return 0.0


def grow_pipe(stream) -> None:
    """Make a pipe hold about three 480x480 frames (Linux: 1 MiB, the unprivileged maximum),
    so that a frame is one write and drawing is not held up by each read of ffmpeg's; where
    that is not possible the pipe keeps its size."""
    try:
        import fcntl

        fcntl.fcntl(stream.fileno(), fcntl.F_SETPIPE_SZ, 1 << 20)
    except (ImportError, AttributeError, OSError, ValueError):
        pass


def _file_url(path: str | os.PathLike) -> str:
    """A path as ffmpeg's file: URL, so no part of the name is read as a protocol or option."""
    return "file:" + os.fspath(path)
