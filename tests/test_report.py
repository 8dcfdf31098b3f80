"""make_report on a hand-built hexagonal assembly: every number checked by hand; JSON/Markdown
outputs, pictures and the ParaView files."""

from __future__ import annotations

import dataclasses
import json
import math

import meshio
import numpy as np
import pytest
from scipy.spatial import cKDTree

from cad2pfc.config import Settings, settings_from_dict
from cad2pfc.report import vtk_out
from cad2pfc.report.assess import make_report
from cad2pfc.report.criteria import CRITERIA
from cad2pfc.report.metrics import inward_normals
from cad2pfc.report.model_info import ModelInfo, Snapshot, ball_materials
from cad2pfc.report.write import write_report

R = 0.05
HEX_N = 1 - math.pi / (2 * math.sqrt(3))
NX, NY = 12, 7  # window of whole hexagonal cells (2R x 2 sqrt3 R)
W, H = NX * 2 * R, NY * 2 * math.sqrt(3) * R
REQ = 1e4


def hex_snapshot(fn: float, wall_shift: float = 0.0) -> tuple[Snapshot, dict]:
    rows = []
    for k in range(-2, 2 * NY + 3):
        for m in range(-2, NX + 3):
            rows.append((2 * R * m + (R if k % 2 else 0.0), math.sqrt(3) * R * k))
    xy = np.array(rows)
    n = len(xy)
    pairs = np.array(sorted(cKDTree(xy).query_pairs(2 * R * (1 + 1e-9))))
    i, j = pairs[:, 0], pairs[:, 1]
    normal = (xy[j] - xy[i]) / (2 * R)
    point = 0.5 * (xy[i] + xy[j])
    corners = np.array([[0, 0], [W, 0], [W, H], [0, H]], float)
    p1, p2 = corners, np.roll(corners, -1, axis=0)
    initial = {k + 1: (p1[k], p2[k]) for k in range(4)}
    moved = np.array([[0, 0], [wall_shift, 0], [0, 0], [0, 0]], float)
    lengths = np.hypot(*(p2 - p1).T)
    wall_force = -inward_normals(p1, p2) * (REQ * lengths)[:, None]  # balls push outward
    wall_force[0] *= 1.2  # bottom wall 20 % high
    mats = tuple("sand" if x < W / 2 else "clay" for x in xy[:, 0])
    snap = Snapshot(
        ids=np.arange(1, n + 1),
        pos=xy,
        radius=np.full(n, R),
        vel=np.zeros((n, 2)),
        force=np.zeros((n, 2)),
        material=mats,
        c_i=i,
        c_j=j,
        c_wall=np.zeros(len(i), bool),
        c_fn=np.full(len(i), fn),
        c_force=fn * normal,
        c_normal=normal,
        c_point=point,
        c_overlap=np.full(len(i), 1e-4),
        wall_ids=np.arange(1, 5),
        wall_p1=p1 + moved,
        wall_p2=p2 + moved,
        wall_force=wall_force,
        mean_unbalanced=1e-4,
        max_unbalanced=1e-3,
        kinetic_energy=0.0,
    )
    return snap, initial


def model_info(settings: Settings) -> ModelInfo:
    corners = np.array([[0, 0], [W, 0], [W, H], [0, H]], float)
    p1, p2 = corners, np.roll(corners, -1, axis=0)
    left = np.array([[0, 0], [W / 2, 0], [W / 2, H], [0, H]])
    right = left + [W / 2, 0]
    return ModelInfo(
        "test",
        np.zeros(2),
        corners,
        (),
        W * H,
        np.arange(1, 5),
        np.hypot(*(p2 - p1).T),
        inward_normals(p1, p2),
        (("region1", corners),),
        (("sand", left), ("clay", right)),
        settings,
        HEX_N,
        0.0,
        1.0,
        None,
    )


