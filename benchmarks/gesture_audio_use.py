"""Does the shipped gesture model use its audio? Measurements for issue 30's diagnosis (figures only,
no pass/fail; tests/unit/test_gesture_audio_use.py holds the claims that can fail).

    nice -n 15 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/gesture_audio_use.py \
        [--model A.safetensors] [--wav more.wav ...] [--no-tts] [--train-motion DIR] [--json out.json]

Recordings: the five LibriVox clips of Debian's pocketsphinx-testdata (evaluation.mos.librivox_clips)
and `t2b tts` renderings of a few sentences with pauses (cached in --tts-dir), plus any --wav. The
model samples each recording with its defaults (T 1.2, smoothing 1), `--samples` latents per input
(seeds 0.., the same latents under every condition), while its control features are replaced:

- real: the recording's own features (what t2b does);
- zero: every normalised feature 0 (the training mean); silence: digital silence's features;
- shuffled: the recording's feature frames in a random order (same values, no timing);
- other: the next recording's features (cut or repeated to the length);
- shift +k / -k: the audio delayed / advanced by k motion frames (speech_features' offset_s);
- a row with the real audio after `--preroll` s of silence whose frames are dropped (no start-up
  transient in the measured frames; other latents, so not in the same-latent table).

Every statistic is measured against the *real* recording's loudness, independently of the model's
code (text2behaviour/evaluation/speech_timing.py: hand speed from the BVH's own FK in
style_measure's body frame; RMS dBFS loudness): the correlation of 1 s loudness with 1 s hand speed
at lags -1 .. +1 s (< 0: motion leads), hand speed in pauses (35 dB below the loudest frame) and in
speech; the same correlation without the first and last second; the hand speed in the first
second, the middle and the last second. Also, per condition against real with the *same latents*:

- d_speed: RMS difference of the 1 s hand-speed curves (cm/s), beside the noise floor (real with
  two different latents);
- xlag: the lag (frames) that best aligns the condition's hand-speed curve with real's: +k for a
  motion timed by the audio shifted by k, 0 for one timed by the latents and pose history.

Pose history against control: the condition embedding's pre-activation (Linear over [previous
poses, control window, style]) split into its three parts along real sampled runs; the standard
deviation over time of each part (RMS over the 256 units) says how much of the condition's
variation each input drives. With --train-motion DIR (NAME.bvh + NAME.wav training clips, e.g.
`recipes/demo/make_motion.py --limit 12 --out DIR`: the generator is deterministic, so these are the
shipped model's own training clips), the training motion's timing on its own audio and the
teacher-forced NLL (nats per frame and dimension, 60-frame windows as in training) of the real
motion with each control condition and with the previous poses zeroed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.evaluation.audio_use import (  # noqa: E402
    best_lag,
    control_features,
    replace_features,
    sample_with,
    silence_row,
    teacher_forced_nll,
)
from text2behaviour.evaluation.mos import librivox_clips  # noqa: E402
from text2behaviour.evaluation.speech_timing import LAGS_S, timing_stats  # noqa: E402
from text2behaviour.gesture.control import context_windows  # noqa: E402
from text2behaviour.gesture.inference import GestureModel  # noqa: E402

MODEL = Path("text2behaviour/assets/models/gesture-demo.safetensors")
SENTENCES = [
    "I went down to the harbour this morning. [pause=0.8] The boats were already out, "
    "and the water was perfectly still.",
    "Well, [pause=0.5] I think we should try it again tomorrow, [pause=0.6] when everyone has had some rest.",
    "The first thing you notice is the noise. [pause=0.9] Then the smell of the sea, [pause=0.4] "
    "and finally the cold wind from the north.",
]


def tts_wavs(folder: Path) -> list[Path]:
    """`t2b tts` renderings of SENTENCES (made once, then read from `folder`)."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, text in enumerate(SENTENCES):
        p = folder / f"tts_{i:02d}.wav"
        if not p.is_file():
            subprocess.run([str(Path(sys.executable).with_name("t2b")), "tts", text, "-o", str(p), "-q"], check=True)
        out.append(p)
    return out


