"""A learnt mel refiner in numpy (issue 29): the TTS's normalised log-mel -> a sharper one.

The network (tts/refiner_model.py, trained by benchmarks/mel_refiner_probe.py) is a conditional
flow from the TTS's mel to a recording's: given x_t, the TTS mel c and t it predicts the clean
mel as c + f(x_t, c, t). Refining runs N Euler steps of v = (x1_hat - x) / (1 - t) from x_0 = c
(no noise: the deterministic sampling measured best, docs/tts.md "A flow-matching mel
refiner"), at the flow times `times` (default k / N; bdl's 0.1, 0.3 scores above 4 uniform
steps at half their cost), so the result depends only on the mel, and a chunk refined alone is
refined as it would be anywhere. One output frame depends on N x `reach` frames each side.

    rt = RefinerRuntime.from_state_dict(state, RefinerConfig())   # torch state dict or arrays
    sharp = rt.refine(mel)                                         # (n_mels, T) -> (n_mels, T)

A TTS artifact may carry one (`refiner_from_artifact`: tensors under `refiner.`, metadata field
`refiner` with this config; recipes/demo/attach_refiner.py writes them): TTS.from_artifact loads
it and every decoded chunk is refined alone, in the TTS's model space, in either engine. The
shipped bdl voice carries one (2 steps: docs/tts.md). Held to the torch module within float32
rounding by tests/unit/test_tts_refiner.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from text2behaviour.core.artifacts import Artifact
from text2behaviour.core.errors import ArtifactError
from text2behaviour.core.numpy_nn import Conv1d, Weights, sigmoid

__all__ = ["RefinerConfig", "RefinerRuntime", "step_embedding", "refiner_from_artifact", "PREFIX", "uniform_times",
           "euler_steps", "parse_times"]

PREFIX = "refiner."  # the refiner's tensors in a TTS artifact


def uniform_times(steps: int) -> tuple[float, ...]:
    """N uniform Euler steps' flow times: k / N."""
    return tuple(k / int(steps) for k in range(int(steps)))


def euler_steps(times: tuple[float, ...]) -> list[tuple[float, float]]:
    """Each step's (flow time t, factor): x += (x1_hat - x) * factor, the velocity (x1_hat - x) /
    (1 - t) over dt = (next time, or 1) - t."""
    return [(t, (nxt - t) / (1 - t)) for t, nxt in zip(times, tuple(times[1:]) + (1.0,), strict=True)]


@dataclass(frozen=True)
class RefinerConfig:
    n_mels: int = 256
    channels: int = 192
    blocks: int = 8  # gated dilated Conv1d blocks, dilations 1 2 4 8 repeating
    steps: int = 4  # Euler steps at inference
    times: tuple[float, ...] | None = None  # each step's flow time, increasing in [0, 1); None: k / steps

    def __post_init__(self) -> None:
        if self.times is not None:
            t = tuple(float(v) for v in self.times)
            if len(t) != self.steps or not all(0 <= a < b for a, b in zip(t, t[1:] + (1.0,), strict=True)):
                raise ValueError(f"refiner times must be {self.steps} increasing values in [0, 1), got {list(t)}")
            object.__setattr__(self, "times", t)

    @property
    def schedule(self) -> tuple[float, ...]:
        """Each Euler step's flow time."""
        return self.times if self.times is not None else uniform_times(self.steps)

    def to_meta(self, **info) -> dict:
        """The artifact's `refiner` metadata field (the config, plus `info` on how it was made)."""
        return {"n_mels": self.n_mels, "channels": self.channels, "blocks": self.blocks, "steps": self.steps,
                **({} if self.times is None else {"times": list(self.times)}), **({"info": info} if info else {})}

    @classmethod
    def from_meta(cls, meta, where: str) -> RefinerConfig:
        """The config of a `refiner` metadata field; ArtifactError naming `where` and the field."""
        if not isinstance(meta, dict):
            raise ArtifactError(f"{where}: metadata 'refiner' must be an object, got {type(meta).__name__}")
        fields = ("n_mels", "channels", "blocks", "steps")
        if extra := sorted(set(meta) - set(fields) - {"info", "times"}):
            raise ArtifactError(f"{where}: metadata 'refiner' has unknown field {extra[0]!r}")
        for k in fields:
            v = meta.get(k, getattr(cls, k))
            if type(v) is not int or v < 1:
                raise ArtifactError(f"{where}: metadata 'refiner.{k}' must be a whole number >= 1, got {v!r}")
        times = meta.get("times")
        if times is not None and (not isinstance(times, list) or not all(
                type(v) in (int, float) for v in times)):
            raise ArtifactError(f"{where}: metadata 'refiner.times' must be a list of numbers, got {times!r}")
        try:
            return cls(**{k: meta.get(k, getattr(cls, k)) for k in fields}, times=times)
        except ValueError as e:
            raise ArtifactError(f"{where}: metadata {e}") from None

    @property
    def dilations(self) -> list[int]:
        return [2 ** (i % 4) for i in range(self.blocks)]

    @property
    def reach(self) -> int:
        """Frames each side one step's output frame depends on (kernel 3)."""
        return sum(self.dilations)


