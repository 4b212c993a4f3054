"""Builders for the adversarial corpus: tiny real artifacts (random weights, saved by the
project's own save_artifact), byte-level mutations of them, and hostile input files."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import soundfile as sf
import torch

from text2behaviour.core.artifacts import save_artifact
from text2behaviour.core.config import to_dict
from text2behaviour.core.features import MelSpec
from text2behaviour.gesture.inference import default_meta
from text2behaviour.gesture.model import MoGlow, MoGlowConfig
from text2behaviour.gesture.representation import MotionRepresentation, RepresentationConfig
from text2behaviour.gesture.synthetic import humanoid_skeleton
from text2behaviour.tts.model import DurationTacotron, DurationTacotronConfig
from text2behaviour.tts.text.symbols import default_symbols


def tiny_models(folder: Path) -> Path:
    """folder/tts-tiny.safetensors and folder/gesture-tiny.safetensors (untrained, real formats)."""
    folder.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    syms = default_symbols()
    cfg = DurationTacotronConfig.preset("tiny", n_symbols=len(syms))
    save_artifact(
        folder / "tts-tiny.safetensors",
        DurationTacotron(cfg).state_dict(),
        "tts",
        to_dict(cfg),
        symbols=syms.symbols,
        melspec=MelSpec().to_dict(),
        stats={"mel_mean": [-6.0] * 80, "mel_std": [2.0] * 80},
        frontend={},
        name="tts-tiny",
    )
    skel = humanoid_skeleton()
    dim = MotionRepresentation(skel, RepresentationConfig()).dim
    g = MoGlowConfig(
        pose_dim=dim, style_dim=4, n_steps=2, hidden=16, cond_embed=16, control_past=2, control_future=4, prev_poses=2
    )
    meta = default_meta(g, skel, fps=20.0, name="gesture-tiny")
    save_artifact(folder / "gesture-tiny.safetensors", MoGlow(g).state_dict(), "gesture", meta.pop("config"), **meta)
    return folder


def read_raw(path: Path) -> tuple[dict, bytes]:
    """(header dict, data bytes) of a safetensors file."""
    b = path.read_bytes()
    n = int.from_bytes(b[:8], "little")
    return json.loads(b[8 : 8 + n]), b[8 + n :]


def write_raw(path: Path, header, data: bytes, header_bytes: bytes | None = None) -> Path:
    hb = header_bytes if header_bytes is not None else json.dumps(header).encode()
    path.write_bytes(struct.pack("<Q", len(hb)) + hb + data)
    return path


def mutate_meta(src: Path, dst: Path, fn: Callable[[dict], object], replace: bool = False) -> Path:
    """Copy `src` with its t2b metadata changed in place by fn(meta), or replaced by its result."""
    header, data = read_raw(src)
    meta = json.loads(header["__metadata__"]["t2b"])
    out = fn(meta)
    header["__metadata__"]["t2b"] = json.dumps(out if replace else meta)
    return write_raw(dst, header, data)


def mutate_header(src: Path, dst: Path, fn: Callable[[dict], object]) -> Path:
    """Copy `src` with its safetensors header changed in place by fn(header)."""
    header, data = read_raw(src)
    fn(header)
    return write_raw(dst, header, data)


def first_tensor(header: dict) -> str:
    return next(k for k in header if k != "__metadata__")


def wav(path: Path, seconds: float = 1.0, sr: int = 16000, value: float | None = None, subtype="PCM_16") -> Path:
    n = int(seconds * sr)
    x = (
        np.full(n, value, np.float32)
        if value is not None
        else (0.3 * np.sin(2 * np.pi * 220 * np.arange(n) / sr)).astype(np.float32)
    )
    sf.write(str(path), x, sr, subtype=subtype)
    return path


def long_wav_header(path: Path, seconds: float, sr: int = 8000) -> Path:
    """A PCM wav that claims `seconds` of audio, stored sparsely (a hole of zeros, no disk use)."""
    n = int(seconds * sr) * 2
    hdr = (
        b"RIFF"
        + struct.pack("<I", 36 + n)
        + b"WAVEfmt "
        + struct.pack("<IHHIIHH", 16, 1, 1, sr, sr * 2, 2, 16)
        + b"data"
        + struct.pack("<I", n)
    )
    with open(path, "wb") as f:
        f.write(hdr)
        f.truncate(len(hdr) + n)
    return path


def bvh_text(frame_time: str = "0.05", frames: int = 3, rows: int | None = None, extra: str = "") -> str:
    body = "\n".join(["0 95 0 0 0 0 0 0 0"] * (frames if rows is None else rows))
    return (
        "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation "
        "Xrotation Yrotation\n\tJOINT Spine\n\t{\n\t\tOFFSET 0 10 0\n\t\tCHANNELS 3 Zrotation Xrotation "
        "Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 10 0\n\t\t}\n\t}\n}\n"
        + extra
        + f"MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n{body}\n"
    )
