"""Style calibration: a measured, monotone map from the requested style quantile to the
conditioning quantile the model is fed, one per control.

A trained model realises a compressed range of some controls (asked for the 10 % quantile it
produces the 30 %), so the artifact may carry a map, fitted by sampling the model on speech the
evaluation never sees (recipes/demo/calibrate_style.py, docs/gesture.md):

    requested quantile q (0..1, from the user or from a physical value) -> u = map(q)
    model style input = 2u - 1

`u` may lie outside 0..1 (within INPUT_RANGE): a model conditioned on 2u - 1 beyond +-1
extrapolates, which the fit uses only where the measured quality allows it.

A map may also carry a **temperature factor** per level (0 < f <= 1): where the model realises
a style only with jerkier motion (fast hands, low symmetry) the fit samples it at a lower
temperature, T x f, so the extremes stay as clean as the median setting. With several controls
given, a frame's factor is the smallest of theirs; style curves get one per frame.

Only controls that are *given* go through the map: a control not named stays at the model's
neutral input (u = 0.5, input 0) and factor 1, so unstyled output is the same with or without a
map. Artifacts without a map behave as the identity.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from text2behaviour.core.config import DictMixin
from text2behaviour.core.errors import ArtifactError

__all__ = ["StyleCalibration", "INPUT_RANGE", "isotonic", "invert_response", "compose_map"]

INPUT_RANGE = (-1.0, 4.0)  # conditioning quantiles a map may use (model inputs -3 .. 7)


@dataclass
class StyleCalibration(DictMixin):
    """inputs[i] at `levels` for names[i]: the conditioning quantile for each requested one;
    temperature[i] (optional, default 1): the factor on the sampling temperature there."""

    dict_name = "style calibration"

    names: list[str]
    levels: np.ndarray  # (L,) strictly increasing, from 0 to 1
    inputs: np.ndarray  # (S, L) within INPUT_RANGE; non-decreasing per row unless temperature is given
    info: dict[str, Any] = field(default_factory=dict)  # how it was fitted (command, recordings, ...)
    temperature: np.ndarray | None = None  # (S, L) factors in (0, 1]; None: 1 everywhere

    def __post_init__(self) -> None:
        for name in ("levels", "inputs", "temperature"):
            v = getattr(self, name)
            if v is not None:
                try:
                    setattr(self, name, np.asarray(v, dtype=np.float64))
                except (TypeError, ValueError):
                    raise ArtifactError(f"style calibration: {name} must be numbers") from None
        lv, x = self.levels, self.inputs
        if lv.ndim != 1 or lv.size < 2 or not np.all(np.isfinite(lv)) or lv[0] != 0.0 or lv[-1] != 1.0 \
                or np.any(np.diff(lv) <= 0):
            raise ArtifactError("style calibration: levels must increase strictly from 0 to 1")
        if x.shape != (len(self.names), lv.size):
            raise ArtifactError(f"style calibration: inputs have shape {x.shape}, expected "
                                f"({len(self.names)}, {lv.size})")
        if not np.all(np.isfinite(x)) or x.min(initial=0) < INPUT_RANGE[0] or x.max(initial=0) > INPUT_RANGE[1]:
            raise ArtifactError(f"style calibration: inputs must be finite and within "
                                f"{INPUT_RANGE[0]:g}..{INPUT_RANGE[1]:g}")
        t = self.temperature
        if t is not None:
            if t.shape != x.shape:
                raise ArtifactError(f"style calibration: temperature has shape {t.shape}, expected {x.shape}")
            if not np.all(np.isfinite(t)) or t.min(initial=1) <= 0 or t.max(initial=1) > 1:
                raise ArtifactError("style calibration: temperature factors must lie in (0, 1]")
        # non-decreasing where the temperature factor stays the same; where it changes the inputs may
        # step back (a calmer sample realises less of a style, so needs more input)
        same = np.ones(x[:, 1:].shape, bool) if t is None else np.diff(t, axis=1) == 0
        if np.any((np.diff(x, axis=1) < 0) & same):
            raise ArtifactError("style calibration: each control's map must be non-decreasing "
                                "(where its temperature factor is constant)")

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        if self.temperature is None:  # maps without factors keep the layout older releases read
            d.pop("temperature", None)
        return d

    @classmethod
    def identity(cls, names: list[str]) -> StyleCalibration:
        lv = np.array([0.0, 1.0])
        return cls(list(names), lv, np.tile(lv, (len(names), 1)))

    def apply(self, name: str, q: np.ndarray | float) -> np.ndarray:
        """Requested quantile(s) of control `name` -> conditioning quantile(s); a name the map
        does not cover passes unchanged. Between two levels the input is interpolated, except
        where their temperature factors differ: there the level whose (smaller) factor is used
        gives its input too, so every request runs at a measured (input, factor) pair."""
        q = np.asarray(q, dtype=np.float64)
        if name not in self.names:
            return q
        i = self.names.index(name)
        x = self.inputs[i]
        u = np.interp(q, self.levels, x)
        if self.temperature is None:
            return u
        t = self.temperature[i]
        k, inside, cooler = self._segment(t, q)
        return np.where(inside & (t[k] != t[k + 1]), x[np.where(cooler, k, k + 1)], u)

    def temperature_factor(self, name: str, q: np.ndarray | float) -> np.ndarray:
        """Requested quantile(s) of control `name` -> factor(s) on the sampling temperature (1
        without a temperature row or for a name the map does not cover). At a level its factor;
        between two levels the smaller of theirs (never hotter than a measured neighbour)."""
        q = np.asarray(q, dtype=np.float64)
        if self.temperature is None or name not in self.names:
            return np.ones_like(q)
        t = self.temperature[self.names.index(name)]
        k, inside, cooler = self._segment(t, q)
        return np.where(inside, np.minimum(t[k], t[k + 1]), np.where(cooler, t[k], t[k + 1]))

    def _segment(self, t: np.ndarray, q: np.ndarray):
        """(k, inside, use_k) per request, for one control's factors t: levels[k] <= q <= levels[k + 1];
        inside: strictly between them (a request within 1e-9 of a level is at it); use_k: the side
        to take (at a level: that level; inside: the one with the smaller factor, the lower on a tie)."""
        lv = self.levels
        k = np.clip(np.searchsorted(lv, q, side="right") - 1, 0, lv.size - 2)
        at_lo = np.isclose(q, lv[k], rtol=0, atol=1e-9)
        at_hi = np.isclose(q, lv[k + 1], rtol=0, atol=1e-9) & ~at_lo
        inside = ~(at_lo | at_hi)
        return k, inside, np.where(inside, t[k] <= t[k + 1], at_lo)


def isotonic(y: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Non-decreasing least-squares fit to y (pool adjacent violators), weights w."""
    y = np.asarray(y, dtype=np.float64)
    w = np.ones_like(y) if w is None else np.asarray(w, dtype=np.float64)
    vals, wts, sizes = [], [], []
    for yi, wi in zip(y, w, strict=True):
        vals.append(yi)
        wts.append(wi)
        sizes.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            v2, w2, s2 = vals.pop(), wts.pop(), sizes.pop()
            vals[-1] = (vals[-1] * wts[-1] + v2 * w2) / (wts[-1] + w2)
            wts[-1] += w2
            sizes[-1] += s2
    return np.repeat(vals, sizes)


