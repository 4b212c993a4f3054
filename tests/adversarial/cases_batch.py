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

# ---------------------------------------------------------------- CSV: one row per line, no silent merging
def _own_texts(ids):
    """Each done row spoke its own cell ("Two." for b), nothing merged from another row."""

    def check(tmp: Path) -> None:
        for x in ids:
            t = _text_of(tmp, x)
            assert "," not in t and "\n" not in t and len(t) < 20, (x, t)

    return check


for i, (content, bad, done, says) in enumerate([
    ('id,text\na,"One.\nb,Two.\n', [2], ["b"], "quote"),  # an unclosed quote swallowed the next row
    ('id,text\na,One.\nb,"Two.\n', [3], ["a"], "never closed"),  # ... at the end of the file
    ('id,text\n"a,One.\nb,Two.\n', [2], ["b"], "quote"),  # ... in the id cell
    ('id,text\na,"One.\nb,Two."\nc,Three.\n', [2], ["c"], "line break"),  # closed on the next line
    ('id,text\na,"One.\nb,Two.\nc,"Three."\nd,Four.\n', [2], ["b", "c", "d"], "line 4"),
    ('id,text\na,"Hello\nthere"\n', [2], [], "line break"),  # a quoted newline joined the words
    ('id,text\r\na,"Hello\r\nthere"\r\nb,Fine.\r\n', [2], ["b"], "line break"),
    ('id,text\na,"x\n\n\ny"\nb,Fine.\n', [2], ["b"], "3 line breaks"),
    ('id,text\na,"One" extra\nb,Fine.\n', [2], ["b"], "closing quote"),
    ('id,text,seed\na,Hi.,"3\nb,Fine.,4\n', [2], ["b"], "quote"),
    ('id,text\na,"' + "x" * 140000 + '"\nb,Fine.\n', [2], ["b"], "longer than"),  # was a whole-file error
    ('id,text\na,Hi.,\nb,Fine.\n', [2], ["b"], "3 cells for 2 columns"),
]):
    add(f"batch-csv-malformed-{i}", _batch("p.csv"), (1,), says, setup=write("p.csv", content),
        check=_both(expect(done=done, lines=bad), _own_texts(done)))
for i, (content, says) in enumerate([
    ("id,text,text\na,One.,Two.\n", "column 'text' twice (columns 2 and 3)"),
    ("id,text,id\na,One.,b\n", "column 'id' twice"),
    ("id,text,seed,seed\na,One.,1,2\n", "column 'seed' twice"),
    ('id,"text\na,Hi.\n', "header"),
    ('id,"te\nxt"\na,Hi.\n', "header"),
    ("id,words\na,Hi.\n", "'text' column"),
    ("\n\n", "'text' column"),
]):
    add(f"batch-csv-file-error-{i}", _batch("p.csv"), (2,), says, setup=write("p.csv", content))
for i, (content, done, text) in enumerate([
    ('id,text\na,"Hi, there ""friend"""\n', ["a"], 'Hi, there "friend"'),
    ('id,text\na,Say 5" now\n', ["a"], 'Say 5" now'),
    ("id,text,,\na,Hi.,,\n", ["a"], "Hi."),  # a spreadsheet's empty trailing columns
    ("id,text\n\n,,\na,Hi.\n", ["a"], "Hi."),  # blank lines and rows of empty cells are skipped
    ("id,text\na,Hello\u2028there\n", ["a"], "Hello\u2028there"),  # U+2028 is no line break in CSV
    ("id,text\r\na,Hi.\r\n", ["a"], "Hi."),
]):
    add(f"batch-csv-works-{i}", _batch("p.csv"), (0,), setup=write("p.csv", content),
        check=(lambda d, x: lambda t: (summary(t)["done"] == d and _text_of(t, d[0]) == x) or False)(done, text))
add("batch-csv-value-in-unnamed-column", _batch("p.csv"), (1,), "without a name",
    setup=write("p.csv", "id,text,\na,Hi.,7\nb,Fine.,\n"), check=expect(done=["b"], failed=["0001"], lines=[2]))
add("batch-csv-Text-column-is-an-option", _batch("p.csv"), (1,), "unknown option 'Text'",
    setup=write("p.csv", "id,text,Text\na,Hi.,Two.\n"), check=expect(failed=["a"], lines=[2]))
add("batch-csv-mixed-rows", _batch("p.csv"), (1,), "failed",
    setup=write("p.csv", 'id,text,seed\na,One.,1\nb,"Two.,2\nc,Three.,3\nd,"Four\nfour",4\ne,Five.,5\n'),
    check=expect(done=["a", "c", "e"], failed=["0002", "0004"], lines=[3, 5]))

# ---------------------------------------------------------------- line separators and duplicate JSON keys
add("batch-jsonl-u2028-in-a-string", _batch(), (0,),
    setup=write("p.jsonl", '{"id": "a", "text": "Hello\u2028there."}\n'), check=expect(done=["a"]))
add("batch-jsonl-form-feed-in-a-string", _batch(), (0,),
    setup=write("p.jsonl", '{"id": "a", "text": "Hello\x0cthere."}\n'.replace("\x0c", "\\f")), check=expect(done=["a"]))
add("batch-txt-u2028-is-one-prompt", _batch("p.txt"), (0,), setup=write("p.txt", "Hello\u2028there.\n"),
    check=lambda t: (summary(t)["total"] == 1 and summary(t)["done"] == ["0001"]) or False)
add("batch-txt-form-feed-is-one-prompt", _batch("p.txt"), (0,), setup=write("p.txt", "Hello\x0cthere.\nBye.\n"),
    check=lambda t: (summary(t)["total"] == 2 and summary(t)["done"] == ["0001", "0002"]) or False)
for i, key in enumerate(["text", "id", "seed", "samples"]):
    again = '"b"' if key in ("text", "id") else 2
    line = '{"id": "a", "text": "One.", "seed": 1, "samples": 1, "%s": %s}' % (key, again)
    add(f"batch-jsonl-duplicate-key-{i}", _batch(), (1,), f"key '{key}' is given twice",
        setup=write("p.jsonl", _jsonl(line, J({"id": "ok", "text": "Fine."}))),
        check=expect(done=["ok"], failed=["0001"], lines=[1], no_files=["b.json"]))
