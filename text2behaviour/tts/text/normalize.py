"""English text normalisation: numbers, dates, times, money, units, abbreviations, symbols.

`normalize(text) -> (normalized, warnings)`. The output holds only ASCII letters, apostrophes,
spaces and the prosodic punctuation of the symbol table. Emoji and letters of scripts the
phonemizer's English voice cannot read are dropped, each drop reported in `warnings`.
Markup ([breath], [pause=0.6], ...) must be split out before calling this (see markup.py).
"""

from __future__ import annotations

import re
import unicodedata

from text2behaviour.tts.text.numbers import cardinal, digits, number, ordinal, year

__all__ = ["normalize", "TextWarning"]


class TextWarning(UserWarning):
    """Something in the input text was dropped or could not be read as written."""


_MONTHS = (
    "January February March April May June July August September October November December"
).split()
_MONTH_RE = "|".join(_MONTHS + [m[:3] + r"\.?" for m in _MONTHS if len(m) > 3] + ["Sept\\.?"])
_LETTERS = {
    "a": "ay", "b": "bee", "c": "see", "d": "dee", "e": "ee", "f": "eff", "g": "jee", "h": "aitch",
    "i": "eye", "j": "jay", "k": "kay", "l": "el", "m": "em", "n": "en", "o": "oh", "p": "pee",
    "q": "cue", "r": "ar", "s": "ess", "t": "tee", "u": "you", "v": "vee", "w": "double you",
    "x": "ex", "y": "why", "z": "zee",
}
_ABBREV = {
    "mr": "mister", "mrs": "missus", "ms": "miz", "prof": "professor", "jr": "junior",
    "sr": "senior", "vs": "versus", "etc": "et cetera", "mt": "mount", "no": "number",
    "gen": "general", "capt": "captain", "lt": "lieutenant", "sgt": "sergeant", "col": "colonel",
    "ave": "avenue", "rd": "road", "co": "company", "ltd": "limited", "inc": "incorporated",
    "approx": "approximately", "dept": "department", "fig": "figure", "govt": "government",
}
_UNITS = {
    "km": "kilometers", "kg": "kilograms", "cm": "centimeters", "mm": "millimeters",
    "m": "meters", "g": "grams", "mg": "milligrams", "l": "liters", "ml": "milliliters",
    "mi": "miles", "ft": "feet", "lb": "pounds", "lbs": "pounds", "oz": "ounces",
    "mph": "miles per hour", "kph": "kilometers per hour", "km/h": "kilometers per hour",
    "hz": "hertz", "khz": "kilohertz", "mhz": "megahertz", "ghz": "gigahertz", "kb": "kilobytes",
    "mb": "megabytes", "gb": "gigabytes", "tb": "terabytes", "ms": "milliseconds",
    "s": "seconds", "sec": "seconds", "min": "minutes", "h": "hours", "hr": "hours",
    "hrs": "hours", "kw": "kilowatts", "w": "watts", "v": "volts", "°c": "degrees celsius",
    "°f": "degrees fahrenheit", "°": "degrees",
}
_SPELL = {"usa", "uk", "eu", "un", "fbi", "cia", "bbc", "cnn", "ceo", "cpu", "gpu", "url",
          "api", "html", "pdf", "tv", "dj", "id", "ai", "ok", "pc", "us", "nyc", "mp", "phd"}
_CURRENCY = {"$": ("dollar", "dollars", "cent", "cents"), "£": ("pound", "pounds", "penny", "pence"),
             "€": ("euro", "euros", "cent", "cents"), "¥": ("yen", "yen", "sen", "sen")}
_SYMBOLS = {"&": " and ", "@": " at ", "%": " percent ", "+": " plus ", "=": " equals ",
            "#": " hash ", "×": " times ", "*": " ", "/": " slash ", "°": " degrees ",
            "~": " about ", "<": " less than ", ">": " more than ", "^": " ", "_": " ", "|": " ",
            "\\": " ", "[": " ", "]": " ", "{": " ", "}": " ", "(": ", ", ")": ", "}
