"""What ``build --verify --tune`` may change, in which order, and how it scores an attempt.

A knob is (settings key, candidate values, why, criteria it addresses): :data:`DEFAULT_KNOBS`.
Only the *schedule* is a knob: keys under ``report.`` (the acceptance thresholds) and the
targets in :data:`FORBIDDEN` are refused (:func:`check_knobs`). ``packing.lambda`` is virtual:
the total stage exponent λ = Σ ξ_i of eq. 16 (:func:`apply` rescales the stages). The loop that
uses them is :mod:`cad2pfc.tune`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cad2pfc.config import Settings, with_overrides
from cad2pfc.errors import ConfigError

FORBIDDEN = ("packing.porosity", "packing.r_min", "packing.r_max", "servo.stress")
LAMBDA = "packing.lambda"  # virtual key: sum of the stage exponents (eq. 16)
BUILD = "build"  # pseudo-criterion: the plan refused to build


@dataclass(frozen=True)
class Knob:
    key: str  # dotted settings key, or "packing.lambda"
    values: tuple[Any, ...]  # candidates, tried in order ((): computed, for λ)
    why: str  # printed with the change
    cures: tuple[str, ...]  # report criterion keys (or "build") it addresses
    unless: str = ""  # skip this knob when the settings have this key


_FRICTION_WHY = (
    "genesis with less friction packs denser and stores less energy, so fewer balls are "
    "pushed out on release"
)
_FRICTION_CURES = (
    "release_escapes",
    "porosity_error",
    "zone_porosity_error",
    "homogeneity_cov",
    "delta",
    "floater_fraction",
)

DEFAULT_KNOBS: tuple[Knob, ...] = (
    Knob(
        "packing.m",
        (2.5, 3.0, 4.0),
        "a larger shrink factor m starts the balls smaller (eq. 3), so random placement finds "
        "room for every ball",
        (BUILD,),
    ),
    Knob("packing.max_tries", (10000,), "more placement attempts per ball", (BUILD,)),
    Knob(
        "packing.genesis_friction",
        (0.1, 0.0),
        _FRICTION_WHY,
        _FRICTION_CURES,
    ),
    Knob(
        "contact.friction",
        (0.1, 0.0),
        _FRICTION_WHY,
        _FRICTION_CURES,
        unless="packing.genesis_friction",
    ),
    Knob(
        LAMBDA,
        (0.97,),
        "the servo moved the walls (measured ΔS); the secant step on eq. 17 picks the "
        "expansion that fills the drawn area",
        ("delta", "porosity_error", "release_escapes", "overlap_mean", "overlap_max"),
    ),
    Knob(
        "equilibrium.ratio",
        (3e-4, 1e-4),
        "a stricter equilibrium ratio lets each stage settle before the next",
        (
            "unbalanced_ratio",
            "release_escapes",
            "wall_stress_error",
            "mean_stress_error",
            "deviator_ratio",
            "coordination",
        ),
    ),
    Knob(
        "equilibrium.stage_cycle_cap",
        (40000, 80000),
        "more cycles per stage, so the stricter ratio can be reached",
        ("unbalanced_ratio", "release_escapes", "wall_stress_error"),
    ),
    Knob(
        "servo.cycle_cap",
        (60000, 120000),
        "more servo cycles, so the walls can reach the required stress",
        ("wall_stress_error", "mean_stress_error", "unbalanced_ratio", "delta"),
    ),
    Knob(
        "servo.tolerance",
        (0.02,),
        "a tighter servo tolerance (the report's limit is unchanged)",
        ("wall_stress_error", "mean_stress_error"),
    ),
)

# criteria in the order the tuner attacks them (first failing one wins). The walls' stress comes
# before the release test: balls that leave on release from a state the servo has not brought to
# the required stress (it stopped at its cycle cap) say nothing about genesis friction or λ, and
# a friction change cannot give the servo the cycles it lacks (measured on the small wedge with
# servo.cycle_cap 300 and 1000: 4 attempts on genesis friction and the equilibrium ratio, none
# passed, walls still 30-40 % off the required stress).
PRIORITY = (
    BUILD,
    "wall_stress_error",
    "release_escapes",
    "delta",
    "porosity_error",
    "zone_porosity_error",
    "unbalanced_ratio",
    "mean_stress_error",
    "deviator_ratio",
    "homogeneity_cov",
    "floater_fraction",
    "coordination",
    "overlap_mean",
    "overlap_max",
    "fabric_anisotropy",
)


def setting_value(settings: Settings, key: str) -> Any:
    section, _, name = key.partition(".")
    if key == LAMBDA:
        return float(sum(settings.packing.stages))
    sec = getattr(settings, section, None)
    if sec is None or not hasattr(sec, name):
        raise KeyError(key)
    return getattr(sec, name)


def check_knobs(knobs: Sequence[Knob], settings: Settings) -> tuple[Knob, ...]:
    """The knobs whose keys exist; a forbidden key (a target or a threshold) is an error."""
    out = []
    for k in knobs:
        if k.key.startswith("report.") or k.key in FORBIDDEN:
            raise ConfigError(
                f"tune: knob '{k.key}' would change what the user asked for or how "
                "it is judged; the tuner only changes the schedule"
            )
        try:
            setting_value(settings, k.key)
        except KeyError:
            continue
        if k.unless:
            try:
                setting_value(settings, k.unless)
                continue
            except KeyError:
                pass
        out.append(k)
    return tuple(out)


def apply(settings: Settings, changes: Mapping[str, Any]) -> Settings:
    """``settings`` with the tuner's overrides (``packing.lambda`` rescales the stages)."""
    from cad2pfc.calibrate import scaled_stages

    plain = {k: v for k, v in changes.items() if k != LAMBDA}
    out = with_overrides(settings, plain) if plain else settings
    if LAMBDA in changes:
        out = with_overrides(
            out, {"packing.stages": scaled_stages(settings.packing.stages, float(changes[LAMBDA]))}
        )
    return out


def score(
    failing: Sequence[str],
    values: Mapping[str, float | None],
    limits: Mapping[str, tuple[float, str]],
) -> tuple[int, float]:
    """(failing criteria, summed relative exceedance); smaller is better."""
    if BUILD in failing:
        return (10_000, math.inf)
    total = 0.0
    for k in failing:
        v = values.get(k)
        t, op = limits.get(k, (0.0, "<="))
        if v is None or not math.isfinite(v):
            total += 10.0
        elif t == 0:
            total += abs(v)
        else:
            total += max(0.0, v / t - 1.0) if op == "<=" else max(0.0, 1.0 - v / t)
    return (len(failing), total)
