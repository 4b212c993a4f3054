"""Release artifacts (one safetensors file, JSON metadata) and training checkpoints.

A release artifact holds tensors plus one metadata entry, "t2b", a JSON object with at least
format_version, kind, config and package_version, and whatever tables the kind needs (symbol
table, MelSpec, normalisation statistics, skeleton). Loading never unpickles.

Installed models are found by one rule (`find_model`): the folders of `model_dirs()` are
searched in order (an explicit folder, then $T2B_MODELS, then the shipped assets) and in the
first that has any `<kind>*.safetensors`, the last file in name order is taken (so
`tts-v2.safetensors` wins over `tts-v1.safetensors`).

Training checkpoints are separate: a torch file with model, optimiser, scheduler, step and RNG
states, loaded with torch.load(..., weights_only=True).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import ArtifactError
from text2behaviour.core.io import atomic_path

__all__ = [
    "FORMAT_VERSION",
    "Artifact",
    "save_artifact",
    "load_artifact",
    "read_artifact_metadata",
    "save_checkpoint",
    "load_checkpoint",
    "list_checkpoints",
    "latest_checkpoint",
    "SHIPPED_MODELS",
    "model_dirs",
    "find_model",
    "STEP_KEY",
    "artifact_step",
]

FORMAT_VERSION = 1
_META_KEY = "t2b"
_REQUIRED = ("format_version", "kind", "config", "package_version")
_CKPT_RE = re.compile(r"^ckpt-(\d{8,})\.pt$")


def package_version() -> str:
    try:
        return importlib_metadata.version("text2behaviour")
    except importlib_metadata.PackageNotFoundError:
        return "0+unknown"


@dataclass
class Artifact:
    """A loaded release artifact: tensors by name plus its metadata dictionary."""

    path: Path
    kind: str
    meta: dict[str, Any]
    tensors: dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def config(self) -> dict[str, Any]:
        return self.meta["config"]

    def require(self, *keys: str) -> None:
        missing = [k for k in keys if k not in self.meta]
        if missing:
            raise ArtifactError(f"{self.path}: {self.kind} artifact lacks metadata field(s) {', '.join(missing)}")


def save_artifact(
    path: str | os.PathLike,
    tensors: dict[str, Any],
    kind: str,
    config: dict[str, Any],
    **meta: Any,
) -> Path:
    """Write tensors + metadata as one safetensors file, atomically.

    `meta` values must be JSON-serialisable (symbol tables, MelSpec dicts, statistics lists).
    """
    from safetensors.torch import save_file

    info = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "config": config,
        "package_version": package_version(),
        **meta,
    }
    try:
        blob = json.dumps(info, ensure_ascii=False)
    except TypeError as e:
        raise ArtifactError(f"{path}: metadata is not JSON-serialisable ({e})") from e
    # safetensors refuses shared or non-contiguous storage: store independent copies.
    clean = {k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()}
    with atomic_path(path, suffix=".safetensors") as tmp:
        save_file(clean, str(tmp), metadata={_META_KEY: blob})
    return Path(path)


def read_artifact_metadata(path: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    """Read and validate just the metadata (cheap: reads the header only)."""
    p = Path(path)
    _check_exists(p)
    try:
        with open(p, "rb") as f:
            head = f.read(8)
            if len(head) < 8:
                raise ArtifactError(f"{p}: truncated or not a safetensors file (only {len(head)} bytes)")
            n = int.from_bytes(head, "little")
            size = p.stat().st_size
            if n <= 0 or 8 + n > size:
                raise ArtifactError(f"{p}: truncated or not a safetensors file (bad header length)")
            header = json.loads(f.read(n).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ArtifactError(f"{p}: not a safetensors file (unreadable header)") from e
    # The data section must be as long as the header's largest offset, or the file is truncated.
    ends = [v["data_offsets"][1] for k, v in header.items() if k != "__metadata__" and isinstance(v, dict)]
    if ends and 8 + n + max(ends) > p.stat().st_size:
        raise ArtifactError(f"{p}: truncated ({p.stat().st_size} bytes, header promises {8 + n + max(ends)})")
    raw = (header.get("__metadata__") or {}).get(_META_KEY)
    if raw is None:
        raise ArtifactError(f"{p}: not a text2behaviour artifact (no '{_META_KEY}' metadata)")
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as e:
        raise ArtifactError(f"{p}: corrupt metadata ({e.msg})") from e
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ArtifactError(f"{p}: artifact metadata lacks field(s) {', '.join(missing)}")
    if not isinstance(meta["format_version"], int) or meta["format_version"] > FORMAT_VERSION:
        raise ArtifactError(
            f"{p}: artifact format version {meta['format_version']} is newer than this "
            f"text2behaviour supports ({FORMAT_VERSION}); upgrade text2behaviour"
        )
    if kind is not None and meta["kind"] != kind:
        raise ArtifactError(f"{p}: expected a '{kind}' artifact, got a '{meta['kind']}' artifact")
    return meta


def load_artifact(path: str | os.PathLike, kind: str | None = None, device: str = "cpu") -> Artifact:
    """Load and validate a release artifact. Raises ArtifactError naming the problem."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    meta = read_artifact_metadata(path, kind)
    try:
        tensors = load_file(str(path), device=device)
    except (SafetensorError, OSError, ValueError) as e:
        raise ArtifactError(f"{path}: cannot read tensors ({e})") from e
    return Artifact(path=Path(path), kind=meta["kind"], meta=meta, tensors=tensors)


