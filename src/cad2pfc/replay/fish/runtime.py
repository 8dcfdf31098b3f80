"""FISH interpreter used by the replay of both dialects (classic PFC2D 4.0 and PFC 6/7/9).

Interface (fixed; ``cad2pfc.replay`` command layer codes against it)
--------------------------------------------------------------------
```python
@dataclass(frozen=True)
class SourceLine: file: str; line: int; text: str      # one physical line, for messages

class FishHost(Protocol):                      # fish/protocols.py; implemented by the command layer
    def has_intrinsic(self, name: str) -> bool   # lower-cased: "b_x", "ball.pos.x", "ball_head"
    def intrinsic(self, name: str, args: list) -> Any   # b_x(bp), ball.pos.x(bp), ball_head, time
    def assign_intrinsic(self, name: str, args: list, value: Any) -> None  # w_xvel(wp) = v
    def command(self, text: str, where: SourceLine) -> None  # one line of command ... end_command
    def out(self, text: str) -> None                      # out('...') / io.out(...)

class FishRuntime:
    def __init__(self, host: FishHost, dialect: str | FishGrammar, limits: FishLimits,
                 fast: FastHooks | None = None)  # grammar.py; fast: the optional fast paths
    def define(self, lines: list[SourceLine]) -> list[str]  # whole def/fish define block incl. end
    def is_function(self, name) -> bool
    def call(self, name, args=(), where=None) -> Any
    def get(self, name) -> Any; def set(self, name, value); def has(self, name) -> bool
    def eval_expr(self, text: str, where: SourceLine) -> Any   # PFC 7 inline [ ... ] and @name
    while_stepping: list[str]   # functions that declared while_stepping / whilestepping
    steps_used: int             # FISH statements charged so far (all calls)
```
Extras for the command layer: ``exec_fragment(text, where)`` runs inline statements
(``[x = 5]`` on its own line); ``substitute(text, where)`` does PFC 7 inline-FISH substitution on a
command line (``[expr]`` evaluated, ``@name`` of a variable replaced by its value, ``@name`` of a
function left in place for the command that names it, e.g. ``fish callback add @servo``;
``@f(a, b)`` calls ``f``; names are global symbols, except that ``@name`` on a line of a
``command`` block names the enclosing function's local ``name`` when it has one: real PFC 7
scripts do that, e.g. SALTYf1SH/twin_pfc_sim@e760654 fenceng-new.dat:44-48 ``local layerName =
string(i)`` / ``command`` / ``ball group @layerName slot 'layer' range ...``, and
kchiama/DEM_PFC2D_Biaxial_Stress_Test@2a18584 (a published PFC 7 study) likewise, also in
``[ ]``: numeric locals are put in by value); ``format_value(v)`` gives the text a value takes
on a command line;
``seed(n)`` re-seeds ``urand``/``grand``; ``FishLimits.auto_create`` mirrors
``fish automatic-create``.

Command blocks
--------------
``command`` ... ``end_command`` lines are handed to ``host.command`` one logical line at a time
(continuations joined, blank and comment-only lines dropped):
* pfc7: after :meth:`FishRuntime.substitute` (``[ ]`` and ``@``), which PFC does lexically.
* pfc4: unchanged. In classic PFC a bare FISH name is taken as a value by the *command parser*
  where the command expects a number (``ini rad mul mult1``), and a keyword that happens to
  share a FISH name (``x``, ``y``, ``rad``) or ``set sssreg -1e5`` must stay a word, so only a
  keyword-aware parser can substitute correctly. The host does it exactly as for top-level
  lines, using :meth:`has` / :meth:`get`.

Symbols
-------
FISH names are case-insensitive (lower-cased). A name mentioned in a compiled function is a
global symbol from then on, value 0 until assigned (PFC's default automatic creation), so
:meth:`has` is true for it. :meth:`get` of a function runs it and returns its value (as a
command line referencing a function does). Functions: assigning to the function's own name
sets its return value; ``exit``/``return`` leave it; the value persists between calls.

Errors
------
Syntax: :class:`ScriptError` ``FILE:LINE:COL: <what>``. Run time: :class:`ReplayError`
``FILE:LINE: in FISH function 'servo': division by zero``. Errors raised by ``host.command`` pass
through unchanged (the host names its own line); errors from intrinsics get the FISH location.

Limits (:class:`FishLimits`, all user-raisable)
-----------------------------------------------
``max_statements`` for the whole run: every statement of every call from the host counts
against one total (loop iterations charge their body's statement count; calls the host makes while
running a command inside FISH count too), so splitting an endless loop over many calls does not
escape it; the replay raises the total as the model cycles when the budget is automatic
(:mod:`cad2pfc.replay.cycling`),
``max_call_depth`` (FISH calling FISH), ``max_array_size`` (elements of one array or map),
``max_array_total`` (live elements of all arrays and maps), ``max_string_chars`` (characters one
call may build with string ``+``; one string is at most ``fish_ops.MAX_STRING`` characters).

Semantics chosen where dialects differ are documented in ``fish_ops`` (arithmetic) and
``fish_parser`` (grammar). Indexed loops ``loop i (a, b[, s])`` test at the end, so the body
runs at least once (PFC 7 manual "Loop Constructions"; assumed for classic).

Speed: variables are cells bound at compile time and operators on variables/constants are fused
into single closures (``fish_exprs``); host intrinsics are resolved once per name when compiling
(:meth:`FishRuntime.reader` / :meth:`writer` through the optional ``fast.bound`` hooks
``bind_intrinsic`` / ``bind_assign``, and ``bind_intrinsic1`` / ``bind_assign1`` for one-argument
calls without an argument list; the hooks are named protocols in :mod:`.protocols`); blocks
whose statements cannot signal skip the per-statement signal test; the
servo's indexed loop and ``c2p_ratio``'s sums over the ball/contact lists also run as numpy
when the host offers it (``fish_vector``, ``fish_chain``: bit-identical, or not used). The
benchmark in ``tests/test_fish_speed.py`` (not vector-shaped: ``tot`` is loop-carried) runs in
~110-125 us per call on one core, ~3x the same loop in plain Python. :meth:`call` from the
command layer calls ``fast.bound.fish_entered`` so the host's caches start fresh.
"""

