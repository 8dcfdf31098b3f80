"""The command-line plumbing shared by every command: the typer app, the error guard (library
errors become one ``cad2pfc: error:`` line and their exit code; anything else is ``internal
error``, exit 3), the output helpers (``say``, ``warn``, ``emit_json``, coloured PASS/FAIL) and
the option types. Only the :mod:`cad2pfc.cli` package prints and exits.
"""

from __future__ import annotations

import enum
import functools
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

try:  # Ctrl-C while the (slow) imports load is an interrupt like any other: 130, one line
    import typer
    from typer.core import TyperGroup
except KeyboardInterrupt:  # pragma: no cover - timing dependent
    sys.stderr.write("cad2pfc: error: interrupted\n")
    sys.exit(130)

from cad2pfc import __version__
from cad2pfc.errors import Cad2PfcError, printable

try:  # typer >= 0.20 vendors click
    from typer._click.exceptions import ClickException
except ImportError:  # pragma: no cover - older typer uses click itself
    from click.exceptions import ClickException  # type: ignore[no-redef]


class _OneLineUsageErrors(TyperGroup):
    """Usage errors (bad option value, unknown option, missing argument) become one
    ``cad2pfc: error: <command>: <what>`` line and exit code 2, like library errors."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        try:
            rv = super().main(
                args,
                prog_name,
                complete_var,
                standalone_mode=False,
                windows_expand_args=windows_expand_args,
                **extra,
            )
        except ClickException as exc:
            if not standalone_mode:
                raise
            if type(exc).__name__ != "NoArgsIsHelpError":  # help was printed already
                ctx = getattr(exc, "ctx", None)
                sub = " ".join(ctx.command_path.split()[1:]) if ctx is not None else ""
                where = f"{sub}: " if sub else ""
                hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
                msg = " ".join(exc.format_message().split())
                typer.echo(f"cad2pfc: error: {where}{msg}{hint}", err=True)
            sys.exit(exc.exit_code)
        except typer.Abort:
            if not standalone_mode:
                raise
            typer.echo("cad2pfc: error: aborted", err=True)
            sys.exit(1)
        if not standalone_mode:
            return rv
        if rv == 130 and not _INTERRUPT_SHOWN:  # typer turned a Ctrl-C outside a command
            typer.echo("cad2pfc: error: interrupted", err=True)  # into a silent Exit(130)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=_OneLineUsageErrors,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Turn an AutoCAD drawing into a PFC2D command file, and prove it in a built-in DEM.",
)

F = TypeVar("F", bound=Callable[..., Any])


def safe(text: str) -> str:
    """``text`` with control characters (from scripts, drawings, file names) escaped, so a
    message is one line and cannot drive the terminal."""
    return printable(text, limit=None)


_INTERRUPT_SHOWN = False


def _fail(message: str, code: int) -> None:
    global _INTERRUPT_SHOWN
    _INTERRUPT_SHOWN = _INTERRUPT_SHOWN or code == 130
    typer.echo(f"cad2pfc: error: {safe(message)}", err=True)
    raise typer.Exit(code)


def _naming(message: str, subject: Any) -> str:
    """Every message names the drawing (or script) the command was given, not only a settings
    key or a ``.toml`` file: prefixed when the message does not name it already."""
    if subject is None:
        return message
    name = Path(subject).name
    return message if name and name in message else f"{subject}: {message}"


def _interrupted(exc: BaseException) -> bool:
    """A KeyboardInterrupt, an error raised while handling one (numba, importlib), or any error
    after a Ctrl-C that a library swallowed (:func:`cad2pfc.errors.was_interrupted`)."""
    from cad2pfc.errors import was_interrupted

    if was_interrupted():
        return True
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _swallowed_interrupt() -> None:
    """A Ctrl-C that a library caught and dropped (numba compiling a kernel while the signal
    came) still ends the command as interrupted: 130 and one line, never the run's own verdict."""
    from cad2pfc.errors import was_interrupted

    if was_interrupted():
        _fail("interrupted", 130)


