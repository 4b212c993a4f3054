"""Speech timing: the speech's activity drives one style control over time (issue 30).

Sampled from its own pose history, the MoGlow model does not place its activity where the speech
is (docs/gesture.md, "Does the model use the audio?"): it moves about as much in the pauses. It
does follow its style controls closely, and in training the `speed` control is the motion's own
hand speed, which rises with the speech. So the artifact may carry a `speech_timing` entry, fitted
on training recordings (recipes/demo/calibrate_timing.py), that moves the requested speed
quantile frame by frame with the speech:

    activity a_t   1 where frame t's RMS is within `floor_db` of the loudest frame so far and
                   above ABSOLUTE_FLOOR_DB dBFS (and, when `voicing` > 0, a frame within
                   `voicing_frames` of t is voiced: its normalised autocorrelation peaks above
                   `voicing` at a pitch of 65-400 Hz; so a breath or noise in a pause is not
                   speech), else 0; smoothed by a Gaussian of `sigma` frames and taken `lead`
                   frames ahead (the motion prepares before the stroke)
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
from text2behaviour.core.filters import gaussian_smooth

__all__ = ["SpeechTiming", "TimingStream", "speech_activity", "frame_voicing", "check_gain", "ABSOLUTE_FLOOR_DB"]

ABSOLUTE_FLOOR_DB = -60.0  # frames quieter than this (RMS, dBFS) are never speech
PITCH_HZ = (65.0, 400.0)  # the voicing's pitch range (lags of its autocorrelation)
VOICING_SR = 8000  # the voicing analyses block means down to at least this rate
VOICING_CHUNK = 512  # frames per FFT batch of the voicing
_TRUNCATE = 4.0  # the Gaussian's reach in standard deviations (gaussian_smooth's)


def check_gain(gain: float | None) -> None:
    """InputError unless `gain` (a caller's speech timing gain) is None or a number >= 0."""
    if gain is not None and not (np.isfinite(gain) and gain >= 0):
        raise InputError(f"speech timing gain must be a number >= 0, got {gain}")


def frame_db(wav: np.ndarray, sr: int, fps: float, n: int, first: int = 0, start: int = 0) -> np.ndarray:
    """(n,) RMS in dBFS of the audio under each motion frame [t / fps, (t + 1) / fps) (past the
    audio: silence). first, start: frames first.. of a take of which `wav` is the part from sample
    `start` on (at or before frame first's first sample)."""
    w = np.asarray(wav, dtype=np.float64).reshape(-1)
    edges = _edges(sr, fps, first, n) - start
    c = np.concatenate([[0.0], np.cumsum(w * w)])
    lo, hi = np.minimum(edges[:-1], len(w)), np.minimum(edges[1:], len(w))
    ms = np.where(hi > lo, (c[hi] - c[lo]) / np.maximum(hi - lo, 1), 0.0)
    return 10.0 * np.log10(ms + 1e-12)


def _edges(sr: int, fps: float, first: int, n: int) -> np.ndarray:
    """(n + 1,) the first samples of frames first .. first + n (the last: the end of the last)."""
    return np.round((first + np.arange(n + 1)) * (sr / fps)).astype(np.int64)


def frame_voicing(wav: np.ndarray, sr: int, fps: float, n: int, first: int = 0, start: int = 0) -> np.ndarray:
    """(n,) the voicing of the audio under each motion frame: the largest normalised
    autocorrelation (each lag's product over the two overlapping parts' energies) at a lag of one
    period of PITCH_HZ; about 0.7-1 on vowels, under 0.4 on breaths and noise. The window is
    frame_db's samples of the frame, or (frames shorter than two of the longest periods) as many
    samples ending where the frame ends: never audio after the frame. 0 past the audio. At
    sample rates of 16 kHz and more the audio is first reduced by block means (VOICING_SR).
    first, start: frames first.. of a take of which `wav` is the part from sample `start` on (a
    multiple of voicing_block(sr), at or before the windows' first samples: TimingStream).
    """
    w = np.asarray(wav, dtype=np.float64).reshape(-1)
    q = voicing_block(sr)  # the pitch range needs no more: block means of q samples
    w = w[: len(w) // q * q].reshape(-1, q).mean(axis=1)
    edges = np.minimum((_edges(sr, fps, first, n) - start) // q, len(w))
    lo, hi = int(sr / q / PITCH_HZ[1]), int(sr / q / PITCH_HZ[0])
    ends = edges[1:]
    starts = np.maximum(0, ends - np.maximum(np.diff(edges), 2 * hi))
    starts = np.where(ends > edges[:-1], starts, ends)  # a frame past the audio has no window
    lens = ends - starts
    out = np.zeros(n)
    ok = np.flatnonzero(lens >= 2 * hi)
    if not len(ok):
        return out
    width = int(lens[ok].max())
    nfft = 1 << int(np.ceil(np.log2(2 * width)))
    k = np.arange(lo, hi + 1)[None, :]
    for part in np.array_split(ok, -(-len(ok) // VOICING_CHUNK)):  # bounded memory on long takes
        m = lens[part, None]
        valid = np.arange(width)[None, :] < m
        x = np.where(valid, w[np.minimum(starts[part, None] + np.arange(width)[None, :], len(w) - 1)], 0.0)
        x = np.where(valid, x - x.sum(1, keepdims=True) / m, 0.0)
        r = np.fft.irfft(np.abs(np.fft.rfft(x, nfft, axis=1)) ** 2, nfft, axis=1)[:, lo:hi + 1]
        c = np.cumsum(x * x, axis=1)
        head = np.take_along_axis(c, m - k - 1, axis=1)  # energy of x[0 : m-k]
        tail = np.take_along_axis(c, m - 1 + 0 * k, axis=1) - np.take_along_axis(c, k - 1 + 0 * m, axis=1)
        out[part] = np.max(r / np.sqrt(np.maximum(head * tail, 1e-30)), axis=1)
    return out


def voicing_block(sr: int) -> int:
    """Samples per block mean of frame_voicing at this sample rate."""
    return max(1, int(sr // VOICING_SR))


def voicing_reach(sr: int) -> int:
    """Samples before a frame's first sample that its voicing window may read."""
    q = voicing_block(sr)
    return 2 * int(sr / q / PITCH_HZ[0]) * q + q


def speech_activity(wav: np.ndarray, sr: int, fps: float, n: int, floor_db: float = 35.0, voicing: float = 0.0,
                    voicing_frames: int = 2) -> np.ndarray:
    """(n,) 0/1: frame t is speech when its RMS is within floor_db of the loudest frame up to t
    and above ABSOLUTE_FLOOR_DB, and (voicing > 0) a frame within voicing_frames of t has a
    frame_voicing above `voicing`."""
    db = frame_db(wav, sr, fps, n)
    if n == 0:
        return np.zeros(0)
    loud = _loud(db, np.maximum.accumulate(db), floor_db)
    if voicing > 0:
        pad = np.zeros(voicing_frames, bool)
        loud &= _near(np.concatenate([pad, frame_voicing(wav, sr, fps, n) > voicing, pad]), voicing_frames)
    return loud.astype(np.float64)


def _loud(db: np.ndarray, loudest: np.ndarray, floor_db: float) -> np.ndarray:
    return (db > loudest - floor_db) & (db > ABSOLUTE_FLOOR_DB)


def _near(voiced: np.ndarray, k: int) -> np.ndarray:
    """(len - 2k,) whether a frame within k of each of voiced[k:-k] is voiced."""
    return np.lib.stride_tricks.sliding_window_view(voiced, 2 * k + 1).any(axis=1)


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
    voicing: float = 0.0  # a loud frame is speech only near a frame voiced above this (0: loudness alone)
    voicing_frames: int = 2  # how near, frames either side
    info: dict[str, Any] = field(default_factory=dict)  # how it was fitted

    def __post_init__(self) -> None:
        ok = (np.isfinite([self.gain, self.center, self.sigma, self.floor_db]).all() and self.gain >= 0
              and 0 <= self.center <= 1 and self.sigma >= 0 and self.floor_db > 0 and int(self.lead) == self.lead
              and self.lead >= 0 and np.isfinite(self.voicing) and 0 <= self.voicing < 1
              and int(self.voicing_frames) == self.voicing_frames and self.voicing_frames >= 0)
        if not ok:
            raise ArtifactError(f"speech timing: bad values (gain {self.gain!r}, center {self.center!r}, lead "
                                f"{self.lead!r}, sigma {self.sigma!r}, floor_db {self.floor_db!r}, voicing "
                                f"{self.voicing!r}, voicing_frames {self.voicing_frames!r})")
        self.lead, self.voicing_frames = int(self.lead), int(self.voicing_frames)

    @property
    def smooth_frames(self) -> int:
        """Frames either side that the activity's smoothing reads (the Gaussian's cut)."""
        return int(_TRUNCATE * self.sigma + 0.5)

    @property
    def reach(self) -> int:
        """Frames after t whose audio the offset at frame t depends on."""
        return self.lead + self.smooth_frames + (self.voicing_frames if self.voicing > 0 else 0)

    def offsets(self, wav: np.ndarray, sr: int, fps: float, n: int, gain: float | None = None) -> np.ndarray:
        """(n,) gain * (smoothed activity `lead` frames ahead - center): what the requested
        quantile of `control` moves by at each frame."""
        a = _smooth(speech_activity(wav, sr, fps, n, self.floor_db, self.voicing, self.voicing_frames), self.sigma)
        return self.offsets_at(a, np.arange(n), n, 0, gain)

    def offsets_at(self, smoothed: np.ndarray, frames: np.ndarray, n: int, first: int = 0,
                   gain: float | None = None) -> np.ndarray:
        """gain * (smoothed activity `lead` frames ahead - center) at `frames` of a take of n frames
        (past its last frame, the last frame's value), `smoothed` holding frames first.. ."""
        idx = np.minimum(frames + self.lead, n - 1) - first
        return (self.gain if gain is None else gain) * (smoothed[idx] - self.center)


class TimingStream:
    """SpeechTiming.offsets of a take that arrives piece by piece (gesture/stream.py): each frame's
    loudness, voicing and activity is computed once, from the audio around it, when the audio
    under it is complete, and only the frames later calls need are kept, so a stream of any length
    costs time linear in it and bounded memory (the whole-take function on every prefix is
    quadratic). The offsets equal SpeechTiming.offsets of the whole take wherever the offline ones
    are final (tests/unit/test_gesture_timing.py). Offsets are asked for in order (a never
    decreases)."""

    def __init__(self, timing: SpeechTiming, sr: int, fps: float) -> None:
        self.t, self.sr, self.fps = timing, int(sr), float(fps)
        self.q = voicing_block(self.sr)
        self.vf = timing.voicing_frames if timing.voicing > 0 else 0
        self.analysed = 0  # frames whose activity is known (offsets can be asked up to analysed - reach)
        self._voiced, self._n_voiced = np.zeros(0, bool), 0  # frame_voicing > voicing: the last frames up to _n_voiced
        self._act = np.zeros(0)  # activity of the last frames up to `analysed`
        self._loudest = -np.inf  # the loudest frame_db so far

    def first_sample(self) -> int:
        """The first sample of the take that the next update reads."""
        s = int(_edges(self.sr, self.fps, self.analysed, 0)[0])  # the voicing analysed is ahead of the activity
        s -= voicing_reach(self.sr) if self.t.voicing > 0 else 0
        return max(0, s // self.q * self.q)

    def update(self, wav: np.ndarray, start: int, n_total: int | None = None) -> None:
        """Analyse the frames whose audio has all arrived. wav: the take's samples from `start` (at
        most first_sample()) to what has arrived; n_total: the take's frame count once it has
        ended (every frame is then analysed, the voicing past it 0 as offline)."""
        if start > self.first_sample():
            raise ValueError(f"TimingStream.update: audio from sample {start}, needs {self.first_sample()}")
        end = start + len(wav)
        if n_total is None:
            k = int(end * self.fps / self.sr) + 2
            while k > 0 and _edges(self.sr, self.fps, k, 0)[0] > end:
                k -= 1
            n_voiced, n_act = k, max(0, k - self.vf)  # a frame's activity needs the voicing vf frames on
        else:
            n_voiced = n_act = n_total
        v0, a0 = self._n_voiced, self.analysed
        if self.t.voicing > 0 and n_voiced > v0:
            s = self.first_sample()
            new = frame_voicing(wav[s - start:], self.sr, self.fps, n_voiced - v0, first=v0, start=s) > self.t.voicing
            self._voiced, self._n_voiced = np.concatenate([self._voiced, new]), n_voiced
        if n_act <= a0:
            return
        db = frame_db(wav, self.sr, self.fps, n_act - a0, first=a0, start=start)
        loudest = np.maximum(self._loudest, np.maximum.accumulate(db))
        self._loudest = float(loudest[-1])
        loud = _loud(db, loudest, self.t.floor_db)
        if self.t.voicing > 0:  # the voicing of frames a0 - vf .. n_act + vf (none before 0 or past the take)
            kept = self._n_voiced - len(self._voiced)  # the first frame kept
            lo, hi = a0 - self.vf, n_act + self.vf
            v = np.concatenate([np.zeros(max(0, -lo), bool), self._voiced[max(0, lo) - kept: hi - kept],
                                np.zeros(max(0, hi - self._n_voiced), bool)])
            loud &= _near(v, self.vf)
            self._voiced = self._voiced[max(0, n_act - self.vf - kept):]  # later frames read none before
        self._act = np.concatenate([self._act, loud.astype(np.float64)])
        self.analysed = n_act

    def offsets(self, a: int, b: int, n: int, gain: float | None = None) -> np.ndarray:
        """(b - a,) SpeechTiming.offsets(take, ..., n)[a:b] for the frames analysed so far (n: the
        offline analysis's frame count; its last frame's value is held past it)."""
        t = self.t
        lo, hi = max(0, a + t.lead - t.smooth_frames), min(n, b + t.lead + t.smooth_frames)
        first = self.analysed - len(self._act)  # the first frame kept
        if hi > self.analysed or lo < first:
            raise ValueError(f"TimingStream.offsets: frames {lo}..{hi} needed, {first}..{self.analysed} kept")
        sm = _smooth(self._act[lo - first: hi - first], t.sigma)
        self._act = self._act[lo - first:]  # a later call starts at or after a
        return t.offsets_at(sm, np.arange(a, b), n, lo, gain)
