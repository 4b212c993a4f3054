"""Batch synthesis over a prompt file (txt, jsonl or csv), resumable and failure-tolerant.

An item is done when its NAME.json exists (written last, atomically): a rerun skips it. A
failing item (a malformed line, a bad option, an error while synthesising or writing) is
recorded in summary.json with its line number and the run goes on; summary.json is always
written. Only problems with the file as a whole (missing, not UTF-8, no prompts) stop the run
before it starts.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import InputError, T2BError
from text2behaviour.core.io import ensure_dir, write_json_atomic
from text2behaviour.pipeline.options import SynthesisOptions
from text2behaviour.pipeline.outputs import safe_name

__all__ = ["read_prompts", "run_batch", "synth_item", "item_seed"]

_SUFFIXES = (".txt", ".jsonl", ".csv")


def _item(raw: dict[str, Any], where: str, index: int) -> dict[str, Any]:
    """One prompt -> {"id", "text", "options", "where"}, or the same with "error" (a failed item)."""
    item_id = raw.get("id")
    item_id = f"{index:04d}" if item_id in (None, "") else str(item_id) if isinstance(item_id, (str, int)) else None
    out: dict[str, Any] = {"id": item_id if item_id is not None else f"{index:04d}", "where": where, "options": {}}
    try:
        if item_id is None:
            raise InputError(f"{where}: item {index}: 'id' must be a name")
        safe_name(item_id)
        text = raw.get("text")
        if not isinstance(text, str) or not text.strip():
            raise InputError(f"{where}: item {item_id} has no 'text'")
        out["text"] = text.strip()
        given = {k: v for k, v in raw.items() if k not in ("id", "text") and v not in (None, "")}
        label = f"{where}: item {item_id}"
        # names, types and ranges checked now against the defaults (the run checks them again
        # against the command line's options), so a bad item fails alone, with its line
        SynthesisOptions().with_item(given, label)
        out["options"] = given
    except InputError as e:
        out["error"] = str(e)
    return out


def _failed(where: str, index: int, error: str) -> dict[str, Any]:
    return {"id": f"{index:04d}", "where": where, "options": {}, "error": error}


def read_prompts(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Prompt file -> [{"id", "text", "options", "where"}]. .txt: one prompt per line (blank lines
    and lines starting with # skipped); .jsonl: objects with text (+ id, options); .csv: header
    row with a text column (+ id, option columns). Suffixes in any case; a UTF-8 BOM is allowed.

    A line that cannot be used (malformed JSON, a bad option, a duplicate id) is an item with an
    "error" (and its line in "where"): run_batch records it as failed without synthesising it.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: prompt file not found")
    suffix = p.suffix.lower()
    if suffix not in _SUFFIXES:
        raise InputError(f"{p}: prompt files must be .txt, .jsonl or .csv")
    try:
        content = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{p}: prompt file is not UTF-8 text") from None
    except OSError as e:
        raise InputError(f"{p}: cannot read the prompt file ({e.strerror or e})") from None
    items: list[dict[str, Any]] = []
    if suffix == ".txt":
        for n, line in enumerate(content.splitlines(), start=1):
            if line.strip() and not line.lstrip().startswith("#"):
                items.append(_item({"text": line}, f"{p}:{n}", len(items) + 1))
    elif suffix == ".jsonl":
        for n, line in enumerate(content.splitlines(), start=1):
            if not line.strip():
                continue
            where = f"{p}:{n}"
            try:
                raw = json.loads(line)
            except json.JSONDecodeError as e:
                items.append(_failed(where, len(items) + 1, f"{where}: not valid JSON ({e.msg})"))
                continue
            except RecursionError:
                items.append(_failed(where, len(items) + 1, f"{where}: JSON nested too deeply"))
                continue
            if not isinstance(raw, dict):
                items.append(_failed(where, len(items) + 1, f"{where}: each line must be a JSON object"))
                continue
            items.append(_item(raw, where, len(items) + 1))
    else:
        try:
            reader = csv.DictReader(content.splitlines())
            rows = list(reader)
        except csv.Error as e:
            raise InputError(f"{p}: not a readable CSV file ({e})") from None
        if reader.fieldnames is None or "text" not in reader.fieldnames:
            raise InputError(f"{p}: CSV needs a 'text' column")
        for n, row in enumerate(rows, start=2):
            where = f"{p}:{n}"
            if None in row:  # more cells than header columns
                items.append(_failed(where, len(items) + 1, f"{where}: {len(row) - 1 + len(row[None])} cells for "
                                                             f"{len(reader.fieldnames)} columns"))
                continue
            items.append(_item(dict(row), where, len(items) + 1))
    if not items:
        raise InputError(f"{p}: no prompts in file")
    first: dict[str, str] = {}
    for it in items:
        if it["id"] in first:
            it["error"] = f"{it['where']}: duplicate item id {it['id']!r} (first at {first[it['id']]})"
        else:
            first[it["id"]] = it["where"]
    return items


def run_batch(
    items: list[dict[str, Any]],
    out_dir: str | os.PathLike,
    synth_item: Callable[[dict[str, Any], Path], dict[str, Any]],
    progress: bool = True,
    stream=None,
) -> dict[str, Any]:
    """Run `synth_item(item, out_dir)` for every item not yet done; write summary.json.

    Item errors never stop the run: typed errors are recorded with their message, anything else
    as an internal error with its type. summary.json is written even when the run is interrupted.
    Leftover temporary files of killed runs are removed by the output writer (core.io.OutputSet).
    """
    out = ensure_dir(out_dir)
    stream = stream or sys.stderr
    done, skipped, failed = [], [], []
    t0 = time.monotonic()
    summary = {"total": len(items), "done": done, "skipped": skipped, "failed": failed}
    try:
        for i, item in enumerate(items, start=1):
            if "error" in item:
                failed.append({"id": item["id"], "where": item.get("where"), "error": item["error"]})
            elif (out / f"{item['id']}.json").exists():
                skipped.append(item["id"])
            else:
                try:
                    synth_item(item, out)
                    done.append(item["id"])
                except T2BError as e:
                    failed.append({"id": item["id"], "where": item.get("where"), "error": str(e)})
                except Exception as e:  # a bug or memory exhaustion in one item: the run goes on
                    msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
                    failed.append({"id": item["id"], "where": item.get("where"),
                                   "error": f"internal error: {type(e).__name__}: {msg}".rstrip(": ")})
            if progress:
                el = time.monotonic() - t0
                stream.write(f"\r[{i}/{len(items)}] done {len(done)} skipped {len(skipped)} failed {len(failed)} "
                             f"| {el:.0f}s")
                stream.flush()
    finally:
        if progress:
            stream.write("\n")
        summary["interrupted"] = len(done) + len(skipped) + len(failed) < len(items)
        write_json_atomic(out / "summary.json", summary)
    return summary


def item_seed(item_id: str, base: int = 0) -> int:
    """The seed of a batch item that sets none: (base + CRC-32 of its UTF-8 id) mod 2^31. It
    depends on nothing but the id and the batch --seed, so identical texts get different noise,
    and a rerun, a resumed run or a reordered prompt file gives every item the same seed."""
    return (int(base) + zlib.crc32(str(item_id).encode("utf-8"))) % 2**31


def synth_item(synth, options: SynthesisOptions | None = None) -> Callable[[dict[str, Any], Path], None]:
    """The per-item job of a batch run: synthesise one prompt with `options` (the batch-wide
    defaults) overridden by the item's own, its seed from item_seed unless it sets one, and
    write its outputs."""
    from text2behaviour.pipeline.outputs import write_outputs

    base = options or SynthesisOptions()

    def run(item: dict[str, Any], out: Path) -> None:
        own = dict(item["options"])
        own.setdefault("seed", item_seed(item["id"], base.seed))
        opts = base.with_item(own, f"{item.get('where', 'item')}: item {item['id']}")
        write_outputs(synth.synthesize(item["text"], opts), synth, out, item["id"])

    return run
