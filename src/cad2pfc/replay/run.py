"""Replay executor: runs a PFC2D script's text on the built-in DEM (:mod:`cad2pfc.dem`).

The executor reads the script (:mod:`.reader`), defines FISH blocks in the FISH interpreter
(:class:`cad2pfc.replay.fish_runtime.FishRuntime`), and dispatches each command line to the
dialect's command table (:mod:`.commands_pfc4`, :mod:`.commands_pfc7`). It never recognises
cad2pfc's own templates: what runs is what the text says.

Cycling (``cycle n``, ``model solve ...``) goes through :meth:`Replayer.run_cycles`, which calls the
engine in chunks, runs every-step FISH (``while_stepping``, ``set fishcall``, ``fish callback``),
samples histories and the replay's own trace, reports progress, enforces ``max_cycles`` and detects
blow-ups: non-finite state, a ball outside the model domain (PFC7 ``model domain extent``), or
kinetic energy growing by ``1e3`` over ten trace samples while balls move more than half a radius
per step. Classic PFC has no domain: a ball leaving the walls' bounding box (widened by
``domain_margin`` of its size each side) is a warning, a stop only with ``strict_domain``.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cad2pfc.errors import Cad2PfcError, ReplayError, ScriptError, Where
from cad2pfc.outputs import check_folder
from cad2pfc.replay.commands.actions import CallFile, Return, Step
from cad2pfc.replay.commands.args import UNEVALUATED, Unsupported, match_word, unsupported
from cad2pfc.replay.cycling import CyclingMixin, Progress
from cad2pfc.replay.dialects import ReplayDialect, replay_dialect
from cad2pfc.replay.fish.lexer import Token, tokenize
from cad2pfc.replay.script.reader import (
    CommandLine,
    FishBlock,
    SourceLine,
    detect_dialect,
    parse_number,
    read_script,
    read_text,
    strip_comment,
)
from cad2pfc.replay.state_io import find_file, resolve_inside

FISH_BUDGET_BASE = 500_000_000  # statements allowed before any cycling (automatic budget)


@dataclass(frozen=True)
class ReplayOptions:
    max_cycles: int = 5_000_000  # all cycles of the run; reaching it stops the replay
    # FISH statements for the whole run (FishLimits.max_statements). None: automatic, scaled
    # with the model: FISH_BUDGET_BASE, raised by FISH_PER_BODY_CYCLE for every ball and wall
    # cycled (cycling.py), so a correct script never meets it but an endless loop still stops.
    fish_budget: int | None = None
    max_array_size: int = 10_000_000  # FISH array elements (FishLimits.max_array_size)
    skip_unsupported: bool = False  # unsupported line -> warning instead of error
    out_dir: Path | None = None  # where save files go (and restore may read)
    progress: Callable[[Progress], None] | None = None
    progress_interval: float = 0.5  # seconds between progress calls
    dialect: str | None = None  # None: from the extension / first command
    trace_every: int = 100  # steps between trace samples
    domain_margin: float = 1.0  # classic watch box: wall bbox widened by this fraction
    strict_domain: bool = False  # classic: a ball leaving that box stops the run (else a warning)
    max_call_depth: int = 16
    max_output_lines: int = 1_000_000  # FISH out lines kept; more is an error (runaway printing)
    max_output_chars: int = 64_000_000  # characters of FISH output in all (stdout and out.txt)
    max_saves: int = 1000  # distinct save files one replay may write
    threads: int = 1  # engine threads (World.threads); 1 = the bit-reproducible serial kernel
    snapshot_every: int = 0  # keep ball snapshots every this many steps (0: none; ParaView .pvd)
    max_snapshots: int = 200  # snapshots kept at most (later ones are dropped)


class _Return(Exception):
    pass


class Replayer(CyclingMixin):
    """State of one replay: world, FISH interpreter, bookkeeping the PFC model has beyond the
    engine."""

    def __init__(self, script: Path, options: ReplayOptions, checking: bool = False) -> None:
        from cad2pfc.replay.host import Host

        self.script = Path(script)
        self.root = self.script.resolve().parent
        self.options = options
        self.checking = checking
        out = options.out_dir
        taken = (
            None
            if out is None or checking
            else next((q for q in (Path(out), *Path(out).parents) if q.exists()), None)
        )
        if taken is not None and not taken.is_dir():
            raise ReplayError(
                f"cannot be the output directory: {taken} is not a directory",
                where=Where(str(out)),
            )
        if out is not None and not checking:
            check_folder(Path(out))  # no link in the way of the outputs (cad2pfc.outputs)
        text = read_text(self.script)
        if not any(strip_comment(line).strip() for line in text.splitlines()):
            raise ScriptError("empty script (no commands)", where=Where(str(script)))
        try:
            self.dialect: ReplayDialect = replay_dialect(
                options.dialect or detect_dialect(self.script, text)
            )
        except ValueError as exc:
            raise ScriptError(str(exc), where=Where(str(script))) from None
        self._main_text = text
        # a malformed main script fails here, before anything runs or is written
        self._main_items = None if checking else read_script(self.script, self.dialect, text)
        self.host = Host(self)
        self.fish = _make_fish(self.host, self.dialect, options)
        self.table, self.spell = self.dialect.command_tables()
        self.reset_model()
        self.output: list[str] = []
        self.output_chars = 0  # characters in output (ReplayOptions.max_output_chars)
        self.warnings: list[str] = []
        self.histories: dict[str, list[tuple[float, float]]] = {}
        self.history_specs: list[tuple[str, Callable[[], float]]] = []
        self.history_every = 10
        self.macros: dict[str, list[Token]] = {}
        self.saves: dict[str, bytes] = {}
        self.cycles_total = 0
        self.fish_seconds = 0.0
        self.cycle_seconds = 0.0
        self.trace: dict[str, list] = {
            "step": [],
            "time": [],
            "mean_unbalanced": [],
            "kinetic_energy": [],
            "wall_stress": [],
            "wall_id": [],
            "stage": [],  # observed stage per sample (CyclingMixin.stage_now)
            "ball_area": [],  # sum of pi r^2 over the balls (porosity against step)
        }
        # (step, stage, ids, pos, radius) every options.snapshot_every steps (0: none)
        self.snapshots: list[tuple[int, str, np.ndarray, np.ndarray, np.ndarray]] = []
        self.events: dict[str, int] = {}  # observed command categories (CyclingMixin.note)
        self.event_cycle: dict[str, int] = {}  # cycles_total at the last of each category
        self.fish_stack: list[str] = []  # FISH functions called from command lines, running
        self.first_motion: int | None = None  # cycles_total when walls were first seen moving
        self.started = _time.perf_counter()
        self.last_progress = self.started
        self.where = SourceLine(str(self.script), 0, "")
        self.depth = 0
        self.check_counts = [0, 0]  # supported, unsupported/malformed
        self.check_problems: list[str] = []
        # facts of the script text seen so far, the same in both modes (not model state: `model
        # new` keeps them): "domain" once a `model domain` line was parsed (pfc7 bodies.need_domain)
        self.declared: set[str] = set()
        # `measure create` circles recorded by id (position, radius); the measure.* FISH names
        # are refused, so nothing reads them yet (commands/upkeep.py)
        self.measures: dict[int, tuple[object, float]] = {}
        self._warned: set[str] = set()
        self._ke_hist: list[float] = []

    # --- model state (reset by `new` / `model new`) -----------------------------------------------
    def reset_model(self) -> None:
        self._world: Any = None
        self.mass_mode = self.dialect.mass_mode
        self.gravity = (0.0, 0.0)
        self.timestep: tuple[str, float | None] = ("auto", None)
        self.safety = 0.8
        self.default_damp = self.dialect.default_damp
        self.seed = 10001
        self.rng = np.random.default_rng(self.seed)
        self.groups: dict[int, dict[str, str]] = {}
        self.group_slots: list[str] = []
        self.ball_extra: dict[tuple[int, int], Any] = {}
        self.wall_order: list[int] = []
        self.wall_facets: dict[int, list[int]] = {}
        self.wall_names: dict[int, str] = {}
        self.wall_groups: dict[int, str] = {}
        self.wall_extra: dict[tuple[int, int], Any] = {}
        self.wall_one_sided: dict[int, bool] = {}
        self.initial_walls: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.next_facet = 1_000_001
        self.domain: tuple[float, float, float, float] | None = None
        self.wall_box: tuple[float, float, float, float] | None = None  # classic: see cycling
        self.domain_condition = "stop"
        self.callbacks: list[tuple[str, int]] = []  # (function, interval) every-step FISH
        self.bonds: list[dict[str, Any]] = []
        self.bond_state: dict[str, Any] | None = None  # commands/bonds.py bookkeeping
        self.cmat_state: tuple[Any, Any] | None = None  # commands/cmat.py: (world, State)
        self.named_ranges: dict[str, Any] = {}  # commands/ranges.py: name -> Range
        self.version = getattr(self, "version", 0) + 1  # never reused: index caches key on it
        self.host.structure_changed()
        self._wrows: dict[int, list[int]] | None = None
        self.cmat: dict[str, dict[str, float]] = {
            t: {"kn": 0.0, "ks": 0.0, "fric": 0.0, "dp_nratio": 0.0, "dp_sratio": 0.0}
            for t in ("ball-ball", "ball-facet")
        }

    @property
    def world(self) -> Any:
        if self._world is None:
            from cad2pfc.dem import World

            w = World(mass_mode=self.mass_mode, contact_mode=self.dialect.contact_mode)
            w.gravity = np.array(self.gravity, dtype=float)
            w.threads = max(1, int(self.options.threads))
            if self.dialect.contact_mode == "cmat":
                w.cmat = self.cmat
            self._world = w
            self.apply_timestep()
        return self._world

    def apply_timestep(self) -> None:
        if self._world is not None:
            mode, value = self.timestep
            self._world.set_timestep(mode=mode, value=value, safety=self.safety)

    def set_gravity(self, gx: float, gy: float) -> None:
        self.gravity = (gx, gy)
        if self._world is not None:
            self._world.gravity = np.array(self.gravity, dtype=float)

    def set_mass_mode(self, mode: str) -> None:
        self.mass_mode = mode
        if self._world is not None:
            self._world.mass_mode = mode
            self._world.update_mass()

    def warn_once(self, key: str, msg: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.warnings.append(msg)

    # --- index helpers ----------------------------------------------------------------------------
    def ball_index(self) -> dict[int, int]:
        w = self.world
        cache = getattr(self, "_bidx", None)
        if cache is None or cache[0] != (self.version, w.n_balls):
            cache = (
                (self.version, w.n_balls),
                {int(b): k for k, b in enumerate(w.ball_id[: w.n_balls])},
            )
            self._bidx = cache
        return cache[1]

    def balls_appended(self, ids: np.ndarray, rows: np.ndarray, index: dict[int, int]) -> None:
        """Extend the id -> row index by balls just appended (no O(N) rebuild per ball: a script
        that creates its balls one command at a time stays linear in N)."""
        index.update(zip(np.asarray(ids).tolist(), np.asarray(rows).tolist(), strict=True))
        self._bidx = ((self.version, self.world.n_balls), index)

    def facet_index(self) -> dict[int, int]:
        w = self.world
        cache = getattr(self, "_fidx", None)
        nw = len(w.wall_id)
        if cache is None or cache[0] != (self.version, nw):
            cache = ((self.version, nw), {int(f): k for k, f in enumerate(w.wall_id[:nw])})
            self._fidx = cache
        return cache[1]

    def facet_owner(self) -> dict[int, int]:
        cache = getattr(self, "_fown", None)
        if cache is None or cache[0] != self.version:
            own = {f: wid for wid, fs in self.wall_facets.items() for f in fs}
            cache = (self.version, own)
            self._fown = cache
        return cache[1]

    def wall_rows(self) -> dict[int, list[int]]:
        """Script wall id -> engine rows of its facets (cached until walls change)."""
        rows = self._wrows
        if rows is None:
            fidx = self.facet_index()
            rows = {wid: [fidx[f] for f in fs if f in fidx] for wid, fs in self.wall_facets.items()}
            self._wrows = rows
        return rows

    def wall_facet_rows(self, wid: int) -> list[int]:
        return self.wall_rows().get(wid, [])

    def wall_position(self, wid: int) -> np.ndarray:
        """Mean of the wall's facet end points (a one-facet wall: its midpoint, the same value
        without the stacking a FISH servo would pay for on every call)."""
        rows = self.wall_facet_rows(wid)
        w = self.world
        if len(rows) == 1:
            return 0.5 * (w.wall_p1[rows[0]] + w.wall_p2[rows[0]])
        pts = np.vstack([w.wall_p1[rows], w.wall_p2[rows]])
        return pts.mean(axis=0)

    def ball_in_group(self, bid: int, name: str, slot: str | None) -> bool:
        g = self.groups.get(bid)
        if not g:
            return False
        if slot is not None:
            return g.get(slot, "").lower() == name
        return any(v.lower() == name for v in g.values())

    def set_group(self, ids: np.ndarray, name: str, slot: str) -> None:
        if slot not in self.group_slots:
            self.group_slots.append(slot)
        for b in ids:
            self.groups.setdefault(int(b), {})[slot] = name

    def changed(self) -> None:
        """Balls or walls were added/removed/reordered: drop the index caches."""
        self.version += 1
        self._wrows = None
        self.host.structure_changed()

    def create_balls(
        self,
        ids: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        r: np.ndarray,
        group: tuple[str, str] | None = None,
    ) -> None:
        """Balls with the dialect's defaults (commands/shared.add_balls), for the host's
        ``ball.create``."""
        from cad2pfc.replay.commands.shared import add_balls

        add_balls(self, ids, x, y, r, group)

    # --- walls ------------------------------------------------------------------------------------
    def create_wall(
        self,
        wid: int,
        segments: list[tuple[float, float, float, float]],
        one_sided: bool,
        kn: float = 0.0,
        ks: float = 0.0,
        fric: float = 0.0,
        name: str | None = None,
    ) -> None:
        if wid in self.wall_facets:
            raise ReplayError(f"wall {wid} already exists", where=self.where.at())
        w = self.world
        facets = []
        for k, (x1, y1, x2, y2) in enumerate(segments):
            if math.hypot(x2 - x1, y2 - y1) == 0.0:
                raise ReplayError(f"wall {wid}: zero-length segment", where=self.where.at())
            if k == 0 and wid not in self.facet_index():
                fid = wid
            else:
                fid = self.next_facet
                self.next_facet += 1
            w.add_wall(fid, x1, y1, x2, y2, kn=kn, ks=ks, fric=fric, one_sided=one_sided)
            facets.append(fid)
            self.initial_walls[fid] = (np.array([x1, y1]), np.array([x2, y2]))
            self.changed()
        self.wall_facets[wid] = facets
        self.wall_order.append(wid)
        self.wall_one_sided[wid] = one_sided
        if name:
            self.wall_names[wid] = name.lower()

    def delete_walls(self, wids: list[int]) -> None:
        rows = [r for wid in wids for r in self.wall_facet_rows(wid)]
        if rows:
            self.world.delete_walls(np.array(rows, dtype=np.int64))
        for wid in wids:
            self.wall_facets.pop(wid, None)
            self.wall_order.remove(wid)
        self.changed()

    # --- values -----------------------------------------------------------------------------------
    def is_fish_value(self, name: str) -> bool:
        n = name.lower()
        try:
            return bool(self.fish.is_function(n) or self.fish.has(n))
        except Exception:  # noqa: BLE001 - a name the interpreter rejects is simply not a FISH value
            return False

    def fish_value(self, name: str, where: SourceLine) -> Any:
        n = name.lower()
        if self.fish.is_function(n):
            return self.fish.call(n, (), where)
        return self.fish.get(n)

    def eval_token(self, tok: Token, where: SourceLine) -> Any:
        if tok.kind == "string":
            return tok.text
        if tok.kind == "word":
            x = parse_number(tok.text)
            if x is not None:
                return x
            if self.dialect.bare_fish_words and self.is_fish_value(tok.text):
                return UNEVALUATED if self.checking else self.fish_value(tok.text, where)
            if self.checking and self.dialect.bare_fish_words and tok.text[:1].isalpha():
                return UNEVALUATED  # may become a FISH variable at run time
            return tok.text
        if self.checking:
            return UNEVALUATED
        if tok.kind == "at":
            if not self.is_fish_value(tok.text):
                raise ReplayError(
                    f"@{tok.text}: no FISH symbol of that name", where=where.at(tok.col)
                )
            self.fish_stack.append(tok.text)  # `@name` on a command line may run a function
            try:
                return self.fish_value(tok.text, where)
            finally:
                self.fish_stack.pop()
        return self.fish.eval_expr(tok.text, where)

    # --- running text -----------------------------------------------------------------------------
    def run_main(self) -> None:
        self.run_file(self.script, self._main_text, self._main_items)

    def run_file(
        self,
        path: Path,
        text: str | None = None,
        items: list[CommandLine | FishBlock] | None = None,
    ) -> None:
        if self.depth >= self.options.max_call_depth:
            raise ReplayError(
                f"call: files nested deeper than {self.options.max_call_depth}",
                where=self.where.at(),
            )
        self.depth += 1
        try:
            try:
                if items is None:
                    items = read_script(path, self.dialect, text)
            except ScriptError as exc:
                if not self.checking:
                    raise
                self.check_counts[1] += 1
                self.check_problems.append(str(exc))
                return
            for it in items:
                if isinstance(it, FishBlock):
                    self.define_fish(it)
                else:
                    self.execute(it)
        except _Return:
            pass
        finally:
            self.depth -= 1

    def define_fish(self, block: FishBlock) -> None:
        self.where = block.where
        try:
            self.fish.define(list(block.lines))
            self.check_counts[0] += 1 if self.checking else 0
        except Cad2PfcError as exc:
            if not self.checking:
                raise
            self.check_counts[1] += 1
            self.check_problems.append(str(exc))
        if self.checking:
            for line in block.command_lines:
                self.execute(line, in_fish=True)

    def execute(self, item: CommandLine, in_fish: bool = False) -> None:
        try:
            self.command(item.text, item.where)
            if self.checking:
                self.check_counts[0] += 1
        except _Return:
            if self.checking:
                self.check_counts[0] += 1
            if not in_fish:
                raise
        except Unsupported as exc:
            if self.checking:
                self.check_counts[1] += 1
                self.check_problems.append(str(exc))
            elif self.options.skip_unsupported:
                self.warnings.append(f"skipped: {exc}")
            else:
                raise
        except Cad2PfcError as exc:
            if not self.checking:
                raise
            self.check_counts[1] += 1
            self.check_problems.append(str(exc))

    def command(self, text: str, where: SourceLine) -> None:
        """Execute one command line (also the FishHost entry for command ... end_command)."""
        from cad2pfc.replay.commands.args import Args

        prev, self.where = self.where, where
        try:
            toks = self.expand_macros(tokenize(text, self.dialect, where))
            if not toks:
                return
            head = toks[0]
            if head.kind == "expr" and len(toks) == 1:
                # an inline-FISH line on its own runs as FISH statements ([x = 1e-3],
                # [global a = 7], [f]); --check parses it
                self.fish.run_inline_line(head.text, where, head.col + 1, parse_only=self.checking)
                return
            if head.kind == "at" and len(toks) == 1:
                if not self.checking:
                    self.eval_token(head, where)
                return
            if head.kind != "word":
                raise ScriptError("a command must start with a word", where=where.at(head.col))
            word = head.low
            canon = self.spell.get(word)
            if canon is None and self.is_fish_value(word) and self.fish.is_function(word):
                if len(toks) > 1:
                    raise ScriptError(
                        f"FISH function '{word}' takes no arguments on a command line",
                        where=where.at(toks[1].col),
                    )
                if not self.checking:
                    self.fish_stack.append(word)
                    try:
                        self.fish.call(word, (), where)
                    finally:
                        self.fish_stack.pop()
                return
            if canon is None:
                try:
                    canon = match_word(word, self.spell)
                except ValueError as exc:
                    raise ScriptError(
                        f"command '{head.text}' is ambiguous ({exc})", where=where.at(head.col)
                    ) from None
            if canon is None:
                err = unsupported(where, f"command '{head.text}'", self.spell.keys())
                if word.lower() in self.dialect.foreign_words:
                    raise err.with_message(
                        f"{err.message}; this looks like {self.dialect.foreign_hint}"
                    )
                raise err
            act = self.table[canon](Args(toks[1:], self, where, canon))
            if act is not None:
                self.perform(act)
        finally:
            self.where = prev

    def perform(self, act: Step) -> None:
        """THE place where a parsed command acts (:mod:`cad2pfc.replay.commands.actions`): a
        control-flow step in both modes (``--check`` checks a called file), a model action only
        when replaying."""
        if isinstance(act, CallFile):
            self.call_file(act.name)
        elif isinstance(act, Return):
            self.do_return()
        elif not self.checking:
            act()  # type: ignore[operator]

    def expand_macros(self, toks: list[Token]) -> list[Token]:
        if not self.macros:
            return toks
        out: list[Token] = []
        for t in toks:
            key = t.low.lstrip("#") if t.kind == "word" else None
            if key is not None and key in self.macros:
                out.extend(Token(m.kind, m.value, t.col, t.src) for m in self.macros[key])
            else:
                out.append(t)
        return out

    def call_file(self, name: str) -> None:
        path = find_file(self.root, resolve_inside(self.root, name, self.where, "call"))
        bare = "." not in name.strip().strip("'\"").replace("\\", "/").rsplit("/", 1)[-1]
        for suffix in self.dialect.call_suffixes if path is None and bare else ():
            path = find_file(
                self.root,
                resolve_inside(self.root, name.strip().strip("'\"") + suffix, self.where, "call"),
            )
            if path is not None:
                break
        if path is None:
            raise ReplayError(f"call: no file '{name}' in {self.root}", where=self.where.at())
        self.run_file(path)

    def do_return(self) -> None:
        raise _Return()


def _make_fish(host: Any, dialect: ReplayDialect, options: ReplayOptions) -> Any:
    from cad2pfc.replay.fish.protocols import FastHooks
    from cad2pfc.replay.fish.runtime import FishLimits, FishRuntime

    budget = options.fish_budget if options.fish_budget is not None else FISH_BUDGET_BASE
    limits = FishLimits(max_statements=budget, max_array_size=options.max_array_size)
    return FishRuntime(host, dialect.fish, limits, FastHooks.all_of(host))


def unsupported_here(rp: Replayer, what: str, choices: Any = ()) -> Unsupported:
    return unsupported(rp.where, what, choices)
