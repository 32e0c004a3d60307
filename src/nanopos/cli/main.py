"""Entry point of the ``nanopos`` command.

Verb groups live in their own modules (``nanopos.cli.<verb>``), each exposing a
``typer.Typer`` named ``app``; they are attached here.  Errors are printed as one line
(``nanopos: error: ...``), never as a traceback.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from typing import Annotated

import typer
from typer.exceptions import Abort, Exit, TyperException

from nanopos import __version__
from nanopos.errors import ActuatorLimitError, NanoposError

app = typer.Typer(
    name="nanopos",
    help="Design tools, controllers and a digital twin for flexure-based large-range nanopositioners.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

# verb group module -> help line shown by `nanopos --help`
_GROUPS = {
    "design": "Chapter II design tools: MMA, trade-off, bearing, wire, thermal.",
    "flexure": "Chapter IV flexure mechanism dynamics: modes, zeros, Bode, Monte Carlo, NMP check.",
    "identify": "System identification: excitation, FRF estimation, transfer-function fitting.",
    "simulate": "Run experiments on the digital twin (single-axis, xy, or --system FILE).",
    "ilc": "Iterative learning control: analysis, runs, offline updates for real rigs, config templates.",
    "control": "Controller design and loop analysis on measured FRFs.",
    "export": "From the twin to the rig: controllers and ILC inputs as real-time C99 code.",
}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"nanopos {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the version and exit.")] = False) -> None:
    """nanopos: the thesis' models, design tools, controllers and digital twin."""


from nanopos.cli import reproduce as _reproduce  # noqa: E402

app.command("reproduce")(_reproduce.reproduce)

from nanopos.cli import init as _init  # noqa: E402

app.command("init")(_init.init)

from nanopos.cli import sweep as _sweep  # noqa: E402

app.command("sweep")(_sweep.sweep)

for _name, _help in _GROUPS.items():
    try:
        _mod = importlib.import_module(f"nanopos.cli.{_name}")
    except ModuleNotFoundError as _exc:
        if _exc.name != f"nanopos.cli.{_name}":
            raise
        continue
    app.add_typer(_mod.app, name=_name, help=_help)


@contextlib.contextmanager
def _warnings_as_lines():
    """Python warnings raised while a command runs are printed as ``nanopos: warning: ...`` lines
    (one line each, no source path or code line); the previous handler is restored afterwards."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        typer.echo(f"nanopos: warning: {text}", err=True)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 failure, 2 bad usage)."""
    cmd = typer.main.get_command(app)
    import signal

    if hasattr(signal, "SIGXFSZ"):      # a file-size limit: let the write fail (one line), not kill us
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        with _warnings_as_lines():
            rv = cmd.main(args=argv if argv is not None else sys.argv[1:], prog_name="nanopos",
                          standalone_mode=False)
        return rv if isinstance(rv, int) else 0
    except Exit as exc:
        return exc.exit_code
    except Abort:
        typer.echo("nanopos: aborted", err=True)
        return 130
    except TyperException as exc:  # click's usage errors (typer vendors click)
        msg = exc.format_message().replace("\n", " ")
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        typer.echo(f"nanopos: error: {msg}{hint}", err=True)
        return exc.exit_code
    except ActuatorLimitError as exc:       # its hint names the Python argument: say the command's options
        from nanopos.cli.common import cli_limit_message, command_words

        words = command_words(argv if argv is not None else sys.argv[1:])
        typer.echo(f"nanopos: error: {cli_limit_message(exc, words)}", err=True)
        return 1
    except NanoposError as exc:
        typer.echo(f"nanopos: error: {exc}", err=True)
        return 1
    except KeyboardInterrupt:
        typer.echo("nanopos: interrupted", err=True)
        return 130
    except OSError as exc:  # missing file, permission denied, disk full ...
        name = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        typer.echo(f"nanopos: error:{name}: {exc.strerror or exc}", err=True)
        return 1
    except Exception as exc:  # a bug: one line by default, the traceback on request
        if os.environ.get("NANOPOS_DEBUG"):
            raise
        typer.echo(f"nanopos: internal error: {type(exc).__name__}: {exc} "
                   "(set NANOPOS_DEBUG=1 for the traceback and please report it)", err=True)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
