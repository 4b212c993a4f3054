"""The text front end: markup + normalisation + breath/filler planning + phonemes -> tokens.

    >>> utt = analyze("So [breath] uh, I think that's, um, right.")
    >>> [t.symbol for t in utt.tokens][:4]
    ['s', 'ˈ', 'oʊ', '[breath]']

Breath, filler and pause tokens are split out before espeak sees the text and are never
dropped. Modes:
  breaths: marked (only [breath] markup) | auto (markup + planned breaths at phrase boundaries
           only, `_plan_breaths`) | none (marked breaths become silent pauses; none are added)
  fillers: marked ([uh]/[um] markup and the words uh, um, er, erm, uhm) | auto (marked +
           seeded fillers at the corpus recipe's sites, `_plan_fillers`) | none (no word
           detection: uh/um are read as ordinary words, and [uh]/[um] markup as the words uh/um)
A planned breath or filler never goes beside an event the user wrote or another planned one
(`_free`), and the user's markup is kept as written.
"""

from __future__ import annotations

import dataclasses
import random
import re
import warnings
from dataclasses import dataclass, field

from text2behaviour.core.errors import InputError, TextError
from text2behaviour.core.io import check_text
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
# auto breaths: a clause opened by a conjunction without punctuation ("... and then I ...")
_COORDINATORS = {"and", "but", "or", "so"}
_SUBJECTS = {"i", "you", "he", "she", "we", "they", "it", "there", "then"}
_SUBORDINATORS = {"because", "although", "unless", "whereas"}
_MIN_SPLIT_WORDS = 3  # a long group is split only where both parts have this many words
# auto fillers: the sites of recipes/demo/spontaneous.py (the corpus the TTS learnt fillers from)
_FUNCTION_WORDS = set(
    "a an the and but or so because if when while that which who this these those his her "
    "their its my our your to of in on at for with from by about into as than then there "
    "is was are were be been has had have will would can could should i you he she we they it "
    "not very some any no all".split()
)
_CLAUSE_STARTERS = set("and but so because if when while then well i he she we they you it there".split())
_MAX_FILLERS_PER_SENTENCE = 2
_MIN_FILLER_GAP = 2  # words from one automatic filler to the next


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
    max_group_words: int = 12  # auto breaths: split longer breath groups, at phrase boundaries only
    clause_min_words: int = 5  # auto breaths: breathe at , ; : — once a group has this many words
    filler_rate: float = 0.05  # auto fillers: expected fillers per word (before the spacing limits)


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


def _is_word(u) -> bool:
    return isinstance(u, tuple) and u[0] == "w"


def _is_punct(u) -> bool:
    return isinstance(u, tuple) and u[0] == "p"


def _left(units: list, j: int) -> int:
    """Index of the nearest unit before position j that is not punctuation (-1: none)."""
    k = j - 1
    while k >= 0 and _is_punct(units[k]):
        k -= 1
    return k


def _free(units: list, j: int) -> bool:
    """Whether an automatic event may go before units[j]: the nearest non-punctuation units on
    both sides are words, so it is never beside a breath, filler or pause (written or planned),
    nor at the start or end of the text."""
    if j >= len(units) or not _is_word(units[j]):  # first: a run of punctuation is not walked per unit
        return False
    k = _left(units, j)
    return k >= 0 and _is_word(units[k])


def _boundaries(units: list) -> dict[int, str]:
    """Phrase boundaries where a breath may go, {position: "sentence" | "clause" | "conjunction"}:
    after sentence or clause punctuation, or (for long groups only) before a conjunction that opens
    a clause ("... the market and then I ...", "... because it ...")."""
    out: dict[int, str] = {}
    for j in range(1, len(units)):
        if not _free(units, j):
            continue
        marks = {units[i][1] for i in range(_left(units, j) + 1, j)}
        if marks & _SENTENCE_END:
            out[j] = "sentence"
        elif marks & _CLAUSE:
            out[j] = "clause"
        elif not marks:
            w = units[j][1].lower()
            nxt = units[j + 1][1].lower() if j + 1 < len(units) and _is_word(units[j + 1]) else ""
            if w in _SUBORDINATORS or (w in _COORDINATORS and nxt in _SUBJECTS):
                out[j] = "conjunction"
    return out


