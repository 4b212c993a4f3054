"""How much one synthesis may make: seconds of audio and motion frames, checked before the work.

The text-length limit (tts.chunks.max_text_chars) bounds the front end's work, not the
output: pause markup ([pause=10] is 10 s for 11 characters), a slow --pace, many --samples or a
high --fps multiply it. So the output is bounded too:

- audio: at most `max_output_s()` seconds (T2B_MAX_OUTPUT_S, default MAX_OUTPUT_S = 2 hours),
  judged before synthesis from the planned pauses plus a generous bound per token
  (tts.chunks.estimate_duration_s), and from the length of a recording for `t2b gesture`;
- motion: at most `max_motion_frames()` frames over all samples, the audio limit at
  MOTION_FPS_BUDGET (60) frames a second, i.e. samples x seconds x fps <= T2B_MAX_OUTPUT_S x 60.
"""

from __future__ import annotations

import math
import os

from text2behaviour.core.errors import InputError

__all__ = ["MAX_OUTPUT_S", "MOTION_FPS_BUDGET", "max_output_s", "max_motion_frames", "ENV_OUTPUT_S", "check_duration"]

ENV_OUTPUT_S = "T2B_MAX_OUTPUT_S"
# 2 hours: 50 000 characters of prose (the text limit) make about 55 minutes on the shipped
# model, and the per-token bound of the estimate is about twice the real mean
MAX_OUTPUT_S = 7200.0
MOTION_FPS_BUDGET = 60  # motion frames a second of the output limit (over all samples)


def max_output_s() -> float:
    """Seconds of audio one synthesis may make: $T2B_MAX_OUTPUT_S, else MAX_OUTPUT_S."""
    raw = os.environ.get(ENV_OUTPUT_S, "").strip()
    if not raw:
        return MAX_OUTPUT_S
    try:
        v = float(raw)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and 0 < v <= 10**7):
        raise InputError(f"{ENV_OUTPUT_S} must be a number of seconds above 0 (at most 1e7), got {raw!r}")
    return v


def max_motion_frames() -> int:
    """Motion frames one synthesis may write over all its samples: max_output_s() x MOTION_FPS_BUDGET."""
    return int(max_output_s() * MOTION_FPS_BUDGET)


def check_duration(seconds: float, silence: float = 0.0, limit_s: float | None = None, why: str = "",
                   what: str = "text would make about") -> None:
    """InputError naming the limit when `seconds` of audio is over it (limit_s: max_output_s()
    unless given, with `why` saying where a smaller one comes from)."""
    limit = max_output_s() if limit_s is None else limit_s
    if seconds > limit:
        of = f" ({silence:.0f} s of it pauses)" if silence >= 1 else ""
        raise InputError(f"{what} {seconds:.0f} s of audio{of}, more than the limit of {limit:g} s for one synthesis"
                         f"{why} (split it, or raise the limit with {ENV_OUTPUT_S})")
