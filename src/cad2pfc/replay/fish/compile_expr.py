"""Expression half of the FISH compiler (mixed into :class:`fish_compile.Compiler`).

Expressions compile to zero-argument closures built by :mod:`fish_exprs`; an operand that is a
variable or a constant is passed as its cell (leaf fusion), and an assignment's right-hand side is
compiled with the target cell so the whole statement is one closure call (``store``).
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cad2pfc.errors import ScriptError
from cad2pfc.replay.fish import closures as fx
from cad2pfc.replay.fish import ops
from cad2pfc.replay.fish.builtins import (
    BUILTIN_CONSTANTS,
    OUTPUT_FUNCTIONS,
    FishArray,
    FishError,
    fish_str,
)
from cad2pfc.replay.fish.closures import UNSET, Cell
from cad2pfc.replay.fish.nodes import BinOp, Call, Const, Name, Unary

if TYPE_CHECKING:
    from cad2pfc.replay.fish.runtime import FishRuntime

_CMP = {
    "=": operator.eq,
    "#": operator.ne,
    "<": operator.lt,
    ">": operator.gt,
    "<=": operator.le,
    ">=": operator.ge,
}


class ExprCompiler:
    rt: FishRuntime
    locals: dict[str, Cell]
    fname: str | None
    fsym: Any
    host: Any
    builtins: dict

    def err(self, src, col: int, what: str) -> ScriptError:
        return ScriptError(f"{what}", where=src.at(col))

    def leaf(self, e: object) -> Cell | None:
        """The cell an expression reads, if it is a plain variable or constant."""
        if isinstance(e, Const):
            return Cell(e.value)
        if isinstance(e, Name):
            n = e.name
            if n in self.locals:
                return self.locals[n]
            if self.fsym is not None and n == self.fname:
                return self.fsym
            if n in BUILTIN_CONSTANTS:
                return Cell(BUILTIN_CONSTANTS[n])
            if n in self.builtins or n in OUTPUT_FUNCTIONS or self.rt.is_intrinsic(n):
                return None
            if not self.rt.limits.auto_create:
                return None
            sym = self.rt.symbol(n)
            if sym.func is not None:
                return None
            sym.read_as_var = True
            return sym
        return None

    def operand(self, e: object) -> tuple[Cell | None, Callable | None]:
        c = self.leaf(e)
        return (c, None) if c is not None else (None, self.expr(e))

    # ----------------------------------------------------------------------------- expressions
    def expr(self, e: object) -> Callable:
        c = self.leaf(e)
        if c is not None:
            return fx.leaf_reader(c)
        return getattr(self, "ex_" + type(e).__name__)(e)

    def store(self, e: object, t: Cell) -> Callable:
        """A statement closure computing ``e`` into ``t`` (fused into one call where possible)."""
        if isinstance(e, (BinOp, Unary, Call)):
            f = getattr(self, "ex_" + type(e).__name__)(e, t)
            if f is not None:
                return f
        g = self.expr(e)

        def set_vx():
            t.value = g()

        return set_vx

    def ex_Name(self, e: Name) -> Callable:
        name = e.name
        if name in self.builtins and self.builtins[name][1] == 0:
            fn0 = self.builtins[name][0]
            return lambda: fn0()
        if name in self.builtins or name in OUTPUT_FUNCTIONS:
            raise self.err(e.src, e.col, f"built-in function '{name}' needs its arguments in ( )")
        if self.rt.is_intrinsic(name):
            rd0 = self.rt.reader0(name)
            if rd0 is not None:
                return rd0  # type: ignore[no-any-return]
            rd = self.rt.reader(name)
            return lambda: rd([])
        sym = self.rt.symbol(name)
        if sym.func is not None:
            invoke = self.rt.invoke
            return lambda: invoke(sym.func, ())  # type: ignore[arg-type]  # read when called
        sym.read_as_var = True

        def read_strict():  # only reached with auto_create off
            v = sym.value
            if v is UNSET:
                raise FishError(f"undefined variable '{name}'")
            return v

        return read_strict

    def ex_Call(self, e: Call, t: Cell | None = None) -> Callable | None:
        name = e.name
        n = len(e.args)
        if name not in self.locals:
            if name in OUTPUT_FUNCTIONS:
                if t is not None:
                    return None
                if n != 1:
                    raise self.err(e.src, e.col, f"'{name}' takes 1 argument")
                a0 = self.expr(e.args[0])
                out = self.host.out

                def do_out():
                    out(fish_str(a0()))
                    return 0

                return do_out
            if name in self.builtins:
                fn, lo, hi = self.builtins[name]
                if not lo <= n <= hi:
                    rng = f"{lo}" + (f" to {hi}" if hi != lo else "")
                    raise self.err(e.src, e.col, f"'{name}' takes {rng} argument(s), got {n}")
                return self._builtin_call(name, fn, e.args, t)
            if name in BUILTIN_CONSTANTS:
                raise self.err(e.src, e.col, f"'{name}' is a constant, not a function")
            if self.rt.is_intrinsic(name):
                parts = [self.operand(a) for a in e.args]
                rd1 = self.rt.reader1(name) if n == 1 else None
                if rd1 is not None:
                    return fx.make_host_call1(rd1, parts[0][0], parts[0][1], t)
                return fx.make_host_call(
                    self.rt.reader(name), [c for c, _ in parts], [f for _, f in parts], t
                )
        holder = self.locals.get(name)
        sym = None
        if holder is None:
            sym = holder = self.rt.symbol(name)
        invoke = self.rt.invoke
        not_arr = not_array
        if n == 1:
            c0, f0 = self.operand(e.args[0])
            a0 = f0 or fx.leaf_reader(c0)  # type: ignore[arg-type]
            if c0 is not None:

                def index1_v():  # a(i): the servo's hot path
                    arr = holder.value
                    if arr.__class__ is FishArray:
                        i = c0.value
                        if i.__class__ is int and 0 < i <= arr.n1:
                            r = arr.data[i - 1]
                        else:
                            r = arr.get1(i)
                    elif sym is not None and sym.func is not None:
                        r = invoke(sym.func, (c0.value,))
                    else:
                        r = not_arr(name, arr)
                    if t is None:
                        return r
                    t.value = r

                return index1_v

            def index1():
                arr = holder.value
                if arr.__class__ is FishArray:
                    r = arr.get1(a0())
                elif sym is not None and sym.func is not None:
                    r = invoke(sym.func, (a0(),))
                else:
                    r = not_arr(name, arr)
                if t is None:
                    return r
                t.value = r

            return index1
        if t is not None:
            return None
        args = [self.expr(a) for a in e.args]

        def index():
            arr = holder.value
            if arr.__class__ is FishArray:
                return arr.data[arr.offset(tuple(a() for a in args))]
            if sym is not None and sym.func is not None:
                return invoke(sym.func, tuple(a() for a in args))
            return not_arr(name, arr)

        return index

    def _builtin_call(
        self, name: str, fn: Callable, argx: tuple, t: Cell | None = None
    ) -> Callable | None:
        short = name[5:] if name.startswith("math.") else name
        if short in ("sqrt", "abs") and len(argx) == 1:
            c0, f0 = self.operand(argx[0])
            return (fx.make_sqrt if short == "sqrt" else fx.make_abs)(c0, f0, fn, t)
        if short in ("min", "max") and len(argx) == 2:
            c0, f0 = self.operand(argx[0])
            c1, f1 = self.operand(argx[1])
            return fx.make_min2(c0, f0, c1, f1, fn, short == "min", t)
        if t is not None:
            return None
        args = [self.expr(a) for a in argx]
        if len(args) == 1:
            a0 = args[0]
            return lambda: fn(a0())
        if len(args) == 2:
            a0, a1 = args
            return lambda: fn(a0(), a1())
        return lambda: fn(*[a() for a in args])

    def ex_Member(self, e) -> Callable:
        obj = self.expr(e.obj)
        idx = {"x": 0, "y": 1, "z": 2}.get(e.field)
        if idx is None:
            raise ScriptError(f"unknown component '->{e.field}' (vectors have x, y, z)")
        fld = e.field

        def member():
            v = obj()
            if isinstance(v, tuple) and len(v) > idx:
                return v[idx]
            raise FishError(f"'->{fld}' applied to {ops.type_name(v)}, which is not a vector")

        return member

    def ex_Unary(self, e, t: Cell | None = None) -> Callable | None:
        if e.op == "not":
            if t is not None:
                return None
            a = self.expr(e.operand)
            return lambda: not a()
        c, f = self.operand(e.operand)
        return fx.make_neg(c, f, t)

    def ex_BinOp(self, e: BinOp, t: Cell | None = None) -> Callable | None:
        op = e.op
        if op in ("and", "or"):
            if t is not None:
                return None
            a, b = self.expr(e.left), self.expr(e.right)
            if op == "and":
                return lambda: bool(a() and b())
            return lambda: bool(a() or b())
        if op in ("=", "#") and t is None:
            other = _null_test_operand(e)
            if other is not None:  # bp # null: an identity test
                c, g = self.operand(other)
                if c is not None:
                    if op == "=":
                        return lambda: c.value is None
                    return lambda: c.value is not None
                assert g is not None  # operand gives a cell or a closure
                if op == "=":
                    return lambda: g() is None
                return lambda: g() is not None
        ca, fa = self.operand(e.left)
        cb, fb = self.operand(e.right)
        if op == "+":
            return fx.make_add(ca, fa, cb, fb, t, self.rt.budget)
        if op == "-":
            return fx.make_sub(ca, fa, cb, fb, t)
        if op == "*":
            return fx.make_mul(ca, fa, cb, fb, t)
        if op == "/":
            return fx.make_div(ca, fa, cb, fb, self.rt.grammar.truncating_division, t)
        if op == "^":
            return fx.make_pow(ca, fa, cb, fb, ops.power, t)
        if op in _CMP and t is None:
            return fx.make_compare(op, ca, fa, cb, fb)
        fn = _CMP.get(op) or {"//": ops.floordiv, "%": ops.mod}[op]
        return fx.make_generic(fn, ca, fa, cb, fb, t)


def _null_test_operand(e: BinOp) -> object | None:
    def is_null(x: object) -> bool:
        return (isinstance(x, Name) and x.name == "null") or (
            isinstance(x, Const) and x.value is None
        )

    if is_null(e.right):
        return e.left
    if is_null(e.left):
        return e.right
    return None


def not_array(name: str, v: object) -> object:
    shown = "undefined" if v is UNSET else fish_str(v)
    raise FishError(f"'{name}' is not an array, function or intrinsic (its value is {shown})")
