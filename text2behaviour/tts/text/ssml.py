"""A small SSML subset mapped to our markup, so SSML input is never read aloud as tags.

Supported:
  <speak> ... </speak>            the wrapper (its attributes are ignored)
  <break time="500ms"/>, "1.2s"   -> [pause=0.5], [pause=1.2] (at most MAX_PAUSE_S)
  <break strength="..."/>         none 0, x-weak 0.1, weak 0.2, medium 0.3, strong 0.5, x-strong 0.8 s
  <break/>                        -> [pause] (0.3 s)
  <prosody rate="..."> ... </prosody>
                                  speaking rate: x-slow 0.6, slow 0.8, medium 1, fast 1.25,
                                  x-fast 1.5, "80%" (0.8), "+20%" / "-20%" (1.2 / 0.8) or a
                                  plain factor "1.2". Our models have one rate per utterance:
                                  the rate multiplies the pace of the whole text (a warning says
                                  so when it wraps only part of it, or when rates differ).
Any other tag is dropped with a warning and its text is read plainly; the XML entities
&amp; &lt; &gt; &quot; &apos; are decoded. Text counts as SSML when it has an XML-like tag
(<name ...>, </name>, <name/>) other than our own markup (<breath>, <um>, <pause=0.5> ...);
anything else is left to the markup parser as it is.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field

from text2behaviour.core.errors import TextError
from text2behaviour.tts.text.markup import DEFAULT_PAUSE_S, MAX_PAUSE_S

__all__ = ["SSMLText", "is_ssml", "from_ssml", "RATES", "STRENGTHS"]

RATES = {"x-slow": 0.6, "slow": 0.8, "medium": 1.0, "default": 1.0, "fast": 1.25, "x-fast": 1.5}
STRENGTHS = {"none": 0.0, "x-weak": 0.1, "weak": 0.2, "medium": DEFAULT_PAUSE_S, "strong": 0.5, "x-strong": 0.8}

_DETECT = re.compile(r"^\s*(<\?xml[^>]*\?>\s*)?<speak\b|<(break|prosody)\b", re.IGNORECASE)
_TAG = re.compile(r"<(/?)([A-Za-z][\w:.-]*)((?:\s+[\w:.-]+\s*=\s*(?:\"[^\"]*\"|'[^']*'))*)\s*(/?)>")
_ATTR = re.compile(r"([\w:.-]+)\s*=\s*(?:\"([^\"]*)\"|'([^']*)')")
_OUR_MARKUP = {"breath", "uh", "um", "er", "erm", "uhm", "pause"}


@dataclass
class SSMLText:
    """Converted text (our markup), the speaking-rate factor, and warnings."""

    text: str
    rate: float = 1.0
    warnings: list[str] = field(default_factory=list)


def is_ssml(text: str) -> bool:
    """True for text that starts with <speak> or has any XML-like tag other than our own
    <breath>/<um>/<pause> markup."""
    return bool(_DETECT.search(text)) or any(
        m.group(2).lower() not in _OUR_MARKUP or m.group(3) or m.group(1) for m in _TAG.finditer(text))


def _attrs(raw: str) -> dict[str, str]:
    return {m.group(1).lower(): m.group(2) if m.group(2) is not None else m.group(3) for m in _ATTR.finditer(raw)}


def _seconds(value: str, written: str) -> float:
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*(ms|s)\s*", value, re.IGNORECASE)
    if not m:
        raise TextError(f"SSML {written}: time {value!r} must be like 500ms or 1.2s")
    s = float(m.group(1)) / (1000.0 if m.group(2).lower() == "ms" else 1.0)
    if s > MAX_PAUSE_S:
        raise TextError(f"SSML {written}: a break is at most {MAX_PAUSE_S:g} s, got {value}")
    return s


def _rate(value: str, written: str) -> float:
    v = value.strip().lower()
    if v in RATES:
        return RATES[v]
    m = re.fullmatch(r"([+-]?)([0-9]*\.?[0-9]+)(%?)", v)
    if not m:
        raise TextError(f"SSML {written}: rate {value!r} must be x-slow, slow, medium, fast, x-fast, N% or a factor")
    x = float(m.group(2))
    if m.group(3):
        r = 1.0 + (x if m.group(1) != "-" else -x) / 100.0 if m.group(1) else x / 100.0
    else:
        r = x
    if not (0.25 <= r <= 4.0):
        raise TextError(f"SSML {written}: rate {value!r} gives a factor {r:g} outside 0.25..4")
    return r


def from_ssml(text: str) -> SSMLText:
    """SSML (the subset in the module docstring) -> our markup, rate and warnings."""
    out: list[str] = []
    warn: list[str] = []
    rates: list[float] = []
    open_rates: list[float | None] = []  # prosody stack (None: a prosody without rate)
    covered = 0  # characters of spoken text outside every rated prosody
    pos = 0
    unknown: list[str] = []
    body = re.sub(r"^\s*<\?xml[^>]*\?>", "", text)
    for m in _TAG.finditer(body):
        piece = body[pos:m.start()]
        out.append(piece)
        if piece.strip() and not any(r is not None for r in open_rates):
            covered += len(piece.strip())
        pos = m.end()
        closing, name, raw, _ = m.group(1), m.group(2).lower(), m.group(3), m.group(4)
        written = m.group(0)
        if name in _OUR_MARKUP and not raw:
            out.append(" " if closing else f" [{name}] ")  # our own <breath>, <um>, <breath/> markup
        elif name == "speak":
            out.append(" ")
        elif name == "break":
            a = _attrs(raw)
            if "time" in a:
                out.append(f" [pause={_seconds(a['time'], written):g}] ")
            elif "strength" in a:
                if a["strength"] not in STRENGTHS:
                    raise TextError(f"SSML {written}: strength must be one of {', '.join(STRENGTHS)}")
                s = STRENGTHS[a["strength"]]
                out.append(f" [pause={s:g}] " if s > 0 else " ")
            else:
                out.append(" [pause] ")
        elif name == "prosody":
            if closing:
                if open_rates:
                    open_rates.pop()
            else:
                a = _attrs(raw)
                r = _rate(a["rate"], written) if "rate" in a else None
                if r is not None:
                    rates.append(r)
                if set(a) - {"rate"}:
                    extra = ', '.join(sorted(set(a) - {'rate'}))
                    warn.append(f"SSML prosody {extra} not supported (only rate): ignored")
                open_rates.append(r)
            out.append(" ")
        else:
            if name not in unknown:
                unknown.append(name)
            out.append(" ")
    tail = body[pos:]
    out.append(tail)
    if tail.strip() and not any(r is not None for r in open_rates):
        covered += len(tail.strip())
    if unknown:
        tags = ', '.join('<' + u + '>' for u in unknown)
        warn.append(f"SSML tag(s) {tags} not supported: their text is read plainly")
    rate = 1.0
    if rates:
        rate = rates[0]
        if len(set(rates)) > 1:
            got = ', '.join(f'{r:g}' for r in rates)
            warn.append(f"SSML: one speaking rate per text; using the first, {rate:g} (got {got})")
        elif covered:
            warn.append(f"SSML: prosody rate {rate:g} applies to the whole text, not only the part it wraps")
    converted = html.unescape(re.sub(r"[ \t]+", " ", "".join(out))).strip()
    return SSMLText(converted, rate, warn)
