import json
import subprocess
import sys

import torch
from typer.testing import CliRunner

from text2behaviour import __version__
from text2behaviour.cli import app
from text2behaviour.core.checkpoints import save_checkpoint

runner = CliRunner()


def test_help_and_version():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0 and "info" in r.output and "export" in r.output
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output.strip() == f"t2b {__version__}"


def test_info_json_reports_programs_and_torch():
    r = runner.invoke(app, ["info", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["libraries"]["torch"] == torch.__version__
    assert set(rep["programs"]) == {"espeak-ng", "ffmpeg"}
    for p in rep["programs"].values():
        assert p["found"] or "apt-get install" in p["install"]
    assert rep["torch_threads"] >= 1


def test_export_errors_are_one_line(tmp_path):
    r = runner.invoke(app, ["export", str(tmp_path / "missing.pt"), "-o", str(tmp_path / "o.safetensors")])
    assert r.exit_code == 3
    assert r.output.strip().count("\n") == 0 and "missing.pt: file not found" in r.output
    r = runner.invoke(app, ["export", str(tmp_path), "-o", str(tmp_path / "o.safetensors")])
    assert r.exit_code == 2 and "no ckpt-*.pt checkpoint" in r.output
    save_checkpoint(tmp_path / "ckpt-00000001.pt", {"kind": "banana", "step": 1})
    r = runner.invoke(app, ["export", str(tmp_path), "-o", str(tmp_path / "o.safetensors")])
    assert r.exit_code == 3 and "unknown kind 'banana'" in r.output
    r = runner.invoke(app, ["export", str(tmp_path), "-o", str(tmp_path / "o.bin")])
    assert r.exit_code == 2 and "must end in .safetensors" in r.output


def test_console_script_one_line_error_and_debug_traceback(tmp_path):
    exe = [sys.executable, "-m", "text2behaviour.cli"]
    args = ["export", str(tmp_path / "nope.pt"), "-o", str(tmp_path / "o.safetensors")]
    r = subprocess.run(exe + args, capture_output=True, text=True)
    assert r.returncode == 3 and r.stderr.strip() == f"error: {tmp_path / 'nope.pt'}: file not found"
    assert "Traceback" not in r.stderr
    r = subprocess.run(exe + ["--debug"] + args, capture_output=True, text=True)
    assert r.returncode == 3 and "Traceback" in r.stderr  # --debug keeps the exit code
