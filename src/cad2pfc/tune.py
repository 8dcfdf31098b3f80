"""``cad2pfc build --verify --tune``: when verification fails, adjust the schedule and try again.

The closed loop (issue 9, item 4). Attempt 1 is the user's settings, built and verified as
``build --verify`` does. While a criterion fails and the budget (attempts, seconds) lasts, the
tuner picks ONE knob for the highest-priority failing criterion, sets it to its next candidate
value on top of the best settings so far, rebuilds and re-verifies. An attempt that scores
better than the best so far becomes the new best; a worse one is dropped (greedy coordinate
search). The loop stops at the first attempt where every criterion passes. For one criterion,
the knobs that list it earliest in their ``cures`` are tried first.

What the tuner may change: the *schedule* (how the assembly is built), never what the user
asked for or how it is judged. Keys under ``report.`` (the acceptance thresholds) and the
targets ``packing.porosity``, ``packing.r_min``, ``packing.r_max``, ``servo.stress`` are refused
as knobs (:data:`cad2pfc.tune_knobs.FORBIDDEN`).

Knobs are (settings key, candidate values, why, criteria they address), in
:mod:`cad2pfc.tune_knobs`. The default list uses the keys that exist in :mod:`cad2pfc.config`; a
knob whose key the settings do not have (e.g. a genesis-friction key another version adds) is
skipped. One key is virtual: ``packing.lambda``, the total stage exponent λ = Σ ξ_i of eq. 16.
Its candidate is computed from the best attempt (when that one was measured; else its listed
values) by one secant step on the measured area change (eqs. 15-17): the assembly at λ filled
S + ΔS, and the area filled scales with m'^2 = η^(2λ), so λ' = λ + ln(S / (S + ΔS)) / (2 ln η);
the stage exponents keep their proportions
(:func:`cad2pfc.calibrate.scaled_stages`).

Scoring: fewer failing criteria is better; ties by the summed relative exceedance of the failing
criteria (v / t - 1 for "<=", 1 - v / t for ">=", the count itself for a zero limit). A build the
plan refuses scores worst. Outputs: every attempt in ``OUT/tune/attempt_<k>/``; the best one's
script, ``plan.json``, pictures and report in ``OUT`` (verified once more there), its complete
settings as ``OUT/tuned.toml`` (``cad2pfc build DRAWING -c OUT/tuned.toml --verify`` replays it)
and the log as ``OUT/tune.json``. The library never prints: :func:`tune` reports each attempt
through a callback.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cad2pfc.config import Settings
from cad2pfc.errors import ConfigError, PlanError, ReplayError
from cad2pfc.tune_knobs import (
    BUILD,
    DEFAULT_KNOBS,
    LAMBDA,
    PRIORITY,
    Knob,
    apply,
    check_knobs,
    score,
    setting_value,
)


@dataclass(frozen=True)
class Budget:
    attempts: int = 6  # builds + verifications, the first included
    seconds: float | None = None  # wall-clock limit; no new attempt after it

    def check(self) -> None:
        if self.attempts < 1:
            raise ConfigError(f"--tune-attempts: must be >= 1 (got {self.attempts})")
        if self.seconds is not None and not self.seconds > 0:
            raise ConfigError(f"--tune-seconds: must be > 0 (got {self.seconds})")


@dataclass(frozen=True)
class Attempt:
    index: int  # 1-based
    changes: dict[str, Any]  # overrides on top of the user's settings (cumulative)
    change: str  # what this attempt changed and why ("" for the first)
    passed: bool
    failing: tuple[str, ...]  # criterion keys that did not pass
    values: dict[str, float | None]  # criterion key -> measured value
    score: tuple[int, float]
    folder: Path
    seconds: float
    script: Path | None = None  # the script this attempt built
    error: str | None = None  # the plan's or the replay's refusal
    area_change: float | None = None  # ΔS (m², eq. 15)
    lam: float | None = None
    eta: float | None = None
    area: float | None = None

    def describe(self) -> str:
        if self.error:
            return f"ERROR: {self.error}"
        if self.passed:
            return "PASS"
        return f"FAIL {len(self.failing)}: " + ", ".join(
            f"{k} {_fmt(self.values.get(k))}" for k in self.failing
        )


@dataclass(frozen=True)
class TuneResult:
    attempts: tuple[Attempt, ...]
    best: Attempt
    settings: Settings  # the best attempt's settings
    script: Path | None  # the best attempt's script in OUT (None: never built)
    settings_file: Path | None
    log: Path
    reason: str  # why the loop stopped
    validation: Any = None  # the final Validation in OUT
    unmet: tuple[str, ...] = field(default=())  # criteria still failing

    @property
    def passed(self) -> bool:
        return self.best.passed


def _fmt(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}"


def secant_lambda(best: Attempt) -> float | None:
    """λ' = λ + ln(S / (S + ΔS)) / (2 ln η)  (eqs. 15-17; see the module docstring)."""
    if best.area is None or best.area_change is None or best.eta is None or best.lam is None:
        return None
    s, ds, eta = float(best.area), float(best.area_change), float(best.eta)
    if not (s > 0 and s + ds > 0 and eta > 1.0):
        return None
    lam = float(best.lam) + math.log(s / (s + ds)) / (2.0 * math.log(eta))
    return round(lam, 4) if lam > 0 else None


