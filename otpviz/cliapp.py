"""The typer app behind ``otpviz``: how a command runs and reports. Errors a user causes are one
line on stderr and exit code 2; Ctrl-C and SIGTERM clean up and exit 130; anything else is a bug
and keeps its traceback. The commands themselves are in :mod:`otpviz.cli`."""

from __future__ import annotations

import functools
import signal
import sys
from pathlib import Path

import typer
import typer.core

from otpviz.outputs import is_stdout, write_text_atomic
from otpviz.validate import UserError


class _Command(typer.core.TyperCommand):
    """Usage lines show arguments as ``RECORDING``, not typer's ``{RECORDING}``, and the help
    leaves out typer's Python types (``PATH... <list[Path]>``)."""
    def collect_usage_pieces(self, ctx):
        return [p.replace("{", "").replace("}", "") for p in super().collect_usage_pieces(ctx)]

    def format_help(self, ctx, formatter) -> None:
        for param in self.params:
            if param.param_type_name == "argument":
                param.display_type_rich = lambda ctx: ""  # typer's <list[Path]>: not for users
        super().format_help(ctx, formatter)


class _Group(typer.core.TyperGroup):
    """Click's own usage errors (a missing option, ``--seed abc``) as one line, like ours."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            from typer import _click as click  # typer 0.2x carries its own click
        except ImportError:
            import click

        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except getattr(click.exceptions, "NoArgsIsHelpError", ()) as exc:  # `otpviz` alone: the help
            exc.show()
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "otpviz"
            typer.echo(f"otpviz: error: {exc.format_message().rstrip('.')} (see {where} -h)", err=True)
            sys.exit(exc.exit_code)
        except typer.Abort:
            typer.echo("otpviz: interrupted", err=True)
            sys.exit(130)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=_Group,
    help="otpviz: visual debugging of object-transfer-point (OTP) prediction for human-initiated handovers.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def command(name: str):
    """Register a command whose user errors become one line (see :func:`_run`)."""
    def register(fn):
        @functools.wraps(fn)
        def wrapped(*args, **kwargs):
            return _run(lambda: fn(*args, **kwargs))

        return app.command(name, cls=_Command)(wrapped)

    return register


def _run(fn):
    """Turn the errors users cause into one line and exit 2 (Ctrl-C: exit 130). Anything else
    is a bug and keeps its traceback."""
    from otpviz.evaluation.parallel import SchedulerError
    from otpviz.outputs import OutputError
    from otpviz.prediction.configs import UnknownConfigError
    from otpviz.sidecars import DataError
    from otpviz.sources.realsense import SourceError

    previous = signal.signal(signal.SIGTERM, _terminate)  # SIGTERM cleans up like Ctrl-C
    try:
        return fn()
    except (UserError, DataError, SourceError, OutputError, UnknownConfigError, SchedulerError) as exc:
        typer.echo(f"otpviz: error: {exc}", err=True)
        raise typer.Exit(2) from None
    except KeyboardInterrupt:
        typer.echo("otpviz: interrupted", err=True)
        raise typer.Exit(130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)


def _terminate(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one must not cut the clean-up short
    raise KeyboardInterrupt


def write_output(path: Path | None, text=None, write=None) -> None:
    """If ``path`` was given (and checked before the run): write ``text()`` to it, or call
    ``write(path)``; and say so. ``-``: ``text()`` to the standard output."""
    if is_stdout(path):
        sys.stdout.write(text())
    elif path is not None:
        write(path) if write is not None else write_text_atomic(path, text())
        typer.echo(f"wrote {path}", err=True)


def report_failures(failures) -> None:
    for failure in failures:
        typer.echo(f"otpviz: error: {failure.message}", err=True)