def test_report_numbers_on_hexagonal_assembly():
    fn = 100.0
    snap, initial = hex_snapshot(fn, wall_shift=2 * R)
    st = settings_from_dict(
        {
            "packing": {"porosity": 0.1, "r_min": R, "r_max": R},
            "servo": {"stress": REQ},
            "report": {"circle_radius": 3.0},
        }
    )
    rep = make_report(model_info(st), snap, initial_walls=initial)
    d = rep.data
    assert d["porosity"]["achieved"] == pytest.approx(HEX_N, abs=1e-12)
    assert d["porosity"]["error"] == pytest.approx(0.1 - HEX_N)
    zones = {p["name"]: p for p in d["porosity"]["parts"] if p["kind"] == "zone"}
    assert zones["sand"]["porosity"] == pytest.approx(HEX_N, abs=1e-12)
    assert zones["clay"]["area"] == pytest.approx(W * H / 2)
    # homogeneity: every circle of a perfect lattice has about the hexagonal porosity
    h = d["homogeneity"]
    assert h["circles"] > 0 and abs(h["mean"] - HEX_N) < 0.01 and h["cov"] < 0.1
    # walls: three at the required stress, the bottom one 20 % over
    errs = sorted(w["error"] for w in d["stress"]["walls"])
    assert errs == pytest.approx([0, 0, 0, 0.2], abs=1e-12)
    # Love-Weber, particle form, over the balls whose centre is strictly inside the window:
    # each has 6 contacts with arm R, Σ n⊗n = 3 I, so it adds 3 f R to σ_xx and σ_yy.
    # Strictly inside: rows 1..2NY-1; odd rows NX balls, even rows NX-1.
    inside = NY * NX + (NY - 1) * (NX - 1)
    p = d["stress"]["assembly"]["mean"]
    assert p == pytest.approx(inside * 3 * fn * R / (W * H), rel=1e-12)
    # ... which tends to the lattice's closed form σ = √3 f / (2R) as the window grows
    assert p == pytest.approx(math.sqrt(3) * fn / (2 * R), rel=0.15)
    assert d["stress"]["assembly"]["deviator_ratio"] < 0.05 * p / REQ
    c = d["contacts"]
    assert c["fabric"]["eigenvalues"] == pytest.approx([0.5, 0.5], abs=0.02)
    assert c["overlap_mean"] == pytest.approx(1e-4 / R)
    assert c["floaters"] == 0  # even the patch's corner balls have 2 contacts
    assert c["coordination"] == pytest.approx(2 * len(snap.c_i) / len(snap.radius))
    # delta: the right wall moved out by 2R: ΔS = 2R H
    assert d["delta"]["area_change"] == pytest.approx(2 * R * H)
    assert d["delta"]["percent"] == pytest.approx(2 * R * H / (W * H) * 100)
    crit = {k.key: k for k in rep.criteria}
    assert [k.key for k in rep.criteria] == [m.key for m in CRITERIA]
    assert crit["wall_stress_error"].passed is False  # 0.2 > 0.1
    assert crit["porosity_error"].passed is True  # 0.0069 <= 0.02
    assert crit["delta"].value == pytest.approx(100 * 2 * R / W)
    assert crit["release_escapes"].passed is None  # not run here
    assert rep.passed is False


def test_thresholds_come_from_settings():
    snap, initial = hex_snapshot(100.0)
    base = settings_from_dict(
        {
            "packing": {"porosity": 0.1, "r_min": R, "r_max": R},
            "report": {
                "wall_stress_error": 0.25,
                "circle_radius": 3.0,
                "mean_stress_error": 1e9,
                "deviator_stress": 1e9,
            },
        }
    )
    rep = make_report(model_info(base), snap, initial_walls=initial)
    assert {c.key: c.passed for c in rep.criteria}["wall_stress_error"] is True
    strict = dataclasses.replace(
        base, report=dataclasses.replace(base.report, porosity_error=0.001)
    )
    rep2 = make_report(model_info(strict), snap, initial_walls=initial)
    assert {c.key: c.passed for c in rep2.criteria}["porosity_error"] is False


def test_replay_that_did_not_finish_fails():
    snap, initial = hex_snapshot(100.0)
    st = settings_from_dict({"packing": {"porosity": 0.1, "r_min": R, "r_max": R}})
    rep = make_report(
        model_info(st), snap, initial_walls=initial, meta={"stop_reason": "max-cycles"}
    )
    assert rep.criteria[0].key == "completed" and rep.criteria[0].passed is False
    assert not rep.passed and any("stopped early" in w for w in rep.warnings)


