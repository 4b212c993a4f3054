"""Batch synthesis over a prompt file (txt, jsonl or csv), resumable and failure-tolerant.

An item is done when its NAME.json exists (written last, atomically) and records the digest of
what made it (`input_digest`: the text, the options with the item's seed, the style curve's
bytes and the model files, item_digest): a rerun skips it, and remakes an item whose text,
options, seed or models changed (`--force` remakes every item). A failing item (a malformed
line, a bad option, an error while synthesising or writing) is recorded in summary.json with
its line number and the run goes on; summary.json is always written. Only problems with the
file as a whole (missing, not UTF-8, no prompts) stop the run before it starts.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import re
import sys
import time
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from text2behaviour.core import json_input
from text2behaviour.core.errors import InputError, T2BError, internal_error
from text2behaviour.core.io import ensure_dir, write_json_atomic
from text2behaviour.core.json_input import LongInt
from text2behaviour.pipeline.options import (
    MAX_SAMPLES,
    MAX_SEED,
    MAX_SMOOTHING,
    MAX_SPEECH_TIMING,
    MAX_TEMPERATURE,
    PACE_RANGE,
    SynthesisOptions,
    item_options,
)
from text2behaviour.pipeline.outputs import safe_name
from text2behaviour.pipeline.schema import SCHEMA_VERSION

__all__ = ["read_prompts", "parse_prompts", "run_batch", "synth_item", "item_seed", "BatchWorker", "name_clashes",
           "RESERVED_IDS", "BatchOutcome", "item_digest", "model_identity", "recorded_digest", "parse_shard",
           "shard_of", "summary_name", "join_summaries", "MAX_SHARDS"]


_SUFFIXES = (".txt", ".jsonl", ".csv")


MAX_DIGITS = 120  # the longest whole number a prompt item's field is read as (an id is at most 120 characters)


# numbers a prompt item may set, and what each must be (the ranges SynthesisOptions checks)
_NUMBERS = {"seed": f"a whole number in 0..{MAX_SEED}", "samples": f"a whole number in 1..{MAX_SAMPLES}",
            "pace": f"a number in {PACE_RANGE[0]:g}..{PACE_RANGE[1]:g}",
            "temperature": f"a number in 0..{MAX_TEMPERATURE:g}", "smoothing": f"a number in 0..{MAX_SMOOTHING:g}",
            "fps": "a frame rate (frames per second, at most 1000)",
            "speech_timing": f"a number in 0..{MAX_SPEECH_TIMING:g}"}


def _shown(v: Any) -> str:
    """A value for an error line: short values as they are, long ones cut, with their length."""
    if isinstance(v, LongInt):
        return repr(v)
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**20:
        return f"a {len(str(abs(v)))}-digit number"
    r = repr(v)
    return r if len(r) <= 40 else f"{r[:24]}... ({len(v) if isinstance(v, (str, list, dict)) else len(r)} long)"


def _check_numbers(given: dict[str, Any], label: str) -> None:
    """Numbers too long to be any option's value: an error naming the option and its range
    (the value itself shown cut), before SynthesisOptions would echo all of it."""
    for k, v in given.items():
        if k not in _NUMBERS:
            continue
        long = (isinstance(v, LongInt) or (isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**20)
                or (isinstance(v, str) and len(v.strip()) > 40))
        if long:
            raise InputError(f"{label}: option '{k}' must be {_NUMBERS[k]}, got {_shown(v)}")


def _item_id(raw: dict[str, Any], where: str, index: int) -> str:
    """An item's output name: its "id" (a string, or a whole number written as one), else its number."""
    v = raw.get("id")
    if v is None or v == "":
        return f"{index:04d}"
    if isinstance(v, bool) or not isinstance(v, (str, int)):
        kind = {bool: "true/false", float: "a fractional number", list: "a list", dict: "an object"}.get(
            type(v), "a number" if isinstance(v, LongInt) else type(v).__name__)
        raise InputError(f"{where}: item {index}: 'id' must be a string or a whole number, not {kind} "
                         f"({_shown(v) if not isinstance(v, bool) else json.dumps(v)})")
    return safe_name(str(v))