def _plan_breaths(units: list, cfg: FrontendConfig) -> list:
    """Insert breath Events at phrase boundaries only (`_boundaries`), never inside a clause nor
    beside another event: at every sentence end, at clause punctuation once the breath group has
    `clause_min_words` words, and, in a group still longer than `max_group_words`, at its most
    central remaining boundary (punctuation first, then a clause-opening conjunction), again in
    each half while it is too long. A clause with no such boundary is not split."""
    bounds = _boundaries(units)
    spoken = [0]  # spoken[j]: spoken units before position j
    for u in units:
        spoken.append(spoken[-1] + _is_spoken(u))
    chosen: set[int] = set()
    start = 0  # spoken count at the last breath or pause
    for j, u in enumerate(units):
        if isinstance(u, Event) and u.kind in ("breath", "pause"):
            start = spoken[j]
        kind = bounds.get(j)
        if kind == "sentence" or (kind == "clause" and spoken[j] - start >= cfg.clause_min_words):
            chosen.add(j)
            start = spoken[j]

    def split(lo: int, hi: int) -> None:  # one breath group: positions lo..hi, no breath inside
        if cfg.max_group_words <= 0 or spoken[hi] - spoken[lo] <= cfg.max_group_words:
            return
        for tier in (("clause",), ("conjunction",)):
            cands = [j for j in range(lo + 1, hi) if bounds.get(j) in tier
                     and min(spoken[j] - spoken[lo], spoken[hi] - spoken[j]) >= _MIN_SPLIT_WORDS]
            if cands:
                j = min(cands, key=lambda j: (max(spoken[j] - spoken[lo], spoken[hi] - spoken[j]), j))
                chosen.add(j)
                split(lo, j)
                split(j, hi)
                return

    cuts = sorted(chosen | {j for j, u in enumerate(units) if isinstance(u, Event) and u.kind in ("breath", "pause")})
    for lo, hi in zip([0, *cuts], [*cuts, len(units)], strict=True):
        split(lo, hi)
    out: list = []
    for j, u in enumerate(units):
        if j in chosen:
            out.append(Event("breath", BREATH, written="auto"))
        out.append(u)
    return out


def _filler_sites(units: list) -> list[tuple[int, float]]:
    """Where the corpus recipe (recipes/demo/spontaneous.py) puts fillers, as (position, weight):
    after a comma/clause mark (1.0), after a clause-initial word such as "and", "so", "I" (1.0),
    between a function word and a content word of more than three letters (0.8), at the start of
    a sentence after the first (0.5). Only positions `_free` allows: never the text's start."""
    sites: list[tuple[int, float]] = []
    for j in range(1, len(units)):
        if not _free(units, j):
            continue
        k = _left(units, j)
        marks = {units[i][1] for i in range(k + 1, j)}
        prev, cur = units[k][1].lower(), units[j][1].lower()
        opens = k == 0 or not _is_word(units[k - 1])  # units[k] begins a sentence, clause or group
        if marks & _SENTENCE_END:
            sites.append((j, 0.5))
        elif marks & _CLAUSE or (not marks and opens and prev in _CLAUSE_STARTERS):
            sites.append((j, 1.0))
        elif not marks and prev in _FUNCTION_WORDS and cur not in _FUNCTION_WORDS and len(cur) > 3:
            sites.append((j, 0.8))
    return sites


def _plan_fillers(units: list, cfg: FrontendConfig, rng: random.Random) -> list:
    """Insert filler Events at `_filler_sites`, seeded: each site with probability proportional to
    its weight, scaled so that the expected count is `filler_rate` per word (at most 0.5 a site),
    at most two a sentence and at least two words apart, never beside another event."""
    sites = _filler_sites(units)
    n_words = sum(_is_word(u) for u in units)
    total = sum(w for _, w in sites)
    scale = cfg.filler_rate * n_words / total if total else 0.0
    ordinal = [0]  # ordinal[j]: words before position j
    sentence = [0]  # sentence[j]: sentence ends before position j
    for u in units:
        ordinal.append(ordinal[-1] + _is_word(u))
        sentence.append(sentence[-1] + (_is_punct(u) and u[1] in _SENTENCE_END))
    chosen: dict[int, str] = {}
    last = -_MIN_FILLER_GAP
    per_sentence: dict[int, int] = {}
    for j, w in sites:
        if ordinal[j] - last < _MIN_FILLER_GAP or per_sentence.get(sentence[j], 0) >= _MAX_FILLERS_PER_SENTENCE:
            continue
        if rng.random() < min(0.5, w * scale):
            chosen[j] = FILLERS[rng.choice(("uh", "um"))]
            last = ordinal[j]
            per_sentence[sentence[j]] = per_sentence.get(sentence[j], 0) + 1
    out: list = []
    for j, u in enumerate(units):
        if j in chosen:
            out.append(Event("filler", chosen[j], written="auto"))
        out.append(u)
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
    check_text(text)  # an undecodable byte or a lone surrogate: one line naming its position, before any work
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