def test_json_markdown_pictures_and_vtk(tmp_path):
    from cad2pfc.report import plots

    snap, initial = hex_snapshot(100.0, wall_shift=0.01)
    st = settings_from_dict(
        {"packing": {"porosity": 0.1, "r_min": R, "r_max": R}, "report": {"circle_radius": 3.0}}
    )
    model = model_info(st)
    rep = make_report(model, snap, initial_walls=initial)
    poly = model.model()
    pics = {
        "packing": plots.packing_png(
            tmp_path / "packing.png",
            snap.pos,
            snap.radius,
            snap.material,
            poly,
            snap.wall_p1,
            snap.wall_p2,
        ).name,
        "forces": plots.forces_png(
            tmp_path / "forces.png",
            snap.pos,
            snap.radius,
            snap.c_i,
            snap.c_j,
            snap.c_wall,
            snap.c_fn,
            snap.c_point,
            poly,
        ).name,
    }
    pj, pm = write_report(rep, tmp_path, pics)
    body = json.loads(pj.read_text())
    assert body["schema"] == "cad2pfc-report/1" and body["passed"] is False
    for key in (
        "porosity",
        "homogeneity",
        "stress",
        "contacts",
        "equilibrium",
        "delta",
        "release",
        "criteria",
        "warnings",
        "pictures",
        "run",
        "model",
    ):
        assert key in body
    assert json.loads(pj.read_text()) == body  # plain JSON, no NaN tokens
    assert "NaN" not in pj.read_text()
    md = pm.read_text()
    assert "![packing](packing.png)" in md and "![force chains](forces.png)" in md
    for doc in CRITERIA:
        assert doc.label in md and doc.formula in md
    for name in pics.values():
        assert (tmp_path / name).stat().st_size > 10_000
    # deterministic: the same report writes the same bytes
    text = pj.read_bytes()
    write_report(rep, tmp_path, pics)
    assert pj.read_bytes() == text
    # ParaView files read back with meshio
    names = vtk_out.write_particles(
        tmp_path / "p.vtu", snap.ids, snap.pos, snap.radius, snap.material, snap.vel, snap.force
    )
    vtk_out.write_walls(tmp_path / "w.vtu", snap.wall_ids, snap.wall_p1, snap.wall_p2)
    m = meshio.read(tmp_path / "p.vtu")
    assert names == ("clay", "sand")
    assert m.points.shape == (len(snap.radius), 3)
    assert np.allclose(m.point_data["radius"], R)
    assert np.array_equal(m.point_data["material"] == 1, np.array(snap.material) == "sand")
    mw = meshio.read(tmp_path / "w.vtu")
    assert mw.cells_dict["line"].shape == (4, 2)
    assert np.allclose(
        mw.points[mw.cells_dict["line"][1]][:, :2], [snap.wall_p1[1], snap.wall_p2[1]]
    )


def test_ball_materials_from_groups():
    groups = ["sand", ("region1", "clay"), (), "rock", ("region2",)]
    assert ball_materials(groups, ["sand", "clay", "default"], "default") == (
        "sand",
        "clay",
        "default",
        "default",
        "default",
    )


# --- the whole pipeline on every sample, both dialects, at CI-friendly sizes (N ≈ 300) ----------

import re  # noqa: E402
from pathlib import Path  # noqa: E402

from typer.testing import CliRunner  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
# The slope's sand zone is 5.5 m2: at R 0.17-0.26 it held about 31 balls, so one ball moved its
# porosity by about 0.03 and its zone criterion (0.04) read the luck of one ball (measured on the
# round-3 code: 0.0266, 0.0393, 0.0406 for three equally valid method variants). At R 0.15-0.23
# (376 balls in all) both dialects pass with the sand zone at 0.1886 / 0.1889 (error 0.009).
CI_RADII = {"slope": (0.15, 0.23), "tunnel": (0.2, 0.3), "wedge": (0.1, 0.15)}
# Every sample, in both dialects, at this size must pass EVERY criterion of the report at the
# default thresholds (issue 9, item 7): no exemptions for "size-sensitive" criteria and no
# margins looser than the report's own limits.


def ci_config(tmp: Path, sample: str) -> Path:
    text = (SAMPLES / sample / f"{sample}.toml").read_text()
    lo, hi = CI_RADII[sample]
    text = re.sub(r"(?m)^r_min = .*$", f"r_min = {lo}", text)
    text = re.sub(r"(?m)^r_max = .*$", f"r_max = {hi}", text)
    cfg = tmp / f"{sample}_ci.toml"
    cfg.write_text(text)
    return cfg


CASES = [(s, d) for s in ("slope", "tunnel", "wedge") for d in ("pfc4", "pfc7")]


