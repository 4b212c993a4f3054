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

import contextlib
import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.io import atomic_path

__all__ = [
    "FORMAT_VERSION",
    "Artifact",
    "save_artifact",
    "export_weights",
    "load_artifact",
    "read_artifact_metadata",
    "save_checkpoint",
    "load_checkpoint",
    "list_checkpoints",
    "latest_checkpoint",
    "build_model",
    "weights_error",
    "check_models_dir",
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
MAX_HEADER_BYTES = 100_000_000  # safetensors' own limit on the JSON header
MAX_CONFIG_INT = 1 << 16  # no layer size, count or kernel of a model here comes near this
_DTYPE_BYTES = {"F64": 8, "F32": 4, "F16": 2, "BF16": 2, "I64": 8, "I32": 4, "I16": 2, "I8": 1, "U8": 1,
                "BOOL": 1, "U16": 2, "U32": 4, "U64": 8, "F8_E4M3": 1, "F8_E5M2": 1}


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
    _check_exists(p)
    try:
        with open(p, "rb") as f:
            head = f.read(8)
            if len(head) < 8:
                raise ArtifactError(f"{p}: truncated or not a safetensors file (only {len(head)} bytes)")
            n = int.from_bytes(head, "little")
            size = p.stat().st_size
            if n <= 0 or 8 + n > size or n > MAX_HEADER_BYTES:
                raise ArtifactError(f"{p}: truncated or not a safetensors file (bad header length)")
            header = json.loads(f.read(n).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise ArtifactError(f"{p}: not a safetensors file (unreadable header)") from e
    except OSError as e:
        raise ArtifactError(f"{p}: cannot read ({e.strerror or e})") from e
    if not isinstance(header, dict):
        raise ArtifactError(f"{p}: not a safetensors file (the header is not a JSON object)")
    _check_tensor_table(p, header, size - 8 - n)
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
    _check_config(p, meta["config"])
    if type(meta["format_version"]) is not int or meta["format_version"] > FORMAT_VERSION:
        raise ArtifactError(
            f"{p}: artifact format version {meta['format_version']} is newer than this "
            f"text2behaviour supports ({FORMAT_VERSION}); upgrade text2behaviour"
        )
    if kind is not None and meta["kind"] != kind:
        raise ArtifactError(f"{p}: expected a '{kind}' artifact, got a '{meta['kind']}' artifact")
    return meta


def _check_tensor_table(p: Path, header: dict, data_size: int) -> None:
    """Every tensor entry: a known dtype, a shape of non-negative ints and data offsets inside
    the file whose length matches the shape (checked before anything is allocated)."""
    for name, v in header.items():
        if name == "__metadata__":
            continue
        what = f"{p}: tensor {name!r}"
        if not isinstance(v, dict) or not {"dtype", "shape", "data_offsets"} <= set(v):
            raise ArtifactError(f"{what}: entry lacks dtype, shape or data_offsets")
        dt, shape, offs = v["dtype"], v["shape"], v["data_offsets"]
        if dt not in _DTYPE_BYTES:
            raise ArtifactError(f"{what}: unknown dtype {dt!r}")
        if not isinstance(shape, list) or not all(type(d) is int and d >= 0 for d in shape):
            raise ArtifactError(f"{what}: shape {shape!r} is not a list of non-negative integers")
        if not (isinstance(offs, list) and len(offs) == 2 and all(type(o) is int for o in offs)
                and 0 <= offs[0] <= offs[1]):
            raise ArtifactError(f"{what}: bad data offsets {offs!r}")
        numel = 1
        for d in shape:
            numel *= d
        if offs[1] > data_size:
            raise ArtifactError(f"{p}: truncated ({8 + data_size} bytes of data, tensor {name!r} ends at {offs[1]})")
        if numel * _DTYPE_BYTES[dt] != offs[1] - offs[0]:
            raise ArtifactError(f"{what}: shape {shape} needs {numel * _DTYPE_BYTES[dt]} bytes, "
                                f"its data holds {offs[1] - offs[0]}")


def _check_config(p: Path, cfg: Any, key: str = "config", depth: int = 0) -> None:
    """Sizes in a model config are bounded before any model is built from it."""
    if depth > 8:
        raise ArtifactError(f"{p}: {key} is nested too deeply")
    if isinstance(cfg, dict):
        for k, v in cfg.items():
            _check_config(p, v, f"{key}.{k}", depth + 1)
    elif isinstance(cfg, list):
        if len(cfg) > 1024:
            raise ArtifactError(f"{p}: {key} has {len(cfg)} entries (limit 1024)")
        for i, v in enumerate(cfg):
            _check_config(p, v, f"{key}[{i}]", depth + 1)
    elif isinstance(cfg, int) and not isinstance(cfg, bool) and abs(cfg) > MAX_CONFIG_INT:
        raise ArtifactError(f"{p}: {key} = {cfg} is out of range (at most {MAX_CONFIG_INT})")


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
            from safetensors.numpy import load_file as load_numpy

            tensors = load_numpy(str(path))
        else:
            from safetensors.torch import load_file

            tensors = load_file(str(path), device=device)
    except (SafetensorError, OSError, ValueError, MemoryError) as e:
        raise ArtifactError(f"{path}: cannot read tensors ({_first_line(e)})") from e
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
