"""Vocoders: (B, n_mels, T) natural-log mel -> (B, T * hop) waveform, behind one interface.

    from text2behaviour.vocoder import load_vocoder
    voc = load_vocoder("griffinlim")           # or "hifigan", or a path to an artifact
    wav = voc(mel)                             # torch (B, T * hop) in [-1, 1]
    voc.melspec.check_compatible(tts_melspec)  # the pipeline's join check

Importing this package loads nothing heavy; torch is imported when a vocoder is built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from text2behaviour.vocoder.base import Vocoder

__all__ = ["load_vocoder", "copy_synthesis"]


def load_vocoder(spec: str = "griffinlim", device: str = "cpu", **opts: Any) -> Vocoder:
    """"griffinlim" | "hifigan" (installed default) | "vocos" | artifact path -> Vocoder (see vocoder.load)."""
    from text2behaviour.vocoder.load import load_vocoder as _load

    return _load(spec, device=device, **opts)


def copy_synthesis(vocoder, wav, sample_rate: int):
    """(samples,) at any rate -> (T * hop,) resynthesised at vocoder.sample_rate (see vocoder.base)."""
    from text2behaviour.vocoder.base import copy_synthesis as _cs

    return _cs(vocoder, wav, sample_rate)