from __future__ import annotations

import random
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cad2pfc.errors import Cad2PfcError, ReplayError, ScriptError
from cad2pfc.replay.fish.builtins import (
    BUILTIN_CONSTANTS,
    OUTPUT_FUNCTIONS,
    FishArray,
    FishError,
    MemoryPool,
    builtin_functions,
    fish_str,
)
from cad2pfc.replay.fish.closures import UNSET
from cad2pfc.replay.fish.compile_loops import fish_where
from cad2pfc.replay.fish.compiler import (
    Budget,
    Compiler,
    FishFunction,
    Symbol,
    locate,
)
from cad2pfc.replay.fish.grammar import FishGrammar, fish_grammar
from cad2pfc.replay.fish.lexer import SourceLine
from cad2pfc.replay.fish.nodes import Assign, Const, Name
from cad2pfc.replay.fish.parser import parse_expression, parse_fragment, parse_function
from cad2pfc.replay.fish.protocols import FastHooks, FishHost

__all__ = ["SourceLine", "FishHost", "FishLimits", "FishRuntime"]


@dataclass(frozen=True)
class FishLimits:
    max_statements: int = 20_000_000  # the whole run (all calls); ~3 s of FISH
    max_call_depth: int = 40  # FISH function calling FISH function
    max_array_size: int = 5_000_000  # elements of one array / entries of one map
    max_array_total: int = 20_000_000  # live elements of all arrays and maps together
    max_string_chars: int = 50_000_000  # characters built by string '+' in one call
    auto_create: bool = True  # PFC default; False: reading an unassigned global fails


_CACHE_MAX = 512


