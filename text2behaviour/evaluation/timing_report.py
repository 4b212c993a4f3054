"""Does the motion move with the speech, and does the body below the waist live? The timing and
lower-body section of `t2b evaluate gesture`, computed without the gesture model's code: hand
speed and joint positions by the BVH's forward kinematics, loudness as RMS dBFS and speech onsets
by librosa's onset detector on the waveform (never the model's control features).

Per set of (BVH, audio) pairs:
- loudness / hand-speed correlation over lags -1 .. +1 s (1 s moving means; the mean r over
  files), its value at lag 0 and the best lag (speech_timing.timing_stats);
- hand speed in speech / in silent pauses (speech_timing.pauses: 0.25 s or more, 20 dB below the
  file's speech level), pooled over the set's frames;
- beat alignment (Li et al. 2021's BeatAlign, as BEAT uses it for gesture): each kinematic beat
  (a local minimum of hand speed, the end of a stroke) scores exp(-d^2 / (2 sigma^2)) with d its
  distance to the nearest speech onset, sigma 0.1 s; the file's score is the mean. Against the
  same motion paired with the other files' audio (the shuffled-pairing baseline; never a file
  with the same audio, as the other samples of one recording are), with a
  bootstrap 95 % interval over files of the difference;
- lower body: sd over each file of the hips' position (cm, the per-axis sds' norm) and of the
  rotation angle of the hips and of each leg joint about its mean (degrees); foot sliding (the
  ankle's horizontal speed while the foot's lowest point is within 2 cm of the floor, y = 0) and
  the floor distance of a planted foot (the 95th percentile of |lowest point| while the ankle
  moves slower than 2 cm/s).
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np

from text2behaviour.evaluation.speech_timing import LAGS_S, timing_stats
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.feet import find_legs, in_subtree

__all__ = ["SIGMA_S", "speech_onsets", "kinematic_beats", "beat_align", "lower_body", "set_timing",
           "format_timing"]

SIGMA_S = 0.1  # BeatAlign's tolerance
CONTACT_CM = 2.0  # a foot whose lowest point is this close to the floor is in contact
PLANTED_CM_S = 2.0  # and an ankle slower than this (horizontally) is planted: its floor distance counts


def speech_onsets(wav: np.ndarray, sr: int) -> np.ndarray:
    """Onset times (s) of the speech by librosa's spectral-flux onset detector."""
    import librosa

    x = np.asarray(wav, dtype=np.float32).reshape(-1)
    if len(x) < 2048 or not np.any(x):
        return np.zeros(0)
    return librosa.onset.onset_detect(y=x, sr=sr, units="time", backtrack=False)


def kinematic_beats(speed: np.ndarray, fps: float, min_drop: float = 0.1) -> np.ndarray:
    """Times (s) of local minima of hand speed (value k: between frames k and k + 1) lying at
    least `min_drop` of the file's speed range below the highest speed within 1 s on each side."""
    s = np.asarray(speed, np.float64)
    if len(s) < 3:
        return np.zeros(0)
    drop, w = min_drop * float(s.max() - s.min()), max(1, int(round(fps)))
    out = [(k + 0.5) / fps for k in range(1, len(s) - 1)
           if s[k] <= s[k - 1] and s[k] < s[k + 1]
           and min(s[max(0, k - w) : k].max(), s[k + 1 : k + 1 + w].max()) - s[k] >= drop]
    return np.array(out)


def beat_align(beats: np.ndarray, onsets: np.ndarray, sigma: float = SIGMA_S) -> float:
    """Mean over kinematic beats of exp(-d^2 / 2 sigma^2), d the distance to the nearest onset."""
    if len(beats) == 0 or len(onsets) == 0:
        return math.nan
    d = np.abs(np.asarray(beats)[:, None] - np.asarray(onsets)[None, :]).min(1)
    return float(np.exp(-(d**2) / (2 * sigma**2)).mean())


def _angle_sd(rots: np.ndarray) -> float:
    """sd (degrees) of the rotation angle of (T, 3, 3) rotations about their chordal mean."""
    u, _, vt = np.linalg.svd(rots.mean(0))
    mean = u @ vt
    rel = np.einsum("ji,tjk->tik", mean, rots)
    ang = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)))
    return float(np.sqrt(np.mean(ang**2)))


