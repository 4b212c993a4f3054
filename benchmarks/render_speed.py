"""MP4 preview cost per frame: this renderer vs itself with session 8's encoding, the previous
one (session 5) and the former matplotlib one, runs interleaved in one process so all see the
same machine load (the ratios are the figures to trust on a shared machine), then where the
time goes and whether the picture is the same.

    nice -n 10 .venv/bin/python benchmarks/render_speed.py [--seconds 20] [--reps 5] [--no-matplotlib]

All write an H.264 mp4 with audio through ffmpeg: today's renderer x264 at qp 16 and MP3
(LAME); "now, beside" the same through pipeline/preview.py's PreviewEncoder started 0.5 s
before the clock, as t2b synth and batch start it before the synthesis (its CPU is counted,
its start-up's wall time is not); "session 8" the same drawing with x264's default CRF 23 and AAC (`fast` coder, 64
kb/s); "previous" is pipeline/render.py as of session 5 (ffmpeg started after the canvas is
built, a 64 KiB pipe, AAC's default two-loop coder), drawing with the same canvas;
"matplotlib" draws each frame with matplotlib's Agg canvas as the project did before (bones 3
pt, dots 3 pt, ground line, title and clock). Wall = elapsed ms per frame; CPU = our process +
ffmpeg. Target (issue 16): <= 1 ms per frame, same picture. The breakdown times ffmpeg alone on
the same frames read from a file (CPU of the ffmpeg process, best of --reps), and the drawing
alone; the picture check decodes the mp4s and gives the PSNR of their planes against the drawn
frames.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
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


def _child_cpu() -> float:
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return c.ru_utime + c.ru_stime


def previous_render(pos, parents, fps, out, audio, size=(480, 480), title=""):
    """pipeline/render.py's render_stick_figure as of session 5: the canvas first, then ffmpeg
    (x264 ultrafast on its default threads, AAC 64 kb/s with the default coder), frames drawn
    through ImageDraw and written to a default pipe. (The chroma lookup is today's, one uint16
    table for Cb and Cr, which gives the same bytes; session 5's two fancy-indexed lookups cost
    about 30-50 us more per frame.)"""
    from text2behaviour.pipeline.render import StickFigureCanvas, project

    xy = project(pos)
    canvas = StickFigureCanvas(xy, parents, size, title)
    canvas._shapes = None  # bones and dots through ImageDraw, as then
    w, h = size
    cmd = ["ffmpeg", "-y", "-nostdin", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "yuv420p",
           "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "pipe:0", "-i", f"file:{audio}", "-c:a", "aac", "-b:a", "64k",
           "-map", "0:v", "-map", "1:a", "-c:v", "libx264", "-preset", "ultrafast", "-movflags", "+faststart",
           "-t", f"{len(pos) / fps:.4f}", "-f", "mp4", f"file:{out}"]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
    for f in range(len(pos)):
        proc.stdin.write(canvas.frame(xy[f], f / fps))
    proc.stdin.close()
    if proc.wait() != 0:
        raise RuntimeError("ffmpeg failed")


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


def _ffmpeg_cpu(args: list[str], reps: int) -> float:
    """Best CPU seconds of one ffmpeg process over `reps` runs."""
    best = float("inf")
    for _ in range(reps):
        c0 = _child_cpu()
        subprocess.run(["ffmpeg", "-y", "-nostdin", "-loglevel", "error", *args], check=True,
                       stdout=subprocess.DEVNULL)
        best = min(best, _child_cpu() - c0)
    return best


def breakdown(raw: Path, audio: Path, fps: float, n: int, tmp: Path, reps: int) -> dict[str, float]:
    """ms of CPU per video frame spent by each part of ffmpeg's work (best of `reps`)."""
    from text2behaviour.pipeline.ffmpeg_video import AUDIO_CODECS

    video = ["-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", "480x480", "-r", f"{fps}", "-i", f"file:{raw}"]
    out = ["-f", "mp4", f"file:{tmp / 'b.mp4'}"]
    x264 = ["-c:v", "libx264", "-preset", "ultrafast", "-qp", "16"]
    white = ["-f", "lavfi", "-i", f"color=white:s=480x480:r={fps}", "-frames:v", str(n)]
    start = _ffmpeg_cpu(["-version"], reps)
    read = _ffmpeg_cpu([*video, "-f", "null", "-"], reps)
    decode = _ffmpeg_cpu(["-i", f"file:{audio}", "-f", "null", "-"], reps)
    parts = {
        "ffmpeg start-up": start,
        "reading raw frames": read - start,
        "x264 ultrafast qp 16, 1 thread (now)": _ffmpeg_cpu([*video, *x264, "-threads", "1", *out], reps) - read,
        "x264 ultrafast CRF 23, 1 thread (session 8)": _ffmpeg_cpu([*video, *x264[:-2], "-threads", "1", *out], reps)
        - read,
        "x264 ultrafast qp 16, 1 thread, white frames": _ffmpeg_cpu([*white, *x264, "-threads", "1", *out], reps)
        - _ffmpeg_cpu([*white, "-f", "null", "-"], reps),  # the encoder's floor: every macroblock skipped
        "x264 ultrafast qp 16, default threads": _ffmpeg_cpu([*video, *x264, *out], reps) - read,
        "AAC 64k, two-loop coder (session 5)": _ffmpeg_cpu(["-i", f"file:{audio}", "-c:a", "aac", "-b:a", "64k",
                                                            *out], reps) - decode,
        "AAC 64k, fast coder (session 8)": _ffmpeg_cpu(["-i", f"file:{audio}", *AUDIO_CODECS["aac"], *out], reps)
        - decode,
        "MP3 96k, LAME q7 (now)": _ffmpeg_cpu(["-i", f"file:{audio}", *AUDIO_CODECS["mp3"], *out], reps) - decode,
    }
    return {k: v / n * 1e3 for k, v in parts.items()}


