"""Adversarial cases of issue 33 (batch): appended to cases.CASES (imported at the end of cases.py).

Prompt-file ids and numbers (an id of true, 5000-digit seeds), CSV quoting (unclosed quotes,
quoted line breaks, duplicate columns), line separators and duplicate JSON keys, and output-name
collisions (NAME_k against sample k of NAME, reserved names, sets already on disk)."""

from __future__ import annotations

import json
from pathlib import Path

from .cases import SYNTH, add, summary, write  # noqa: F401

J = json.dumps


def _batch(prompts: str = "p.jsonl", *extra: str) -> list[str]:
    return ["batch", f"{{tmp}}/{prompts}", "-o", "{tmp}/b", "--models", "{models}", "--no-video", *extra]


def _jsonl(*lines: str) -> str:
    return "\n".join(lines) + "\n"


def _failed(tmp: Path) -> dict[str, str]:
    """id -> error of the failed items of the run in tmp/b."""
    return {f["id"]: f["error"] for f in summary(tmp)["failed"]}


def expect(done=(), failed=None, lines=None, says=None, no_files=(), files=(), longest: int | None = None):
    """A check: summary.json lists exactly `done` and `failed` (ids), the failures at `lines`
    (their "where" line numbers), every failure's error containing `says`; `no_files` absent and
    `files` present in tmp/b; no error line longer than `longest` characters."""

    def check(tmp: Path) -> None:
        s = summary(tmp)
        assert sorted(s["done"]) == sorted(done), s
        if failed is not None:
            assert sorted(f["id"] for f in s["failed"]) == sorted(failed), s
        else:
            assert len(s["failed"]) == len(lines or []), s
        if lines is not None:
            assert sorted(int(f["where"].rsplit(":", 1)[1]) for f in s["failed"]) == sorted(lines), s
        for f in s["failed"]:
            if says:
                assert says in f["error"], f
            if longest:
                assert len(f["error"]) <= longest, f
        for name in no_files:
            assert not (tmp / "b" / name).exists(), name
        for name in files:
            assert (tmp / "b" / name).is_file(), name

    return check


def _both(*checks):
    def check(tmp: Path) -> None:
        for c in checks:
            assert c(tmp) is not False

    return check


def _text_of(tmp: Path, name: str) -> str:
    return json.loads((tmp / "b" / f"{name}.json").read_text())["text"]


def _frames(path: Path) -> int:
    return int(next(x for x in path.read_text().splitlines() if x.startswith("Frames:")).split()[1])


# ---------------------------------------------------------------- ids: strings or whole numbers
for i, (value, kind) in enumerate([
    ("true", "true/false"),
    ("false", "true/false"),
    ("1.5", "a fractional number"),
    ("2.0", "a fractional number"),
    ("{}", "an object"),
    ("[]", "a list"),
    ("1" + "0" * 5000, "5001-digit"),
]):
    add(f"batch-id-type-{i}", _batch(), (1,), "'id' must be a string or a whole number",
        setup=write("p.jsonl", _jsonl('{"id": %s, "text": "Hi."}' % value, J({"id": "ok", "text": "Fine."}))),
        check=expect(done=["ok"], failed=["0001"], lines=[1], says=kind, no_files=["True.json", "True.wav"],
                     longest=200))
add("batch-id-int-works", _batch(), (0,), setup=write("p.jsonl", _jsonl(J({"id": 7, "text": "Hi."}))),
    check=expect(done=["7"], files=["7.json", "7.wav", "7.bvh"]))
add("batch-id-zero-works", _batch(), (0,), setup=write("p.jsonl", _jsonl(J({"id": 0, "text": "Hi."}))),
    check=expect(done=["0"], files=["0.json"]))
add("batch-id-negative", _batch(), (1,), "output name", setup=write("p.jsonl", _jsonl(J({"id": -3, "text": "Hi."}))),
    check=expect(failed=["0001"], lines=[1]))
add("batch-id-200-digits", _batch(), (1,), "'id' must be a string or a whole number",
    setup=write("p.jsonl", _jsonl('{"id": %s, "text": "Hi."}' % ("9" * 200))),
    check=expect(failed=["0001"], says="200-digit", longest=200))
add("batch-id-true-csv-is-a-name", _batch("p.csv"), (0,),  # a CSV cell is text: the name 'true'
    setup=write("p.csv", "id,text\ntrue,Hi.\n"), check=expect(done=["true"]))
add("batch-unnamed-failure-is-no-duplicate", _batch(), (1,), "'id' must be",  # listed as 0001, which names no one
    setup=write("p.jsonl", _jsonl('{"id": true, "text": "Hi."}', J({"id": "0001", "text": "Fine."}))),
    check=expect(done=["0001"], failed=["0001"], lines=[1]))
add("batch-explicit-id-meets-a-numbered-one", _batch(), (1,), "duplicate item id '0001'",
    setup=write("p.jsonl", _jsonl(J({"text": "First."}), J({"id": "0001", "text": "Second."}))),
    check=expect(done=["0001"], failed=["0001"], lines=[2]))

# ---------------------------------------------------------------- numbers too long for any option
BIG = "1" + "0" * 5000
for i, (field, value, rng) in enumerate([
    ("seed", BIG, "0..4294967295"),
    ("seed", "-" + BIG, "0..4294967295"),
    ("seed", "1" + "0" * 4000, "0..4294967295"),  # below Python's 4300-digit limit: still cut
    ("seed", "1" + "0" * 25, "0..4294967295"),
    ("samples", BIG, "1..64"),
    ("pace", BIG, "0.25..4"),
    ("temperature", BIG, "0..5"),
    ("smoothing", BIG, "0..20"),
    ("fps", BIG, "frame rate"),
]):
    add(f"batch-long-number-{i}", _batch(), (1,), f"option '{field}' must be",
        setup=write("p.jsonl", _jsonl('{"id": "a", "text": "Hi.", "%s": %s}' % (field, value),
                                      J({"id": "ok", "text": "Fine."}))),
        check=expect(done=["ok"], failed=["a"], lines=[1], says=rng, longest=200))
for i, (field, rng) in enumerate([("seed", "0..4294967295"), ("samples", "1..64"), ("pace", "0.25..4")]):
    add(f"batch-csv-long-number-{i}", _batch("p.csv"), (1,), f"option '{field}' must be",
        setup=write("p.csv", f"id,text,{field}\na,Hi.,{BIG}\nok,Fine.,\n"),
        check=expect(done=["ok"], failed=["a"], lines=[2], says=rng, longest=200))
add("batch-long-number-in-text", _batch(), (1,), "has no 'text'",
    setup=write("p.jsonl", _jsonl('{"id": "a", "text": %s}' % BIG)), check=expect(failed=["a"], longest=200))
add("batch-long-number-in-style", _batch(), (1,), "option 'style'",
    setup=write("p.jsonl", _jsonl('{"id": "a", "text": "Hi.", "style": {"height": %s}}' % BIG)),
    check=expect(failed=["a"], lines=[1]))