def invert_response(inputs: np.ndarray, realised: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """The conditioning quantile per requested level, from a measured response: `realised[k]` is
    the mean realised quantile when the model was fed `inputs[k]` (increasing). The response is
    made monotone (isotonic), then inverted by linear interpolation; levels beyond what the
    response reaches get the nearest end of `inputs` (the map never extrapolates the
    measurement). A flat stretch of the response maps to its middle."""
    u = np.asarray(inputs, dtype=np.float64)
    r = isotonic(realised)
    out = np.empty(len(levels))
    for i, q in enumerate(np.asarray(levels, dtype=np.float64)):
        if q <= r[0]:
            out[i] = u[0]
        elif q >= r[-1]:
            out[i] = u[-1]
        elif np.any(r == q):
            out[i] = 0.5 * (u[r == q].min() + u[r == q].max())
        else:
            k = int(np.searchsorted(r, q, side="right"))  # r[k-1] < q < r[k]
            out[i] = u[k - 1] + (q - r[k - 1]) / (r[k] - r[k - 1]) * (u[k] - u[k - 1])
    return np.maximum.accumulate(out)


def compose_map(curves: list[tuple[float, np.ndarray, np.ndarray]],
                levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One control's (inputs, temperature factors) at `levels` from responses measured at several
    temperatures: `curves` holds (factor, inputs, realised) per temperature factor, each the points
    kept by the quality limit. A level takes the highest factor whose (monotone) response covers
    it, inverted there (invert_response); a level no response covers takes the response whose
    range comes nearest to it, at that end. The inputs are non-decreasing within each factor's stretch
    but may step back where the factor changes."""
    fits = [(float(f), np.asarray(u, np.float64), isotonic(r)) for f, u, r in
            sorted(curves, key=lambda c: -c[0]) if len(u)]
    if not fits:
        raise ValueError("compose_map: no measured points")
    us, fs = [], []
    for q in np.asarray(levels, dtype=np.float64):
        # the highest factor covering q, else the response whose clean range comes nearest to q
        # (ties: the higher factor; fits are in descending factor order and min keeps the first)
        f, u, r = min(fits, key=lambda c: max(c[2][0] - q, q - c[2][-1], 0.0))
        us.append(invert_response(u, r, np.array([q]))[0])
        fs.append(f)
    return np.array(us), np.array(fs)
