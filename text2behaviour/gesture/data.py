"""`t2b prepare gesture`: a folder of paired BVH + wav files -> manifest.jsonl, stats.json and
per-clip cached .npy features (Piper-style: training never parses BVH or audio).

For each `name.bvh` with a `name.wav` beside it (searched recursively; t2b's extra samples
`name_2.bvh`, `name_3.bvh` ... pair with `name.wav` when they have no audio of their own):
- the motion is brought to `fps` (an integer ratio keeps *every* phase as a separate clip,
  e.g. 60 -> 20 fps gives three clips; other ratios are resampled by slerp);
- each clip (and its left/right mirror when `mirror`) is encoded with the motion
  representation (cache/<id>.pose.npy, float32 (frames, dim)) and its style features
  (cache/<id>.style.npy, float64 (frames, S), physical units);
- speech control features at the clip's frame times (cache/<id>.control.npy, shared by a
  clip and its mirror).

Memory does not grow with the corpus: statistics are accumulated file by file (sums and
sums of squares; style quantiles from fixed-size histograms in a second pass over the cached
style arrays) and manifest lines are written as they are produced.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from text2behaviour.core.config import to_dict
from text2behaviour.core.errors import InputError
from text2behaviour.core.io import atomic_path, ensure_dir, write_json_atomic, write_npy_atomic
from text2behaviour.gesture.augment import downsample_phases, mirror, resample
from text2behaviour.gesture.bvh import BVH, read_bvh
from text2behaviour.gesture.control import ControlConfig, speech_features
from text2behaviour.gesture.representation import (
    FeatureStats,
    MotionRepresentation,
    RepresentationConfig,
)
from text2behaviour.gesture.style import (
    QuantileHistogram,
    StyleConfig,
    StyleQuantiles,
    style_features,
)

__all__ = ["GestureDataConfig", "find_pairs", "prepare_gesture", "load_prepared"]


@dataclass
class GestureDataConfig:
    fps: float = 20.0
    mirror: bool = True
    all_phases: bool = True  # integer downsampling: keep every phase as its own clip
    representation: RepresentationConfig = field(default_factory=RepresentationConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    style: StyleConfig = field(default_factory=StyleConfig)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 0 < self.fps <= 1000):
            raise InputError(f"fps must be a number in (0, 1000], got {self.fps}")


_AUDIO = (".wav", ".WAV", ".flac")
_SAMPLE = re.compile(r"^(.+)_(\d+)$")  # t2b's extra samples: NAME_2.bvh, NAME_3.bvh ... of NAME.wav


def _audio_beside(b: Path) -> Path | None:
    """NAME.wav (or .WAV, .flac) for NAME.bvh; for an extra sample NAME_K.bvh (K >= 2) that
    has no audio of its own, the recording NAME.wav it was made for."""
    for stem in (b.stem, *([m.group(1)] if (m := _SAMPLE.match(b.stem)) and int(m.group(2)) >= 2 else [])):
        w = next((b.with_name(stem + s) for s in _AUDIO if b.with_name(stem + s).exists()), None)
        if w is not None:
            return w
    return None


def find_pairs(corpus: str | os.PathLike) -> list[tuple[Path, Path]]:
    """(bvh, wav) pairs under `corpus`, sorted; InputError when a BVH has no wav beside it.
    t2b's own multi-sample outputs pair too: NAME_2.bvh ... with NAME.wav."""
    root = Path(corpus)
    if not root.is_dir():
        raise InputError(f"{root}: corpus folder not found")
    pairs = []
    for b in sorted(root.rglob("*.bvh")):
        w = _audio_beside(b)
        if w is None:
            raise InputError(f"{b}: no audio file {b.with_suffix('.wav').name} beside it")
        pairs.append((b, w))
    if not pairs:
        raise InputError(f"{root}: no .bvh files found")
    return pairs


def _clips(bvh: BVH, fps: float, all_phases: bool) -> list[tuple[float, BVH]]:
    ratio = bvh.fps / fps
    if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
        ph = downsample_phases(bvh, int(round(ratio)))
        return ph if all_phases else ph[:1]
    return [(0.0, resample(bvh, fps))]


