"""Validation of user-facing synthesis options shared by the CLI commands and batch items."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from text2behaviour.core.errors import InputError

__all__ = ["MODES", "STYLE_UNITS", "check_options", "check_values", "read_text", "MAX_SEED", "MAX_SAMPLES",
           "MAX_TEMPERATURE", "PACE_RANGE"]

MODES = ("marked", "auto", "none")
STYLE_UNITS = ("quantile", "physical")
MAX_SEED = 2**32 - 1  # numpy and torch both take it; sample i uses seed + i, so seed + samples - 1 <= MAX_SEED
MAX_SAMPLES = 64
MAX_TEMPERATURE = 5.0  # beyond about 2 the motion is noise; far beyond, garbage
PACE_RANGE = (0.25, 4.0)


def _flag(key: str) -> str:
    return "--" + key.replace("_", "-")


def check_values(seed: int = 0, samples: int = 1, temperature: float = 1.0, pace: float = 1.0,
                 label: Callable[[str], str] = _flag) -> None:
    """Seed, sample count, temperature and pace, checked before any synthesis runs.

    Raises InputError naming the option (label(key): '--seed' on the CLI, "option 'seed'" in a
    batch item), the value and the allowed range.
    """
    def whole(key: str, v, lo: int, hi: int) -> None:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise InputError(f"{label(key)} must be a whole number in {lo}..{hi}, got {v!r}")

    def real(key: str, v, lo: float, hi: float) -> None:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
            raise InputError(f"{label(key)} must be a number in {lo:g}..{hi:g}, got {v!r}")

    whole("samples", samples, 1, MAX_SAMPLES)
    whole("seed", seed, 0, MAX_SEED - samples + 1)
    real("temperature", temperature, 0.0, MAX_TEMPERATURE)
    real("pace", pace, *PACE_RANGE)


def check_options(breaths: str = "marked", fillers: str = "marked", vocoder: str = "griffinlim",
                  style_units: str = "quantile") -> None:
    """Raise InputError naming the flag whose value is not allowed."""
    for flag, v, ok in (("--breaths", breaths, MODES), ("--fillers", fillers, MODES),
                        ("--style-units", style_units, STYLE_UNITS)):
        if v not in ok:
            raise InputError(f"{flag} must be one of {', '.join(ok)}, got {v!r}")
    if vocoder not in ("griffinlim", "hifigan") and not Path(vocoder).is_file():
        raise InputError(f"--vocoder must be griffinlim, hifigan or an artifact path; {vocoder!r} is none of these")


def read_text(text: str | None, text_file: Path | None) -> str:
    """The text to speak, from the argument or a UTF-8 file; never empty."""
    if text is not None and text_file is not None:
        raise InputError("give either TEXT or --text-file, not both")
    if text_file is not None:
        if not Path(text_file).is_file():
            raise InputError(f"{text_file}: text file not found")
        try:
            text = Path(text_file).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise InputError(f"{text_file}: not UTF-8 text") from None
    if text is None or not text.strip():
        raise InputError("text is empty: give TEXT or --text-file")
    return text
