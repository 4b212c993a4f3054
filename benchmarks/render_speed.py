"""MP4 preview cost per frame: the Pillow/yuv420p renderer vs the former matplotlib one, runs
interleaved in one process so both see the same machine load (the ratio is the figure to trust
on a shared machine).

    nice -n 10 .venv/bin/python benchmarks/render_speed.py [--seconds 20] [--reps 3]

Both write the same H.264 mp4 (with AAC audio) through ffmpeg; the matplotlib baseline draws
each frame with matplotlib's Agg canvas, as pipeline/render.py did before (bones 3 pt, dots 3 pt,
ground line, title and clock). Wall = elapsed ms per frame; CPU = our process + ffmpeg.
Target (issue 16): <= 1 ms per frame.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import summary  # noqa: E402


def _cpu() -> float:
    """CPU seconds of this process and its finished children (ffmpeg)."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def matplotlib_render(pos, parents, fps, out, audio, size=(480, 480), title=""):
    """The matplotlib renderer this project used before (frames drawn on an Agg canvas)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from text2behaviour.pipeline.render import project

    xy = project(pos)
    lo, hi = xy.reshape(-1, 2).min(0), xy.reshape(-1, 2).max(0)
    centre, span = (lo + hi) / 2, float(np.max(hi - lo)) * 0.6 + 1e-6
    w, h = size
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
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
    ax.text(0.02, 0.97, title, transform=ax.transAxes, va="top", fontsize=9)
    clock = ax.text(0.98, 0.97, "", transform=ax.transAxes, va="top", ha="right", fontsize=9)
    cmd = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{w}x{h}",
           "-r", f"{fps}", "-i", "-", "-i", str(audio), "-c:a", "aac", "-b:a", "128k", "-map", "0:v", "-map", "1:a",
           "-c:v", "libx264", "-pix_fmt", "yuv420p", "-preset", "veryfast", "-movflags", "+faststart",
           "-t", f"{len(pos) / fps:.4f}", "-f", "mp4", str(out)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
    for f in range(len(pos)):
        for line, (j, p) in zip(lines, bones, strict=True):
            line.set_data([xy[f, p, 0], xy[f, j, 0]], [xy[f, p, 1], xy[f, j, 1]])
        dots.set_data(xy[f, :, 0], xy[f, :, 1])
        clock.set_text(f"{f / fps:5.2f} s")
        canvas.draw()
        proc.stdin.write(np.asarray(canvas.buffer_rgba()).tobytes())
    proc.stdin.close()
    if proc.wait() != 0:
        raise RuntimeError("ffmpeg failed")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--models", default=None)
    a = ap.parse_args()
    import os

    import torch

    from text2behaviour.core.audio import write_wav
    from text2behaviour.pipeline.render import StickFigureCanvas, project, render_stick_figure
    from text2behaviour.pipeline.synthesizer import Synthesizer

    torch.set_num_threads(1)
    g = Synthesizer.load(a.models, need=("gesture",)).gesture_model
    sr = 22050
    t = np.arange(int(a.seconds * sr)) / sr
    wav = (0.2 * np.sin(2 * np.pi * 150 * t) * (np.sin(2 * np.pi * 0.7 * t) > 0)).astype(np.float32)
    bvh = g.to_bvh(g.sample(wav, sr, seed=0)[0])
    pos, parents, fps = bvh.positions(), bvh.skeleton.parents, bvh.fps
    n = len(pos)
    res = {"pillow": [], "matplotlib": []}
    with tempfile.TemporaryDirectory() as tmp:
        audio = write_wav(Path(tmp) / "a.wav", wav, sr)
        for _ in range(a.reps):
            for name in res:
                c0, t0 = _cpu(), time.perf_counter()
                if name == "pillow":
                    render_stick_figure(pos, parents, fps, Path(tmp) / "p.mp4", audio, title="utt")
                else:
                    matplotlib_render(pos, parents, fps, Path(tmp) / "m.mp4", audio, title="utt")
                res[name].append(((time.perf_counter() - t0) / n * 1e3, (_cpu() - c0) / n * 1e3))
        sizes = {k: os.path.getsize(Path(tmp) / f"{k[0]}.mp4") // 1024 for k in res}
    xy = project(pos)
    canvas = StickFigureCanvas(xy, parents, (480, 480), "utt")
    t0 = time.process_time()
    for f in range(n):
        canvas.frame(xy[f], f / fps)
    draw_ms = (time.process_time() - t0) / n * 1e3
    load = os.getloadavg()[0]
    print(f"{n} frames ({a.seconds:.0f} s at {fps:g} fps, 480x480, {len(parents)} joints), "
          f"{a.reps} interleaved reps, load average {load:.1f}")
    med = {k: (statistics.median(x for x, _ in v), statistics.median(c for _, c in v)) for k, v in res.items()}
    for k, (wall, cpu) in med.items():
        print(f"  {k:10s} wall {wall:6.2f} ms/frame  CPU {cpu:6.2f} ms/frame  mp4 {sizes[k]} KB")
    print(f"  pillow frame drawing alone (no ffmpeg): {draw_ms:.2f} ms CPU/frame")
    print(f"  ratio pillow/matplotlib: wall {med['pillow'][0] / med['matplotlib'][0]:.3f}, "
          f"CPU {med['pillow'][1] / med['matplotlib'][1]:.3f}; target <= 1 ms/frame: "
          f"{'met' if med['pillow'][0] <= 1.0 else 'not met'} (wall {med['pillow'][0]:.2f} ms)")
    summary([
        {"name": "mp4 preview, wall per frame", "value": round(med["pillow"][0], 2), "unit": "ms", "target": "<= 1",
         "met": med["pillow"][0] <= 1.0, "note": f"CPU {med['pillow'][1]:.2f} ms incl. ffmpeg"},
        {"name": "mp4 preview, drawing CPU per frame (our process)", "value": round(draw_ms, 2), "unit": "ms",
         "target": "<= 1", "met": draw_ms <= 1.0, "note": "ffmpeg encodes in its own process"},
        {"name": "mp4 preview / former matplotlib render", "value": round(med["pillow"][0] / med["matplotlib"][0], 3),
         "unit": "x", "target": "", "met": None, "note": f"CPU ratio {med['pillow'][1] / med['matplotlib'][1]:.3f}"},
    ])


if __name__ == "__main__":
    main()
