"""The one vocoder interface: a MelSpec-aware mel -> waveform callable.

Every vocoder (Griffin-Lim, HiFi-GAN) knows the MelSpec its input was analysed with and
turns (B, n_mels, T) natural-log mels into (B, T * hop) float waveforms in [-1, 1] at
`melspec.sample_rate`. The pipeline checks `vocoder.melspec` against the TTS model's MelSpec
before joining them (MelSpec.check_compatible names the differing fields).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from text2behaviour.core.errors import InputError
from text2behaviour.core.features import MelSpec
from text2behaviour.core.memory import release_memory

__all__ = ["Vocoder", "copy_synthesis", "block_bounds", "BLOCK_FRAMES"]

BLOCK_FRAMES = 4096  # about 47 s at hop 256 / 22 050 Hz: longer mels are vocoded in blocks


def block_bounds(mel, block: int) -> list[tuple[int, int]]:
    """Frame ranges [a, b) of at most `block` frames covering a (B, n_mels, T) mel, each cut
    (except the last) at the quietest frame of the block's final quarter."""
    t = int(mel.shape[-1])
    if t <= block:
        return [(0, t)]
    level = mel.mean(dim=(0, 1)) if hasattr(mel, "dim") else np.asarray(mel).mean(axis=(0, 1))
    out, a = [], 0
    while t - a > block:
        lo = a + block - block // 4
        cut = lo + int(np.asarray(level[lo : a + block]).argmin())
        out.append((a, cut))
        a = cut
    out.append((a, t))
    return out


class Vocoder:
    """Base class. Subclasses set `melspec`, `name` and implement `_generate`."""

    melspec: MelSpec
    name: str = "vocoder"

    def __init__(self, melspec: MelSpec, name: str, device: str = "cpu") -> None:
        self.melspec = melspec
        self.name = name
        self.device = str(device)

    @property
    def sample_rate(self) -> int:
        """Output sample rate in Hz (= melspec.sample_rate)."""
        return self.melspec.sample_rate

    @property
    def hop_length(self) -> int:
        return self.melspec.hop_length

    def describe(self) -> dict[str, Any]:
        """JSON-able summary for reports and `t2b info`."""
        return {"name": self.name, "type": type(self).__name__, "melspec": self.melspec.to_dict()}

    def to(self, device: str) -> Vocoder:
        self.device = str(device)
        return self

    # ------------------------------------------------------------------ synthesis
    def _generate(self, mel):  # pragma: no cover - abstract
        """(B, n_mels, T) log-mel on self.device -> (B, T * hop) waveform."""
        raise NotImplementedError

    def _validate_mel(self, shape: tuple[int, ...], batched: bool, finite: Callable[[], bool]) -> None:
        """The checks of check_mel and check_mel_numpy: layout, band count, frames, finite values
        (`finite` is only called once the shape is right)."""
        ndim, layout = (3, "(B, n_mels, T)") if batched else (2, "(n_mels, T)")
        if len(shape) != ndim:
            raise InputError(f"vocoder {self.name}: expected a {layout} mel, got shape {shape}")
        if shape[-2] != self.melspec.n_mels:
            raise InputError(
                f"vocoder {self.name}: mel has {shape[-2]} bands, this vocoder expects {self.melspec.n_mels}"
            )
        if shape[-1] < 1:
            raise InputError(f"vocoder {self.name}: mel has no frames")
        if not finite():
            raise InputError(f"vocoder {self.name}: mel contains NaN or infinite values")

    def check_mel(self, mel) -> Any:
        """Validate and move a mel batch; returns a float32 (B, n_mels, T) tensor on self.device."""
        import torch

        x = torch.as_tensor(mel)
        y = x.to(device=self.device, dtype=torch.float32)
        self._validate_mel(tuple(x.shape), True, lambda: bool(torch.isfinite(y).all()))
        return y

    def __call__(self, mel):
        """(B, n_mels, T) natural-log mel tensor -> (B, T * hop) float waveform in [-1, 1] (no grad).

        Mels longer than BLOCK_FRAMES are vocoded block by block, cut at the quietest frame near
        each block end, so memory stays bounded for long texts and recordings.
        """
        import torch

        x = self.check_mel(mel)
        hop = self.hop_length
        with torch.no_grad():
            bounds = block_bounds(x, BLOCK_FRAMES)
            if len(bounds) == 1:
                return self._fit(self._generate(x), x.shape[-1] * hop).clamp(-1.0, 1.0)
            wav = torch.empty(x.shape[0], x.shape[-1] * hop, dtype=x.dtype, device=x.device)
            for a, b in bounds:  # each block straight into the output: no list of parts, no concatenated copy
                wav[:, a * hop : b * hop] = self._fit(self._generate(x[..., a:b]), (b - a) * hop).clamp_(-1.0, 1.0)
                release_memory()  # the block's freed working set (core/memory.py)
        return wav

    @staticmethod
    def _fit(wav, t: int):
        """Pad or trim to t samples (every vocoder here is exact; guard the contract anyway)."""
        import torch

        if wav.shape[-1] != t:
            wav = torch.nn.functional.pad(wav, (0, max(t - wav.shape[-1], 0)))[..., :t]
        return wav

    def check_mel_numpy(self, mel) -> np.ndarray:
        """check_mel for one (n_mels, T) numpy mel (same errors) -> float32 C-contiguous array."""
        m = np.ascontiguousarray(mel, dtype=np.float32)
        self._validate_mel(m.shape, False, lambda: bool(np.isfinite(m).all()))
        return m

    def vocode_numpy(self, mel: np.ndarray) -> np.ndarray:
        """(n_mels, T) numpy log-mel -> (T * hop,) float32 numpy waveform."""
        import torch

        m = self.check_mel_numpy(mel)
        return self(torch.from_numpy(m)[None])[0].cpu().numpy()


def copy_synthesis(vocoder: Vocoder, wav: np.ndarray, sample_rate: int) -> np.ndarray:
    """Analyse `wav` (any rate) with the vocoder's MelSpec and resynthesise it.

    (samples,) float32 at `sample_rate` -> (T * hop,) float32 at vocoder.sample_rate.
    """
    from text2behaviour.core.audio import resample
    from text2behaviour.core.spectral_numpy import log_mel

    x = resample(np.asarray(wav, dtype=np.float32), sample_rate, vocoder.sample_rate)
    if x.shape[0] < vocoder.hop_length:
        raise InputError(f"audio is too short to vocode ({x.shape[0]} samples < one hop)")
    return vocoder.vocode_numpy(log_mel(x, vocoder.melspec))  # numpy analysis: Griffin-Lim needs no torch
