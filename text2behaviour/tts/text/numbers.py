"""English number words: cardinals, ordinals, years, decimals, digit strings."""

from __future__ import annotations

__all__ = ["cardinal", "ordinal", "year", "decimal", "digits", "number"]

_ONES = (
    "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen "
    "fifteen sixteen seventeen eighteen nineteen"
).split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()
_SCALES = ((10**12, "trillion"), (10**9, "billion"), (10**6, "million"), (1000, "thousand"))
_ORD = {
    "one": "first", "two": "second", "three": "third", "five": "fifth", "eight": "eighth",
    "nine": "ninth", "twelve": "twelfth",
}


def _below_1000(n: int) -> str:
    parts = []
    if n >= 100:
        parts.append(_ONES[n // 100] + " hundred")
        n %= 100
    if n >= 20:
        parts.append(_TENS[n // 10] + ("-" + _ONES[n % 10] if n % 10 else ""))
    elif n or not parts:
        parts.append(_ONES[n])
    return " ".join(parts)


def cardinal(n: int) -> str:
    """12345 -> 'twelve thousand three hundred forty-five'. Beyond 10^15: digit by digit."""
    if n < 0:
        return "minus " + cardinal(-n)
    if n >= 10**15:
        return digits(str(n))
    if n < 1000:
        return _below_1000(n)
    parts = []
    for value, name in _SCALES:
        if n >= value:
            parts.append(_below_1000(n // value) + " " + name)
            n %= value
    if n:
        parts.append(_below_1000(n))
    return " ".join(parts)


def ordinal(n: int | str) -> str:
    """21 -> 'twenty-first'; a numeral string of any length is accepted too."""
    words = number(n) if isinstance(n, str) else cardinal(n)
    head, sep, last = words.rpartition(" ")
    pre, dash, unit = last.rpartition("-")
    if unit in _ORD:
        unit = _ORD[unit]
    elif unit.endswith("y"):
        unit = unit[:-1] + "ieth"
    else:
        unit += "th"
    return head + sep + pre + dash + unit


def year(n: int) -> str:
    """1999 -> 'nineteen ninety-nine', 2005 -> 'two thousand five', 1905 -> 'nineteen oh five'."""
    if not 1000 <= n <= 2999:
        return cardinal(n)
    if 2000 <= n <= 2009:
        return cardinal(n)
    hi, lo = divmod(n, 100)
    if lo == 0:
        return cardinal(hi) + " hundred" if n % 1000 else cardinal(n)
    return cardinal(hi) + " " + ("oh " + _ONES[lo] if lo < 10 else cardinal(lo))


def _long(whole: str) -> bool:
    """True for a whole-number string of 16+ significant digits: read digit by digit without
    int(), which is superlinear and refuses more than 4300 digits."""
    return len(whole.lstrip("0")) > 15


def digits(s: str) -> str:
    """'0451' -> 'zero four five one'."""
    return " ".join(_ONES[int(c)] for c in s if c.isdigit())


def decimal(s: str) -> str:
    """'3.14' -> 'three point one four', '.5' -> 'point five'."""
    whole, _, frac = s.partition(".")
    head = (digits(whole) if _long(whole) else cardinal(int(whole))) if whole else ""
    return (head + " point " + digits(frac)).strip() if frac else head


def number(s: str) -> str:
    """A numeral string with optional thousands commas and decimals -> words."""
    s = s.replace(",", "")
    if "." in s:
        return decimal(s)
    return digits(s.lstrip("0") or "0") if _long(s) else cardinal(int(s))
