"""Stick-figure preview video of a skeleton, with the audio muxed in by ffmpeg."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import DependencyError, InputError, OutputError
from text2behaviour.core.io import atomic_path

__all__ = ["render_stick_figure", "project"]


def project(positions: np.ndarray, yaw_deg: float = 25.0) -> np.ndarray:
    """(frames, J, 3) Y-up positions -> (frames, J, 2) orthographic view, rotated by `yaw_deg`
    about the vertical axis so that depth (forward/back gestures) stays visible."""
    a = np.deg2rad(yaw_deg)
    x = positions[..., 0] * np.cos(a) + positions[..., 2] * np.sin(a)
    return np.stack([x, positions[..., 1]], axis=-1)


def render_stick_figure(
    positions: np.ndarray,
    parents: list[int],
    fps: float,
    out_path: str | os.PathLike,
    audio_path: str | os.PathLike | None = None,
    size: tuple[int, int] = (480, 480),
    title: str | None = None,
) -> Path:
    """Write an H.264 mp4 of the skeleton, `fps` frames per second, audio (if any) as AAC.

    positions: (frames, J, 3) joint positions in any unit, Y up. parents[j] = -1 for the root.
    The video lasts frames / fps seconds, exactly the motion's duration.
    """
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise DependencyError("ffmpeg not found; install it with: apt-get install -y ffmpeg")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3 or pos.shape[0] == 0:
        raise InputError(f"render: expected (frames, joints, 3) positions, got shape {pos.shape}")
    if len(parents) != pos.shape[1]:
        raise InputError(f"render: {len(parents)} parents for {pos.shape[1]} joints")
    if not np.isfinite(pos).all():
        raise InputError("render: joint positions contain NaN or infinite values")

    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    xy = project(pos)
    lo, hi = xy.reshape(-1, 2).min(0), xy.reshape(-1, 2).max(0)
    centre, span = (lo + hi) / 2, float(np.max(hi - lo)) * 0.6 + 1e-6
    w, h = size
    dpi = 100
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(centre[0] - span, centre[0] + span)
    ax.set_ylim(centre[1] - span, centre[1] + span)
    ax.set_aspect("equal")
    ax.axis("off")
    bones = [(j, p) for j, p in enumerate(parents) if p >= 0]
    lines = [ax.plot([], [], "-", color="#1f4e79", lw=3, solid_capstyle="round")[0] for _ in bones]
    dots = ax.plot([], [], "o", color="#c0392b", ms=3)[0]
    ax.axhline(lo[1], color="#999999", lw=1)
    ax.text(0.02, 0.97, title or "", transform=ax.transAxes, va="top", fontsize=9)
    clock = ax.text(0.98, 0.97, "", transform=ax.transAxes, va="top", ha="right", fontsize=9)

    with atomic_path(out_path, suffix=".mp4") as tmp:
        cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
               "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-"]
        if audio_path is not None:
            # file: URLs: ffmpeg must not read 'take1:final.wav' or 'concat:a|b' as a protocol
            cmd += ["-i", _file_url(audio_path), "-c:a", "aac", "-b:a", "128k", "-map", "0:v", "-map", "1:a"]
        cmd += ["-c:v", "libx264", "-pix_fmt", "yuv420p", "-preset", "veryfast", "-movflags", "+faststart",
                "-t", f"{pos.shape[0] / fps:.4f}", "-f", "mp4", _file_url(tmp)]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            for f in range(pos.shape[0]):
                for line, (j, p) in zip(lines, bones, strict=True):
                    line.set_data([xy[f, p, 0], xy[f, j, 0]], [xy[f, p, 1], xy[f, j, 1]])
                dots.set_data(xy[f, :, 0], xy[f, :, 1])
                clock.set_text(f"{f / fps:5.2f} s")
                canvas.draw()
                proc.stdin.write(np.asarray(canvas.buffer_rgba()).tobytes())
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace")
            rc = proc.wait()
        except BrokenPipeError:
            err = proc.stderr.read().decode(errors="replace")
            rc = proc.wait()
        if rc != 0:
            if "No space left on device" in err:
                raise OutputError(f"no space left on device writing {out_path}")
            msg = err.strip().splitlines()[-1] if err.strip() else f"exit code {rc}"
            raise DependencyError(f"ffmpeg failed writing {out_path}: {msg}")
    return Path(out_path)


def _file_url(path: str | os.PathLike) -> str:
    """A path as ffmpeg's file: URL, so no part of the name is read as a protocol or option."""
    return "file:" + os.fspath(path)
