"""Words -> phone symbols with phonemizer's espeak-ng backend (the only phonemizer import).

The backend is created lazily, once per (process, voice), and words are phonemized in one
batch per call, each word on its own line, so that the phones of word i are exactly the
i-th output (word boundaries survive for word timings). Results are cached per word.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

from text2behaviour.core.errors import DependencyError, TextError
from text2behaviour.tts.text.symbols import PHONES, STRESS

__all__ = ["phonemize_words", "split_phones", "espeak_available"]

_BACKENDS: dict[str, object] = {}
_CACHE: dict[tuple[str, str], tuple[tuple[str, ...], tuple[str, ...]]] = {}  # -> (phones, unknown chars)
_LOCK = threading.Lock()
_CACHE_MAX = 200_000
_PHONE_SET = set(PHONES)
_MAX_LEN = max(len(p) for p in PHONES)


def _backend(voice: str):
    b = _BACKENDS.get(voice)
    if b is not None:
        return b
    try:
        from phonemizer.backend import EspeakBackend
    except ImportError as e:  # pragma: no cover - phonemizer is a dependency
        raise DependencyError("the phonemizer package is not installed (pip install phonemizer)") from e
    try:
        if not EspeakBackend.is_available():
            raise DependencyError("espeak-ng is not installed (apt install espeak-ng / brew install espeak-ng)")
        b = EspeakBackend(voice, with_stress=True, language_switch="remove-flags", preserve_punctuation=False)
    except DependencyError:
        raise
    except RuntimeError as e:
        raise TextError(f"espeak-ng cannot use voice {voice!r} ({str(e).splitlines()[0]})") from e
    _BACKENDS[voice] = b
    return b


def espeak_available() -> bool:
    try:
        from phonemizer.backend import EspeakBackend

        return bool(EspeakBackend.is_available())
    except ImportError:
        return False


def split_phones(phone: str, unknown: list[str] | None = None) -> list[str]:
    """One espeak phone string ('ˈaɪɚ') -> table symbols (['ˈ', 'aɪɚ']), longest match first.

    Characters that match nothing in the table are skipped and appended to `unknown`.
    """
    out: list[str] = []
    i = 0
    while i < len(phone):
        c = phone[i]
        if c in STRESS:
            out.append(c)
            i += 1
            continue
        for n in range(min(_MAX_LEN, len(phone) - i), 0, -1):
            if phone[i : i + n] in _PHONE_SET:
                out.append(phone[i : i + n])
                i += n
                break
        else:
            if unknown is not None and not c.isspace():
                unknown.append(c)
            i += 1
    return out


def phonemize_words(words: Sequence[str], voice: str = "en-us", unknown: list[str] | None = None) -> list[list[str]]:
    """Words -> one list of phone symbols per word (stress marks as their own symbols)."""
    todo = sorted({w for w in words if (voice, w) not in _CACHE})
    if todo:
        from phonemizer.separator import Separator

        with _LOCK:
            backend = _backend(voice)
            try:
                res = backend.phonemize(list(todo), separator=Separator(phone=" ", word="|", syllable=""), strip=True)
            except RuntimeError as e:
                raise TextError(f"espeak-ng failed on the text ({str(e).splitlines()[0]})") from e
        if len(res) != len(todo):  # pragma: no cover - phonemizer guarantees one line per input
            raise TextError("espeak-ng returned a different number of words than it was given")
        if len(_CACHE) > _CACHE_MAX:
            _CACHE.clear()
        for w, ph in zip(todo, res, strict=False):
            bad: list[str] = []
            syms = [s for p in ph.replace("|", " ").split() for s in split_phones(p, bad)]
            _CACHE[(voice, w)] = (tuple(syms), tuple(bad))
    out = []
    for w in words:
        syms, bad = _CACHE[(voice, w)]
        if bad and unknown is not None:
            unknown.extend(bad)
        out.append(list(syms))
    return out