def session8_render(pos, parents, fps, out, audio, size=(480, 480), title=""):
    """Today's renderer with session 8's encoding: x264 at its default CRF 23 (no -qp) and the
    audio by ffmpeg's AAC encoder (`fast` coder, 64 kb/s)."""
    from text2behaviour.pipeline import render

    command, codecs = render.ffmpeg_command, render.audio_codecs

    def crf(*args, **kw):
        cmd = command(*args, **kw)
        i = cmd.index("-qp")
        return cmd[:i] + cmd[i + 2 :]

    render.ffmpeg_command, render.audio_codecs = crf, lambda audio: ["aac"]
    try:
        return render.render_stick_figure(pos, parents, fps, out, audio, size, title)
    finally:
        render.ffmpeg_command, render.audio_codecs = command, codecs


def _with_x264_threads(n: int, fn, *args, **kw):
    """fn(*args, **kw) with the renderer's x264 thread choice fixed at n."""
    from text2behaviour.pipeline import render

    chosen = render.x264_threads
    render.x264_threads = lambda: n
    try:
        return fn(*args, **kw)
    finally:
        render.x264_threads = chosen


def _decoded(path: Path) -> np.ndarray:
    """All frames of an mp4 as raw yuv420p bytes (what a player decodes, before colour conversion)."""
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", f"file:{path}", "-f", "rawvideo", "-pix_fmt", "yuv420p",
                          "pipe:1"], check=True, capture_output=True).stdout
    return np.frombuffer(raw, np.uint8)


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR (dB) of two equal-length uint8 buffers, in chunks (a clip is a few hundred MB as float)."""
    if a.shape != b.shape:
        raise RuntimeError(f"decoded {a.size} bytes, drawn {b.size}")
    se = sum(float(np.sum((a[i : i + (1 << 24)].astype(np.float64) - b[i : i + (1 << 24)]) ** 2))
             for i in range(0, a.size, 1 << 24))
    return float("inf") if se == 0 else 10 * np.log10(255.0**2 / (se / a.size))


def _speech(seconds: float, models):
    """`seconds` of this project's own TTS voice (the paragraph, repeated if needed), float32."""
    from _common import PARAGRAPH_600

    from text2behaviour.pipeline.synthesizer import Synthesizer

    s = Synthesizer.load(models, need=("tts", "vocoder", "gesture"))
    sp = s.speak(PARAGRAPH_600)
    reps = int(np.ceil(seconds * sp.sample_rate / len(sp.wav)))
    return s.gesture_model, np.tile(sp.wav, reps)[: int(seconds * sp.sample_rate)], sp.sample_rate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0, help="length of the clip (the TTS voice)")
    ap.add_argument("--reps", type=int, default=5)  # single runs of a shared VM scatter by 1.3-1.5x
    ap.add_argument("--models", default=None)
    ap.add_argument("--no-matplotlib", action="store_true", help="skip the former matplotlib renderer")
    ap.add_argument("--sizes", default="", help="also time today's renderer at these square sizes, e.g. 400,360")
    ap.add_argument("--x264-threads", default="", help="also time today's renderer with x264 on these thread counts "
                                                       "(0: frame threads on every core), e.g. 0,1")
    a = ap.parse_args()
    import torch

    from text2behaviour.core.audio import write_wav
    from text2behaviour.pipeline.preview import PreviewEncoder
    from text2behaviour.pipeline.render import StickFigureCanvas, project, render_stick_figure

    torch.set_num_threads(1)
    g, wav, sr = _speech(a.seconds, a.models)
    bvh = g.to_bvh(g.sample(wav, sr, seed=0)[0])
    pos, parents, fps = bvh.positions(), bvh.skeleton.parents, bvh.fps
    n = len(pos)
    renderers = {"now": render_stick_figure, "now, beside": None, "session 8": session8_render,
                 "previous": previous_render}
    if not a.no_matplotlib:
        renderers["matplotlib"] = matplotlib_render
    for side in (int(x) for x in a.sizes.split(",") if x.strip()):
        renderers[f"now {side}"] = lambda *args, side=side, **kw: render_stick_figure(*args, size=(side, side), **kw)
    for threads in (int(x) for x in a.x264_threads.split(",") if x.strip()):
        renderers[f"now t{threads}"] = lambda *args, k=threads, **kw: _with_x264_threads(k, render_stick_figure, *args,
                                                                                        **kw)
    res = {k: [] for k in renderers}
    ffmpeg_cpu = {k: [] for k in renderers}
    tmp = Path(tempfile.mkdtemp())
    try:
        audio = write_wav(tmp / "a.wav", wav, sr)
        for _ in range(a.reps):
            for name, fn in renderers.items():
                enc = None
                if name == "now, beside":  # ffmpeg started 0.5 s before, as t2b synth starts it before the synthesis
                    enc = PreviewEncoder(shutil.which("ffmpeg"), tmp, 480, fps, sr)
                    time.sleep(0.5)
                c0, k0, t0 = _cpu(), _child_cpu(), time.perf_counter()
                if enc is not None:
                    with enc:
                        assert enc.finish(pos, parents, fps, wav, tmp / f"{name}.mp4", "utt")
                else:
                    fn(pos, parents, fps, tmp / f"{name}.mp4", audio, title="utt")
                res[name].append(((time.perf_counter() - t0) / n * 1e3, (_cpu() - c0) / n * 1e3))
                ffmpeg_cpu[name].append((_child_cpu() - k0) / n * 1e3)
        sizes = {k: os.path.getsize(tmp / f"{k}.mp4") // 1024 for k in res}
        xy = project(pos)
        canvas = StickFigureCanvas(xy, parents, (480, 480), "utt")
        old_canvas = StickFigureCanvas(xy, parents, (480, 480), "utt")
        old_canvas._shapes = None
        draws = {"now": [], "previous": []}
        for _ in range(a.reps):  # drawing alone, interleaved: today's and through ImageDraw
            for k, c in (("now", canvas), ("previous", old_canvas)):
                t0 = time.process_time()
                for f in range(n):
                    c.frame(xy[f], f / fps)
                draws[k].append((time.process_time() - t0) / n * 1e3)
        draw_ms, old_draw_ms = statistics.median(draws["now"]), statistics.median(draws["previous"])
        with open(tmp / "frames.yuv", "wb") as fh:
            for f in range(n):
                fh.write(canvas.frame(xy[f], f / fps))
        parts = breakdown(tmp / "frames.yuv", audio, fps, n, tmp, a.reps)
        drawn = np.fromfile(tmp / "frames.yuv", np.uint8)
        psnr = {k: _psnr(_decoded(tmp / f"{k}.mp4"), drawn) for k in ("now", "session 8", "previous")}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg()
    print(f"{n} frames ({a.seconds:.0f} s at {fps:g} fps, 480x480, {len(parents)} joints), "
          f"{a.reps} interleaved reps, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    med = {k: (statistics.median(x for x, _ in v), statistics.median(c for _, c in v)) for k, v in res.items()}
    for k, (wall, cpu) in med.items():
        runs = ", ".join(f"{x:.2f}" for x, _ in res[k])
        ff = statistics.median(ffmpeg_cpu[k])
        print(f"  {k:11s} wall {wall:6.2f} ms/frame  CPU {cpu:6.2f} ms/frame (ffmpeg {ff:.2f}, ours {cpu - ff:.2f})  "
              f"mp4 {sizes[k]} KB  (wall runs {runs})")
    ratio_w, ratio_c = med["now"][0] / med["previous"][0], med["now"][1] / med["previous"][1]
    ratio8_w, ratio8_c = med["now"][0] / med["session 8"][0], med["now"][1] / med["session 8"][1]
    print(f"  ratio now/session 8: wall {ratio8_w:.3f}, CPU {ratio8_c:.3f}")
    print(f"  ratio now/previous: wall {ratio_w:.3f}, CPU {ratio_c:.3f}")
    if "matplotlib" in med:
        print(f"  ratio now/matplotlib: wall {med['now'][0] / med['matplotlib'][0]:.3f}, "
              f"CPU {med['now'][1] / med['matplotlib'][1]:.3f}")
    print(f"  drawing alone (our process, no ffmpeg): {draw_ms:.2f} ms CPU/frame, through ImageDraw "
          f"(previous) {old_draw_ms:.2f}")
    print("  ffmpeg alone on the same frames from a file, CPU ms/frame (best of reps):")
    for k, v in parts.items():
        print(f"    {k:44s} {v:6.3f}")
    print("  picture: PSNR (Y, Cb, Cr) of the decoded mp4 against the drawn frames: "
          + ", ".join(f"{k} {v:.2f} dB" for k, v in psnr.items()))
    print(f"  target <= 1 ms/frame wall: {'met' if med['now'][0] <= 1.0 else 'not met'} (wall {med['now'][0]:.2f} ms)")
    rows = [
        {"name": "mp4 preview, wall per frame", "value": round(med["now"][0], 2), "unit": "ms", "target": "<= 1",
         "met": med["now"][0] <= 1.0, "note": f"CPU {med['now'][1]:.2f} ms incl. ffmpeg"},
        {"name": "mp4 preview, wall per frame, ffmpeg started beside the synthesis (t2b synth, batch)",
         "value": round(med["now, beside"][0], 2), "unit": "ms", "target": "<= 1", "met": med["now, beside"][0] <= 1.0,
         "note": "its start-up before the clock"},
        {"name": "mp4 preview, drawing CPU per frame (our process)", "value": round(draw_ms, 2), "unit": "ms",
         "target": "<= 1", "met": draw_ms <= 1.0, "note": "ffmpeg encodes in its own process"},
        {"name": "mp4 preview / session 8's encoding (CRF 23, AAC)", "value": round(ratio8_w, 3), "unit": "x",
         "target": "", "met": None, "note": f"CPU ratio {ratio8_c:.3f}; PSNR {psnr['now']:.2f} vs "
         f"{psnr['session 8']:.2f} dB"},
        {"name": "mp4 preview / previous (session 5) render", "value": round(ratio_w, 3), "unit": "x",
         "target": "", "met": None, "note": f"CPU ratio {ratio_c:.3f}"},
    ]
    if "matplotlib" in med:
        rows.append({"name": "mp4 preview / former matplotlib render",
                     "value": round(med["now"][0] / med["matplotlib"][0], 3), "unit": "x", "target": "", "met": None,
                     "note": f"CPU ratio {med['now'][1] / med['matplotlib'][1]:.3f}"})
    summary(rows)


if __name__ == "__main__":
    main()
