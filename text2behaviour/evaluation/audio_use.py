"""How does a gesture model use its speech control? Diagnostics for issue 30: sample with the
control features replaced (zeroed, digital silence, shuffled in time, another recording's, the audio
shifted by k frames) and the teacher-forced likelihood of a motion under such features. The timing
statistics that judge the results are model-independent (evaluation/speech_timing.py).

- `control_features(g, wav, sr, n, delay)`: (n, C) normalised features as GestureModel.sample
  computes them; delay k > 0 is the audio k motion frames later (speech_features' offset_s);
- `replace_features(kind, real, g, other, seed)`: "real", "zero" (the training mean), "silence",
  "shuffled" (the frames in a random order), "other" (another recording's, cut or repeated);
- `sample_with(g, wav, sr, feats, ...)`: GestureModel.sample with its control windows built from
  `feats` (same latents for the same seed, so two feature sets compare sample for sample);
- `best_lag(a, b, max_lag)`: the lag L maximising corr(a[t + L], b[t]);
- `audio_effects(g, recordings)`: what replacing or shifting the features does to the timing of
  the sampled motion, paired sample for sample (same latents), beside a noise floor of two latent
  sets of the real features (tests/unit/test_gesture_audio_use.py, benchmarks/gesture_audio_use.py);
- `teacher_forced_nll(g, bvh, feats)`: NLL per frame and dimension of the motion, the flow run
  over `window`-frame windows from a zero state as in training, style inputs from the motion.
"""

from __future__ import annotations

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.evaluation.speech_timing import lagged_correlation, timing_stats
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.control import context_windows, silence_features, speech_features

__all__ = ["KINDS", "control_features", "replace_features", "sample_with", "best_lag", "audio_effects",
           "teacher_forced_nll"]

KINDS = ("real", "zero", "silence", "shuffled", "other")


def control_features(g, wav: np.ndarray, sr: int, n: int, delay: int = 0) -> np.ndarray:
    """(n, C) float32 normalised control features of `wav` at g's frame times; delay k > 0: the
    audio k frames later (frame t gets what frame t - k had), k < 0 earlier."""
    f = speech_features(wav, sr, g.fps, g.control_cfg, n_frames=n, offset_s=-delay / g.fps)
    return g.control_stats.normalize(f).astype(np.float32)


def silence_row(g) -> np.ndarray:
    """(C,) normalised features of digital silence (what pads the windows beyond the audio)."""
    return g.control_stats.normalize(silence_features(g.control_cfg)).astype(np.float32)


def replace_features(kind: str, real: np.ndarray, g=None, other: np.ndarray | None = None,
                     seed: int = 0) -> np.ndarray:
    """`real` (n, C) normalised features replaced as `kind` says (module docstring)."""
    if kind == "real":
        return real
    if kind == "zero":
        return np.zeros_like(real)
    if kind == "silence":
        return np.broadcast_to(silence_row(g), real.shape).copy()
    if kind == "shuffled":
        return real[np.random.default_rng(seed).permutation(len(real))]
    if kind == "other":
        if other is None:
            raise InputError("'other' features need another recording's features")
        return np.resize(other, real.shape).astype(np.float32)
    raise InputError(f"unknown feature replacement {kind!r}; use one of {', '.join(KINDS)}")


def sample_with(g, wav: np.ndarray, sr: int, feats: np.ndarray, n_samples: int = 1, seed: int = 0,
                **kw) -> np.ndarray:
    """g.sample(wav, sr, ...) with its control windows made from `feats` (n, C) normalised
    (padded with silence as usual); the latents depend on the seed alone."""
    c = g.model.cfg
    pad = silence_row(g)
    orig = g.control_windows
    g.control_windows = lambda w, s, n: context_windows(feats[:n], c.control_past, c.control_future, pad)
    try:
        return g.sample(wav, sr, seed=seed, n_samples=n_samples, **kw)
    finally:
        g.control_windows = orig


def best_lag(a: np.ndarray, b: np.ndarray, max_lag: int, min_len: int = 20) -> int:
    """The lag L in -max_lag .. max_lag (frames) maximising corr(a[t + L], b[t]) (0 when none is defined)."""
    lags = np.arange(-max_lag, max_lag + 1)
    r = lagged_correlation(a, b, lags, min_len=min_len)
    return int(lags[np.nanargmax(r)]) if np.isfinite(r).any() else 0


def _paired_t(d: np.ndarray) -> float:
    """t statistic of the mean of paired differences (0 when they are all equal)."""
    d = np.asarray(d, np.float64)
    sd = d.std(ddof=1) if len(d) > 1 else 0.0
    return float(d.mean() / (sd / np.sqrt(len(d)))) if sd > 0 else 0.0


