"""``cad2pfc replay`` and ``cad2pfc validate``: the built-in DEM replays a script, and measures
it against the plan."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from cad2pfc.cli._common import (
    ECHO_LINES,
    HELP_FAIL,
    FishBudgetOpt,
    JsonOpt,
    QuietOpt,
    RanksOpt,
    ThreadsOpt,
    VerboseOpt,
    app,
    default_out,
    emit_json,
    guarded,
    safe,
    say,
    summary_line,
    warn,
)
from cad2pfc.errors import Cad2PfcError

# --- replay (issue 5) --------------------------------------------------------------------------


def _live(show: bool, title: str, planned_stages: int | None = None) -> Any:
    """The live progress display (cad2pfc.live) when ``show``, else a do-nothing context whose
    progress callback is None."""
    import contextlib

    if not show:
        return contextlib.nullcontext(None)
    from cad2pfc.live import LiveProgress

    return LiveProgress(title, planned_stages, force=True)


@app.command("replay")
@guarded
def replay_cmd(
    script: Annotated[Path, typer.Argument(help="PFC2D script (.dat classic, .p2dat PFC 6/7/9).")],
    max_cycles: Annotated[
        int, typer.Option("--max-cycles", min=0, help="Stop after this many cycles.")
    ] = 5_000_000,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output directory (default: <script stem>-replay)."),
    ] = None,
    progress: Annotated[
        bool | None,
        typer.Option(
            "--progress/--no-progress",
            help="Live progress on stderr (default: when stderr is a terminal).",
        ),
    ] = None,
    skip_unsupported: Annotated[
        bool,
        typer.Option(
            "--skip-unsupported", help="Warn about unsupported lines instead of stopping."
        ),
    ] = False,
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Only parse the script and the files it calls; list malformed/unsupported lines.",
        ),
    ] = False,
    fish_budget: FishBudgetOpt = None,
    threads: ThreadsOpt = 1,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
    dialect: Annotated[
        str | None,
        typer.Option(
            "--dialect",
            help="pfc4 (classic 4.0), pfc5 (PFC 5.0) or pfc7 (PFC 6/7/9); default: "
            "from the script's content (the extension breaks a tie).",
        ),
    ] = None,
    strict_domain: Annotated[
        bool,
        typer.Option(
            "--strict-domain",
            help="Classic scripts: stop when a ball leaves the walls' bounding "
            "box (default: a warning; PFC lets it coast).",
        ),
    ] = False,
) -> None:
    """Replay SCRIPT in the built-in DEM and write the final state, FISH output and histories."""
    from cad2pfc.replay import ReplayOptions, check_script, replay_script, write_outputs

    if check:
        rep = check_script(
            script, ReplayOptions(skip_unsupported=True, fish_budget=fish_budget, dialect=dialect)
        )
        if as_json:
            emit_json(
                {
                    "script": str(script),
                    "dialect": rep.dialect,
                    "supported": rep.supported,
                    "unsupported": rep.unsupported,
                    "problems": list(rep.problems),
                }
            )
        else:
            for line in rep.problems:
                typer.echo(line)
            typer.echo(
                f"{script}: {rep.dialect}: {rep.supported} lines supported, "
                f"{rep.unsupported} malformed or unsupported"
            )
        if rep.unsupported:
            raise typer.Exit(1)
        return
    out_dir = out if out is not None else default_out(script, "replay")
    show = progress if progress is not None else sys.stderr.isatty()
    with _live(show, f"replay {script.name}") as live:
        opts = ReplayOptions(
            max_cycles=max_cycles,
            fish_budget=fish_budget,
            threads=threads,
            skip_unsupported=skip_unsupported,
            out_dir=out_dir,
            progress=live,
            dialect=dialect,
            strict_domain=strict_domain,
        )
        try:
            res = replay_script(script, opts)
        except Cad2PfcError as exc:
            partial = getattr(exc, "partial", None)
            if partial is None:
                raise
            # what the run reached goes into a folder of its own, never mixed into OUT
            where = out_dir.with_name(out_dir.name + "-partial")
            try:
                write_outputs(partial, where)
            except Cad2PfcError:
                raise exc from None
            err = Cad2PfcError(f"{exc}; partial results in {where}")
            err.exit_code = exc.exit_code
            raise err from None
    echo = not as_json and (verbose or (len(res.output) <= ECHO_LINES and not quiet))
    if echo:
        for line in res.output:
            typer.echo(safe(line))
    for w in res.warnings:
        warn(w)
    write_outputs(res, out_dir)
    share = res.fish_seconds / res.cycle_seconds if res.cycle_seconds > 0 else 0.0
    if as_json:
        emit_json(
            {
                "script": str(script),
                "dialect": res.dialect,
                "stop_reason": res.stop_reason,
                "cycles": res.cycles,
                "seconds": round(res.elapsed, 2),
                "fish_share": round(share, 3),
                "balls": int(res.world.n_balls),
                "walls": len(res.wall_facets),
                "out": str(out_dir),
                "printed": list(res.output),
                "warnings": list(res.warnings),
            }
        )
    else:
        if res.output and not echo:
            say(
                f"{script}: the script printed {len(res.output)} lines, not shown (in "
                f"{out_dir / 'out.txt'}; -v shows them)",
                quiet,
            )
        say(
            f"{script}: {res.stop_reason} after {res.cycles:,} cycles in {res.elapsed:.1f} s "
            f"(FISH {100 * share:.0f} % of cycle time); {res.world.n_balls} balls, "
            f"{len(res.wall_facets)} walls; results in {out_dir}",
            quiet,
        )
    if res.stop_reason == "interrupted":
        raise typer.Exit(130)
    if res.stop_reason != "completed":
        raise typer.Exit(1)


# --- validate / calibrate (issue 6) ------------------------------------------------------------


def run_validation(
    script: Path,
    out: Path,
    config: Path | None = None,
    plan: Any = None,
    progress: bool | None = None,
    as_json: bool = False,
    quiet: bool = False,
    snapshots: int = 0,
    fish_budget: int | None = None,
    threads: int = 1,
    ranks: int = 1,
) -> dict[str, Any]:
    """Replay + validate ``script`` and print the summary (nothing but warnings with
    ``as_json``: the caller prints the returned dict). Shared by ``validate`` and
    ``build --verify``; the caller exits 1 when ``result["passed"]`` is false."""
    from cad2pfc.config import load_settings
    from cad2pfc.replay import ReplayOptions
    from cad2pfc.report.validate import validate_script

    if config is not None:  # a bad --config fails before the replay writes into OUT
        load_settings(config)
    show = progress if progress is not None else sys.stderr.isatty()
    stages = len(plan.stages) if plan is not None else _planned_stages(script)
    with _live(show, f"validate {script.name}", stages) as live:
        opts = ReplayOptions(
            out_dir=out,
            progress=live,
            snapshot_every=snapshots,
            fish_budget=fish_budget,
            threads=threads,
        )
        v = validate_script(script, out, config, plan=plan, options=opts, ranks=ranks)
    for w in v.report.warnings:
        warn(w)
    result = {
        "script": str(script),
        "passed": bool(v.report.passed),
        "replay_seconds": round(v.elapsed, 2),
        "report": str(out / "report.md"),
        "files": [str(f) for f in v.files],
        "criteria": [
            {
                "label": c.label,
                "value": c.value,
                "op": c.op,
                "threshold": c.threshold,
                "unit": c.unit,
                "passed": c.passed,
            }
            for c in v.report.criteria
        ],
    }
    if as_json:
        return result
    say(f"{script}: replayed in {v.elapsed:.1f} s; report in {out / 'report.md'}", quiet)
    for line in v.report.summary_lines():
        if not quiet or line.startswith(("FAIL", "overall")):
            typer.echo(summary_line(line))
    if not v.report.passed:
        typer.echo(f"cad2pfc: {HELP_FAIL}", err=True)
    return result


def _planned_stages(script: Path) -> int | None:
    """The stage count of ``plan.json`` beside ``script`` (for the progress display only)."""
    try:
        from cad2pfc.plan_json import plan_json_name

        data = json.loads((script.parent / plan_json_name(script.name)).read_text(encoding="utf-8"))
        return len(data["schedule"]["stages"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


@app.command("validate")
@guarded
def validate_cmd(
    script: Annotated[
        Path,
        typer.Argument(
            help="A PFC2D script (.dat or .p2dat); plan.json beside it supplies the targets."
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Output directory "
            "(default: <script stem>-validate in the current "
            "folder, never inside the script's folder).",
        ),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(
            "--config",
            "-c",
            help="Settings TOML whose targets and [report] thresholds replace plan.json's.",
        ),
    ] = None,
    progress: Annotated[
        bool | None, typer.Option("--progress/--no-progress", help="Replay progress on stderr.")
    ] = None,
    fish_budget: FishBudgetOpt = None,
    threads: ThreadsOpt = 1,
    ranks: RanksOpt = 1,
    snapshots: Annotated[
        int,
        typer.Option(
            "--snapshots",
            min=0,
            help="ParaView time series: the balls every N steps (particles.pvd; 0: off).",
        ),
    ] = 0,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
) -> None:
    """Replay SCRIPT, measure porosity, homogeneity, stress, contacts, delta and the release
    test against their thresholds; write report.md/json, pictures and ParaView files.
    Exit 0: all pass; 1: a criterion fails; 2: bad input."""
    res = run_validation(
        script,
        out if out is not None else default_out(script, "validate"),
        config,
        progress=progress,
        as_json=as_json,
        quiet=quiet,
        snapshots=snapshots,
        fish_budget=fish_budget,
        threads=threads,
        ranks=ranks,
    )
    if as_json:
        emit_json(res)
    if not res["passed"]:
        raise typer.Exit(1)