_PUNCT_MAP = {
    "\u2018": "'", "\u2019": "'", "\u201a": "'", "\u201b": "'", "`": "'", "\u00b4": "'",
    "\u201c": '"', "\u201d": '"', "\u201e": '"', "\u00ab": '"', "\u00bb": '"',
    "\u2013": "-", "\u2012": "-", "\u2010": "-", "\u2011": "-", "\u2212": "-",
    "\u2014": " — ", "\u2015": " — ", "\u2026": "…", "\u00bf": "", "\u00a1": "",
    "\u00bd": " and a half", "\u00bc": " and a quarter", "\u00be": " and three quarters",
    "\u00df": "ss", "\u00e6": "ae", "\u00c6": "AE", "\u0153": "oe", "\u0152": "OE", "\u00f8": "o",
    "\u00d8": "O", "\u0142": "l", "\u0141": "L", "\u0111": "d", "\u0110": "D", "\u00fe": "th",
    "\u00de": "Th", "\u00f0": "d", "\u0131": "i", "\u00a0": " ", "\u3000": " ",
}
_NUM = r"\d[\d,]*(?:\.\d+)?"
_RUN_START = r"(?<!\d)(?<!\d[.,])"  # a match may start only where a numeral starts (linear time)
_MAX_RUN = 200  # longer runs without a space are cut into pieces of this length (linear time)
# fillers written in capitals; not 'ER' (also the initialism of emergency room)
_CAPS_FILLERS = {"um", "uh", "uhm", "erm"}
_SCALE = r"(?:\s?(thousand|million|billion|trillion|k|m|bn)\b)?"
_SCALE_WORDS = {"k": "thousand", "m": "million", "bn": "billion"}


def _unicode(text: str, warn: list[str]) -> str:
    text = "".join(_PUNCT_MAP.get(c, c) for c in text)
    text = unicodedata.normalize("NFKC", text)
    out = []
    dropped: dict[str, int] = {}
    for ch in unicodedata.normalize("NFKD", text):
        if unicodedata.combining(ch):
            continue  # accents: café -> cafe
        ch = _PUNCT_MAP.get(ch, ch)
        if len(ch) != 1:
            out.append(ch)
            continue
        if ch.isascii() or ch in "—…°×£€¥":
            out.append(" " if ch.isspace() or not ch.isprintable() else ch)  # newlines, tabs: word breaks
            continue
        cat = unicodedata.category(ch)
        if cat.startswith("Z") or cat == "Cc":
            out.append(" ")
        elif cat.startswith("P"):
            out.append(",")
        else:
            dropped[ch] = dropped.get(ch, 0) + 1
            out.append(" ")
    if dropped:
        shown = "".join(list(dropped)[:10])
        warn.append(f"dropped {sum(dropped.values())} unsupported character(s) {shown!r} (emoji or non-Latin script)")
    return "".join(out)


def _spell(word: str) -> str:
    return " ".join(_LETTERS[c] for c in word.lower() if c in _LETTERS)


def _url(m: re.Match) -> str:
    s = m.group(0)
    s = re.sub(r"^(https?|ftp)://", "", s, flags=re.I)  # read as people do: no scheme
    s = re.sub(r"^www\.", "double you double you double you dot ", s, flags=re.I)
    s = s.replace("@", " at ").replace(".", " dot ").replace("/", " slash ")
    s = s.replace("-", " dash ").replace("_", " underscore ").replace(":", " colon ")
    s = s.replace("?", " question mark ").replace("=", " equals ").replace("&", " and ")
    return " " + re.sub(r"\d+", lambda g: " " + digits(g.group(0)) + " ", s) + " "


def _money(m: re.Match) -> str:
    sym, amount, scale = m.group(1), m.group(2).replace(",", ""), m.group(3)
    one, many, sub1, subn = _CURRENCY[sym]
    if scale:
        scale = _SCALE_WORDS.get(scale.lower(), scale.lower())
        return f" {number(amount)} {scale} {many} "
    whole, _, frac = amount.partition(".")
    w = whole.lstrip("0") or "0"
    out = f"{number(w)} {one if w == '1' else many}"
    if frac and int(frac[:2].ljust(2, "0")):
        c = int(frac[:2].ljust(2, "0"))
        out = (out + " and " if w != "0" else "") + f"{cardinal(c)} {sub1 if c == 1 else subn}"
    return f" {out} "


def _time(m: re.Match) -> str:
    h, mnt, ampm = int(m.group(1)), int(m.group(2)), m.group(3)
    if h > 24 or mnt > 59:
        return m.group(0).replace(":", " ")
    words = cardinal(h)
    if mnt == 0:
        words += "" if ampm else " o'clock"
    elif mnt < 10:
        words += " oh " + cardinal(mnt)
    else:
        words += " " + cardinal(mnt)
    if ampm:
        words += " " + _spell(ampm.replace(".", ""))
    return f" {words} "


