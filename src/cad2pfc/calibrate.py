"""``cad2pfc calibrate``: the paper's "optimal expansion rate" found by replaying the model.

For each total exponent λ in a range, the stage exponents are scaled to sum to λ
(ξ_i' = ξ_i λ / Σ ξ_i, so the stages keep their proportions), the model is planned and rendered
as usual, the script is replayed, and the area change δ (eq. 17, from the wall displacements of
eqs. 14-15) and the porosity error |n - n_target| are measured. The recommended λ is the one with
the smallest measured δ (ties: smaller porosity error) — the paper's Figure 4 read off the replay
rather than the closed form — and, when the signed ΔS changes sign inside the range, the λ of the
zero crossing by linear interpolation (a better estimate than the nearest grid point). The
porosity error is shown beside δ: when the assembly cannot reach the target porosity at the
required stress, δ = 0 needs λ < 1 and then leaves less solid than planned, so the two pull apart.
Points run in parallel processes (``concurrent.futures``); the library reports progress through a
callback and never prints.

**No point loses the others' work.** A λ whose replay fails (a blow-up such as "ball 58 left the
model domain", a FISH error, a crashed worker process) is kept as a *failed* point with its
one-line reason; the table (``calibration.csv``) and the picture are written from whatever
finished. Only when every point failed does :func:`calibrate` raise, and then it has already
written the table with every reason.

**Held walls.** The servo may not move a wall past its drawn line by more than a slack (the
walls are held on the outline, docs/genesis.md §4 and §7); when an over-expanded assembly pushes
on a held wall, the area the wall cannot gain is taken from the radii instead. The calibration
counts that area as the walls' so that ΔS keeps the meaning of eq. 15 on both sides of the bottom:
ΔS = ΔS_walls + A_held / (1 - n_target), where A_held is the ball area the expansion planned
(the initial ball area times the square of the total stage multiplier, eq. 16) less the final
ball area. Without this term every over-expanded λ reads the slack and the curve has no bottom.

Conventions: δ in percent, porosity absolute; scripts are written to ``OUTDIR/lambda_<k>/``;
a failed point has NaN δ, ΔS, porosity and porosity error.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cad2pfc.config import Settings, with_overrides
from cad2pfc.errors import ConfigError, ReplayError

if TYPE_CHECKING:
    from cad2pfc.plan import Plan


@dataclass(frozen=True)
class CalibrationPoint:
    index: int
    lam: float
    stages: tuple[float, ...]  # ξ_i' (sum λ)
    delta: float  # measured δ (%), eq. 17 from the walls
    area_change: float  # ΔS (m², eq. 15): > 0 the walls moved out on balance
    delta_predicted: float  # the plan's closed-form δ (%)
    porosity: float  # achieved, exact disc clipping in the drawn model area
    porosity_error: float  # |n - n_target|
    cycles: int
    stop_reason: str
    seconds: float
    script: str  # path of the replayed script, relative to the output dir
    error: str = ""  # why the point failed ("" = it was measured)

    @property
    def failed(self) -> bool:
        return bool(self.error)


@dataclass(frozen=True)
class Calibration:
    points: tuple[CalibrationPoint, ...]  # sorted by λ, failed points included
    best: CalibrationPoint  # the measured (not failed) point with the smallest δ
    lam_zero: float | None  # λ where ΔS crosses zero (linear interpolation
    #                                        between the two points that bracket it), if any
    target_porosity: float
    picture: Path | None

    def table(self) -> list[str]:
        head = (
            f"{'lambda':>7s} {'dS m2':>9s} {'delta %':>8s} {'pred %':>7s} {'porosity':>9s} "
            f"{'|err|':>7s} {'cycles':>8s}  stages"
        )
        rows = [head]
        for p in self.points:
            if p.failed:
                rows.append(
                    f"{p.lam:7.3f} {'failed':>9s} {'-':>8s} {p.delta_predicted:7.3f} "
                    f"{'-':>9s} {'-':>7s} {p.cycles:8d}  "
                    f"[{', '.join(f'{x:.4g}' for x in p.stages)}] FAILED: {p.error}"
                )
                continue
            mark = " <= recommended" if p.index == self.best.index else ""
            rows.append(
                f"{p.lam:7.3f} {p.area_change:9.4f} {p.delta:8.3f} "
                f"{p.delta_predicted:7.3f} {p.porosity:9.4f} {p.porosity_error:7.4f} "
                f"{p.cycles:8d}  "
                f"[{', '.join(f'{x:.4g}' for x in p.stages)}]{mark}"
            )
        return rows

    @property
    def failed(self) -> tuple[CalibrationPoint, ...]:
        return tuple(p for p in self.points if p.failed)


CSV_HEAD = (
    "lambda,stages,status,delta_percent,area_change_m2,delta_predicted_percent,porosity,"
    "porosity_error,cycles,stop_reason,seconds,script,error"
)


def table_csv(points: Sequence[CalibrationPoint]) -> str:
    """Every point, failed ones with their reason, as CSV (numbers with round-trip precision)."""

    def q(text: str) -> str:
        return '"' + text.replace('"', '""') + '"'

    rows = [CSV_HEAD]
    for p in sorted(points, key=lambda p: p.lam):
        vals = [
            repr(p.lam),
            q(" ".join(repr(x) for x in p.stages)),
            "failed" if p.failed else "measured",
            repr(p.delta),
            repr(p.area_change),
            repr(p.delta_predicted),
            repr(p.porosity),
            repr(p.porosity_error),
            str(p.cycles),
            p.stop_reason,
            f"{p.seconds:.1f}",
            p.script,
            q(p.error),
        ]
        rows.append(",".join(vals))
    return "\n".join(rows) + "\n"


def zero_crossing(points: Sequence[CalibrationPoint]) -> float | None:
    """λ where the signed area change ΔS(λ) crosses zero, by linear interpolation between the
    adjacent pair of points (sorted by λ) that brackets it; with several sign changes, the pair
    holding the smallest |ΔS| wins (then the tighter pair). None when ΔS never changes sign."""
    pts = [p for p in points if not p.failed and np.isfinite(p.area_change)]
    pairs = [
        (a, b)
        for a, b in zip(pts, pts[1:], strict=False)
        if a.area_change == 0 or a.area_change * b.area_change < 0
    ]
    if pts and pts[-1].area_change == 0:
        return pts[-1].lam
    if not pairs:
        return None
    a, b = min(
        pairs,
        key=lambda ab: (
            min(abs(ab[0].area_change), abs(ab[1].area_change)),
            abs(ab[0].area_change) + abs(ab[1].area_change),
        ),
    )
    if a.area_change == 0:
        return a.lam
    t = a.area_change / (a.area_change - b.area_change)
    return a.lam + t * (b.lam - a.lam)


def scaled_stages(stages: Sequence[float], lam: float) -> list[float]:
    """ξ_i' = ξ_i λ / Σ ξ_i (eq. 16's exponents rescaled to a total λ)."""
    total = float(sum(stages))
    return [float(x) * lam / total for x in stages]


def lambda_values(lo: float, hi: float, points: int) -> list[float]:
    if not (0 < lo <= hi) or points < 1:
        raise ConfigError(f"calibrate: need 0 < a <= b and K >= 1 (got a={lo}, b={hi}, K={points})")
    return [float(x) for x in np.linspace(lo, hi, points)] if points > 1 else [float(lo)]


def failed_point(
    index: int,
    settings: Settings,
    lam: float,
    reason: str,
    seconds: float = 0.0,
    script: str = "",
    cycles: int = 0,
    delta_predicted: float = float("nan"),
) -> CalibrationPoint:
    """A λ point that could not be measured, with its one-line reason."""
    nan = float("nan")
    return CalibrationPoint(
        index,
        lam,
        tuple(scaled_stages(settings.packing.stages, lam)),
        nan,
        nan,
        delta_predicted,
        nan,
        nan,
        cycles,
        "error",
        seconds,
        script,
        " ".join(str(reason).split()) or "failed",
    )


def run_point(
    index: int,
    drawing: str,
    settings: Settings,
    lam: float,
    dialect: str,
    out_dir: str,
    max_cycles: int | None = None,
) -> CalibrationPoint:
    """Plan, render and replay the model at one λ; measure δ and the porosity error.

    A library error (plan refused, replay blow-up, FISH error) gives a failed point with the
    error's message as its reason instead of an exception: the other points are kept."""
    import time

    from cad2pfc.errors import Cad2PfcError

    t0 = time.perf_counter()
    try:
        return _run_point(index, drawing, settings, lam, dialect, out_dir, max_cycles)
    except Cad2PfcError as exc:  # the plan or the render refused this λ
        return failed_point(index, settings, lam, str(exc), time.perf_counter() - t0)