def _item(raw: dict[str, Any], where: str, index: int) -> dict[str, Any]:
    """One prompt -> {"id", "text", "options", "where"}, or the same with "error" (a failed item;
    "named": False when its id could not be read, so the number it is listed under names no one)."""
    out: dict[str, Any] = {"id": f"{index:04d}", "where": where, "options": {}}
    try:
        try:
            item_id = _item_id(raw, where, index)
        except InputError:
            out["named"] = False
            raise
        out["id"] = item_id
        text = raw.get("text")
        if not isinstance(text, str) or not text.strip():
            raise InputError(f"{where}: item {item_id} has no 'text'")
        out["text"] = text.strip()
        given = {k: v for k, v in raw.items() if k not in ("id", "text") and v not in (None, "")}
        label = f"{where}: item {item_id}"
        _check_numbers(given, label)
        # names, types and ranges checked now against the defaults (the run checks them again
        # against the command line's options), so a bad item fails alone, with its line
        SynthesisOptions().with_item(given, label)
        out["options"] = given
    except InputError as e:
        out["error"] = str(e)
    return out


def _failed(where: str, index: int, error: str) -> dict[str, Any]:
    """A line that is no item at all: listed under its number, which names no one."""
    return {"id": f"{index:04d}", "where": where, "options": {}, "error": error, "named": False}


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
    return parse_prompts(content, suffix, str(p))


_EXPECTED = {".txt": "one prompt per line", ".csv": "a header row with a 'text' column, then one row per prompt",
             ".jsonl": "JSONL: one JSON object per line, with a \"text\" field"}


def _is_json_array(content: str) -> bool:
    """The whole of `content` is one JSON array (a .json file where JSONL was expected)."""
    if not content.lstrip().startswith("["):
        return False
    try:
        return isinstance(json.loads(content), list)
    except (ValueError, RecursionError):  # JSONL whose first line is an array: failed items, line by line
        return False


def _lines(content: str) -> list[str]:
    """Lines as editors number them: split at \\n, \\r\\n and \\r only (str.splitlines also splits
    at U+2028, form feeds and other separators, which a JSON string or a prompt may hold)."""
    return re.split(r"\r\n|\r|\n", content)


def _csv_problem(e: csv.Error) -> str:
    msg = str(e)
    if "unexpected end of data" in msg or "EOF" in msg:
        return "a quote opened on this line is never closed"
    if "expected after" in msg:
        return "text after a closing quote (a quoted cell ends at its quote; write a quote inside one as \"\")"
    if "NUL" in msg:
        return "a NUL character"
    if "field larger than field limit" in msg:
        return f"a cell longer than {csv.field_size_limit()} characters"
    return msg


def _csv_records(content: str) -> Iterator[tuple[int, list[str] | None, str | None]]:
    """(line, cells, None) per CSV row, or (line, None, problem) for a malformed one. A row is one
    line: a quoted cell running over a line break (often an unclosed quote swallowing the rows
    after it) is an error naming the lines it spans, and reading goes on after them; a row the
    csv module cannot read at all is an error of its line, and reading goes on at the next."""
    lines = [line + "\n" for line in _lines(content)]
    if lines and lines[-1] == "\n":
        lines.pop()
    i = 0
    while i < len(lines):
        reader = csv.reader((lines[k] for k in range(i, len(lines))), strict=True)  # from line i, not skipping to it
        try:
            cells = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            if reader.line_num > 1:  # an open quote ran on over line breaks before it went wrong
                yield i + 1, None, (f"a quote opened on this line is not closed on it (read on to line "
                                    f"{i + reader.line_num})")
            else:
                yield i + 1, None, _csv_problem(e)
            i += 1
            continue
        used = reader.line_num
        if used > 1:
            yield i + 1, None, (f"a quoted cell runs over {used - 1} line break{'s' * (used > 2)} to line "
                                f"{i + used} (an unclosed quote?): a CSV prompt is one row on one line")
        else:
            yield i + 1, cells, None
        i += used