def lower_body(bvh: BVH) -> dict[str, Any]:
    """sd of the hips' position and of the hips' and each leg joint's rotation over the file;
    foot sliding and floor distance in contact (module docstring). Empty without legs."""
    from text2behaviour.gesture.skeleton import fk, local_transforms

    sk = bvh.skeleton
    pos, rot = fk(sk.parents, *local_transforms(sk, bvh.motion))
    out: dict[str, Any] = {"hips_position_sd": float(np.linalg.norm(pos[:, 0].std(0))),
                           "rotation_sd": {sk.names[0]: _angle_sd(rot[:, 0])}}
    slides, lows = [], []
    for leg in find_legs(sk):  # the planter's rule: Left/Right UpLeg, Leg, Foot
        for j in leg:
            out["rotation_sd"][sk.names[j]] = _angle_sd(np.einsum("tji,tjk->tik", rot[:, sk.parents[j]], rot[:, j]))
        foot = leg[2]
        below = [foot] + [j for j in range(len(sk.names)) if in_subtree(sk.parents, j, foot)]
        low = pos[:, below, 1].min(1)
        contact = low <= CONTACT_CM
        v = np.linalg.norm(np.diff(pos[:, foot][:, [0, 2]], axis=0), axis=1) * bvh.fps
        both = contact[1:] & contact[:-1]
        if both.any():
            slides.append(v[both])
        planted = np.r_[v, v[-1:]] < PLANTED_CM_S if len(v) else np.zeros(len(low), bool)
        lows.append(low[planted])
    if slides:
        out["foot_slide_cm_s"] = float(np.concatenate(slides).mean())
        out["contact_share"] = float(sum(len(s) for s in slides) / (2 * max(len(pos) - 1, 1)))
    planted = np.concatenate(lows) if lows else np.zeros(0)
    if len(planted):
        out["foot_floor_cm"] = float(np.percentile(np.abs(planted), 95))
    return out


def _digest(wav: np.ndarray, sr: int) -> bytes:
    return hashlib.blake2b(np.ascontiguousarray(wav).tobytes() + str(sr).encode(), digest_size=16).digest()


def set_timing(pairs: list[tuple[BVH, np.ndarray, int]], n_boot: int = 1000, seed: int = 0) -> dict[str, Any]:
    """The timing and lower-body figures of one set of (bvh, wav, sr) pairs (module docstring)."""
    stats = [timing_stats(b, w, sr) for b, w, sr in pairs]
    corr = np.nanmean(np.stack([s["corr"] for s in stats]), axis=0)
    hand = np.concatenate([s["hand"] for s in stats])
    pause = np.concatenate([s["pause"] for s in stats])
    ps = float(hand[pause].mean()) if pause.any() else math.nan
    ratio = float(hand[~pause].mean()) / ps if ps > 0 and (~pause).any() else math.inf if ps == 0 else math.nan
    onsets = [speech_onsets(w, sr) for _, w, sr in pairs]
    beats = [kinematic_beats(s["hand"], b.fps) for s, (b, _, _) in zip(stats, pairs, strict=True)]
    ba = np.array([beat_align(b, o) for b, o in zip(beats, onsets, strict=True)])
    n = len(pairs)
    shuffled = np.full(n, math.nan)
    audio = [_digest(w, sr) for _, w, sr in pairs]  # several samples of one recording share its audio
    for i in range(n):  # each motion against every other recording's audio, cut to the motion's length
        dur = len(stats[i]["hand"]) / pairs[i][0].fps
        other = [beat_align(beats[i], onsets[j][onsets[j] < dur]) for j in range(n) if audio[j] != audio[i]]
        shuffled[i] = np.nanmean(other) if other else math.nan
    diff = ba - shuffled
    ok = np.isfinite(diff)
    ci = [math.nan, math.nan]
    if ok.sum() >= 2:
        rng = np.random.default_rng(seed)
        d = diff[ok]
        boot = d[rng.integers(0, len(d), (n_boot, len(d)))].mean(1)
        ci = [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))]
    lb = [lower_body(b) for b, _, _ in pairs]
    lower: dict[str, Any] = {}
    if lb and len(lb[0]["rotation_sd"]) > 1:  # the skeleton has legs (feet figures where they touch the floor)
        lower = {"hips_position_sd": float(np.mean([x["hips_position_sd"] for x in lb])),
                 "rotation_sd": {k: float(np.mean([x["rotation_sd"][k] for x in lb])) for k in lb[0]["rotation_sd"]},
                 "foot_slide_cm_s": _nan_mean([x.get("foot_slide_cm_s", math.nan) for x in lb]),
                 "foot_floor_cm": _nan_max([x.get("foot_floor_cm", math.nan) for x in lb])}
    ok_lag = np.isfinite(corr)
    return {"files": n, "lags_s": [float(v) for v in LAGS_S], "corr": [float(v) for v in corr],
            "r0": float(corr[int(np.argmin(np.abs(LAGS_S)))]),
            "best_lag_s": float(LAGS_S[ok_lag][np.argmax(corr[ok_lag])]) if ok_lag.any() else math.nan,
            "speech_pause_ratio": ratio, "speech_speed": float(hand[~pause].mean()),
            "pause_speed": ps,
            "beat_align": float(np.nanmean(ba)), "beat_align_shuffled": float(np.nanmean(shuffled)),
            "beat_align_diff_ci95": ci, "lower_body": lower,
            "_curves": (stats[0]["loud"], stats[0]["speed"], pairs[0][0].fps)}


