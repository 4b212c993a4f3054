"""Unix manners of the real console script: a full stdout, a reader that closes the pipe, an
output folder that cannot be created, progress only on a terminal, and the guide's stdin example."""

import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from text2behaviour.pipeline.batch import parse_prompts, run_batch

from .test_cli_pipes import _stderr_on_a_terminal, _t2b

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "text2behaviour" / "assets" / "models"
GUIDE = ROOT / "docs" / "USER_GUIDE.md"
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}

needs_shipped = pytest.mark.skipif(not (SHIPPED / "tts-demo.safetensors").is_file()
                                   or not (SHIPPED / "gesture-demo.safetensors").is_file(),
                                   reason="no shipped models in this checkout")
needs_linux = pytest.mark.skipif(not os.path.exists("/dev/full") or not sys.platform.startswith("linux"),
                                 reason="needs Linux's /dev/full and /proc")

STDOUT_COMMANDS = [
    pytest.param(["tts", "Hello", "-o", "-"], marks=needs_shipped, id="tts-wav"),
    pytest.param(["text", "Hello [breath] there.", "--json"], id="text-json"),
    pytest.param(["models", "--json"], id="models-json"),
    pytest.param(["inspect", str(SHIPPED / "gesture-demo.safetensors"), "--json"], marks=needs_shipped,
                 id="inspect-json"),
]


@needs_linux
@pytest.mark.parametrize("args", STDOUT_COMMANDS)
def test_full_stdout_is_an_output_error(args):
    with open("/dev/full", "wb") as full:
        r = subprocess.run([_t2b(), *args], stdin=subprocess.DEVNULL, stdout=full, stderr=subprocess.PIPE,
                           env=ENV, timeout=300)
    assert r.returncode == 6, r.stderr.decode()
    lines = [x for x in r.stderr.decode().splitlines() if not x.startswith(("warning: ", "wrote "))]
    assert lines == ["error: no space left on device writing -"], r.stderr.decode()


@pytest.mark.parametrize("args", STDOUT_COMMANDS)
def test_a_closed_pipe_ends_quietly(args):
    """The reader is gone before t2b writes (no reader at all: every write is EPIPE)."""
    p = subprocess.Popen([_t2b(), *args], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=ENV)
    p.stdout.close()
    err = p.stderr.read().decode()
    p.wait(300)
    assert p.returncode in (0, 141), err
    assert "Traceback" not in err and "internal error" not in err and "Exception ignored" not in err, err


@needs_shipped
def test_shell_pipelines_whose_reader_closes_early():
    """The guide's pipe, and a reader that stops after one byte."""
    cmds = {
        f'echo "Hello, um, there." | {_t2b()} tts - -o - | true': 0,
        f'{_t2b()} text "Hello, um, there." --json | head -c1 > /dev/null': 0,
        f'{_t2b()} models --json | true': 0,
    }
    for cmd in cmds:
        r = subprocess.run(["bash", "-c", cmd + '; echo "rc=${PIPESTATUS[-2]}" >&2'], capture_output=True,
                           env=ENV, timeout=300)
        err = r.stderr.decode()
        assert re.search(r"^rc=(0|141)$", err, re.M), (cmd, err)
        assert "Traceback" not in err and "internal error" not in err and "Exception ignored" not in err, (cmd, err)


@needs_linux
@pytest.mark.parametrize("folder", ["/proc/nope/", "/proc/nope/deeper", "{tmp}/afile/sub"])
def test_an_output_folder_that_cannot_be_created_is_an_output_error(folder, tmp_path):
    (tmp_path / "afile").write_text("a file in the way")
    folder = folder.format(tmp=tmp_path)
    r = subprocess.run([_t2b(), "synth", "Hello", "-o", folder, "--no-video"], capture_output=True, env=ENV,
                       timeout=300)
    err = r.stderr.decode().splitlines()
    assert r.returncode == 6, err
    assert len(err) == 1 and err[0].startswith(f"error: {Path(folder)}: cannot create output folder"), err


def _fake_job(item, out):
    if item["id"] == "bad":
        raise RuntimeError("boom")
    (out / f"{item['id']}.json").write_text("{}")


