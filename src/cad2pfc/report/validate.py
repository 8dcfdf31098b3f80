"""``cad2pfc validate SCRIPT``: replay a script, measure the result, write the report and pictures.

Steps: (1) replay the script text in the built-in DEM (:func:`cad2pfc.replay.replay_script`);
(2) find what the drawing asked for (:mod:`cad2pfc.model_info`: the Plan in memory, else
``<script name>.plan.json`` beside the script (or a legacy ``plan.json`` written for it), else
the script's walls with default targets and a warning);
(3) copy the final state (:class:`Snapshot`); (4) run the release test on a copy of the world;
(5) :func:`cad2pfc.report.make_report`; (6) write ``report.json``, ``report.md``, ``packing.png``,
``forces.png``, ``porosity.png``, ``servo.png``, ``particles.vtu`` and ``walls.vtu`` into the
output directory. The library never prints; the CLI shows the summary and sets the exit code.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np

from cad2pfc.config import load_settings
from cad2pfc.errors import ConfigError, ScriptError
from cad2pfc.outputs import check_folder
from cad2pfc.report import metrics as M
from cad2pfc.report.assess import Report, make_report
from cad2pfc.report.model_info import (
    ModelInfo,
    ball_materials,
    from_plan,
    from_plan_json,
    from_walls,
    local_walls,
    snapshot,
)
from cad2pfc.report.release import release_test
from cad2pfc.report.write import write_report

if TYPE_CHECKING:  # pragma: no cover
    from cad2pfc.lammps_read import LammpsRun
    from cad2pfc.replay.api import ReplayOptions, ReplayResult

# what validate_result measures: a replay, or a LAMMPS run read back (replay-result shaped)
RunResult = Union["ReplayResult", "LammpsRun"]

MAX_PLAN_BYTES = 256 * 1024 * 1024  # a larger plan file is refused before it is read


@dataclass(frozen=True)
class Validation:
    report: Report
    out_dir: Path
    files: tuple[Path, ...]
    elapsed: float  # replay seconds


def default_out(script: Path) -> Path:
    """The default output folder of ``validate``: ``<script stem>-validate`` in the current
    folder, never inside the script's own folder (a downloaded package is untrusted: links planted
    there must not receive the report)."""
    return Path(f"{Path(script).stem}-validate")


def planned_model(script: Path, config: Path | None = None, plan: Any = None) -> ModelInfo | None:
    """What the drawing asked for, known before the replay: the plan in memory, or ``plan.json``
    beside the script (it must have been written for this script). ``None``: there is no
    ``plan.json``, so the boundary must be rebuilt from the script's walls after the replay
    (that needs ``config`` for the targets). ``config`` replaces the targets and thresholds."""
    from cad2pfc.plan_json import plan_json_name

    pj = script.parent / plan_json_name(script.name)
    if not pj.exists() and not pj.is_symlink() and (script.parent / "plan.json").exists():
        pj = script.parent / "plan.json"  # written by an older cad2pfc
    if plan is not None:
        info = from_plan(plan)
    elif pj.exists():
        if not pj.is_file():
            raise ConfigError(
                f"{pj}: is not a file (expected the plan.json written by 'cad2pfc build')"
            )
        if pj.stat().st_size > MAX_PLAN_BYTES:
            raise ConfigError(
                f"{pj}: {pj.stat().st_size:,} bytes, more than the limit of "
                f"{MAX_PLAN_BYTES:,} bytes for a plan file"
            )
        info = from_plan_json(pj, script=script.name)
    elif config is None:
        raise ConfigError(
            f"{script}: no plan.json for it ({pj.name}) beside the script, so the "
            "targets are unknown; build it with 'cad2pfc build', or pass --config F "
            "with the settings (porosity, servo stress, [report] thresholds)"
        )
    else:
        load_settings(config)  # a bad file is reported before the replay runs
        return None
    if config is not None:
        from dataclasses import replace

        info = replace(info, settings=load_settings(config))
    return info


def _trace(result: RunResult, model: ModelInfo) -> dict[str, np.ndarray]:
    """The replay's trace, its per-wall stress rescaled from force / facet length (the facet is
    extended past convex corners) to force / D, the drawn length of eq. 7."""
    tr = {k: np.asarray(v) for k, v in result.trace.items()}
    ws, ids = tr.get("wall_stress"), tr.get("wall_id")
    if ws is None or ids is None or ws.ndim != 2 or ws.shape[1] != len(ids):
        return tr
    drawn = dict(zip(model.wall_ids.tolist(), model.wall_lengths.tolist(), strict=True))
    init = dict(result.initial_walls)  # lengths: origin irrelevant
    scale = np.ones(len(ids))
    for k, wid in enumerate(np.asarray(ids).tolist()):
        if wid in init and wid in drawn and drawn[wid] > 0:
            p1, p2 = (np.asarray(p, float) for p in init[wid])
            scale[k] = float(np.hypot(*(p2 - p1))) / drawn[wid]
    tr["wall_stress"] = ws * scale[None, :]
    return tr


def _porosity_history(result: RunResult) -> tuple[np.ndarray, np.ndarray] | None:
    for name, h in result.histories.items():
        if "poro" in str(name).lower():
            a = np.asarray(h, float).reshape(-1, 2)
            return a[:, 0], a[:, 1]
    return None


def validate_result(
    result: RunResult,
    model: ModelInfo,
    out_dir: Path,
    *,
    release: bool = True,
    pictures: bool = True,
) -> Validation:
    """Measure a replay result (or a LAMMPS run read back) against ``model`` and write
    everything into ``out_dir``."""
    from cad2pfc.lammps_read import LammpsRun
    from cad2pfc.report import history_plots, plots, vtk_out

    check_folder(out_dir)
    st = model.settings
    o = model.origin
    poly = model.model()
    init = local_walls(result.initial_walls, o)
    replay = None if isinstance(result, LammpsRun) else result
    if replay is None:  # a LAMMPS run read back (lammps_read.py): measured there
        measured = result.measured  # type: ignore[union-attr]
        snap, rel = measured[0], (measured[1] if release else None)
    else:
        world = replay.world
        groups = replay.ball_groups or [()] * int(world.n_balls)
        mats = ball_materials(groups, model.materials(), st.zones.default_material)
        snap = snapshot(world, mats, o)
        rel = release_test(world, poly, st.report.release_cycles, origin=o) if release else None
    script = Path(result.script)
    meta = {
        "script": script.name,
        "dialect": result.dialect,
        "cycles": result.cycles,
        "stop_reason": result.stop_reason,
        "replay_seconds": round(float(result.elapsed), 1),
    }
    notes = [str(w) for w in result.warnings]
    bonds = replay.bonds if replay is not None else ()
    if bonds:
        removed = rel.bonds_removed if rel is not None else 0
        notes.append(
            f"{len(bonds)} bond commands (parallel bonds or other unsupported bond "
            "forms) were recorded by the replay but not simulated; the release test "
            f"removed the {removed} simulated contact bonds only"
        )
    report = make_report(
        model, snap, initial_walls=init, release=rel, meta=meta, warnings=tuple(notes)
    )
    files: list[Path] = []
    pics: dict[str, str] = {}
    if pictures:
        from cad2pfc.colours import material_colours

        zones = [(m, M.make_polygon(ring).buffer(0).intersection(poly)) for m, ring in model.zones]
        por = report.data["porosity"]
        verdict = "PASS" if report.passed else "FAIL"
        title = (
            f"{script.name} ({meta['dialect']}): {len(snap.radius)} balls, porosity "
            f"{por['achieved']:.4f} (target {por['target']:.4g}) - {verdict}"
        )
        pics["packing"] = plots.packing_png(
            out_dir / "packing.png",
            snap.pos,
            snap.radius,
            snap.material,
            poly,
            snap.wall_p1,
            snap.wall_p2,
            zones,
            title=title,
            origin=o,
            colours=material_colours(st, snap.material),
            escaped=list(zip(rel.escaped_start, rel.escaped_end, strict=True)) if rel else (),
            causes=rel.escaped_cause if rel else (),
        ).name
        pics["forces"] = plots.forces_png(
            out_dir / "forces.png",
            snap.pos,
            snap.radius,
            snap.c_i,
            snap.c_j,
            snap.c_wall,
            snap.c_fn,
            snap.c_point,
            poly,
            origin=o,
        ).name
        lp = M.local_porosity(
            snap.pos, snap.radius, poly, st.report.circle_radius * st.packing.r_max
        )
        bands = [
            (b["from"], b["to"], b["porosity"]) for b in report.data["homogeneity"]["wall_distance"]
        ]
        pics["porosity"] = plots.porosity_png(
            out_dir / "porosity.png",
            lp.centres,
            lp.porosity,
            lp.radius,
            poly,
            st.packing.porosity,
            bands,
            origin=o,
            spacing=lp.spacing,
        ).name
        pics["servo"] = history_plots.servo_png(
            out_dir / "servo.png",
            _trace(result, model),
            st.servo.stress,
            st.servo.tolerance,
            _porosity_history(result),
            st.packing.porosity,
            area=float(poly.area),
            stage_cap=st.equilibrium.stage_cycle_cap,
            eq_ratio=st.equilibrium.ratio,
        ).name
        pics["grading"] = plots.grading_png(
            out_dir / "grading.png", snap.radius, st.packing.r_min, st.packing.r_max
        ).name
        files += [out_dir / p for p in pics.values()]
    from cad2pfc.colours import material_colours

    names = vtk_out.write_particles(
        out_dir / "particles.vtu",
        snap.ids,
        snap.pos + o,
        snap.radius,
        snap.material,
        snap.vel,
        snap.force,
        colours=material_colours(st, snap.material),
    )
    vtk_out.write_walls(
        out_dir / "walls.vtu", snap.wall_ids, snap.wall_p1 + o, snap.wall_p2 + o, snap.wall_force
    )
    vtk_out.write_contacts(
        out_dir / "contacts.vtu",
        snap.pos + o,
        snap.c_i,
        snap.c_j,
        snap.c_wall,
        snap.c_fn,
        snap.c_force,
        snap.c_normal,
        snap.c_point + o,
    )
    files += [out_dir / "particles.vtu", out_dir / "walls.vtu", out_dir / "contacts.vtu"]
    extra = {
        "vtk": {
            "particles": "particles.vtu",
            "walls": "walls.vtu",
            "contacts": "contacts.vtu",
            "materials": list(names),
        }
    }
    series = replay.snapshots if replay is not None else ()
    if series:
        files += vtk_out.write_series(out_dir / "series", out_dir / "particles.pvd", series)
        extra["vtk"]["series"] = "particles.pvd"
    files += list(write_report(report, out_dir, pics, extra))
    return Validation(report, out_dir, tuple(files), float(result.elapsed))


def validate_script(
    script: Path,
    out_dir: Path | None = None,
    config: Path | None = None,
    *,
    plan: Any = None,
    options: ReplayOptions | None = None,
    release: bool = True,
    pictures: bool = True,
    ranks: int = 1,
) -> Validation:
    """Replay ``script`` and validate it (see the module docstring). ``ranks``: the MPI ranks
    LAMMPS runs a ``lammps`` deck on when its dumps are missing (a PFC script refuses K > 1)."""
    from cad2pfc.replay import ReplayOptions, replay_script

    script = Path(script)
    if not script.is_file():
        raise ScriptError(f"{script}: no such script file")
    if script.suffix.lower() == ".dxf":
        raise ScriptError(
            f"{script}: this is a drawing, not a PFC script; run "
            f"'cad2pfc build {script} --verify' instead"
        )
    out = Path(out_dir) if out_dir is not None else default_out(script)
    check_folder(out)  # a link planted in the way fails before the replay runs
    if options is None:
        options = ReplayOptions(out_dir=out)
    model = planned_model(script, config, plan)
    from cad2pfc.lammps_read import is_lammps_deck, read_lammps_deck

    if is_lammps_deck(script):  # the lammps dialect: read its dumps (run LAMMPS if absent)
        if model is None:
            raise ScriptError(f"{script}: a LAMMPS deck needs the plan.json written beside it")
        return validate_result(
            read_lammps_deck(script, model, ranks=ranks),
            model,
            out,
            release=release,
            pictures=pictures,
        )
    if ranks > 1:
        raise ScriptError(
            f"{script}: --ranks {ranks} applies to LAMMPS decks (build -d lammps); "
            "the replay of a PFC script uses --threads"
        )
    result = replay_script(script, options)
    if result.stop_reason == "interrupted":  # Ctrl-C stops the command, not only the replay
        raise KeyboardInterrupt
    if model is None:  # a hand-written script: its walls as created are the boundary
        assert config is not None
        model = from_walls(
            result.initial_walls, load_settings(config), np.asarray(result.world.pos)
        )
    if release and options.progress is not None:
        from cad2pfc.replay import Progress

        ratio = float(result.world.mean_unbalanced_ratio()) if result.world.n_balls else 0.0
        options.progress(
            Progress(
                0,
                None,
                result.cycles,
                0.0,
                None,
                ratio,
                "release test",
                stage="release test (walls removed; then the pictures)",
                elapsed=float(result.elapsed),
            )
        )
    return validate_result(result, model, out, release=release, pictures=pictures)
