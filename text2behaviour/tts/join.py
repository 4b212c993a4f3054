"""Decoded chunks -> one TTSOutput: the mel with the silences between chunks, token and word
timings from the monotone attention path, a per-frame token index (memory linear in the text
length) and the attention model's pace time-scaling."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from text2behaviour.tts.chunks import Chunk
from text2behaviour.tts.output import ChunkAttention, TTSOutput

__all__ = ["token_spans", "join_chunks", "drain"]


def token_spans(alignment: np.ndarray, n_tokens: int) -> tuple[np.ndarray, np.ndarray]:
    """(S, L) attention over decoder steps -> start/end step of each of the first n_tokens tokens.

    Uses the monotone path p_s = running max of argmax: token j spans [first s with p_s >= j,
    first s with p_s > j). Skipped tokens get a zero-length span where the path jumps.
    """
    s = alignment.shape[0]
    path = np.maximum.accumulate(alignment.argmax(axis=1)) if s else np.zeros(0, dtype=np.int64)
    j = np.arange(n_tokens)
    start = np.searchsorted(path, j, side="left")
    end = np.searchsorted(path, j, side="right")
    end = np.maximum(end, start)
    return np.minimum(start, s), np.minimum(end, s)


def join_chunks(tts, utt, chunks: list[Chunk], decoded: Iterator, pace: float) -> TTSOutput:
    """Concatenate the decoded chunks of `tts` (a tts.inference.TTS) and the silences between
    them; token timings as per-token frame spans and a per-frame token index."""
    fps, r, n_tok = tts.melspec.fps, tts.config.r, len(utt.tokens)
    mels, frame_tokens, attention = [], [], []
    start = np.zeros(n_tok)
    end = np.zeros(n_tok)
    frame = 0
    finished = True
    info = []
    for c in chunks:
        if c.tokens:
            d = next(decoded)
            n = len(c.tokens)
            idx = np.asarray(c.tokens, dtype=np.int64)
            ok = d.stopped and d.read >= n - 1 and d.coverage == 1.0
            finished &= ok
            t = d.mel.shape[1]
            a = d.alignment  # (S, L) incl. end symbol; one-hot for a duration model
            st, en = token_spans(a, n)
            start[idx], end[idx] = frame + st * r, frame + en * r
            w = a[:, :n]
            ft = np.where(w.sum(axis=1) > 0, idx[w.argmax(axis=1)], -1) if len(a) and n else np.zeros(0, np.int64)
            ft = np.repeat(ft, r)
            if not tts.has_durations:  # a duration model's one-hot rows are frame_token itself
                attention.append(ChunkAttention(frame, idx, np.ascontiguousarray(w, dtype=np.float32), r))
            frame_tokens.append(_fit(ft, t))
            mels.append(d.mel)
            frame += t
            info.append({"tokens": n, "frames": int(t), "stopped": bool(d.stopped),
                         "coverage": d.coverage, "finished": bool(ok)})
        k = int(round(c.pause_after_s * fps))
        if k:
            mels.append(np.full((tts.config.n_mels, k), tts.silence_value, dtype=np.float32))
            frame_tokens.append(np.full(k, -1 if c.pause_token is None else c.pause_token, dtype=np.int64))
            if c.pause_token is not None:
                start[c.pause_token], end[c.pause_token] = frame, frame + k
            frame += k
    # tokens outside any chunk (stripped spaces) sit at the boundary before the next token
    covered = np.zeros(n_tok, dtype=bool)
    for c in chunks:
        covered[c.tokens] = True
        if c.pause_token is not None:
            covered[c.pause_token] = True
    nxt = frame
    for i in range(n_tok - 1, -1, -1):
        if covered[i]:
            nxt = start[i]
        else:
            start[i] = end[i] = nxt
    mel = np.concatenate(mels, axis=1) if mels else np.zeros((tts.config.n_mels, 0), np.float32)
    frame_token = np.concatenate(frame_tokens) if frame_tokens else np.zeros(0, np.int64)
    del mels, frame_tokens  # the parts: only the joined arrays stay
    source = None
    if pace != 1.0 and mel.shape[1]:
        mel, source = _time_scale(mel, pace)
        frame_token = frame_token[source]
        start, end = start / pace, end / pace
    total = mel.shape[1]
    tokens = [{**t.to_json(), "start": float(start[i] / fps), "end": float(end[i] / fps)}
              for i, t in enumerate(utt.tokens)]
    spans: dict[int, list[float]] = {}
    for tk, t in zip(tokens, utt.tokens, strict=True):
        if t.word is not None:
            sp = spans.setdefault(t.word, [tk["start"], tk["end"]])
            sp[0], sp[1] = min(sp[0], tk["start"]), max(sp[1], tk["end"])
    words = [{"text": w, "start": spans[wi][0], "end": spans[wi][1]}
             for wi, w in enumerate(utt.words) if wi in spans]
    return TTSOutput(mel=mel.astype(np.float32, copy=False), tokens=tokens, words=words,
                     frame_token=frame_token.astype(np.int32), duration_s=total / fps, finished=bool(finished),
                     normalized=utt.normalized, chunks=info, attention=attention, frame_source=source)



def drain(items: list) -> Iterator:
    """Yield the items of a list, dropping the list's reference to each as it goes (a long
    text's decoded chunks are freed one by one while they are joined, not all at the end)."""
    for i in range(len(items)):
        item, items[i] = items[i], None
        yield item


def _fit(a: np.ndarray, n: int) -> np.ndarray:
    """Trim or pad a per-frame token array to n frames (-1: frames of no token, e.g. the end symbol's)."""
    if len(a) >= n:
        return a[:n]
    return np.concatenate([a, np.full(n - len(a), -1, dtype=np.int64)])


def _time_scale(mel: np.ndarray, pace: float) -> tuple[np.ndarray, np.ndarray]:
    """Resample (n_mels, T) to round(T / pace) frames (linear); also returns the nearest source
    frame of each output frame (per-frame timings follow it)."""
    t = mel.shape[1]
    t2 = max(1, int(round(t / pace)))
    src = np.clip((np.arange(t2) + 0.5) * pace - 0.5, 0, t - 1)
    lo = np.floor(src).astype(int)
    hi = np.minimum(lo + 1, t - 1)
    frac = (src - lo).astype(np.float32)
    out = mel[:, lo] * (1 - frac) + mel[:, hi] * frac
    return out.astype(np.float32), np.rint(src).astype(np.int64)


