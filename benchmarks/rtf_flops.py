"""Warm end-to-end real-time factor without video on one thread, and each stage's time against
its FLOP bound, measured in one run.

    .venv/bin/python benchmarks/rtf_flops.py [--reps 3] [--threads 1] [--models DIR] [--compare-torch]

Stages: tts (frontend + acoustic model + the artifact's mel refiner, if any), vocoder
(Griffin-Lim: mel inversion + phase retrieval), gesture (control features + MoGlow sampling),
timed as the default Synthesizer runs them (the numpy engines); --compare-torch also times the
torch engines (TTS.from_artifact and GestureModel.from_artifact with engine="torch", Griffin-Lim
on torch tensors), interleaved, and prints the ratio. FLOPs: torch's FlopCounterMode on the
torch engines (the same arithmetic) for the matrix products of the models and the mel inversion,
plus counted-by-hand terms for what it does not see (the mel refiner, numpy in both engines;
LSTM layers: 8 H (I + H) per step and direction; Griffin-Lim's FFTs at 2.5 N log2 N per real
transform of N points, and its per-bin elementwise work; the control features' FFTs). The bound
of a stage is FLOPs / peak, where peak is this process's measured single-thread float32
matrix-product rate (the CPU's practical limit, taken in the same run so that machine load
affects both).

A second bound sets the same FLOPs against the rate this CPU reaches for the shapes the stage
runs (benchmarks/_kernel_rates.py): MoGlow's batch-1 matrix-vector products over its own
weights (memory-bound: ~10 MB of weights for ~5 MFLOP per frame), and Griffin-Lim's 1024-point
FFTs; the rest of each stage's FLOPs stays at the matmul peak. Both ratios are printed; the
"kernels" one is the issue's "no stage more than 10x its FLOP bound" as its brief defines it
(the real per-frame FLOPs at the achieved rate for those shapes). Targets (issue 16): warm RTF
<= 0.05, no stage > 10x its bound.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import PARAGRAPH_600, SENTENCE, machine, median, summary  # noqa: E402
from _kernel_rates import fft_rate, gesture_gemv_rate  # noqa: E402


def peak_flops(torch, n: int = 512, seconds: float = 1.0) -> tuple[float, float]:
    """Single-thread float32 matmul rate: (per wall second, per CPU second)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    reps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.process_time() - c0 < seconds:
        a @ b
        reps += 1
    return 2 * n**3 * reps / (time.perf_counter() - t0), 2 * n**3 * reps / (time.process_time() - c0)


def lstm_flops(torch, model, fn):
    """Run fn() under FlopCounterMode, adding the LSTM layers' FLOPs it cannot see."""
    from torch.utils.flop_counter import FlopCounterMode

    extra = [0]

    def hook(mod, inp, out):
        x = inp[0]
        if isinstance(x, torch.nn.utils.rnn.PackedSequence):
            steps_x_batch = x.data.shape[0]  # the sum of the sequence lengths
        else:
            steps_x_batch = x.shape[0] * x.shape[1]
        dirs = 2 if mod.bidirectional else 1
        size_in = mod.input_size
        for _ in range(mod.num_layers):
            extra[0] += dirs * steps_x_batch * 8 * mod.hidden_size * (size_in + mod.hidden_size)
            size_in = mod.hidden_size * dirs

    hooks = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, torch.nn.LSTM)]
    try:
        with FlopCounterMode(display=False) as fc:
            out = fn()
    finally:
        for h in hooks:
            h.remove()
    return fc.get_total_flops() + extra[0], out


def refiner_flops(cfg, frames: int) -> float:
    """The mel refiner's (tts/refiner.py; numpy in both engines, so FlopCounterMode does not see it)
    matrix products: per frame and Euler step the input 1x1 conv over [x, c], each block's kernel-3
    conv to 2C and 1x1 conv back, the output 1x1 conv."""
    n, ch = cfg.n_mels, cfg.channels
    macs = 2 * n * ch + cfg.blocks * (3 * ch * 2 * ch + ch * ch) + ch * n
    return 2.0 * macs * frames * cfg.steps


def griffin_lim_flops(frames: int, n_fft: int, n_iter: int, context_overhead: float) -> tuple[float, float]:
    """(all, FFT part). Per frame and iteration: one irfft + one rfft of n_fft points, window
    products and overlap-add (3 n_fft), and per bin the phase (|z|, divide: 5), magnitude
    product (2) and momentum (6); one more irfft at the end. Blocks recompute their context."""
    fft = 2.5 * n_fft * math.log2(n_fft)
    bins = n_fft // 2 + 1
    per_iter = 2 * fft + 3 * n_fft + 13 * bins
    n = frames * context_overhead
    return n * (n_iter * per_iter + fft + 3 * n_fft + 7 * bins), n * (2 * n_iter + 1) * fft


