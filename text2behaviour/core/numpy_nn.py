"""Numpy building blocks for the torch-free inference paths (tts/runtime.py, gesture/runtime.py).

Weights come from a release artifact read with `load_artifact(..., numpy=True)` (safetensors'
numpy reader: no torch import) through `Weights`, which checks every tensor's name and shape
as `core.artifacts.build_model` does for a torch module, so a config that does not fit its
weights fails at load with the same one-line ArtifactError. Layers are prepared once at load
(BatchNorm folded into the convolution before it, kernels laid out for one matrix product) and
work time-major: (T, C) arrays, channels contiguous.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from text2behaviour.core.artifacts import Artifact, read_artifact_metadata, weights_error
from text2behaviour.core.errors import InputError, T2BError

__all__ = ["ENGINES", "choose_engine", "Weights", "Conv1d", "fold_batchnorm", "sigmoid", "LSTM", "linear"]

ENGINES = ("auto", "numpy", "torch")  # "auto": numpy where the runtime covers the config and the device is the CPU


def choose_engine(engine: str, path: str | os.PathLike, kind: str, device: str,
                  covers: Callable[[dict], bool], what: str) -> str:
    """"numpy" or "torch" for loading the `kind` artifact at `path`: `engine` checked (InputError),
    "auto" resolved from covers(config dict) (a config that does not even parse is left to the
    torch loader, which names the problem), an explicit "numpy" refused where it cannot run."""
    if engine not in ENGINES:
        raise InputError(f"{what} engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "torch":
        return engine
    try:
        ok = str(device) == "cpu" and bool(covers(read_artifact_metadata(path, kind)["config"]))
    except (T2BError, TypeError, ValueError):
        ok = False
    if engine == "numpy" and not ok:
        raise InputError(f"{path}: the numpy {what} engine does not run this model on {device}")
    return "numpy" if ok else "torch"

BN_EPS = 1e-5  # torch.nn.BatchNorm1d's default, which every ConvBlock uses


class Weights:
    """Named float32 tensors of an artifact, taken one by one with their expected shapes."""

    def __init__(self, art: Artifact, what: str) -> None:
        self.art, self.what = art, what
        self._left = dict(art.tensors)

    @classmethod
    def from_state_dict(cls, state: dict, kind: str, what: str, name: str = "<state dict>") -> Weights:
        """From a torch state dict (tensors or arrays), e.g. a model in memory, for tests."""
        arrays = {k: (v.detach().cpu().numpy() if hasattr(v, "detach") else np.asarray(v)) for k, v in state.items()}
        return cls(Artifact(Path(name), kind, {}, arrays), what)

    def __call__(self, name: str, *shape: int) -> np.ndarray:
        if name not in self._left:
            raise weights_error(self.art, self.what, f"missing tensor(s) {name}")
        v = self._left.pop(name)
        if tuple(v.shape) != tuple(shape):
            raise weights_error(self.art, self.what,
                                f"tensor {name} has shape {list(v.shape)}, the config needs {list(shape)}")
        return np.asarray(v, dtype=np.float32)

    def skip(self, prefix: str) -> None:
        """Drop the tensors under `prefix` (parts only training uses, e.g. the TTS aligner)."""
        for k in [k for k in self._left if k.startswith(prefix)]:
            del self._left[k]

    def finish(self, ignore: Iterable[str] = ("num_batches_tracked",)) -> None:
        """ArtifactError for any tensor that no layer took (endings in `ignore` excepted)."""
        extra = sorted(k for k in self._left if not any(k.endswith(s) for s in ignore))
        if extra:
            raise weights_error(self.art, self.what, f"unexpected tensor(s) {', '.join(extra[:3])}")


def sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function without overflow warnings: (1 + tanh(x / 2)) / 2."""
    y = np.tanh(x * np.float32(0.5))
    y += 1
    y *= np.float32(0.5)
    return y