@pytest.mark.slow
@pytest.mark.parametrize("sample,dialect", CASES)
def test_pipeline_on_samples(tmp_path, sample, dialect):
    from cad2pfc.pipeline import build, settings_for
    from cad2pfc.report.validate import validate_script

    cfg = ci_config(tmp_path, sample)
    out = tmp_path / "out"
    pictures = (sample, dialect) == ("slope", "pfc4")
    if pictures:  # through the CLI: build --verify, exit code from the report
        r = CliRunner().invoke(
            app_cli(),
            [
                "build",
                str(SAMPLES / sample / f"{sample}.dxf"),
                "-c",
                str(cfg),
                "-d",
                dialect,
                "-o",
                str(out),
                "--verify",
            ],
        )
        body = json.loads((out / "report.json").read_text())
        assert r.exit_code == (0 if body["passed"] else 1), r.output
        assert ("overall: PASS" if body["passed"] else "overall: FAIL") in r.output
        for name in (
            "packing.png",
            "forces.png",
            "porosity.png",
            "servo.png",
            "report.md",
            "particles.vtu",
            "walls.vtu",
        ):
            assert (out / name).stat().st_size > 1000, name
    else:  # validate SCRIPT with plan.json beside it
        dxf = SAMPLES / sample / f"{sample}.dxf"
        b = build(dxf, out, settings_for(dxf, cfg), dialect=dialect)
        v = validate_script(b.script, out / "report", pictures=False)
        body = v.report.to_json()
    crit = {c["key"]: c for c in body["criteria"]}
    n = body["run"]["balls"]
    assert 250 <= n <= 400 and body["run"]["stop_reason"] == "completed"  # slope 376 at CI radii
    assert body["model"]["source"] in ("plan", "plan.json")
    assert len(crit) == len(CRITERIA)
    not_passed = {
        k: (c["value"], c["threshold"]) for k, c in crit.items() if c["passed"] is not True
    }
    assert not not_passed, f"{sample} {dialect}: {not_passed}"
    assert body["passed"]


def app_cli():
    from cad2pfc.cli import app

    return app


def test_validate_cli_bad_input_and_fallback(tmp_path):
    r = CliRunner().invoke(app_cli(), ["validate", str(tmp_path / "missing.dat")])
    assert r.exit_code == 2 and "no such script" in r.output
    r = CliRunner().invoke(app_cli(), ["validate", str(SAMPLES / "wedge" / "wedge.dxf")])
    assert r.exit_code == 2 and "--verify" in r.output
    # a hand-written script without plan.json: the boundary comes from its walls
    script = tmp_path / "box.dat"
    script.write_text(
        "new\nset disk on\n"
        "wall id 1 kn 1e8 nodes (0,0) (2,0)\nwall id 2 kn 1e8 nodes (2,0) (2,2)\n"
        "wall id 3 kn 1e8 nodes (2,2) (0,2)\nwall id 4 kn 1e8 nodes (0,2) (0,0)\n"
        "ball id 1 x 1.0 y 1.0 rad 0.2\nball id 2 x 0.5 y 0.5 rad 0.2\n"
        "prop dens 2650 kn 1e8 ks 1e8 fric 0.5\ncycle 10\n"
    )
    r = CliRunner().invoke(app_cli(), ["validate", str(script), "-o", str(tmp_path / "v")])
    assert r.exit_code == 2 and "no plan.json" in r.output and "--config" in r.output
    assert not (tmp_path / "v").exists()  # refused before the replay ran
    # --config supplies the targets and thresholds; the walls as created are the boundary
    cfg = tmp_path / "c.toml"
    cfg.write_text("[packing]\nporosity = 0.5\n[report]\nrelease_cycles = 10\n")
    r = CliRunner().invoke(
        app_cli(), ["validate", str(script), "-o", str(tmp_path / "w"), "-c", str(cfg)]
    )
    body = json.loads((tmp_path / "w" / "report.json").read_text())
    assert body["model"]["source"] == "script walls"
    assert body["model"]["area"] == pytest.approx(4.0)
    assert body["porosity"]["achieved"] == pytest.approx(1 - 2 * math.pi * 0.04 / 4.0)
    assert r.exit_code == 1  # two loose balls fail nearly everything
    assert body["release"]["cycles"] == 10 and body["porosity"]["target"] == 0.5


def test_docs_cover_every_criterion_and_key():
    doc = (Path(__file__).resolve().parents[1] / "docs" / "report-metrics.md").read_text()
    st = Settings().report
    for c in CRITERIA:
        assert f"`{c.key}`" in doc and f"`report.{c.setting}` = {getattr(st, c.setting)}" in doc
    snap, initial = hex_snapshot(100.0)
    body = make_report(model_info(Settings()), snap, initial_walls=initial).to_json()
    for key in body:
        assert f"`{key}`" in doc, key
