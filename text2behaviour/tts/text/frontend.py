"""The text front end: markup + normalisation + breath/filler planning + phonemes -> tokens.

    >>> utt = analyze("So [breath] uh, I think that's, um, right.")
    >>> [t.symbol for t in utt.tokens][:4]
    ['s', 'ˈ', 'oʊ', '[breath]']

Breath, filler and pause tokens are split out before espeak sees the text and are never
dropped. Modes:
  breaths: marked (only [breath] markup) | auto (markup + planned breaths at breath-group
           boundaries) | none (marked breaths become silent pauses; none are added)
  fillers: marked ([uh]/[um] markup and the words uh, um, er, erm, uhm) | auto (marked +
           random fillers at `filler_rate`, seeded) | none (no word detection: uh/um are read as
           ordinary words, and [uh]/[um] markup as the words uh/um)
"""

from __future__ import annotations

import dataclasses
import random
import re
import warnings
from dataclasses import dataclass, field

from text2behaviour.core.errors import InputError, TextError
from text2behaviour.tts.text.markup import DEFAULT_PAUSE_S, FILLER_WORDS, Event, parse_markup, unknown_markup
from text2behaviour.tts.text.normalize import TextWarning, normalize
from text2behaviour.tts.text.phonemize import phonemize_words
from text2behaviour.tts.text.ssml import from_ssml, is_ssml
from text2behaviour.tts.text.symbols import BREATH, FILLERS, PAUSE, SPACE, symbol_kind

__all__ = ["Token", "Utterance", "FrontendConfig", "analyze", "analyze_many", "warm_cache", "format_reading", "MODES"]

MODES = ("marked", "auto", "none")
_SENTENCE_END = {".", "!", "?", "…"}
_CLAUSE = {",", ";", ":", "—"}
_WORD_RE = re.compile(r"[A-Za-z]+(?:'[A-Za-z]+)*'?|[,.!?;:—…]")


@dataclass
class Token:
    """One input symbol. kind: phone|punct|space|breath|filler|pause; word indexes Utterance.words."""

    symbol: str
    kind: str
    word: int | None = None
    duration: float | None = None  # pause tokens: seconds of silence

    def to_json(self) -> dict:
        return {"symbol": self.symbol, "kind": self.kind, "word": self.word}


@dataclass
class Utterance:
    """The front end's reading of one text."""

    text: str
    normalized: str
    tokens: list[Token]
    words: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    rate: float = 1.0  # speaking-rate factor from SSML <prosody rate> (multiplies the pace)

    @property
    def symbols(self) -> list[str]:
        return [t.symbol for t in self.tokens]

    def to_json(self) -> dict:
        return {"normalized": self.normalized, "tokens": [t.to_json() for t in self.tokens]}


@dataclass
class FrontendConfig:
    """Front-end settings stored in every TTS artifact."""

    breaths: str = "marked"
    fillers: str = "marked"
    voice: str = "en-us"
    max_group_words: int = 12  # auto breaths: split breath groups longer than this
    clause_min_words: int = 5  # auto breaths: breathe at , ; : — once a group has this many words
    filler_rate: float = 0.05  # auto fillers: expected fillers per word


def _check_mode(name: str, value: str) -> None:
    if value not in MODES:
        raise InputError(f"{name} must be one of {', '.join(MODES)}, got {value!r}")


def _units(text: str, fillers: str, warn: list[str]) -> list:
    """Markup + normalisation -> units: ('w', word) | ('p', punct) | Event."""
    units: list = []
    items = parse_markup(text)
    unknown = unknown_markup(" ".join(x for x in items if isinstance(x, str)))
    if unknown:
        warn.append(unknown)
    for item in items:
        if isinstance(item, Event):
            if item.kind == "filler" and fillers == "none":
                units.append(("w", "uh" if item.symbol == FILLERS["uh"] else "um"))
            else:
                units.append(item)
            continue
        norm, w = normalize(item)
        warn.extend(w)
        for m in _WORD_RE.finditer(norm):
            tok = m.group(0)
            if tok[0].isalpha():
                key = tok.lower()
                if fillers != "none" and key in FILLER_WORDS:
                    units.append(Event("filler", FILLERS[FILLER_WORDS[key]], written=tok))
                else:
                    units.append(("w", tok))
            else:
                units.append(("p", tok))
    return units


