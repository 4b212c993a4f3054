"""Griffin-Lim vocoder: the weight-free Vocoder over core.spectral's mel inversion and fast
Griffin-Lim (the algorithm, its configuration and the STFT pair live in core/spectral.py).
Numpy mels (`vocode_numpy`, what the Synthesizer calls, and `generate_at_numpy`, the streaming
blocks) go through core/spectral_numpy.py and never import torch; torch tensors (`__call__`)
through core/spectral.py."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from text2behaviour.core import spectral_numpy
from text2behaviour.core.features import MelSpec
from text2behaviour.core.harmonics import sharpen
from text2behaviour.core.memory import release_memory
from text2behaviour.core.spectral import GriffinLimConfig, block_context, mel_to_linear, mel_to_wav
from text2behaviour.vocoder.base import BLOCK_FRAMES, Vocoder, block_bounds

if TYPE_CHECKING:
    import torch

__all__ = ["GriffinLimConfig", "GriffinLimVocoder", "frame_phase"]

PHASE_GROUP = 64  # frames per seeded draw of frame_phase


def frame_phase(seed: int, start: int, stop: int, n_bins: int) -> np.ndarray:
    """(n_bins, stop - start) float32 initial phases in [0, 2 pi) of frames [start, stop): frame t's
    column depends on (seed, t) only (group t // PHASE_GROUP drawn from default_rng([seed, group])),
    so any two frame ranges agree where they overlap."""
    cols = []
    for g in range(start // PHASE_GROUP, -(-stop // PHASE_GROUP)):
        draw = np.random.default_rng([seed, g]).random((PHASE_GROUP, n_bins), dtype=np.float32)
        a, b = max(start, g * PHASE_GROUP), min(stop, (g + 1) * PHASE_GROUP)
        cols.append(draw[a - g * PHASE_GROUP : b - g * PHASE_GROUP])
    out = np.concatenate(cols) if cols else np.zeros((0, n_bins), np.float32)
    return np.ascontiguousarray(out.T) * np.float32(2 * math.pi)


class GriffinLimVocoder(Vocoder):
    """Weight-free vocoder for any MelSpec; deterministic (seeded random initial phase)."""

    def __init__(
        self,
        melspec: MelSpec | None = None,
        config: GriffinLimConfig | None = None,
        device: str = "cpu",
        name: str = "griffinlim",
    ) -> None:
        super().__init__(melspec or MelSpec(), name, device)
        self.config = config or GriffinLimConfig()

    def describe(self) -> dict:
        d = super().describe()
        d.update(
            n_iter=self.config.n_iter,
            momentum=self.config.momentum,
            inversion=self.config.inversion,
            floor_db=self.config.floor_db,
            harmonics=self.config.harmonics,
        )
        return d

    def magnitude(self, mel: torch.Tensor) -> torch.Tensor:
        """(B, n_mels, T) log-mel -> (B, F, T) estimated linear magnitude."""
        return mel_to_linear(mel, self.melspec, self.config.inversion, self.config.nnls_iters, self.config.floor_db)

    def _generate(self, mel: torch.Tensor) -> torch.Tensor:
        return mel_to_wav(mel, self.melspec, self.config)

    def vocode_numpy(self, mel: np.ndarray) -> np.ndarray:
        """(n_mels, T) numpy log-mel -> (T * hop,) float32 waveform, in numpy: the same blocks
        (BLOCK_FRAMES, cut at the quietest frame) and result as __call__ to float32 rounding."""
        m = self.check_mel_numpy(mel)
        hop = self.hop_length
        wav = np.empty(m.shape[1] * hop, np.float32)
        for a, b in block_bounds(m[None], BLOCK_FRAMES):
            y = spectral_numpy.mel_to_wav(m[:, a:b], self.melspec, self.config)
            wav[a * hop : b * hop] = np.clip(y[: (b - a) * hop], -1.0, 1.0)
            release_memory()  # the block's freed working set, as Vocoder.__call__ does (core/memory.py)
        return wav

    @property
    def stream_context(self) -> int:
        """Frames of context each side that a generate_at_numpy block needs for its middle to
        equal the whole mel's: on a shipped-TTS mel the worst difference is 2e-5 of full scale
        with 20 at 16 iterations, 1.9e-6 with 32 at 32, 5.4e-6 with 72 at 64 (56 gave 1.0e-4;
        benchmarks/stream_seams.py); never above the proven bound, block_context."""
        n = self.config.n_iter
        return min(block_context(self.melspec, n), 8 + 3 * n // 4 + max(0, n - 32) // 2)

    def generate_at_numpy(self, mel: np.ndarray, start: int) -> np.ndarray:
        """(n_mels, T) log-mel of frames [start, start + T) of a longer mel -> (T * hop,) float32
        waveform in [-1, 1], in numpy (core/spectral_numpy.py), in one block started from
        frame_phase (the same phase for a frame in every block that holds it; init "zeros": zero
        phase). So a block with enough context equals vocoding the whole mel this way, up to
        float noise, away from its ends: what the streaming BlockVocoder calls
        (pipeline/stream.py; tests/unit/test_pipeline_stream.py)."""
        m = self.check_mel_numpy(mel)
        # float64: blocks of any extent agree frame for frame
        mag = spectral_numpy.mel_to_linear(m, self.melspec, self.config.inversion, self.config.nnls_iters,
                                           self.config.floor_db, dtype=np.float64)
        if self.config.harmonics:
            mag = sharpen(mag, m, self.melspec)
        t = mag.shape[0]
        if self.config.init == "zeros":
            c0 = np.ones(mag.shape, np.complex64)
        else:
            ang = frame_phase(self.config.seed, start, start + t, mag.shape[1]).T
            c0 = np.ascontiguousarray(np.cos(ang) + 1j * np.sin(ang), dtype=np.complex64)
        wav = spectral_numpy.griffin_lim_block(mag, c0, self.melspec, self.config.n_iter, self.config.momentum)
        return np.clip(wav[: t * self.hop_length], -1.0, 1.0)
