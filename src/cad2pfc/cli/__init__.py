"""Command-line interface (typer). The only package that prints and exits.

Each command is a thin wrapper over public pipeline functions. Library errors
(:class:`cad2pfc.errors.Cad2PfcError`) become one line on stderr and the error's exit code
(2 for bad input, 1 for a failed validation); no traceback is ever shown for them. Any other
exception is a bug: one ``internal error`` line and exit code 3 (``CAD2PFC_DEBUG=1`` re-raises).

Conventions shared by every command: ``--json`` prints one JSON document on stdout instead of
the text summary; ``-q/--quiet`` prints only errors, warnings and the verdict; ``-v/--verbose``
adds detail (the script's printed lines for ``replay``); ``--dialect`` is a choice of
``pfc4``/``pfc7``; PASS/FAIL are coloured when stdout is a terminal. The default output folder is
ONE rule: ``<input stem>-<command>`` in the current directory (``slope-build``, ``slope-replay``,
``slope-validate``, ``slope-calibrate``); ``-o/--out`` names another.

Modules: ``_common`` (the app, the error guard, output helpers, option types), ``_inspect_build``
(inspect, build --verify --tune), ``_replay`` (replay, validate), ``_calibrate`` (calibrate).
"""

from __future__ import annotations

import sys

import typer

# the commands register in this order, which is the order --help lists them
from cad2pfc.cli import _inspect_build  # noqa: F401

# isort: split
from cad2pfc.cli import _replay  # noqa: F401

# isort: split
from cad2pfc.cli import _calibrate  # noqa: F401
from cad2pfc.cli._common import app

__all__ = ["app", "main"]


def main() -> None:
    """Console-script entry point."""
    try:
        app(prog_name="cad2pfc")
    except KeyboardInterrupt:  # outside a command (while parsing the options)
        typer.echo("cad2pfc: error: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
