"""Parsing of user style controls: `--style height=0.8,speed=0.2` and `--style-curve FILE.csv`."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import InputError

__all__ = ["parse_style", "read_style_curve", "style_curve_points"]


def parse_style(spec: str | None) -> dict[str, float]:
    """'height=0.8, speed=0.2' -> {'height': 0.8, 'speed': 0.2}. Empty/None -> {}."""
    out: dict[str, float] = {}
    if not spec:
        return out
    for item in spec.split(","):
        item = item.strip()
        if not item:
            continue
        if "=" not in item:
            raise InputError(f"--style: '{item}' must look like name=value (e.g. height=0.85)")
        name, raw = (s.strip() for s in item.split("=", 1))
        try:
            value = float(raw)
        except ValueError:
            raise InputError(f"--style: value of '{name}' is not a number: {raw!r}") from None
        if not np.isfinite(value):
            raise InputError(f"--style: value of '{name}' must be finite, got {raw!r}")
        if name in out:
            raise InputError(f"--style: '{name}' given twice")
        out[name] = value
    return out


def style_curve_points(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """CSV with a `time` column (seconds) and one column per style control -> (times, {name:
    values}) as written. InputError naming the file (and row) for a missing or unreadable file,
    no `time` or control column, a non-number or non-finite cell, times that do not increase.
    Needs no model: SynthesisOptions checks the file with it before anything loads."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: style curve file not found")
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{p}: not a readable CSV file ({e})") from e
    if not rows or rows[0] is None:
        raise InputError(f"{p}: style curve has no rows")
    cols = [c.strip() for c in rows[0].keys() if c is not None]
    if "time" not in cols:
        raise InputError(f"{p}: style curve needs a 'time' column (seconds); has {', '.join(cols)}")
    names = [c for c in cols if c != "time"]
    if not names:
        raise InputError(f"{p}: style curve has no control columns besides 'time'")
    data = {c: [] for c in cols}
    for i, row in enumerate(rows, start=2):
        row = {(k.strip() if isinstance(k, str) else k): v for k, v in row.items()}
        for c in cols:
            raw = (row.get(c) or "").strip()
            try:
                v = float(raw)
            except ValueError:
                raise InputError(f"{p}:{i}: column '{c}' is not a number: {raw!r}") from None
            if not np.isfinite(v):
                raise InputError(f"{p}:{i}: column '{c}' must be finite, got {raw!r}")
            data[c].append(v)
    t = np.asarray(data["time"])
    if np.any(np.diff(t) <= 0):
        raise InputError(f"{p}: 'time' must increase strictly from row to row")
    return t, {c: np.asarray(data[c]) for c in names}


def read_style_curve(path: str | os.PathLike, n_frames: int, fps: float) -> dict[str, np.ndarray]:
    """The style curve CSV (style_curve_points) -> per-frame values for n_frames frames.

    Values are linearly interpolated at t_k = k / fps and held constant outside the given times.
    """
    t, values = style_curve_points(path)
    tk = np.arange(n_frames) / fps
    return {c: np.interp(tk, t, v).astype(np.float32) for c, v in values.items()}
