"""Naturalness as a predicted mean opinion score: Distill-MOS (Stahl and Gamper 2025, PyPI
`distillmos`, MIT, its weights inside the wheel), a 1-5 score from 16 kHz speech.

distillmos and its model package xls-r-sqa declare torchaudio and transformers as
dependencies, but the predictor needs neither (torchaudio serves only its own command line;
transformers only xls-r-sqa's other models), and pip would pull a torchaudio built for
another torch. So they are installed without dependencies (INSTALL; `make setup` does it)
and the torchaudio import is satisfied by an empty stand-in while the module loads.
A measuring tool only; nothing of it is shipped.

Scores are of the waveform with a fixed-seed white dither at DITHER_DBFS (-85 dBFS RMS) added
at 16 kHz: Distill-MOS marks exact digital silence down (the shipped TTS's Griffin-Lim output,
whose pauses are zeros, scored 2.10 raw and 2.45 dithered, a difference no listener hears), so
a system that writes true zeros would lose to one that writes noise for nothing. `dither=False`
gives the raw figure, which reports show beside it (docs/evaluation.md). The product's output is
never dithered; only what the metric sees.
"""

from __future__ import annotations

import importlib.util
import sys
import types

import numpy as np

from text2behaviour.core.errors import DependencyError

__all__ = ["INSTALL", "RATE", "LIBRIVOX_DIR", "DITHER_DBFS", "available", "require", "dither", "score",
           "score_with_raw", "score_many", "librivox_clips"]

INSTALL = "pip install --no-deps distillmos==0.9.1 xls-r-sqa==0.1.0"
RATE = 16000
DITHER_DBFS, DITHER_SEED = -85.0, 0
_MODEL = None
# Five LibriVox clips (16 kHz, public domain) with transcripts, from Debian's
# pocketsphinx-testdata: real read speech as a yardstick for tests and benchmarks.
LIBRIVOX_DIR = "/usr/share/pocketsphinx/test/data/librivox"


def available() -> bool:
    """True when distillmos and xls-r-sqa can be imported."""
    return all(importlib.util.find_spec(m) is not None for m in ("distillmos", "xls_r_sqa"))


def require(purpose: str = "Distill-MOS") -> None:
    """DependencyError (one line, with the install command) when the packages are missing."""
    if not available():
        raise DependencyError(f"{purpose} needs distillmos: {INSTALL}")


def _model():
    global _MODEL
    if _MODEL is None:
        require()
        import torch

        stub = "torchaudio" not in sys.modules
        if stub:  # the predictor never calls torchaudio; see the module docstring
            sys.modules["torchaudio"] = types.ModuleType("torchaudio")
        try:
            from distillmos import sqa
        finally:
            if stub:
                del sys.modules["torchaudio"]
        m = sqa.ConvTransformerSQAModel(load_weights=False)
        ck = torch.load(sqa.DEFAULT_WEIGHTS_CHKPT, map_location="cpu", weights_only=True)
        m.load_state_dict(ck["model"])
        _MODEL = m.eval()
    return _MODEL


def dither(x: np.ndarray, seed: int = DITHER_SEED) -> np.ndarray:
    """x plus white noise of RMS DITHER_DBFS relative to full scale (1.0), the same noise for a
    given length and seed, so every system meets the same dither."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(x.size).astype(np.float32) * np.float32(10.0 ** (DITHER_DBFS / 20.0))
    return (np.asarray(x, np.float32) + noise).astype(np.float32)


def score(wav: np.ndarray, sample_rate: int, dither: bool = True) -> float:
    """Float mono waveform (any rate) -> Distill-MOS (about 1 = bad .. 5 = excellent), of the
    dithered waveform unless dither=False (module docstring). Silence or an empty waveform
    scores 1.0 (the model's floor) without running it."""
    return score_many([(wav, sample_rate)], dither=dither)[0]


def score_with_raw(wav: np.ndarray, sample_rate: int) -> tuple[float, float]:
    """(dithered, raw) Distill-MOS of one waveform: what reports show side by side."""
    return score(wav, sample_rate), score(wav, sample_rate, dither=False)


def score_many(items: list[tuple[np.ndarray, int]], dither: bool = True) -> list[float]:
    """[(waveform, sample rate)] -> one score each (the model loads once); dither as in score."""
    import torch

    from text2behaviour.core.audio import resample

    out = []
    for wav, sr in items:
        x = np.asarray(wav, dtype=np.float32).reshape(-1)
        if not x.size or float(np.abs(x).max()) < 1e-6:
            out.append(1.0)
            continue
        x = resample(x, sr, RATE) if sr != RATE else x
        if dither:
            x = _dither(x)
        with torch.inference_mode():
            out.append(float(_model()(torch.from_numpy(np.ascontiguousarray(x))[None]).item()))
    return out


_dither = dither  # score()'s flag shadows the function's name


def librivox_clips(folder: str = LIBRIVOX_DIR) -> list[tuple[str, str]]:
    """[(wav path, transcript)] of the pocketsphinx-testdata LibriVox clips; [] when absent."""
    import os
    import re

    path = os.path.join(folder, "transcription")
    if not os.path.isfile(path):
        return []
    out = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            m = re.match(r"\s*<s>(.*)</s>\s*\((.+)\)\s*$", line)
            wav = os.path.join(folder, m.group(2) + ".wav") if m else ""
            if m and os.path.isfile(wav):
                out.append((wav, " ".join(m.group(1).split())))
    return out
