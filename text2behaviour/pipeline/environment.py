"""`t2b info`: versions, threads, external programs, installed models."""

from __future__ import annotations

import platform
import shutil
import subprocess
from importlib import metadata

from text2behaviour import __version__
from text2behaviour.pipeline.registry import installed_models, model_dirs

_LIBS = ["torch", "numpy", "scipy", "librosa", "soundfile", "soxr", "phonemizer", "typer", "safetensors", "matplotlib",
         "pillow"]
_PROGRAMS = {
    "espeak-ng": (["espeak-ng", "--version"], "apt-get install -y espeak-ng"),
    "ffmpeg": (["ffmpeg", "-version"], "apt-get install -y ffmpeg"),
}


def _lib_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _program(cmd: list[str]) -> dict:
    path = shutil.which(cmd[0])
    if path is None:
        return {"found": False}
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout
        first = out.strip().splitlines()[0] if out.strip() else ""
    except (OSError, subprocess.TimeoutExpired):
        first = ""
    return {"found": True, "path": path, "version": first}


def environment_report() -> dict:
    import torch

    progs = {}
    for name, (cmd, install) in _PROGRAMS.items():
        progs[name] = _program(cmd)
        if not progs[name]["found"]:
            progs[name]["install"] = install
    return {
        "text2behaviour": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "libraries": {n: _lib_version(n) for n in _LIBS},
        "torch_threads": torch.get_num_threads(),
        "cuda_available": torch.cuda.is_available(),
        "programs": progs,
        "model_dirs": [str(d) for d in model_dirs()],
        "models": installed_models(),
    }


def format_report(r: dict) -> str:
    lines = [f"text2behaviour {r['text2behaviour']}  (python {r['python']}, {r['platform']})", "libraries:"]
    lines += [f"  {k:12s} {v or 'not installed'}" for k, v in r["libraries"].items()]
    lines.append(f"torch threads: {r['torch_threads']}   CUDA: {'yes' if r['cuda_available'] else 'no'}")
    lines.append("programs:")
    for name, p in r["programs"].items():
        lines.append(
            f"  {name:12s} {p['version'] or p['path']}" if p["found"] else f"  {name:12s} NOT FOUND: {p['install']}"
        )
    lines.append("models:")
    if not r["models"]:
        lines.append("  none installed (searched: " + ", ".join(r["model_dirs"]) + ")")
    for m in r["models"]:
        if "error" in m:
            lines.append(f"  {m['path']}: {m['error']}")
        else:
            lines.append(f"  {m['kind']:8s} {m['name']:24s} {m['size_mb']:7.2f} MB  {m['path']}")
    return "\n".join(lines)