def _csv_items(content: str, p: str) -> list[dict[str, Any]]:
    records = _csv_records(content)
    header = None
    for n, cells, problem in records:
        if problem:
            raise InputError(f"{p}:{n}: the CSV header cannot be read: {problem}")
        if cells and any(c.strip() for c in cells):
            header = (n, cells)
            break
    if header is None or "text" not in header[1]:
        raise InputError(f"{p}: CSV needs a 'text' column")
    hn, names = header
    first: dict[str, int] = {}
    for col, name in enumerate(names, start=1):
        if name in first and name.strip():
            raise InputError(f"{p}:{hn}: the CSV header has column {name!r} twice (columns {first[name]} and {col})")
        first.setdefault(name, col)
    items: list[dict[str, Any]] = []
    for n, cells, problem in records:
        where = f"{p}:{n}"
        if problem:
            items.append(_failed(where, len(items) + 1, f"{where}: {problem}"))
            continue
        if not any(c.strip() for c in cells):  # a blank line or a row of empty cells
            continue
        if len(cells) > len(names):
            items.append(_failed(where, len(items) + 1, f"{where}: {len(cells)} cells for {len(names)} columns"))
            continue
        unnamed = [col for col, (name, c) in enumerate(zip(names, cells, strict=False), start=1)
                   if not name.strip() and c.strip()]
        if unnamed:
            items.append(_failed(where, len(items) + 1, f"{where}: a value in column {unnamed[0]}, which the "
                                                         f"header leaves without a name"))
            continue
        row = {name: c for name, c in zip(names, cells, strict=False) if name.strip()}
        items.append(_item(row, where, len(items) + 1))
    return items


def parse_prompts(content: str, suffix: str, where: str = "<stdin>") -> list[dict[str, Any]]:
    """Prompt text in the format of `suffix` (.txt, .jsonl, .csv) -> items, as read_prompts;
    `where` names the source in errors (`t2b batch -` reads JSONL from stdin). Malformed
    lines or rows become failed items naming their line: invalid JSON, a key given twice, a
    CSV row with an unclosed quote or a quoted line break. A CSV header that cannot be read, has
    no 'text' column or a column twice is an error of the whole file."""
    p = where
    items: list[dict[str, Any]] = []
    if suffix == ".txt":
        for n, line in enumerate(_lines(content), start=1):
            if line.strip() and not line.lstrip().startswith("#"):
                items.append(_item({"text": line}, f"{p}:{n}", len(items) + 1))
    elif suffix == ".jsonl":
        if _is_json_array(content):
            raise InputError(f"{p}: a JSON array is not JSONL: give one JSON object per line, e.g. "
                             f"{{\"id\": \"a\", \"text\": \"Hello.\"}} (jq -c '.[]' FILE.json writes an array so)")
        for n, line in enumerate(_lines(content), start=1):
            if not line.strip():
                continue
            where = f"{p}:{n}"
            try:
                raw = json_input.loads(line, MAX_DIGITS, unique_keys=True)
            except json_input.DuplicateKey as e:
                items.append(_failed(where, len(items) + 1, f"{where}: key {e.key!r} is given twice"))
                continue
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
        items = _csv_items(content, p)
    if not items:
        raise InputError(f"{p}: no prompts in file (expected {_EXPECTED.get(suffix, _EXPECTED['.jsonl'])})")
    first: dict[str, str] = {}
    for it in items:
        if it.get("named") is False:  # listed under its number only: no output name of its own
            continue
        if it["id"] in first:
            it["error"] = f"{it['where']}: duplicate item id {it['id']!r} (first at {first[it['id']]})"
        else:
            first[it["id"]] = it["where"]
    return items


@dataclass(frozen=True)
class BatchWorker:
    """What a worker process needs to build its own synth_item: the models to load, the batch's
    options and its thread count (picklable, for --jobs N)."""

    models: str | None = None
    options: SynthesisOptions = field(default_factory=SynthesisOptions)
    threads: int | None = None
    force: bool = False  # remake every item, whatever is on disk


_WORKER: dict[str, Any] = {}


def _init_worker(spec: BatchWorker) -> None:
    from text2behaviour.pipeline.threads import use_threads

    try:
        use_threads(spec.threads)
        from text2behaviour.pipeline.synthesizer import Synthesizer

        synth = Synthesizer.load(spec.models, vocoder=spec.options.vocoder, voice=spec.options.voice)
        _WORKER["run"] = synth_item(synth, spec.options, force=spec.force)
    except T2BError as e:  # reported per item: a worker that cannot start fails its items
        _WORKER["error"] = str(e)


def _run_in_worker(item: dict[str, Any], out: str) -> tuple[str | None, BatchOutcome | None]:
    if "error" in _WORKER:
        return _WORKER["error"], None
    return _attempt(_WORKER["run"], item, Path(out))


@dataclass(frozen=True)
class BatchOutcome:
    """What a per-item job that decides its own resume returns: the item's input digest, and
    whether its set was already on disk with that digest (skipped) or replaced one made from
    other inputs (remade)."""

    digest: str | None = None
    skipped: bool = False
    remade: bool = False