def conditions(g: GestureModel, recs: list, i: int, shift: int) -> dict[str, np.ndarray]:
    """Normalised control features of recording i under every condition of the module docstring."""
    name, wav, sr, n = recs[i]
    real = control_features(g, wav, sr, n)
    _, ow, osr, on = recs[(i + 1) % len(recs)]
    other = control_features(g, ow, osr, on)
    out = {k: replace_features(k, real, g, other, seed=1000 + i)
           for k in ("real", "zero", "silence", "shuffled", "other")}
    out[f"shift +{shift}"] = control_features(g, wav, sr, n, shift)
    out[f"shift -{shift}"] = control_features(g, wav, sr, n, -shift)
    return out


def embedding_parts(g: GestureModel, feats: np.ndarray, samples: int, seed: int = 0) -> dict[str, float]:
    """Std over time (RMS over units) of the embedding pre-activation's previous-pose, control and
    style parts, and of their sum, along `samples` runs driven by `feats` (normalised, unsmoothed)."""
    from text2behaviour.gesture.inference import latents

    rt, c = g.model, g.model.cfg
    n = len(feats)
    pad = silence_row(g)
    win = context_windows(feats, c.control_past, c.control_future, pad).reshape(n, -1)
    st = g._style_plan(n, None, "quantile", None)[0].astype(np.float32)
    z = latents(c, n, samples, 1.2, seed)
    x = rt.sampler(samples).run(z, context_windows(feats, c.control_past, c.control_future, pad), st)
    wc = c.control_window * c.control_dim
    ctrl_part = win @ rt.emb_static[:wc]
    style_part = st @ rt.emb_static[wc:]
    out = {"prev": [], "control": [], "style": [], "sum": [], "saturated": []}
    for s in range(samples):
        hist = np.concatenate([np.zeros((c.prev_poses, c.pose_dim), np.float32), x[s]])
        prev = np.stack([hist[t: t + c.prev_poses].reshape(-1) for t in range(n)])
        prev_part = prev @ rt.emb_prev
        total = prev_part + ctrl_part + style_part + rt.emb_b
        for k, v in (("prev", prev_part), ("control", ctrl_part), ("style", style_part), ("sum", total)):
            out[k].append(float(np.sqrt((v.std(0) ** 2).mean())))
        out["saturated"].append(float((np.abs(total) > 2).mean()))
    return {k: float(np.mean(v)) for k, v in out.items()}


SCAN = (-20, -10, -5, -3, -2, -1, 1, 2, 3, 5, 10, 20)


