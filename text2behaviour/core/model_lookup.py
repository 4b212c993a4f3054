"""Installed models, found by one rule (`find_model`): the folders of `model_dirs()` are searched
in order (an explicit folder, then $T2B_MODELS, then the shipped assets) and in the first that
has any `<kind>*.safetensors`, the last file in name order is taken (so `tts-v2.safetensors`
wins over `tts-v1.safetensors`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from text2behaviour.core.errors import ArtifactError, InputError

__all__ = ["SHIPPED_MODELS", "model_dirs", "check_models_dir", "find_model"]

SHIPPED_MODELS = Path(__file__).resolve().parent.parent / "assets" / "models"


def model_dirs(extra: str | os.PathLike | None = None) -> list[Path]:
    """Folders searched for models: `extra`, then $T2B_MODELS, then the shipped defaults."""
    dirs = []
    if extra is not None:
        dirs.append(Path(extra))
    if os.environ.get("T2B_MODELS"):
        dirs.append(Path(os.environ["T2B_MODELS"]))
    dirs.append(SHIPPED_MODELS)
    return dirs


def check_models_dir(models: str | os.PathLike | None) -> None:
    """A models folder that was given (--models) must exist: InputError (exit 2), never a silent
    fallback to the shipped models."""
    if models is None:
        return
    p = Path(models)
    if not p.exists():
        raise InputError(f"{p}: models folder not found")
    if not p.is_dir():
        raise InputError(f"{p}: --models must be a folder of .safetensors artifacts")


def find_model(kind: str, extra: str | os.PathLike | None = None,
               accept: Callable[[Path], bool] | None = None) -> Path:
    """The last-named `<kind>*.safetensors` in the first folder of model_dirs(extra) that has one
    (of those `accept` takes, when given). A given `extra` folder must exist (check_models_dir)."""
    check_models_dir(extra)
    dirs = model_dirs(extra)
    for d in dirs:
        found = sorted(d.glob(f"{kind}*.safetensors")) if d.is_dir() else []
        if accept is not None:
            found = [f for f in found if accept(f)]
        if found:
            return found[-1]
    where = ", ".join(str(d) for d in dirs)
    raise ArtifactError(f"no {kind} model installed (searched {where}); pass --models DIR")