def prepare_gesture(corpus: str | os.PathLike, out_dir: str | os.PathLike,
                    cfg: GestureDataConfig | None = None, log=None) -> Path:
    """Prepare `corpus` into `out_dir`; returns the manifest path. `log(msg)` reports progress."""
    from text2behaviour.core.audio import read_audio

    cfg = cfg or GestureDataConfig()
    out = ensure_dir(out_dir)
    cache = ensure_dir(out / "cache")
    pairs = find_pairs(corpus)
    skel = rep = None
    n_pose = 0
    s1 = s2 = c1 = c2 = None
    root_sum = np.zeros(3)
    st_lo = st_hi = None
    entries = 0
    manifest = out / "manifest.jsonl"
    with atomic_path(manifest, suffix=".jsonl") as tmp, open(tmp, "w", encoding="utf-8") as mf:
        for bpath, wpath in pairs:
            bvh = read_bvh(bpath)
            if skel is None:
                skel = bvh.skeleton
                rep = MotionRepresentation(skel, cfg.representation)
            elif bvh.skeleton.names != skel.names or bvh.skeleton.channels != skel.channels:
                raise InputError(f"{bpath}: skeleton differs from {pairs[0][0].name} (joint names or channels)")
            wav, sr = read_audio(wpath)
            for k, (offset, clip) in enumerate(_clips(bvh, cfg.fps, cfg.all_phases)):
                if clip.n_frames < 2:
                    continue
                base = f"{bpath.stem}_p{k}"
                ctrl = speech_features(wav, sr, cfg.fps, cfg.control, n_frames=clip.n_frames, offset_s=offset)
                write_npy_atomic(cache / f"{base}.control.npy", ctrl)
                c64 = ctrl.astype(np.float64)
                c1 = c64.sum(0) if c1 is None else c1 + c64.sum(0)
                c2 = (c64 * c64).sum(0) if c2 is None else c2 + (c64 * c64).sum(0)
                for mirrored in (False, True) if cfg.mirror else (False,):
                    v = mirror(clip) if mirrored else clip
                    cid = base + ("_m" if mirrored else "")
                    pose = rep.encode(v)
                    style = style_features(v, cfg.style)
                    write_npy_atomic(cache / f"{cid}.pose.npy", pose)
                    write_npy_atomic(cache / f"{cid}.style.npy", style)
                    p64 = pose.astype(np.float64)
                    s1 = p64.sum(0) if s1 is None else s1 + p64.sum(0)
                    s2 = (p64 * p64).sum(0) if s2 is None else s2 + (p64 * p64).sum(0)
                    n_pose += len(pose)
                    root_sum += v.get_root_position().sum(0)
                    lo, hi = style.min(0), style.max(0)
                    st_lo = lo if st_lo is None else np.minimum(st_lo, lo)
                    st_hi = hi if st_hi is None else np.maximum(st_hi, hi)
                    rec = {"id": cid, "bvh": str(bpath), "wav": str(wpath), "frames": int(len(pose)),
                           "phase": k, "offset_s": offset, "mirrored": mirrored,
                           "pose": f"cache/{cid}.pose.npy", "style": f"cache/{cid}.style.npy",
                           "control": f"cache/{base}.control.npy"}
                    mf.write(json.dumps(rec) + "\n")
                    entries += 1
            if log:
                log(f"{bpath.name}: {bvh.n_frames} frames at {bvh.fps:g} fps")
    if entries == 0:
        raise InputError(f"{corpus}: no clip with at least 2 frames at {cfg.fps} fps")
    pose_stats = FeatureStats.from_moments(n_pose, s1, s2)
    n_ctrl = n_pose // (2 if cfg.mirror else 1)
    ctrl_stats = FeatureStats.from_moments(n_ctrl, c1, c2)
    ctrl_stats.keep[:] = True  # control channels are never dropped (silence must stay visible)
    ctrl_stats.std[:] = np.where(ctrl_stats.std > 1e-6, ctrl_stats.std, 1.0)
    hist = QuantileHistogram(st_lo, st_hi)
    with open(manifest, encoding="utf-8") as mf:
        for line in mf:
            hist.add(np.load(out / json.loads(line)["style"]))
    levels = np.linspace(0, 1, 101)
    quant = StyleQuantiles(list(cfg.style.names), levels, hist.table(levels))
    stats = {
        "fps": cfg.fps,
        "skeleton": skel.to_dict(),
        "representation": rep.to_dict(),
        "pose_stats": pose_stats.to_dict(),
        "control": cfg.control.to_dict(),
        "control_stats": ctrl_stats.to_dict(),
        "style": {**to_dict(cfg.style), "quantiles": quant.to_dict()},
        "root_position": (root_sum / n_pose).tolist(),
        "frames": n_pose,
        "clips": entries,
        "data_config": to_dict(cfg),
    }
    write_json_atomic(out / "stats.json", stats)
    return manifest


def load_prepared(data_dir: str | os.PathLike) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(stats, manifest records) of a prepared folder."""
    d = Path(data_dir)
    sp, mp = d / "stats.json", d / "manifest.jsonl"
    for p in (sp, mp):
        if not p.is_file():
            raise InputError(f"{d}: not a prepared gesture folder ({p.name} missing); run t2b prepare gesture")
    stats = json.loads(sp.read_text(encoding="utf-8"))
    recs = [json.loads(x) for x in mp.read_text(encoding="utf-8").splitlines() if x.strip()]
    return stats, recs
