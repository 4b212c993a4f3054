"""A small humanoid skeleton and smooth synthetic motion, for tests, benchmarks and examples.

Y is up, the character faces +Z and its left is +X; units are centimetres. The hips carry six
channels (Xposition Yposition Zposition Zrotation Xrotation Yrotation), every other joint three
rotation channels in ZXY order; hands and the head end in End Sites.
"""

from __future__ import annotations

import numpy as np

from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.skeleton import Skeleton

__all__ = ["humanoid_skeleton", "synthetic_motion"]

_ROT = ["Zrotation", "Xrotation", "Yrotation"]


def humanoid_skeleton(orders: str = "ZXY") -> Skeleton:
    """The 23-joint (incl. 5 End Sites) humanoid described in the module docstring."""
    spec = [  # name, parent, offset
        ("Hips", None, (0.0, 95.0, 0.0)),
        ("Spine", "Hips", (0.0, 10.0, 0.0)),
        ("Spine1", "Spine", (0.0, 15.0, 0.0)),
        ("Neck", "Spine1", (0.0, 20.0, 0.0)),
        ("Head", "Neck", (0.0, 10.0, 0.0)),
        ("Head_End", "Head", (0.0, 15.0, 0.0)),
        ("LeftShoulder", "Spine1", (5.0, 17.0, 0.0)),
        ("LeftArm", "LeftShoulder", (13.0, 0.0, 0.0)),
        ("LeftForeArm", "LeftArm", (28.0, 0.0, 0.0)),
        ("LeftHand", "LeftForeArm", (25.0, 0.0, 0.0)),
        ("LeftHand_End", "LeftHand", (8.0, 0.0, 0.0)),
        ("RightShoulder", "Spine1", (-5.0, 17.0, 0.0)),
        ("RightArm", "RightShoulder", (-13.0, 0.0, 0.0)),
        ("RightForeArm", "RightArm", (-28.0, 0.0, 0.0)),
        ("RightHand", "RightForeArm", (-25.0, 0.0, 0.0)),
        ("RightHand_End", "RightHand", (-8.0, 0.0, 0.0)),
        ("LeftUpLeg", "Hips", (9.0, 0.0, 0.0)),
        ("LeftLeg", "LeftUpLeg", (0.0, -43.0, 0.0)),
        ("LeftFoot", "LeftLeg", (0.0, -42.0, 0.0)),
        ("LeftFoot_End", "LeftFoot", (0.0, -5.0, 12.0)),
        ("RightUpLeg", "Hips", (-9.0, 0.0, 0.0)),
        ("RightLeg", "RightUpLeg", (0.0, -43.0, 0.0)),
        ("RightFoot", "RightLeg", (0.0, -42.0, 0.0)),
        ("RightFoot_End", "RightFoot", (0.0, -5.0, 12.0)),
    ]
    names = [s[0] for s in spec]
    rot = [f"{a}rotation" for a in orders]
    end = [n.endswith("_End") for n in names]
    channels = [
        (["Xposition", "Yposition", "Zposition"] + rot) if i == 0 else ([] if end[i] else list(rot))
        for i in range(len(names))
    ]
    return Skeleton(
        names=names,
        parents=[-1 if p is None else names.index(p) for _, p, _ in spec],
        offsets=np.array([o for _, _, o in spec]),
        channels=channels,
        end_site=end,
    )


def synthetic_motion(
    n_frames: int, fps: float = 20.0, seed: int = 0, amplitude: float = 25.0, skeleton: Skeleton | None = None
) -> BVH:
    """Smooth random motion: each rotation channel a sum of three sinusoids (degrees), the root
    drifting slowly. Deterministic in `seed`."""
    sk = skeleton or humanoid_skeleton()
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None] / fps
    m = sk.rest_motion(n_frames)
    for j in range(sk.n_joints):
        cols = sk.rotation_columns(j)
        if not cols:
            continue
        f = rng.uniform(0.1, 1.5, (3, 3))
        ph = rng.uniform(0, 2 * np.pi, (3, 3))
        amp = rng.uniform(0.2, 1.0, (3, 3)) * amplitude / 3
        m[:, cols] = (amp[None] * np.sin(2 * np.pi * f[None] * t[..., None] + ph[None])).sum(-1)
    pc = sk.position_columns(0)
    if pc:
        m[:, pc] += np.cumsum(rng.normal(0, 0.2, (n_frames, 3)), axis=0) * [1, 0.1, 1]
    return BVH(sk, 1.0 / fps, m)


def synthetic_corpus(folder, n_clips: int = 2, seconds: float = 4.0, fps: float = 40.0,
                     sample_rate: int = 16000, seed: int = 0) -> list:
    """Write `n_clips` paired clip_XX.bvh + clip_XX.wav files whose arm motion follows the
    loudness of the audio (noise bursts); returns the BVH paths. For tests and benchmarks."""
    from pathlib import Path

    from text2behaviour.core.audio import write_wav
    from text2behaviour.gesture.bvh import write_bvh

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n_clips):
        rng = np.random.default_rng(seed + i)
        n = int(round(seconds * fps))
        b = synthetic_motion(n, fps=fps, seed=seed + 100 + i, amplitude=10.0)
        t = np.arange(n) / fps
        env = (np.sin(2 * np.pi * rng.uniform(0.2, 0.6) * t + rng.uniform(0, 6)) > 0).astype(float)
        env = np.convolve(env, np.ones(5) / 5, mode="same")
        for side, sign in (("Left", 1.0), ("Right", -1.0)):
            a = b.get_euler(f"{side}ForeArm")
            a[:, 0] += sign * 60.0 * env * np.sin(2 * np.pi * 1.5 * t)
            b.set_euler(f"{side}ForeArm", a)
        ts = np.arange(int(round(seconds * sample_rate))) / sample_rate
        e_s = np.interp(ts, t, env)
        wav = (0.3 * e_s * rng.standard_normal(len(ts)) + 1e-3 * rng.standard_normal(len(ts))).astype(np.float32)
        p = out / f"clip_{i:02d}.bvh"
        write_bvh(p, b)
        write_wav(out / f"clip_{i:02d}.wav", wav, sample_rate)
        paths.append(p)
    return paths