def _is_spoken(u) -> bool:
    return (isinstance(u, tuple) and u[0] == "w") or (isinstance(u, Event) and u.kind == "filler")


def _plan_breaths(units: list, cfg: FrontendConfig) -> list:
    """Insert breath Events at sentence/clause boundaries and inside long groups."""
    out: list = []
    count = 0
    last_spoken = max((i for i, u in enumerate(units) if _is_spoken(u)), default=-1)
    for i, u in enumerate(units):
        out.append(u)
        if isinstance(u, Event) and u.kind in ("breath", "pause"):
            count = 0
            continue
        if _is_spoken(u):
            count += 1
        more_words = i < last_spoken  # linear time: no scan of the rest per unit
        nxt = units[i + 1] if i + 1 < len(units) else None
        if not more_words or (isinstance(nxt, Event) and nxt.kind in ("breath", "pause")):
            continue
        if isinstance(u, tuple) and u[0] == "p" and (nxt is None or not (isinstance(nxt, tuple) and nxt[0] == "p")):
            if u[1] in _SENTENCE_END or (u[1] in _CLAUSE and count >= cfg.clause_min_words):
                out.append(Event("breath", BREATH, written="auto"))
                count = 0
    # split groups still longer than max_group_words into equal parts at word boundaries
    final: list = []
    group: list = []

    def flush() -> None:
        words = [j for j, x in enumerate(group) if _is_spoken(x)]
        n = len(words)
        if n > cfg.max_group_words > 0:
            parts = -(-n // cfg.max_group_words)
            cuts = {words[round(k * n / parts)] for k in range(1, parts)}
            for j, x in enumerate(group):
                if j in cuts:
                    final.append(Event("breath", BREATH, written="auto"))
                final.append(x)
        else:
            final.extend(group)
        group.clear()

    for u in out:
        if isinstance(u, Event) and u.kind in ("breath", "pause"):
            flush()
            final.append(u)
        else:
            group.append(u)
    flush()
    return final


def _plan_fillers(units: list, cfg: FrontendConfig, rng: random.Random) -> list:
    """Insert filler Events before words: more often at group starts than mid-clause."""
    out: list = []
    at_start = True
    for u in units:
        if isinstance(u, tuple) and u[0] == "w":
            p = min(1.0, 3 * cfg.filler_rate) if at_start else cfg.filler_rate / 2
            if rng.random() < p:
                out.append(Event("filler", FILLERS[rng.choice(("uh", "um"))], written="auto"))
        out.append(u)
        at_start = isinstance(u, Event) or (isinstance(u, tuple) and u[0] == "p")
    return out


def _written(u) -> str:
    if isinstance(u, tuple):
        return u[1]
    if u.written and u.written != "auto" and u.written[0].isalpha():
        return u.written
    return "uh" if u.symbol == FILLERS["uh"] else "um"


def analyze(
    text: str,
    breaths: str = "marked",
    fillers: str = "marked",
    seed: int = 0,
    voice: str = "en-us",
    config: FrontendConfig | None = None,
) -> Utterance:
    """Text -> Utterance (normalised text, tokens, words). Raises TextError for unreadable text.

    `config` supplies the planning parameters (its breaths/fillers/voice are overridden by the
    arguments). SSML input (tts/text/ssml.py) is mapped to our markup first. Warnings (dropped
    emoji, unknown phones, unsupported SSML) are listed in Utterance.warnings and issued as
    TextWarning.
    """
    if not isinstance(text, str):
        raise InputError(f"text must be a string, got {type(text).__name__}")
    _check_mode("breaths", breaths)
    _check_mode("fillers", fillers)
    cfg = config or FrontendConfig()
    cfg = dataclasses.replace(cfg, breaths=breaths, fillers=fillers, voice=voice)
    warn: list[str] = []
    rate = 1.0
    source = text
    if is_ssml(text):
        ssml = from_ssml(text)
        source, rate = ssml.text, ssml.rate
        warn.extend(ssml.warnings)
    units = _units(source, fillers, warn)
    if breaths == "none":
        units = [Event("pause", PAUSE, DEFAULT_PAUSE_S, u.written) if isinstance(u, Event) and u.kind == "breath" else u
                 for u in units]
    rng = random.Random(seed)
    if breaths == "auto":
        units = _plan_breaths(units, cfg)
    if fillers == "auto":
        units = _plan_fillers(units, cfg, rng)
    words = [u[1] for u in units if isinstance(u, tuple) and u[0] == "w"]
    unknown: list[str] = []
    phones = iter(phonemize_words(words, cfg.voice, unknown))
    if unknown:
        warn.append(f"espeak-ng phone(s) {''.join(sorted(set(unknown)))!r} not in the symbol table were skipped")
    tokens: list[Token] = []
    word_list: list[str] = []
    for u in units:
        if _is_spoken(u):
            if tokens and tokens[-1].kind in ("phone", "filler", "punct"):
                tokens.append(Token(SPACE, "space"))
            wi = len(word_list)
            word_list.append(_written(u))
            if isinstance(u, Event):
                tokens.append(Token(u.symbol, "filler", wi))
            else:
                tokens.extend(Token(s, "phone", wi) for s in next(phones))
        elif isinstance(u, Event):
            tokens.append(Token(u.symbol, u.kind, None, u.duration if u.kind == "pause" else None))
        else:
            if tokens and tokens[-1].kind == "space":
                tokens.pop()
            tokens.append(Token(u[1], symbol_kind(u[1])))
    if not any(t.kind != "punct" for t in tokens):
        raise TextError(f"nothing to read in {text[:60]!r}" + (f" ({warn[0]})" if warn else ""))
    for w in warn:
        warnings.warn(w, TextWarning, stacklevel=2)
    return Utterance(text=text, normalized=_render(units), tokens=tokens, words=word_list, warnings=warn, rate=rate)


def _render(units: list) -> str:
    """Units -> text with markup, for planned breaths/fillers (the normalised text shows them)."""
    out = ""
    for u in units:
        piece = u.canonical if isinstance(u, Event) else u[1]
        glue = "" if (isinstance(u, tuple) and u[0] == "p") or not out else " "
        out += glue + piece
    return out


def warm_cache(texts: list[str], voice: str = "en-us") -> None:
    """Phonemize every word of `texts` in one espeak batch (later analyze() calls hit the cache)."""
    words = []
    for t in texts:
        try:
            items = parse_markup(from_ssml(t).text if is_ssml(t) else t)
        except TextError:
            continue
        for item in items:
            if isinstance(item, str):
                words.extend(m.group(0) for m in _WORD_RE.finditer(normalize(item)[0]) if m.group(0)[0].isalpha())
    phonemize_words(words, voice)


def analyze_many(texts: list[str], **kw) -> list[Utterance]:
    """analyze() over many texts, phonemizing all words in one espeak batch first (faster)."""
    warm_cache(texts, kw.get("voice", "en-us"))
    return [analyze(t, **kw) for t in texts]


def format_reading(utt: Utterance) -> str:
    """Human-readable two-line summary: normalised text and phones grouped by word."""
    parts: list[str] = []
    for t in utt.tokens:
        if t.kind == "phone" and parts and parts[-1] and not parts[-1].startswith("["):
            parts[-1] += t.symbol
        elif t.kind == "space":
            parts.append("")
        elif t.kind == "punct":
            parts.append(t.symbol)
        else:
            parts.append(f"[pause={t.duration:g}]" if t.kind == "pause" else t.symbol)
    counts = {k: sum(t.kind == k for t in utt.tokens) for k in ("phone", "breath", "filler", "pause")}
    return (
        f"normalized: {utt.normalized}\n"
        f"phones:     {' '.join(p for p in parts if p)}\n"
        f"tokens:     {len(utt.tokens)} (" + ", ".join(f"{k}s {v}" for k, v in counts.items())
        + f"), words {len(utt.words)}"
    )