class FishRuntime:
    """Compiles and runs FISH for one replay (see module docstring)."""

    def __init__(
        self,
        host: FishHost,
        dialect: str | FishGrammar,
        limits: FishLimits | None = None,
        fast: FastHooks | None = None,
    ) -> None:
        self.host, self.grammar = host, fish_grammar(dialect)
        self.fast = fast or FastHooks()  # optional fast paths (fish/protocols.py)
        bound = self.fast.bound
        self.limits = limits or FishLimits()
        self.symbols: dict[str, Symbol] = {}
        self.functions: dict[str, FishFunction] = {}
        self.definitions: dict[str, tuple[SourceLine, ...]] = {}  # source of each function
        self.while_stepping: list[str] = []
        self.budget = Budget(self.limits.max_statements)
        # whole-loop numpy forms (fish/fast): loops run vectorised, refused, failed
        self.fast_stats = {"vector": 0, "chain": 0, "refused": 0, "failed": 0}
        self.depth = 0
        self.rng = random.Random(0)
        self.pool = MemoryPool(self.limits.max_array_total)
        self.builtins = builtin_functions(
            self.limits.max_array_size, self.grammar, self.rng, self.pool
        )
        self._intrinsic_cache: dict[str, bool] = {}
        self._readers: dict[str, Any] = {}
        self._entered = bound.fish_entered if bound is not None else None
        self._writers: dict[str, Any] = {}
        self._expr_cache: dict[tuple, Any] = {}

    def seed(self, value: int) -> None:
        """Re-seed ``urand``/``grand`` (for ``set random n`` / ``model random n``)."""
        self.rng.seed(value)

    # ----------------------------------------------------------------------------- symbols
    def symbol(self, name: str) -> Symbol:
        s = self.symbols.get(name)
        if s is None:
            s = Symbol(name, 0 if self.limits.auto_create else UNSET)
            self.symbols[name] = s
        return s

    def is_intrinsic(self, name: str) -> bool:
        r = self._intrinsic_cache.get(name)
        if r is None:
            r = bool(self.host.has_intrinsic(name))
            self._intrinsic_cache[name] = r
        return r

    def reader(self, name: str) -> Any:
        """``f(args)`` reading intrinsic ``name``, resolved once (``host.bind_intrinsic``)."""
        f = self._readers.get(name)
        if f is None:
            bound = self.fast.bound
            f = bound.bind_intrinsic(name) if bound is not None else None
            if f is None:
                hi = self.host.intrinsic

                def f(args: list, _n: str = name) -> Any:
                    return hi(_n, args)

            self._readers[name] = f
        return f

    def _fast_form(self, cache: dict, key: str, bind: Callable[[Any], Any]) -> Any:
        """``bind(host's bound intrinsics)``, resolved once and kept under ``key``; None when
        the host has no fast form."""
        if key not in cache:
            bound = self.fast.bound
            cache[key] = bind(bound) if bound is not None else None
        return cache[key]

    def reader1(self, name: str) -> Any:
        """``f(p)`` for a one-argument read of ``name`` (``bind_intrinsic1``), or None."""
        return self._fast_form(self._readers, "1:" + name, lambda b: b.bind_intrinsic1(name))

    def reader0(self, name: str) -> Any:
        """``f()`` reading ``name`` without arguments (``bind_intrinsic0``), or None."""
        return self._fast_form(self._readers, "0:" + name, lambda b: b.bind_intrinsic0(name))

    def writer1(self, name: str) -> Any:
        """``f(p, value)`` for a one-argument write of ``name`` (``bind_assign1``), or None."""
        return self._fast_form(self._writers, "1:" + name, lambda b: b.bind_assign1(name))

    def writer(self, name: str) -> Any:
        """``f(args, value)`` assigning intrinsic ``name``, resolved once (``host.bind_assign``)."""
        f = self._writers.get(name)
        if f is None:
            bound = self.fast.bound
            f = bound.bind_assign(name) if bound is not None else None
            if f is None:
                ha = self.host.assign_intrinsic

                def f(args: list, value: Any, _n: str = name) -> None:
                    ha(_n, args, value)

            self._writers[name] = f
        return f

    def is_function(self, name: str) -> bool:
        return name.lower() in self.functions

    def has(self, name: str) -> bool:
        s = self.symbols.get(name.lower())
        return s is not None and (s.func is not None or s.value is not UNSET)

    def get(self, name: str) -> Any:
        key = name.lower()
        s = self.symbols.get(key)
        if s is None or (s.func is None and s.value is UNSET):
            raise ReplayError(f"undefined FISH symbol '{name}'")
        if s.func is not None:
            return self.call(key)
        return s.value

    def set(self, name: str, value: Any) -> None:
        key = name.lower()
        if key in BUILTIN_CONSTANTS or key in self.builtins:
            raise ReplayError(f"cannot assign to built-in FISH name '{name}'")
        self.symbol(key).value = value

    @property
    def steps_used(self) -> int:
        return self.budget.n

    # ----------------------------------------------------------------------------- define
    def define(self, lines: list[SourceLine]) -> list[str]:
        if not lines:
            raise ScriptError("empty FISH definition")
        defn = parse_function(lines, self.grammar)
        name = defn.name
        if (
            name in BUILTIN_CONSTANTS
            or name in self.builtins
            or name in OUTPUT_FUNCTIONS
            or self.is_intrinsic(name)
        ):
            raise ScriptError(
                f"'{name}' is a built-in FISH name and cannot be a function name",
                where=defn.src.at(1),
            )
        sym = self.symbol(name)
        if sym.value.__class__ is FishArray:
            raise ScriptError(f"'{name}' is already an array", where=defn.src.at(1))
        func = FishFunction(defn, sym)
        func.body = Compiler(self, defn, func).compile_function()
        old_func = sym.func
        sym.func = func
        if sym.value is UNSET:
            sym.value = 0
        self.functions[name] = func
        self.definitions[name] = tuple(lines)
        if name in self.while_stepping and not defn.while_stepping:
            self.while_stepping.remove(name)
        if defn.while_stepping and name not in self.while_stepping:
            self.while_stepping.append(name)
        if old_func is None and sym.read_as_var:
            self._recompile_all()  # earlier code read this name as a variable: now it is a call
        return [name]

    def export_state(self) -> tuple[list[tuple[SourceLine, ...]], dict[str, Any]]:
        """The global FISH state a model save holds: each function's source lines (definition
        order) and every global variable's value (functions' last values excluded)."""
        values = {
            n: s.value for n, s in self.symbols.items() if s.func is None and s.value is not UNSET
        }
        return list(self.definitions.values()), values

    def import_state(self, definitions: list[list[SourceLine]], values: dict[str, Any]) -> None:
        """Replace all global FISH data by a saved state (``model restore``): symbols, functions
        and ``while_stepping`` registrations are cleared, the saved functions are compiled again
        and the saved variables set."""
        self.symbols.clear()
        self.functions.clear()
        self.definitions.clear()
        self.while_stepping.clear()
        self._expr_cache.clear()
        self._readers.clear()
        self._writers.clear()
        for lines in definitions:
            self.define(list(lines))
        for name, v in values.items():
            self.symbol(name).value = v

    def _recompile_all(self) -> None:
        self._expr_cache.clear()
        for f in list(self.functions.values()):
            f.body = Compiler(self, f.defn, f).compile_function()

    def try_create_array(self, sym: Symbol, dims: tuple) -> None:
        """Create a declared array at compile time when its sizes are known then (classic)."""
        vals: list[Any] = []
        for d in dims:
            if isinstance(d, Const):
                vals.append(d.value)
            elif isinstance(d, Name) and d.name in self.symbols:
                vals.append(self.symbols[d.name].value)
            else:
                return
        if all(v.__class__ is int and v >= 1 for v in vals):
            cur = sym.value
            if not (cur.__class__ is FishArray and cur.dims == tuple(vals)):
                try:
                    sym.value = FishArray(
                        sym.name, tuple(vals), self.limits.max_array_size, self.pool
                    )
                except FishError:
                    return  # reported when the declaration runs

    # ----------------------------------------------------------------------------- calls
    def invoke(self, f: FishFunction, args: tuple) -> Any:
        if len(args) != len(f.params):
            raise FishError(
                f"FISH function '{f.name}' takes {len(f.params)} argument(s), got {len(args)}"
            )
        if self.depth >= self.limits.max_call_depth:
            raise FishError(
                f"FISH calls nested deeper than {self.limits.max_call_depth} "
                f"(calling '{f.name}'; raise the FISH call-depth limit)"
            )
        b = self.budget
        b.n += f.count
        if b.n > b.limit:
            self.budget_exceeded()
        cells = f.cells
        saved = [c.value for c in cells] if f.active else None
        if cells:
            for c in cells:
                c.value = 0
            for c, a in zip(cells, args, strict=False):
                c.value = a
        was_active = f.active
        f.active = True
        self.depth += 1
        try:
            f.body()
        finally:
            self.depth -= 1
            f.active = was_active
            if saved is not None:
                for c, v in zip(cells, saved, strict=True):
                    c.value = v
        return f.sym.value

    def budget_exceeded(self) -> None:
        raise FishError(
            f"FISH statement budget of {self.budget.limit} statements for the run "
            "exceeded (endless loop? raise it with --fish-budget)"
        )

    def _enter(self) -> tuple[int, int]:
        b = self.budget
        saved = (b.chars, b.chars_limit)
        b.chars, b.chars_limit = 0, self.limits.max_string_chars
        return saved

    def _leave(self, saved: tuple[int, int]) -> None:
        self.budget.chars, self.budget.chars_limit = saved

    def call(self, name: str, args: tuple = (), where: SourceLine | None = None) -> Any:
        key = name.lower()
        f = self.functions.get(key)
        if f is None:
            raise ReplayError(
                f"'{name}' is not a FISH function", where=where.at() if where else None
            )
        saved = self._enter()
        if self.depth == 0 and self._entered is not None:
            self._entered()  # host caches are valid only while FISH runs
        try:
            return self.invoke(f, tuple(args))
        except Exception as e:
            err = locate(e, where or f.src, f.name)
            if err is e:
                raise
            raise err from e
        finally:
            self._leave(saved)

    # ----------------------------------------------------------------------------- inline FISH
    def _compiled_expr(self, text: str, where: SourceLine, col: int, stmt: bool) -> Any:
        key = (text, stmt, where.file, where.line, col)
        hit = self._expr_cache.get(key)
        if hit is not None:
            return hit
        comp = Compiler(self, None, None)
        if stmt:
            body = parse_fragment(where, text, col, self.grammar)
            compiled: Any = (comp.block(body), body[-1] if body else None)
        else:
            compiled = comp.expr(parse_expression(where, text, col, self.grammar))
        if len(self._expr_cache) >= _CACHE_MAX:
            self._expr_cache.clear()
        self._expr_cache[key] = compiled
        return compiled

    def _run_inline(self, fn: Any, where: SourceLine) -> Any:
        saved = self._enter()
        if self.depth == 0 and self._entered is not None:
            self._entered()
        try:
            return fn()
        except Exception as e:
            err = locate(e, where, None)
            if err is e:
                raise
            raise err from e
        finally:
            self._leave(saved)

    def eval_expr(self, text: str, where: SourceLine, col: int = 1) -> Any:
        """Value of the FISH expression ``text`` (found at column ``col`` of ``where``)."""
        ev = self._compiled_expr(text, where, col, stmt=False)
        return self._run_inline(ev, where)

    def run_inline_line(
        self, text: str, where: SourceLine, col: int = 1, parse_only: bool = False
    ) -> None:
        """An inline-FISH line on its own (``[x = 1e-3]``, ``[global a = 7]``, ``[f]``): FISH
        statements; a bare expression (``[f(1) + 2]``) that is not a statement line is evaluated.
        ``parse_only``: parse, run nothing (the executor's ``--check``); ScriptError with the
        column on a syntax error."""
        try:
            parse_fragment(where, text, col, self.grammar)
            stmt = True
        except ScriptError:
            try:
                parse_expression(where, text, col, self.grammar)
            except ScriptError:
                pass
            else:
                if not parse_only:
                    self.eval_expr(text, where, col)
                return
            raise
        if stmt and not parse_only:
            self.exec_fragment(text, where, col)

    def exec_fragment(self, text: str, where: SourceLine, col: int = 1) -> Any:
        """Run inline FISH statements (``x = 5``); returns the last assigned/evaluated value."""
        run, last = self._compiled_expr(text, where, col, stmt=True)
        self._run_inline(run, where)
        if isinstance(last, Assign) and isinstance(last.target, Name):
            name = last.target.name
            return self.get(name) if self.has(name) else None
        return None

    # ----------------------------------------------------------------------------- commands
    def format_value(self, v: Any) -> str:
        """Text of a value on a command line (floats round-trip exactly)."""
        return fish_str(v)

    _AT = re.compile(r"@([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)")

    def substitute(self, text: str, where: SourceLine, local: dict | None = None) -> str:
        """PFC 7 inline substitution on a command line (see module docstring); ``local``: the
        enclosing function's local cells, which ``@name`` in its command block may name."""
        out: list[str] = []
        i, n = 0, len(text)
        quote = ""
        while i < n:
            ch = text[i]
            if quote:
                out.append(ch)
                if ch == quote:
                    quote = ""
                i += 1
                continue
            if ch in "'\"":
                quote = ch
                out.append(ch)
                i += 1
                continue
            if ch == ";":
                out.append(text[i:])
                break
            if ch == "[":
                j, depth = i + 1, 1
                q = ""
                while j < n and depth:
                    c = text[j]
                    if q:
                        q = "" if c == q else q
                    elif c in "'\"":
                        q = c
                    elif c == "[":
                        depth += 1
                    elif c == "]":
                        depth -= 1
                    j += 1
                if depth:
                    raise ScriptError("'[' without ']'", where=where.at(i + 1))
                expr = text[i + 1 : j - 1]
                if local:
                    expr = _with_locals(expr, local)
                out.append(self.format_value(self.eval_expr(expr, where, i + 2)))
                i = j
                continue
            if ch == "@":
                m = self._AT.match(text, i)
                if m is None:
                    raise ScriptError("'@' without a name", where=where.at(i + 1))
                name = m.group(1).lower()
                j = m.end()
                if j < n and text[j] == "(":
                    k, depth = j + 1, 1
                    while k < n and depth:
                        depth += {"(": 1, ")": -1}.get(text[k], 0)
                        k += 1
                    out.append(self.format_value(self.eval_expr(text[i + 1 : k], where, i + 2)))
                    i = k
                    continue
                s = self.symbols.get(name)
                if local is not None and name in local:
                    out.append(self.format_value(local[name].value))
                elif s is not None and s.func is None and s.value is not UNSET:
                    out.append(self.format_value(s.value))
                elif s is None and name in BUILTIN_CONSTANTS:
                    out.append(self.format_value(BUILTIN_CONSTANTS[name]))
                else:
                    out.append(m.group(0))  # a function (or unknown): the command resolves it
                i = j
                continue
            out.append(ch)
            i += 1
        return "".join(out)

    def run_command(
        self, text: str, src: SourceLine, fname: str | None, local: dict | None = None
    ) -> None:
        """One line of a ``command`` block (called by compiled code); ``local``: the function's
        local cells (``@local`` in a command block: see the module docstring)."""
        if self.grammar.substitutes_commands:
            try:
                text = self.substitute(text, src, local)
            except Cad2PfcError as e:
                if (e.where is not None and e.where.settled) or isinstance(e, ScriptError):
                    raise
                raise ReplayError(str(e), where=fish_where(src, fname)) from e
        try:
            self.host.command(text, src)
        except Cad2PfcError as e:
            if e.where is None or e.where.settled:
                raise
            raise e.at(e.where.settle()) from e  # the command line is the place, kept as it is


_NAME = re.compile(r"(?<![\w.@])([A-Za-z_][\w]*)(?![\w(.])")


def _with_locals(expr: str, local: dict) -> str:
    """``[expr]`` in a command block: the enclosing function's numeric locals put in by value
    (kchiama/DEM_PFC2D_Biaxial_Stress_Test@2a18584 fish_functions.p2fis:107-122 ``local
    modified_y_min = ...`` / ``command`` / ``ball distribute ... box [modified_x_min] ...``)."""

    def put(m: re.Match[str]) -> str:
        cell = local.get(m.group(1).lower())
        v = None if cell is None else cell.value
        if v is None or v.__class__ not in (int, float):
            return m.group(0)
        return repr(v) if v >= 0 else f"({v!r})"

    return _NAME.sub(put, expr)