def _attempt(
    index: int,
    drawing: Path,
    folder: Path,
    settings: Settings,
    changes: dict[str, Any],
    change: str,
    dialect: str,
    templates: Path | None,
    units: str | None,
    pictures: bool,
) -> tuple[Attempt, Any]:
    from cad2pfc.pipeline import build
    from cad2pfc.replay import ReplayOptions
    from cad2pfc.report.validate import validate_script

    t0 = time.perf_counter()
    st = apply(settings, changes)
    try:
        res = build(drawing, folder, st, dialect=dialect, templates=templates, units=units)
    except PlanError as exc:
        return Attempt(
            index,
            dict(changes),
            change,
            False,
            (BUILD,),
            {},
            (10_000, math.inf),
            folder,
            time.perf_counter() - t0,
            error=str(exc),
        ), None
    plan = res.plan
    base: dict[str, Any] = {
        "lam": float(plan.lam),
        "eta": float(plan.eta),
        "area": float(plan.geometry.area),
    }
    base["script"] = res.script
    try:
        v = validate_script(
            res.script, folder, plan=plan, options=ReplayOptions(out_dir=folder), pictures=pictures
        )
    except ReplayError as exc:
        return Attempt(
            index,
            dict(changes),
            change,
            False,
            ("replay",),
            {},
            (9_000, math.inf),
            folder,
            time.perf_counter() - t0,
            error=str(exc),
            **base,
        ), None
    crit = v.report.criteria
    values: dict[str, float | None] = {
        c.key: (None if c.value is None else float(c.value)) for c in crit
    }
    limits = {c.key: (float(c.threshold), c.op) for c in crit}
    failing = tuple(c.key for c in crit if c.passed is not True)
    ds = (v.report.data.get("delta") or {}).get("area_change")
    return Attempt(
        index,
        dict(changes),
        change,
        not failing,
        failing,
        values,
        score(failing, values, limits),
        folder,
        time.perf_counter() - t0,
        area_change=None if ds is None else float(ds),
        **base,
    ), v


def _next_change(
    best: Attempt, knobs: Sequence[Knob], settings: Settings, tried: set[tuple[str, Any]]
) -> tuple[str, Any, Knob, str] | None:
    """(key, value, knob, criterion) for the next attempt, or None when nothing is left."""
    failing = list(best.failing)
    order = [c for c in PRIORITY if c in failing] + [c for c in failing if c not in PRIORITY]
    if "replay" in best.failing:  # a blow-up: calmer genesis first, then a smaller expansion
        order = ["release_escapes", "delta"]
    current = apply(settings, best.changes)
    for crit in order:
        # the knobs that name this criterion first come first (stable in the list order)
        for knob in sorted(
            (k for k in knobs if crit in k.cures), key=lambda k: k.cures.index(crit)
        ):
            values: Sequence[Any] = knob.values
            if knob.key == LAMBDA:
                lam = secant_lambda(best)
                values = knob.values if lam is None else (lam,)
            now = setting_value(current, knob.key)
            for val in values:
                if (knob.key, val) in tried or val == now:
                    continue
                try:  # a candidate the settings reject (type, range) is skipped
                    apply(settings, {**best.changes, knob.key: val})
                except ConfigError:
                    tried.add((knob.key, val))
                    continue
                return knob.key, val, knob, crit
    return None


