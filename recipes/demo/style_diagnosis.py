"""Why do style controls steer (or not)? Figures over a motion corpus (make_motion.py output).

    .venv/bin/python recipes/demo/style_diagnosis.py --corpus DATA/gesture [--limit 300]

For every clip: the style features the model is trained on (text2behaviour.gesture.style, 4 s
centred windows, 20 fps) and the speech loudness over the same window (RMS in dB, 4 s mean).
Prints, per feature: total spread (5-95 %), the share of its variance between clips (clip
means) vs within clips, correlations with the other features and with loudness, and the
correlation of the requested control (styles.jsonl) with the realised clip mean.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from motion.plan import piecewise  # noqa: E402

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.gesture.bvh import read_bvh  # noqa: E402
from text2behaviour.gesture.style import STYLE_NAMES, StyleConfig, moving_average, style_features  # noqa: E402


def loudness(wav: np.ndarray, sr: int, n: int, fps: float, window_s: float) -> np.ndarray:
    """(n,) RMS level in dB per motion frame, averaged (in dB) over a centred window."""
    hop = sr / fps
    db = np.empty(n)
    for k in range(n):
        a, b = int(k * hop), int((k + 1) * hop)
        seg = wav[a:b] if b > a else wav[a:a + 1]
        db[k] = 10 * np.log10(np.mean(seg.astype(np.float64) ** 2) + 1e-10) if seg.size else -100.0
    return moving_average(np.maximum(db, -80.0), max(1, int(round(window_s * fps))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    a = ap.parse_args(argv)
    recs = {}
    sf = a.corpus / "styles.jsonl"
    if sf.is_file():
        for line in sf.read_text().splitlines():
            r = json.loads(line)
            recs[r["id"]] = r
    bvhs = sorted(a.corpus.glob("*.bvh"))[: a.limit or None]
    cfg = StyleConfig()
    feats, louds, clip = [], [], []
    req, means, curve = [], [], []
    for i, p in enumerate(bvhs):
        b = read_bvh(p)
        f = style_features(b, cfg)
        wav, sr = read_audio(p.with_suffix(".wav"))
        feats.append(f)
        louds.append(loudness(wav, sr, len(f), b.fps, cfg.window_s))
        clip.append(np.full(len(f), i))
        means.append(f.mean(0))
        if p.stem in recs:
            r = recs[p.stem]
            req.append([r.get("requested_mean", r["style"])[k] for k in STYLE_NAMES])
            t = np.arange(len(f)) / b.fps
            seg = r.get("segments") or {k: [[], [r["style"][k]]] for k in STYLE_NAMES}
            w = max(1, int(round(cfg.window_s * b.fps)))
            curve.append(np.stack([moving_average(piecewise(np.asarray(seg[k][0]), np.asarray(seg[k][1]), t), w)
                                   for k in STYLE_NAMES], -1))
    x, ld, cid = np.concatenate(feats), np.concatenate(louds), np.concatenate(clip)
    out: dict = {"clips": len(bvhs), "frames": int(len(x))}
    print(f"{len(bvhs)} clips, {len(x)} frames")
    cm = np.stack(means)
    for j, k in enumerate(STYLE_NAMES):
        v = x[:, j]
        tot = v.var()
        within = np.mean([v[cid == i].var() for i in range(len(bvhs))])
        lo, hi = np.percentile(v, [5, 95])
        r_l = float(np.corrcoef(v, ld)[0, 1])
        r_req = float(np.corrcoef(np.asarray(req)[:, j], cm[:, j])[0, 1]) if len(req) == len(bvhs) else float("nan")
        r_fr = float(np.corrcoef(np.concatenate(curve)[:, j], v)[0, 1]) if len(curve) == len(bvhs) else float("nan")
        out[k] = {"p5": lo, "p95": hi, "within_share": within / tot, "r_loudness": r_l, "r_requested": r_req,
                  "r_requested_frames": r_fr}
        print(f"  {k:9s} 5-95% {lo:8.2f} .. {hi:8.2f}  variance within clips {within / tot:5.2f} "
              f"(between {1 - within / tot:5.2f})  r(loudness) {r_l:+.2f}  r(requested, clip mean) {r_req:+.2f}"
              f"  r(requested 4 s mean, frames) {r_fr:+.2f}")
    c = np.corrcoef(x.T)
    out["corr"] = c.tolist()
    print("  feature correlations (frames):")
    for j, k in enumerate(STYLE_NAMES):
        print(f"    {k:9s} " + " ".join(f"{c[j, i]:+.2f}" for i in range(len(STYLE_NAMES))))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
