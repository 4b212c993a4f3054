"""Option definitions shared by the `t2b` commands, as typing.Annotated aliases:

    def synth(models: params.Models = None, seed: params.Seed = 0, ...)

The default stays in the command's signature; the flag name and help live here, once.
`synthesis_options()` turns the synthesis flags into the one SynthesisOptions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

# ---- synthesis (synth, tts, gesture, batch)
Output = Annotated[Path, typer.Option("-o", "--output", help="Output folder.")]
TextFile = Annotated[Optional[Path], typer.Option("--text-file", help="Read the text from this file.")]
Style = Annotated[Optional[str], typer.Option(
    "--style", help="e.g. height=0.8,speed=0.3,radius=0.5,symmetry=0.5")]
StyleUnits = Annotated[str, typer.Option(
    "--style-units", help="quantile (0-1 of training data) or physical.")]
StyleCurve = Annotated[Optional[Path], typer.Option(
    "--style-curve", help="CSV: time,<control>... (time-varying style).")]
Temperature = Annotated[Optional[float], typer.Option(
    "--temperature", help="Gesture sampling temperature (0 = zero latent; default: the measured "
    "default, docs/gesture.md).")]
Smoothing = Annotated[Optional[float], typer.Option(
    "--smoothing", help="Gesture output smoothing: standard deviation in frames of a Gaussian over time "
    "(0 = none; default: the measured default, docs/gesture.md).")]
SpeechTiming = Annotated[Optional[float], typer.Option(
    "--speech-timing", help="How far the speech's activity moves the gesture's speed over time (0 = off; default: "
    "the model's fitted gain, docs/gesture.md \"Speech timing\").")]
Seed = Annotated[int, typer.Option("--seed", help="Random seed (sample i uses seed + i).")]
Samples = Annotated[int, typer.Option("--samples", help="Number of gesture samples for the one speech.")]
Breaths = Annotated[str, typer.Option("--breaths", help="marked | auto | none")]
Fillers = Annotated[str, typer.Option("--fillers", help="marked | auto | none")]
Vocoder = Annotated[str, typer.Option("--vocoder", help="griffinlim | hifigan | vocos | PATH")]
Models = Annotated[Optional[Path], typer.Option(
    "--models", help="Folder with tts/vocoder/gesture artifacts.")]
Pace = Annotated[float, typer.Option("--pace", help="Speaking-rate factor (>1 faster).")]
NoVideo = Annotated[bool, typer.Option("--no-video", help="Skip the mp4 preview.")]
VideoSize = Annotated[int, typer.Option(
    "--video-size", help="Side of the square mp4 preview in pixels, even, 64..2160 (smaller renders faster).")]
Fps = Annotated[Optional[float], typer.Option(
    "--fps", help="Frame rate of the written motion, any rate (default: the model's, 20).")]
Lipsync = Annotated[Optional[str], typer.Option(
    "--lipsync", help="arkit: per-frame ARKit mouth weights at the motion's frame rate in NAME.json "
    "(visemes are always there; docs/USER_GUIDE.md).")]
EspeakVoice = Annotated[str, typer.Option("--espeak-voice", help="espeak-ng voice (language), e.g. en-us.")]
Voice = Annotated[Optional[str], typer.Option(
    "--voice", help="The TTS voice (`t2b models` lists them; default: the default TTS model's).")]
Glb = Annotated[bool, typer.Option(
    "--glb", help="Also write NAME.glb (glTF 2.0: a skinned figure and one animation) beside each NAME.bvh.")]
Rig = Annotated[Optional[Path], typer.Option(
    "--to", help="Retarget the motion onto this rig: a .bvh, .glb, .gltf or .vrm with Mixamo, VRM, Unreal "
    "mannequin or t2b joint names (NAME.bvh on its skeleton; a glTF rig also gives NAME.glb, its own file animated).")]
RigMap = Annotated[Optional[Path], typer.Option(
    "--map", help="JSON {\"Hips\": \"<rig joint>\", ...}: canonical joint names to the --to rig's joints, for a rig "
    "whose names are not detected (as t2b retarget --map).")]
Threads = Annotated[Optional[int], typer.Option(
    "--threads", min=1, help="CPU threads for this process (default 1; see docs/performance.md).")]
Jobs = Annotated[int, typer.Option("--jobs", "-j", min=1, help="Worker processes, each with its own models.")]

# ---- data, training, reports
Overrides = Annotated[Optional[list[str]], typer.Option(
    "--set", help="Config override, e.g. train.max_steps=100 (repeatable).")]
Run = Annotated[Path, typer.Option(
    "--run", help="Run folder (checkpoints, metrics, eval); resumes if it has checkpoints.")]
Report = Annotated[Path, typer.Option(
    "-o", "--output", help="Report folder (report.md, report.json, *.png).")]
Workers = Annotated[int, typer.Option("--workers", help="Processes working in parallel.")]
NoTTS = Annotated[bool, typer.Option(
    "--no-tts", help="Stop after the breath-group corpus (skip t2b prepare tts).")]
Json = Annotated[bool, typer.Option("--json", help="Machine-readable output.")]
Quiet = Annotated[bool, typer.Option(
    "--quiet", "-q", help="No progress on stderr (shown only when it is a terminal).")]


def synthesis_options(**flags):
    """SynthesisOptions from command flags (no_video -> video), validated in one place."""
    from text2behaviour.pipeline.options import SynthesisOptions

    if "no_video" in flags:
        flags["video"] = not flags.pop("no_video")
    for k in ("temperature", "smoothing"):
        if k in flags and flags[k] is None:  # not given: SynthesisOptions' default
            flags.pop(k)
    return SynthesisOptions(**flags)


def stdin_text(text: str | None) -> str | None:
    """TEXT "-" means: read the text from stdin (`echo hi | t2b synth -`)."""
    import sys

    return sys.stdin.read() if text == "-" else text


def progress(quiet: bool):
    """progress(message) rewriting one stderr line when stderr is a terminal and not --quiet;
    progress(None) clears it. None when there is nothing to show."""
    import sys

    if quiet or not sys.stderr.isatty():
        return None

    def show(message: str | None) -> None:
        sys.stderr.write("\r\x1b[K" + (message or ""))
        sys.stderr.flush()

    return show


def done(shown) -> None:
    if shown is not None:
        shown(None)
