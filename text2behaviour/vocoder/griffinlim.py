"""Griffin-Lim vocoder: the weight-free Vocoder over core.spectral's mel inversion and fast
Griffin-Lim (the algorithm, its configuration and the STFT pair live in core/spectral.py)."""

from __future__ import annotations

import torch

from text2behaviour.core.features import MelSpec
from text2behaviour.core.spectral import GriffinLimConfig, mel_to_linear, mel_to_wav
from text2behaviour.vocoder.base import Vocoder

__all__ = ["GriffinLimConfig", "GriffinLimVocoder"]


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
        )
        return d

    def magnitude(self, mel: torch.Tensor) -> torch.Tensor:
        """(B, n_mels, T) log-mel -> (B, F, T) estimated linear magnitude."""
        return mel_to_linear(mel, self.melspec, self.config.inversion, self.config.nnls_iters)

    def _generate(self, mel: torch.Tensor) -> torch.Tensor:
        return mel_to_wav(mel, self.melspec, self.config)