def _attempt(job, item: dict[str, Any], out: Path) -> tuple[str | None, BatchOutcome | None]:
    """Run one item: (None, its BatchOutcome or None) when it worked, else (its one-line error,
    None) (a bug or memory exhaustion in one item is an internal error of that item; the run
    goes on)."""
    try:
        got = job(item, out)
    except T2BError as e:
        return str(e), None
    except Exception as e:
        return internal_error(e), None
    return None, got if isinstance(got, BatchOutcome) else None


def _outcomes(todo, out: Path, synth_item, jobs: int, worker: BatchWorker | None, ray: str | None = None):
    """(item, error or None, BatchOutcome or None) per item, in completion order."""
    if ray is not None:
        if worker is None:
            raise InputError("run_batch: ray needs a BatchWorker")
        from text2behaviour.pipeline.batch_ray import run_on_ray

        yield from run_on_ray(todo, out, jobs, worker, ray)
        return
    if jobs <= 1:
        for item in todo:
            yield item, *_attempt(synth_item, item, out)
        return
    if worker is None:
        raise InputError("run_batch: jobs > 1 needs a BatchWorker")
    from text2behaviour.pipeline.batch_pool import run_in_workers

    yield from run_in_workers(todo, out, jobs, worker)


RESERVED_IDS = ("summary",)  # summary.json is the run's own record (compared ignoring case)
_SHARD_SUMMARY = re.compile(r"summary-[0-9]+-of-[0-9]+")  # and summary-K-of-N.json a shard's


def _reserved(name: str) -> str | None:
    """The run's own file an item id would write over (summary.json, summary-K-of-N.json), or None."""
    folded = name.casefold()
    return f"{folded}.json" if folded in RESERVED_IDS or _SHARD_SUMMARY.fullmatch(folded) else None


MAX_SHARDS = 100_000


def parse_shard(spec: str) -> tuple[int, int]:
    """'K/N' (--shard) -> (K, N), 1 <= K <= N <= MAX_SHARDS; InputError otherwise."""
    m = re.fullmatch(r"\s*([0-9]{1,7})\s*/\s*([0-9]{1,7})\s*", spec or "")
    k, n = (int(m[1]), int(m[2])) if m else (0, 0)
    if not m or not 1 <= k <= n or n > MAX_SHARDS:
        raise InputError(f"--shard must be K/N (shard K of N, 1 <= K <= N <= {MAX_SHARDS}, e.g. 2/8), "
                         f"got {_shown(spec)}")
    return k, n


def shard_of(item_id: str, n: int) -> int:
    """The shard (1..n) of an item: the first 8 bytes of the sha256 of its UTF-8 id, mod n, plus 1.
    It depends on the id and n only, so adding or removing prompts moves no other item, and every
    machine agrees without talking to the others."""
    h = hashlib.sha256(str(item_id).encode("utf-8", "surrogatepass")).digest()
    return int.from_bytes(h[:8], "big") % n + 1


def summary_name(shard: tuple[int, int] | None = None) -> str:
    """summary.json, or summary-K-of-N.json for shard K of N (shards may share one output folder)."""
    return "summary.json" if shard is None else f"summary-{shard[0]}-of-{shard[1]}.json"


def _ids_digest(items: list[dict[str, Any]]) -> str:
    """sha256 of the item ids in file order: the shards of one prompt file agree on it."""
    return hashlib.sha256("\n".join(it["id"] for it in items).encode("utf-8", "surrogatepass")).hexdigest()


def _samples_of(item: dict[str, Any], default: int) -> int:
    v = item.get("options", {}).get("samples")
    if v is None:
        return default
    try:
        return int(item_options({"samples": v})["samples"])
    except (InputError, TypeError, ValueError):
        return default


