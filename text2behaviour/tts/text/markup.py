"""Spontaneous-speech markup: breaths, fillers and pauses split out of the text.

Recognised (case-insensitive, in [], () or <> brackets, spaces inside allowed):
  breath                 -> a breath token
  uh, um, er, erm, uhm   -> a filler token ([uh] for uh/er, [um] for um/erm/uhm)
  pause, pause=SECONDS   -> a pause token (default 0.3 s, at most 10 s)
Filler *words* (uh, um, er, erm, uhm written as plain words) are found later, word by word,
by the front end, so that the option to turn word detection off lives in one place.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from text2behaviour.core.errors import TextError
from text2behaviour.tts.text.symbols import BREATH, FILLERS, PAUSE

__all__ = ["Event", "parse_markup", "unknown_markup", "FILLER_WORDS", "DEFAULT_PAUSE_S", "MAX_PAUSE_S"]

DEFAULT_PAUSE_S = 0.3
MAX_PAUSE_S = 10.0
FILLER_WORDS = {"uh": "uh", "er": "uh", "um": "um", "erm": "um", "uhm": "um"}

_TAG = re.compile(
    r"[\[(<]\s*(breath|uh|um|er|erm|uhm|pause)\s*(?:=\s*([^\]\)>\s]*)\s*)?[\])>]",
    re.IGNORECASE,
)
# what looks like markup but is none of ours: one word in square brackets, maybe with a value
_LOOKS_LIKE_TAG = re.compile(r"\[\s*[A-Za-z][A-Za-z_-]*\s*(?:=\s*[^\]\s]*\s*)?\]")
KNOWN_MARKUP = "[breath] [uh] [um] [er] [erm] [uhm] [pause] [pause=SECONDS]"


@dataclass(frozen=True)
class Event:
    """A markup event: kind in breath|filler|pause, its symbol, pause seconds, written form."""

    kind: str
    symbol: str
    duration: float | None = None
    written: str = ""

    @property
    def canonical(self) -> str:
        """How the event appears in normalised text: [breath], [uh], [pause=0.6]."""
        if self.kind == "pause":
            return f"[pause={self.duration:g}]"
        return self.symbol


def _event(name: str, value: str | None, written: str) -> Event:
    name = name.lower()
    if value is not None and name != "pause":
        raise TextError(f"markup {written!r}: only [pause=SECONDS] takes a value")
    if name == "breath":
        return Event("breath", BREATH, written=written)
    if name == "pause":
        if value is None or value == "":
            return Event("pause", PAUSE, DEFAULT_PAUSE_S, written)
        try:
            d = float(value.rstrip("sS"))
        except ValueError:
            raise TextError(f"markup {written!r}: pause length {value!r} is not a number of seconds") from None
        if not (0.0 <= d <= MAX_PAUSE_S):
            raise TextError(f"markup {written!r}: pause length must be 0..{MAX_PAUSE_S:g} s, got {value}")
        return Event("pause", PAUSE, d, written)
    filler = FILLER_WORDS[name]
    return Event("filler", FILLERS[filler], written=written)


def unknown_markup(text: str) -> str | None:
    """The warning for bracketed words in plain `text` (what parse_markup left) that look like
    markup but are not ours, such as [laugh]: they are read aloud as words. None if there are none."""
    found = list(dict.fromkeys(m.group(0) for m in _LOOKS_LIKE_TAG.finditer(text)))
    if not found:
        return None
    return f"unknown markup {' '.join(found)} read as text; known: {KNOWN_MARKUP}"


def parse_markup(text: str) -> list[str | Event]:
    """Split `text` into plain-text strings and Events, in order (no empty strings)."""
    out: list[str | Event] = []
    pos = 0
    for m in _TAG.finditer(text):
        if m.start() > pos:
            out.append(text[pos : m.start()])
        out.append(_event(m.group(1), m.group(2), m.group(0)))
        pos = m.end()
    if pos < len(text):
        out.append(text[pos:])
    return out
