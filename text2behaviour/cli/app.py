"""The `t2b` typer app, its sub-groups and its error handling (commands: the sibling modules).

Library errors (core.errors.T2BError) become one line on stderr and a non-zero exit code;
`t2b --debug ...` shows the traceback as well (same exit code). Warnings are one line each.
"""

from __future__ import annotations

import os
import sys
import traceback
import warnings

import typer
from typer.core import TyperGroup

from text2behaviour import __version__
from text2behaviour.core.errors import T2BError

# typer < 0.20 raises click's exceptions; newer releases vendor click as typer._click, and a
# separate click may still be installed (uvicorn needs it): catch whichever classes exist.
_CLICK, _USAGE = [], []
for _mod in ("typer._click.exceptions", "click.exceptions"):
    try:
        _m = __import__(_mod, fromlist=["ClickException", "UsageError"])
    except ImportError:  # pragma: no cover - depends on the installed typer
        continue
    _CLICK.append(_m.ClickException)
    _USAGE.append(_m.UsageError)
_CLICK_ERRORS, _USAGE_ERRORS = tuple(_CLICK), tuple(_USAGE)

_STATE = {"debug": False}


class _Group(TyperGroup):
    """Top-level group: turns errors into one-line messages and exit codes."""

    def invoke(self, ctx):
        with warnings.catch_warnings():  # warnings (e.g. unsupported SSML) as one line each
            warnings.showwarning = _one_line_warning
            return self._invoke(ctx)

    def _invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except T2BError as e:
            if _STATE["debug"]:
                traceback.print_exc()  # --debug shows the traceback and keeps the exit code
            typer.echo(f"error: {e}", err=True)
            ctx.exit(e.exit_code)
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            ctx.exit(130)
        except _USAGE_ERRORS as e:  # a malformed option or argument: one line, like every other error
            sub = ctx.invoked_subcommand
            hint = f"(see t2b {sub} --help)" if sub else "(see t2b --help)"
            typer.echo(f"error: {e.format_message()} {hint}", err=True)
            ctx.exit(e.exit_code)
        except (typer.Exit, typer.Abort, *_CLICK_ERRORS):
            raise
        except Exception as e:  # a bug: still one line (and the traceback with --debug)
            if _STATE["debug"]:
                traceback.print_exc()
            msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
            typer.echo(
                f"internal error: {type(e).__name__}: {msg} (rerun with t2b --debug for the traceback)",
                err=True,
            )
            ctx.exit(70)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (ours and third-party) as one 'warning: ...' line on stderr, no source dump."""
    text = str(message).strip().splitlines()
    typer.echo(f"warning: {text[0] if text else category.__name__}", err=True)


app = typer.Typer(
    cls=_Group,
    name="t2b",
    help="text2behaviour: text to synchronised spontaneous speech (.wav) and gesture (.bvh).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help shows [breath] literally; usage errors are plain click lines
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _group(help: str) -> typer.Typer:
    return typer.Typer(rich_markup_mode=None, help=help, no_args_is_help=True)


prepare_app = _group("Preprocess a corpus into a manifest and cached features.")
train_app = _group("Train a model (checkpointed, resumable).")
evaluate_app = _group("Objective evaluation reports.")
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


def echo_result(res, loss_name: str = "loss") -> None:
    """The last line of a `t2b train ...` command: status, step, last loss, checkpoint (printed by
    rank 0 alone under torchrun)."""
    if os.environ.get("RANK", "0") != "0":
        return
    loss = res.last_losses.get("loss")
    shown = f"; {loss_name} {loss:.4g}" if loss is not None else ""
    typer.echo(f"{res.status} at step {res.step}{shown}; checkpoint {res.checkpoint}")


def log(message: str) -> None:
    """Progress lines of long commands go to stderr."""
    typer.echo(message, err=True)


def main() -> None:
    """Console-script entry point."""
    if "--debug" in sys.argv[1:2]:
        _STATE["debug"] = True
    app()  # errors, --debug included, end in _Group.invoke with their exit code