def step_embedding(t: float) -> np.ndarray:
    """(64,) sinusoidal embedding of the flow time t (32 frequencies from 1 to 1000 x t)."""
    a = t * 1000.0 * np.exp(-math.log(1000.0) * np.arange(32, dtype=np.float64) / 32)
    return np.concatenate([np.sin(a), np.cos(a)]).astype(np.float32)


class RefinerRuntime:
    """The refiner's weights, prepared for numpy (time-major)."""

    def __init__(self, cfg: RefinerConfig, w: Weights) -> None:
        self.cfg = c = cfg
        n, ch = c.n_mels, c.channels
        self.inp = Conv1d(w("inp.weight", ch, 2 * n, 1), w("inp.bias", ch))
        self.t1 = (w("t1.weight", ch, 64).T.copy(), w("t1.bias", ch))
        self.t2 = (w("t2.weight", ch, ch).T.copy(), w("t2.bias", ch))
        self.blocks = [(Conv1d(w(f"blocks.{i}.conv.weight", 2 * ch, ch, 3), w(f"blocks.{i}.conv.bias", 2 * ch), d),
                        (w(f"blocks.{i}.temb.weight", 2 * ch, ch).T.copy(), w(f"blocks.{i}.temb.bias", 2 * ch)),
                        Conv1d(w(f"blocks.{i}.out.weight", ch, ch, 1), w(f"blocks.{i}.out.bias", ch)))
                       for i, d in enumerate(c.dilations)]
        self.outp = Conv1d(w("outp.weight", n, ch, 1), w("outp.bias", n))
        w.finish()

    @classmethod
    def from_state_dict(cls, state: dict, cfg: RefinerConfig, name: str = "<state dict>") -> RefinerRuntime:
        return cls(cfg, Weights.from_state_dict(state, "tts", "mel refiner", name))

    def residual(self, x: np.ndarray, c: np.ndarray, t: float) -> np.ndarray:
        """(T, n_mels) x_t and TTS mel -> (T, n_mels) f(x_t, c, t) (the clean mel is c + f)."""
        e = step_embedding(t) @ self.t1[0] + self.t1[1]
        e = e / (1 + np.exp(-e))  # SiLU
        e = e @ self.t2[0] + self.t2[1]
        h = self.inp(np.concatenate([x, c], axis=1))
        for conv, (tw, tb), out in self.blocks:
            g = conv(h)
            g += e @ tw + tb
            a, b = np.split(g, 2, axis=1)
            h = h + out(np.tanh(a) * sigmoid(b))
        return self.outp(h)

    def refine(self, mel: np.ndarray, steps: int | None = None) -> np.ndarray:
        """(n_mels, T) normalised log-mel (the TTS's model space) -> the refined (n_mels, T), by the
        config's schedule (`steps`: N uniform steps instead)."""
        times = self.cfg.schedule if steps is None else uniform_times(steps)
        c = np.ascontiguousarray(np.asarray(mel, np.float32).T)
        x = c.copy()
        for t, factor in euler_steps(times):
            x += (c + self.residual(x, c, t) - x) * np.float32(factor)
        return np.ascontiguousarray(x.T)


def parse_times(text: str) -> tuple[float, ...]:
    """"0.1,0.3" -> (0.1, 0.3), a valid schedule (ValueError naming what is wrong)."""
    times = tuple(float(v) for v in text.split(","))
    RefinerConfig(steps=len(times), times=times)
    return times


def refiner_from_artifact(art: Artifact, n_mels: int) -> RefinerRuntime | None:
    """The refiner a TTS artifact carries (its `refiner.` tensors, taken out of art.tensors so that
    the acoustic model never sees them, and its `refiner` metadata), or None without one."""
    names = [k for k in art.tensors if k.startswith(PREFIX)]
    tensors = {k[len(PREFIX):]: art.tensors.pop(k) for k in names}
    meta = art.meta.get("refiner")
    if meta is None and not tensors:
        return None
    if meta is None or not tensors:
        raise ArtifactError(f"{art.path}: " + ("refiner tensors without the 'refiner' metadata field" if tensors
                                               else "metadata 'refiner' without its tensors (refiner.*)"))
    cfg = RefinerConfig.from_meta(meta, str(art.path))
    if cfg.n_mels != n_mels:
        raise ArtifactError(f"{art.path}: the refiner works on {cfg.n_mels} mel bands, the TTS on {n_mels}")
    return RefinerRuntime(cfg, Weights(Artifact(art.path, art.kind, {}, tensors), "mel refiner"))
