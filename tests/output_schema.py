"""Validate outputs against the shipped JSON Schema (text2behaviour/assets/schema/outputs.schema.json)
with the `jsonschema` package (the dev extra): `check(record, "synth_record")`."""

from functools import lru_cache

import numpy as np
from jsonschema import Draft202012Validator

from text2behaviour.pipeline.schema import load_schema


@lru_cache(maxsize=None)
def validator(definition: str | None = None) -> Draft202012Validator:
    """A validator of one of the schema's $defs (None: the whole schema, any output file)."""
    schema = load_schema()
    if definition is not None:
        if definition not in schema["$defs"]:
            raise KeyError(f"the schema has no definition {definition!r}")
        schema = {"$schema": schema["$schema"], "$defs": schema["$defs"], "$ref": f"#/$defs/{definition}"}
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def errors(obj, definition: str | None = None) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path)) or '<root>'}: {e.message}"
            for e in validator(definition).iter_errors(obj)]


def check(obj, definition: str | None = None) -> None:
    """AssertionError listing every way `obj` breaks the definition."""
    bad = errors(obj, definition)
    assert not bad, f"not a valid {definition or 'output'}:\n" + "\n".join(bad)


def jsonable(event: dict) -> dict:
    """A Python stream event as JSON would carry it: numpy arrays as lists, no `result` object."""
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in event.items() if k != "result"}
