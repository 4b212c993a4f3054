"""Fit a gesture artifact's speech timing (gesture/timing.py) and write it into its metadata.

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python recipes/demo/calibrate_timing.py \
        --model text2behaviour/assets/models/gesture-demo.safetensors --corpus DATA/gesture \
        [--clips 40] [--gains 0,0.6,...] [--leads 0,1,2,3] [--floor-dbs 35] [--voicings 0,0.5] [--sigma 3] \
        [--out OTHER.safetensors] [--json fit.json]

The training motion of the first --clips corpus clips (NAME.bvh on NAME.wav: speech the model was
trained on, never the held-out utterances the evaluation uses) and the model sampled on the same
audio (one sample each at its default temperature and --smoothing, seeds 0..) are measured alike by
evaluation/timing_report.py (independent forward kinematics, RMS loudness): the correlation of the
1 s loudness with the 1 s hand speed at lag 0, the lag where it peaks and the speech / pause
hand-speed ratio. For each (floor_db, voicing, lead, gain) of the grid the model samples with that timing;
the chosen one brings the three closest to the training motion's: the largest of the three
deviations, each in units of issue 30's tolerance (0.1 in r, 0.3 s in the lag, 20 % in the
ratio), is the smallest (ties: their sum). `center` is the mean speech activity (at that
floor_db and voicing) over the clips' frames, so the mean request stays the user's; `sigma` is fixed by the caller
(docs/gesture.md has the sweep that chose it). The tensors are copied unchanged (their SHA-256 is
checked before and after).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibrate_style import write_meta_field  # noqa: E402

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.evaluation.timing_report import set_timing  # noqa: E402
from text2behaviour.gesture.bvh import read_bvh  # noqa: E402
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING  # noqa: E402
from text2behaviour.gesture.inference import GestureModel, num_frames  # noqa: E402
from text2behaviour.gesture.timing import SpeechTiming, speech_activity  # noqa: E402

GAINS = (0.0, 0.6, 0.9, 1.2, 1.4, 1.6, 1.8, 2.1)


def deviations(model: dict, train: dict) -> tuple[float, float, float]:
    """A set's (r0, best lag, speech/pause ratio) distances from the training motion's, each in
    units of issue 30's tolerance for it (0.1 in r, 0.3 s, 20 % of the ratio)."""
    ratio = model["speech_pause_ratio"] / train["speech_pause_ratio"]
    lag = abs(model["best_lag_s"] - train["best_lag_s"])
    return abs(model["r0"] - train["r0"]) / 0.1, lag / 0.3, abs(ratio - 1) / 0.2


def score(model: dict, train: dict) -> float:
    """The worst of the three deviations: each is a target of its own, so the fit keeps the
    largest margin on the one nearest its tolerance (a sum would trade one target's margin for
    another's: the previous rule chose gain 0.6, r 0.065 inside its tolerance on these clips and
    0.004 outside it on unseen speech)."""
    return max(deviations(model, train))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--corpus", type=Path, required=True, help="a motion corpus folder (NAME.bvh + NAME.wav)")
    ap.add_argument("--clips", type=int, default=40)
    ap.add_argument("--gains", default=",".join(f"{g:g}" for g in GAINS))
    ap.add_argument("--leads", default="0,1,2,3", help="frames the control runs ahead of the speech")
    ap.add_argument("--floor-dbs", default="35", help="speech activity floors: dB under the loudest frame so far")
    ap.add_argument("--voicings", default="0", help="speech activity voicing thresholds (0: loudness alone)")
    ap.add_argument("--sigma", type=float, default=3.0)
    ap.add_argument("--smoothing", type=float, default=DEFAULT_SMOOTHING, help="output smoothing the fit samples at")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    bvhs = sorted(a.corpus.glob("*.bvh"))[: a.clips]
    if not bvhs:
        print(f"error: {a.corpus}: no NAME.bvh + NAME.wav clips", file=sys.stderr)
        return 2
    clips = [(read_bvh(b), *read_audio(b.with_suffix(".wav"))) for b in bvhs]
    g = GestureModel.from_artifact(a.model)
    kinds = [(float(f), float(v)) for f in a.floor_dbs.split(",") for v in a.voicings.split(",")]
    centers = {(f, v): float(np.concatenate([speech_activity(w, sr, g.fps, num_frames(len(w) / sr, g.fps), f, v)
                                             for _, w, sr in clips]).mean()) for f, v in kinds}
    train = set_timing(clips)
    print(f"{len(clips)} clips, mean speech activity "
          + ", ".join(f"{c:.3f} ({f:g} dB, voicing {v:g})" for (f, v), c in centers.items())
          + f"; training motion r0 {train['r0']:+.3f} speech/pause {train['speech_pause_ratio']:.2f}", flush=True)
    rows = []
    grid = [(*fv, int(lead), float(gain)) for fv in kinds for lead in a.leads.split(",") for gain in a.gains.split(",")]
    for floor, voicing, lead, gain in grid:
        if gain == 0 and any(r["gain"] == 0 for r in rows):
            continue  # gain 0 is the model without timing whatever the rest
        g.timing = SpeechTiming(gain=gain, center=centers[floor, voicing], lead=lead, sigma=a.sigma, floor_db=floor,
                                voicing=voicing)
        pairs = [(g.to_bvh(g.sample(w, sr, seed=k, smoothing=a.smoothing)[0]), w, sr)
                 for k, (_, w, sr) in enumerate(clips)]
        s = set_timing(pairs)
        rows.append({"floor_db": floor, "voicing": voicing, "lead": lead, "gain": gain, "r0": s["r0"],
                     "speech_pause_ratio": s["speech_pause_ratio"], "best_lag_s": s["best_lag_s"],
                     "score": score(s, train), "sum": sum(deviations(s, train))})
        print(f"floor {floor:g} dB voicing {voicing:g} lead {lead} gain {gain:.2f}: r0 {s['r0']:+.3f} speech/pause "
              f"{s['speech_pause_ratio']:.2f} best lag {s['best_lag_s']:+.2f} s, score {rows[-1]['score']:.2f}",
              flush=True)
    best = min(rows, key=lambda r: (r["score"], r["sum"]))  # ties (the lag alone at its limit): the sum
    info = {"command": "recipes/demo/calibrate_timing.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:])),
            "clips": [b.stem for b in bvhs], "training_motion": {"r0": train["r0"],
            "speech_pause_ratio": train["speech_pause_ratio"], "best_lag_s": train["best_lag_s"]}, "grid": rows}
    kind = best["floor_db"], best["voicing"]
    timing = SpeechTiming(gain=best["gain"], center=round(centers[kind], 4), lead=best["lead"], sigma=a.sigma,
                          floor_db=kind[0], voicing=kind[1], info=info)
    out = a.out or a.model
    digest = write_meta_field(a.model, out, "speech_timing", timing.to_dict())
    print(f"floor {kind[0]:g} dB voicing {kind[1]:g} lead {best['lead']} gain {best['gain']:g} chosen; wrote {out} "
          f"(tensors unchanged, sha256 {digest})")
    if a.json:
        a.json.write_text(json.dumps({**timing.to_dict(), "tensor_sha256": digest}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
