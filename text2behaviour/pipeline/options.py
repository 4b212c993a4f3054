"""SynthesisOptions: the one typed, validated set of user-facing synthesis options.

The CLI commands (synth, tts, gesture, batch, demo), batch prompt items, the Synthesizer and
the output writers all take a SynthesisOptions; its __post_init__ is the one place where the
values are checked (InputError naming the flag and the value).

    opts = SynthesisOptions(style="height=0.8", temperature=0.7, seed=3)
    result = Synthesizer.load(vocoder=opts.vocoder).synthesize(text, opts)
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import InputError
from text2behaviour.core.spectral import is_griffin_lim
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING, DEFAULT_TEMPERATURE

__all__ = ["MODES", "STYLE_UNITS", "ITEM_OPTIONS", "LIPSYNC", "DEFAULT_TEMPERATURE", "SynthesisOptions", "item_options",
           "read_text", "MAX_SEED", "MAX_SAMPLES", "MAX_TEMPERATURE", "MAX_SMOOTHING", "PACE_RANGE",
           "VIDEO_SIZE_RANGE", "check_video_size", "FPS_RANGE", "check_fps", "output_limit",
           "check_text"]

MODES = ("marked", "auto", "none")
STYLE_UNITS = ("quantile", "physical")

MAX_SEED = 2**32 - 1  # numpy and torch both take it; sample i uses seed + i, so seed + samples - 1 <= MAX_SEED
MAX_SAMPLES = 64
MAX_TEMPERATURE = 5.0  # beyond about 2 the motion is noise; far beyond, garbage
MAX_SMOOTHING = 20.0  # frames (1 s at 20 fps): far beyond any useful output smoothing
PACE_RANGE = (0.25, 4.0)
VIDEO_SIZE_RANGE = (64, 2160)  # pixels, the side of the square mp4 preview
# written motion frame rate: a frame time of at most 60 s (what gesture.bvh reads back) .. 1000 fps
FPS_RANGE = (1 / 60, 1000.0)

# options a batch prompt item may set (the other fields come from the command line)
ITEM_OPTIONS = ("breaths", "fillers", "pace", "style", "style_units", "style_curve", "temperature", "smoothing",
                "seed", "samples", "fps", "lipsync", "voice", "speech_timing")
MAX_SPEECH_TIMING = 5.0  # the speech timing's gain (gesture/timing.py): the shipped fit is 0.6
LIPSYNC = ("arkit",)  # --lipsync: per-frame mouth weights in NAME.json (tts.visemes.lipsync_record)


@dataclass(frozen=True)
class SynthesisOptions:
    """How to speak and move. `style` may be given as 'height=0.8,speed=0.2' or a dict such as
    {"height": 0.8} (pipeline.style.parse_style reads both); it is stored as a dict.
    `style_curve` is a CSV path (time,<control>...), read against the
    speech's duration. Sample i of `samples` uses seed `seed + i`."""

    breaths: str = "marked"  # marked | auto | none
    fillers: str = "marked"  # marked | auto | none
    pace: float = 1.0  # speaking-rate factor (>1 faster)
    style: dict[str, float] = field(default_factory=dict)
    style_units: str = "quantile"  # quantile | physical
    style_curve: Path | None = None
    temperature: float = DEFAULT_TEMPERATURE  # gesture sampling temperature (0 = zero latent)
    smoothing: float = DEFAULT_SMOOTHING  # gesture output smoothing, Gaussian sd in frames (0 = none)
    speech_timing: float | None = None  # how far the speech moves the gesture's speed (None: the model's; 0: off)
    seed: int = 0
    samples: int = 1  # gesture samples for the one speech
    vocoder: str = "griffinlim"  # griffinlim | hifigan | vocos | PATH
    video: bool = True  # write the mp4 preview
    video_size: int = 480  # its square frame's side in pixels (even: yuv420p)
    fps: float | None = None  # frame rate of the written motion (None: the gesture model's)
    lipsync: str | None = None  # "arkit": per-frame ARKit mouth weights at the motion's rate in NAME.json
    voice: str | None = None  # the TTS voice (t2b models lists them); None: the default TTS's
    glb: bool = False  # also write NAME.glb (NAME_2.glb ...) beside each BVH (pipeline.character)
    rig: Path | None = None  # --to: the motion retargeted onto this rig (.bvh, .glb, .gltf, .vrm)
    rig_map: Path | None = None  # --map: its joint map (JSON, gesture.retarget.read_map); None: detected
    # physical style values beyond the model's training range -> the requests (the style holds
    # the clamped values; set by Synthesizer.resolve)
    clamped_from: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from text2behaviour.pipeline.style import parse_style

        for flag, v, ok in (("--breaths", self.breaths, MODES), ("--fillers", self.fillers, MODES),
                            ("--style-units", self.style_units, STYLE_UNITS)):
            if v not in ok:
                raise InputError(f"{flag} must be one of {', '.join(ok)}, got {v!r}")
        voc = self.vocoder
        if not is_griffin_lim(voc) and voc not in ("hifigan", "vocos") and not Path(voc).is_file():
            raise InputError(f"--vocoder must be griffinlim, hifigan, vocos or an artifact path; "
                             f"{voc!r} is none of these")
        # bounded before any synthesis runs: absurd values fail here, in milliseconds
        _whole("--samples", self.samples, 1, MAX_SAMPLES)
        _whole("--seed", self.seed, 0, MAX_SEED - self.samples + 1)
        _real("--temperature", self.temperature, 0.0, MAX_TEMPERATURE)
        _real("--smoothing", self.smoothing, 0.0, MAX_SMOOTHING)
        if self.speech_timing is not None:
            _real("--speech-timing", self.speech_timing, 0.0, MAX_SPEECH_TIMING)
        _real("--pace", self.pace, *PACE_RANGE)
        check_video_size(self.video_size)
        if self.lipsync is not None and self.lipsync not in LIPSYNC:
            raise InputError(f"--lipsync must be {' or '.join(LIPSYNC)}, got {self.lipsync!r}")
        if self.fps is not None:
            check_fps(self.fps)
        if not isinstance(self.glb, bool):
            raise InputError(f"--glb must be true or false, got {self.glb!r}")
        if self.rig_map is not None and self.rig is None:
            raise InputError("--map is the joint map of a --to rig; give --to RIG too")
        if self.rig is not None:  # read and its joints recognised (or mapped) now, before any synthesis
            from text2behaviour.pipeline.character import check_rig

            object.__setattr__(self, "rig", Path(self.rig))
            if self.rig_map is not None:
                object.__setattr__(self, "rig_map", Path(self.rig_map))
            check_rig(self.rig, self.rig_map)
        if self.voice is not None:
            from text2behaviour.core.model_lookup import check_voice_name

            try:
                check_voice_name(self.voice)
            except InputError as e:
                raise InputError(f"--voice: {e}") from None
        # either spelling ('height=0.8' or {"height": 0.8}), through the one parser
        object.__setattr__(self, "style", parse_style(self.style))
        if self.style_curve is not None:  # the file's format now; its values against the model in Synthesizer
            from text2behaviour.pipeline.style import style_curve_points

            object.__setattr__(self, "style_curve", Path(self.style_curve))
            style_curve_points(self.style_curve)

    @property
    def seeds(self) -> list[int]:
        """One seed per gesture sample."""
        return [self.seed + i for i in range(self.samples)]

    @property
    def griffin_lim(self) -> bool:
        return is_griffin_lim(self.vocoder)

    def replace(self, **changes: Any) -> SynthesisOptions:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_item(self, options: dict[str, Any], where: str = "item") -> SynthesisOptions:
        """These options overridden by a batch prompt item's `options` (see item_options);
        InputError messages start with `where`."""
        try:
            return self.replace(**item_options(options, where))
        except InputError as e:
            msg = str(e)
            raise InputError(msg if msg.startswith(where) else f"{where}: {msg}") from None

    def style_record(self, gesture=None) -> dict[str, Any]:
        """The `style` entry of the output JSON; with the GestureModel, also the temperature factor
        its calibration map applied to a constant style (when it is not 1 and anything is sampled)."""
        rec = {"values": dict(self.style), "units": self.style_units,
               "curve": str(self.style_curve) if self.style_curve else None,
               **({"clamped_from": dict(self.clamped_from)} if self.clamped_from else {})}
        if gesture is not None and self.style and self.style_curve is None and self.temperature > 0:
            f = gesture.temperature_factor(self.style, self.style_units)
            if f != 1.0:
                rec["temperature_factor"] = f
        return rec

    def to_record(self) -> dict[str, Any]:
        """All options as JSON-ready values (the `options` entry of the output JSON)."""
        d = dataclasses.asdict(self)
        d["style_curve"] = str(self.style_curve) if self.style_curve else None
        d["rig"] = str(self.rig) if self.rig else None
        if self.rig_map is None:  # recorded only when given (the input digests of sets made without stay)
            d.pop("rig_map")
        else:
            d["rig_map"] = str(self.rig_map)
        return d