def guarded(func: F) -> F:
    """Turn library errors into one stderr line and an exit code."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            rv = func(*args, **kwargs)
        except Cad2PfcError as exc:
            _fail(_naming(str(exc), kwargs.get("drawing") or kwargs.get("script")), exc.exit_code)
        except KeyboardInterrupt:
            _fail("interrupted", 130)
        except (typer.Exit, typer.Abort, SystemExit):
            _swallowed_interrupt()
            raise
        except Exception as exc:  # a bug, not bad input: one line unless debugging
            if _interrupted(exc):
                _fail("interrupted", 130)
            if os.environ.get("CAD2PFC_DEBUG"):
                raise
            _fail(
                f"internal error: {type(exc).__name__}: {exc} (this is a bug in cad2pfc; "
                "set CAD2PFC_DEBUG=1 to see the traceback)",
                3,
            )
        _swallowed_interrupt()
        return rv

    return wrapper  # type: ignore[return-value]


def warn(message: str) -> None:
    typer.echo(f"cad2pfc: warning: {safe(message)}", err=True)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"cad2pfc {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """cad2pfc command-line tool."""


DrawingArg = Annotated[Path, typer.Argument(help="The DXF drawing.")]
ConfigOpt = Annotated[
    Path | None, typer.Option("--config", "-c", help="Settings TOML (default: <drawing>.toml).")
]
UnitsOpt = Annotated[
    str | None, typer.Option("--units", help="Override drawing units (m, mm, ...).")
]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Override packing.seed.")]
FishBudgetOpt = Annotated[
    int | None,
    typer.Option(
        "--fish-budget",
        min=1,
        help="FISH statements allowed in the whole replay (bounds endless "
        "loops; default: 5e8 plus 20 per ball and wall per cycle run, so it grows with the model).",
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result as one JSON document.")]
QuietOpt = Annotated[
    bool, typer.Option("--quiet", "-q", help="Only errors, warnings and the verdict.")
]
VerboseOpt = Annotated[
    bool,
    typer.Option("--verbose", "-v", help="More detail (replay: every line the script printed)."),
]


class Dialect(enum.StrEnum):
    """The script dialects: classic PFC2D 3.x/4.0 (.dat), PFC 6/7/9 (.p2dat), LAMMPS deck."""

    pfc4 = "pfc4"
    pfc7 = "pfc7"
    lammps = "lammps"


DialectOpt = Annotated[
    Dialect,
    typer.Option(
        "--dialect",
        "-d",
        help="pfc4 (PFC2D 3.x/4.0 .dat), "
        "pfc7 (PFC 6/7/9 .p2dat) or lammps (in.<stem> + "
        "<stem>.data; build only).",
    ),
]
ECHO_LINES = 10  # replay echoes the script's printed lines when there are at most this many
HELP_FAIL = "see 'When verification fails' in the README for which setting to change"


def default_out(path: Path, command: str) -> Path:
    """The one rule for default output folders: ``<input stem>-<command>`` in the current
    directory."""
    return Path(f"{Path(path).stem}-{command}")


def say(message: str, quiet: bool = False) -> None:
    if not quiet:
        typer.echo(message)


def emit_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, default=str))


def summary_line(line: str) -> str:
    """A report summary line with PASS/FAIL coloured when stdout is a terminal."""
    if not sys.stdout.isatty():
        return line
    word = line.split()[0] if line.split() else ""
    if word in ("PASS", "FAIL"):
        return (
            typer.style(word, fg="green" if word == "PASS" else "red", bold=True)
            + line[len(word) :]
        )
    if line.startswith("overall:"):
        return typer.style(line, fg="green" if "PASS" in line else "red", bold=True)
    return line


RanksOpt = Annotated[
    int,
    typer.Option(
        "--ranks",
        min=1,
        help="LAMMPS decks (-d lammps): MPI ranks when validate runs LAMMPS (K > 1: "
        "mpirun -np K lmp -in in.<stem>); dumps newer than the deck are read as they are.",
    ),
]
ThreadsOpt = Annotated[
    int,
    typer.Option(
        "--threads",
        min=1,
        help="Engine threads for the replay (1: the bit-reproducible serial "
        "kernel; 2 on a 2-core machine: about twice as fast from ~20,000 balls up).",
    ),
]