def _month(name: str) -> str:
    key = name.rstrip(".").lower()[:3]
    return next(mo for mo in _MONTHS if mo.lower().startswith(key))


def _num_token(m: re.Match) -> str:
    s = m.group(0)
    plain = s.replace(",", "")
    if "." not in plain and len(plain) == 4 and "," not in s and 1100 <= int(plain) <= 2099:
        return " " + year(int(plain)) + " "
    if "," in s and not re.fullmatch(r"\d{1,3}(,\d{3})+(\.\d+)?", s):
        return " , ".join(number(p) for p in s.split(",") if p)  # a list "1,2,3"
    if plain.startswith("0") and len(plain) > 1 and "." not in plain:
        return " " + digits(plain) + " "
    return " " + number(s) + " "


def _unit_word(number: str, unit: str) -> str:
    """Spoken unit after `number`: plural, singular after exactly "1" (degrees stay plural)."""
    word = _UNITS[unit.lower()]
    if number == "1" and unit.lower() not in ("°c", "°f"):
        return word.removesuffix("s").replace("feet", "foot")
    return word


def _plural(words: str) -> str:
    """'nineteen ninety' -> 'nineteen nineties'."""
    return words[:-1] + "ies" if words.endswith("y") else words + "s"


def _abbrev(m: re.Match) -> str:
    word, nxt = m.group(1), m.group(2)
    low = word.lower()
    if low == "dr":
        return "Doctor " if nxt[:1].isupper() else "Drive "
    if low == "st":
        return "Saint " if nxt[:1].isupper() else "Street "
    if low == "no" and not nxt[:1].isdigit():
        return m.group(0)
    return _ABBREV[low] + " "


def _acronym(m: re.Match) -> str:
    w = m.group(0)
    if w.lower() in _CAPS_FILLERS:
        return w.lower()  # 'UM', 'UH' (all-caps transcripts, shouting) are fillers, not initialisms
    if w.lower() in _SPELL or not re.search(r"[AEIOUY]", w) or len(w) <= 2:
        return _spell(w)
    return w


def _cut(run: str, warn: list[str]) -> str:
    """A run of more than _MAX_RUN characters without a space (no word or URL is that long)
    is read in pieces of _MAX_RUN: every rule below then costs at most O(_MAX_RUN) per
    character, so normalisation is linear in the text length."""
    warn.append(f"a run of {len(run)} characters without a space was read in pieces of {_MAX_RUN}")
    return " ".join(run[i : i + _MAX_RUN] for i in range(0, len(run), _MAX_RUN))