def _run_point(
    index: int,
    drawing: str,
    settings: Settings,
    lam: float,
    dialect: str,
    out_dir: str,
    max_cycles: int | None = None,
) -> CalibrationPoint:
    import time

    from cad2pfc.errors import Cad2PfcError
    from cad2pfc.pipeline import plan_drawing
    from cad2pfc.render import render_script
    from cad2pfc.replay import ReplayOptions, replay_script
    from cad2pfc.report.assess import measured_delta
    from cad2pfc.report.metrics import porosity_in
    from cad2pfc.report.model_info import from_plan, local_walls

    t0 = time.perf_counter()
    xis = scaled_stages(settings.packing.stages, lam)
    st = with_overrides(settings, {"packing.stages": xis})
    plan = plan_drawing(Path(drawing), st)
    script = render_script(plan, dialect)
    work = Path(out_dir) / f"lambda_{index:02d}"
    from cad2pfc.outputs import write_text

    path = write_text(work / script.filename, script.text)
    opts = (
        ReplayOptions(out_dir=work)
        if max_cycles is None
        else ReplayOptions(out_dir=work, max_cycles=max_cycles)
    )
    try:
        res = replay_script(path, opts)
    except Cad2PfcError as exc:
        partial = getattr(exc, "partial", None)
        return failed_point(
            index,
            settings,
            lam,
            str(exc),
            time.perf_counter() - t0,
            str(path.relative_to(out_dir)),
            int(getattr(partial, "cycles", 0) or 0),
            float(plan.delta_predicted),
        )
    model = from_plan(plan)
    w = res.world
    o = model.origin
    n = porosity_in(np.asarray(w.pos) - o, np.asarray(w.radius), model.model())
    ds_walls, _, _, _ = measured_delta(
        model, np.asarray(w.wall_id), np.asarray(w.wall_p1) - o, local_walls(res.initial_walls, o)
    )
    ds = ds_walls + held_area(plan, np.asarray(w.radius)) / (1.0 - st.packing.porosity)
    delta = abs(ds) / model.area * 100.0
    return CalibrationPoint(
        index,
        lam,
        tuple(xis),
        float(delta),
        float(ds),
        float(plan.delta_predicted),
        float(n),
        abs(float(n) - st.packing.porosity),
        int(res.cycles),
        str(res.stop_reason),
        time.perf_counter() - t0,
        str(path.relative_to(out_dir)),
    )


