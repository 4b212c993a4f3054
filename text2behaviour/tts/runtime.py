"""DurationTacotron inference in numpy: the default TTS engine on the CPU (no torch import).

    rt = DurationRuntime.from_artifact(art, cfg)       # art = load_artifact(path, "tts", numpy=True)
    mel, durations = rt.infer(ids, pace=1.0)           # (n_mels, T) model-space mel, (N,) frames

The same computation as `DurationTacotron.infer` (tts/model.py) for one id sequence: encoder
(embedding, conv blocks, bidirectional LSTM, its gates reordered at load), duration predictor, the pitch
path when the model has one, length regulation, the
residual dilated conv decoder and the postnet. BatchNorm is folded into each conv at load and
the aligner (training only) is not loaded. One sequence at a time: the torch model masks a
padded batch so that each item decodes as it would alone, which is what this computes, with
no padding. tests/unit/test_tts_runtime.py holds it to the torch module within float32
rounding (shipped and tiny random models).
"""

from __future__ import annotations

import numpy as np

from text2behaviour.core.artifacts import Artifact
from text2behaviour.core.numpy_nn import LSTM, Conv1d, Weights, linear
from text2behaviour.tts.configs import DurationTacotronConfig

__all__ = ["DurationRuntime"]

_ACT = {"relu": lambda x: np.maximum(x, 0, out=x), "tanh": lambda x: np.tanh(x, out=x), "none": lambda x: x}