def name_clashes(items: list[dict[str, Any]], out: Path, samples: int = 1,
                 remade: Collection[str] = ()) -> dict[int, str]:
    """Errors, by position, of the items whose output names would collide: an id reserved for
    the run's own files (summary -> summary.json), or NAME_k where the set NAME (an item of
    this run with k samples or more, or a record NAME.json in `out` listing NAME_k.bvh) writes
    its sample k as NAME_k.bvh, or NAME with samples >= k while a set NAME_k is in `out`. Of two
    items of one run it is NAME_k that is refused; of an item and a set on disk, the item. An item
    already done (its NAME.json exists) writes nothing and refuses nobody but reserved ids.
    `samples` is the run's default; an item's own "samples" overrides it. Sets named in `remade`
    are about to be written again: they count as not done."""
    from text2behaviour.pipeline.outputs import sample_name, set_clash

    ok = {it["id"]: i for i, it in enumerate(items) if "error" not in it}

    def label(it: dict[str, Any]) -> str:
        return str(it.get("where") or it.get("audio") or it["id"])

    def done(name: str) -> bool:
        return name not in remade and (out / f"{name}.json").is_file()

    errors: dict[int, str] = {}
    for i, it in enumerate(items):
        if "error" in it:
            continue
        name = it["id"]
        if _reserved(name):
            errors[i] = (f"{label(it)}: item id {name!r} is reserved: the run writes its summary to "
                         f"{_reserved(name)} in the output folder; rename the item")
            continue
        if done(name):
            continue
        sample = sample_name(name)
        if sample:
            base, k = sample
            if not done(base) and base in ok and _samples_of(items[ok[base]], samples) >= k:
                errors[i] = (f"{label(it)}: item id {name!r} is the file name of sample {k} of item {base!r} "
                             f"({name}.bvh; {base!r} at {label(items[ok[base]])}); rename one of them")
                continue
        clash = set_clash(out, name, _samples_of(it, samples))  # with a set on disk
        if clash:
            what, fewer = clash
            errors[i] = (f"{label(it)}: item {'id ' if not fewer else ''}{name!r} {what}; rename the item"
                         + (" or ask for fewer samples" if fewer else ""))
    return errors


