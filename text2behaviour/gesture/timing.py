"""Speech timing: the speech's activity drives one style control over time (issue 30).

Sampled from its own pose history, the MoGlow model does not place its activity where the speech
is (docs/gesture.md, "Does the model use the audio?"): it moves about as much in the pauses. It
does follow its style controls closely, and in training the `speed` control is the motion's own
hand speed, which rises with the speech. So the artifact may carry a `speech_timing` entry, fitted
on training recordings (recipes/demo/calibrate_timing.py), that moves the requested speed
quantile frame by frame with the speech:

    activity a_t   1 where frame t's RMS is within `floor_db` of the loudest frame so far and
                   above ABSOLUTE_FLOOR_DB dBFS, else 0; smoothed by a Gaussian of `sigma`
                   frames and taken `lead` frames ahead (the motion prepares before the stroke)
    requested q_t  = clip(q + gain * (a_t - center), 0, 1)  (q: the user's speed, 0.5 if none)

`center` is the training recordings' mean activity, so over a take as talkative as the corpus the
mean request is the user's. The result goes through the style calibration map like any style
curve. The loudest-so-far rule and the smoothing's reach (lead + 4 sigma frames, within the
control's look-ahead) make a stream compute exactly what offline sampling of the whole take does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from text2behaviour.core.config import DictMixin
from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.gesture.smoothing import gaussian_smooth

__all__ = ["SpeechTiming", "speech_activity", "check_gain", "ABSOLUTE_FLOOR_DB"]

ABSOLUTE_FLOOR_DB = -60.0  # frames quieter than this (RMS, dBFS) are never speech
_TRUNCATE = 4.0  # the Gaussian's reach in standard deviations (gaussian_smooth's)


def check_gain(gain: float | None) -> None:
    """InputError unless `gain` (a caller's speech timing gain) is None or a number >= 0."""
    if gain is not None and not (np.isfinite(gain) and gain >= 0):
        raise InputError(f"speech timing gain must be a number >= 0, got {gain}")


def frame_db(wav: np.ndarray, sr: int, fps: float, n: int) -> np.ndarray:
    """(n,) RMS in dBFS of the audio under each motion frame [t / fps, (t + 1) / fps) (past the
    audio: silence)."""
    w = np.asarray(wav, dtype=np.float64).reshape(-1)
    edges = np.round(np.arange(n + 1) * (sr / fps)).astype(np.int64)
    c = np.concatenate([[0.0], np.cumsum(w * w)])
    lo, hi = np.minimum(edges[:-1], len(w)), np.minimum(edges[1:], len(w))
    ms = np.where(hi > lo, (c[hi] - c[lo]) / np.maximum(hi - lo, 1), 0.0)
    return 10.0 * np.log10(ms + 1e-12)


def speech_activity(wav: np.ndarray, sr: int, fps: float, n: int, floor_db: float = 35.0) -> np.ndarray:
    """(n,) 0/1: frame t is speech when its RMS is within floor_db of the loudest frame up to t
    and above ABSOLUTE_FLOOR_DB."""
    db = frame_db(wav, sr, fps, n)
    if n == 0:
        return np.zeros(0)
    return ((db > np.maximum.accumulate(db) - floor_db) & (db > ABSOLUTE_FLOOR_DB)).astype(np.float64)


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0 or len(x) < 2:
        return x.copy()
    return gaussian_smooth(x, sigma)  # scipy's gaussian_filter1d(mode="nearest", truncate=4) in numpy


@dataclass
class SpeechTiming(DictMixin):
    """How the speech's activity moves a style control (module docstring)."""

    dict_name = "speech timing"

    control: str = "speed"
    gain: float = 0.0  # requested-quantile change per unit of activity (0: off)
    center: float = 0.5  # the activity the user's level stands for (the training recordings' mean)
    lead: int = 2  # frames the control runs ahead of the speech
    sigma: float = 3.0  # Gaussian smoothing of the activity, frames
    floor_db: float = 35.0
    info: dict[str, Any] = field(default_factory=dict)  # how it was fitted

    def __post_init__(self) -> None:
        ok = (np.isfinite([self.gain, self.center, self.sigma, self.floor_db]).all() and self.gain >= 0
              and 0 <= self.center <= 1 and self.sigma >= 0 and self.floor_db > 0 and int(self.lead) == self.lead
              and self.lead >= 0)
        if not ok:
            raise ArtifactError(f"speech timing: bad values (gain {self.gain!r}, center {self.center!r}, lead "
                                f"{self.lead!r}, sigma {self.sigma!r}, floor_db {self.floor_db!r})")
        self.lead = int(self.lead)

    @property
    def reach(self) -> int:
        """Frames after t whose audio the offset at frame t depends on."""
        return self.lead + int(_TRUNCATE * self.sigma + 0.5)

    def offsets(self, wav: np.ndarray, sr: int, fps: float, n: int, gain: float | None = None) -> np.ndarray:
        """(n,) gain * (smoothed activity `lead` frames ahead - center): what the requested
        quantile of `control` moves by at each frame."""
        a = _smooth(speech_activity(wav, sr, fps, n, self.floor_db), self.sigma)
        if self.lead and n:
            a = np.concatenate([a[self.lead:], np.repeat(a[-1:], min(self.lead, n))])
        return (self.gain if gain is None else gain) * (a - self.center)
