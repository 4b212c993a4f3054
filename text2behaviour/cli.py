"""The `t2b` command line: a thin typer app over the library.

Heavy imports (torch, librosa, models) happen inside commands so `t2b --help` stays fast.
Library errors (core.errors.T2BError) become one line on stderr and a non-zero exit code;
`t2b --debug ...` shows the traceback instead.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path
from typing import Optional

import typer
from typer.core import TyperGroup

try:  # typer < 0.20 depends on click; newer releases vendor it as typer._click
    from click.exceptions import ClickException
except ImportError:  # pragma: no cover - depends on the installed typer
    from typer._click.exceptions import ClickException

from text2behaviour import __version__
from text2behaviour.core.errors import T2BError

_STATE = {"debug": False}


class _Group(TyperGroup):
    """Top-level group: turns errors into one-line messages and exit codes."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except T2BError as e:
            if _STATE["debug"]:
                raise
            typer.echo(f"error: {e}", err=True)
            ctx.exit(e.exit_code)
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            ctx.exit(130)
        except (typer.Exit, typer.Abort, ClickException):
            raise
        except Exception as e:  # a bug: still one line unless --debug
            if _STATE["debug"]:
                raise
            msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
            typer.echo(
                f"internal error: {type(e).__name__}: {msg} (rerun with t2b --debug for the traceback)",
                err=True,
            )
            ctx.exit(70)


app = typer.Typer(
    cls=_Group,
    name="t2b",
    help="text2behaviour: text to synchronised spontaneous speech (.wav) and gesture (.bvh).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
prepare_app = typer.Typer(help="Preprocess a corpus into a manifest and cached features.", no_args_is_help=True)
train_app = typer.Typer(help="Train a model (checkpointed, resumable).", no_args_is_help=True)
evaluate_app = typer.Typer(help="Objective evaluation reports.", no_args_is_help=True)
app.add_typer(prepare_app, name="prepare")
app.add_typer(train_app, name="train")
app.add_typer(evaluate_app, name="evaluate")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"t2b {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
) -> None:
    _STATE["debug"] = debug


# ---------------------------------------------------------------------------- info


@app.command()
def info(json_out: bool = typer.Option(False, "--json", help="Machine-readable output.")) -> None:
    """Versions, threads, external programs and installed models."""
    import json

    from text2behaviour.pipeline.environment import environment_report, format_report

    report = environment_report()
    typer.echo(json.dumps(report, indent=2) if json_out else format_report(report))


# ---------------------------------------------------------------------------- export


@app.command()
def export(
    checkpoint: Path = typer.Argument(..., help="Training checkpoint (ckpt-*.pt) or run folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Release artifact to write (.safetensors)."),
) -> None:
    """Turn a training checkpoint into a self-describing release artifact."""
    from text2behaviour.pipeline.registry import export_checkpoint

    out = export_checkpoint(checkpoint, output)
    typer.echo(f"wrote {out}")


def main() -> None:
    """Console-script entry point."""
    if "--debug" in sys.argv[1:2]:
        _STATE["debug"] = True
    try:
        app()
    except T2BError:  # only reached with --debug
        traceback.print_exc()
        sys.exit(1)


if __name__ == "__main__":  # pragma: no cover
    main()