def tune(
    drawing: Path,
    outdir: Path,
    settings: Settings,
    *,
    dialect: str = "pfc4",
    budget: Budget | None = None,
    knobs: Sequence[Knob] = DEFAULT_KNOBS,
    templates: Path | None = None,
    units: str | None = None,
    progress: Callable[[Attempt], None] | None = None,
) -> TuneResult:
    """Build and verify ``drawing``; while a criterion fails, change one knob and retry."""
    from cad2pfc.outputs import write_json, write_text

    budget = budget or Budget()
    budget.check()
    knobs = check_knobs(knobs, settings)
    drawing, outdir = Path(drawing), Path(outdir)
    t0 = time.perf_counter()
    first, val = _attempt(1, drawing, outdir, settings, {}, "", dialect, templates, units, True)
    attempts = [first]
    if progress:
        progress(first)
    best, best_val = first, val
    tried: set[tuple[str, Any]] = set()
    reason = "every criterion passes" if first.passed else ""
    while not best.passed:
        if len(attempts) >= budget.attempts:
            reason = f"attempt budget ({budget.attempts}) used"
            break
        elapsed = time.perf_counter() - t0
        if budget.seconds is not None and elapsed + attempts[-1].seconds > budget.seconds:
            reason = (
                f"time budget ({budget.seconds:g} s) would be exceeded by another attempt "
                f"({elapsed:.0f} s used, the last took {attempts[-1].seconds:.0f} s)"
            )
            break
        nxt = _next_change(best, knobs, settings, tried)
        if nxt is None:
            reason = "no knob left for the failing criteria"
            break
        key, value, knob, crit = nxt
        tried.add((key, value))
        old = setting_value(apply(settings, best.changes), key)
        what = (
            best.error
            if crit in (BUILD,) and best.error
            else f"{crit} = {_fmt(best.values.get(crit))}"
        )
        change = f"{key} {old!r} -> {value!r} ({what} failed; {knob.why})"
        k = len(attempts) + 1
        att, v = _attempt(
            k,
            drawing,
            outdir / "tune" / f"attempt_{k}",
            settings,
            {**best.changes, key: value},
            change,
            dialect,
            templates,
            units,
            False,
        )
        attempts.append(att)
        if progress:
            progress(att)
        if att.score < best.score:
            best, best_val = att, v
        if best.passed:
            reason = "every criterion passes"
    final = apply(settings, best.changes)
    script = None
    validation = best_val
    if best.index != 1 and not best.error:  # leave the best attempt in OUT, verified there
        from cad2pfc.pipeline import build
        from cad2pfc.replay import ReplayOptions
        from cad2pfc.report.validate import validate_script

        res = build(drawing, outdir, final, dialect=dialect, templates=templates, units=units)
        validation = validate_script(
            res.script, outdir, plan=res.plan, options=ReplayOptions(out_dir=outdir)
        )
        script = res.script
    else:
        script = best.script
    settings_file = write_text(outdir / "tuned.toml", settings_toml(final, best, drawing))
    unmet = best.failing
    log = write_json(
        outdir / "tune.json",
        {
            "drawing": str(drawing),
            "dialect": dialect,
            "passed": best.passed,
            "reason": reason,
            "best": best.index,
            "unmet": list(unmet),
            "budget": {"attempts": budget.attempts, "seconds": budget.seconds},
            "attempts": [
                {
                    "index": a.index,
                    "change": a.change,
                    "changes": _plain(a.changes),
                    "passed": a.passed,
                    "failing": list(a.failing),
                    "values": {k: _num(x) for k, x in a.values.items()},
                    "seconds": round(a.seconds, 1),
                    "error": a.error,
                    "folder": str(a.folder),
                }
                for a in attempts
            ],
        },
    )
    return TuneResult(
        tuple(attempts), best, final, script, settings_file, log, reason, validation, unmet
    )


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else x


def _plain(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


# --- the tuned settings as TOML ------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ConfigError(f"tune: cannot write setting value {v!r} as TOML")


def settings_toml(
    settings: Settings, best: Attempt | None = None, drawing: Path | None = None
) -> str:
    """Every setting as a TOML file that :func:`cad2pfc.config.load_settings` reads back to the
    same :class:`Settings` (the tuner's changes named in the header)."""
    data = settings.to_dict()
    lines = ["# settings written by cad2pfc build --verify --tune"]
    if drawing is not None:
        lines.append(f"# drawing: {drawing.name}")
    if best is not None:
        lines.append(
            f"# attempt {best.index}: "
            + (
                "every criterion passes"
                if best.passed
                else "still failing: " + ", ".join(best.failing)
            )
        )
        for k, v in best.changes.items():
            lines.append(f"# changed: {k} = {_toml_value(v)}")
    mats = data.pop("materials")
    for section, body in data.items():
        lines += ["", f"[{section}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    for name, body in mats.items():
        lines += ["", f"[materials.{name}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"
