"""Intelligibility as pocketsphinx word error rate (optional extra `eval`: pip install
text2behaviour[eval]). pocketsphinx is a measuring tool only; nothing of it is shipped."""

from __future__ import annotations

import re

import numpy as np

from text2behaviour.tts.align import available, new_decoder, pcm16

__all__ = ["available", "transcribe", "norm_words", "edit_distance", "wer"]

_DECODER = None
_FILLERS = {"uh", "um", "uhh", "umm", "er", "erm", "ah", "eh"}


def _decoder():
    global _DECODER
    if _DECODER is None:
        _DECODER = new_decoder("intelligibility (WER)")
    return _DECODER


def transcribe(wav: np.ndarray, sample_rate: int) -> str:
    """Float mono waveform (any rate) -> pocketsphinx en-us hypothesis (lower case words)."""
    d = _decoder()
    d.start_utt()
    d.process_raw(pcm16(wav, sample_rate), no_search=False, full_utt=True)
    d.end_utt()
    hyp = d.hyp()
    return hyp.hypstr if hyp else ""


def norm_words(text: str) -> list[str]:
    """Lower-case words for scoring; [markup], fillers and punctuation removed."""
    text = re.sub(r"\[[^\]]*\]", " ", text.lower())
    words = (w.strip("'") for w in re.findall(r"[a-z0-9']+", text))
    return [w for w in words if w and w not in _FILLERS]


def edit_distance(ref: list[str], hyp: list[str]) -> int:
    """Levenshtein distance between word lists (substitutions, insertions, deletions)."""
    prev = list(range(len(hyp) + 1))
    for i, r in enumerate(ref, 1):
        cur = [i] + [0] * len(hyp)
        for j, h in enumerate(hyp, 1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (r != h))
        prev = cur
    return prev[-1]


def wer(refs: list[str], hyps: list[str]) -> float:
    """Corpus WER: total edits / total reference words (after norm_words)."""
    errs = sum(edit_distance(norm_words(r), norm_words(h)) for r, h in zip(refs, hyps, strict=True))
    return errs / max(sum(len(norm_words(r)) for r in refs), 1)
