"""GestureModel.sample's output smoothing, for frames that arrive block by block.

    sm = StreamSmoother(sigma=1.1)      # DEFAULT_SMOOTHING; 0: frames pass through unchanged
    out = sm.push(frames)               # the frames whose look-ahead is complete (maybe none)
    out = sm.push(more, final=True)     # the rest

The offline filter (core.filters.gaussian_smooth: zero-phase Gaussian, kernel cut at
4 sigma, end frames repeated) needs `lookahead` = round(4 sigma) frames after a frame before
that frame is final, so the smoother holds back that many frames. The concatenated output
equals gaussian_smooth of the concatenated input (tests/unit/test_gesture_smoothing.py).
"""

from __future__ import annotations

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.filters import gaussian_smooth

__all__ = ["StreamSmoother"]


class StreamSmoother:
    """Smooth (frames, D) blocks over time as gaussian_smooth(all frames, sigma, axis=0) would."""

    def __init__(self, sigma: float) -> None:
        if not sigma >= 0:
            raise InputError(f"smoothing must be >= 0 frames, got {sigma}")
        self.sigma = float(sigma)
        self.lookahead = int(4.0 * self.sigma + 0.5) if self.sigma > 0 else 0
        self._raw: np.ndarray | None = None  # the last 2 * lookahead input frames still needed, then the held ones
        self._seen = 0  # input frames pushed
        self._done = 0  # output frames returned
        self.finished = False

    def push(self, frames: np.ndarray, final: bool = False) -> np.ndarray:
        """Append (k, D) frames; return the next smoothed frames (all of them once final)."""
        if self.finished:
            raise InputError("the smoother is finished; start a new one")
        x = np.asarray(frames)
        self._raw = x if self._raw is None else np.concatenate([self._raw, x])
        self._seen += len(x)
        self.finished = final
        if self.sigma == 0:
            out, self._raw = self._raw, self._raw[:0]
            self._done += len(out)
            return out
        r = self.lookahead
        stop = self._seen if final else max(self._done, self._seen - r)  # outputs [done, stop) are final
        if stop == self._done or self._seen == 0:
            return self._raw[:0].astype(np.float32)
        base = self._seen - len(self._raw)  # input frame index of _raw[0]
        sm = gaussian_smooth(self._raw.astype(np.float64), self.sigma, axis=0)
        out = sm[self._done - base : stop - base].astype(np.float32)
        self._done = stop
        keep = max(0, stop - r - base)  # output frame `stop` needs inputs from stop - r on
        self._raw = self._raw[keep:]
        return out
