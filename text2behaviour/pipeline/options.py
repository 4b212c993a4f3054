"""Validation of user-facing synthesis options shared by the CLI commands and batch items."""

from __future__ import annotations

from pathlib import Path

from text2behaviour.core.errors import InputError

__all__ = ["MODES", "STYLE_UNITS", "check_options", "read_text"]

MODES = ("marked", "auto", "none")
STYLE_UNITS = ("quantile", "physical")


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
