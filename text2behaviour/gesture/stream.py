"""Streaming MoGlow sampling over a waveform that arrives piece by piece.

    ms = MotionStream(g, sample_rate=22050, seed=0, style={"height": 0.8})
    ms.add_audio(piece)              # any number of times
    frames = ms.generate()           # (k, D) the frames whose control window is complete
    ms.set_style({"height": 0.2})    # applies from the next generated frame on
    frames = ms.generate(final=True) # after the last piece: the rest, up to round(D * fps)

The recurrent state, the previous poses and the latent generator are carried between calls, so
with a constant style the concatenated frames equal GestureModel.sample on the whole waveform
(tests/unit/test_gesture_stream.py). A frame is generated only once the audio under the
*future* end of its control window has arrived (control_future frames, 1 s at 20 fps, plus the
analysis half-window and a resampler margin): streaming adds no approximation, only that wait.
The model's speech timing (gesture/timing.py) reaches less far ahead than that window, so it
matches offline sampling too. Each call analyses only the audio near its new frames (the speech
features from RESAMPLE_MARGIN_S before the first frame its windows read; the timing's frames once
each, TimingStream) and keeps only that audio, so a stream of any length costs time and memory
linear in it (a model with a pitch feature, whose tracker frames the whole signal, keeps and
analyses the whole prefix).
"""

from __future__ import annotations

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.features import num_frames
from text2behaviour.gesture.control import resample_period, silence_features, speech_features
from text2behaviour.gesture.defaults import DEFAULT_TEMPERATURE
from text2behaviour.gesture.timing import TimingStream, check_gain

__all__ = ["MotionStream"]

RESAMPLE_MARGIN_S = 0.05  # the resampler's filter reaches this far from either end of a part (measured: 11 ms)


