"""What this CPU reaches on the shapes the models actually run, for rtf_flops.py's second bound.

The matmul peak (a 512 x 512 product, rtf_flops.peak_flops) is the CPU's arithmetic limit, but
MoGlow streams one frame at a time: its products are matrix-vector ones (batch 1) over ~10 MB
of weights per frame, which no CPU runs at the matmul peak (each weight is loaded once per
frame and used for 2 FLOPs: the memory system is the limit). Griffin-Lim's work is 1024-point
real FFTs. These functions time exactly those kernels, outside the models, so a stage's time
can also be set against the FLOPs it must do at the rate the kernels reach for its shapes:

- gesture_gemv_rate: the model's own matrices (condition embedding; per flow step the GRU's
  input and hidden matrices, the coupling's output layer and the inverse 1x1), times one row,
  in the order a frame uses them, so the weights come from wherever the real loop finds them.
  The faster of torch's addmm (what the model runs) and numpy's matmul (OpenBLAS) counts.
- fft_rate: torch.fft.rfft + irfft on a Griffin-Lim block of 1024-point frames, or (numpy=True)
  numpy's pair as core/spectral_numpy.py calls it (rfft with norm="forward", irfft).
"""

from __future__ import annotations

import math
import time


def _rate(fn, flops: float, seconds: float) -> float:
    fn()
    reps, c0 = 0, time.process_time()
    while time.process_time() - c0 < seconds:
        fn()
        reps += 1
    return flops * reps / (time.process_time() - c0)


def moglow_matrices(model) -> list:
    """(weight (out, in), bias or None) of every matrix one streamed frame multiplies, in order."""
    mats = []
    emb = model.embed
    if hasattr(emb, "__getitem__"):
        mats.append((emb[0].weight, emb[0].bias))
    for step in reversed(model.steps):
        r = step.coupling.rnn
        for layer in range(r.num_layers):
            mats.append((getattr(r, f"weight_ih_l{layer}"), getattr(r, f"bias_ih_l{layer}")))
            mats.append((getattr(r, f"weight_hh_l{layer}"), getattr(r, f"bias_hh_l{layer}")))
        mats.append((step.coupling.out.weight, step.coupling.out.bias))
        mats.append((step.invconv.weight(), None))
    return mats


def gesture_gemv_rate(torch, model, seconds: float = 1.0) -> tuple[float, float, str]:
    """(FLOPs of one frame's matrix products, best rate in FLOP per CPU second, which library)."""
    with torch.no_grad():
        mats = [(w.detach().float().contiguous(), None if b is None else b.detach().float()) for w, b in
                moglow_matrices(model)]
    xs = [torch.randn(1, w.shape[1]) for w, _ in mats]
    flops = float(sum(2 * w.numel() for w, _ in mats))

    def run_torch():
        for (w, b), x in zip(mats, xs, strict=True):
            torch.addmm(b, x, w.t()) if b is not None else x.mm(w.t())

    npm = [(w.numpy(), None if b is None else b.numpy()) for w, b in mats]
    npx = [x.numpy() for x in xs]

    def run_numpy():
        for (w, b), x in zip(npm, npx, strict=True):
            y = x @ w.T
            if b is not None:
                y += b

    rates = {"torch": _rate(run_torch, flops, seconds / 2), "numpy": _rate(run_numpy, flops, seconds / 2)}
    best = max(rates, key=rates.get)
    return flops, rates[best], best


def fft_rate(torch, n_fft: int = 1024, frames: int = 1296, seconds: float = 1.0, numpy: bool = False) -> float:
    """FLOP per CPU second of a real FFT pair (2.5 N log2 N each) on a block of frames."""
    flops = 2 * frames * 2.5 * n_fft * math.log2(n_fft)
    if numpy:
        import numpy as np

        y = np.random.default_rng(0).standard_normal((frames, n_fft)).astype(np.float32)
        return _rate(lambda: np.fft.irfft(np.fft.rfft(y, axis=-1, norm="forward"), n=n_fft, axis=-1), flops, seconds)
    x = torch.randn(1, frames, n_fft)
    return _rate(lambda: torch.fft.irfft(torch.fft.rfft(x, dim=-1), n=n_fft, dim=-1), flops, seconds)
