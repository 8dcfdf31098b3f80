"""The acceptance family's CI slice: seeded drawings nobody tuned for must pass EVERY criterion
with default settings other than porosity and radii (issue 9, item 6).

The generator is ``tests/family.py``; ``bench/family.py`` runs the full family and prints the
table. No criterion is skipped or loosened here: an "n/a" (unmeasurable) criterion fails too.
"""

from __future__ import annotations

import math

import family as F
import pytest
import shapely

from cad2pfc.pipeline import plan_drawing, settings_for

SLICE = F.ci_slice()


def test_generator_is_seeded_and_covers_the_brief(tmp_path):
    again = F.ci_slice()
    assert again == SLICE  # same seed, same members
    a, _ = F.write_member(SLICE[0], tmp_path / "a")
    b, _ = F.write_member(SLICE[0], tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()  # byte-identical DXF
    members = F.generated(count=24, n_range=(500, 4000))
    feats = {f for m in members for f in m.features}
    for want in (
        "convex",
        "concave",
        "wedge15",
        "circle",
        "arch",
        "bulge",
        "line-arc",
        "partial-delivery",
        "2-deliveries",
        "3-deliveries",
        "2-zones",
        "3-zones",
    ):
        assert want in feats, want
    assert {m.dialect for m in SLICE} == {"pfc4", "pfc7"}
    ks = {len(m.outer) for m in members}
    assert min(ks) == 3 and max(ks) == 40
    for m in members:
        assert F.POROSITY_RANGE[0] <= m.porosity <= F.POROSITY_RANGE[1]
        assert 1.5 - 0.05 <= m.r_max / m.r_min <= 3.0 + 0.05  # rounding of R to 1 mm
        poly = m.polygon()
        assert poly.is_valid and poly.area > 0
        if not m.bulges:
            assert (
                min(F.interior_angles(m.outer)) >= F.MIN_ANGLE - 1e-3
            )  # coordinates rounded to 0.1 mm
        for h in m.holes:  # holes inside, clear
            assert shapely.Polygon(F.flatten(m.outer, m.bulges)).contains(F.hole_polygon(h))
    wedge = next(m for m in members if "wedge15" in m.features)
    assert min(F.interior_angles(wedge.outer)) == pytest.approx(15.0, abs=0.01)


def test_settings_files_set_only_porosity_and_radii(tmp_path):
    import tomllib

    for m in [*SLICE, F.slope_berm()]:
        _, toml = F.write_member(m, tmp_path)
        data = tomllib.loads(toml.read_text())
        assert set(data["packing"]) == {"porosity", "r_min", "r_max"}
        allowed = {"packing", "materials"} | ({"servo"} if m.extra_toml else set())
        assert set(data) <= allowed
        assert set(data.get("materials", {})) == {z for z, _ in m.zones}
    dxf, toml = F.write_member(F.rectangle_no_settings(), tmp_path)
    assert toml is None and not dxf.with_suffix(".toml").exists()


@pytest.mark.parametrize("member", SLICE, ids=[m.name for m in SLICE])
def test_slice_plans_the_requested_size(member, tmp_path):
    """Eq. 2 on the drawn area gives the ball count the generator aimed at (300-1,500)."""
    dxf, _ = F.write_member(member, tmp_path)
    plan = plan_drawing(dxf, settings_for(dxf))
    assert 300 <= plan.n_total <= 1500
    assert plan.settings.packing.porosity == member.porosity
    want = (
        4
        * plan.geometry.area
        * (1 - member.porosity)
        / (math.pi * (member.r_min + member.r_max) ** 2)
    )
    assert plan.n_total == round(want)


# Known failures of the method on this slice. Round 6 (15 Dec 2026, the servo end condition and
# the floater floor, docs/genesis.md sections 11-12): none; the round-4 entries (g00 delta 5.48 %,
# g02 one escape) passed strictly and were removed. Strict: a member listed here that starts
# passing fails the run, so the mark must then be removed. Nothing is loosened: the test below
# still requires every criterion.
KNOWN_FAILURES: dict[str, str] = {}


def _slice_params() -> list:
    return [
        pytest.param(
            m,
            id=f"{m.name}-{m.dialect}",
            marks=(
                [pytest.mark.xfail(reason=KNOWN_FAILURES[m.name], strict=True)]
                if m.name in KNOWN_FAILURES
                else []
            ),
        )
        for m in SLICE
    ]


@pytest.mark.slow
@pytest.mark.parametrize("member", _slice_params())
def test_slice_member_passes_every_criterion(member, tmp_path):
    out = F.evaluate(member, tmp_path)
    assert out.error is None, out.error
    assert len(out.criteria) >= 14
    assert out.passed, f"{member.name} ({member.dialect}, N={out.n_balls}): failing " + ", ".join(
        f"{k}={v!r} (limit {t!r})" for k, v, t, ok in out.criteria if ok is not True
    )


@pytest.mark.slow
def test_rectangle_with_no_settings_passes(tmp_path):
    """The issue's plain 10 x 5 m rectangle, no settings file at all: every criterion passes."""
    out = F.evaluate(F.rectangle_no_settings("pfc4"), tmp_path)
    assert out.error is None, out.error
    assert out.n_balls == 3089
    assert out.passed, "failing: " + ", ".join(out.failing())


def test_random_members_differ_by_seed():
    a = F.generated(seed=1, count=3)
    b = F.generated(seed=2, count=3)
    assert a != b and [m.outer for m in a] != [m.outer for m in b]
