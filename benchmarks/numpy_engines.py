"""Where the numpy engines' time goes, per operation, on the shipped models (docs/performance.md).

    .venv/bin/python benchmarks/numpy_engines.py [--reps 9] [--frames 264,2184] [--moglow-only]
        [--moglow-against /path/to/other/text2behaviour/gesture/runtime.py]

Griffin-Lim (core/spectral_numpy.py) on the shipped TTS's mel of the 576-character paragraph,
cut to each --frames length (264: the test sentence's block; 2184: a 2048-frame block with its
context): the tiled loop (griffin_lim_block, a few tile sizes) against the whole-block loop
(_griffin_lim_block_plain, the same operations on whole arrays: bit-identical), interleaved,
min and median CPU time; then the tiled loop's steps timed one by one (ns per frame and
iteration). MoGlow sampling (gesture/runtime.py) on the shipped gesture model: CPU us per
frame of RuntimeSampler.run, and the same frame's matrix products alone (the weights it
reads), both in one process; --moglow-against PATH runs another gesture/runtime.py (e.g. main's)
interleaved with it. One thread; CPU seconds of this process (time.process_time).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import PARAGRAPH_600, machine  # noqa: E402


def _griffin_lim(frames: list[int], reps: int) -> None:
    import numpy as np

    from text2behaviour.core import spectral_numpy as sn
    from text2behaviour.pipeline.synthesizer import Synthesizer

    s = Synthesizer.load(None)
    spec, cfg = s.vocoder.melspec, s.vocoder.config
    mag_all = sn.mel_to_linear(s.tts.synthesize(PARAGRAPH_600).mel, spec, cfg.inversion, cfg.nnls_iters)
    for t in frames:
        mag = mag_all[:t]
        f = mag.shape[1]
        ang = sn.torch_uniform(0, f * t).reshape(f, t).T * np.float32(2 * np.pi)
        c0 = np.ascontiguousarray(np.cos(ang) + 1j * np.sin(ang), dtype=np.complex64)
        runs = {"whole-block": lambda m=mag, c0=c0: sn._griffin_lim_block_plain(m, c0, spec, cfg.n_iter, cfg.momentum)}
        for ch in (64, 128, sn.CHUNK, 384):
            runs[f"tiles~{ch}"] = lambda ch=ch, m=mag, c0=c0: sn.griffin_lim_block(m, c0, spec, cfg.n_iter,
                                                                                   cfg.momentum, chunk=ch)
        want = runs["whole-block"]()
        same = all(np.array_equal(fn(), want) for fn in runs.values())
        cpu = {k: [] for k in runs}
        for r in range(reps):
            for k, fn in (runs.items() if r % 2 else list(runs.items())[::-1]):
                c = time.process_time()
                fn()
                cpu[k].append(time.process_time() - c)
        base_min, base_med = min(cpu["whole-block"]), float(np.median(cpu["whole-block"]))
        print(f"Griffin-Lim, {t} frames, {cfg.n_iter} iterations (bit-identical: {same}); CPU ms min / median "
              "(ratio to the whole-block loop):")
        print("  " + "; ".join(f"{k} {min(v) * 1e3:.0f} / {np.median(v) * 1e3:.0f} ({min(v) / base_min:.2f} / "
                               f"{np.median(v) / base_med:.2f})" for k, v in cpu.items()))
        print("  steps, ns per frame and iteration: " + _gl_steps(sn, mag, c0, spec, cfg.momentum, reps))


def _gl_steps(sn, mag, cur, spec, momentum: float, reps: int) -> str:
    """The tiled loop's operations, one timer each (the loop of griffin_lim_block, unrolled)."""
    import numpy as np

    t, f = mag.shape
    hop, n_fft, pad = spec.hop_length, spec.n_fft, spec.pad
    r = n_fft // hop
    c = max(r, -(-t // max(1, round(t / sn.CHUNK))))
    env, win = sn.window_envelope(spec, t), sn.window(spec)
    buf = np.zeros(t * hop + 2 * pad, np.float32)
    hops, analysis = buf.reshape(t + r - 1, hop), np.lib.stride_tricks.sliding_window_view(buf, n_fft)[::hop]
    fr = np.zeros((c + r - 1, n_fft), np.float32)
    parts = fr.reshape(c + r - 1, r, hop)
    scale, proj = np.empty((c, f), np.float32), np.empty((c, f), np.complex64)
    cur, other, m = cur.copy(), cur.copy(), np.float32(momentum)
    acc: dict[str, int] = {}

    def timed(name, fn, *a, **k):
        t0 = time.perf_counter_ns()
        fn(*a, **k)
        acc[name] = acc.get(name, 0) + time.perf_counter_ns() - t0

    for _ in range(reps):
        for a in range(0, t, c):
            n = min(c, t - a)
            s, z = scale[:n], cur[a : a + n]
            timed("|c|", np.abs, z, out=s)
            timed("+tiny", np.add, s, sn._TINY, out=s)
            timed("mag/", np.divide, mag[a : a + n], s, out=s)
            timed("c*scale", np.multiply, z, s, out=proj[:n])
            w = fr[r - 1 : r - 1 + n]
            timed("irfft", np.fft.irfft, proj[:n], n=n_fft, axis=-1, out=w)
            timed("window", np.multiply, w, win, out=w)
            out = hops[a : a + n]
            timed("overlap-add", np.add, parts[r - 1 : r - 1 + n, 0], parts[r - 2 : r - 2 + n, 1], out=out)
            for i in range(2, r):
                timed("overlap-add", np.add, out, parts[r - 1 - i : r - 1 - i + n, i], out=out)
            lo, hi = max(a * hop, pad), min((a + n) * hop, pad + t * hop)
            timed("/envelope", np.divide, buf[lo:hi], env[lo - pad : hi - pad], out=buf[lo:hi])
            timed("other", np.copyto, fr[: r - 1], fr[n : n + r - 1])
        for a in range(0, t, c):
            n = min(c, t - a)
            w, e, p = fr[:n], cur[a : a + n], other[a : a + n]
            timed("framing*window", np.multiply, analysis[a : a + n], win, out=w)
            timed("rfft", np.fft.rfft, w, axis=-1, norm="forward", out=e)
            timed("momentum", np.subtract, e, p, out=p)
            timed("momentum", np.multiply, p, m, out=p)
            timed("momentum", np.add, p, e, out=p)
        cur, other = other, cur
    per = {k: v / reps / t for k, v in acc.items()}
    return ", ".join(f"{k} {v:.0f}" for k, v in per.items()) + f"; total {sum(per.values()):.0f}"


def _gesture(reps: int, against: str | None, samples: int = 1, frames: int = 400) -> None:
    import importlib.util

    import numpy as np

    from text2behaviour.core.artifacts import load_artifact
    from text2behaviour.core.model_lookup import SHIPPED_MODELS
    from text2behaviour.gesture.inference import GestureModel, latents

    path = SHIPPED_MODELS / "gesture-demo.safetensors"
    rt = GestureModel.from_artifact(path).model
    c = rt.cfg
    rng = np.random.default_rng(1)
    z = latents(c, frames, samples, 1.0, 3)
    ctrl = rng.standard_normal((frames, c.control_window, c.control_dim)).astype(np.float32)
    style = rng.random((frames, c.style_dim)).astype(np.float32) if c.style_dim else None
    row = lambda n: rng.standard_normal((1, n)).astype(np.float32)  # noqa: E731
    e, prev, h1, z1, x1 = row(c.cond_embed), row(rt.pd), row(c.hidden + 1), row(rt.d1 + 1), row(c.pose_dim + 1)
    hs = rng.standard_normal((c.n_steps, 1, 1, c.hidden + 1)).astype(np.float32)
    w_z = rt.sampler(1).w_z[:, 0]

    def products():  # one frame's, as RuntimeSampler.run makes them for one sample
        np.dot(prev, rt.emb_prev)
        np.dot(e, rt.gi_dyn)
        np.matmul(hs, rt.w_hh[:, None])
        for i in range(c.n_steps):
            np.dot(z1, w_z[i])
            np.dot(h1, rt.w_out[i])
            np.dot(x1, rt.mix[i])

    engines = {"this": rt}
    if against:  # another gesture/runtime.py (e.g. main's), interleaved with this one in the same process
        spec = importlib.util.spec_from_file_location("other_runtime", against)
        other = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(other)
        engines["other"] = other.MoGlowRuntime.from_artifact(load_artifact(path, "gesture", numpy=True), c)
    n_prod = 50
    run, prod = {k: [] for k in engines}, []
    for r in range(reps):
        for k, eng in (engines.items() if r % 2 else list(engines.items())[::-1]):
            t0 = time.process_time()
            eng.sampler(samples).run(z, ctrl, style)
            run[k].append((time.process_time() - t0) / frames)
        t0 = time.process_time()
        for _ in range(n_prod):
            products()
        prod.append((time.process_time() - t0) / n_prod)
    mb = (rt.emb_prev.nbytes + rt.gi_dyn.nbytes + rt.w_hh.nbytes + w_z.nbytes + rt.w_out.nbytes + rt.mix.nbytes) / 1e6
    mine = run["this"]
    print(f"MoGlow numpy sampling, {frames} frames, {samples} sample(s): CPU us per frame min / median "
          f"{min(mine) * 1e6:.0f} / {np.median(mine) * 1e6:.0f}; its matrix products alone ({mb:.1f} MB of weights) "
          f"{min(prod) * 1e6:.0f} / {np.median(prod) * 1e6:.0f} (one sample's)")
    if against:
        theirs = run["other"]
        rounds = np.median([a / b for a, b in zip(mine, theirs, strict=True)])
        print(f"  {against} interleaved: {min(theirs) * 1e6:.0f} / {np.median(theirs) * 1e6:.0f}; this / that: "
              f"min {min(mine) / min(theirs):.3f}, median {np.median(mine) / np.median(theirs):.3f}, "
              f"median of the {reps} rounds' ratios {rounds:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--frames", default="264,2184", help="Griffin-Lim block lengths (mel frames)")
    ap.add_argument("--moglow-against", metavar="RUNTIME_PY", help="another gesture/runtime.py to interleave with")
    ap.add_argument("--moglow-only", action="store_true", help="skip Griffin-Lim")
    ap.add_argument("--moglow-samples", type=int, default=1, help="samples drawn together")
    a = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    print(machine())
    if not a.moglow_only:
        _griffin_lim([int(x) for x in a.frames.split(",")], a.reps)
    _gesture(a.reps, a.moglow_against, a.moglow_samples)


if __name__ == "__main__":
    main()
