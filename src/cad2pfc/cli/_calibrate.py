"""``cad2pfc calibrate``: one replay per λ, δ (eq. 17) against λ, the recommended schedule."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from cad2pfc.cli._common import (
    ConfigOpt,
    Dialect,
    DialectOpt,
    DrawingArg,
    JsonOpt,
    QuietOpt,
    SeedOpt,
    UnitsOpt,
    VerboseOpt,
    app,
    default_out,
    emit_json,
    guarded,
    warn,
)


@app.command("calibrate")
@guarded
def calibrate_cmd(
    drawing: DrawingArg,
    lambda_range: Annotated[
        tuple[float, float],
        typer.Option("--lambda-range", help="Smallest and largest total exponent lambda."),
    ] = (0.8, 1.2),
    points: Annotated[
        int, typer.Option("--points", "-k", min=1, help="Number of lambda values.")
    ] = 5,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", min=1, help="Parallel processes (default: all cores)."),
    ] = None,
    outdir: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output directory (default: <drawing stem>-calibrate)."),
    ] = None,
    config: ConfigOpt = None,
    dialect: DialectOpt = Dialect.pfc4,
    seed: SeedOpt = None,
    units: UnitsOpt = None,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
) -> None:
    """Replay DRAWING's model for each lambda, plot delta (eq. 17) against lambda
    (calibration.png) and recommend the lambda that brings delta closest to zero."""
    import time

    from cad2pfc.calibrate import calibrate, lambda_values, scaled_stages
    from cad2pfc.config import load_settings, with_overrides
    from cad2pfc.errors import ConfigError, RenderError
    from cad2pfc.pipeline import plan_drawing
    from cad2pfc.render import PFC_DIALECTS as DIALECTS  # calibrate replays a PFC script

    outdir = outdir if outdir is not None else default_out(drawing, "calibrate")
    settings = with_overrides(
        load_settings(config, drawing), {"packing.seed": seed, "drawing.units": units}
    )
    dialect_name = dialect.value
    lo, hi = lambda_range
    if points > 1 and lo == hi:
        raise ConfigError(
            f"calibrate: --lambda-range {lo:g} {hi:g} is a single point; give a < b, or --points 1"
        )
    lams = lambda_values(lo, hi, points)
    # fail on bad input before calibrate() creates OUTDIR or starts worker processes
    if dialect_name not in DIALECTS:
        raise RenderError(
            f"--dialect: unknown dialect '{dialect_name}' (known: {', '.join(DIALECTS)})"
        )
    taken = next((q for q in (outdir, *outdir.parents) if q.exists()), None)
    if taken is not None and not taken.is_dir():
        raise ConfigError(f"{outdir}: --out: {taken} exists and is not a directory")
    plan_drawing(drawing, settings)
    t0 = time.perf_counter()

    def show(done: int, total: int, p: Any) -> None:
        if quiet or as_json:
            return
        what = (
            f"FAILED: {p.error}"
            if p.failed
            else f"delta {p.delta:.3f} %, porosity {p.porosity:.4f}"
        )
        typer.echo(
            f"[{done}/{total}] lambda {p.lam:.3f}: {what} ({p.seconds:.0f} s; "
            f"{time.perf_counter() - t0:.0f} s elapsed)",
            err=True,
        )

    cal = calibrate(drawing, settings, lams, outdir, dialect=dialect_name, jobs=jobs, progress=show)
    if as_json:
        b = cal.best
        emit_json(
            {
                "drawing": str(drawing),
                "dialect": dialect_name,
                "picture": str(cal.picture),
                "table": str(outdir / "calibration.csv"),
                "points": [
                    {
                        "lambda": p.lam,
                        "stages": list(p.stages),
                        "delta": None if p.failed else p.delta,
                        "porosity": None if p.failed else p.porosity,
                        "porosity_error": None if p.failed else p.porosity_error,
                        "cycles": p.cycles,
                        "stop_reason": p.stop_reason,
                        "error": p.error or None,
                    }
                    for p in cal.points
                ],
                "recommended": {"lambda": b.lam, "stages": list(b.stages)},
                "lambda_zero": cal.lam_zero,
            }
        )
        return
    for line in cal.table():
        typer.echo(line)
    typer.echo(f"table: {outdir / 'calibration.csv'}")
    for p in cal.failed:
        warn(f"calibrate: lambda = {p.lam:.4g} failed and is left out of the fit: {p.error}")
    b = cal.best
    stages = ", ".join(f"{x:.4g}" for x in b.stages)
    typer.echo(
        f"recommended: lambda = {b.lam:.4g}, stages = [{stages}] (delta {b.delta:.3f} %, "
        f"porosity error {b.porosity_error:.4f}); picture {cal.picture}"
    )
    if cal.lam_zero is not None:
        z = ", ".join(f"{x:.4g}" for x in scaled_stages(settings.packing.stages, cal.lam_zero))
        typer.echo(
            f"delta crosses zero at lambda = {cal.lam_zero:.4g} (interpolated; stages = [{z}])"
        )