def run_batch(
    items: list[dict[str, Any]],
    out_dir: str | os.PathLike,
    synth_item: Callable[[dict[str, Any], Path], Any] | None = None,
    progress: bool = True,
    stream=None,
    jobs: int = 1,
    worker: BatchWorker | None = None,
    samples: int | None = None,
    digests: bool = False,
    force: bool = False,
    shard: tuple[int, int] | None = None,
    ray: str | None = None,
) -> dict[str, Any]:
    """Run `synth_item(item, out_dir)` for every item not yet done; write summary.json.

    ray: a Ray address (pipeline.batch_ray: local, auto, HOST:PORT): the items run on `jobs`
    Ray actors built from `worker` (jobs 0: one per CPU of the cluster) instead of processes.

    shard (K, N): only the items with shard_of(id, N) == K run, and the summary, of those
    items only, goes to summary-K-of-N.json with a "shard" entry (its index, the count, the
    number of items in the file, a digest of their ids and the file positions of the items it
    lists) from which join_summaries rebuilds the summary of the whole run. Name clashes are
    decided over every item of the file, so each shard fails the same items the whole run would.

    Resume: with `digests` the job decides (synth_item of this module: it returns a BatchOutcome,
    skipping an item whose set on disk records the same input digest and remaking it otherwise;
    `force` is the job's, e.g. BatchWorker.force); without, an item whose NAME.json exists is
    skipped here unless `force`. summary.json lists "digests" (id -> input digest of every item
    done or skipped) and "remade" (done items that replaced a set made from other inputs).

    jobs > 1 runs the items in that many worker processes, each loading its own models from
    `worker` (synth_item is then unused); the summary lists items in input order either way.
    Items whose output names would collide (name_clashes; `samples`: the run's default number of
    samples, else worker.options.samples or 1) fail without running.
    Item errors never stop the run: typed errors are recorded with their message, anything else
    as an internal error with its type. summary.json is written even when the run is interrupted
    (KeyboardInterrupt, or SIGTERM and SIGHUP, which raise batch_pool.Stopped while it runs; the
    worker processes are killed at once): "done" then also lists the items whose NAME.json was
    written during this run though their worker had not reported yet. Leftover temporary files of
    killed runs are removed by the output writer (core.io.OutputSet).
    """
    if jobs < (0 if ray is not None else 1):
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    out = ensure_dir(out_dir)
    stream = stream or sys.stderr
    tty, line = progress and getattr(stream, "isatty", lambda: False)(), ""
    # by position: a duplicate id is a failed item of its own, beside the first use that runs;
    # so is an id whose files would be another item's or set's (name_clashes)
    if samples is None:
        samples = worker.options.samples if worker is not None else 1
    bad = {i: it["error"] for i, it in enumerate(items) if "error" in it} | name_clashes(items, out, samples)
    everything = items
    pos = list(range(len(items)))  # file positions of the items this run takes
    if shard is not None:
        k, n = shard
        pos = [i for i in pos if shard_of(items[i]["id"], n) == k]
        bad = {j: bad[i] for j, i in enumerate(pos) if i in bad}
        items = [items[i] for i in pos]
    fine = [it for i, it in enumerate(items) if i not in bad]
    pre = set() if digests or force else {it["id"] for it in fine if (out / f"{it['id']}.json").exists()}
    todo = [it for it in fine if it["id"] not in pre]
    errors: dict[str, str | None] = {}
    got: dict[str, BatchOutcome | None] = {}
    t0, started = time.monotonic(), time.time()
    summary: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "kind": "batch_summary", "total": len(items),
                               "done": [], "skipped": [it["id"] for it in fine if it["id"] in pre], "failed": []}
    from text2behaviour.pipeline.batch_pool import stop_signals

    outcomes = _outcomes(todo, out, synth_item, jobs, worker, ray)
    try:
        with stop_signals():
            for n, (item, err, outcome) in enumerate(outcomes, start=1):
                errors[item["id"]], got[item["id"]] = err, outcome
                if progress:
                    el = time.monotonic() - t0
                    failed = sum(e is not None for e in errors.values()) + len(bad)
                    skipped = len(pre) + sum(o is not None and o.skipped for o in got.values())
                    done = n + len(pre) - skipped - failed + len(bad)
                    line = (f"[{n + len(pre) + len(bad)}/{len(items)}] done {done} "
                            f"skipped {skipped} failed {failed} | {el:.0f}s")
                    if tty:  # one rewritten line on a terminal; a file or a pipe gets the last line only
                        stream.write("\r" + line)
                        stream.flush()
    finally:
        outcomes.close()  # an interrupted run: its workers are killed here, before the summary
        if progress and (tty or line):
            try:
                stream.write("\n" if tty else line + "\n")
            except (OSError, ValueError):  # a terminal gone with SIGHUP: the summary still gets written
                pass
        # what is on disk: a worker may have written an item whose outcome never came back
        for it in todo:
            if it["id"] not in errors and _written_since(out, it["id"], started):
                errors[it["id"]], got[it["id"]] = None, BatchOutcome(recorded_digest(out, it["id"]))
        ok = [it["id"] for it in todo if errors.get(it["id"], "") is None]
        summary["done"] = [i for i in ok if not (got.get(i) and got[i].skipped)]
        summary["skipped"] += [i for i in ok if got.get(i) and got[i].skipped]
        summary["failed"] = [{"id": it["id"], "where": it.get("where"),
                              "error": bad[i] if i in bad else errors[it["id"]]}
                             for i, it in enumerate(items) if i in bad or errors.get(it["id"]) is not None]
        summary["interrupted"] = len(errors) < len(todo)
        if digests:
            summary["digests"] = {i: got[i].digest for i in ok if got.get(i) and got[i].digest}
            summary["remade"] = [i for i in summary["done"] if got.get(i) and got[i].remade]
        if shard is not None:
            at = {it["id"]: pos[j] for j, it in enumerate(items) if j not in bad}
            summary["shard"] = {
                "index": shard[0], "count": shard[1], "items": len(everything), "ids": _ids_digest(everything),
                "positions": {"done": [at[i] for i in summary["done"]], "skipped": [at[i] for i in summary["skipped"]],
                              "failed": [pos[j] for j, it in enumerate(items)
                                         if j in bad or errors.get(it["id"]) is not None]}}
        write_json_atomic(out / summary_name(shard), summary)
    return summary