class MotionStream:
    """Incremental sampler for one motion sample (see module docstring)."""

    def __init__(self, gesture, sample_rate: int, temperature: float = DEFAULT_TEMPERATURE, seed: int = 0,
                 style: dict[str, float] | None = None, style_units: str = "quantile",
                 timing: float | None = None) -> None:
        if not sample_rate > 0:
            raise InputError(f"sample rate must be positive, got {sample_rate}")
        if not temperature >= 0:
            raise InputError(f"temperature must be >= 0, got {temperature}")
        check_gain(timing)
        self.g, self.sr, self.temperature = gesture, int(sample_rate), float(temperature)
        self.cfg = gesture.model.cfg
        self.timing = timing  # the speech timing's gain: None the model's, 0 off
        if gesture.timing is not None and gesture.timing.reach > self.cfg.control_future:
            raise InputError(f"the model's speech timing reaches {gesture.timing.reach} frames ahead, beyond its "
                             f"control window's {self.cfg.control_future}: it cannot stream")
        self._rng = np.random.default_rng(seed)  # sample 0 of GestureModel.sample(seed=seed)
        self._pieces: list[np.ndarray] = []
        self._n_audio = 0
        self._buf, self._buf_start = np.zeros(0, np.float32), 0  # the audio kept: samples from _buf_start on
        self._timing_stream = TimingStream(gesture.timing, self.sr, gesture.fps) if gesture.timing_on(timing) else None
        self.frame = 0  # frames generated so far
        self.finished = False
        # previous poses and recurrent state, carried between calls
        if getattr(gesture.model, "numpy", False):  # gesture/runtime.py
            self._sampler = gesture.model.sampler(1)
        else:
            from text2behaviour.gesture.sampler import FrameSampler

            self._sampler = FrameSampler(gesture.model, 1, gesture.device)
        self._style, self._factor = self._style_row(style, style_units)

    # ------------------------------------------------------------------ inputs
    def _style_row(self, style, units) -> tuple[np.ndarray, float]:
        """(model style input row, temperature factor of the calibration map)."""
        self._style_given = (style, units)
        st, factor = self.g._style_plan(1, style, units, None)
        return st[0], 1.0 if factor is None else float(factor[0])

    @property
    def temperature_factor(self) -> float:
        """The calibration map's factor on the temperature for the current style (1: none)."""
        return self._factor

    def set_style(self, style: dict[str, float] | None, style_units: str = "quantile") -> None:
        """New style values (unnamed controls return to 0.5) from the next generated frame on."""
        self._style, self._factor = self._style_row(style, style_units)

    def add_audio(self, wav: np.ndarray) -> None:
        """Append (samples,) float audio at the stream's sample rate."""
        if self.finished:
            raise InputError("the motion stream is finished; start a new one")
        w = np.asarray(wav, dtype=np.float32).reshape(-1)
        self._pieces.append(w)
        self._n_audio += len(w)

    @property
    def audio_s(self) -> float:
        return self._n_audio / self.sr

    @property
    def kept_s(self) -> float:
        """Seconds of audio the stream holds (what later frames' analysis still reads)."""
        return (len(self._buf) + sum(len(p) for p in self._pieces)) / self.sr

    def reach_s(self, frame: int) -> float:
        """Seconds of audio needed before `frame` can be generated (before the end of the stream)."""
        ctrl = self.g.control_cfg
        return (frame + self.cfg.control_future) / self.g.fps + ctrl.n_fft / 2 / ctrl.sample_rate + RESAMPLE_MARGIN_S

    def _ready(self, final: bool) -> tuple[int, int]:
        """(frames that can be generated in total, feature frames to compute) for the audio so far."""
        n_total = num_frames(self.audio_s, self.g.fps)
        if final:
            return n_total, n_total
        reach = self.reach_s(0) - self.cfg.control_future / self.g.fps
        safe = int(np.floor((self.audio_s - reach) * self.g.fps)) + 1  # feature frames 0..safe-1 are final
        safe = max(0, min(safe, n_total))
        return max(0, safe - self.cfg.control_future), safe

    # ------------------------------------------------------------------ sampling
    def generate(self, final: bool = False, max_frames: int | None = None) -> np.ndarray:
        """(k, D) float32 representation features for the next frames (k may be 0). With
        final=True the stream ends: the remaining frames up to round(audio_s * fps) are made,
        their look-ahead padded with silence features as offline sampling does."""
        if self.finished:
            return np.zeros((0, self.g.representation.dim), np.float32)
        n_ready, n_feat = self._ready(final)
        stop = n_ready if max_frames is None else min(n_ready, self.frame + max_frames)
        if final and stop == n_ready:
            self.finished = True
        if stop <= self.frame:
            return np.zeros((0, self.g.representation.dim), np.float32)
        c, g = self.cfg, self.g
        self._buf = np.concatenate([self._buf, *self._pieces]) if self._pieces else self._buf
        self._pieces = []
        # the features of the frames the windows read, from the audio around them, so frame u gets
        # the values offline analysis of the full waveform gives it (speech_features' first/start)
        lo = max(0, self.frame - c.control_past)
        fs = self._feature_start(lo)
        feats = g.control_stats.normalize(speech_features(self._buf[fs - self._buf_start:], self.sr, g.fps,
                                                          g.control_cfg, n_frames=n_feat - lo, first=lo, start=fs))
        pad = g.control_stats.normalize(silence_features(g.control_cfg))
        before = max(0, c.control_past - self.frame)
        after = max(0, stop + c.control_future - n_feat)
        full = np.concatenate([np.broadcast_to(pad, (before, pad.size)), feats,
                               np.broadcast_to(pad, (after, pad.size))]).astype(np.float32)
        k = stop - self.frame
        shape = (k, c.pose_dim)
        style = np.broadcast_to(np.asarray(self._style, np.float32), (k, c.style_dim))
        factor: np.ndarray | float = self._factor
        if self._timing_stream is not None:  # the speech moves the style frame by frame
            ts, s0 = self._timing_stream, self._timing_stream.first_sample()
            ts.update(self._buf[s0 - self._buf_start:], s0, n_feat if final else None)
            offsets = ts.offsets(self.frame, stop, n_feat, self.timing)
            st, f = g._style_plan(k, *self._style_given, None, offsets)
            style, factor = st.astype(np.float32), (1.0 if f is None else f.astype(np.float32)[:, None])
        if self.temperature > 0:
            e = (self._rng.standard_t(c.student_df, shape) if c.prior == "student_t"
                 else self._rng.standard_normal(shape))
            z = (e * self.temperature).astype(np.float32)
            if np.any(np.asarray(factor) != 1.0):
                z *= np.asarray(factor, np.float32)
        else:
            z = np.zeros(shape, np.float32)
        if getattr(g.model, "numpy", False):
            windows = np.lib.stride_tricks.sliding_window_view(full, c.control_window, axis=0)[:k].transpose(0, 2, 1)
            out = self._sampler.run(z[None], windows, style if c.style_dim else None)[0]
        else:
            out = self._generate_torch(z, full, k, style)
        self.frame = stop
        self._trim()
        return g.pose_stats.denormalize(out).astype(np.float32)

    def _feature_start(self, frame: int) -> int:
        """The first sample the features of `frame` on need (0 for a pitch feature)."""
        ctrl = self.g.control_cfg
        if ctrl.pitch:
            return 0
        s = int(np.floor((frame / self.g.fps - ctrl.n_fft / 2 / ctrl.sample_rate - RESAMPLE_MARGIN_S) * self.sr))
        p = resample_period(self.sr, ctrl)
        return max(0, s // p * p)

    def _trim(self) -> None:
        """Drop the audio no later call reads."""
        keep = self._feature_start(max(0, self.frame - self.cfg.control_past))
        if self._timing_stream is not None:
            keep = min(keep, self._timing_stream.first_sample())
        if keep > self._buf_start:
            self._buf = self._buf[keep - self._buf_start:].copy()
            self._buf_start = keep

    def _generate_torch(self, z: np.ndarray, full: np.ndarray, k: int, style: np.ndarray) -> np.ndarray:
        """The torch engine's frames: FrameSampler steps over the (k + W - 1, C) features and
        the (k, S) style rows."""
        import torch

        c, g = self.cfg, self.g
        st = torch.from_numpy(np.array(style, np.float32)).to(g.device) if c.style_dim else None
        out = np.empty(z.shape, np.float32)
        with torch.no_grad():
            ctrl, zt = torch.from_numpy(np.ascontiguousarray(full)).to(g.device), torch.from_numpy(z).to(g.device)
            for i in range(k):
                row = st[i] if st is not None else None
                out[i] = self._sampler.step(zt[i : i + 1], ctrl[i : i + c.control_window], row)[0].cpu().numpy()
        return out