class DurationRuntime:
    """A DurationTacotron's inference weights, prepared for numpy."""

    numpy = True  # TTS and the decoders test this to pick the numpy path

    def __init__(self, cfg: DurationTacotronConfig, w: Weights) -> None:
        c = self.cfg = cfg
        dm, e = 2 * c.enc_lstm, c.embed_dim
        self.embed = w("encoder.embed.weight", c.n_symbols, e)
        chans = [e] + [c.enc_conv_channels] * c.enc_conv_layers
        self.enc = [Conv1d.block(w, f"encoder.convs.{i}", a, b, c.enc_kernel)
                    for i, (a, b) in enumerate(zip(chans[:-1], chans[1:], strict=True))]
        self.lstm = []
        for sfx in ("", "_reverse"):
            g = lambda n, *s, sfx=sfx: w(f"encoder.lstm.{n}_l0{sfx}", *s)  # noqa: E731
            h4 = 4 * c.enc_lstm
            self.lstm.append(LSTM(g("weight_ih", h4, chans[-1]), g("weight_hh", h4, c.enc_lstm),
                                  g("bias_ih", h4) + g("bias_hh", h4), bool(sfx)))
        self.dur = _token_predictor(w, "duration", c, dm)
        if c.pitch:
            self.pitch = _token_predictor(w, "pitch", c, dm)
            self.pitch_embed = Conv1d(w("pitch_embed.weight", dm, 1, c.pitch_kernel), w("pitch_embed.bias", dm))
        if c.pitch_frames:
            k, dc = c.pitch_frame_kernel, c.dec_channels
            self.frame_pitch = _token_predictor(w, "frame_pitch", c, dc, k)
            self.frame_pitch_embed = Conv1d(w("frame_pitch_embed.weight", dc, 1, k), w("frame_pitch_embed.bias", dc))
        self.dec_in = linear(w, "dec_in", dm + 2, c.dec_channels)
        self.dec = [Conv1d.block(w, f"dec_blocks.{i}", c.dec_channels, c.dec_channels, c.dec_kernel, d)
                    for i, d in enumerate(c.dec_dilations)]
        self.dec_out = linear(w, "dec_out", c.dec_channels, c.n_mels)
        chans = [c.n_mels] + [c.postnet_channels] * (c.postnet_layers - 1) + [c.n_mels]
        acts = ["tanh"] * (c.postnet_layers - 1) + ["none"]
        self.post = [(Conv1d.block(w, f"postnet.{i}", a, b, c.postnet_kernel), _ACT[act])
                     for i, (a, b, act) in enumerate(zip(chans[:-1], chans[1:], acts, strict=True))]
        w.skip("aligner.")
        w.finish()

    @classmethod
    def from_artifact(cls, art: Artifact, cfg: DurationTacotronConfig) -> DurationRuntime:
        return cls(cfg, Weights(art, "TTS model"))

    @classmethod
    def from_state_dict(cls, state: dict, cfg: DurationTacotronConfig, name: str = "<state dict>") -> DurationRuntime:
        """From a torch state dict (tensors or arrays): e.g. a model in memory, for tests."""
        return cls(cfg, Weights.from_state_dict(state, "tts", "TTS model", name))

    @property
    def receptive_field(self) -> int:
        """Frames each side that one output frame of the decoder + postnet depends on."""
        return self.cfg.receptive_field

    def encode(self, ids: np.ndarray) -> np.ndarray:
        """(N,) ids -> (N, 2 * enc_lstm) memory."""
        x = self.embed[np.asarray(ids, dtype=np.int64)]
        for conv in self.enc:
            x = np.maximum(conv(x), 0)
        return np.concatenate([direction(x) for direction in self.lstm], axis=1)

    def durations(self, memory: np.ndarray, pace: float = 1.0, min_frames: np.ndarray | None = None) -> np.ndarray:
        """(N, Dm) memory -> (N,) int64 frames per token, >= 1 and >= min_frames (N,) before the
        pace (DurationTacotron.infer's rule)."""
        log_d = _per_token(self.dur, memory)
        d = np.maximum(np.expm1(log_d), np.float32(1.0))
        if min_frames is not None:
            d = np.maximum(d, np.asarray(min_frames, np.float32))
        return np.maximum(np.round(d / np.float32(pace)), np.float32(1.0)).astype(np.int64)

    def with_pitch(self, memory: np.ndarray) -> np.ndarray:
        """(N, Dm) memory -> memory + the embedding of each token's predicted pitch (the pitch path;
        unchanged without one)."""
        if not self.cfg.pitch:
            return memory
        return memory + self.pitch_embed(_per_token(self.pitch, memory)[:, None])

    def decode(self, memory: np.ndarray, d: np.ndarray, t_max: int | None = None) -> np.ndarray:
        """memory (N, Dm), durations (N,) -> (n_mels, T) model-space mel after the postnet; T is
        t_max when given (frames past the utterance's end are zero before the postnet's residual,
        as the torch model's mask leaves them)."""
        total = int(d.sum())
        t = total if t_max is None else int(t_max)
        n = min(t, total)
        tok = np.repeat(np.arange(len(d)), d)[:n]
        dur = d[tok].astype(np.float32)
        start = (np.cumsum(d) - d)[tok].astype(np.float32)
        x = np.zeros((t, memory.shape[1] + 2), np.float32)
        x[:n, :-2] = memory[tok]
        x[:n, -2] = (np.arange(n, dtype=np.float32) - start + np.float32(0.5)) / dur
        x[:n, -1] = np.log1p(dur)
        mask = None if n == t else (np.arange(t) < n).astype(np.float32)[:, None]
        keep = (lambda a: a) if mask is None else (lambda a: np.multiply(a, mask, out=a))
        x = keep(x @ self.dec_in[0] + self.dec_in[1])
        if self.cfg.pitch_frames:  # the predicted contour, embedded into the decoder's input frames
            x = keep(x + self.frame_pitch_embed(keep(_per_token(self.frame_pitch, x, keep)[:, None])))
        for conv in self.dec:
            x = keep(x + np.maximum(conv(x), 0))
        mel = keep(x @ self.dec_out[0] + self.dec_out[1])
        y = mel
        for conv, act in self.post:
            y = keep(act(conv(y)))
        return np.ascontiguousarray((mel + y).T)

    def infer(self, ids, pace: float = 1.0, t_max: int | None = None,
              min_frames: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(N,) ids of one sequence -> (n_mels, T) model-space mel (T = the durations' sum, or
        t_max) and the (N,) int64 durations (each >= min_frames (N,) before the pace)."""
        memory = self.encode(ids)
        d = self.durations(memory, pace, min_frames)
        return self.decode(self.with_pitch(memory), d, t_max), d


def _token_predictor(w: Weights, prefix: str, c: DurationTacotronConfig, dm: int,
                     kernel: int | None = None) -> tuple[list[Conv1d], tuple]:
    """tts.model._token_predictor `prefix` (`prefix.i` conv blocks, `prefix_out` linear)."""
    chans = [dm] + [c.dur_channels] * c.dur_layers
    convs = [Conv1d.block(w, f"{prefix}.{i}", a, b, kernel or c.dur_kernel)
             for i, (a, b) in enumerate(zip(chans[:-1], chans[1:], strict=True))]
    return convs, linear(w, f"{prefix}_out", chans[-1], 1)


def _per_token(predictor: tuple[list[Conv1d], tuple], memory: np.ndarray, keep=None) -> np.ndarray:
    """(N, Dm) memory through a _token_predictor -> (N,); `keep` masks rows after each block (the
    decoder's frames past an utterance's end)."""
    convs, (wt, b) = predictor
    x = memory
    for conv in convs:
        x = np.maximum(conv(x), 0)
        if keep is not None:
            x = keep(x)
    return (x @ wt + b)[:, 0]
