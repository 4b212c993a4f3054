"""Runs the adversarial corpus (cases.py) through the CLI in-process: no exit 70, no traceback,
one `error:` line naming the input for every failure, and the expected exit code."""

from __future__ import annotations

import warnings

import pytest
from typer.testing import CliRunner

from text2behaviour.cli import app

from . import hostile
from .cases import CASES

runner = CliRunner()


@pytest.fixture(scope="session")
def models(tmp_path_factory):
    return hostile.tiny_models(tmp_path_factory.mktemp("adversarial") / "models")


def test_corpus_is_large_and_covers_every_class():
    assert len(CASES) >= 500  # issue 33: >= 500 with the server's (tests/adversarial/test_server_cases.py) besides
    prefixes = {c.id.split("-")[0].split("--")[0] for c in CASES}
    assert {
        "synth",
        "name",
        "style",
        "text",
        "artifact",
        "gesture",
        "vocode",
        "bvh",
        "render",
        "config",
        "batch",
        "debug",
        "info",
        "models",
        "evaluate",
        "works",
        # issue 33's classes
        "duration",
        "same",
        "overflow",
        "stale",
        "utf8",
        "degenerate",
    } <= prefixes


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(case, tmp_path, models, monkeypatch):
    if case.setup:
        case.setup(tmp_path, models)
    for k, v in case.env.items():
        monkeypatch.setenv(k, v.format(tmp=tmp_path, models=models))
    argv = [a.format(tmp=tmp_path, models=models) for a in case.argv]
    with warnings.catch_warnings():
        r = runner.invoke(app, argv)
    out = r.stdout + r.stderr
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert r.exit_code != 70 and "internal error" not in out, out
    if "--debug" not in argv:
        assert "Traceback" not in out, out
    assert r.exit_code in case.codes, out
    lines = [x for x in r.stderr.splitlines() if x.strip() and not x.startswith("warning: ")]
    # a run over many items (batch, gesture over a folder) reports failed items on lines of their own, exit 1
    many = argv[0] == "batch" or (argv[0] == "gesture" and r.exit_code == 1)
    if r.exit_code not in (0,) and not many:
        errors = [x for x in lines if x.startswith("error: ")]
        assert len(errors) == 1 and (lines[-1] == errors[0]), r.stderr
        if "--debug" not in argv:
            assert len(lines) == 1, r.stderr
        if case.message:
            assert case.message in errors[0], errors[0]
    elif case.message:
        assert case.message in out, out
    if case.check:
        assert case.check(tmp_path) is not False