def _engines(s, compare: bool) -> dict:
    """{engine: (tts, gesture model, vocode(mel) -> wav)}: the default (numpy) and, if asked, torch."""
    import numpy as np
    import torch

    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.tts.inference import TTS

    def vocode_torch(mel):
        with torch.no_grad():
            return s.vocoder(torch.from_numpy(np.ascontiguousarray(mel))[None])[0].numpy()

    out = {s.tts.engine: (s.tts, s.gesture_model, s.vocoder.vocode_numpy)}
    if compare or s.tts.engine != "torch":  # the torch engines also count the FLOPs
        out["torch"] = (TTS.from_artifact(s.tts.path, engine="torch"),
                        GestureModel.from_artifact(s.gesture_model.path, engine="torch"), vocode_torch)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--models", default=None)
    ap.add_argument("--compare-torch", action="store_true", help="also time the torch engines, interleaved")
    a = ap.parse_args()
    from text2behaviour.pipeline.threads import use_threads

    use_threads(a.threads)  # before numpy loads its BLAS: its pool reads OMP_NUM_THREADS once, then
    import numpy as np  # (imported after use_threads, the BLAS ran 2 threads and the CPU time doubled)
    import torch

    from text2behaviour.core.spectral import block_context
    from text2behaviour.pipeline.synthesizer import Synthesizer

    torch.set_num_threads(a.threads)
    s = Synthesizer.load(a.models)
    voc = s.vocoder
    engines = _engines(s, a.compare_torch)
    timed = list(engines) if a.compare_torch else [s.tts.engine]
    for name in timed:  # warm up
        tts, g, vocode = engines[name]
        g.sample(vocode(tts.synthesize("Warm up.").mel), voc.sample_rate)
    texts = {"sentence": SENTENCE, "paragraph": PARAGRAPH_600}
    stages = ("tts", "vocoder", "gesture")
    times = {(e, k): {st: [] for st in stages} for e in timed for k in texts}
    cpus = {(e, k): {st: [] for st in stages} for e in timed for k in texts}
    audio, frames_of = {}, {}
    for _ in range(a.reps):  # interleaved: every engine, text and stage once per repetition
        for name in timed:
            tts, g, vocode = engines[name]
            for k, text in texts.items():
                clock = [(time.perf_counter(), time.process_time())]
                out = tts.synthesize(text)
                clock.append((time.perf_counter(), time.process_time()))
                wav = vocode(out.mel)
                clock.append((time.perf_counter(), time.process_time()))
                g.sample(wav, voc.sample_rate)
                clock.append((time.perf_counter(), time.process_time()))
                for i, st in enumerate(stages):
                    times[name, k][st].append(clock[i + 1][0] - clock[i][0])
                    cpus[name, k][st].append(clock[i + 1][1] - clock[i][1])
                audio[k], frames_of[k] = len(wav) / voc.sample_rate, out.mel.shape[1]
    main_engine = timed[0]
    tts_t, g_t, _ = engines["torch"]
    peak_wall, peak = peak_flops(torch)
    gemv_flops, gemv_rate, gemv_lib = gesture_gemv_rate(torch, g_t.model)
    fft_r = fft_rate(torch, voc.melspec.n_fft, voc.config.block + 2 * block_context(voc.melspec, voc.config.n_iter),
                     numpy=main_engine == "numpy")
    print(machine())
    print(f"{a.threads} thread(s), vocoder {voc.name}, engines timed: {', '.join(timed)}; {a.reps} interleaved "
          f"repetitions; peak (float32 matmul, this run): {peak / 1e9:.1f} GFLOP per CPU second "
          f"({peak_wall / 1e9:.1f} per wall second)")
    print(f"kernel rates (this run, per CPU second): MoGlow's batch-1 products {gemv_rate / 1e9:.2f} GFLOP/s "
          f"({gemv_lib}; {gemv_flops / 1e6:.2f} MFLOP per frame), 1024-point FFT pair {fft_r / 1e9:.2f} GFLOP/s "
          f"({main_engine})")
    print("CPU = this process's CPU seconds (steady on a shared machine); bound = FLOPs at the CPU-second peak, "
          "kernels = the same FLOPs at the kernels' rates")
    rows = []
    for k, text in texts.items():
        mel_t = frames_of[k]
        with torch.no_grad():
            f_tts, out = lstm_flops(torch, tts_t.model, lambda text=text: tts_t.synthesize(text))
            if tts_t.refiner is not None:
                f_tts += refiner_flops(tts_t.refiner.cfg, out.mel.shape[1])
            mel = torch.from_numpy(np.ascontiguousarray(out.mel))[None]
            f_inv, mag = lstm_flops(torch, tts_t.model, lambda mel=mel: voc.magnitude(mel))
            cfg = voc.config
            t = mel.shape[-1]
            blocks = max(1, math.ceil(t / cfg.block))
            covered = sum(min(t, (b + 1) * cfg.block + block_context(voc.melspec, cfg.n_iter))
                          - max(0, b * cfg.block - block_context(voc.melspec, cfg.n_iter)) for b in range(blocks))
            f_gl, f_fft = griffin_lim_flops(t, voc.melspec.n_fft, cfg.n_iter, covered / t)
            f_voc = f_inv + f_gl
            wav = voc(mel)[0].numpy()
            f_ges, _ = lstm_flops(torch, g_t.model, lambda wav=wav: g_t.sample(wav, voc.sample_rate))
        n_fft = g_t.control_cfg.n_fft
        f_ges += round(audio[k] * g_t.fps) * (2.5 * n_fft * math.log2(n_fft) + 60 * n_fft)
        flops = {"tts": f_tts, "vocoder": f_voc, "gesture": f_ges}
        g_mv = round(audio[k] * g_t.fps) * gemv_flops  # the streamed frames' matrix products
        kernel_s = {"tts": f_tts / peak, "vocoder": f_fft / fft_r + (f_voc - f_fft) / peak,
                    "gesture": g_mv / gemv_rate + max(0.0, f_ges - g_mv) / peak}
        meas = {st: median(v) for st, v in cpus[main_engine, k].items()}
        wall = {st: median(v) for st, v in times[main_engine, k].items()}
        total, total_wall = sum(meas.values()), sum(wall.values())
        print(f"\n{k}: {len(text)} characters, {audio[k]:.1f} s of audio, {mel_t} mel frames ({main_engine} engines)")
        print(f"  {'stage':8s} {'wall s':>8s} {'CPU s':>8s} {'CPU RTF':>8s} {'GFLOP':>8s} {'bound s':>9s} "
              f"{'CPU/bound':>9s} {'kernels s':>9s} {'CPU/kern':>9s}")
        for st in stages:
            bound, kb = flops[st] / peak, kernel_s[st]
            print(f"  {st:8s} {wall[st]:8.3f} {meas[st]:8.3f} {meas[st] / audio[k]:8.4f} {flops[st] / 1e9:8.2f} "
                  f"{bound:9.4f} {meas[st] / bound:9.1f} {kb:9.4f} {meas[st] / kb:9.1f}")
            rows.append({"name": f"{st} CPU time / FLOP bound at its kernels' rates ({k})",
                         "value": round(meas[st] / kb, 1), "unit": "x", "target": "<= 10", "met": meas[st] / kb <= 10,
                         "note": f"{flops[st] / 1e9:.2f} GFLOP; {meas[st] / bound:.1f}x the matmul-peak bound"})
        fbound = sum(flops.values()) / peak
        rtf, rtf_wall = total / audio[k], total_wall / audio[k]
        print(f"  {'total':8s} {total_wall:8.3f} {total:8.3f} {rtf:8.4f} {sum(flops.values()) / 1e9:8.2f} "
              f"{fbound:9.4f} {total / fbound:9.1f}   (RTF bound {fbound / audio[k]:.4f}; wall RTF {rtf_wall:.4f})")
        rows.append({"name": f"warm RTF (CPU time), no video, {a.threads} thread ({k})", "value": round(rtf, 4),
                     "unit": "", "target": "<= 0.05", "met": rtf <= 0.05,
                     "note": f"wall RTF {rtf_wall:.4f}; FLOP bound RTF {fbound / audio[k]:.4f}"})
        for other in timed[1:]:
            o = {st: median(v) for st, v in cpus[other, k].items()}
            ratios = ", ".join(f"{st} {meas[st] / o[st]:.2f}" for st in stages)
            print(f"  {main_engine} / {other} CPU time: {ratios}; total {total / sum(o.values()):.2f} "
                  f"({other} total {sum(o.values()):.3f} s, CPU RTF {sum(o.values()) / audio[k]:.4f})")
            rows.append({"name": f"warm CPU time, {main_engine} / {other} engines ({k})",
                         "value": round(total / sum(o.values()), 2), "unit": "x", "target": "", "met": None,
                         "note": ratios})
    summary(rows)


if __name__ == "__main__":
    main()