def normalize(text: str) -> tuple[str, list[str]]:
    """Raw English text -> (normalised text, warnings). Never raises on odd characters."""
    warn: list[str] = []
    s = _unicode(text, warn)
    s = re.sub(r"\s+", " ", s)
    s = re.sub(r"\S{%d,}" % (_MAX_RUN + 1), lambda m: _cut(m.group(0), warn), s)
    s = re.sub(r"(?<![\w.+-])[\w.+-]+@[\w-]+(?:\.[\w-]+)+", _url, s)
    s = re.sub(r"\b(?:(?:https?|ftp)://|www\.)[^\s,;!?\"']+[^\s,;!?\"'.]", _url, s, flags=re.I)
    s = re.sub(r"(?<![\w-])[\w-]+\.(?:com|org|net|io|edu|gov|co\.uk|de|ai)\b", _url, s, flags=re.I)
    s = re.sub(r"([$£€¥])\s?(" + _NUM + r")" + _SCALE, _money, s, flags=re.I)
    s = re.sub(_RUN_START + r"(" + _NUM + r")\s?(?:%|percent\b)", lambda m: f" {number(m.group(1))} percent ", s)
    s = re.sub(r"\b(\d{1,2}):(\d{2})(?::\d{2})?\s*([ap]\.?m\.?)?(?![\w])", _time, s, flags=re.I)
    s = re.sub(r"\b(\d{4})-(\d{2})-(\d{2})\b",
               lambda m: f" {_MONTHS[int(m.group(2)) - 1] if 1 <= int(m.group(2)) <= 12 else m.group(2)} "
               f"{ordinal(int(m.group(3)))}, {year(int(m.group(1)))} ", s)
    s = re.sub(r"\b(\d{1,2})/(\d{1,2})/(\d{2}|\d{4})\b",
               lambda m: (f" {_MONTHS[int(m.group(1)) - 1]} {ordinal(int(m.group(2)))}, "
                          f"{year(int(m.group(3))) if len(m.group(3)) == 4 else digits(m.group(3))} ")
               if 1 <= int(m.group(1)) <= 12 and 1 <= int(m.group(2)) <= 31 else m.group(0).replace("/", " slash "), s)
    s = re.sub(r"\b(" + _MONTH_RE + r")\s+(\d{1,2})(?:st|nd|rd|th)?\b(?!:)",
               lambda m: f"{_month(m.group(1))} {ordinal(int(m.group(2)))}", s)
    # "the 2nd of May" keeps its one article: a written "the" before the day is absorbed
    s = re.sub(r"(?:\b([Tt]he)\s+)?\b(\d{1,2})(?:st|nd|rd|th)?\s+(?:of\s+)?(" + _MONTH_RE + r")\b",
               lambda m: f"{m.group(1) or 'the'} {ordinal(int(m.group(2)))} of {_month(m.group(3))}", s)
    s = re.sub(r"\b(\d+)(st|nd|rd|th)\b", lambda m: f" {ordinal(m.group(1))} ", s, flags=re.I)
    s = re.sub(r"(?<![\w\d])-(?=\.?\d)", " minus ", s)
    s = re.sub(r"\b(\d{1,3}0)'?s\b", lambda m: " " + _plural(year(int(m.group(1))) if len(m.group(1)) == 4
               else cardinal(int(m.group(1)))) + " ", s)
    s = re.sub(r"(?<![\w.,])(\d[\d,]*(?:\.\d+)?)\s*(?:-|to)\s*(\d[\d,]*(?:\.\d+)?)(?=\s*[a-zA-Z°%]|\b)",
               lambda m: f" {m.group(1)} to {m.group(2)} ", s)
    units = "|".join(sorted(map(re.escape, _UNITS), key=len, reverse=True))
    s = re.sub(_RUN_START + r"(" + _NUM + r")\s?(" + units + r")(?![\w])",
               lambda m: f" {m.group(1)} {_unit_word(m.group(1), m.group(2))} ", s, flags=re.I)
    s = re.sub(r"#(?=\d)", " number ", s)
    s = re.sub(r"(?<!\d)\.(\d+)", r" 0.\1", s)
    s = re.sub(r"\d[\d,]*(?:\.\d+)?", _num_token, s)
    s = re.sub(r"\b(?:[A-Za-z]\.){2,}", lambda m: " " + _spell(m.group(0).replace(".", "")) + " ", s)
    s = re.sub(r"\b(Dr|St|Mr|Mrs|Ms|Prof|Jr|Sr|Vs|Etc|Mt|No|Gen|Capt|Lt|Sgt|Col|Ave|Rd|Co|Ltd|Inc|Approx|Dept|Fig|Govt)"
               r"\.\s*(\S?)",
               lambda m: _abbrev(m) + m.group(2), s, flags=re.I)
    s = re.sub(r"\be\.g\.", "for example", s, flags=re.I)
    s = re.sub(r"\bi\.e\.", "that is", s, flags=re.I)
    s = re.sub(r"\b[A-Z]{2,5}s?\b", lambda m: _acronym(m) if not m.group(0).endswith("s") or m.group(0).isupper()
               else _spell(m.group(0)[:-1]) + "s", s)
    for k, v in _SYMBOLS.items():
        s = s.replace(k, v)
    s = re.sub(r"(?<=[A-Za-z])-(?=[A-Za-z])", " ", s)  # twenty-one -> twenty one
    s = s.replace('"', " ").replace("-", " — ").replace("...", "…")
    s = re.sub(r"(?<![A-Za-z])'|'(?![A-Za-z])", " ", s)  # quotes, not apostrophes
    bad = sorted(set(re.findall(r"[^A-Za-z' ,.!?;:—…]", s)))
    if bad:
        warn.append(f"dropped symbol(s) {''.join(bad)!r}")
        s = re.sub(r"[^A-Za-z' ,.!?;:—…]", " ", s)
    s = re.sub(r"\s+", " ", s)
    s = re.sub(r" ([,.!?;:…])", r"\1", s)
    s = re.sub(r"([,;:—])(?:\s*[,;:—])+", r"\1", s)  # ", ," -> ","
    s = re.sub(r"\s+", " ", s).strip()
    s = re.sub(r"^[,;:—\s]+", "", s)
    return s, warn
