"""The plan of one synthesis: text -> analysed utterance -> chunks decoded together.

Long text is split into sentences and breath groups (and, when still too long, at clause
punctuation or word boundaries); TTS.decode decodes the chunks in length-sorted batches and
tts/join.py joins them with silences: [pause=S] markup gives S seconds, sentence ends
`sentence_pause_s`. One synthesis takes at most `max_text_chars()` characters and makes at most
`core.limits.max_output_s()` seconds of audio, judged before any decoding by
`estimate_duration_s` (the planned silences exactly, plus a generous bound per token).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from text2behaviour.core.errors import InputError
from text2behaviour.core.limits import check_duration
from text2behaviour.tts.configs import InferenceConfig
from text2behaviour.tts.text.frontend import FrontendConfig, Token, Utterance, analyze

__all__ = ["Chunk", "split_chunks", "plan_chunks", "MAX_TEXT_CHARS", "max_text_chars", "estimate_duration_s",
           "TOKEN_S", "EVENT_TOKEN_S"]

MAX_TEXT_CHARS = 50_000  # default limit on the text of one synthesis (env T2B_MAX_TEXT_CHARS)
# Upper bounds of a token's speech at pace 1, for the output-duration check before decoding.
# The shipped model's 2 000-character prose: 0.067 s a token on average (phones 0.060,
# 99th percentile 0.14 s), breaths 0.59 s; the attention decoder's cap is 25 frames (0.29 s).
TOKEN_S = 0.12  # phones, spaces, punctuation
EVENT_TOKEN_S = 1.0  # breaths and fillers

_SENTENCE = {".", "!", "?", "…"}
_CLAUSE = {",", ";", ":", "—"}


@dataclass
class Chunk:
    """Token indices (into Utterance.tokens) decoded together, and the silence that follows."""

    tokens: list[int]
    pause_after_s: float = 0.0
    pause_token: int | None = None  # the [pause] token that the silence belongs to


def split_chunks(tokens: list[Token], cfg: InferenceConfig) -> list[Chunk]:
    """Split an utterance into chunks at pauses, sentence ends, breaths and (if long) clauses/words."""
    chunks: list[Chunk] = []
    cur: list[int] = []

    def close(pause: float = 0.0, pause_token: int | None = None) -> None:
        idx = _strip(cur, tokens)
        if idx and any(tokens[i].kind not in ("punct", "space") for i in idx):
            chunks.append(Chunk(idx, pause, pause_token))
        elif chunks and idx:
            chunks[-1].tokens.extend(idx)  # punctuation-only remainder joins the previous chunk
            chunks[-1].pause_after_s += pause
        elif pause > 0:
            chunks.append(Chunk([], pause, pause_token))
        cur.clear()

    for i, t in enumerate(tokens):
        if t.kind == "pause":
            close(t.duration or 0.0, i)
            continue
        if t.kind == "breath" and len(cur) >= cfg.min_chunk_tokens:
            close()
        cur.append(i)
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if t.kind == "punct" and t.symbol in _SENTENCE and not (nxt is not None and nxt.kind == "punct"):
            close(cfg.sentence_pause_s if nxt is not None else 0.0)
    close()
    out: list[Chunk] = []
    for c in chunks:
        out.extend(_split_long(c, tokens, cfg.max_chunk_tokens))
    return out


def _strip(idx: list[int], tokens: list[Token]) -> list[int]:
    idx = list(idx)
    while idx and tokens[idx[0]].kind == "space":
        idx.pop(0)
    while idx and tokens[idx[-1]].kind == "space":
        idx.pop()
    return idx


def _split_long(c: Chunk, tokens: list[Token], limit: int) -> list[Chunk]:
    if len(c.tokens) <= limit:
        return [c]
    mid = len(c.tokens) // 2
    best = None
    for kinds in (lambda t: t.kind == "punct" and t.symbol in _CLAUSE, lambda t: t.kind in ("space", "breath")):
        cands = [j for j in range(1, len(c.tokens) - 1) if kinds(tokens[c.tokens[j]])]
        central = [j for j in cands if len(c.tokens) / 4 <= j <= 3 * len(c.tokens) / 4]
        cands = central or cands  # prefer a cut in the middle half
        if cands:
            best = min(cands, key=lambda j: abs(j - mid))
            break
    cut = best if best is not None else mid
    if tokens[c.tokens[cut]].kind == "punct":
        cut += 1  # keep the comma with the left part
    left = Chunk(_strip(c.tokens[:cut], tokens))
    right = Chunk(_strip(c.tokens[cut:], tokens), c.pause_after_s, c.pause_token)
    return _split_long(left, tokens, limit) + _split_long(right, tokens, limit)



def estimate_duration_s(tokens: list[Token], chunks: list[Chunk], pace: float) -> tuple[float, float]:
    """(estimated seconds of audio, of which planned silence) of a plan: the pauses and
    sentence-end silences as planned, every token at its bound (TOKEN_S, EVENT_TOKEN_S) / pace."""
    silence = sum(c.pause_after_s for c in chunks)
    speech = sum(EVENT_TOKEN_S if tokens[i].kind in ("breath", "filler") else TOKEN_S for c in chunks for i in c.tokens)
    return silence + speech / pace, silence


def max_text_chars() -> int:
    """The text-length limit of one synthesis: $T2B_MAX_TEXT_CHARS, else MAX_TEXT_CHARS."""
    raw = os.environ.get("T2B_MAX_TEXT_CHARS", "").strip()
    if not raw:
        return MAX_TEXT_CHARS
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"T2B_MAX_TEXT_CHARS must be a positive whole number of characters, got {raw!r}")
    return n


def plan_chunks(text: str, frontend: FrontendConfig, cfg: InferenceConfig, breaths: str, fillers: str,
                pace: float, seed: int, limit_s: float | None = None,
                why: str = "") -> tuple[Utterance, list[Chunk], float]:
    """Check pace and the text length, analyse the text and split it: (utterance, chunks, pace
    with an SSML <prosody rate> applied). The plan's estimated duration must stay within
    `limit_s` (default: core.limits.max_output_s(); `why` says where a smaller one comes from)."""
    if not (isinstance(pace, (int, float)) and 0.25 <= pace <= 4.0):
        raise InputError(f"pace must be between 0.25 and 4, got {pace!r}")
    limit = max_text_chars()
    if len(text) > limit:
        raise InputError(f"text has {len(text)} characters, more than the limit of {limit} for one synthesis "
                         "(split it, or raise the limit with T2B_MAX_TEXT_CHARS)")
    utt = analyze(text, breaths=breaths, fillers=fillers, seed=seed, voice=frontend.voice, config=frontend)
    if utt.rate != 1.0:  # SSML <prosody rate>
        pace = pace * utt.rate
        if not 0.25 <= pace <= 4.0:
            raise InputError(f"pace {pace / utt.rate:g} x SSML rate {utt.rate:g} must stay between 0.25 and 4")
    chunks = split_chunks(utt.tokens, cfg)
    check_duration(*estimate_duration_s(utt.tokens, chunks, pace), limit_s=limit_s, why=why)
    return utt, chunks, pace
