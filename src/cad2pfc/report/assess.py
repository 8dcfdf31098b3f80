"""Stage 6: the validation report — every metric of the final state against its threshold.

``make_report(model, snap, ...)`` is pure: it measures (:mod:`cad2pfc.metrics`), compares each
measured value with its threshold from ``Settings.report`` and returns a frozen :class:`Report`.
``write_report(report, out_dir)`` (:mod:`.write`) writes ``report.json`` (stable keys, documented in
``docs/report-metrics.md``) and ``report.md`` (pictures embedded, every metric explained).

Conventions: SI units; stresses compression-positive in Pa (unit thickness); porosities are area
porosities; overlaps are fractions of the smaller radius; δ in percent. A criterion whose value
cannot be measured (e.g. no measurement circle fits inside a small model) has ``passed = None``,
is shown as "n/a" and does not fail the report, but its reason is listed among the warnings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike

from cad2pfc.report import metrics as M
from cad2pfc.report.criteria import CRITERIA
from cad2pfc.report.model_info import ModelInfo, Snapshot
from cad2pfc.report.release import ReleaseResult

SCHEMA = "cad2pfc-report/1"


@dataclass(frozen=True)
class Criterion:
    key: str
    label: str
    value: float
    threshold: float
    op: str
    unit: str
    passed: bool | None  # None: could not be measured


@dataclass(frozen=True)
class Report:
    passed: bool
    criteria: tuple[Criterion, ...]
    data: dict[str, Any]  # every number, the report.json body
    warnings: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        body = {
            "schema": SCHEMA,
            "passed": self.passed,
            "criteria": [c.__dict__ | {"value": _num(c.value)} for c in self.criteria],
        }
        body.update(self.data)
        body["warnings"] = list(self.warnings)
        return jsonable(body)

    def summary_lines(self) -> list[str]:
        out = []
        for c in self.criteria:
            mark = {True: "PASS", False: "FAIL", None: "n/a "}[c.passed]
            out.append(
                f"{mark}  {c.label:34s} {_fmt(c.value):>10s} {c.op} {_fmt(c.threshold)}"
                f" {c.unit if c.unit != '-' else ''}".rstrip()
            )
        out.append(
            f"overall: {'PASS' if self.passed else 'FAIL'} "
            f"({sum(c.passed is False for c in self.criteria)} failing)"
        )
        return out


def _fmt(v: float) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if float(v).is_integer() and abs(v) < 1e6:
        return str(int(v))
    return f"{v:.4g}"


def _num(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def jsonable(obj: Any) -> Any:
    """JSON-ready: numpy -> python, NaN/inf -> None, tuples -> lists."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    return _num(obj)


def _effective_zones(model: ModelInfo, area: shapely.Geometry) -> list[tuple[str, Any]]:
    """Each zone's part of the model where its material applies (earlier zones win)."""
    out, taken = [], shapely.Polygon()
    for name, ring in model.zones:
        g = M.make_polygon(ring).buffer(0).intersection(area)
        eff = g.difference(taken)
        taken = taken.union(g)
        out.append((name, eff))
    return out


def _stress(snap: Snapshot, area: float, select: np.ndarray | None = None) -> M.StressTensor:
    return M.love_weber_stress(
        snap.pos, snap.c_i, snap.c_j, snap.c_wall, snap.c_force, snap.c_point, area, select
    )


def measured_delta(
    model: ModelInfo,
    wall_ids: np.ndarray,
    wall_p1: np.ndarray,
    initial_walls: dict[int, tuple[Any, Any]],
) -> tuple[float, float, dict[int, float], list[int]]:
    """δ of eq. 17 from the walls' movement since the script created them (eqs. 14-15).

    Normals and lengths D are the drawn ones (``model``), falling back to the created segment.
    Returns (ΔS, δ %, Δl per wall id, ids of created walls that no longer exist)."""
    ids = [int(w) for w in np.asarray(wall_ids).tolist()]
    normals = dict(zip(model.wall_ids.tolist(), model.wall_normals, strict=True))
    lengths = dict(zip(model.wall_ids.tolist(), model.wall_lengths.tolist(), strict=True))
    idx = [k for k, w in enumerate(ids) if w in initial_walls]
    missing = sorted(set(initial_walls) - set(ids))
    if not idx:
        return math.nan, math.nan, {}, missing
    wid = [ids[k] for k in idx]
    p0 = np.array([np.asarray(initial_walls[w][0], float) for w in wid])
    p0b = np.array([np.asarray(initial_walls[w][1], float) for w in wid])
    nin = M.inward_normals(p0, p0b)
    nrm = np.array([normals.get(w, nin[k]) for k, w in enumerate(wid)])
    lens = np.array([lengths.get(w, float(np.hypot(*(p0b[k] - p0[k])))) for k, w in enumerate(wid)])
    p1 = np.asarray(wall_p1, float)[idx]
    dl = M.wall_normal_increments(p0, p1, nrm)
    ds, delta = M.boundary_delta(p0, p1, nrm, lens, model.area)
    return ds, delta, dict(zip(wid, dl.tolist(), strict=True)), missing


