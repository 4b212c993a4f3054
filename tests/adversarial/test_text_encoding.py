"""Invalid UTF-8 and lone surrogates (issue 33): text with either is refused before any synthesis
with one line naming the position; paths with undecodable bytes work end to end, their JSON
valid UTF-8 and their 'wrote' line the bytes as given. Through the real console script, so the
interpreter's own decoding of argv and stdin is what is tested."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from text2behaviour.core.errors import TextError
from text2behaviour.core.io import check_text, write_json_atomic
from text2behaviour.pipeline.options import check_text as options_check_text

from . import hostile

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "LC_ALL": "C.UTF-8", "LANG": "C.UTF-8"}
ENV.pop("PYTHONIOENCODING", None)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return hostile.tiny_models(tmp_path_factory.mktemp("encoding") / "models")


def _t2b(*argv, stdin: bytes | None = None, cwd=None) -> subprocess.CompletedProcess:
    args = [os.fsencode(a) if isinstance(a, str) else a for a in argv]
    return subprocess.run([sys.executable, "-m", "text2behaviour.cli", *args], input=stdin, capture_output=True,
                          env=ENV, cwd=cwd, timeout=300)


@pytest.mark.parametrize("cmd", [["synth", "-"], ["tts", "-"]])
def test_invalid_utf8_on_stdin_is_one_line_before_synthesis(models, tmp_path, cmd):
    out = ["-o", tmp_path / "o"] if cmd[0] == "synth" else ["-o", tmp_path / "a.wav"]
    r = _t2b(*cmd, *map(str, out), "--models", str(models), stdin=b"caf\xe9 there\n")
    assert r.returncode == 2, r.stderr
    assert r.stderr == b"error: text is not valid UTF-8: byte 0xE9 at character 4 (save or pass it as UTF-8)\n"
    assert not (tmp_path / "o").exists() and not (tmp_path / "a.wav").exists()


def test_invalid_utf8_in_an_argument_is_one_line_before_synthesis(models, tmp_path):
    r = _t2b(b"synth", b"caf\xe9 there", b"-o", os.fsencode(tmp_path / "o"), b"--models", os.fsencode(models))
    assert r.returncode == 2 and r.stderr.startswith(b"error: text is not valid UTF-8: byte 0xE9 at character 4")
    assert len(r.stderr.splitlines()) == 1 and not (tmp_path / "o").exists()


def test_paths_with_undecodable_bytes_work_and_are_reported_as_given(models, tmp_path):
    folder = os.fsencode(tmp_path) + b"/caf\xe9"
    r = _t2b(b"synth", b"Hello.", b"-o", folder, b"--models", os.fsencode(models), b"--no-video")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(b"wrote " + folder + b"/utt.wav, "), r.stdout  # the bytes, as ls shows them
    rec = json.loads((tmp_path / "caf\udce9" / "utt.json").read_bytes().decode("utf-8"))
    assert rec["files"]["wav"] == "utt.wav"


def test_check_text_names_the_first_bad_character():
    assert check_text("café ✓ \U0001f600") == "café ✓ \U0001f600"
    with pytest.raises(TextError, match=r"^text is not valid UTF-8: byte 0xE9 at character 4 "):
        check_text("caf\udce9 \ud800")
    with pytest.raises(TextError, match=r"^prompt has a lone surrogate U\+D800 at character 1 "):
        options_check_text("\ud800x", "prompt")


def test_json_with_an_undecodable_path_is_valid_utf8(tmp_path):
    write_json_atomic(tmp_path / "a.json", {"audio": "caf\udce9.wav", "text": "café"})
    raw = (tmp_path / "a.json").read_bytes()
    assert json.loads(raw.decode("utf-8")) == {"audio": "caf\udce9.wav", "text": "café"}
    write_json_atomic(tmp_path / "b.json", {"text": "café"})  # the usual case stays unescaped
    assert "café" in (tmp_path / "b.json").read_text(encoding="utf-8")
