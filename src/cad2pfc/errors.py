"""Typed errors raised by the library; only :mod:`cad2pfc.cli` turns them into messages and exit
codes.

Every error carries a one-line, user-facing message that names the file, the entity (handle and
layer), the settings key or the script line concerned, and what is wrong.

A script error's place is a field, not text: ``err.where`` (a :class:`Where`: file, line, column,
FISH function) and ``err.message`` (what is wrong). :func:`format_error` is the one formatter of
the ``FILE:LINE[:COL][: in FISH function 'f']: message`` line; ``str(err)`` is that line.
``err.partial`` is what a replay reached before it failed (a ``ReplayResult``), given when the
error is made (:meth:`Cad2PfcError.with_partial`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any


@dataclass(frozen=True)
class Where:
    """The place in a script an error is about.

    ``line`` None: the file as a whole; ``column`` 0: the whole line (columns are 1-based).
    ``fish``: the place is FISH code, ``function`` its FISH function (None: inline FISH).
    ``exact``: the place is the precise one (implied by ``fish``): the FISH layer does not move it
    to the FISH line that led there (an error of a command run from a ``command`` block).
    """

    file: str
    line: int | None = None
    column: int = 0
    function: str | None = None
    fish: bool = False
    exact: bool = False

    def __str__(self) -> str:
        text = self.file
        if self.line is not None:
            text += f":{self.line}"
            if self.column:
                text += f":{self.column}"
        if self.fish:
            text += f": in FISH function '{self.function}'" if self.function else ": in inline FISH"
        return text

    @property
    def settled(self) -> bool:
        """True when no outer layer may move the place (FISH code, or marked exact)."""
        return self.fish or self.exact

    def settle(self) -> Where:
        return replace(self, exact=True)


def printable(text: object, limit: int | None = 200) -> str:
    """``text`` with control characters escaped (``\\n``, ``\\x1b`` ...) and, unless ``limit`` is
    None, cut to ``limit`` characters: text from a drawing, script or file name is safe to print
    as one line that cannot drive the terminal."""
    out = str(text)
    if not out.isprintable():
        out = "".join(ch if ch.isprintable() else ascii(ch)[1:-1] for ch in out)
    return out if limit is None or len(out) <= limit else out[:limit] + "..."


def format_error(message: str, where: Where | None) -> str:
    """THE ``FILE:LINE[:COL][: in FISH ...]: message`` line (only the message without a place)."""
    return message if where is None else f"{where}: {message}"


class Cad2PfcError(Exception):
    """Base class. ``str(err)`` is the one line the CLI prints (:func:`format_error`)."""

    exit_code = 2

    def __init__(self, message: str = "", where: Where | None = None, partial: Any = None) -> None:
        super().__init__(message)
        self.message = message
        self.where = where
        self.partial = partial  # a ReplayResult: what the replay reached before this error

    def __str__(self) -> str:
        return format_error(self.message, self.where)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.message, self.where))

    def at(self, where: Where | None) -> Cad2PfcError:
        """The same error (same type and message) at another place."""
        return type(self)(self.message, where, self.partial)

    def with_message(self, message: str) -> Cad2PfcError:
        return type(self)(message, self.where, self.partial)

    def with_partial(self, partial: Any) -> Cad2PfcError:
        return type(self)(self.message, self.where, partial)


class ConfigError(Cad2PfcError):
    """A settings file or option is unreadable, has an unknown key or an out-of-range value."""


class DrawingError(Cad2PfcError):
    """The DXF file is missing, unreadable, or lacks what the DXF contract requires."""


class GeometryError(Cad2PfcError):
    """An outline is invalid: self-intersecting, degenerate, outside the model, non-finite."""


class PlanError(Cad2PfcError):
    """The packing request is impossible (porosity, radii, region too small, ...)."""


class RenderError(Cad2PfcError):
    """A template failed to render (missing value, bad template directory)."""


class ScriptError(Cad2PfcError):
    """A PFC script has a syntax error or uses something the replay does not support."""


class ReplayError(Cad2PfcError):
    """Executing a script failed at run time (FISH error, blow-up, limit reached)."""


class ValidationFailed(Cad2PfcError):
    """Raised only to signal that a report has failing criteria (exit code 1)."""

    exit_code = 1


def after_interrupt(signum: int, frame: object) -> None:
    """SIGINT handler left in place after the first Ctrl-C (see :mod:`cad2pfc.__main__`): a
    second Ctrl-C interrupts again; its presence in the signal table records that one came."""
    raise KeyboardInterrupt


def was_interrupted() -> bool:
    """True once a Ctrl-C reached the process through :mod:`cad2pfc.__main__`'s handler."""
    import signal

    return signal.getsignal(signal.SIGINT) is after_interrupt
