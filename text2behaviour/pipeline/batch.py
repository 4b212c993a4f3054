"""Batch synthesis over a prompt file (txt, jsonl or csv), resumable and failure-tolerant.

An item is done when its NAME.json exists (written last, atomically): a rerun skips it. A
failing item is recorded in the summary and the run goes on.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import InputError, T2BError
from text2behaviour.core.io import ensure_dir, write_json_atomic
from text2behaviour.pipeline.options import SynthesisOptions, item_options
from text2behaviour.pipeline.outputs import safe_name

__all__ = ["read_prompts", "parse_prompts", "run_batch", "synth_item", "item_seed", "BatchWorker"]


def _item(raw: dict[str, Any], where: str, index: int) -> dict[str, Any]:
    text = raw.get("text")
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"{where}: item {index} has no 'text'")
    item_id = str(raw.get("id") or f"{index:04d}")
    safe_name(item_id)
    given = {k: v for k, v in raw.items() if k not in ("id", "text") and v not in (None, "")}
    opts = item_options(given, f"{where}: item {item_id}")
    return {"id": item_id, "text": text.strip(), "options": opts}


def read_prompts(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Prompt file -> [{"id", "text", "options"}]. .txt: one prompt per line (blank lines and
    lines starting with # skipped); .jsonl: objects with text (+ id, options); .csv: header row
    with a text column (+ id, option columns)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: prompt file not found")
    try:
        content = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{p}: prompt file is not UTF-8 text") from None
    return parse_prompts(content, p.suffix, str(p))


def parse_prompts(content: str, suffix: str, where: str = "<stdin>") -> list[dict[str, Any]]:
    """Prompt text in the format of `suffix` (.txt, .jsonl, .csv) -> items, as read_prompts;
    `where` names the source in errors (`t2b batch -` reads JSONL from stdin)."""
    p = where
    items = []
    if suffix == ".txt":
        for line in content.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                items.append(_item({"text": line}, p, len(items) + 1))
    elif suffix == ".jsonl":
        for n, line in enumerate(content.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                raw = json.loads(line)
            except json.JSONDecodeError as e:
                raise InputError(f"{p}:{n}: not valid JSON ({e.msg})") from None
            if not isinstance(raw, dict):
                raise InputError(f"{p}:{n}: each line must be a JSON object")
            items.append(_item(raw, f"{p}:{n}", len(items) + 1))
    elif suffix == ".csv":
        rows = list(csv.DictReader(content.splitlines()))
        if rows and "text" not in rows[0]:
            raise InputError(f"{p}: CSV needs a 'text' column")
        for n, row in enumerate(rows, start=2):
            items.append(_item(dict(row), f"{p}:{n}", len(items) + 1))
    else:
        raise InputError(f"{p}: prompt files must be .txt, .jsonl or .csv")
    if not items:
        raise InputError(f"{p}: no prompts in file")
    ids = [it["id"] for it in items]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise InputError(f"{p}: duplicate item id(s) {', '.join(dup)}")
    return items


@dataclass(frozen=True)
class BatchWorker:
    """What a worker process needs to build its own synth_item: the models to load, the batch's
    options and its thread count (picklable, for --jobs N)."""

    models: str | None = None
    options: SynthesisOptions = field(default_factory=SynthesisOptions)
    threads: int | None = None


_WORKER: dict[str, Any] = {}


def _init_worker(spec: BatchWorker) -> None:
    from text2behaviour.pipeline.threads import use_threads

    try:
        use_threads(spec.threads)
        from text2behaviour.pipeline.synthesizer import Synthesizer

        synth = Synthesizer.load(spec.models, vocoder=spec.options.vocoder)
        _WORKER["run"] = synth_item(synth, spec.options)
    except T2BError as e:  # reported per item: a worker that cannot start fails its items
        _WORKER["error"] = str(e)


def _run_in_worker(item: dict[str, Any], out: str) -> str | None:
    if "error" in _WORKER:
        return _WORKER["error"]
    try:
        _WORKER["run"](item, Path(out))
    except T2BError as e:
        return str(e)
    return None


def _outcomes(todo, out: Path, synth_item, jobs: int, worker: BatchWorker | None):
    """(item, error or None) per item, in completion order."""
    if jobs <= 1:
        for item in todo:
            try:
                synth_item(item, out)
                yield item, None
            except T2BError as e:
                yield item, str(e)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if worker is None:
        raise InputError("run_batch: jobs > 1 needs a BatchWorker")
    # spawn: a fresh interpreter per worker (no forked OpenMP pools, no copied parent state).
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(worker,)) as ex:
        futures = {ex.submit(_run_in_worker, item, str(out)): item for item in todo}
        for f in as_completed(futures):
            yield futures[f], f.result()


def run_batch(
    items: list[dict[str, Any]],
    out_dir: str | os.PathLike,
    synth_item: Callable[[dict[str, Any], Path], dict[str, Any]] | None = None,
    progress: bool = True,
    stream=None,
    jobs: int = 1,
    worker: BatchWorker | None = None,
) -> dict[str, Any]:
    """Run `synth_item(item, out_dir)` for every item not yet done; write summary.json.

    jobs > 1 runs the items in that many worker processes, each loading its own models from
    `worker` (synth_item is then unused); the summary lists items in input order either way.
    """
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    out = ensure_dir(out_dir)
    stream = stream or sys.stderr
    # A killed run can leave hidden temporary files (.NAME.*.tmp) behind; never partial outputs.
    for tmp in out.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
    skipped = [it["id"] for it in items if (out / f"{it['id']}.json").exists()]
    todo = [it for it in items if it["id"] not in set(skipped)]
    errors: dict[str, str | None] = {}
    t0 = time.monotonic()
    for n, (item, err) in enumerate(_outcomes(todo, out, synth_item, jobs, worker), start=1):
        errors[item["id"]] = err
        if progress:
            el = time.monotonic() - t0
            failed = sum(e is not None for e in errors.values())
            stream.write(f"\r[{n + len(skipped)}/{len(items)}] done {n - failed} skipped {len(skipped)} "
                         f"failed {failed} | {el:.0f}s")
            stream.flush()
    if progress:
        stream.write("\n")
    done = [it["id"] for it in todo if errors.get(it["id"], "") is None]
    failed = [{"id": it["id"], "error": errors[it["id"]]} for it in todo if errors.get(it["id"]) is not None]
    summary = {"total": len(items), "done": done, "skipped": skipped, "failed": failed}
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
        opts = base.with_item(own, f"item {item['id']}")
        write_outputs(synth.synthesize(item["text"], opts), synth, out, item["id"])

    return run