def _shard_summaries(paths: list[str | os.PathLike]) -> list[tuple[Path, dict[str, Any]]]:
    """Each path a shard's summary file, or a folder: its summary-K-of-N.json files."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.glob("summary-*-of-*.json") if _SHARD_SUMMARY.fullmatch(f.stem))
            if not found:
                raise InputError(f"{p}: no shard summaries (summary-K-of-N.json) in this folder")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"{p}: no such shard summary or folder")
    out = []
    for f in files:
        try:
            d = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise InputError(f"{f}: not a readable summary ({type(e).__name__})") from None
        sh = d.get("shard") if isinstance(d, dict) else None
        if not isinstance(d, dict) or d.get("kind") != "batch_summary":
            raise InputError(f"{f}: not a batch summary (kind 'batch_summary')")
        if not (isinstance(sh, dict) and all(k in sh for k in ("index", "count", "items", "ids", "positions"))):
            raise InputError(f"{f}: not the summary of a shard (no 'shard' entry: written by t2b batch --shard K/N)")
        out.append((f, d))
    return out


def join_summaries(paths: list[str | os.PathLike]) -> dict[str, Any]:
    """The summary of a whole run from its N shards' summaries (files or folders holding
    summary-K-of-N.json): done, skipped, failed, digests and remade in file order, as the
    unsharded run lists them; interrupted when a shard was. InputError (one line) when they are
    not the N shards of one prompt file: a shard missing or given twice, shards of different N
    or of another item list."""
    got = _shard_summaries(paths)
    first_file, first = got[0]
    n, total, ids = first["shard"]["count"], first["shard"]["items"], first["shard"]["ids"]
    seen: dict[int, Path] = {}
    for f, d in got:
        sh = d["shard"]
        if sh["count"] != n:
            raise InputError(f"{f}: shard {sh['index']}/{sh['count']} is not one of the {n} shards of {first_file}")
        if sh["items"] != total or sh["ids"] != ids:
            raise InputError(f"{f}: shard {sh['index']}/{n} ran another prompt file than {first_file} "
                             f"({sh['items']} items vs {total}, or other ids)")
        if sh["index"] in seen:
            raise InputError(f"shard {sh['index']}/{n} given twice: {seen[sh['index']]} and {f}")
        seen[sh["index"]] = f
    missing = [k for k in range(1, n + 1) if k not in seen]
    if missing:
        shown = ", ".join(f"{k}/{n}" for k in missing[:10]) + (" ..." if len(missing) > 10 else "")
        raise InputError(f"shard{'s' * (len(missing) > 1)} {shown} missing (joined {len(seen)} of {n})")
    lists: dict[str, list[tuple[int, Any]]] = {"done": [], "skipped": [], "failed": []}
    digests: list[tuple[int, str, str]] = []
    remade: set[str] = set()
    for f, d in got:
        where = d["shard"]["positions"]
        for key in lists:
            if len(where.get(key, [])) != len(d.get(key, [])):
                raise InputError(f"{f}: its shard positions do not match its '{key}' list")
            lists[key] += zip(where[key], d[key], strict=True)
        at = dict(zip(d["done"] + d["skipped"], where["done"] + where["skipped"], strict=True))
        digests += [(at[i], i, v) for i, v in (d.get("digests") or {}).items() if i in at]
        remade |= set(d.get("remade") or [])
    covered = sorted(p for key in lists for p, _ in lists[key])
    interrupted = any(bool(x.get("interrupted")) for _, x in got)
    if len(set(covered)) != len(covered) or not (interrupted or covered == list(range(total))):
        raise InputError(f"the {n} shards list {len(covered)} items of {total}: not the shards of one run")
    done = [i for _, i in sorted(lists["done"], key=lambda t: t[0])]
    summary: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION, "kind": "batch_summary", "total": total, "done": done,
        "skipped": [i for _, i in sorted(lists["skipped"], key=lambda t: t[0])],
        "failed": [f for _, f in sorted(lists["failed"], key=lambda t: t[0])],
        "interrupted": interrupted}
    if any("digests" in d for _, d in got):
        summary["digests"] = {i: v for _, i, v in sorted(digests)}
        summary["remade"] = [i for i in done if i in remade]
    return summary


def _written_since(out: Path, name: str, since: float) -> bool:
    """Whether NAME.json was written since `since` (time.time()): by this run, not an older one."""
    try:
        return (out / f"{name}.json").stat().st_mtime >= since - 1.0
    except OSError:
        return False


_FILE_IDS: dict[tuple[str, int, int], dict[str, Any]] = {}


def _file_id(path: str | os.PathLike) -> dict[str, Any]:
    """{"bytes", "sha256"} of a file, computed once per path, size and modification time."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _FILE_IDS:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _FILE_IDS[key] = {"bytes": st.st_size, "sha256": h.hexdigest()}
    return _FILE_IDS[key]