def _nan_mean(v: list[float]) -> float:
    v = [x for x in v if math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def _nan_max(v: list[float]) -> float:
    v = [x for x in v if math.isfinite(x)]
    return float(np.max(v)) if v else math.nan


def _f(v, nd: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def format_timing(sets: dict[str, dict[str, Any]]) -> list[str]:
    """Markdown lines of the timing and lower-body tables (one row per set)."""
    lines = ["", "## Timing against the speech", "",
             "Loudness (RMS dB) against hand speed, 1 s moving means, mean r over files; hand speed in speech / "
             f"in pauses; BeatAlign (sigma {SIGMA_S:g} s) against the shuffled pairing, bootstrap 95 % interval "
             "of the difference.", "",
             "| set | files | r at lag 0 | best lag (s) | speech / pause hand speed (cm/s) | ratio | BeatAlign | "
             "shuffled | difference 95 % CI |", "|---|---|---|---|---|---|---|---|---|"]
    for n, t in sets.items():
        lo, hi = t["beat_align_diff_ci95"]
        lines.append(f"| {n} | {t['files']} | {_f(t['r0'])} | {_f(t['best_lag_s'])} | {_f(t['speech_speed'], 1)} / "
                     f"{_f(t['pause_speed'], 1)} | {_f(t['speech_pause_ratio'])} | {_f(t['beat_align'], 3)} | "
                     f"{_f(t['beat_align_shuffled'], 3)} | {_f(lo, 3)} .. {_f(hi, 3)} |")
    lines += ["", "| set | r at lags " + " ".join(f"{v:+.2f}" for v in LAGS_S) + " |", "|---|---|"]
    lines += [f"| {n} | " + " ".join(_f(v) for v in t["corr"]) + " |" for n, t in sets.items()]
    low = {n: t["lower_body"] for n, t in sets.items() if t.get("lower_body")}
    if low:
        joints = list(next(iter(low.values()))["rotation_sd"])
        lines += ["", "## Lower body", "",
                  "sd over each file, mean over files: hips position (cm), rotation angles (degrees); foot sliding "
                  f"(ankle's horizontal speed while the foot is within {CONTACT_CM:g} cm of the floor) and a planted "
                  "foot's floor distance (95th percentile).", "",
                  "| set | hips position | " + " | ".join(joints) + " | foot sliding (cm/s) | floor distance (cm) |",
                  "|---|---|" + "---|" * len(joints) + "---|---|"]
        for n, lb in low.items():
            lines.append(f"| {n} | {_f(lb['hips_position_sd'])} | "
                         + " | ".join(_f(lb["rotation_sd"].get(j)) for j in joints)
                         + f" | {_f(lb['foot_slide_cm_s'])} | {_f(lb['foot_floor_cm'])} |")
    return lines
