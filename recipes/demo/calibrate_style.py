"""Fit the style calibration map of a gesture artifact and write it into its metadata.

    nice -n 10 .venv/bin/python recipes/demo/calibrate_style.py \
        --model text2behaviour/assets/models/gesture-demo.safetensors --recordings DATA/gesture \
        --exclude DATA/gesture-heldout.txt [--clips 8 --samples 2] [--out OTHER.safetensors] [--json fit.json] \
        [--measure independent --reference DATA/gesture] [--controls speed]

For each control alone (the others not given: neutral), the model is sampled at a grid of
conditioning quantiles u (model input 2u - 1, u beyond 0..1 extrapolates) on `--clips`
training-side recordings (the longest wavs of --recordings, a motion corpus folder: speech the
model was trained with, never the held-out utterances or other recordings the evaluation uses;
--exclude lists ids never to use, e.g. the held-out list, so a speech folder can be given too). Each sample's realised
style is measured with the model's own definition (gesture/style.py) in quantiles of the
artifact's training table; the mean over frames, samples and recordings is the response R(u).
Grid points whose hand jerk exceeds --max-jerk-ratio x the neutral setting's (u = 0.5 at the
default temperature) are dropped (extrapolation only as far as the motion stays clean). With
--temperature-factors the sweep is repeated at those fractions of the default temperature, and
a requested level the default temperature cannot realise cleanly takes the highest factor that
can (gesture/calibration.py, compose_map). The map is the inverse of the monotone (isotonic)
response at 21 requested levels, stored as the metadata field `style_calibration`; tensors are
copied unchanged (their SHA-256 is checked before and after). `--measure independent` measures the
realised quantile as the evaluation does (evaluation/style_measure.py over --reference training
clips) instead of by the model's own definition; `--controls` refits only the controls listed,
keeping the artifact's map of the others.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
from pathlib import Path

import numpy as np

from text2behaviour.core.artifacts import read_artifact_metadata, save_artifact
from text2behaviour.core.audio import read_audio
from text2behaviour.core.errors import InputError
from text2behaviour.gesture.calibration import StyleCalibration, compose_map
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING, DEFAULT_TEMPERATURE
from text2behaviour.gesture.inference import GestureModel
from text2behaviour.gesture.style import StyleConfig, body_frame_hands, style_features

GRID = (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
LEVELS = np.linspace(0.0, 1.0, 21)


def tensor_digest(path: Path) -> str:
    """SHA-256 over every tensor's name, dtype, shape and bytes, in name order."""
    import torch
    from safetensors import safe_open

    h = hashlib.sha256()
    with safe_open(str(path), framework="pt") as f:
        for k in sorted(f.keys()):
            t = f.get_tensor(k).contiguous()
            h.update(f"{k}|{t.dtype}|{tuple(t.shape)}|".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def pick_recordings(folder: Path, n: int, exclude: set[str]) -> list[Path]:
    """The n longest wavs of folder whose stem is not in exclude."""
    import soundfile as sf

    wavs = [p for p in sorted(folder.glob("*.wav")) if p.stem not in exclude]
    if not wavs:
        raise InputError(f"{folder}: no .wav recordings (after --exclude)")
    return sorted(wavs, key=lambda p: (-sf.info(str(p)).frames, p.name))[:n]


class IndependentMeasure:
    """The evaluation's definition of each style quantity (evaluation/style_measure.py: the
    BVH's own forward kinematics, central differences, 4 s windows) in quantiles of a reference
    table of training motion, as benchmarks/style_adherence.py measures it. Its hand speed is
    less moved by frame-to-frame jitter than gesture/style.py's backward differences, so a model
    whose output is jerkier than its training motion scores lower in it (0.06-0.08 quantile of
    speed at every input on the demo model, docs/gesture.md)."""

    def __init__(self, corpus: Path, clips: int = 200) -> None:
        from text2behaviour.evaluation import style_measure as sm
        from text2behaviour.gesture.bvh import read_bvh

        self.sm = sm
        files = sm.reference_clips(corpus, clips)
        if not files:
            raise InputError(f"{corpus}: no .bvh clips for the reference of --measure independent")
        vals = []
        for p in files:
            b = read_bvh(p)
            vals.append(sm.measure(b.positions(), b.skeleton.names, b.fps))
        self.q = sm.Quantiles(np.concatenate(vals))
        self.clips = len(files)

    def quantile(self, b, name: str) -> float:
        j = self.sm.NAMES.index(name)
        return float(np.mean(self.q.to_quantile(j, self.sm.measure(b.positions(), b.skeleton.names, b.fps)[:, j])))


def realised(g: GestureModel, m: np.ndarray, ci: int, cfg: StyleConfig,
             measure: IndependentMeasure | None = None) -> tuple[float, float]:
    """(mean realised training quantile of control ci, mean hand jerk in cm/s^3) of one sample;
    the quantile by the model's own definition (gesture/style.py, the artifact's table), or by
    `measure`."""
    b = g.to_bvh(m)
    if measure is None:
        q = float(np.mean(g.quantiles.to_quantile(g.style_names[ci], style_features(b, cfg)[:, ci])))
    else:
        q = measure.quantile(b, g.style_names[ci])
    h = body_frame_hands(b, cfg)
    jerk = float(np.linalg.norm(np.diff(h, 3, axis=0), axis=-1).mean() * b.fps**3) if len(h) > 3 else 0.0
    return q, jerk


def response(g: GestureModel, wavs, name: str, grid, samples: int, kw: dict, max_ratio: float,
             reach: float = 0.05, ref_jerk: float | None = None, independent: IndependentMeasure | None = None) -> dict:
    """Measure control `name` alone outward from the neutral input u = 0.5, each way until a grid
    point's hand jerk exceeds max_ratio x ref_jerk (default: the neutral's at these settings; that
    point is measured, not kept), the
    realised quantile is within `reach` of 0 or 1, or it moved less than 0.01 over each of the last
    two steps (saturated; both kept, nothing further is needed)."""
    ci = g.style_names.index(name)
    st = g.meta["style"]
    cfg = StyleConfig(names=list(g.style_names), window_s=float(st.get("window_s", 4.0)),
                      left_hand=st.get("left_hand", ""), right_hand=st.get("right_hand", ""))
    saved, done = g.calibration, {}

    def measure(u: float) -> tuple[float, float]:
        g.calibration = StyleCalibration([name], [0.0, 1.0], [[u, u]])  # any request -> u
        vals = [realised(g, m, ci, cfg, independent) for k, (wav, sr) in enumerate(wavs)
                for m in g.sample(wav, sr, style={name: 0.5}, seed=1000 + 10 * k, n_samples=samples, **kw)]
        r, j = float(np.mean([v[0] for v in vals])), float(np.mean([v[1] for v in vals]))
        print(f"  {name} u={u:+.2f}: realised quantile {r:.3f}, jerk {j:.0f}", flush=True)
        return r, j

    try:
        grid = sorted(grid)
        c = grid.index(0.5)
        r0, j0 = measure(0.5)
        limit = max_ratio * (j0 if ref_jerk is None else ref_jerk)
        done[0.5] = (r0, j0, j0 <= limit)
        for step in ((-1, 1) if j0 <= limit else ()):  # a neutral over the limit: nothing to keep
            k = c + step
            while 0 <= k < len(grid):
                r, j = measure(grid[k])
                ok = j <= limit
                done[grid[k]] = (r, j, ok)
                gains = [step * (done[grid[i]][0] - done[grid[i - step]][0]) for i in (k, k - step)
                         if 0 <= i - step < len(grid) and grid[i - step] in done and grid[i] in done]
                flat = len(gains) == 2 and max(gains) < 0.01
                if not ok or (r <= reach if step < 0 else r >= 1 - reach) or flat:
                    break  # too jerky, far enough, or saturated
                k += step
    finally:
        g.calibration = saved
    us = sorted(done)
    return {"grid": us, "realised_quantile": [done[u][0] for u in us], "jerk": [done[u][1] for u in us],
            "kept": [done[u][2] for u in us], "neutral_jerk": j0}


def write_calibration(src: Path, dst: Path, cal: StyleCalibration) -> str:
    """Copy src to dst with `style_calibration` set; the tensors' digest (identical, checked)."""
    return write_meta_field(src, dst, "style_calibration", cal.to_dict())


def write_meta_field(src: Path, dst: Path, key: str, value: dict, kind: str = "gesture") -> str:
    """Copy src to dst with metadata field `key` set to `value`, every other field and tensor
    as it was; the tensors' digest (identical, checked). The result must load (as a `kind`
    artifact: gesture or tts)."""
    from safetensors.torch import load_file

    before = tensor_digest(src)
    meta = read_artifact_metadata(src, kind=kind)
    tensors = load_file(str(src))
    rest = {k: v for k, v in meta.items() if k not in ("kind", "config")}
    rest[key] = value
    save_artifact(dst, tensors, meta["kind"], meta["config"], **rest)
    after = tensor_digest(dst)
    if after != before:
        raise RuntimeError(f"{dst}: tensors changed while rewriting the metadata ({before} -> {after})")
    if kind == "tts":
        from text2behaviour.tts.inference import TTS

        TTS.from_artifact(dst)  # loads, the field validated
    else:
        GestureModel.from_artifact(dst)
    return after


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=None, help="default: rewrite --model in place (atomically)")
    ap.add_argument("--recordings", type=Path, required=True, help="folder of training-side wavs (a motion corpus)")
    ap.add_argument("--exclude", type=Path, nargs="*", default=[], help="files of ids (one per line) never used")
    ap.add_argument("--wav", type=Path, nargs="*", default=[],
                    help="further fit recordings (e.g. real speech the evaluation does not use)")
    ap.add_argument("--clips", type=int, default=4)
    ap.add_argument("--samples", type=int, default=2)
    ap.add_argument("--grid", default=",".join(f"{u:g}" for u in GRID), help="conditioning quantiles to measure")
    ap.add_argument("--max-jerk-ratio", type=float, default=1.25,
                    help="keep grid points whose hand jerk is at most this x the neutral's (issue 14: 1.25)")
    ap.add_argument("--temperature-factors", default="1",
                    help="fractions of the default temperature to measure, e.g. 1,0.833,0.667,0.5 (first: 1)")
    ap.add_argument("--smoothing", type=float, default=DEFAULT_SMOOTHING, help="output smoothing the fit samples at")
    ap.add_argument("--measure", choices=("model", "independent"), default="model",
                    help="the realised quantile by the model's own style definition, or by the evaluation's "
                    "(evaluation/style_measure.py) over --reference clips")
    ap.add_argument("--reference", type=Path, default=None,
                    help="--measure independent: the motion corpus folder its quantile table comes from")
    ap.add_argument("--controls", default=None,
                    help="refit only these controls (comma list); the others keep the artifact's map")
    ap.add_argument("--json", type=Path, default=None, help="also write the measured responses here")
    a = ap.parse_args(argv)
    grid = sorted(float(x) for x in a.grid.split(","))
    factors = sorted((float(x) for x in a.temperature_factors.split(",")), reverse=True)
    if factors[0] != 1.0 or factors[-1] <= 0:
        raise SystemExit("--temperature-factors must contain 1 and lie in (0, 1]")
    if 0.5 not in grid:
        raise SystemExit("--grid must contain 0.5 (the neutral input)")
    exclude = {x.strip() for f in a.exclude for x in f.read_text().splitlines() if x.strip()}
    paths = pick_recordings(a.recordings, a.clips, exclude) + list(a.wav)
    wavs = [read_audio(p) for p in paths]
    g = GestureModel.from_artifact(a.model)
    controls = list(g.style_names) if a.controls is None else [c.strip() for c in a.controls.split(",")]
    if unknown := [c for c in controls if c not in g.style_names]:
        raise SystemExit(f"--controls: {unknown[0]!r} is not a control of {a.model} ({', '.join(g.style_names)})")
    old = g.calibration
    if len(controls) < len(g.style_names) and (old is None or list(old.names) != list(g.style_names)
                                               or not np.allclose(old.levels, LEVELS)):
        raise SystemExit(f"--controls: {a.model} has no map of every control at {len(LEVELS)} levels to keep")
    if a.measure == "independent" and a.reference is None:
        raise SystemExit("--measure independent needs --reference (a motion corpus folder)")
    measure = IndependentMeasure(a.reference) if a.measure == "independent" else None
    kw = {"temperature": DEFAULT_TEMPERATURE, "smoothing": a.smoothing}
    print(f"fitting on {len(wavs)} recordings ({sum(w.size / sr for w, sr in wavs):.1f} s), "
          f"{a.samples} samples, grid {grid}", flush=True)
    rows, temps, report = [], [], {}
    for ci, name in enumerate(g.style_names):
        if name not in controls:  # kept as the artifact has it
            rows.append(np.asarray(old.inputs[ci]))
            temps.append(np.ones(len(LEVELS)) if old.temperature is None else np.asarray(old.temperature[ci]))
            continue
        curves, per = [], {}
        ref = None
        for f in factors:
            res = response(g, wavs, name, grid, a.samples, {**kw, "temperature": kw["temperature"] * f},
                           a.max_jerk_ratio, ref_jerk=ref, independent=measure)
            ref = res["neutral_jerk"] if ref is None else ref  # the limit stays the default's neutral jerk
            keep = np.asarray(res["kept"])
            curves.append((f, np.asarray(res["grid"])[keep], np.asarray(res["realised_quantile"])[keep]))
            per[f"{f:g}"] = res
        u, t = compose_map(curves, LEVELS)
        rows.append(u)
        temps.append(t)
        report[name] = {"responses": per, "map": dict(zip((f"{q:.2f}" for q in LEVELS), u.tolist(), strict=True)),
                        "temperature_factor": dict(zip((f"{q:.2f}" for q in LEVELS), t.tolist(), strict=True))}
        print(f"{name}: map q 0.1/0.3/0.5/0.7/0.9 -> " + " / ".join(
            f"{np.interp(q, LEVELS, u):.2f} (x{np.interp(q, LEVELS, t):.2f})" for q in (0.1, 0.3, 0.5, 0.7, 0.9)),
            flush=True)
    info = {"command": "recipes/demo/calibrate_style.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:])),
            "measurement": ("gesture/style.py features, quantiles of the artifact's training table" if measure is None
                            else f"evaluation/style_measure.py, quantiles of {measure.clips} clips of {a.reference}"),
            **({"refitted": controls, "kept_from": old.info} if len(controls) < len(g.style_names) else {}),
            "recordings": [p.stem for p in paths], "samples": a.samples, **kw, "grid": grid,
            "max_jerk_ratio": a.max_jerk_ratio, "temperature_factors": factors}
    temp = np.stack(temps)
    cal = StyleCalibration(list(g.style_names), LEVELS, np.stack(rows), info,
                           temperature=None if np.all(temp == 1.0) else temp)
    out = a.out or a.model
    digest = write_calibration(a.model, out, cal)
    print(f"wrote {out} (tensors unchanged, sha256 {digest})")
    if a.json:
        a.json.write_text(json.dumps({"info": info, "controls": report, "tensor_sha256": digest}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