def check_fps(fps: Any) -> float:
    """A written motion frame rate (--fps) in FPS_RANGE: 1/60 (a frame a minute) .. 1000."""
    lo, hi = FPS_RANGE
    if isinstance(fps, bool) or not (isinstance(fps, (int, float)) and math.isfinite(fps) and lo <= fps <= hi):
        raise InputError(f"--fps must be a frame rate between 1/60 ({lo:.4g}) and {hi:g}, got {fps!r}")
    return float(fps)


def output_limit(options: SynthesisOptions, model_fps: float) -> tuple[float, str]:
    """(seconds of audio one synthesis with these options may make, and why when the motion
    is what limits it): core.limits.max_output_s(), or less where options.samples motions at
    the written rate (options.fps, else model_fps) would pass core.limits.max_motion_frames()."""
    from text2behaviour.core.limits import ENV_OUTPUT_S, MOTION_FPS_BUDGET, max_motion_frames, max_output_s

    audio = max_output_s()
    fps = max(float(options.fps or model_fps), float(model_fps))
    frames = max_motion_frames()
    motion = frames / (options.samples * fps)
    if motion >= audio:
        return audio, ""
    return motion, (f" with {options.samples} sample(s) at {fps:g} fps (at most {frames} motion frames: "
                    f"{ENV_OUTPUT_S} x {MOTION_FPS_BUDGET})")