def audio_effects(g, recordings: list[tuple[np.ndarray, int]], n_samples: int = 8, shift: int = 10,
                  seeds: tuple[int, int] = (0, 100), kinds: tuple[str, ...] = ("zero", "shuffled", "other"),
                  **sample_kw) -> dict:
    """Sample every recording (wav, sr) with its real features (latent sets seeds[0] and seeds[1]),
    with each of `kinds` and with the audio delayed by `shift` frames (latent set seeds[0]); timing
    statistics against the real audio (speech_timing.timing_stats). Returns

    - r0_real: mean correlation of 1 s loudness and 1 s hand speed at lag 0 with the real features;
    - kinds[k]: dr0 (mean over recordings x samples of r0(real) - r0(k), same latents), t (its paired
      t statistic) and rms (mean RMS difference of the 1 s hand-speed curves, cm/s);
    - floor: the same for the real features under latent set seeds[1] against seeds[0];
    - shift_lag: median best-aligning lag (frames) of the delayed audio's hand-speed curve against the
      real one's (same latents): `shift` for motion timed by the audio, 0 for motion timed by its latents.
    """
    def run(wav, sr, feats, seed):
        return [timing_stats(g.to_bvh(x), wav, sr)
                for x in sample_with(g, wav, sr, feats, n_samples, seed=seed, **sample_kw)]

    feats = [control_features(g, w, sr, int(round(len(w) / sr * g.fps))) for w, sr in recordings]
    rows: dict[str, list] = {}
    for i, (w, sr) in enumerate(recordings):
        real = feats[i]
        rows.setdefault("real", []).extend(run(w, sr, real, seeds[0]))
        rows.setdefault("floor", []).extend(run(w, sr, real, seeds[1]))
        for k in kinds:
            f = replace_features(k, real, g, feats[(i + 1) % len(feats)], seed=i)
            rows.setdefault(k, []).extend(run(w, sr, f, seeds[0]))
        rows.setdefault("shift", []).extend(run(w, sr, control_features(g, w, sr, len(real), shift), seeds[0]))
    base = rows["real"]
    out: dict = {"r0_real": float(np.nanmean([r["r0"] for r in base])), "n": len(base)}
    for k in (*kinds, "floor"):
        d = np.array([a["r0"] - b["r0"] for a, b in zip(base, rows[k], strict=True)])
        d = d[np.isfinite(d)]
        rms = [np.sqrt(np.mean((a["speed"] - b["speed"]) ** 2)) for a, b in zip(base, rows[k], strict=True)]
        out[k] = {"dr0": float(d.mean()), "t": _paired_t(d), "rms": float(np.mean(rms))}
    out["shift_lag"] = float(np.median([best_lag(b["speed"], a["speed"], 2 * shift)
                                        for a, b in zip(base, rows["shift"], strict=True)]))
    return out


def teacher_forced_nll(g, bvh: BVH, feats: np.ndarray, window: int = 60, zero_prev: bool = False) -> float:
    """Mean NLL (nats per frame and dimension) of `bvh` given control `feats` (n, C) normalised,
    over its full `window`-frame windows (the last partial one too when the clip is shorter), each
    from a zero recurrent state with the real previous poses (zero before the clip; all zero with
    `zero_prev`) as training sees them. `g` must run the torch engine."""
    import torch

    from text2behaviour.gesture.style import StyleConfig, style_features, style_to_input

    if g.engine != "torch":
        raise InputError("teacher_forced_nll needs GestureModel.from_artifact(..., engine='torch')")
    flow, c = g.model, g.model.cfg
    x = g.pose_stats.normalize(g.representation.encode(bvh)).astype(np.float32)
    n = len(x)
    if len(feats) < n:
        raise InputError(f"{len(feats)} feature frames for a {n}-frame motion")
    ms = g.meta["style"]
    if g.style_names:
        scfg = StyleConfig(names=list(g.style_names), window_s=ms["window_s"], left_hand=ms.get("left_hand", ""),
                           right_hand=ms.get("right_hand", ""))
        st = style_features(bvh, scfg)
        q = np.stack([g.quantiles.to_quantile(nm, st[:, j]) for j, nm in enumerate(g.style_names)], -1)
        style = style_to_input(q).astype(np.float32)
    else:
        style = np.zeros((n, 0), np.float32)
    hist = np.concatenate([np.zeros((c.prev_poses, c.pose_dim), np.float32), x])
    prev = np.stack([hist[t: t + c.prev_poses] for t in range(n)])
    if zero_prev:
        prev = np.zeros_like(prev)
    win = context_windows(np.ascontiguousarray(feats[:n]), c.control_past, c.control_future, silence_row(g))
    starts = list(range(0, n - window + 1, window)) or [0]
    out = []
    with torch.no_grad():
        for s in starts:
            sl = slice(s, min(n, s + window))
            t = [torch.from_numpy(np.ascontiguousarray(a[sl]))[None] for a in (x, prev, win, style)]
            cond = flow.condition(t[1], t[2], t[3] if c.style_dim else None)
            out.append(float(flow.nll(t[0], cond)))
    return float(np.mean(out))
