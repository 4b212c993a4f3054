"""Pocketsphinx word error rate, used to measure the teacher and (later) our own TTS.

pocketsphinx (BSD-2-Clause, PyPI wheel ships the en-us acoustic model, LM and
dictionary) is a measurement tool only: nothing of it is trained on or shipped.
"""

from __future__ import annotations

import re

import numpy as np

_DECODER = None


def _decoder():
    global _DECODER
    if _DECODER is None:
        from pocketsphinx import Decoder  # lazy: optional dependency

        _DECODER = Decoder(samprate=16000, loglevel="FATAL")
    return _DECODER


def transcribe(wav: np.ndarray, sr: int) -> str:
    """Decode a float mono waveform (any sample rate) with pocketsphinx's en-us model."""
    import soxr

    x = soxr.resample(np.asarray(wav, dtype=np.float32), sr, 16000) if sr != 16000 else wav
    pcm = (np.clip(x, -1.0, 1.0) * 32767).astype("<i2").tobytes()
    d = _decoder()
    d.start_utt()
    d.process_raw(pcm, no_search=False, full_utt=True)
    d.end_utt()
    hyp = d.hyp()
    return hyp.hypstr if hyp else ""


def norm_words(text: str) -> list[str]:
    """Lower-case words for scoring: markup, fillers and punctuation removed."""
    text = re.sub(r"\[[^\]]*\]", " ", text.lower())
    words = re.findall(r"[a-z']+", text)
    return [w.strip("'") for w in words if w.strip("'") and w not in {"uh", "um", "uhh", "umm"}]


def edit_distance(ref: list[str], hyp: list[str]) -> int:
    """Levenshtein distance between two word lists."""
    prev = list(range(len(hyp) + 1))
    for i, r in enumerate(ref, 1):
        cur = [i] + [0] * len(hyp)
        for j, h in enumerate(hyp, 1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (r != h))
        prev = cur
    return prev[-1]


def wer(refs: list[str], hyps: list[str]) -> float:
    """Corpus word error rate: total edits / total reference words."""
    errs = sum(edit_distance(norm_words(r), norm_words(h)) for r, h in zip(refs, hyps, strict=True))
    n = sum(len(norm_words(r)) for r in refs)
    return errs / max(n, 1)
