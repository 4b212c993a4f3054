"""Release artifacts: one safetensors file, JSON metadata, loaded without unpickling.

A release artifact holds tensors plus one metadata entry, "t2b", a JSON object with at least
format_version, kind, config and package_version, and whatever tables the kind needs (symbol
table, MelSpec, normalisation statistics, skeleton). Its header is checked before anything is
allocated (core/safetensors_header.py); `build_model` checks a torch module against the
weights on the meta device, and `export_weights` turns a training checkpoint
(core/checkpoints.py) into an artifact. Installed models are found by core/model_lookup.py.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import ArtifactError
from text2behaviour.core.io import atomic_path
from text2behaviour.core.safetensors_header import check_config, read_header

__all__ = [
    "FORMAT_VERSION",
    "Artifact",
    "save_artifact",
    "export_weights",
    "load_artifact",
    "read_artifact_metadata",
    "build_model",
    "weights_error",
    "check_file",
    "STEP_KEY",
    "artifact_step",
]

FORMAT_VERSION = 1
_META_KEY = "t2b"
_REQUIRED = ("format_version", "kind", "config", "package_version")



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

    def require(self, *keys: str, types: dict[str, type | tuple[type, ...]] | None = None) -> None:
        """Raise ArtifactError naming the file unless the metadata has `keys` (of `types`)."""
        missing = [k for k in keys if k not in self.meta]
        if missing:
            raise ArtifactError(f"{self.path}: {self.kind} artifact lacks metadata field(s) {', '.join(missing)}")
        for k, t in (types or {}).items():
            if k in self.meta and not isinstance(self.meta[k], t):
                raise ArtifactError(f"{self.path}: metadata field '{k}' has the wrong type "
                                    f"({type(self.meta[k]).__name__})")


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
    check_file(p)
    header = read_header(p)
    raw = header.get("__metadata__") or {}
    raw = raw.get(_META_KEY) if isinstance(raw, dict) else None
    if raw is None:
        raise ArtifactError(f"{p}: not a text2behaviour artifact (no '{_META_KEY}' metadata)")
    if not isinstance(raw, str):
        raise ArtifactError(f"{p}: corrupt metadata (the '{_META_KEY}' entry is not a JSON string)")
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as e:
        raise ArtifactError(f"{p}: corrupt metadata ({e.msg})") from e
    except RecursionError:
        raise ArtifactError(f"{p}: corrupt metadata (nested too deeply)") from None
    if not isinstance(meta, dict):
        raise ArtifactError(f"{p}: corrupt metadata (not a JSON object)")
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ArtifactError(f"{p}: artifact metadata lacks field(s) {', '.join(missing)}")
    if not isinstance(meta["config"], dict) or not isinstance(meta["kind"], str):
        raise ArtifactError(f"{p}: artifact metadata has a config that is not an object or a kind that is not a name")
    check_config(p, meta["config"])
    if type(meta["format_version"]) is not int or meta["format_version"] > FORMAT_VERSION:
        raise ArtifactError(
            f"{p}: artifact format version {meta['format_version']} is newer than this "
            f"text2behaviour supports ({FORMAT_VERSION}); upgrade text2behaviour"
        )
    if kind is not None and meta["kind"] != kind:
        raise ArtifactError(f"{p}: expected a '{kind}' artifact, got a '{meta['kind']}' artifact")
    return meta


@contextlib.contextmanager
def _values_skipped_on_meta(torch):
    """nn.init.normal_ (nn.Embedding's initialisation) has no meta kernel: on a meta tensor it
    runs a Python reference that imports torch._dynamo and sympy, about a second of CPU at
    start-up (benchmarks/cold_start.py). The ghost's values are never read, so for meta
    tensors it returns them untouched while the ghost is built."""
    init = torch.nn.init
    orig = init.normal_

    def normal_(tensor, *args, **kwargs):
        return tensor if tensor.is_meta else orig(tensor, *args, **kwargs)

    init.normal_ = normal_
    try:
        yield
    finally:
        init.normal_ = orig


def build_model(art: Artifact, factory: Callable[[], Any], what: str = "model") -> Any:
    """factory() -> the torch module the artifact's weights belong to, loaded with them.

    The module is first built on torch's meta device (nothing allocated) and its parameter and
    buffer shapes compared with the artifact's tensors, so a config that does not fit the
    weights (or asks for huge layers) fails with ArtifactError naming the file before any
    memory is allocated for it.
    """
    import torch

    try:
        # fork_rng: a module's CPU-side initialisation (InvConv1x1) leaves the caller's RNG as it was
        with torch.random.fork_rng(devices=[]), torch.device("meta"), _values_skipped_on_meta(torch):
            ghost = factory()
        expected = {k: tuple(v.shape) for k, v in ghost.state_dict().items()}
        del ghost
    except ArtifactError:
        raise
    except Exception as e:
        raise ArtifactError(f"{art.path}: cannot build the {what} from its config ({_first_line(e)})") from e
    have = {k: tuple(v.shape) for k, v in art.tensors.items()}
    missing = sorted(set(expected) - set(have))
    extra = sorted(set(have) - set(expected))
    if missing or extra:
        names = ", ".join((missing or extra)[:3])
        raise weights_error(art, what, f"{'missing' if missing else 'unexpected'} tensor(s) {names}")
    for k, shape in expected.items():
        if have[k] != shape:
            raise weights_error(art, what, f"tensor {k} has shape {list(have[k])}, the config needs {list(shape)}")
    try:
        model = factory()
        model.load_state_dict(art.tensors)
    except Exception as e:
        raise ArtifactError(f"{art.path}: cannot load the {what} weights ({_first_line(e)})") from e
    return model


def weights_error(art: Artifact, what: str, detail: str) -> ArtifactError:
    """The one-line error for weights that do not fit their config (torch and numpy loaders)."""
    return ArtifactError(f"{art.path}: the {what} weights do not fit the stored config ({detail})")


def export_weights(state: dict[str, Any], out: str | os.PathLike, kind: str, build: Callable[[dict], Any],
                   module: str = "model", prefix: str = "") -> Path:
    """A training checkpoint of a `kind` task -> its release artifact: the weights of
    state["modules"][module] (keys less `prefix`) loaded into build(config) (ArtifactError when
    they do not fit), saved with the checkpoint's metadata and its step as train_step."""
    if state.get("kind") != kind:
        raise ArtifactError(f"expected a {kind!r} checkpoint, got kind {state.get('kind')!r}")
    meta = json.loads(state["meta"])
    model = build(meta["config"])
    try:
        model.load_state_dict({k.removeprefix(prefix): v for k, v in state["modules"][module].items()})
    except (KeyError, RuntimeError) as e:
        raise ArtifactError(f"checkpoint weights do not fit the stored config ({_first_line(e)})") from e
    rest = {k: v for k, v in meta.items() if k != "config"}
    rest[STEP_KEY] = int(state.get("step", 0))
    return save_artifact(out, model.state_dict(), kind=kind, config=meta["config"], **rest)


def _first_line(e: BaseException) -> str:
    s = str(e).strip()
    return s.splitlines()[0] if s else type(e).__name__


def load_artifact(path: str | os.PathLike, kind: str | None = None, device: str = "cpu",
                  numpy: bool = False) -> Artifact:
    """Load and validate a release artifact. Raises ArtifactError naming the problem. With
    numpy, the tensors are numpy arrays (safetensors' numpy reader: torch is not imported)."""
    from safetensors import SafetensorError

    meta = read_artifact_metadata(path, kind)
    try:
        if numpy:
            import numpy as np
            from safetensors.numpy import load_file as load_numpy

            tensors = load_numpy(str(path))
            tensors = {k: v.astype(np.float32) if v.dtype == np.float16 else v for k, v in tensors.items()}
        else:
            import torch
            from safetensors.torch import load_file

            tensors = load_file(str(path), device=device)
            tensors = {k: v.float() if v.dtype == torch.float16 else v for k, v in tensors.items()}
    except (SafetensorError, OSError, ValueError, MemoryError) as e:
        raise ArtifactError(f"{path}: cannot read tensors ({_first_line(e)})") from e
    return Artifact(path=Path(path), kind=meta["kind"], meta=meta, tensors=tensors)


def rewrite_artifact(path: str | os.PathLike, half: bool = False, **extra: Any) -> Path:
    """Rewrite an artifact (atomically) with metadata fields `extra` added and, with `half`, its
    float32 tensors stored as float16: half the file. load_artifact reads them back as float32,
    so a model computes in float32 as before, from weights rounded to 11 significant bits
    (`t2b export --half`)."""
    import torch
    from safetensors.torch import load_file

    meta = read_artifact_metadata(path)
    tensors = load_file(str(path))
    if half:
        tensors = {k: v.half() if v.dtype == torch.float32 else v for k, v in tensors.items()}
    rest = {k: v for k, v in meta.items() if k not in ("kind", "config")}
    return save_artifact(path, tensors, meta["kind"], meta["config"], **{**rest, **extra})


# The training step an artifact was exported at. Artifacts of every kind write "train_step";
# gesture, vocoder and FGD artifacts exported before wrote "step" (still read).
STEP_KEY = "train_step"


def artifact_step(meta: dict[str, Any]) -> int | None:
    """The training step recorded in artifact metadata (either key), or None."""
    step = meta.get(STEP_KEY, meta.get("step"))
    return None if step is None else int(step)


def check_file(p: Path) -> None:
    """ArtifactError unless `p` is an existing file (a model or checkpoint path)."""
    if not p.exists():
        raise ArtifactError(f"{p}: file not found")
    if p.is_dir():
        raise ArtifactError(f"{p}: is a folder, not a model file")
