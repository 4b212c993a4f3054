"""An untrusted safetensors header, read and checked before anything is allocated: its length
against the file, the tensor table (known dtypes, shapes of non-negative ints, data offsets
inside the file that match the shapes) and the sizes in a model config (bounded)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import ArtifactError

__all__ = ["read_header", "check_config", "MAX_HEADER_BYTES", "MAX_CONFIG_INT"]

MAX_HEADER_BYTES = 100_000_000  # safetensors' own limit on the JSON header
MAX_CONFIG_INT = 1 << 16  # no layer size, count or kernel of a model here comes near this
_DTYPE_BYTES = {"F64": 8, "F32": 4, "F16": 2, "BF16": 2, "I64": 8, "I32": 4, "I16": 2, "I8": 1, "U8": 1,
                "BOOL": 1, "U16": 2, "U32": 4, "U64": 8, "F8_E4M3": 1, "F8_E5M2": 1}


def read_header(p: Path) -> dict:
    """The JSON header of the safetensors file `p` (an existing file), its tensor table checked."""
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
    return header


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


def check_config(p: Path, cfg: Any, key: str = "config", depth: int = 0) -> None:
    """Sizes in a model config are bounded before any model is built from it."""
    if depth > 8:
        raise ArtifactError(f"{p}: {key} is nested too deeply")
    if isinstance(cfg, dict):
        for k, v in cfg.items():
            check_config(p, v, f"{key}.{k}", depth + 1)
    elif isinstance(cfg, list):
        if len(cfg) > 1024:
            raise ArtifactError(f"{p}: {key} has {len(cfg)} entries (limit 1024)")
        for i, v in enumerate(cfg):
            check_config(p, v, f"{key}[{i}]", depth + 1)
    elif isinstance(cfg, int) and not isinstance(cfg, bool) and abs(cfg) > MAX_CONFIG_INT:
        raise ArtifactError(f"{p}: {key} = {cfg} is out of range (at most {MAX_CONFIG_INT})")

