"""Stage 2: orientation, walls, normals, angles, extensions, clipping, checks; shapely as oracle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from conftest import settings
from hypothesis import HealthCheck, assume, event, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from cad2pfc.config import Settings
from cad2pfc.drawing import Drawing, Outline
from cad2pfc.errors import GeometryError
from cad2pfc.geometry import build_geometry, point_in_polygon
from cad2pfc.rings import clean_ring, interior_angles, signed_area

S = Settings()


def drawing(boundaries, deliveries=(), zones=(), scale=1.0) -> Drawing:
    def outline(pts, layer, i):
        return Outline(np.asarray(pts, dtype=float), layer, f"{i:X}", "LWPOLYLINE")

    return Drawing(
        path=Path("t.dxf"),
        sha256="0" * 64,
        units="m",
        scale=scale,
        boundaries=tuple(outline(p, "BOUNDARY", 0x10 + i) for i, p in enumerate(boundaries)),
        deliveries=tuple(outline(p, "DELIVERY", 0x20 + i) for i, p in enumerate(deliveries)),
        zones=tuple((n, outline(p, f"MAT_{n}", 0x30 + i)) for i, (n, p) in enumerate(zones)),
        ignored_layers=(),
        warnings=(),
    )


def box(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def test_rectangle_drawn_clockwise():
    g = build_geometry(drawing([box(0, 0, 10, 5)[::-1]]), S)
    assert g.area == pytest.approx(50.0)
    assert signed_area(g.outer) > 0
    assert np.allclose(g.outer[0], [0, 0])  # lowest-then-leftmost first
    assert [w.id for w in g.walls] == [1, 2, 3, 4]
    assert np.allclose([w.normal for w in g.walls], [[0, 1], [-1, 0], [0, -1], [1, 0]])
    assert [w.length for w in g.walls] == [10, 5, 10, 5]
    assert all(w.angle1 == pytest.approx(90) and w.angle2 == pytest.approx(90) for w in g.walls)
    e = S.geometry.corner_extension * S.packing.r_max
    w1 = g.walls[0]
    assert np.allclose(w1.q1, [-e, 0]) and np.allclose(w1.q2, [10 + e, 0])
    assert g.sharp_corners == () and len(g.regions) == 1
    assert g.regions[0].area == pytest.approx(50.0) and g.regions[0].handle == ""


def test_hole_clockwise_normals_away_from_hole_no_extension_at_reflex():
    g = build_geometry(drawing([box(4, 4, 6, 6), box(0, 0, 10, 10)]), S)
    assert g.area == pytest.approx(96.0)
    (h,) = g.holes
    assert signed_area(h) < 0 and np.allclose(h[0], [4, 4])
    hole_walls = [w for w in g.walls if w.ring == 1]
    assert [w.id for w in hole_walls] == [5, 6, 7, 8]
    for w in hole_walls:
        mid = (w.p1 + w.p2) / 2
        assert np.dot(mid - [5, 5], w.normal) > 0  # into the domain = away from the hole
        assert w.angle1 == pytest.approx(270) and np.allclose(w.q1, w.p1)
        assert np.allclose(w.q2, w.p2)
    assert shapely.Polygon(g.outer, g.holes).area == pytest.approx(g.area)


def test_l_shape_angles_and_extensions():
    g = build_geometry(drawing([[(0, 0), (4, 0), (4, 2), (2, 2), (2, 4), (0, 4)]]), S)
    angles = {(float(w.p1[0]), float(w.p1[1])): w.angle1 for w in g.walls}
    assert angles[(2.0, 2.0)] == pytest.approx(270)
    assert sum(angles.values()) == pytest.approx((6 - 2) * 180)
    for w in g.walls:
        assert np.allclose(w.q1, w.p1) == (w.angle1 > 180)
        assert np.allclose(w.q2, w.p2) == (w.angle2 > 180)
        assert np.linalg.norm(w.q2 - w.q1) >= w.length


def test_sharp_corner_flagged():
    g = build_geometry(drawing([[(0, 0), (9, 0), (9, 4)]]), S)
    ((x, y, a),) = g.sharp_corners
    assert (x, y) == (0, 0) and a == pytest.approx(math.degrees(math.atan2(4, 9)))
    assert any("sharp corner at (0, 0)" in w for w in g.warnings)
    g = build_geometry(drawing([[(0, 0), (9, 0), (9, 4)]]), settings(geometry={"sharp_angle": 20}))
    assert g.sharp_corners == ()


def test_clean_drops_duplicates_and_collinear_points():
    pts = [(0, 0), (0, 0), (5, 0), (10, 0), (10, 0), (10, 5), (0, 5), (0, 2.5), (0, 0)]
    ring = clean_ring(np.array(pts, dtype=float), 1e-9, 1e-9)
    assert len(ring) == 4
    g = build_geometry(drawing([pts]), S)
    assert len(g.walls) == 4 and g.area == pytest.approx(50)


def test_survey_coordinates_keep_precision():
    e0, n0 = 512345.678, 4231987.654
    small = [(e0 + x, n0 + y) for x, y in [(0, 0), (1e-3, 0), (1e-3, 2e-3), (0, 2e-3)]]
    g = build_geometry(drawing([small]), settings(packing={"r_min": 1e-5, "r_max": 1e-5}))
    assert np.allclose(g.origin, [512345, 4231987])
    assert g.area == pytest.approx(2e-6, rel=1e-9)
    assert np.allclose(g.to_drawing(g.outer), np.array(small), rtol=0, atol=1e-9)
    assert np.abs(g.outer).max() < 1.0


def test_delivery_clipped_with_warning_and_triangulated():
    g = build_geometry(
        drawing(
            [box(0, 0, 10, 10), box(4, 4, 6, 6)], deliveries=[box(0, 0, 10, 5), box(-5, 5, 10, 12)]
        ),
        S,
    )
    r1, r2 = g.regions
    assert r1.area == pytest.approx(50 - 2) and r2.area == pytest.approx(50 - 2)
    assert [r.name for r in g.regions] == ["region1", "region2"]
    for r in g.regions:
        tri_area = sum(abs(signed_area(t)) for t in r.triangles)
        assert tri_area == pytest.approx(r.area)
        assert signed_area(r.polygon) > 0
    clipped = [w for w in g.warnings if "partly outside" in w]
    assert len(clipped) == 2 and "#21" in clipped[1] and "from 105 to 48" in clipped[1]


def test_uncovered_and_overlapping_regions_warn():
    g = build_geometry(
        drawing([box(0, 0, 10, 10)], deliveries=[box(0, 0, 6, 5), box(4, 0, 10, 5)]), S
    )
    assert any("overlap" in w for w in g.warnings)
    assert any("uncovered" in w and "50 m2" in w for w in g.warnings)


def test_zone_precedence_and_area_inside():
    s = settings(materials={"sand": {}, "clay": {}}, zones={"order": ["clay", "sand"]})
    g = build_geometry(
        drawing(
            [box(0, 0, 10, 10)], zones=[("sand", box(-1, -1, 11, 6)), ("clay", box(0, 4, 10, 20))]
        ),
        s,
    )
    assert [z.material for z in g.zones] == ["clay", "sand"]
    assert g.zones[0].area == pytest.approx(60) and g.zones[1].area == pytest.approx(60)
    s2 = settings(materials={"sand": {}, "clay": {}})
    g2 = build_geometry(
        drawing(
            [box(0, 0, 10, 10)], zones=[("clay", box(0, 4, 10, 20)), ("sand", box(-1, -1, 11, 6))]
        ),
        s2,
    )
    assert [z.material for z in g2.zones] == ["sand", "clay"]  # table order


# --- bad geometry: one test per case, asserting the message --------------------------------------


@pytest.mark.parametrize(
    "case, kwargs, message",
    [
        (
            "self-intersecting",
            {"boundaries": [[(0, 0), (4, 4), (4, 0), (0, 4)]]},
            r"t\.dxf: LWPOLYLINE #10 on layer BOUNDARY: boundary outline intersects itself at \(2, 2\)",
        ),
        (
            "zero area",
            {"boundaries": [[(0, 0), (4, 0), (8, 0)]]},
            r"t\.dxf: LWPOLYLINE #10 on layer BOUNDARY: boundary outline has zero area",
        ),
        (
            "hole touches outer",
            {"boundaries": [box(0, 0, 10, 10), box(0, 4, 2, 6)]},
            r"t\.dxf: LWPOLYLINE #11 on layer BOUNDARY: touches or crosses LWPOLYLINE #10 on layer "
            r"BOUNDARY at \(0, [456]",
        ),
        (
            "hole crosses outer",
            {"boundaries": [box(0, 0, 10, 10), box(8, 4, 12, 6)]},
            r"#11 on layer BOUNDARY: touches or crosses LWPOLYLINE #10",
        ),
        (
            "two outers",
            {"boundaries": [box(0, 0, 1, 1), box(3, 0, 4, 1)]},
            r"t\.dxf: layer BOUNDARY: more than one outer boundary \(LWPOLYLINE #10 on layer BOUNDARY, "
            r"LWPOLYLINE #11 on layer BOUNDARY\)",
        ),
        (
            "island in hole",
            {"boundaries": [box(0, 0, 10, 10), box(2, 2, 8, 8), box(4, 4, 6, 6)]},
            r"LWPOLYLINE #12 on layer BOUNDARY: lies inside a hole",
        ),
        (
            "delivery outside",
            {"boundaries": [box(0, 0, 10, 10)], "deliveries": [box(20, 0, 30, 5)]},
            r"t\.dxf: LWPOLYLINE #20 on layer DELIVERY: delivery region lies entirely outside the model "
            r"area \(near \(20, 0\)\)",
        ),
        (
            "delivery in hole",
            {"boundaries": [box(0, 0, 10, 10), box(2, 2, 8, 8)], "deliveries": [box(3, 3, 5, 5)]},
            r"#20 on layer DELIVERY: delivery region lies entirely outside",
        ),
        (
            "zone outside",
            {"boundaries": [box(0, 0, 10, 10)], "zones": [("sand", box(20, 0, 30, 5))]},
            r"t\.dxf: LWPOLYLINE #30 on layer MAT_sand: material zone has no area inside the model",
        ),
        (
            "zone zero area",
            {"boundaries": [box(0, 0, 10, 10)], "zones": [("sand", [(1, 1), (2, 2), (3, 3)])]},
            r"#30 on layer MAT_sand: material zone has zero area",
        ),
        (
            "zone bow-tie",
            {
                "boundaries": [box(0, 0, 10, 10)],
                "zones": [("sand", [(0, 0), (4, 4), (4, 0), (0, 4)])],
            },
            r"#30 on layer MAT_sand: material zone intersects itself at \(2, 2\)",
        ),
        (
            "non-finite",
            {"boundaries": [[(0, 0), (np.inf, 0), (1, 1)]]},
            r"t\.dxf: LWPOLYLINE #10 on layer BOUNDARY: non-finite coordinate",
        ),
    ],
)
def test_bad_geometry(case, kwargs, message):
    with pytest.raises(GeometryError, match=message):
        build_geometry(drawing(**kwargs), settings(materials={"sand": {}}))


def test_zone_without_material_table():
    with pytest.raises(
        GeometryError,
        match=r"#30 on layer MAT_gravel: material 'gravel' has no "
        r"\[materials\.gravel\] table in test\.toml",
    ):
        build_geometry(
            drawing([box(0, 0, 10, 10)], zones=[("gravel", box(0, 0, 5, 5))]), settings()
        )


def test_self_intersection_reported_in_drawing_units():
    e0 = 500000.0
    bow = [(e0, 0), (e0 + 4000, 4000), (e0 + 4000, 0), (e0, 4000)]  # mm drawing -> m
    d = drawing([np.array(bow) * 0.001], scale=0.001)
    with pytest.raises(GeometryError, match=r"at \(502000, 2000\)"):
        build_geometry(d, S)


# --- property tests against shapely --------------------------------------------------------------


@st.composite
def star(draw, cx, cy, r_lo, r_hi, n_lo=3, n_hi=12):
    """A simple polygon, star-shaped about (cx, cy), angular gaps within a factor 2."""
    n = draw(st.integers(n_lo, n_hi))
    gaps = np.array(draw(st.lists(st.floats(0.5, 1.0), min_size=n, max_size=n)))
    angles = draw(st.floats(0, 2 * math.pi)) + np.cumsum(gaps) / gaps.sum() * 2 * math.pi
    radii = np.array(draw(st.lists(st.floats(r_lo, r_hi), min_size=n, max_size=n)))
    pts = np.column_stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)])
    if draw(st.booleans()):
        pts = pts[::-1]
    return pts


@st.composite
def polygon_with_holes(draw):
    outer = draw(star(0.0, 0.0, 5.0, 10.0, 8, 16))  # edges stay > 3.8 from the centre
    holes = []
    centres = draw(st.permutations([(-2.5, 0.0), (2.5, 0.0), (0.0, 2.5)]))
    for cx, cy in centres[: draw(st.integers(0, 3))]:
        holes.append(draw(star(cx, cy, 0.3, 1.2, 3, 8)))
    poly = shapely.Polygon(outer, holes)
    assume(poly.is_valid and all(shapely.Polygon(h).is_valid for h in holes))
    assume(all(shapely.Polygon(outer).contains(shapely.Polygon(h)) for h in holes))
    assume(all(shapely.Polygon(h).area > 1e-3 for h in holes))
    return outer, holes


@hsettings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(polygon_with_holes(), st.integers(0, 2**31 - 1))
def test_properties_match_shapely(ph, seed):
    outer, holes = ph
    event(f"holes: {len(holes)}")
    g = build_geometry(drawing([outer, *holes]), settings(packing={"r_min": 0.01, "r_max": 0.01}))
    oracle = shapely.Polygon(outer, holes)
    # area
    assert g.area == pytest.approx(oracle.area, rel=1e-9)
    # orientation: outer CCW, holes CW (shapely's is_ccw as oracle)
    assert shapely.LinearRing(g.outer).is_ccw
    assert all(not shapely.LinearRing(h).is_ccw for h in g.holes)
    assert len(g.holes) == len(holes)
    # normals: a small step along the normal from a wall's midpoint lands inside the domain
    domain = shapely.Polygon(g.outer, g.holes)
    for w in g.walls:
        assert np.hypot(*w.normal) == pytest.approx(1.0)
        assert np.dot(w.normal, w.p2 - w.p1) == pytest.approx(0.0, abs=1e-9)
        mid = (w.p1 + w.p2) / 2
        eps = 1e-4 * w.length
        if domain.boundary.distance(shapely.Point(mid)) < 1e-12:
            assert domain.contains(shapely.Point(mid + eps * w.normal))
            assert not domain.contains(shapely.Point(mid - eps * w.normal))
    # interior angles of each ring sum to (n - 2) 180 on the domain side
    assert interior_angles(g.outer).sum() == pytest.approx((len(g.outer) - 2) * 180)
    for h in g.holes:
        assert interior_angles(h).sum() == pytest.approx((len(h) + 2) * 180)
    # eq. 18 crossing number vs shapely, away from the edges
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-11, 11, size=(400, 2))
    local_outer = shapely.Polygon(g.outer)
    far = shapely.distance(shapely.points(pts), local_outer.boundary) > 1e-9
    got = point_in_polygon(pts, g.outer)
    want = shapely.contains_xy(local_outer, pts[:, 0], pts[:, 1])
    assert np.array_equal(got[far], want[far])
    for h in g.holes:
        hp = shapely.Polygon(h)
        far = shapely.distance(shapely.points(pts), hp.boundary) > 1e-9
        assert np.array_equal(
            point_in_polygon(pts, h)[far], shapely.contains_xy(hp, pts[:, 0], pts[:, 1])[far]
        )


def test_point_in_polygon_vertex_on_ray_counted_once():
    diamond = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], dtype=float)
    pts = np.array([[-0.5, 0.0], [0.0, 0.0], [2.0, 0.0], [-2.0, 0.0], [0.0, 1.5]])
    assert point_in_polygon(pts, diamond).tolist() == [True, True, False, False, False]


def test_extension_into_a_narrow_slot_is_dropped():
    slot = [(0, 0), (10, 0), (10, 10), (5.05, 10), (5.05, 2), (4.95, 2), (4.95, 10), (0, 10)]
    s = settings(geometry={"corner_extension": 2.5})  # e = 2.5 * 0.08 = 0.2 m > 0.1
    g = build_geometry(drawing([slot]), s)
    top_right = next(w for w in g.walls if np.allclose(w.p2, [5.05, 10]))
    assert np.allclose(top_right.q2, top_right.p2)  # would cross the slot
    assert np.allclose(top_right.q1, [10.2, 10])  # the other end is extended
    assert any("(5.05, 10): wall extension would enter" in w for w in g.warnings)
    g = build_geometry(drawing([slot]), S)  # e = 0.08 fits in the slot
    top_right = next(w for w in g.walls if np.allclose(w.p2, [5.05, 10]))
    assert np.allclose(top_right.q2, [4.97, 10])