def teacher_forced(path: Path, clips: list, window: int = 60) -> dict[str, float]:
    """Mean NLL (nats per frame and dimension) of the training clips under each condition, and with
    the audio shifted by each of SCAN frames ("shift k"; the training pairing is shift 0)."""
    g = GestureModel.from_artifact(path, engine="torch")
    res: dict[str, list] = {}
    for i, (bvh, wav, sr) in enumerate(clips):
        n = bvh.n_frames
        real = control_features(g, wav, sr, n)
        ob, ow, osr = clips[(i + 1) % len(clips)]
        other = control_features(g, ow, osr, ob.n_frames)
        conds = {k: replace_features(k, real, g, other, seed=2000 + i) for k in ("real", "zero", "silence", "shuffled",
                                                                                 "other")}
        conds.update({f"shift {k:+d}": control_features(g, wav, sr, n, k) for k in SCAN})
        for label, f in conds.items():
            res.setdefault(label, []).append(teacher_forced_nll(g, bvh, f, window))
        for label in ("real", "zero"):
            res.setdefault(f"{label}, previous poses zeroed", []).append(
                teacher_forced_nll(g, bvh, conds[label], window, zero_prev=True))
    return {k: float(np.mean(v)) for k, v in res.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=MODEL)
    ap.add_argument("--wav", type=Path, nargs="*", default=[], help="more recordings")
    ap.add_argument("--no-tts", action="store_true", help="LibriVox clips (and --wav) only")
    ap.add_argument("--tts-dir", type=Path, default=Path("/tmp/t2b-gesture-audio-use-tts"))
    ap.add_argument("--samples", type=int, default=4, help="latents per recording and condition")
    ap.add_argument("--shift", type=int, default=10, help="frames of audio shift (default 0.5 s at 20 fps)")
    ap.add_argument("--preroll", type=float, default=2.0, help="seconds of silence before the audio (a row)")
    ap.add_argument("--train-motion", type=Path, default=None, help="NAME.bvh + NAME.wav training clips")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    g = GestureModel.from_artifact(a.model)
    paths = [Path(p) for p, _ in librivox_clips()] + ([] if a.no_tts else tts_wavs(a.tts_dir)) + list(a.wav)
    if not paths:
        print("no recordings (install pocketsphinx-testdata or pass --wav)", file=sys.stderr)
        return 1
    recs = []
    for p in paths:
        w, sr = read_audio(p)
        recs.append((p.stem, w, sr, int(round(len(w) / sr * g.fps))))
    print(f"model {a.model.name} (step {g.meta.get('train_step', '?')}); {len(recs)} recordings, "
          f"{sum(r[3] for r in recs) / g.fps:.1f} s; {a.samples} samples each; "
          f"lags {LAGS_S[0]:+g} .. {LAGS_S[-1]:+g} s")
    rows: dict[str, list[dict]] = {}
    pair: dict[str, list[dict]] = {}
    emb = []
    for i, (_name, wav, sr, n) in enumerate(recs):
        conds = conditions(g, recs, i, a.shift)
        speed_real = None
        for label, f in conds.items():
            out = sample_with(g, wav, sr, f, a.samples)
            stats = [timing_stats(g.to_bvh(x), wav, sr) for x in out]
            rows.setdefault(label, []).extend(stats)
            sp = [s["speed"] for s in stats]
            if label == "real":
                speed_real = sp
                for j in range(a.samples):  # the noise floor: real with another latent
                    o = sp[(j + 1) % a.samples]
                    pair.setdefault("real, other latents", []).append(
                        {"d": float(np.sqrt(np.mean((sp[j] - o) ** 2))), "lag": best_lag(sp[j], o, 2 * a.shift),
                         "dr0": abs(stats[j]["r0"] - stats[(j + 1) % a.samples]["r0"])})
            else:
                for j in range(a.samples):
                    pair.setdefault(label, []).append(
                        {"d": float(np.sqrt(np.mean((sp[j] - speed_real[j]) ** 2))),
                         "lag": best_lag(sp[j], speed_real[j], 2 * a.shift),
                         "dr0": abs(stats[j]["r0"] - rows["real"][-a.samples + j]["r0"])})
        pre = int(round(a.preroll * sr))  # a silent pre-roll, its frames dropped: no start-up transient
        wp = np.concatenate([np.zeros(pre, np.float32), np.asarray(wav, np.float32)])
        out = g.sample(wp, sr, seed=0, n_samples=a.samples)[:, -n:]
        rows.setdefault(f"real, {a.preroll:g} s silent pre-roll dropped", []).extend(
            timing_stats(g.to_bvh(x), wav, sr) for x in out)
        emb.append(embedding_parts(g, conds["real"], a.samples))

    def summary(rs: list[dict]) -> dict:
        c = np.nanmean([r["corr"] for r in rs], 0)
        ps, ss = np.nanmean([r["pause_speed"] for r in rs]), np.nanmean([r["speech_speed"] for r in rs])
        r0 = np.array([r["r0"] for r in rs])
        w = int(round(g.fps))  # 1 s
        inner = [np.corrcoef(r["speed"][w:-w], r["loud"][w:-w])[0, 1] for r in rs]
        edges = np.mean([(r["hand"][:w].mean(), r["hand"][w:-w].mean(), r["hand"][-w:].mean()) for r in rs], 0)
        return {"n": len(rs), "corr": c.tolist(), "r0": float(np.nanmean(r0)), "r0_sd": float(np.nanstd(r0)),
                "peak_lag_s": float(LAGS_S[np.nanargmax(c)]), "peak_r": float(np.nanmax(c)),
                "pause_speed": float(ps), "speech_speed": float(ss), "ratio": float(ss / ps),
                "r0_inner": float(np.nanmean(inner)), "speed_first_mid_last": edges.tolist()}

    res = {"model": str(a.model), "recordings": [r[0] for r in recs], "samples": a.samples,
           "lags_s": LAGS_S.tolist(), "conditions": {k: summary(v) for k, v in rows.items()},
           "same_latents": {k: {"d_speed": float(np.mean([p["d"] for p in v])),
                                "xlag_median": float(np.median([p["lag"] for p in v])),
                                "xlag": [p["lag"] for p in v],
                                "d_r0": float(np.mean([p["dr0"] for p in v]))} for k, v in pair.items()},
           "embedding": {k: float(np.mean([e[k] for e in emb])) for k in emb[0]}}
    print("\n| features | n | r at lag 0 (sd) | peak lag (s) | peak r | hand speed pause / speech (cm/s) | ratio "
          "| r at lag 0 without the first and last 1 s | hand speed first 1 s / middle / last 1 s |")
    print("|---|---|---|---|---|---|---|---|---|")

    def line(k, r):
        f, m, e = r["speed_first_mid_last"]
        print(f"| {k} | {r['n']} | {r['r0']:+.2f} ({r['r0_sd']:.2f}) | {r['peak_lag_s']:+.2f} | {r['peak_r']:+.2f} | "
              f"{r['pause_speed']:.1f} / {r['speech_speed']:.1f} | {r['ratio']:.2f} | {r['r0_inner']:+.2f} | "
              f"{f:.1f} / {m:.1f} / {e:.1f} |")

    for k, r in res["conditions"].items():
        line(k, r)
    print("\ncorrelation by lag (s): " + " ".join(f"{x:+.2f}" for x in LAGS_S))
    for k, r in res["conditions"].items():
        print(f"  {k}: " + " ".join(f"{x:+.2f}" for x in r["corr"]))
    print("\n| against real, same latents | RMS d 1 s hand speed (cm/s) | mean abs d r0 | best-aligning lag "
          "(frames, median) |")
    print("|---|---|---|---|")
    for k, r in res["same_latents"].items():
        print(f"| {k} | {r['d_speed']:.2f} | {r['d_r0']:.2f} | {r['xlag_median']:+.0f} |")
    e = res["embedding"]
    print(f"\ncondition embedding pre-activation, std over time (RMS over units): previous poses {e['prev']:.3f}, "
          f"control {e['control']:.3f}, style {e['style']:.3f}, sum {e['sum']:.3f}; |pre| > 2 (tanh saturated) "
          f"{100 * e['saturated']:.1f} % of unit-frames")
    if a.train_motion:
        from text2behaviour.gesture.bvh import read_bvh

        clips = []
        for b in sorted(a.train_motion.glob("*.bvh")):
            w, sr = read_audio(b.with_suffix(".wav"))
            clips.append((read_bvh(b), w, sr))
        res["training_motion"] = summary([timing_stats(b, w, sr) for b, w, sr in clips])
        model_rows = []
        for k, (_, w, sr) in enumerate(clips):
            model_rows += [timing_stats(g.to_bvh(x), w, sr) for x in g.sample(w, sr, seed=10 * k, n_samples=a.samples)]
        res["model_on_training_audio"] = summary(model_rows)
        print(f"\ntraining clips ({len(clips)}, {sum(b.n_frames for b, _, _ in clips) / g.fps:.0f} s):")
        print("|---|---|---|---|---|---|---|---|---|")
        line("training motion, own audio", res["training_motion"])
        line("model, the same audio", res["model_on_training_audio"])
        for k in ("training_motion", "model_on_training_audio"):
            print(f"  {k} by lag: " + " ".join(f"{x:+.2f}" for x in res[k]["corr"]))
        tf = res["teacher_forced_nll"] = teacher_forced(a.model, clips)
        print("\nteacher-forced NLL of the training clips (nats / frame / dim; lower = more likely):")
        for k, v in tf.items():
            if not k.startswith("shift"):
                print(f"  {k:32s} {v:+.4f}  ({v - tf['real']:+.4f} vs real)")
        scan = {0: tf["real"], **{k: tf[f"shift {k:+d}"] for k in SCAN}}
        print("  audio shifted by k frames (k > 0: delayed), NLL - real's: "
              + ", ".join(f"{k:+d}: {scan[k] - tf['real']:+.4f}" for k in sorted(scan)))
        print(f"  lowest at k = {min(scan, key=scan.get):+d}")
    print(f"\n{time.perf_counter() - t0:.0f} s")
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
