"""Style adherence of a gesture model on unseen speech, measured independently of the model's
own style code (text2behaviour/evaluation/style_measure.py), against issue 14's targets.

    nice -n 10 .venv/bin/python benchmarks/style_adherence.py \
        --model text2behaviour/assets/models/gesture-demo.safetensors \
        --speech data/demo/speech --ids data/demo/gesture-heldout.txt --train data/demo/gesture [--json out.json]
    ... --temperatures 0.5,0.6,0.7,0.8,1.0     # only the temperature sweep (hand speed, jerk vs training)

Prints, for one temperature (default: the model's default):
1. each control alone at q = 0.1 .. 0.9 (others at the median): Spearman(requested, realised),
   realised mean per q, calibration error = |mean realised quantile - q| (training quantiles);
2. two controls at once (3 x 3 grid): Spearman of each;
3. a step change of one control (0.1 -> 0.9 and back) in the middle of ~20 s of speech: the
   time after the step at which the realised curve (4 s centred window) crosses halfway;
4. quality at the extremes: hand jerk and the Hellinger distance of hand-speed histograms to
   the training motion at q = 0.1 / 0.9 as a ratio to the median setting's. Natural motion's
   jerk itself changes with the style (the training motion's fastest windows are about twice as
   jerky as its median ones), so the jerk is also reported style-matched: the generated jerk at
   a setting q divided by the training motion's mean jerk over frames whose realised quantile of
   that control lies within 0.05 of q, as a ratio to the same figure at the median setting
   ("excess jerk": how much jerkier than natural motion of the requested style).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from text2behaviour.core.audio import read_audio, resample  # noqa: E402
from text2behaviour.evaluation import style_measure as sm  # noqa: E402
from text2behaviour.evaluation.gesture_metrics import hellinger  # noqa: E402
from text2behaviour.gesture.bvh import read_bvh  # noqa: E402
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING, DEFAULT_TEMPERATURE  # noqa: E402
from text2behaviour.gesture.inference import GestureModel  # noqa: E402

LEVELS = (0.1, 0.3, 0.5, 0.7, 0.9)
PAIRS = (("height", "speed"), ("speed", "symmetry"), ("radius", "symmetry"), ("height", "radius"))
SPEED_BINS = np.arange(0.0, 400.0, 5.0)  # cm/s


def _print(*a, **k) -> None:
    print(*a, **k, flush=True)


def spearman(x, y) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def hist(speeds: np.ndarray) -> np.ndarray:
    h, _ = np.histogram(np.clip(speeds, 0, SPEED_BINS[-1] - 1e-6), bins=SPEED_BINS)
    return h / max(h.sum(), 1)


class Reference:
    """Per-frame style values, hand speeds and jerk of the training motion (a subset of clips)."""

    def __init__(self, folder: Path, limit: int) -> None:
        files = sm.reference_clips(folder, limit)
        vals, spd, jrk, frame_jerk = [], [], [], []
        for p in files:
            b = read_bvh(p)
            pos = b.positions()
            f = sm.measure(pos, b.skeleton.names, b.fps)
            vals.append(f)
            s, j = sm.hand_kinematics(pos, b.skeleton.names, b.fps)
            spd.append(s.ravel())
            jrk.append(j.ravel())
            frame_jerk.append((f[1:-2], j.mean(1)))  # jerk of frames t..t+3 beside the style at t+1..t+2
        self.q = sm.Quantiles(np.concatenate(vals))
        self.speed, self.jerk = np.concatenate(spd), np.concatenate(jrk)
        self.hist = hist(self.speed)
        self.clips = len(files)
        fv = np.concatenate([v for v, _ in frame_jerk])
        self._frame_jerk = np.concatenate([j for _, j in frame_jerk])
        self._frame_q = np.stack([self.q.to_quantile(ci, fv[:, ci]) for ci in range(fv.shape[1])], 1)

    def jerk_at(self, ci: int, q: float, half_width: float = 0.05) -> float:
        """Mean hand jerk of the training frames whose quantile of control ci is within half_width of q."""
        m = np.abs(self._frame_q[:, ci] - q) <= half_width
        return float(self._frame_jerk[m].mean())


def realise(g: GestureModel, m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    b = g.to_bvh(m)
    pos = b.positions()
    s, j = sm.hand_kinematics(pos, b.skeleton.names, b.fps)
    return sm.measure(pos, b.skeleton.names, b.fps), s.ravel(), j.ravel()


def run_alone(g, wavs, ref, kw, n_samples):
    rows = {}
    for ci, name in enumerate(sm.NAMES):
        req, real_q, real_v, qual = [], [], [], {}
        for q in LEVELS:
            spd, jrk = [], []
            for k, (wav, sr) in enumerate(wavs):
                ms = g.sample(wav, sr, style={name: q}, seed=100 * k, n_samples=n_samples, **kw)
                for m in ms:
                    f, s, j = realise(g, m)
                    req.append(q)
                    real_v.append(f[:, ci].mean())
                    real_q.append(float(np.mean(ref.q.to_quantile(ci, f[:, ci]))))
                    spd.append(s)
                    jrk.append(j)
            spd, jrk = np.concatenate(spd), np.concatenate(jrk)
            qual[q] = {"jerk": float(jrk.mean()), "hellinger": hellinger(hist(spd), ref.hist),
                       "hand_speed": float(spd.mean()), "training_jerk": ref.jerk_at(ci, q)}
            qual[q]["excess_jerk"] = qual[q]["jerk"] / qual[q]["training_jerk"]
        req, real_q, real_v = map(np.asarray, (req, real_q, real_v))
        means = {q: float(real_v[req == q].mean()) for q in LEVELS}
        mq = {q: float(real_q[req == q].mean()) for q in LEVELS}
        med = qual[0.5]
        rows[name] = {"spearman": spearman(req, real_v), "mean": means, "mean_quantile": mq,
                      "calibration_error": max(abs(mq[q] - q) for q in LEVELS), "quality": qual,
                      "jerk_ratio": max(qual[q]["jerk"] / med["jerk"] for q in (0.1, 0.9)),
                      "matched_jerk_ratio": max(qual[q]["excess_jerk"] / med["excess_jerk"] for q in (0.1, 0.9)),
                      "hellinger_ratio": max(qual[q]["hellinger"] / max(med["hellinger"], 1e-9) for q in (0.1, 0.9))}
    return rows


def run_pairs(g, wavs, kw, n_samples):
    out = {}
    for a, b in PAIRS:
        ia, ib = sm.NAMES.index(a), sm.NAMES.index(b)
        ra, rb, va, vb = [], [], [], []
        for qa in (0.1, 0.5, 0.9):
            for qb in (0.1, 0.5, 0.9):
                for k, (wav, sr) in enumerate(wavs):
                    for m in g.sample(wav, sr, style={a: qa, b: qb}, seed=100 * k + 7,
                                      n_samples=n_samples, **kw):
                        f = realise(g, m)[0]
                        ra.append(qa)
                        rb.append(qb)
                        va.append(f[:, ia].mean())
                        vb.append(f[:, ib].mean())
        out[f"{a}+{b}"] = {a: spearman(ra, va), b: spearman(rb, vb)}
    return out


def _crossing(f: np.ndarray, t0: int, w: int, fps: float) -> tuple[float, float]:
    """(following time in s, realised change): when f crosses halfway between its means 2-6 s
    before and after frame t0."""
    before, after = f[max(0, t0 - 3 * w): t0 - w].mean(), f[t0 + w: t0 + 3 * w].mean()
    mid, sgn = 0.5 * (before + after), np.sign(after - before)
    cross = np.flatnonzero(sgn * (f[t0 - w:] - mid) > 0)
    return ((cross[0] - w) / fps if cross.size and sgn != 0 else float("inf")), float(after - before)


def run_steps(g, long_wav, sr, ref, kw, n_samples):
    """Each control stepped 0.1 -> 0.9 and 0.9 -> 0.1 in the middle. The speech differs on the two
    sides of the step and moves the realised value by itself, the same way for both directions,
    so the change is also given relative to a run with the control held at 0.5 (same seeds):
    `corrected` = step run minus that baseline."""
    n = int(round(len(long_wav) / sr * g.fps))
    t0, w = n // 2, int(2 * g.fps)
    out = {}
    for ci, name in enumerate(sm.NAMES):
        def realised_q(curve, name=name, ci=ci):
            ms = g.sample(long_wav, sr, style_curve={name: curve}, seed=11, n_samples=n_samples, **kw)
            return np.mean([ref.q.to_quantile(ci, realise(g, m)[0][:, ci]) for m in ms], axis=0)

        base = realised_q(np.full(n, 0.5))
        r = {"baseline_change": _crossing(base, t0, w, g.fps)[1]}
        for key, (lo, hi) in (("up", (0.1, 0.9)), ("down", (0.9, 0.1))):
            f = realised_q(np.where(np.arange(n) < t0, lo, hi).astype(np.float64))
            r[f"{key}_s"], r[f"size_{key}"] = _crossing(f, t0, w, g.fps)
            r[f"{key}_corrected_s"], r[f"size_{key}_corrected"] = _crossing(f - base, t0, w, g.fps)
        r["latency_s"] = max(r["up_s"], r["down_s"])
        r["latency_corrected_s"] = max(r["up_corrected_s"], r["down_corrected_s"])
        out[name] = r
    return out


def run_default(g, wavs, kw, n_samples) -> tuple[float, float]:
    """Mean hand speed and jerk of unstyled output."""
    spd, jrk = [], []
    for k, (wav, sr) in enumerate(wavs):
        for m in g.sample(wav, sr, seed=100 * k, n_samples=n_samples, **kw):
            _, s, j = realise(g, m)
            spd.append(s)
            jrk.append(j)
    return float(np.concatenate(spd).mean()), float(np.concatenate(jrk).mean())


def run_temperatures(g, wavs, ref, temps, smoothings, n_samples):
    out = {}
    for t, sig in ((t, sig) for t in temps for sig in smoothings):
        spd, jrk = [], []
        for k, (wav, sr) in enumerate(wavs):
            for m in g.sample(wav, sr, temperature=t, seed=100 * k, n_samples=n_samples, smoothing=sig):
                _, s, j = realise(g, m)
                spd.append(s)
                jrk.append(j)
        spd, jrk = np.concatenate(spd), np.concatenate(jrk)
        out[f"{t:g}/{sig:g}"] = {"temperature": t, "smoothing": sig, "hand_speed": float(spd.mean()),
                                 "jerk": float(jrk.mean()), "speed_ratio": float(spd.mean() / ref.speed.mean()),
                                 "jerk_ratio": float(jrk.mean() / ref.jerk.mean()),
                  "hellinger": hellinger(hist(spd), ref.hist)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("text2behaviour/assets/models/gesture-demo.safetensors"))
    ap.add_argument("--speech", type=Path, required=True, help="LJSpeech-style folder (wavs/ID.wav)")
    ap.add_argument("--ids", type=Path, required=True, help="held-out utterance ids, one per line")
    ap.add_argument("--wav", type=Path, nargs="*", default=[], help="extra unseen recordings")
    ap.add_argument("--train", type=Path, required=True, help="training motion folder (BVH)")
    ap.add_argument("--clips", type=int, default=6)
    ap.add_argument("--samples", type=int, default=2)
    ap.add_argument("--ref-clips", type=int, default=200)
    ap.add_argument("--temperature", type=float, default=None, help="default: the model default")
    ap.add_argument("--smoothing", type=float, default=None, help="output smoothing (frames); default: the default")
    ap.add_argument("--temperatures", default="", help="comma list: run only the temperature sweep")
    ap.add_argument("--smoothings", default="0", help="comma list of output smoothings for the sweep (frames)")
    ap.add_argument("--skip", nargs="*", default=[], choices=["alone", "pairs", "steps"])
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    t_start = time.time()
    g = GestureModel.from_artifact(a.model)
    ids = [x.strip() for x in a.ids.read_text().splitlines() if x.strip()]
    paths = [a.speech / "wavs" / f"{i}.wav" for i in ids]
    paths = sorted(paths, key=lambda p: -read_audio(p)[0].size)[: a.clips] + list(a.wav)  # the longest clips
    wavs = [read_audio(p) for p in paths]
    ref = Reference(a.train, a.ref_clips)
    secs = sum(w.size / sr for w, sr in wavs)
    _print(f"model {a.model}  ({len(wavs)} unseen recordings, {secs:.1f} s; reference: {ref.clips} training clips, "
          f"hand speed {ref.speed.mean():.1f} cm/s, jerk {ref.jerk.mean():.0f} cm/s^3)")
    res: dict = {"model": str(a.model), "recordings": [str(p) for p in paths], "seconds": secs,
                 "reference": {"clips": ref.clips, "hand_speed": float(ref.speed.mean()),
                               "jerk": float(ref.jerk.mean())}}
    if a.temperatures:
        temps = [float(x) for x in a.temperatures.split(",")]
        res["temperatures"] = run_temperatures(g, wavs, ref, temps, [float(x) for x in a.smoothings.split(",")],
                                               a.samples)
        _print("| temperature / smoothing (frames) | hand speed (cm/s) | / training | jerk (cm/s^3) | / training "
               "| Hellinger |")
        _print("|---|---|---|---|---|---|")
        for t, r in res["temperatures"].items():
            _print(f"| {t} | {r['hand_speed']:.1f} | {r['speed_ratio']:.2f} | {r['jerk']:.0f} | "
                   f"{r['jerk_ratio']:.2f} | "
                  f"{r['hellinger']:.3f} |")
    else:
        kw = {"temperature": DEFAULT_TEMPERATURE if a.temperature is None else a.temperature,
              "smoothing": DEFAULT_SMOOTHING if a.smoothing is None else a.smoothing}
        res.update(kw)
        if "alone" not in a.skip:
            res["alone"] = alone = run_alone(g, wavs, ref, kw, a.samples)
            _print(f"temperature {kw['temperature']:g}, smoothing {kw['smoothing']:g} frames, "
                   f"{a.samples} samples per setting\n")
            _print("| control | Spearman | realised mean at q = " + " / ".join(f"{q:g}" for q in LEVELS)
                   + " | mean realised quantile | calibration error (max over q) | jerk ratio "
                   "| style-matched jerk ratio | Hellinger ratio |")
            _print("|---|---|---|---|---|---|---|---|")
            for n, r in alone.items():
                _print(f"| {n} | {r['spearman']:.2f} | " + " / ".join(f"{r['mean'][q]:.2f}" for q in LEVELS)
                       + " | " + " / ".join(f"{r['mean_quantile'][q]:.2f}" for q in LEVELS)
                       + f" | {r['calibration_error']:.2f} | {r['jerk_ratio']:.2f} | {r['matched_jerk_ratio']:.2f} "
                       f"| {r['hellinger_ratio']:.2f} |")
            _print("\ntraining motion's jerk (cm/s^3) at q = " + " / ".join(f"{q:g}" for q in LEVELS) + ": "
                   + "; ".join(n + " " + " / ".join(f"{r['quality'][q]['training_jerk']:.0f}" for q in LEVELS)
                               for n, r in alone.items()))
            sp, jk = run_default(g, wavs, kw, a.samples)  # no style given (a calibrated q = 0.5 may differ)
            res["default_output"] = {"hand_speed": sp, "jerk": jk, "speed_ratio": sp / ref.speed.mean(),
                                     "jerk_ratio": jk / ref.jerk.mean()}
            _print(f"\ndefault output (no style given): hand speed {sp:.1f} cm/s "
                   f"({sp / ref.speed.mean():.2f} x training), jerk {jk:.0f} cm/s^3 "
                   f"({jk / ref.jerk.mean():.2f} x training)")
        if "pairs" not in a.skip:
            res["pairs"] = run_pairs(g, wavs[:4], kw, a.samples)
            _print("\n| two controls at once | Spearman each |\n|---|---|")
            for k, r in res["pairs"].items():
                _print(f"| {k} | " + ", ".join(f"{n} {v:.2f}" for n, v in r.items()) + " |")
        if "steps" not in a.skip:
            long = np.concatenate([w if sr == wavs[0][1] else resample(w, sr, wavs[0][1]) for w, sr in wavs[:4]])
            res["steps"] = run_steps(g, long, wavs[0][1], ref, kw, a.samples)
            _print(f"\n| step change ({len(long) / wavs[0][1]:.1f} s of speech, step in the middle) | "
                   "following time up / down (s) | realised change up / down (quantile units) | "
                   "the same relative to the control held at 0.5 |\n|---|---|---|---|")
            for n, r in res["steps"].items():
                _print(f"| {n} | {r['up_s']:.2f} / {r['down_s']:.2f} | {r['size_up']:+.2f} / {r['size_down']:+.2f} | "
                       f"{r['up_corrected_s']:.2f} / {r['down_corrected_s']:.2f} s, "
                       f"{r['size_up_corrected']:+.2f} / {r['size_down_corrected']:+.2f} |")
    sys.stdout.flush()
    res["wall_s"] = time.time() - t_start
    _print(f"\n({res['wall_s']:.0f} s wall)")
    if a.json:
        a.json.write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