def linear(w: Weights, prefix: str, d_in: int, d_out: int) -> tuple[np.ndarray, np.ndarray]:
    """nn.Linear `prefix` -> (W^T (d_in, d_out) contiguous, bias (d_out,))."""
    return np.ascontiguousarray(w(f"{prefix}.weight", d_out, d_in).T), w(f"{prefix}.bias", d_out)


def fold_batchnorm(weight: np.ndarray, bias: np.ndarray, gamma: np.ndarray, beta: np.ndarray,
                   mean: np.ndarray, var: np.ndarray, eps: float = BN_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Conv (C_out, C_in, K) + bias followed by eval-mode BatchNorm -> one conv's weight and bias
    (computed in float64, returned as float32)."""
    s = gamma.astype(np.float64) / np.sqrt(var.astype(np.float64) + eps)
    w = weight.astype(np.float64) * s[:, None, None]
    b = (bias.astype(np.float64) - mean) * s + beta
    return w.astype(np.float32), b.astype(np.float32)


class Conv1d:
    """Length-preserving 1-D convolution (padding dilation * (K // 2)) on time-major (T, C_in)
    input, as one (T, K * C_in) x (K * C_in, C_out) product."""

    def __init__(self, weight: np.ndarray, bias: np.ndarray, dilation: int = 1) -> None:
        c_out, c_in, k = weight.shape
        self.k, self.c_in, self.dilation = k, c_in, int(dilation)
        self.pad = self.dilation * (k // 2)
        # column block i of the unfolded input holds x[t + i * dilation - pad]
        self.w = np.ascontiguousarray(weight.transpose(2, 1, 0).reshape(k * c_in, c_out), dtype=np.float32)
        self.b = np.asarray(bias, dtype=np.float32)

    @classmethod
    def block(cls, w: Weights, prefix: str, c_in: int, c_out: int, kernel: int, dilation: int = 1) -> Conv1d:
        """tts.layers.ConvBlock `prefix` (conv + BatchNorm; activation applied by the caller)."""
        f = lambda n, *s: w(f"{prefix}.{n}", *s)  # noqa: E731
        weight, bias = fold_batchnorm(f("conv.weight", c_out, c_in, kernel), f("conv.bias", c_out),
                                      f("norm.weight", c_out), f("norm.bias", c_out),
                                      f("norm.running_mean", c_out), f("norm.running_var", c_out))
        return cls(weight, bias, dilation)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        t = x.shape[0]
        xp = np.zeros((t + 2 * self.pad, self.c_in), np.float32)
        xp[self.pad : self.pad + t] = x
        d = self.dilation
        cols = np.concatenate([xp[i * d : i * d + t] for i in range(self.k)], axis=1) if self.k > 1 else xp
        out = cols @ self.w
        out += self.b
        return out


class LSTM:
    """One LSTM direction from torch's weights ((4H, D), (4H, H), summed biases (4H,), gates i, f,
    g, o), reordered once at load to i, f, o | g (one sigmoid, one tanh per step)."""

    def __init__(self, w_ih: np.ndarray, w_hh: np.ndarray, b: np.ndarray, reverse: bool = False) -> None:
        hid = w_hh.shape[0] // 4
        order = np.r_[0 : 2 * hid, 3 * hid : 4 * hid, 2 * hid : 3 * hid]
        self.hid, self.reverse = hid, bool(reverse)
        self.w_ih, self.b = w_ih[order], b[order]  # used as w_ih.T: the layout of the product as before
        self.w_hh_t = np.ascontiguousarray(w_hh[order].T)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(T, D) -> (T, H) from zero state."""
        hid, whh = self.hid, self.w_hh_t
        gx = x @ self.w_ih.T + self.b
        h = np.zeros(hid, np.float32)
        c = np.zeros(hid, np.float32)
        out = np.empty((x.shape[0], hid), np.float32)
        for t in (range(x.shape[0] - 1, -1, -1) if self.reverse else range(x.shape[0])):
            g = gx[t] + h @ whh
            s = sigmoid(g[: 3 * hid])
            c = s[hid : 2 * hid] * c + s[:hid] * np.tanh(g[3 * hid :])
            h = s[2 * hid :] * np.tanh(c)
            out[t] = h
        return out

