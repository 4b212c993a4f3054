"""Writing a synthesis result: NAME.wav, NAME.bvh (NAME_2.bvh ... for extra samples), NAME.json, NAME.mp4.

Every file is written atomically, so an interrupted run leaves either the whole file or none.
The JSON is written last: its presence marks a finished item (batch runs rely on this).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from text2behaviour import __version__
from text2behaviour.core.audio import write_wav
from text2behaviour.core.errors import InputError
from text2behaviour.core.io import ensure_dir, write_json_atomic
from text2behaviour.pipeline.options import SynthesisOptions

__all__ = ["write_outputs", "write_speech", "write_gesture", "safe_name", "bvh_paths", "motion_bvhs"]

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,120}$")


def safe_name(name: str) -> str:
    """Validate an output base name (no folders, no odd characters)."""
    if not _NAME_RE.match(name or ""):
        raise InputError(f"output name {name!r} must be 1-120 letters, digits, '.', '_' or '-' (no folders)")
    return name


def bvh_paths(out_dir: Path, name: str, n: int) -> list[Path]:
    return [out_dir / (f"{name}.bvh" if i == 0 else f"{name}_{i + 1}.bvh") for i in range(n)]


def motion_bvhs(gesture_model, motions, fps: float | None = None, audio_s: float | None = None) -> list:
    """One BVH per (frames, D) sample: at the model's rate, or retimed to `fps` with
    round(audio_s x fps) frames (gesture.augment.retime: slerp rotations, linear positions)."""
    from text2behaviour.core.features import num_frames
    from text2behaviour.gesture.augment import retime

    out = []
    for m in motions:
        b = gesture_model.to_bvh(m)
        if fps is not None:
            n = max(1, num_frames(audio_s, fps)) if audio_s is not None else None
            b = retime(b, fps, n)
        out.append(b)
    return out


def write_motion(bvhs: list, out_dir: Path, name: str) -> list[Path]:
    from text2behaviour.gesture.bvh import write_bvh

    paths = bvh_paths(out_dir, name, len(bvhs))
    for p, b in zip(paths, bvhs, strict=True):
        write_bvh(p, b)
    return paths


def render_bvh(bvh, out_path: Path, audio_path: Path | None, title: str = "") -> Path:
    """Stick-figure mp4 of a BVH at its own frame rate, with audio."""
    from text2behaviour.pipeline.render import render_stick_figure

    return render_stick_figure(bvh.positions(), bvh.skeleton.parents, bvh.fps, out_path, audio_path, title=title)


def write_outputs(result, synth, out_dir: str | os.PathLike, name: str) -> dict[str, Any]:
    """Write all outputs of a SynthesisResult (the mp4 if result.options.video, the motion
    retimed to result.options.fps when set); return the JSON record (also written to NAME.json)."""
    out = ensure_dir(out_dir)
    name = safe_name(name)
    sp = result.speech
    opts = result.options
    wav_path = write_wav(out / f"{name}.wav", sp.wav, sp.sample_rate)
    bvhs = motion_bvhs(synth.gesture_model, result.motions, opts.fps, sp.duration_s)
    paths = write_motion(bvhs, out, name)
    mp4 = render_bvh(bvhs[0], out / f"{name}.mp4", wav_path, title=name) if opts.video else None
    record = {
        "text2behaviour": __version__,
        "name": name,
        "text": result.text,
        "normalized": sp.normalized,
        "tokens": sp.tokens,
        "words": sp.words,
        "style": result.style,
        "temperature": opts.temperature,
        "seeds": result.seeds,
        "models": result.info,
        "durations": {
            "audio_s": sp.duration_s,
            "motion_s": bvhs[0].n_frames / bvhs[0].fps,
            "motion_frames": bvhs[0].n_frames,
            "fps": bvhs[0].fps,
            "model_fps": result.fps,
            "sample_rate": sp.sample_rate,
        },
        "tts_finished": sp.finished,
        "files": {
            "wav": wav_path.name,
            "bvh": [p.name for p in paths],
            "mp4": mp4.name if mp4 else None,
        },
        "options": opts.to_record(),
    }
    write_json_atomic(out / f"{name}.json", record)
    return record


def write_speech(synth, speech, text: str, wav_path: str | os.PathLike,
                 options: SynthesisOptions | None = None) -> Path:
    """Speech only: WAV plus a JSON of token/word timings beside it (same stem)."""
    wav_path = Path(wav_path)
    if wav_path.suffix.lower() != ".wav":
        raise InputError(f"{wav_path}: output must end in .wav")
    write_wav(wav_path, speech.wav, speech.sample_rate)
    write_json_atomic(wav_path.with_suffix(".json"), {
        "text2behaviour": __version__, "text": text, "normalized": speech.normalized, "tokens": speech.tokens,
        "words": speech.words, "duration_s": speech.duration_s, "sample_rate": speech.sample_rate,
        "finished": speech.finished, "models": synth.describe(),
        "options": (options or SynthesisOptions()).to_record(),
    })
    return wav_path


def write_gesture(synth, motions, audio_path: Path, audio_s: float, out_dir: str | os.PathLike, name: str,
                  options: SynthesisOptions | None = None) -> dict[str, Any]:
    """Gesture for a recording: NAME.bvh (+ NAME_2.bvh ...), NAME.mp4 with the audio, NAME.json last."""
    out = ensure_dir(out_dir)
    name = safe_name(name)
    opts = synth.resolve(options)
    g = synth.gesture_model
    bvhs = motion_bvhs(g, motions, opts.fps, audio_s)
    paths = write_motion(bvhs, out, name)
    mp4 = render_bvh(bvhs[0], out / f"{name}.mp4", audio_path, title=name) if opts.video else None
    record = {
        "text2behaviour": __version__, "audio": str(audio_path), "audio_s": audio_s,
        "motion_frames": bvhs[0].n_frames, "fps": bvhs[0].fps, "model_fps": g.fps, "style": opts.style_record(),
        "temperature": opts.temperature, "seeds": opts.seeds,
        "files": {"bvh": [p.name for p in paths], "mp4": mp4.name if mp4 else None}, "models": synth.describe(),
        "options": opts.to_record(),
    }
    write_json_atomic(out / f"{name}.json", record)
    return record
