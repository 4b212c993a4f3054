"""Dataclass configs <-> dict / TOML / JSON, with typed `--set a.b=value` overrides.

The one dict protocol of the package: `to_dict(obj)` and `from_dict(cls, d)` for any dataclass,
nested dataclasses included; numpy array fields (annotated `np.ndarray`) are written as
(nested) lists and read back with `np.asarray`, the class's `__post_init__` fixing dtype and
shape. Classes that offer `.to_dict()` / `.from_dict(d)` methods get them from `DictMixin`
(which calls these two), never by hand. Unknown keys are rejected with the closest valid
name suggested, missing required ones are named.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from text2behaviour.core.errors import ConfigError

__all__ = [
    "DictMixin",
    "to_dict",
    "from_dict",
    "load_config",
    "read_config_file",
    "save_config",
    "apply_overrides",
    "merge",
    "parse_overrides",
    "dumps_toml",
]

T = TypeVar("T")


def _jsonable(o: Any) -> Any:
    """json.dumps hook: numpy arrays and scalars as lists / Python numbers."""
    if hasattr(o, "tolist") and type(o).__module__ == "numpy":
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not a config value")


def to_dict(cfg: Any) -> dict[str, Any]:
    """Dataclass (possibly nested, numpy arrays as lists) -> plain dict of JSON types."""
    if not dataclasses.is_dataclass(cfg):
        raise ConfigError(f"not a dataclass config: {type(cfg).__name__}")
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=_jsonable))


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass `cls` from `data`, checking keys and value types recursively."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__}: expected a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else key
        if key not in fields:
            raise ConfigError(_unknown(path, key, list(fields)))
        kwargs[key] = _coerce(hints[key], value, path)
    missing = [k for k, f in fields.items() if k not in kwargs and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{where or cls.__name__}: missing field(s) {', '.join(missing)}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where or cls.__name__}: {e}") from e


class DictMixin:
    """`.to_dict()` and `.from_dict(d)` methods for a dataclass, through `to_dict` / `from_dict`
    (keys and types checked, errors naming `dict_name` or the class)."""

    dict_name = ""  # the table's name in error messages

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = ""):
        return from_dict(cls, d, where or cls.dict_name or cls.__name__)


def _unknown(path: str, key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
    hint = f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(sorted(valid))}"
    return f"unknown config key '{path}'{hint}"


def _coerce(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, path)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{path}: bad value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: {value!r} is not one of {', '.join(map(repr, args))}")
        return value
    if dataclasses.is_dataclass(tp):
        if dataclasses.is_dataclass(value):
            return value
        return from_dict(tp, value, path)
    if tp is not None and getattr(tp, "__name__", "") == "ndarray" and getattr(tp, "__module__", "") == "numpy":
        if not isinstance(value, (list, tuple)) and type(value).__module__ != "numpy":
            raise ConfigError(f"{path}: expected a list of numbers, got {value!r}")
        import numpy as np

        try:
            return np.asarray(value)
        except ValueError as e:  # ragged nesting
            raise ConfigError(f"{path}: not an array ({e})") from None
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
        inner = args[0] if args else Any
        items = [_coerce(inner, v, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a table, got {value!r}")
        return dict(value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{path}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{path}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise ConfigError(f"{path}: expected a finite number, got {value!r}")
            return float(value)
        raise ConfigError(f"{path}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{path}: expected a string, got {value!r}")
    return value


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """['a.b=3', 'c="x"'] -> nested dict. Values are TOML literals, or bare strings."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like key.path=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"override '{item}': empty key")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override '{item}' conflicts with another override")
        node[parts[-1]] = value
    return out


def merge(base: dict, over: dict) -> dict:
    """`over` laid over `base`: nested tables merge key by key, other values replace."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def apply_overrides(cls: type[T], base: T | dict[str, Any], overrides: list[str] | None) -> T:
    """Return a new `cls` with `--set` style overrides applied and type-checked."""
    data = to_dict(base) if dataclasses.is_dataclass(base) else dict(base)
    try:
        return from_dict(cls, merge(data, parse_overrides(overrides)))
    except RecursionError:
        raise ConfigError("config or override nested too deeply") from None


def read_config_file(path: str | os.PathLike) -> dict[str, Any]:
    """A TOML or JSON config file as a dict; ConfigError naming the file when it cannot be read."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: config file not found")
    try:
        if p.suffix == ".json":
            data = json.loads(p.read_text(encoding="utf-8"))
        else:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{p}: cannot parse config ({e})") from e
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: config is not UTF-8 text") from None
    except RecursionError:
        raise ConfigError(f"{p}: config is nested too deeply") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read config ({e.strerror or e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: config must be a table (a JSON object), got {type(data).__name__}")
    return data


def load_config(cls: type[T], path: T | str | os.PathLike | None = None, overrides: list[str] | None = None) -> T:
    """Load a TOML or JSON file into `cls` (defaults when path is None; an instance of `cls` is
    taken as it is), then apply overrides."""
    if isinstance(path, cls):
        base = path
    elif path is not None:
        data = read_config_file(path)
        try:
            base = from_dict(cls, data)
        except ConfigError as e:
            raise ConfigError(f"{Path(path)}: {e}") from e
    else:
        base = cls()
    return apply_overrides(cls, base, overrides)


def save_config(path: str | os.PathLike, cfg: Any) -> Path:
    from text2behaviour.core.io import write_text_atomic

    d = to_dict(cfg) if dataclasses.is_dataclass(cfg) else cfg
    p = Path(path)
    return write_text_atomic(p, json.dumps(d, indent=2) + "\n" if p.suffix == ".json" else dumps_toml(d))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise ConfigError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(d: dict[str, Any], prefix: str = "") -> str:
    """Minimal TOML writer for nested dicts of scalars and lists (None values are omitted)."""
    lines, tables = [], []
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables:
        name = f"{prefix}.{k}" if prefix else k
        out += f"\n[{name}]\n" + dumps_toml(v, name)
    return out
