"""Does generated motion follow the timing of its speech? Measured independently of the model's
code (hand positions by text2behaviour/evaluation/style_measure.py's FK body frame).

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/speech_motion_timing.py \
        --train data/demo/gesture --speech data/demo/speech --ids data/demo/gesture-heldout.txt \
        [--model A.safetensors B.safetensors ...] [--wav real.wav ...] [--json out.json]

For every recording: loudness (RMS dB of +-1 motion frame of audio around each frame) and mean
hand speed per frame, each smoothed by a centred 1 s moving mean; then
- the Pearson correlation of the two at lags -2 .. +2 s (lag L: motion at t + L against speech
  at t; a peak at a negative lag means the motion leads the speech);
- the hand speed in pauses (frames more than 35 dB below the recording's loudest) and in speech.
Rows: the training motion on its own audio (every k-th of --clips training clips), each model on
that same training audio, and each model on unseen speech (--ids held-out utterances + --wav).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from text2behaviour.core.audio import read_audio  # noqa: E402
from text2behaviour.core.filters import gaussian_smooth  # noqa: E402
from text2behaviour.evaluation import style_measure as sm  # noqa: E402
from text2behaviour.evaluation.tts_metrics import level_db  # noqa: E402
from text2behaviour.gesture.bvh import BVH, read_bvh  # noqa: E402
from text2behaviour.gesture.inference import GestureModel  # noqa: E402

LAGS_S = np.round(np.arange(-2.0, 2.01, 0.25), 2)
PAUSE_DB = 35.0


def loudness(wav: np.ndarray, sr: int, n: int, fps: float) -> np.ndarray:
    """(n,) RMS level (dBFS, tts_metrics.level_db) of the audio within one motion frame either side
    of each frame's time."""
    hop = sr / fps
    return np.array([level_db(wav[max(0, int((k - 1) * hop)): int((k + 1) * hop)]) for k in range(n)])


def timing(b: BVH, wav: np.ndarray, sr: int, lowpass: float = 0.0) -> dict:
    """Lagged correlations and pause/speech hand speeds of one motion against its audio; lowpass > 0
    first smooths the joint positions over time (Gaussian, that standard deviation in frames)."""
    pos = b.positions()
    if lowpass > 0:
        pos = gaussian_smooth(pos.astype(np.float64), lowpass, axis=0)
    speed = sm.hand_kinematics(pos, b.skeleton.names, b.fps)[0].mean(1)  # (T-1,)
    loud = loudness(wav, sr, len(speed), b.fps)
    w = max(1, int(round(b.fps)))
    s, lo = sm.window_mean(speed, w), sm.window_mean(loud, w)
    corr = []
    for lag in LAGS_S:
        k = int(round(lag * b.fps))
        a, c = (s[k:], lo[: len(lo) - k]) if k >= 0 else (s[:k], lo[-k:])
        corr.append(float(np.corrcoef(a, c)[0, 1]) if len(a) > 2 * w and a.std() > 0 and c.std() > 0 else np.nan)
    pause = loud < loud.max() - PAUSE_DB
    return {"corr": corr, "pause_speed": float(speed[pause].mean()) if pause.any() else np.nan,
            "speech_speed": float(speed[~pause].mean())}


def delayed(control_windows, d: int):
    """GestureModel.control_windows with frame k given the window of frame k - d (the first frame's
    before the start): the speech features arrive d frames late."""
    def windows(wav, sr, n):
        win = np.asarray(control_windows(wav, sr, n))
        out = np.empty_like(win)
        out[d:], out[:d] = win[: max(0, n - d)], win[0]
        return out
    return windows


def summarise(rows: list[dict]) -> dict:
    c = np.nanmean([r["corr"] for r in rows], 0)
    i0 = int(np.argmin(np.abs(LAGS_S)))
    return {"n": len(rows), "corr": c.tolist(), "r_at_0": float(c[i0]), "peak_lag_s": float(LAGS_S[np.nanargmax(c)]),
            "peak_r": float(np.nanmax(c)), "pause_speed": float(np.nanmean([r["pause_speed"] for r in rows])),
            "speech_speed": float(np.nanmean([r["speech_speed"] for r in rows]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, nargs="*",
                    default=[Path("text2behaviour/assets/models/gesture-demo.safetensors")])
    ap.add_argument("--train", type=Path, required=True, help="training motion corpus (NAME.bvh + NAME.wav)")
    ap.add_argument("--speech", type=Path, required=True, help="LJSpeech-style folder (wavs/ID.wav)")
    ap.add_argument("--ids", type=Path, required=True, help="held-out utterance ids, one per line")
    ap.add_argument("--wav", type=Path, nargs="*", default=[], help="extra unseen recordings")
    ap.add_argument("--clips", type=int, default=40, help="training clips (and held-out utterances) used")
    ap.add_argument("--min-s", type=float, default=6.0, help="skip recordings shorter than this")
    ap.add_argument("--samples", type=int, default=2)
    ap.add_argument("--temperature", type=float, default=None, help="default: the model's default")
    ap.add_argument("--lowpass", type=float, default=0.0,
                    help="smooth joint positions (Gaussian sigma, frames) before the speed, for every motion")
    ap.add_argument("--delay", type=int, default=0,
                    help="feed the model the control windows of `delay` frames earlier (a diagnostic)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    kw = {} if a.temperature is None else {"temperature": a.temperature}
    train = sorted(a.train.glob("*.bvh"))
    train = [p for p in train[:: max(1, len(train) // a.clips)] if read_bvh(p).n_frames >= a.min_s * 20][: a.clips]
    ids = [x.strip() for x in a.ids.read_text().splitlines() if x.strip()]
    unseen = [read_audio(a.speech / "wavs" / f"{i}.wav") for i in ids] + [read_audio(p) for p in a.wav]
    unseen = [(w, sr) for w, sr in unseen if len(w) / sr >= a.min_s][: a.clips]
    train_audio = [read_audio(p.with_suffix(".wav")) for p in train]
    res = {"lags_s": LAGS_S.tolist(), "training motion": summarise([timing(read_bvh(p), w, sr, a.lowpass) for p, (w, sr)
                                                                    in zip(train, train_audio, strict=True)])}
    for m in a.model:
        g = GestureModel.from_artifact(m)
        if a.delay > 0:
            g.control_windows = delayed(g.control_windows, a.delay)
        for label, wavs in (("training audio", train_audio), ("unseen speech", unseen)):
            rows = [timing(g.to_bvh(x), w, sr, a.lowpass) for k, (w, sr) in enumerate(wavs)
                    for x in g.sample(w, sr, seed=10 * k, n_samples=a.samples, **kw)]
            res[f"{m.name} on {label}"] = summarise(rows)
    print(f"{len(train)} training clips, {len(unseen)} unseen recordings (>= {a.min_s:g} s), {a.samples} samples")
    print("| motion | n | r at lag 0 | peak lag (s; < 0: motion leads) | peak r | hand speed pause / speech (cm/s) |")
    print("|---|---|---|---|---|---|")
    for k, r in res.items():
        if k != "lags_s":
            print(f"| {k} | {r['n']} | {r['r_at_0']:+.2f} | {r['peak_lag_s']:+.2f} | {r['peak_r']:+.2f} | "
                  f"{r['pause_speed']:.1f} / {r['speech_speed']:.1f} |")
    print("\ncorrelation by lag (s): " + " ".join(f"{x:+.2f}" for x in LAGS_S))
    for k, r in res.items():
        if k != "lags_s":
            print(f"  {k}: " + " ".join(f"{x:+.2f}" for x in r["corr"]))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