def held_area(plan: Plan, radius: np.ndarray) -> float:
    """Ball area the radius holds took: planned after expansion (eq. 16) less the final area."""
    planned = plan.ball_area * plan.stages[-1].total ** 2 if plan.stages else plan.ball_area
    return max(0.0, float(planned - np.pi * np.sum(np.asarray(radius, float) ** 2)))


def calibrate(
    drawing: Path,
    settings: Settings,
    lambdas: Sequence[float],
    out_dir: Path,
    *,
    dialect: str = "pfc4",
    jobs: int | None = None,
    max_cycles: int | None = None,
    progress: Callable[[int, int, CalibrationPoint], None] | None = None,
    picture: bool = True,
) -> Calibration:
    """Replay the model at every λ (in ``jobs`` processes, default all cores)."""
    from cad2pfc.outputs import check_folder

    out_dir = Path(out_dir)
    check_folder(out_dir)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(lambdas)))
    args = [
        (k, str(drawing), settings, float(lam), dialect, str(out_dir), max_cycles)
        for k, lam in enumerate(lambdas)
    ]
    points: list[CalibrationPoint] = []
    if jobs == 1:
        for a in args:
            points.append(run_point(*a))
            if progress:
                progress(len(points), len(args), points[-1])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(run_point, *a): a for a in args}
            for f in as_completed(futs):
                a = futs[f]
                try:
                    point = f.result()
                except Exception as exc:  # a crashed worker (killed, out of memory): keep going
                    point = failed_point(
                        a[0], settings, a[3], f"worker process failed: {type(exc).__name__}: {exc}"
                    )
                points.append(point)
                if progress:
                    progress(len(points), len(args), point)
    points.sort(key=lambda p: p.lam)
    from cad2pfc.outputs import write_text

    write_text(out_dir / "calibration.csv", table_csv(points))
    measured = [p for p in points if not p.failed and np.isfinite(p.delta)]
    best = min(measured, key=lambda p: (p.delta, p.porosity_error)) if measured else None
    lam0 = zero_crossing(points)
    pic = None
    if picture:
        from cad2pfc.report.history_plots import calibration_png

        ok = [p for p in points if not p.failed]
        pic = calibration_png(
            out_dir / "calibration.png",
            np.array([p.lam for p in ok]),
            np.array([p.delta for p in ok]),
            np.array([p.porosity_error for p in ok]),
            best.lam if best else None,
            np.array([p.delta_predicted for p in ok]),
            lam0,
            failed=[(p.lam, p.error) for p in points if p.failed],
        )
    if best is None:
        reasons = "; ".join(f"lambda {p.lam:.4g}: {p.error}" for p in points)
        raise ReplayError(
            f"calibrate: every lambda point failed ({reasons}); table in "
            f"{out_dir / 'calibration.csv'}"
        )
    return Calibration(tuple(points), best, lam0, settings.packing.porosity, pic)
