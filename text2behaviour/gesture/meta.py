"""GestureMeta: the metadata of a gesture model, written by training (checkpoint and release
artifact) and by default_meta (untrained models), read by GestureModel.

Each part is the dict form of its own typed class (Skeleton, RepresentationConfig via
MotionRepresentation, FeatureStats, ControlConfig, StyleQuantiles, StyleCalibration);
`parts()` rebuilds them. `style_calibration` is optional (artifacts before it: the identity), and
so is `speech_timing` (gesture/timing.py; artifacts before it: none).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.gesture.calibration import StyleCalibration
from text2behaviour.gesture.control import ControlConfig
from text2behaviour.gesture.representation import FeatureStats, MotionRepresentation
from text2behaviour.gesture.skeleton import Skeleton
from text2behaviour.gesture.style import StyleQuantiles
from text2behaviour.gesture.timing import SpeechTiming

__all__ = ["GestureMeta", "GestureParts"]


@dataclass
class GestureParts:
    """The typed objects a GestureModel runs on."""

    fps: float
    skeleton: Skeleton
    representation: MotionRepresentation
    pose_stats: FeatureStats
    control: ControlConfig
    control_stats: FeatureStats
    quantiles: StyleQuantiles
    style_names: list[str]
    root_position: np.ndarray
    calibration: StyleCalibration | None = None  # None: requested quantiles go to the model as they are
    timing: SpeechTiming | None = None  # None: the style does not move with the speech


@dataclass
class GestureMeta:
    config: dict[str, Any]  # MoGlowConfig as a dict
    name: str
    fps: float
    skeleton: dict[str, Any]
    representation: dict[str, Any]
    pose_stats: dict[str, Any]
    control: dict[str, Any]
    control_stats: dict[str, Any]
    style: dict[str, Any]  # names, window_s, left_hand, right_hand, quantiles
    root_position: list[float] | None = None
    train: dict[str, Any] | None = None  # window, frames, clips of the training run
    style_calibration: dict[str, Any] | None = None  # StyleCalibration (recipes/demo/calibrate_style.py)
    speech_timing: dict[str, Any] | None = None  # SpeechTiming (recipes/demo/calibrate_timing.py)
    extra: dict[str, Any] = field(default_factory=dict)  # artifact fields (format_version, ...)

    REQUIRED = ("config", "fps", "skeleton", "representation", "pose_stats", "control", "control_stats",
                "style")

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        for k in ("train", "style_calibration", "speech_timing"):
            if d[k] is None:
                del d[k]
        return {**self.extra, **d}

    @classmethod
    def from_dict(cls, meta: dict[str, Any], where: str = "gesture metadata") -> GestureMeta:
        missing = [k for k in cls.REQUIRED if k not in meta]
        if missing:
            raise ArtifactError(f"{where} lacks field(s) {', '.join(missing)}")
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        known = {k: v for k, v in meta.items() if k in names}
        known.setdefault("name", "untitled")
        return cls(**known, extra={k: v for k, v in meta.items() if k not in names})

    def parts(self) -> GestureParts:
        """The typed objects; ArtifactError naming what is incomplete or invalid."""
        try:
            skeleton = Skeleton.from_dict(self.skeleton)
            root = self.root_position if self.root_position is not None else skeleton.offsets[0]
            names = [str(n) for n in self.style["names"]]
            cal = None
            if self.style_calibration is not None:
                cal = StyleCalibration.from_dict(self.style_calibration)
                unknown = [n for n in cal.names if n not in names]
                if unknown:
                    raise ArtifactError(f"style calibration names unknown style {unknown[0]!r}")
            timing = None
            if self.speech_timing is not None:
                timing = SpeechTiming.from_dict(self.speech_timing)
                if timing.control not in names:
                    raise ArtifactError(f"speech timing drives unknown style {timing.control!r}")
            return GestureParts(
                fps=float(self.fps),
                skeleton=skeleton,
                representation=MotionRepresentation.from_dict(skeleton, self.representation),
                pose_stats=FeatureStats.from_dict(self.pose_stats),
                control=ControlConfig.from_dict(self.control),
                control_stats=FeatureStats.from_dict(self.control_stats),
                quantiles=StyleQuantiles.from_dict(self.style["quantiles"]),
                style_names=names,
                root_position=np.asarray(root, dtype=np.float64),
                calibration=cal,
                timing=timing,
            )
        except ArtifactError as e:
            raise ArtifactError(f"gesture metadata is invalid ({e})") from e
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, InputError) as e:
            raise ArtifactError(f"gesture metadata is incomplete or invalid ({type(e).__name__}: {e})") from e
