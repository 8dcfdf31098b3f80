"""Structural tests of the rendered PFC2D scripts (issue 3), on a small plan built by hand.

The plan mirrors the stage contract of docs/architecture.md: a 2 m x 1 m rectangle at survey
coordinates (origin 5e5, 4e6) with a square hole, two delivery regions, one material zone.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cad2pfc.config import Material, settings_from_dict
from cad2pfc.errors import RenderError
from cad2pfc.geometry import Wall
from cad2pfc.render import PFC_DIALECTS, num, render_script, script_context


def _walls(rings: list[np.ndarray], ext: float) -> tuple[Wall, ...]:
    walls = []
    for ring_no, ring in enumerate(rings):
        n = len(ring)
        for i in range(n):
            p1, p2 = ring[i], ring[(i + 1) % n]
            d = (p2 - p1) / np.linalg.norm(p2 - p1)
            e = ext if ring_no == 0 else 0.0  # outer corners convex; hole corners reflex
            walls.append(
                Wall(
                    len(walls) + 1,
                    ring_no,
                    p1,
                    p2,
                    p1 - e * d,
                    p2 + e * d,
                    float(np.linalg.norm(p2 - p1)),
                    np.array([-d[1], d[0]]),
                    90.0,
                    90.0,
                )
            )
    return tuple(walls)


def hand_plan(seed: int = 1, materials: dict | None = None, zone: bool = True) -> SimpleNamespace:
    """A small plan with the documented fields (ball positions drawn from ``seed``)."""
    data = {
        "packing": {
            "porosity": 0.2,
            "r_min": 0.02,
            "r_max": 0.03,
            "seed": seed,
            "stages": [0.6, 0.4],
        },
        "materials": materials or {"sand": {"density": 2000.0, "kn": 2e8, "friction": 0.4}},
    }
    settings = settings_from_dict(data, source="hand.toml")
    outer = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    hole = np.array([[0.8, 0.4], [0.8, 0.6], [1.0, 0.6], [1.0, 0.4]])  # clockwise
    walls = _walls([outer, hole], ext=0.03)
    regions = (
        SimpleNamespace(
            name="region1",
            handle="1A",
            polygon=outer[[0, 1, 2, 3]] * [0.5, 1],
            area=1.0,
            triangles=np.zeros((0, 3, 2)),
        ),
        SimpleNamespace(
            name="region2",
            handle="1B",
            polygon=outer * [0.5, 1] + [1.0, 0.0],
            area=0.96,
            triangles=np.zeros((0, 3, 2)),
        ),
    )
    zones = (
        (
            SimpleNamespace(
                material="sand",
                handle="2C",
                polygon=np.array([[0.0, 0.0], [0.7, 0.0], [0.7, 1.0], [0.0, 1.0]]),
                area=0.7,
            ),
        )
        if zone
        else ()
    )
    drawing = SimpleNamespace(
        path=Path("/somewhere/hand.dxf"), sha256="ab" * 32, units="m", scale=1.0
    )
    geometry = SimpleNamespace(
        source=drawing,
        origin=np.array([5e5, 4e6]),
        outer=outer,
        holes=(hole,),
        area=1.96,
        walls=walls,
        regions=regions,
        zones=zones,
        sharp_corners=(),
        warnings=(),
    )
    rng = np.random.default_rng(seed)
    rows, owner = [], []
    for k, (x0, x1) in enumerate([(0.05, 0.7), (1.1, 1.95)]):
        for _ in range(6):
            rows.append([rng.uniform(x0, x1), rng.uniform(0.05, 0.95), rng.uniform(0.01, 0.015)])
            owner.append(k)
    balls = np.array(rows)
    stages = tuple(
        SimpleNamespace(index=i + 1, xi=xi, cumulative=c, multiplier=1.1, total=1.2)
        for i, (xi, c) in enumerate([(0.6, 0.6), (0.4, 1.0)])
    )
    return SimpleNamespace(
        geometry=geometry,
        settings=settings,
        n_total=len(balls),
        region_counts=(6, 6),
        r_min0=0.01,
        r_max0=0.015,
        balls=balls,
        ball_region=np.array(owner),
        ball_area=0.005,
        porosity_initial=0.99,
        eta=5.0,
        stages=stages,
        lam=1.0,
        delta_predicted=0.0,
        warnings=(),
        m=2.0,
        m_reason="default 2",
        genesis_friction=0.05,
        genesis_reason="measured table",
    )


# --- helpers that read the text back -------------------------------------------------------------

_FLOAT = r"(-?[0-9.]+(?:e[-+]?[0-9]+)?)"


def wall_lines(text: str, dialect: str) -> list[tuple[int, tuple[float, ...]]]:
    if dialect == "pfc4":
        pat = re.compile(rf"^wall id (\d+) nodes {_FLOAT} {_FLOAT} {_FLOAT} {_FLOAT}$", re.M)
        return [(int(m[1]), tuple(float(v) for v in m.groups()[1:])) for m in pat.finditer(text)]
    pat = re.compile(rf"^wall create vertices {_FLOAT} {_FLOAT} {_FLOAT} {_FLOAT} id (\d+)$", re.M)
    return [(int(m[5]), tuple(float(v) for v in m.groups()[:4])) for m in pat.finditer(text)]


def ball_lines(text: str, dialect: str) -> list[tuple[int, float, float, float]]:
    if dialect == "pfc4":
        pat = re.compile(rf"^ball id= (\d+) x= {_FLOAT} y= {_FLOAT} rad= {_FLOAT}$", re.M)
    else:
        pat = re.compile(
            rf"^ball create id (\d+) position {_FLOAT} {_FLOAT} radius {_FLOAT}"
            r" group '\w+'$",
            re.M,
        )
    return [(int(m[1]), float(m[2]), float(m[3]), float(m[4])) for m in pat.finditer(text)]


def fish_functions(text: str, dialect: str) -> list[str]:
    pat = r"^def (\w+)$" if dialect == "pfc4" else r"^fish define (\w+)$"
    return re.findall(pat, text, re.M)


DIALECT_NAMES = sorted(PFC_DIALECTS)


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_walls_match_plan(dialect: str) -> None:
    plan = hand_plan()
    text = render_script(plan, dialect).text
    walls = wall_lines(text, dialect)
    assert len(walls) == len(plan.geometry.walls) == 8
    ox, oy = plan.geometry.origin
    for (wid, coords), w in zip(walls, plan.geometry.walls, strict=True):
        assert wid == w.id
        # round-trip exact: printed value == local + origin in float64
        assert coords == (w.q1[0] + ox, w.q1[1] + oy, w.q2[0] + ox, w.q2[1] + oy)


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_balls_match_plan(dialect: str) -> None:
    plan = hand_plan()
    text = render_script(plan, dialect).text
    balls = ball_lines(text, dialect)
    assert len(balls) == plan.n_total == 12
    ox, oy = plan.geometry.origin
    for (_bid, x, y, r), row in zip(balls, plan.balls, strict=True):
        assert (x, y, r) == (row[0] + ox, row[1] + oy, row[2])
    assert [b[0] for b in balls] == list(range(1, 13))


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_region_groups(dialect: str) -> None:
    text = render_script(hand_plan(), dialect).text
    if dialect == "pfc4":
        assert "group region1 range id 1 6\n" in text
        assert "group region2 range id 7 12\n" in text
        assert text.count("range group region1\n") == 1
    else:
        assert len(re.findall(r"radius \S+ group 'region1'$", text, re.M)) == 6
        assert "ball attribute density 2650.0 damp 0.7 range group 'region2'\n" in text


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_every_fish_function_is_called(dialect: str) -> None:
    text = render_script(hand_plan(), dialect).text
    names = fish_functions(text, dialect)
    assert len(names) == len(set(names)) >= 9
    body = re.sub(r"^(def|fish define) \w+$", "", text, flags=re.M)
    # classic: a function whose first statement is while_stepping is run by every cycle
    stepping = set(re.findall(r"^def (\w+)\n\s*while_stepping$", text, re.M))
    assert stepping == ({"c2p_servo"} if dialect == "pfc4" else set())
    for name in set(names) - stepping:
        called = re.search(rf"(^\s*@?{name}\s*$)|(@{name}\b)", body, re.M)
        assert called, f"{name} is defined but never called"


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_no_placeholder_none_nan(dialect: str) -> None:
    text = render_script(hand_plan(), dialect).text
    for bad in ("{{", "}}", "{%", "%}", "None", "nan", "inf", "Undefined"):
        assert bad not in text, bad
    assert text.endswith("\n") and "\t" not in text
    assert "/somewhere" not in text  # no absolute paths


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_deterministic_and_seed_changes_positions_only(dialect: str) -> None:
    a = render_script(hand_plan(seed=1), dialect).text
    assert a == render_script(hand_plan(seed=1), dialect).text
    b = render_script(hand_plan(seed=2), dialect).text
    la, lb = a.splitlines(), b.splitlines()
    assert len(la) == len(lb)
    changed = [(x, y) for x, y in zip(la, lb, strict=True) if x != y]
    assert changed
    ball = re.compile(r"^(ball id= |ball create id )")
    for x, y in changed:
        if ball.match(x):
            assert x.split()[:3] == y.split()[:3]  # same id, new position/radius
        else:  # the seed itself, wherever it is printed
            assert re.search(r"seed|random", x, re.I), (x, y)


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_header(dialect: str) -> None:
    text = render_script(hand_plan(), dialect).text
    head = text.split("\n\n")[0] if "\n\n" in text else text[:4000]
    assert "hand.dxf" in text and "ab" * 32 in text
    assert "packing.porosity = 0.2" in head or "packing.porosity = 0.2" in text
    assert "materials.sand.kn = 200000000.0" in text
    assert re.search(r"seed\s*: 1$", text, re.M)


def test_script_names_and_servo_sign() -> None:
    plan = hand_plan()
    s4, s7 = render_script(plan, "pfc4"), render_script(plan, "pfc7")
    assert (s4.filename, s7.filename) == ("hand.dat", "hand.p2dat")
    # over-stress (sig > sig_req) gives u > 0 and velocity -u * n_in: away from the particles
    assert "w_xvel(c2p_w) = -c2p_u * c2p_wnx(c2p_j)" in s4.text
    assert "wall.vel.x(wp) = -u * c2p_wnx(j)" in s7.text
    ctx = script_context(plan, "pfc4")
    w1 = ctx["walls"][0]  # bottom wall of the rectangle: inward normal +y
    assert (w1["nx"], w1["ny"]) == (-0.0, 1.0) or (w1["nx"], w1["ny"]) == (0.0, 1.0)


def test_pfc7_series_stiffness() -> None:
    ctx = script_context(hand_plan(), "pfc7")
    assert ctx["contact"]["bb_kn"] == pytest.approx(0.5e8)
    assert ctx["contact"]["bw_kn"] == pytest.approx(0.5e8)  # kn = wall_kn = 1e8 by default
    text = render_script(hand_plan(), "pfc7").text
    assert "contact cmat default type ball-ball model linear property kn 50000000.0" in text


def test_materials_and_zones_written() -> None:
    plan = hand_plan(
        materials={
            "sand": {"bond": "contact", "n_bond": 1e4, "s_bond": 2e4},
            "clay": {"bond": "parallel", "pb_kn": 1e9},
        }
    )
    t4 = render_script(plan, "pfc4").text
    assert "prop n_bond 10000.0 s_bond 20000.0 range group sand" in t4
    # 'default' is a classic keyword (SUL 'damp default local 0.0'): its group is renamed
    assert "group mat_default range id c2p_bid c2p_bid" in t4
    assert "group default range" not in t4
    # the zone ring is written closed: 4 corners + the first again
    assert len(re.findall(r"^  c2p_zx\(\d+\) = ", t4, re.M)) == 5
    assert "c2p_zx(5) = 500000.0\n  c2p_zy(5) = 4000000.0\n" in t4
    t7 = render_script(plan, "pfc7").text
    assert "contact model linearcbond" in t7
    assert "ball group 'sand' slot 'material' range id @c2p_bid" in t7
    no_zone = render_script(hand_plan(zone=False), "pfc4").text
    assert "c2p_zx(" not in no_zone and "c2p_nzone = 0" in no_zone


def test_num_filter_round_trips() -> None:
    rng = np.random.default_rng(0)
    values = [0.1, 1e-5, 4e6 + 1 / 3, 5e5 + 0.123456789, 1e300, -2.5e-300, 3]
    values += list(rng.normal(size=50) * 10.0 ** rng.integers(-8, 8, size=50))
    for v in values:
        assert float(num(v)) == v
    assert num(-0.0) == "0.0" and num(np.float64(2.5)) == "2.5" and num(np.int64(7)) == "7"
    for bad in (float("nan"), float("inf"), -float("inf"), None, True, "1.0"):
        with pytest.raises(RenderError):
            num(bad)


def test_nan_in_plan_is_an_error() -> None:
    plan = hand_plan()
    plan.balls[3, 0] = np.nan
    with pytest.raises(RenderError, match="non-finite"):
        render_script(plan, "pfc4")


def test_bad_dialect_and_templates_dir(tmp_path: Path) -> None:
    with pytest.raises(RenderError, match="unknown dialect"):
        render_script(hand_plan(), "pfc3")
    with pytest.raises(RenderError, match="not a directory"):
        render_script(hand_plan(), "pfc4", tmp_path / "missing")


def test_user_template_overrides_one_file(tmp_path: Path) -> None:
    (tmp_path / "pfc4").mkdir()
    (tmp_path / "pfc4" / "report.j2").write_text("; my own report\nsave {{ save_name }}.sav\n")
    text = render_script(hand_plan(), "pfc4", tmp_path).text
    assert text.endswith("; my own report\nsave hand.sav\n")
    assert "def c2p_servo" in text  # the other sections are still ours
    (tmp_path / "walls.j2").write_text("{{ not_a_value }}\n")  # flat layout works too
    with pytest.raises(RenderError, match="not_a_value"):
        render_script(hand_plan(), "pfc4", tmp_path)


def test_bad_group_name() -> None:
    plan = hand_plan(materials={"sand": {}})
    plan.settings = dataclasses.replace(
        plan.settings, materials=(Material(name="sand"), Material(name="bad name"))
    )
    plan.geometry.zones = (
        SimpleNamespace(material="bad name", handle="x", polygon=np.eye(3)[:, :2], area=0.1),
    )
    with pytest.raises(RenderError, match="bad name"):
        render_script(plan, "pfc4")


@pytest.mark.parametrize("dialect", DIALECT_NAMES)
def test_timestep_and_gravity_choices(dialect: str) -> None:
    plan = hand_plan()
    auto = render_script(plan, dialect).text
    plan.settings = dataclasses.replace(
        plan.settings,
        contact=dataclasses.replace(plan.settings.contact, timestep="dscale", gravity=[0.0, -9.81]),
    )
    scaled = render_script(plan, dialect).text
    line = "set dt dscale\n" if dialect == "pfc4" else "model mechanical timestep scale\n"
    assert line not in auto and scaled.count(line) == 1
    grav = "set grav 0.0 -9.81\n" if dialect == "pfc4" else "model gravity 0.0 -9.81\n"
    assert grav in scaled
    # the order of the script sections is the order
    marks = (
        [
            "new",
            "wall id 1 nodes",
            "ball id= 1 ",
            "def c2p_expand",
            "def c2p_servo",
            "def c2p_materials",
            "def c2p_report",
            "save hand.sav",
        ]
        if dialect == "pfc4"
        else [
            "model new",
            "wall create vertices",
            "ball create id 1 ",
            "fish define c2p_expand",
            "fish define c2p_servo",
            "fish define c2p_materials",
            "fish define c2p_report",
            "model save 'hand'",
        ]
    )
    where = [scaled.index("\n" + m) for m in marks]
    assert where == sorted(where)


def test_pfc7_domain_contains_everything() -> None:
    ctx = script_context(hand_plan(), "pfc7")
    x0, x1, y0, y1 = ctx["domain"]
    for w in ctx["walls"]:
        for x, y in ((w["x1"], w["y1"]), (w["x2"], w["y2"])):
            assert x0 < x - 0.25 and x + 0.25 < x1 and y0 < y - 0.25 and y + 0.25 < y1


def test_matplotlib_is_not_imported_by_render() -> None:
    import subprocess
    import sys

    code = (
        "import sys, cad2pfc.cli, cad2pfc.render, cad2pfc.plot_geometry, cad2pfc.outputs; "
        "print('matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_odd_drawing_name_cannot_break_the_script() -> None:
    plan = hand_plan()
    plan.geometry.source.path = Path("/x/it's a\nslope.dxf")
    for dialect in DIALECT_NAMES:
        text = render_script(plan, dialect).text
        assert "it's a?slope.dxf" in text  # comments: control characters replaced
        assert "\nslope" not in text
        if dialect == "pfc7":
            assert "model title 'cad2pfc it_s_a_slope.dxf'\n" in text
    assert render_script(plan, "pfc4").filename == "it's a\nslope.dat"


@pytest.mark.parametrize("dialect", ["pfc4", "pfc7"])
def test_genesis_friction_then_material_friction(dialect):
    """Balls pack at the plan's genesis friction (0.05 here) and get each material's own
    friction in the materials step (sand 0.4; the default material contact.friction)."""
    text = render_script(hand_plan(), dialect).text
    genesis, materials = text.split("; --- materials by the crossing-number test")
    if dialect == "pfc4":
        assert "fric 0.05 damp" in genesis and "fric 0.4 range group sand" in materials
    else:
        assert "fric 0.05 inheritance" in genesis and "'fric' 0.4 range group 'sand'" in materials
    assert "fric 0.4" not in genesis