# The training step an artifact was exported at. Artifacts of every kind write "train_step";
# gesture, vocoder and FGD artifacts exported before wrote "step" (still read).
STEP_KEY = "train_step"


def artifact_step(meta: dict[str, Any]) -> int | None:
    """The training step recorded in artifact metadata (either key), or None."""
    step = meta.get(STEP_KEY, meta.get("step"))
    return None if step is None else int(step)


# ---------------------------------------------------------------------------- model lookup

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


def find_model(kind: str, extra: str | os.PathLike | None = None) -> Path:
    """The last-named `<kind>*.safetensors` in the first folder of model_dirs(extra) that has one."""
    dirs = model_dirs(extra)
    for d in dirs:
        found = sorted(d.glob(f"{kind}*.safetensors")) if d.is_dir() else []
        if found:
            return found[-1]
    where = ", ".join(str(d) for d in dirs)
    raise ArtifactError(f"no {kind} model installed (searched {where}); pass --models DIR")


# ---------------------------------------------------------------------------- checkpoints


def save_checkpoint(path: str | os.PathLike, state: dict[str, Any]) -> Path:
    """torch.save `state` atomically (tmp + rename)."""
    import torch

    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(state, str(tmp))
    return Path(path)


def load_checkpoint(path: str | os.PathLike, map_location: str = "cpu") -> dict[str, Any]:
    """Load a training checkpoint without unpickling arbitrary objects."""
    import pickle

    import torch

    p = Path(path)
    _check_exists(p)
    try:
        return torch.load(str(p), map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, OSError) as e:
        raise ArtifactError(f"{p}: unreadable or truncated checkpoint ({str(e).splitlines()[0]})") from e


def list_checkpoints(run_dir: str | os.PathLike) -> list[tuple[int, Path]]:
    """(step, path) of every ckpt-NNNNNNNN.pt in `run_dir`, oldest first."""
    d = Path(run_dir)
    if not d.is_dir():
        return []
    out = []
    for p in d.iterdir():
        m = _CKPT_RE.match(p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def latest_checkpoint(run_dir: str | os.PathLike) -> Path | None:
    cks = list_checkpoints(run_dir)
    return cks[-1][1] if cks else None


def checkpoint_path(run_dir: str | os.PathLike, step: int) -> Path:
    return Path(run_dir) / f"ckpt-{step:08d}.pt"


def rotate_checkpoints(run_dir: str | os.PathLike, keep_last: int) -> list[Path]:
    """Delete all but the newest `keep_last` checkpoints; return the deleted paths."""
    if keep_last <= 0:
        return []
    cks = list_checkpoints(run_dir)
    gone = [p for _, p in cks[:-keep_last]]
    for p in gone:
        p.unlink(missing_ok=True)
    return gone


def _check_exists(p: Path) -> None:
    if not p.exists():
        raise ArtifactError(f"{p}: file not found")
    if p.is_dir():
        raise ArtifactError(f"{p}: is a folder, not a model file")