def check_video_size(side: Any) -> int:
    """The mp4 preview's side (--video-size): a whole, even number of pixels in VIDEO_SIZE_RANGE."""
    _whole("--video-size", side, *VIDEO_SIZE_RANGE)
    if side % 2:
        raise InputError(f"--video-size must be even (yuv420p video), got {side}")
    return side


def _whole(flag: str, v: Any, lo: int, hi: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise InputError(f"{flag} must be a whole number in {lo}..{hi}, got {v!r}")


def _real(flag: str, v: Any, lo: float, hi: float) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise InputError(f"{flag} must be a number in {lo:g}..{hi:g}, got {v!r}")


_INT_RE = re.compile(r"^\s*\+?\d{1,20}\s*$")


def _convert(kind: type, v: Any) -> Any:
    """A prompt-file value as `kind`, strictly: 1.5 is not a whole number, true is not a number;
    strings (CSV cells) are parsed."""
    if kind is str:
        if not isinstance(v, str):
            raise ValueError
        return v
    if isinstance(v, bool):
        raise ValueError
    if kind is int:
        if isinstance(v, int):
            return v
        if isinstance(v, str) and _INT_RE.match(v):
            return int(v)
        raise ValueError
    if isinstance(v, (int, float, str)):
        return float(v)
    raise ValueError


def item_options(options: dict[str, Any], where: str = "item") -> dict[str, Any]:
    """A prompt item's options with names checked against ITEM_OPTIONS and values converted
    strictly to the field's type; InputError naming `where` otherwise. Values are checked by
    SynthesisOptions (batch reads check them per item, so one bad item fails alone)."""
    types = {"pace": float, "temperature": float, "smoothing": float, "seed": int, "samples": int, "fps": float,
             "speech_timing": float}
    from text2behaviour.pipeline.style import parse_style

    out = {}
    for k, v in options.items():
        if k not in ITEM_OPTIONS:
            raise InputError(f"{where}: unknown option '{k}' (valid: {', '.join(ITEM_OPTIONS)})")
        if k == "style":  # the CLI's string or the server's object form, one parser
            try:
                out[k] = parse_style(v)
            except InputError as e:
                raise InputError(f"{where}: option 'style': {str(e).removeprefix('--style: ')}") from None
            continue
        try:
            out[k] = _convert(types.get(k, str), v)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{where}: option '{k}' has a bad value {v!r}") from None
    return out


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
    return check_text(text)


def check_text(text: str, what: str = "text") -> str:
    """`text` when it can be written as UTF-8, else one TextError naming the first bad
    character's position (core.io.check_text: an undecodable byte of an argument or stdin, a
    lone surrogate from JSON); the text front end checks the same, so the CLI, batch items and
    the server all fail before synthesis."""
    from text2behaviour.core.io import check_text as check

    return check(text, what)