def make_report(
    model: ModelInfo,
    snap: Snapshot,
    *,
    initial_walls: dict[int, tuple[Any, Any]] | None = None,
    release: ReleaseResult | None = None,
    meta: dict[str, Any] | None = None,
    warnings: tuple[str, ...] = (),
) -> Report:
    """Measure the final state ``snap`` against the drawn ``model``; see the module docstring."""
    st = model.settings
    th = st.report
    warn = list(model.warnings) + list(warnings)
    poly = model.model()
    xy, r = snap.pos, snap.radius
    target = st.packing.porosity
    n_ach = M.porosity_in(xy, r, poly)
    data: dict[str, Any] = {
        "run": dict(meta or {}) | {"balls": int(len(r)), "walls": int(len(snap.wall_ids))},
        "model": {
            "source": model.source,
            "area": model.area,
            "origin": model.origin,
            "n_planned": model.n_planned,
            "lambda": model.lam,
        },
    }
    if model.n_planned is not None and model.n_planned != len(r):
        warn.append(f"the plan has {model.n_planned} balls but the final state holds {len(r)}")
    # --- porosity --------------------------------------------------------------------------
    parts = []
    for name, ring in model.regions:
        g = M.make_polygon(ring).buffer(0).intersection(poly)
        n = M.porosity_in(xy, r, g) if g.area > 0 else math.nan
        parts.append(
            {
                "kind": "region",
                "name": name,
                "area": g.area,
                "porosity": n,
                "error": abs(n - target),
            }
        )
    zones = _effective_zones(model, poly)
    for name, g in zones:
        n = M.porosity_in(xy, r, g) if g.area > 0 else math.nan
        parts.append(
            {"kind": "zone", "name": name, "area": g.area, "porosity": n, "error": abs(n - target)}
        )
    errs = [p["error"] for p in parts if math.isfinite(p["error"])]
    data["porosity"] = {
        "target": target,
        "achieved": n_ach,
        "error": abs(n_ach - target),
        "predicted": model.porosity_predicted,
        "parts": parts,
    }
    # --- homogeneity -----------------------------------------------------------------------
    rc = th.circle_radius * st.packing.r_max
    lp = M.local_porosity(xy, r, poly, rc)
    bands = M.porosity_vs_wall_distance(
        xy, r, poly, width=2 * float(np.mean(r)) if len(r) else st.packing.r_max, bands=6
    )
    if not len(lp.porosity):
        warn.append(
            f"homogeneity: no measurement circle of radius {rc:.3g} m fits inside the "
            "model; lower report.circle_radius"
        )
    data["homogeneity"] = {
        "circle_radius": rc,
        "grid_spacing": lp.spacing,
        "circles": len(lp.porosity),
        "excluded_cut_by_wall": lp.excluded,
        "mean": lp.mean,
        "std": lp.std,
        "cov": lp.cov,
        "worst": (
            {
                "x": lp.centres[lp.worst_index, 0],
                "y": lp.centres[lp.worst_index, 1],
                "porosity": lp.worst,
            }
            if lp.worst_index >= 0
            else None
        ),
        "wall_distance": [{"from": a, "to": b, "porosity": n} for a, b, n in bands],
    }
    # --- stress ----------------------------------------------------------------------------
    req = st.servo.stress
    lengths = dict(zip(model.wall_ids.tolist(), model.wall_lengths.tolist(), strict=True))
    walls = []
    for k, wid in enumerate(snap.wall_ids.tolist()):
        d = lengths.get(wid, float(np.hypot(*(snap.wall_p2[k] - snap.wall_p1[k]))))
        s = float(np.hypot(*snap.wall_force[k])) / d
        walls.append({"id": wid, "length": d, "stress": s, "error": abs(s - req) / req})
    wall_err = max((w["error"] for w in walls), default=math.nan)
    shapely.prepare(poly)
    in_model = shapely.contains_xy(poly, xy[:, 0], xy[:, 1]) if len(r) else np.zeros(0, bool)
    sig = _stress(snap, model.area, in_model)
    zstress = []
    for name, g in zones:
        if g.area <= 0:
            continue
        shapely.prepare(g)
        sel = shapely.contains_xy(g, xy[:, 0], xy[:, 1])
        zs = _stress(snap, g.area, sel)
        zstress.append(
            {
                "name": name,
                "balls": int(sel.sum()),
                "mean": zs.mean,
                "deviator": zs.deviator,
                "sigma": zs.sigma,
            }
        )
    data["stress"] = {
        "required": req,
        "tolerance": st.servo.tolerance,
        "walls": walls,
        "wall_error_max": wall_err,
        "wall_error_mean": float(np.mean([w["error"] for w in walls])) if walls else math.nan,
        "assembly": {
            "sigma": sig.sigma,
            "mean": sig.mean,
            "deviator": sig.deviator,
            "principal": sig.principal,
            "mean_error": abs(sig.mean - req) / req,
            "deviator_ratio": sig.deviator / req,
        },
        "zones": zstress,
    }
    # --- contacts --------------------------------------------------------------------------
    rj: ArrayLike = (
        np.where(snap.c_wall, np.nan, r[np.where(snap.c_wall, 0, snap.c_j)]) if len(r) else []
    )
    ov = M.overlap_stats(snap.c_overlap, r[snap.c_i] if len(r) else [], rj, snap.c_wall)
    co = M.coordination(len(r), snap.c_i, snap.c_j, snap.c_wall, snap.c_overlap)
    bb = (~snap.c_wall) & (snap.c_overlap > 0)
    fab = M.fabric_tensor(snap.c_normal[bb])
    data["contacts"] = {
        "active": ov.contacts,
        "overlap_mean": ov.mean,
        "overlap_max": ov.max,
        "overlap_mean_ball_ball": ov.mean_ball_ball,
        "overlap_max_ball_ball": ov.max_ball_ball,
        "coordination": co.mean,
        "coordination_without_floaters": co.mean_without_floaters,
        "floaters": co.floaters,
        "floater_fraction": co.floater_fraction,
        "floater_rule": "fewer than 2 active contacts (ball-ball and ball-wall)",
        "fabric": {
            "tensor": fab.tensor,
            "eigenvalues": fab.eigenvalues,
            "anisotropy": fab.anisotropy,
            "direction_deg": fab.direction_deg,
        },
    }
    data["equilibrium"] = {
        "mean_unbalanced": snap.mean_unbalanced,
        "max_unbalanced": snap.max_unbalanced,
        "kinetic_energy": snap.kinetic_energy,
    }
    # --- delta (eqs. 14-17) ----------------------------------------------------------------
    delta = math.nan
    if initial_walls:
        ds, delta, incs, missing = measured_delta(model, snap.wall_ids, snap.wall_p1, initial_walls)
        if missing:
            warn.append(f"delta: walls {missing[:10]} were deleted by the script; not counted")
        data["delta"] = {
            "area_change": ds,
            "percent": delta,
            "predicted": model.delta_predicted,
            "wall_increments": incs,
        }
    else:
        data["delta"] = {"area_change": None, "percent": None, "predicted": model.delta_predicted}
        warn.append("delta: the initial wall positions are unknown")
    # --- release ---------------------------------------------------------------------------
    data["release"] = release.__dict__ if release is not None else None
    # --- criteria --------------------------------------------------------------------------
    values = {
        "porosity_error": abs(n_ach - target),
        "zone_porosity_error": max(errs) if errs else math.nan,
        "homogeneity_cov": lp.cov,
        "wall_stress_error": wall_err,
        "mean_stress_error": abs(sig.mean - req) / req,
        "deviator_ratio": sig.deviator / req,
        "overlap_mean": ov.mean,
        "overlap_max": ov.max,
        "floater_fraction": co.floater_fraction,
        "coordination": co.mean_without_floaters,
        "fabric_anisotropy": fab.anisotropy,
        "unbalanced_ratio": snap.mean_unbalanced,
        "delta": delta,
        "release_escapes": float(release.escaped) if release else math.nan,
    }
    stop = (meta or {}).get("stop_reason")
    crit = []
    if stop not in (None, "completed"):
        warn.append(f"the replay stopped early ({stop}): the numbers describe the state reached")
        crit.append(Criterion("completed", "script ran to completion", 0.0, 1.0, ">=", "-", False))
    for doc in CRITERIA:
        v = float(values[doc.key])
        t = float(getattr(th, doc.setting))
        ok = None if not math.isfinite(v) else (v <= t if doc.op == "<=" else v >= t)
        if ok is None and doc.key != "zone_porosity_error":
            warn.append(f"{doc.label}: not measurable")
        crit.append(Criterion(doc.key, doc.label, v, t, doc.op, doc.unit, ok))
    passed = all(c.passed is not False for c in crit)
    return Report(passed, tuple(crit), data, tuple(dict.fromkeys(warn)))
