"""The symbol inventory: pad, end, phones (espeak-ng IPA), punctuation and specials.

Every TTS artifact stores its `SymbolTable` as a plain list, so a model never depends on the
inventory of the package version that loads it. Ids are positions in that list; id 0 is pad.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from text2behaviour.core.errors import TextError

__all__ = [
    "PAD",
    "END",
    "BREATH",
    "PAUSE",
    "FILLERS",
    "SPACE",
    "STRESS",
    "PHONES",
    "PUNCTUATION",
    "SPECIALS",
    "SymbolTable",
    "default_symbols",
    "symbol_kind",
]

PAD = "_"
END = "~"
SPACE = " "
BREATH = "[breath]"
PAUSE = "[pause]"
FILLERS = {"uh": "[uh]", "um": "[um]"}
SPECIALS = (BREATH, FILLERS["uh"], FILLERS["um"], PAUSE)

STRESS = ("ˈ", "ˌ")
PUNCTUATION = (",", ".", "!", "?", ";", ":", "—", "…")

# espeak-ng en-us / en-gb phones as phonemizer prints them, multi-character ones included so
# that a diphthong is one symbol. Any other IPA letter (other voices) falls back to the single
# characters below.
_MULTI = (
    "tʃ", "dʒ", "n̩", "l̩", "m̩", "iː", "eː", "aː", "ɑː", "ɔː", "oː", "uː", "ɜː", "aɪ", "aʊ",
    "eɪ", "oʊ", "ɔɪ", "əʊ", "ɪə", "eə", "ʊə", "iə", "ɛɹ", "ɪɹ", "ʊɹ", "ɑːɹ", "ɔːɹ", "oːɹ",
    "aɪɚ", "aɪə", "aʊɚ", "əl", "ɐɪ", "ts", "dz",
)
_LATIN = tuple("abcdefghijklmnopqrstuvwxyz")
_IPA = tuple(chr(c) for c in range(0x0250, 0x02B0)) + (
    "æ", "ç", "ð", "ø", "ħ", "ŋ", "œ", "θ", "β", "χ", "ɚ", "ɝ", "ᵻ", "ʔ", "ː", "ˑ", "̃", "̩", "ʰ",
)
PHONES: tuple[str, ...] = tuple(dict.fromkeys(_MULTI + _LATIN + _IPA))


def symbol_kind(symbol: str) -> str:
    """phone | punct | space | breath | filler | pause | pad | end."""
    if symbol == PAD:
        return "pad"
    if symbol == END:
        return "end"
    if symbol == SPACE:
        return "space"
    if symbol == BREATH:
        return "breath"
    if symbol == PAUSE:
        return "pause"
    if symbol in FILLERS.values():
        return "filler"
    if symbol in PUNCTUATION:
        return "punct"
    return "phone"


class SymbolTable:
    """Symbol <-> id mapping. `encode` raises TextError naming an unknown symbol."""

    def __init__(self, symbols: Sequence[str]) -> None:
        symbols = list(symbols)
        if len(symbols) < 3 or symbols[0] != PAD:
            raise TextError(f"symbol table must start with the pad symbol {PAD!r}")
        if len(set(symbols)) != len(symbols):
            dup = sorted({s for s in symbols if symbols.count(s) > 1})
            raise TextError(f"symbol table has duplicate symbol(s) {dup}")
        if END not in symbols:
            raise TextError(f"symbol table lacks the end symbol {END!r}")
        self.symbols = symbols
        self._ids = {s: i for i, s in enumerate(symbols)}

    def __len__(self) -> int:
        return len(self.symbols)

    def __contains__(self, s: object) -> bool:
        return s in self._ids

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SymbolTable) and other.symbols == self.symbols

    def __repr__(self) -> str:
        return f"SymbolTable({len(self)} symbols)"

    @property
    def pad_id(self) -> int:
        return 0

    @property
    def end_id(self) -> int:
        return self._ids[END]

    def id(self, symbol: str) -> int:
        try:
            return self._ids[symbol]
        except KeyError:
            raise TextError(f"unknown symbol {symbol!r} (U+{ord(symbol[0]):04X}...) not in the symbol table") from None

    def encode(self, symbols: Iterable[str], add_end: bool = True) -> list[int]:
        """Symbols -> ids, with the end symbol appended when `add_end`."""
        ids = [self.id(s) for s in symbols]
        if add_end:
            ids.append(self.end_id)
        return ids

    def decode(self, ids: Iterable[int], strip: bool = True) -> list[str]:
        """Ids -> symbols; `strip` drops pad and end."""
        out = []
        for i in ids:
            i = int(i)
            if not 0 <= i < len(self.symbols):
                raise TextError(f"symbol id {i} out of range (table has {len(self.symbols)})")
            s = self.symbols[i]
            if strip and s in (PAD, END):
                continue
            out.append(s)
        return out

    def to_list(self) -> list[str]:
        return list(self.symbols)

    @classmethod
    def from_list(cls, symbols: Sequence[str]) -> SymbolTable:
        return cls(symbols)


def default_symbols() -> SymbolTable:
    """The package's inventory: pad, end, space, specials, stress, punctuation, phones."""
    return SymbolTable([PAD, END, SPACE, *SPECIALS, *STRESS, *PUNCTUATION, *PHONES])
