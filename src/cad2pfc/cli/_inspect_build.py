"""``cad2pfc inspect`` and ``cad2pfc build`` (with ``--verify`` and ``--tune``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from cad2pfc.cli._common import (
    ConfigOpt,
    Dialect,
    DialectOpt,
    DrawingArg,
    FishBudgetOpt,
    JsonOpt,
    QuietOpt,
    RanksOpt,
    SeedOpt,
    ThreadsOpt,
    UnitsOpt,
    VerboseOpt,
    app,
    default_out,
    emit_json,
    guarded,
    say,
    warn,
)

# --- inspect (issue 2) -------------------------------------------------------------------------


@app.command("inspect")
@guarded
def inspect_cmd(
    drawing: DrawingArg,
    config: ConfigOpt = None,
    units: UnitsOpt = None,
    seed: SeedOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Print what was read from DRAWING and the packing plan (areas, walls, regions, N, stages).
    A MAT_<name> layer without a [materials.<name>] table is shown with a warning and a settings
    snippet to paste (build refuses until the table exists)."""
    from cad2pfc.inspect import format_text, inspect_drawing

    summary = inspect_drawing(drawing, config, units, {"packing.seed": seed})
    for m in summary.get("missing_materials", ()):
        warn(f"{drawing}: layer MAT_{m} has no [materials.{m}] table; see the snippet below")
    typer.echo(json.dumps(summary, indent=2) if as_json else format_text(summary), nl=as_json)


# --- build (issue 3) ---------------------------------------------------------------------------


@app.command("build")
@guarded
def build_cmd(
    drawing: DrawingArg,
    config: ConfigOpt = None,
    dialect: DialectOpt = Dialect.pfc4,
    outdir: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output directory (default: <drawing stem>-build)."),
    ] = None,
    templates: Annotated[
        Path | None,
        typer.Option("--templates", help="Directory of .j2 files overriding ours file by file."),
    ] = None,
    seed: SeedOpt = None,
    units: UnitsOpt = None,
    verify: Annotated[
        bool,
        typer.Option(
            "--verify",
            help="Then replay and validate the script (as `cad2pfc validate`, report in OUTDIR).",
        ),
    ] = False,
    tune: Annotated[
        bool,
        typer.Option(
            "--tune",
            help="With --verify: when a criterion fails, "
            "adjust the schedule (genesis friction, lambda, m, "
            "equilibrium limits), rebuild and re-verify within the "
            "budget; writes OUTDIR/tuned.toml and tune.json.",
        ),
    ] = False,
    tune_attempts: Annotated[
        int,
        typer.Option(
            "--tune-attempts", min=1, help="Budget: builds + replays, the first included."
        ),
    ] = 6,
    tune_seconds: Annotated[
        float | None,
        typer.Option(
            "--tune-seconds",
            min=1,
            help="Budget: no new attempt once this many seconds would be "
            "exceeded (default: no time limit).",
        ),
    ] = None,
    fish_budget: FishBudgetOpt = None,
    threads: ThreadsOpt = 1,
    ranks: RanksOpt = 1,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
) -> None:
    """Write the PFC2D script, plan.json and geometry.png for DRAWING into OUTDIR."""
    from cad2pfc.errors import ConfigError
    from cad2pfc.pipeline import build, settings_for

    outdir = outdir if outdir is not None else default_out(drawing, "build")
    settings = settings_for(drawing, config, {"packing.seed": seed})
    if tune and not verify:
        raise ConfigError("build: --tune needs --verify (it tunes until the verification passes)")
    if tune:
        run_tuning(
            drawing, outdir, settings, dialect.value, templates, units, tune_attempts, tune_seconds
        )
        return
    res = build(drawing, outdir, settings, dialect=dialect.value, templates=templates, units=units)
    for w in res.warnings:
        warn(w)
    p = res.plan
    info: dict[str, Any] = {
        "script": str(res.script),
        "plan_json": str(res.plan_json),
        "picture": str(res.picture),
        "dialect": dialect.value,
        "walls": len(p.geometry.walls),
        "balls": p.n_total,
        "stages": len(p.stages),
        "warnings": list(res.warnings),
    }
    quiet = quiet or as_json
    say(
        f"{res.script}: {dialect.value} script, {len(p.geometry.walls)} walls, "
        f"{p.n_total} balls, {len(p.stages)} expansion stages",
        quiet,
    )
    say(f"{res.plan_json}\n{res.picture}", quiet)
    if verify:
        from cad2pfc.cli._replay import run_validation

        info["validation"] = run_validation(
            res.script,
            outdir,
            plan=res.plan,
            as_json=as_json,
            quiet=quiet,
            fish_budget=fish_budget,
            threads=threads,
            ranks=ranks,
        )
    if as_json:
        emit_json(info)
    if verify and not info["validation"]["passed"]:
        raise typer.Exit(1)


def run_tuning(
    drawing: Path,
    outdir: Path,
    settings: Any,
    dialect: str,
    templates: Path | None,
    units: str | None,
    attempts: int,
    seconds: float | None,
) -> None:
    """``build --verify --tune``: print every attempt, what it changed and why, and the outcome;
    exit 1 when no attempt in the budget passes."""
    from cad2pfc.tune import Budget, tune

    def show(a: Any) -> None:
        if a.index == 1:
            typer.echo(f"attempt 1: the settings as given ({a.seconds:.0f} s): {a.describe()}")
        else:
            typer.echo(f"attempt {a.index}: {a.change}")
            typer.echo(f"  -> {a.describe()} ({a.seconds:.0f} s)")

    res = tune(
        drawing,
        outdir,
        settings,
        dialect=dialect,
        templates=templates,
        units=units,
        budget=Budget(attempts, seconds),
        progress=show,
    )
    b = res.best
    v = res.validation
    if v is not None:
        for w in v.report.warnings:
            warn(w)
        typer.echo(f"{res.script}: attempt {b.index}, report in {outdir / 'report.md'}")
        for line in v.report.summary_lines():
            typer.echo(line)
    changed = ", ".join(f"{k} = {val!r}" for k, val in b.changes.items()) or "nothing"
    typer.echo(
        f"tune: {res.reason}; best attempt {b.index} of {len(res.attempts)} "
        f"(changed: {changed}); settings in {res.settings_file}, log in {res.log}"
    )
    if res.passed:
        typer.echo(
            f"replay it: cad2pfc build {drawing} -c {res.settings_file} -d {dialect} --verify"
        )
        return
    unmet = ", ".join(res.unmet) or "none"
    typer.echo(
        f"tune: no attempt passed within the budget; could not meet: {unmet}"
        + (f" ({b.error})" if b.error else ""),
        err=True,
    )
    raise typer.Exit(1)
