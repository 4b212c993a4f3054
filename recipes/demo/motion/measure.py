"""Figures about generated motion: realised style (hip-centric hand features, as in
StyleGestures), smoothness, and synchrony of hand speed with speech onsets."""

from __future__ import annotations

import numpy as np

from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.skeleton import fk, local_transforms

from .prosody import Prosody

__all__ = ["hands_hip_centric", "realised_style", "jerk", "onset_sync"]


def hands_hip_centric(bvh: BVH) -> tuple[np.ndarray, np.ndarray]:
    """Left and right wrist positions (frames, 3) in cm, in the Hips' frame (root removed)."""
    sk = bvh.skeleton
    r, tr = local_transforms(sk, bvh.motion)
    pos, rot = fk(sk.parents, r, tr)
    inv = np.swapaxes(rot[:, 0], -1, -2)
    out = []
    for name in ("LeftHand", "RightHand"):
        d = pos[:, sk.index(name)] - pos[:, 0]
        out.append(np.einsum("nij,nj->ni", inv, d))
    return out[0], out[1]


def realised_style(bvh: BVH) -> dict[str, float]:
    """Utterance means of: height (cm, both wrists' Y above the hips), speed (cm/s, sum of both
    wrists' speeds), radius (cm, sum of both wrists' horizontal distance from the body axis),
    symmetry (correlation of the left wrist's velocity with the mirrored right one's, -1..1)."""
    left, right = hands_hip_centric(bvh)
    fps = bvh.fps
    vl, vr = np.diff(left, axis=0) * fps, np.diff(right, axis=0) * fps
    speed = np.linalg.norm(vl, axis=-1) + np.linalg.norm(vr, axis=-1)
    radius = np.linalg.norm(left[:, [0, 2]], axis=-1) + np.linalg.norm(right[:, [0, 2]], axis=-1)
    mirrored = vr * np.array([-1.0, 1.0, 1.0])
    a, b = vl.ravel(), mirrored.ravel()
    sym = float(np.corrcoef(a, b)[0, 1]) if a.std() > 1e-6 and b.std() > 1e-6 else 0.0
    return {"height": float(np.mean((left[:, 1] + right[:, 1]) / 2)),
            "speed": float(speed.mean()) if speed.size else 0.0, "radius": float(radius.mean()), "symmetry": sym}


def jerk(bvh: BVH) -> float:
    """99th percentile of the wrists' jerk magnitude (m/s^3), hip-centric."""
    left, right = hands_hip_centric(bvh)
    fps = bvh.fps
    j = [np.linalg.norm(np.diff(h, 3, axis=0), axis=-1) * fps**3 / 100.0 for h in (left, right)]
    j = np.concatenate(j)
    return float(np.percentile(j, 99)) if j.size else 0.0


def _peaks(x: np.ndarray, distance: int, height: float) -> np.ndarray:
    from scipy.signal import find_peaks

    return find_peaks(x, distance=max(1, distance), height=height)[0]


def onset_sync(bvh: BVH, pros: Prosody, tol: float = 0.15, rng: np.random.Generator | None = None) -> dict[str, float]:
    """How hand-speed peaks line up with speech energy onsets.

    Onsets: peaks of the onset-strength envelope in speech, >= 0.25 s apart, above its 75th
    percentile. Strokes: hand-speed peaks (sum of both wrists) >= 0.25 s apart, above the 75th
    percentile of hand speed.
    hit_rate: fraction of strokes within `tol` s of an onset; chance: the same with the onsets
    circularly shifted at random (mean of 50 shifts);
    xcorr / lag_s: the largest correlation of hand speed with the onset envelope over lags of
    -0.5..0.5 s, and its lag (positive: the hands move first); corr0: at lag 0;
    speech_speed / silence_speed: mean hand speed (cm/s) while speech is active / inactive.
    """
    rng = rng or np.random.default_rng(0)
    left, right = hands_hip_centric(bvh)
    fps = bvh.fps
    sp = np.linalg.norm(np.diff(left, axis=0), axis=-1) + np.linalg.norm(np.diff(right, axis=0), axis=-1)
    sp = np.concatenate([[0.0], sp]) * fps
    tm = (np.arange(sp.size) - 0.5) / fps  # speed between frames k-1 and k
    env_full = pros.onset * pros.active
    env = np.interp(tm, pros.times, env_full)
    act = np.interp(tm, pros.times, pros.active.astype(float)) > 0.5
    out: dict[str, float] = {}
    if pros.active.any():
        on = pros.times[_peaks(env_full, int(0.25 * pros.rate), np.percentile(env_full[pros.active], 75))]
        pk = _peaks(sp, int(0.25 * fps), np.percentile(sp, 75))
        out.update(strokes=int(pk.size), onsets=int(on.size))
        if pk.size and on.size:
            def hits(onsets):
                return float(np.mean(np.min(np.abs(tm[pk][:, None] - onsets[None]), axis=1) <= tol))
            dur = pros.duration
            out["hit_rate"] = hits(on)
            out["chance"] = float(np.mean([hits((on + rng.uniform(0, dur)) % dur) for _ in range(50)]))
    best, lag = -1.0, 0.0
    for k in range(-int(0.5 * fps), int(0.5 * fps) + 1):
        a, b = (sp[: sp.size + k], env[-k:]) if k < 0 else (sp[k:], env[: env.size - k])
        if a.size > 3 and a.std() > 0 and b.std() > 0:
            c = float(np.corrcoef(a, b)[0, 1])
            if k == 0:
                out["corr0"] = c
            if c > best:
                best, lag = c, -k / fps
    out["xcorr"], out["lag_s"] = best, lag
    out["speech_speed"] = float(sp[act].mean()) if act.any() else 0.0
    out["silence_speed"] = float(sp[~act].mean()) if (~act).any() else 0.0
    return out
