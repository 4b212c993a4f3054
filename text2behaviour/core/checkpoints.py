"""Training checkpoints: one torch file per saved step (`ckpt-NNNNNNNN.pt` in the run folder)
with model, optimiser, scheduler, step and RNG states, written atomically and loaded with
torch.load(..., weights_only=True) (never arbitrary unpickling). `core.artifacts.export_weights`
turns one into a release artifact."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from text2behaviour.core.artifacts import check_file
from text2behaviour.core.errors import ArtifactError
from text2behaviour.core.io import atomic_path

__all__ = ["save_checkpoint", "load_checkpoint", "list_checkpoints", "latest_checkpoint", "checkpoint_path",
           "rotate_checkpoints"]

_CKPT_RE = re.compile(r"^ckpt-(\d{8,})\.pt$")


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
    check_file(p)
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


def rotate_checkpoints(run_dir: str | os.PathLike, keep_last: int, keep_every: int = 0) -> list[Path]:
    """Delete all but the newest `keep_last` checkpoints, keeping every one whose step is a
    multiple of `keep_every` (> 0: milestones to compare later); return the deleted paths."""
    if keep_last <= 0:
        return []
    cks = list_checkpoints(run_dir)
    gone = [p for step, p in cks[:-keep_last] if not (keep_every > 0 and step % keep_every == 0)]
    for p in gone:
        p.unlink(missing_ok=True)
    return gone


def average_states(states: list[dict[str, Any]]) -> dict[str, Any]:
    """The last of several checkpoints of one run with every floating-point weight of its modules
    replaced by the mean over all of them (Polyak averaging: `t2b export --average N`); counters
    and optimiser state are the last one's."""
    import torch

    out = dict(states[-1])
    out["modules"] = {}
    for name, mod in states[-1]["modules"].items():
        out["modules"][name] = {k: (sum(s["modules"][name][k].double() for s in states) / len(states)).to(v.dtype)
                                if torch.is_tensor(v) and v.is_floating_point() else v for k, v in mod.items()}
    return out
