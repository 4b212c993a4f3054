"""Pipes, progress and `t2b serve` through the real console script on tiny real models."""

import io
import json
import os
import pty
import select
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest
import soundfile as sf
from typer.testing import CliRunner

from text2behaviour.cli import app

from .pipeline_models import build_models

T2B = str(Path(__file__).resolve().parents[2] / ".venv" / "bin" / "t2b")
runner = CliRunner()


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return build_models(tmp_path_factory.mktemp("pipes"))


def _t2b():
    return T2B if os.path.exists(T2B) else "t2b"


def test_tts_reads_stdin_and_writes_wav_to_stdout(models):
    text = b"<speak>Hello, um, <emphasis>there</emphasis>.</speak>"  # one warning (the unsupported tag)
    r = subprocess.run([_t2b(), "tts", "-", "-o", "-", "--models", str(models)], input=text,
                       capture_output=True, timeout=300)
    assert r.returncode == 0, r.stderr.decode()
    wav, sr = sf.read(io.BytesIO(r.stdout))
    assert sr == 22050 and len(wav) > 0.1 * sr
    assert b"of wav to stdout" in r.stderr and b"\x1b[K" not in r.stderr  # no progress: not a terminal
    # a real process (no pytest warning capture): warnings are one 'warning:' line each, never raw
    lines = r.stderr.decode().splitlines()
    assert [x for x in lines if x.startswith("warning: ")] == [
        "warning: SSML tag(s) <emphasis> not supported: their text is read plainly"]
    assert all(x.startswith(("warning: ", "wrote ")) for x in lines), lines


def test_synth_reads_stdin_and_batch_reads_jsonl(models, tmp_path):
    r = runner.invoke(app, ["synth", "-", "-o", str(tmp_path / "a"), "--models", str(models), "--no-video"],
                      input="Hello [breath] there.")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "a" / "utt.json").read_text())["text"] == "Hello [breath] there."
    lines = "\n".join(json.dumps(d) for d in [{"id": "one", "text": "Hi."}, {"text": "Bye now.", "seed": 2}])
    r = runner.invoke(app, ["batch", "-", "-o", str(tmp_path / "b"), "--models", str(models), "--no-video"],
                      input=lines + "\n")
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert sorted(summary["done"]) == ["0002", "one"], summary
    assert json.loads((tmp_path / "b" / "0002.json").read_text())["seeds"] == [2]
    r = runner.invoke(app, ["batch", "-", "-o", str(tmp_path / "c"), "--models", str(models)], input="{oops\n")
    assert r.exit_code == 1 and "<stdin>:1: not valid JSON" in r.output  # a failed item, not a fatal error
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["failed"][0]["where"] == "<stdin>:1"


def _stderr_on_a_terminal(args):
    """Run t2b with stderr on a pseudo-terminal; return what the terminal showed."""
    master, slave = pty.openpty()
    p = subprocess.Popen([_t2b(), *args], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    out = b""
    while True:
        r, _, _ = select.select([master], [], [], 0.5)
        if r:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
        elif p.poll() is not None:
            break
    p.wait(300)
    os.close(master)
    assert p.returncode == 0, out.decode(errors="replace")
    return out.decode(errors="replace")


def test_progress_on_a_terminal_and_quiet(models, tmp_path, monkeypatch):
    shown = _stderr_on_a_terminal(["tts", "Hello. [breath] And goodbye now.", "-o", str(tmp_path / "x.wav"),
                                   "--models", str(models)])
    assert "speech: 2/2 chunks" in shown and "vocoding" in shown and "\x1b[K" in shown

    import sys

    from text2behaviour.cli import params

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", Tty())
    assert params.progress(quiet=True) is None and params.progress(quiet=False) is not None
    params.progress(quiet=False)("speech: 1/3 chunks")
    assert sys.stderr.getvalue() == "\r\x1b[Kspeech: 1/3 chunks"


def test_serve_command_serves_and_stops(models, tmp_path):
    r = runner.invoke(app, ["serve", "--workers", "0", "--models", str(models)])
    assert r.exit_code == 2 and "--workers must be >= 1" in r.output
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = subprocess.Popen([_t2b(), "serve", "--port", str(port), "--models", str(models)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for _ in range(600):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/models", timeout=2) as resp:
                    info = json.load(resp)
                break
            except OSError:
                assert p.poll() is None, p.stderr.read().decode()
                time.sleep(0.2)
        assert info["models"]["gesture"]["path"].endswith("gesture-tiny.safetensors")
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(30)
    assert p.returncode in (0, 130), p.stderr.read().decode()
