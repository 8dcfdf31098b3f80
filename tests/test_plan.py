"""Stage 3: the equation functions (hand calculations), placement and the guards."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest
import shapely
from conftest import settings
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from cad2pfc.config import Settings
from cad2pfc.drawing import Drawing, Outline
from cad2pfc.errors import PlanError
from cad2pfc.geometry import build_geometry
from cad2pfc.plan import (
    DENSEST_DISC_POROSITY,
    area_change,
    check_request,
    delta_percent,
    delta_predicted,
    expansion_coefficient,
    particle_count,
    plan_packing,
    region_counts,
    servo_gain,
    servo_velocity,
    shrunken_radii,
    stage_schedule,
    wall_displacement,
)


def geom(boundaries, deliveries=(), s: Settings | None = None):
    def o(pts, layer, h):
        return Outline(np.asarray(pts, float), layer, h, "LWPOLYLINE")

    d = Drawing(
        Path("t.dxf"),
        "0" * 64,
        "m",
        1.0,
        tuple(o(p, "BOUNDARY", f"B{i}") for i, p in enumerate(boundaries)),
        tuple(o(p, "DELIVERY", f"D{i}") for i, p in enumerate(deliveries)),
        (),
        (),
        (),
    )
    return build_geometry(d, s or Settings())


def box(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


# --- equations -----------------------------------------------------------------------------------


def test_particle_count_eq2_by_hand():
    # S = 50, n = 0.2, R in [0.1, 0.2]: 4*50*0.8 / (pi*0.09) = 160 / 0.282743 = 565.88 -> 566
    assert particle_count(50.0, 0.2, 0.1, 0.2) == 566
    assert particle_count(1.0, 0.5, 0.5, 0.5) == 1  # 2 / pi = 0.64 -> 1
    with pytest.raises(PlanError):
        particle_count(1.0, 1.2, 0.1, 0.2)
    with pytest.raises(PlanError):
        particle_count(1.0, 0.2, 0.3, 0.2)


def test_region_counts_eq4_largest_remainder():
    assert region_counts([1, 1, 1], 10) == (4, 3, 3)
    assert region_counts([12, 18, 4.5, 17.5], 1994) == (460, 690, 173, 671)  # slope sample
    assert region_counts([3, 1], 4) == (3, 1)
    with pytest.raises(PlanError):
        region_counts([], 5)


@given(st.lists(st.floats(0.01, 100), min_size=1, max_size=8), st.integers(0, 100_000))
def test_region_counts_sum_and_share(areas, n):
    counts = region_counts(areas, n)
    assert sum(counts) == n
    quota = np.array(areas) / sum(areas) * n
    assert np.all(np.abs(np.array(counts) - quota) < 1.0)


def test_shrunken_radii_eq3():
    assert shrunken_radii(0.05, 0.08, 2.0) == (0.025, 0.04)
    assert shrunken_radii(0.05, 0.08, 1.0) == (0.05, 0.08)
    with pytest.raises(PlanError, match="m = 0.5 must be >= 1"):
        shrunken_radii(0.05, 0.08, 0.5)


def test_expansion_coefficient_eq5():
    p, eta = expansion_coefficient(10.0, 50.0, 0.2)  # p = 0.8, eta = sqrt(0.8 / 0.2) = 2
    assert p == pytest.approx(0.8) and eta == pytest.approx(2.0)
    with pytest.raises(PlanError):
        expansion_coefficient(60.0, 50.0, 0.2)


def test_stage_schedule_eq16():
    st_ = stage_schedule(2.0, [0.6, 0.2, 0.1, 0.05, 0.05])
    assert [s.index for s in st_] == [1, 2, 3, 4, 5]
    assert [s.cumulative for s in st_] == pytest.approx([0.6, 0.8, 0.9, 0.95, 1.0])
    assert st_[0].multiplier == pytest.approx(2**0.6) and st_[1].multiplier == pytest.approx(2**0.2)
    assert np.prod([s.multiplier for s in st_]) == pytest.approx(st_[-1].total)
    assert st_[-1].total == pytest.approx(2.0)
    assert st_[2].total == pytest.approx(2**0.9)


def test_servo_gain_eq13():
    # alpha = 0.5, A = D = 2 m, kn = 1e8 N/m, Nc = 4, dt = 1e-4 s: 1 / (4e4) = 2.5e-5
    assert servo_gain(0.5, 2.0, 1e8, 4, 1e-4) == pytest.approx(2.5e-5)
    assert servo_gain(0.5, 2.0, 1e8, 0, 1e-4) == 0.0


def test_servo_velocity_sign_over_stressed_wall_moves_outward():
    n_in = np.array([0.0, 1.0])  # bottom wall: particles above it
    v = servo_velocity(2e4, 1e4, 1e-6, n_in, 10.0)
    assert v[1] < 0 and v[0] == 0  # moves down, away from the particles
    assert v[1] == pytest.approx(-1e-6 * 1e4)
    v = servo_velocity(5e3, 1e4, 1e-6, n_in, 10.0)
    assert v[1] == pytest.approx(+5e-3)  # under-stressed: moves in
    v = servo_velocity(1e9, 1e4, 1.0, np.array([-0.6, 0.8]), 0.5)
    assert np.hypot(*v) == pytest.approx(0.5)  # clamped
    assert np.dot(v, [-0.6, 0.8]) < 0


def test_wall_displacement_area_change_delta_eqs_14_15_17():
    n_in = np.array([0.0, 1.0])
    assert wall_displacement(0.0, -0.1, n_in) == pytest.approx(0.1)  # outward: +
    assert wall_displacement(0.03, 0.04, n_in) == pytest.approx(-0.05)  # inward: -
    # a 10 x 10 box whose 4 walls each moved 0.1 outward: dS = 4 * 0.1 * 10 = 4 -> 4 %
    ds = area_change([0.1] * 4, [10.0] * 4)
    assert ds == pytest.approx(4.0) and delta_percent(ds, 100.0) == pytest.approx(4.0)
    assert delta_percent(-4.0, 100.0) == pytest.approx(4.0)


def test_delta_predicted_closed_form():
    assert delta_predicted(0.18, 2.0, 2.0) == pytest.approx(0.0)  # m' = m
    assert delta_predicted(0.18, 2.0, 1.9) == pytest.approx((1 - 0.95**2) * 100)
    assert delta_predicted(0.3, 3.0, 3.3) == pytest.approx((1.1**2 - 1) * 100)


# --- guards --------------------------------------------------------------------------------------


def _with(**packing):
    s = Settings()
    return dataclasses.replace(
        s, packing=dataclasses.replace(s.packing, **packing), source="test.toml"
    )


@pytest.mark.parametrize(
    "packing, message",
    [
        ({"porosity": 1.5}, r"test\.toml: packing\.porosity = 1\.5: must be in \(0, 1\)"),
        ({"porosity": 0.0}, r"packing\.porosity = 0\.0: must be in \(0, 1\)"),
        (
            {"porosity": 0.05},
            r"packing\.porosity = 0\.05: below 0\.0931, the porosity of the densest",
        ),
        ({"r_min": 0.1, "r_max": 0.05}, r"packing\.r_min = 0\.1, packing\.r_max = 0\.05"),
        ({"m": 0.8}, r"test\.toml: packing\.m = 0\.8: must be >= 1"),
    ],
)
def test_impossible_requests(packing, message):
    with pytest.raises(PlanError, match=message):
        check_request(_with(**packing))


def test_hard_porosity_warns():
    assert DENSEST_DISC_POROSITY == pytest.approx(0.0931, abs=1e-4)
    w = check_request(_with(porosity=0.1))
    assert len(w) == 1 and "densest disc packing" in w[0]
    assert check_request(_with(porosity=0.2)) == []
    assert any("initial solid fraction" in x for x in check_request(_with(m=1.2)))


def test_model_too_small_for_one_particle():
    with pytest.raises(PlanError, match=r"t\.dxf: model area 0\.0001 m2 is too small"):
        plan_packing(geom([box(0, 0, 0.01, 0.01)]), Settings())


def test_region_too_small_for_one_particle():
    s = settings(packing={"r_min": 0.05, "r_max": 0.05, "porosity": 0.2})
    g = geom([box(0, 0, 10, 5)], deliveries=[box(0, 0, 10, 4.99), box(0, 4.99, 10, 5)], s=s)
    with pytest.raises(PlanError, match=r"t\.dxf: region2 \(#D1\): too small for one particle"):
        plan_packing(g, s)


def test_placement_failure_is_a_plan_error():
    s = settings(packing={"m": 1.0, "max_tries": 50, "r_min": 0.1, "r_max": 0.1})
    with pytest.raises(
        PlanError,
        match=r"test\.toml: packing\.max_tries: ball \d+ .* found no "
        r"free place after \d+ tries",
    ):
        plan_packing(geom([box(0, 0, 3, 3)], s=s), s)


# --- placement -----------------------------------------------------------------------------------


def _check_placement(plan):
    b = plan.balls
    g = plan.geometry
    assert b.shape == (plan.n_total, 3)
    assert np.all((b[:, 2] >= plan.r_min0) & (b[:, 2] <= plan.r_max0))
    pairs = cKDTree(b[:, :2]).query_pairs(2 * plan.r_max0, output_type="ndarray")
    if len(pairs):
        d = np.hypot(*(b[pairs[:, 0], :2] - b[pairs[:, 1], :2]).T)
        assert np.all(d >= b[pairs[:, 0], 2] + b[pairs[:, 1], 2])
    # no ball crosses a wall: distance from the centre to every wall segment >= r
    p1 = np.array([w.p1 for w in g.walls])
    p2 = np.array([w.p2 for w in g.walls])
    d = p2 - p1
    rel = b[:, None, :2] - p1[None]
    t = np.clip(np.sum(rel * d, axis=2) / np.sum(d * d, axis=1), 0, 1)
    dist = np.hypot(*(rel - t[..., None] * d).transpose(2, 0, 1))
    assert np.all(dist.min(axis=1) >= b[:, 2])
    assert np.all(shapely.contains_xy(g.domain(), b[:, 0], b[:, 1]))


def test_plan_rectangle_with_hole_two_regions():
    s = settings(packing={"porosity": 0.2, "r_min": 0.1, "r_max": 0.2, "seed": 3})
    g = geom(
        [box(0, 0, 10, 5), box(4, 2, 6, 3)], deliveries=[box(0, 0, 5, 5), box(5, 0, 10, 5)], s=s
    )
    plan = plan_packing(g, s)
    # S = 50 - 2 = 48: N = 4 * 48 * 0.8 / (pi * 0.09) = 543.2 -> 543; equal halves
    assert plan.n_total == 543 and plan.region_counts == (272, 271)
    assert plan.r_min0 == pytest.approx(0.05) and plan.r_max0 == pytest.approx(0.1)
    _check_placement(plan)
    left = plan.balls[plan.ball_region == 0]
    assert np.all(left[:, 0] <= 5) and np.all(plan.balls[plan.ball_region == 1][:, 0] >= 5)
    assert list(plan.ball_region) == sorted(plan.ball_region)
    s_ = math.pi * np.sum(plan.balls[:, 2] ** 2)
    assert plan.ball_area == pytest.approx(s_)
    assert plan.porosity_initial == pytest.approx(1 - s_ / 48)
    assert plan.eta == pytest.approx(math.sqrt(0.8 / (s_ / 48)))
    assert plan.lam == pytest.approx(1.0)
    assert plan.delta_predicted == pytest.approx(abs(1 - plan.eta**2 / 4) * 100)


def test_placement_reproducible_and_seeded():
    s1 = settings(packing={"seed": 5})
    g = geom([box(0, 0, 4, 3)], s=s1)
    a, b = plan_packing(g, s1), plan_packing(g, s1)
    assert np.array_equal(a.balls, b.balls)
    c = plan_packing(g, settings(packing={"seed": 6}))
    assert c.n_total == a.n_total and not np.array_equal(a.balls, c.balls)


def test_placement_uniform_over_area():
    s = settings(packing={"porosity": 0.2, "r_min": 0.02, "r_max": 0.03, "m": 3.0})
    plan = plan_packing(geom([[(0, 0), (8, 0), (8, 4)]], s=s), s)  # a sharp triangle
    x, y = plan.balls[:, 0], plan.balls[:, 1]
    n = plan.n_total
    # fraction of centres in the left half-width (x < 4) should be its area share 1/4 of
    # the triangle, minus the edge strips a ball can't reach; within a few standard errors
    share = np.mean(x < 4)
    assert abs(share - 0.25) < 4 * math.sqrt(0.25 * 0.75 / n) + 0.02
    assert np.mean(y < 2) == pytest.approx(0.75, abs=0.03)


def test_fifty_thousand_balls_in_seconds():
    s = settings(packing={"porosity": 0.18, "r_min": 0.02, "r_max": 0.03, "m": 2.0})
    g = geom([box(0, 0, 14, 10), box(5, 3, 9, 7)], s=s)  # N = 51,843
    t = time.perf_counter()
    plan = plan_packing(g, s)
    elapsed = time.perf_counter() - t
    assert plan.n_total == round(4 * 124 * 0.82 / (math.pi * 0.05**2))
    _check_placement_fast(plan)
    assert elapsed < 10.0  # about 0.5 s on one core


def _check_placement_fast(plan):
    b = plan.balls
    pairs = cKDTree(b[:, :2]).query_pairs(2 * plan.r_max0, output_type="ndarray")
    d = np.hypot(*(b[pairs[:, 0], :2] - b[pairs[:, 1], :2]).T)
    assert np.all(d >= b[pairs[:, 0], 2] + b[pairs[:, 1], 2])
    dist = shapely.distance(shapely.points(b[:, :2]), plan.geometry.domain().boundary)
    assert np.all(dist >= b[:, 2])


@hsettings(max_examples=15, deadline=None)
@given(st.lists(st.floats(3.0, 6.0), min_size=6, max_size=12), st.booleans(), st.integers(0, 1000))
def test_placement_property_random_star_with_hole(radii, with_hole, seed):
    n = len(radii)
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    outer = np.column_stack([np.array(radii) * np.cos(t), np.array(radii) * np.sin(t)])
    rings = [outer] + ([np.array(box(-1, -1, 1, 1))] if with_hole else [])
    s = settings(packing={"porosity": 0.2, "r_min": 0.15, "r_max": 0.25, "seed": seed})
    plan = plan_packing(geom(rings, s=s), s)
    area = shapely.Polygon(outer).area - (4.0 if with_hole else 0.0)
    assert plan.geometry.area == pytest.approx(area)
    # eq. 2 by hand: N = 4 S (1 - n) / (pi (R_min + R_max)^2)
    assert plan.n_total == round(4 * area * 0.8 / (math.pi * 0.4**2))
    _check_placement(plan)
