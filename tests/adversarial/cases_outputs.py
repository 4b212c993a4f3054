"""Adversarial cases of issue 33 (outputs): appended to cases.CASES (imported at the end of cases.py).

Classes: stale-output cleanup over a hostile record (stale-*), reading and writing the same
file (same-*), output duration limits (duration-*), surrogates and invalid UTF-8 (utf8-*),
overflowing and degenerate input files (overflow-*, degenerate-*)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import hostile as H
from .cases import SYNTH, add, write  # noqa: F401

PRECIOUS = "the user's own file\n"


# ---------------------------------------------------------------- stale-output cleanup trusts no record
def _record(files: object, kind: str = "synth", version: int | None = 2) -> str:
    rec: dict = {"kind": kind, "files": files}
    if version is not None:
        rec["schema_version"] = version
    return json.dumps(rec)


def _plant(record, files=(), dirs=(), links=(), folder: str = "o"):
    """o/a.json = record (a str, or a function of the case folder giving one); user files
    (PRECIOUS content) at `files` (relative to the case folder), folders at `dirs`, symbolic
    links (name, target) at `links`."""

    def setup(tmp: Path, models: Path) -> None:
        out = tmp / folder
        out.mkdir(parents=True, exist_ok=True)
        for f in files:
            (tmp / f).parent.mkdir(parents=True, exist_ok=True)
            (tmp / f).write_text(PRECIOUS)
        for d in dirs:
            (tmp / d).mkdir(parents=True, exist_ok=True)
            (tmp / d / "inside.txt").write_text(PRECIOUS)
        for name, target in links:
            os.symlink(target, tmp / name)
        (out / "a.json").write_text(record(tmp) if callable(record) else record)

    return setup


def _kept(*paths: str, new: tuple[str, ...] = ("o/a.wav", "o/a.bvh", "o/a.json")):
    """Every planted user path still there with its content (folders with theirs), and the new set written."""

    def check(tmp: Path) -> None:
        for p in paths:
            q = tmp / p
            assert q.exists() or q.is_symlink(), f"{p} was deleted"
            if q.is_symlink():
                continue
            inner = q / "inside.txt" if q.is_dir() else q
            assert inner.read_text() == PRECIOUS, f"{p} was changed"
        for p in new:
            assert (tmp / p).is_file(), f"{p} not written"
        rec = json.loads((tmp / "o" / "a.json").read_text())
        assert rec["schema_version"] == 2 and rec["name"] == "a", rec

    return check


STALE = ["synth", "Hello there.", "-o", "{tmp}/o", "--name", "a", "--models", "{models}", "--no-video"]
for cid, files, planted, kw in [
    # the case: a record listing a user's file beside the outputs
    ("beside", {"wav": "a.wav", "bvh": ["a.bvh", "precious.txt"], "mp4": None}, ["o/precious.txt"], {}),
    ("as-mp4", {"wav": "a.wav", "bvh": ["a.bvh"], "mp4": "precious.txt"}, ["o/precious.txt"], {}),
    ("as-wav", {"wav": "notes.md", "bvh": ["a.bvh"], "mp4": None}, ["o/notes.md"], {}),
    ("other-item", {"wav": "b.wav", "bvh": ["b.bvh", "b_2.bvh"], "mp4": "b.mp4"},
     ["o/b.wav", "o/b.bvh", "o/b_2.bvh", "o/b.mp4"], {}),
    ("other-item-json", {"wav": "a.wav", "bvh": ["a.bvh", "b.json", "summary.json"], "mp4": None},
     ["o/b.json", "o/summary.json"], {}),
    ("own-stem-other-ext", {"wav": "a.wav", "bvh": ["a.txt", "a.csv", "a.bvh.orig", "a.wav.bak"], "mp4": None},
     ["o/a.txt", "o/a.csv", "o/a.bvh.orig", "o/a.wav.bak"], {}),
    ("sample-wrong-ext", {"wav": "a.wav", "bvh": ["a_2.wav", "a_2.json", "a_2.mp4"], "mp4": None},
     ["o/a_2.wav", "o/a_2.json", "o/a_2.mp4"], {}),
    ("sample-odd-numbers", {"wav": "a.wav", "bvh": ["a_1.bvh", "a_02.bvh", "a_65.bvh", "a_x.bvh", "a_-2.bvh"],
                            "mp4": None},
     ["o/a_1.bvh", "o/a_02.bvh", "o/a_65.bvh", "o/a_x.bvh", "o/a_-2.bvh"], {}),
    ("sample-unicode-digits", {"wav": "a.wav", "bvh": ["a_\u0662.bvh", "a_\uff12.bvh"], "mp4": None},
     ["o/a_\u0662.bvh", "o/a_\uff12.bvh"], {}),
    ("longer-name", {"wav": "ab.wav", "bvh": ["a.b.bvh", "a_2x.bvh", "a_2.bvh.bvh"], "mp4": "ab.mp4"},
     ["o/ab.wav", "o/a.b.bvh", "o/a_2x.bvh", "o/a_2.bvh.bvh", "o/ab.mp4"], {}),
    ("parent-dots", {"wav": "../precious.txt", "bvh": ["../o/precious.txt"], "mp4": None},
     ["precious.txt", "o/precious.txt"], {}),
    ("subfolder", {"wav": "a.wav", "bvh": ["sub/precious.txt", "sub"], "mp4": None},
     ["o/sub/precious.txt"], {"dirs": ["o/sub"]}),
    ("dotdot-entry", {"wav": "a.wav", "bvh": ["..", ".", ""], "mp4": None}, ["o/keep.txt"], {}),
    ("folder-like-output", {"wav": "a.wav", "bvh": ["a.bvh", "a_2.bvh"], "mp4": "a.mp4"}, [],
     {"dirs": ["o/a_2.bvh", "o/a.mp4"]}),
    ("nul-byte", {"wav": "a.wav", "bvh": ["precious.txt\x00", "a_2.bvh\x00x"], "mp4": None},
     ["o/precious.txt"], {}),
    ("non-strings", {"wav": 5, "bvh": [None, {"x": "precious.txt"}, ["precious.txt"], 2.5], "mp4": True},
     ["o/precious.txt"], {}),
    ("files-a-list", ["precious.txt", "a_2.bvh"], ["o/precious.txt"], {}),
    ("unknown-key", {"wav": "a.wav", "bvh": ["a.bvh"], "mp4": None, "notes": "precious.txt", "x": ["keep.txt"]},
     ["o/precious.txt", "o/keep.txt"], {}),
    ("marker-listed", {"wav": "a.json", "bvh": ["a.json"], "mp4": "a.json"}, [], {}),
    ("tmp-name", {"wav": "a.wav", "bvh": [".t2b-tmp.1.abcd.a.wav"], "mp4": None}, ["o/.t2b-tmp.1.abcd.a.wav"], {}),
]:
    add(f"stale-{cid}", STALE, (0,), setup=_plant(_record(files), planted, **kw),
        check=_kept(*planted, *kw.get("dirs", ())))
add("stale-absolute-path", STALE, (0,),
    setup=_plant(lambda t: _record({"wav": str(t / "abs.txt"), "bvh": [str(t / "o" / "precious.txt")], "mp4": None}),
                 ["abs.txt", "o/precious.txt"]),
    check=_kept("abs.txt", "o/precious.txt"))
add("stale-symlink-like-output", STALE, (0,),
    setup=_plant(_record({"wav": "a.wav", "bvh": ["a.bvh", "a_2.bvh"], "mp4": "a.mp4"}), ["o/precious.txt"],
                 links=[("o/a_2.bvh", "precious.txt"), ("o/a.mp4", "../o")]),
    check=_kept("o/precious.txt", "o/a_2.bvh", "o/a.mp4"))
add("stale-not-our-json", STALE, (0,),
    setup=_plant(json.dumps({"files": {"notes": "precious.txt", "wav": "diary.txt"}}), ["o/precious.txt",
                                                                                          "o/diary.txt"]),
    check=_kept("o/precious.txt", "o/diary.txt"))
add("stale-old-schema", STALE, (0,),
    setup=_plant(_record({"wav": "a.wav", "bvh": ["precious.txt"], "mp4": "keep.txt"}, version=None),
                 ["o/precious.txt", "o/keep.txt"]),
    check=_kept("o/precious.txt", "o/keep.txt"))
add("stale-named-like-output-unlisted", STALE, (0,),
    setup=_plant(_record({"wav": "a.wav", "bvh": ["a.bvh"], "mp4": None}), ["o/a_2.bvh", "o/a.mp4", "o/a_3.bvh"]),
    check=_kept("o/a_2.bvh", "o/a.mp4", "o/a_3.bvh"))


def _own_removed(tmp: Path) -> None:
    names = sorted(p.name for p in (tmp / "o").iterdir())
    assert names == ["a.bvh", "a.json", "a.wav", "keep.txt"], names  # the previous set's extras went


add("stale-own-outputs-removed", STALE, (0,),
    setup=_plant(_record({"wav": "a.wav", "bvh": ["a.bvh", "a_2.bvh", "a_64.bvh"], "mp4": "a.mp4"}),
                 ["o/a_2.bvh", "o/a_64.bvh", "o/a.mp4", "o/keep.txt"]),
    check=_own_removed)
# gesture: its sets have no wav, so a record naming the recording itself must not remove it
GESTURE_STALE = ["gesture", "{tmp}/o/a.wav", "-o", "{tmp}/o", "--models", "{models}", "--no-video"]


def _with_wav(setup):
    def both(tmp: Path, models: Path) -> None:
        setup(tmp, models)
        H.wav(tmp / "o" / "a.wav")

    return both


def _recording_kept(*paths: str):
    def check(tmp: Path) -> None:
        assert (tmp / "o" / "a.wav").stat().st_size > 1000, "the recording was deleted"
        _kept(*paths, new=("o/a.bvh", "o/a.json"))(tmp)

    return check


add("stale-gesture-recording", GESTURE_STALE, (0,),
    setup=_with_wav(_plant(_record({"bvh": ["a.bvh"], "mp4": "a.wav"}, "gesture"))), check=_recording_kept())
add("stale-gesture-recording-as-wav", GESTURE_STALE, (0,),
    setup=_with_wav(_plant(_record({"wav": "a.wav", "bvh": ["a.bvh"], "mp4": None}, "synth"))),
    check=_recording_kept())
add("stale-gesture-beside", GESTURE_STALE, (0,),
    setup=_with_wav(_plant(_record({"bvh": ["a.bvh", "precious.txt"], "mp4": "b.mp4"}, "gesture"),
                           ["o/precious.txt", "o/b.mp4"])),
    check=_recording_kept("o/precious.txt", "o/b.mp4"))
