"""``report.md``: the validation report as Markdown, pictures embedded, every metric explained.

Pure text formatting of the ``report.json`` body; no measurement happens here. Deterministic (no
timestamps, no absolute paths).
"""

from __future__ import annotations

import math
from typing import Any

from cad2pfc.report.assess import Report
from cad2pfc.report.criteria import CRITERIA


def _f(v: Any, digits: int = 4) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.{digits}g}"
    return str(v)


def _table(head: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_f(c) for c in row) + " |" for row in rows]
    return out + [""]


def render_markdown(report: Report, body: dict[str, Any]) -> str:
    run = body.get("run", {})
    L: list[str] = [f"# cad2pfc validation report: {run.get('script', '')}", ""]
    L += [
        f"**Overall: {'PASS' if report.passed else 'FAIL'}** — "
        f"{sum(c.passed is True for c in report.criteria)} pass, "
        f"{sum(c.passed is False for c in report.criteria)} fail, "
        f"{sum(c.passed is None for c in report.criteria)} not measurable.",
        "",
    ]
    L += [
        f"Dialect `{run.get('dialect', '?')}`, {run.get('balls', '?')} balls, "
        f"{run.get('walls', '?')} walls, {run.get('cycles', '?')} cycles "
        f"(stop: {run.get('stop_reason', '?')}). Model data from `{body['model']['source']}`.",
        "",
    ]
    L += ["## Criteria", ""]
    L += _table(
        ["", "criterion", "value", "threshold", "unit"],
        [
            [
                "✅" if c.passed else ("❌" if c.passed is False else "–"),
                c.label,
                c.value,
                f"{c.op} {_f(c.threshold)}",
                c.unit,
            ]
            for c in report.criteria
        ],
    )
    pics = body.get("pictures", {})
    por = body["porosity"]
    L += [
        "## Porosity",
        "",
        f"Target {_f(por['target'])}, achieved {_f(por['achieved'])} "
        f"(error {_f(por['error'])}); the plan predicted {_f(por['predicted'])}.",
        "",
    ]
    if por["parts"]:
        L += _table(
            ["kind", "name", "area (m²)", "porosity", "|error|"],
            [[p["kind"], p["name"], p["area"], p["porosity"], p["error"]] for p in por["parts"]],
        )
    if "packing" in pics:
        L += [f"![packing]({pics['packing']})", ""]
    h = body["homogeneity"]
    L += [
        "## Homogeneity",
        "",
        f"{h['circles']} measurement circles of radius {_f(h['circle_radius'])} m on a grid of "
        f"spacing {_f(h['grid_spacing'])} m; {h['excluded_cut_by_wall']} grid circles cut by a "
        f"wall or outside the model were excluded. Mean {_f(h['mean'])}, std {_f(h['std'])}, "
        f"CoV {_f(h['cov'])}.",
    ]
    if h["worst"]:
        w = h["worst"]
        L += [f"Worst circle at ({_f(w['x'], 6)}, {_f(w['y'], 6)}): porosity {_f(w['porosity'])}."]
    L += ["", "Porosity against distance from the walls:", ""]
    L += _table(
        ["from (m)", "to (m)", "porosity"],
        [
            [b["from"], "∞" if b["to"] is None else b["to"], b["porosity"]]
            for b in h["wall_distance"]
        ],
    )
    if "porosity" in pics:
        L += [f"![local porosity]({pics['porosity']})", ""]
    s = body["stress"]
    a = s["assembly"]
    L += [
        "## Stress",
        "",
        f"Required {_f(s['required'])} Pa (servo tolerance {_f(s['tolerance'])}). Walls: worst "
        f"error {_f(s['wall_error_max'])}, mean error {_f(s['wall_error_mean'])}.",
        "",
        f"Assembly (Love-Weber over the model area): mean p = {_f(a['mean'])} Pa "
        f"(error {_f(a['mean_error'])}), deviator q = {_f(a['deviator'])} Pa "
        f"(q/σ_req = {_f(a['deviator_ratio'])}), principal {_f(a['principal'][0])}, "
        f"{_f(a['principal'][1])} Pa.",
        "",
    ]
    if s["zones"]:
        L += _table(
            ["zone", "balls", "p (Pa)", "q (Pa)"],
            [[z["name"], z["balls"], z["mean"], z["deviator"]] for z in s["zones"]],
        )
    L += _table(
        ["wall", "D (m)", "σ (Pa)", "|error|"],
        [[w["id"], w["length"], w["stress"], w["error"]] for w in s["walls"]],
    )
    for key, title in (
        ("servo", "servo history"),
        ("forces", "force chains"),
        ("grading", "grain-size distribution"),
    ):
        if key in pics:
            L += [f"![{title}]({pics[key]})", ""]
    c = body["contacts"]
    fab = c["fabric"]
    L += [
        "## Contacts",
        "",
        f"{c['active']} active contacts. Overlap / smaller radius: mean {_f(c['overlap_mean'])},"
        f" max {_f(c['overlap_max'])} (ball-ball only: {_f(c['overlap_mean_ball_ball'])}, "
        f"{_f(c['overlap_max_ball_ball'])}).",
        "",
        f"Coordination {_f(c['coordination'])} (all balls), "
        f"{_f(c['coordination_without_floaters'])} without floaters; {c['floaters']} floaters "
        f"({_f(c['floater_fraction'])}; rule: {c['floater_rule']}).",
        "",
        f"Fabric eigenvalues {_f(fab['eigenvalues'][0])}, {_f(fab['eigenvalues'][1])} "
        f"(isotropic 0.5, 0.5), anisotropy {_f(fab['anisotropy'])}, major direction "
        f"{_f(fab['direction_deg'])}°.",
        "",
    ]
    e = body["equilibrium"]
    d = body["delta"]
    L += [
        "## Equilibrium and boundary movement",
        "",
        f"Unbalanced-force ratio: mean {_f(e['mean_unbalanced'])}, max "
        f"{_f(e['max_unbalanced'])}; kinetic energy {_f(e['kinetic_energy'])} J/m.",
        "",
        f"δ (eq. 17) = {_f(d['percent'])} % (ΔS = {_f(d['area_change'])} m²); "
        f"the plan predicted {_f(d['predicted'])} %.",
        "",
    ]
    rel = body.get("release")
    L += ["## Release test", ""]
    if rel:
        L += [
            f"Walls ({rel['walls_removed']}) and bonds ({rel['bonds_removed']}) removed, "
            f"gravity off, {rel['cycles']} cycles: {rel['escaped']} of {rel['balls']} balls "
            f"end outside the drawn boundary ({rel['outside_before']} were outside before; the "
            f"furthest is {_f(rel['max_outside'])} mean radii beyond it). "
            f"Largest displacement {_f(rel['max_displacement'])} mean radii (mean "
            f"{_f(rel['mean_displacement'])}); kinetic energy peak "
            f"{_f(rel['kinetic_energy_peak'])} J/m from {_f(rel['strain_energy_before'])} J/m "
            "stored in the contacts.",
            "",
        ]
        if rel["escaped"]:
            counts = ", ".join(f"{c}: {k}" for c, k in rel.get("causes", ()) if k)
            L += [
                f"Causes (state before the release): {counts}. *outside before*: the centre "
                "was already outside the drawn boundary; *on the outline*: the disc overlapped "
                "the drawn outline (the walls had moved out); *rattler*: fewer than 2 "
                "contacts; *stored energy*: a loaded ball clear of the outline, pushed out "
                "by the released strain energy.",
                "",
                "| ball id | cause | before (x, y) | after (x, y) |",
                "|---|---|---|---|",
            ]
            L += [
                f"| {i} | {c} | ({_f(a[0])}, {_f(a[1])}) | ({_f(b[0])}, {_f(b[1])}) |"
                for i, c, a, b in zip(
                    rel["escaped_ids"],
                    rel["escaped_cause"],
                    rel["escaped_start"],
                    rel["escaped_end"],
                    strict=True,
                )
            ]
            L += [""]
    else:
        L += ["Not run.", ""]
    if report.warnings:
        L += ["## Warnings", ""] + [f"- {w}" for w in report.warnings] + [""]
    L += ["## What each metric means", ""]
    for doc in CRITERIA:
        L += [
            f"**{doc.label}** (`{doc.key}`, {doc.op} `report.{doc.setting}`). {doc.what} "
            f"Formula: {doc.formula}. Why this threshold: {doc.why}",
            "",
        ]
    if "vtk" in body:
        v = body["vtk"]
        L += [
            "## ParaView",
            "",
            f"`{v['particles']}` (balls: id, radius, material code, "
            f"colour, velocity, force; materials in code order: {', '.join(v['materials'])}, "
            f"also as field data) and `{v['walls']}` (force, stress). Use a Glyph filter "
            "(sphere, scale by radius, factor 2)."
            + (
                f" `{v['contacts']}`: a line per contact with normal and shear force (a Tube "
                "filter by normal_force shows the force chains)."
                if "contacts" in v
                else ""
            )
            + (
                f" `{v['series']}`: the balls through the run, one snapshot per "
                "`--snapshots` interval."
                if "series" in v
                else ""
            ),
            "",
        ]
    return "\n".join(L)
