"""TTSOutput: what TTS.synthesize returns, stored in space linear in the text length."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from text2behaviour.core.errors import InputError

__all__ = ["TTSOutput", "ChunkAttention", "MAX_DENSE_CELLS"]

MAX_DENSE_CELLS = 50_000_000  # TTSOutput.alignment refuses to build a larger dense matrix


@dataclass
class ChunkAttention:
    """The attention of one decoded chunk: output frames [frame, frame + weights.shape[0] * r)
    over the utterance tokens `tokens` (weights (S, len(tokens)) at decoder steps of r frames)."""

    frame: int
    tokens: np.ndarray
    weights: np.ndarray
    r: int = 1


@dataclass
class TTSOutput:
    """mel (n_mels, T) float32 natural-log mel at melspec.fps; tokens/words with start/end
    seconds; finished: every chunk stopped properly and its attention passed every token.

    Timings are stored in space linear in the text length: frame_token (T,) is the utterance
    token attended at each output frame (-1 in silences), attention the per-chunk weights.
    `alignment` builds the dense (T, N_tokens) matrix on demand, for plots of short outputs.
    """

    mel: np.ndarray
    tokens: list[dict]
    words: list[dict]
    frame_token: np.ndarray
    duration_s: float
    finished: bool
    normalized: str = ""
    chunks: list[dict] = field(default_factory=list)
    attention: list[ChunkAttention] = field(default_factory=list, repr=False)
    frame_source: np.ndarray | None = field(default=None, repr=False)  # output frame -> unscaled frame (pace)
    pace: float = 1.0  # the pace it was spoken at: the asked pace x the text's SSML <prosody rate>

    @property
    def alignment(self) -> np.ndarray:
        """Dense (T, N_tokens) attention per output frame (zero rows in unattended silences)."""
        t, n = self.mel.shape[1], len(self.tokens)
        if t * n > MAX_DENSE_CELLS:
            raise InputError(f"a dense alignment of {t} frames x {n} tokens is too large "
                             f"(limit {MAX_DENSE_CELLS} cells); use TTSOutput.frame_token")
        n_src = t if self.frame_source is None else int(self.frame_source.max(initial=-1)) + 1
        dense = np.zeros((n_src, n), dtype=np.float32)
        covered = np.zeros(n_src, dtype=bool)
        for c in self.attention:
            rows = np.repeat(c.weights, c.r, axis=0)[: max(0, n_src - c.frame)]
            dense[c.frame : c.frame + len(rows)][:, c.tokens] = rows
            covered[c.frame : c.frame + len(rows)] = True
        src = np.arange(t) if self.frame_source is None else self.frame_source
        one_hot = self.frame_token >= 0  # pause frames and duration-model frames: one-hot rows
        out = dense[src]
        rows = np.flatnonzero(one_hot & ~covered[src])
        out[rows, self.frame_token[rows]] = 1.0
        return out