def model_identity(synth) -> dict[str, Any]:
    """What identifies the models of a Synthesizer for item digests: per stage, its name,
    training step and arch (Synthesizer.describe) and, for a model read from a file, the file's
    name, size and sha256 (not its folder: shards on machines that mount the models elsewhere
    agree)."""
    info = synth.describe()
    out: dict[str, Any] = {}
    for key, m in (("tts", synth.tts), ("vocoder", synth.vocoder), ("gesture", synth.gesture_model)):
        if m is None:
            continue
        entry = {k: v for k, v in info.get(key, {}).items() if k != "path"}
        path = getattr(m, "path", None) or (getattr(m, "meta", None) or {}).get("path")
        if path and Path(path).is_file():
            entry.update(file=Path(path).name, **_file_id(path))
        out[key] = entry
    return out


DIGEST_VERSION = 1  # bump when the digest's contents change: every set is remade once


def item_digest(text: str, options: SynthesisOptions, models: dict[str, Any]) -> str:
    """sha256 (hex) of what makes an item's output set: its text, its options (the item's own
    over the run's, its seed included: SynthesisOptions.to_record), the bytes of its style curve
    and the model identity (model_identity). Recorded as `input_digest` in NAME.json and in
    summary.json's "digests"; a rerun skips an item only when the two agree."""
    curve = _file_id(options.style_curve)["sha256"] if options.style_curve is not None else None
    payload = {"version": DIGEST_VERSION, "text": text, "options": options.to_record(), "style_curve": curve,
               "models": models}
    blob = json.dumps(payload, sort_keys=True, ensure_ascii=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode("ascii")).hexdigest()


def recorded_digest(out: str | os.PathLike, name: str) -> str | None:
    """The input_digest of the set NAME in `out`, when its NAME.json records one and every file
    it lists is there; else None (no set, an older set without a digest, a file removed since)."""
    folder = Path(out)
    try:
        rec = json.loads((folder / f"{name}.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    digest = rec.get("input_digest") if isinstance(rec, dict) else None
    files = rec.get("files") if isinstance(rec, dict) else None
    if not isinstance(digest, str) or not isinstance(files, dict):
        return None
    names = [n for v in files.values() for n in (v if isinstance(v, list) else [v]) if n is not None]
    if not all(isinstance(n, str) and Path(n).name == n and (folder / n).is_file() for n in names):
        return None
    return digest


def item_seed(item_id: str, base: int = 0) -> int:
    """The seed of a batch item that sets none: (base + CRC-32 of its UTF-8 id) mod 2^31. It
    depends on nothing but the id and the batch --seed, so identical texts get different noise,
    and a rerun, a resumed run or a reordered prompt file gives every item the same seed."""
    return (int(base) + zlib.crc32(str(item_id).encode("utf-8"))) % 2**31


def synth_item(synth, options: SynthesisOptions | None = None,
               force: bool = False) -> Callable[[dict[str, Any], Path], BatchOutcome]:
    """The per-item job of a batch run: synthesise one prompt with `options` (the batch-wide
    defaults) overridden by the item's own, its seed from item_seed unless it sets one, and
    write its outputs with their input digest (item_digest). An item whose set is on disk with
    the same digest is skipped, unless `force`; one made from other inputs is remade (its name
    checked again against the sets on disk, name_clashes). Returns a BatchOutcome."""
    from text2behaviour.pipeline.outputs import write_outputs
    from text2behaviour.pipeline.preview import start_preview

    base = options or SynthesisOptions()
    models = model_identity(synth)

    def run(item: dict[str, Any], out: Path) -> BatchOutcome:
        own = dict(item["options"])
        own.setdefault("seed", item_seed(item["id"], base.seed))
        opts = base.with_item(own, f"{item.get('where', 'item')}: item {item['id']}")
        digest = item_digest(item["text"], opts, models)
        had = (out / f"{item['id']}.json").is_file()
        before = recorded_digest(out, item["id"]) if had else None
        if before == digest and not force:
            return BatchOutcome(digest, skipped=True)
        if had:  # made again: it may now write samples that are another set's names
            clash = name_clashes([item], out, base.samples, remade={item["id"]})
            if clash:
                raise InputError(clash[0])
        with start_preview(synth, opts, out) as preview:  # ffmpeg's start-up beside the synthesis
            write_outputs(synth.synthesize(item["text"], opts), synth, out, item["id"], preview, digest=digest)
        return BatchOutcome(digest, remade=had and before != digest)

    return run