def test_batch_progress_is_rewritten_only_on_a_terminal(tmp_path):
    items = parse_prompts("\n".join(json.dumps({"id": i, "text": "x"}) for i in ["a", "bad", "c"]), ".jsonl")

    class Tty(io.StringIO):
        def isatty(self):
            return True

    pipe = io.StringIO()
    run_batch(items, tmp_path / "p", _fake_job, stream=pipe)
    assert "\r" not in pipe.getvalue()
    assert re.fullmatch(r"\[3/3\] done 2 skipped 0 failed 1 \| \d+s\n", pipe.getvalue()), pipe.getvalue()
    tty = Tty()
    run_batch(items, tmp_path / "t", _fake_job, stream=tty)
    assert re.fullmatch(r"(\r\[\d/3\] done \d skipped 0 failed \d \| \d+s){3}\n", tty.getvalue()), tty.getvalue()
    assert tty.getvalue().count("\r") == 3
    again = io.StringIO()
    run_batch(items, tmp_path / "p", _fake_job, stream=again)  # a resumed run: a and c skipped, bad again
    assert re.fullmatch(r"\[3/3\] done 0 skipped 2 failed 1 \| \d+s\n", again.getvalue()), again.getvalue()
    quiet = io.StringIO()
    run_batch(items, tmp_path / "q", _fake_job, stream=quiet, progress=False)
    assert quiet.getvalue() == ""


@needs_shipped
def test_batch_progress_through_the_cli_on_a_pipe_and_a_terminal(tmp_path):
    prompts = tmp_path / "p.txt"
    prompts.write_text("Hi.\nBye now.\n")
    r = subprocess.run([_t2b(), "batch", str(prompts), "-o", str(tmp_path / "a"), "--no-video"],
                       capture_output=True, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr.decode()
    err = r.stderr.decode()
    assert "\r" not in err and re.search(r"^\[2/2\] done 2 skipped 0 failed 0 \| \d+s$", err, re.M), err
    shown = _stderr_on_a_terminal(["batch", str(prompts), "-o", str(tmp_path / "b"), "--no-video"])
    assert "\r[1/2] done 1" in shown and "\r[2/2] done 2" in shown, shown


def test_batch_from_stdin_says_what_it_expects(tmp_path):
    array = json.dumps([{"id": "a", "text": "Hello."}])
    r = subprocess.run([_t2b(), "batch", "-", "-o", str(tmp_path / "o")], input=array.encode(), capture_output=True,
                       env=ENV, timeout=300)
    assert r.returncode == 2 and r.stderr.decode().startswith(
        "error: <stdin>: a JSON array is not JSONL: give one JSON object per line"), r.stderr.decode()
    assert "jq -c '.[]'" in r.stderr.decode()
    r = subprocess.run([_t2b(), "batch", "-", "-o", str(tmp_path / "o")], input=b"\n", capture_output=True,
                       env=ENV, timeout=300)
    assert r.returncode == 2, r.stderr.decode()
    assert r.stderr.decode().strip() == ('error: <stdin>: no prompts in file (expected JSONL: one JSON object per '
                                         'line, with a "text" field)')


@needs_shipped
@pytest.mark.skipif(shutil.which("jq") is None, reason="no jq")
def test_the_guides_jq_batch_example_works(tmp_path):
    [line] = [x for x in GUIDE.read_text(encoding="utf-8").splitlines() if "| t2b batch -" in x]
    cmd = line.split("#")[0].strip()
    assert cmd.startswith("jq ") and "prompts.json" in cmd
    (tmp_path / "prompts.json").write_text(json.dumps(
        [{"id": "hi", "text": "Hello there.", "note": "ignored by jq"}, {"text": "And goodbye."}], indent=2))
    cmd = cmd.replace("t2b ", f"{_t2b()} ") + " --no-video"
    r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], cwd=tmp_path, capture_output=True, env=ENV,
                       timeout=300)
    assert r.returncode == 0, r.stderr.decode()
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert sorted(summary["done"]) == ["0002", "hi"] and not summary["failed"], summary

