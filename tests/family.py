"""The acceptance family: seeded drawings nobody tuned for (issue 9, item 6).

Each :class:`Member` is a drawing (DXF, written with ezdxf, metres) plus a settings file that sets
ONLY ``packing.porosity``, ``packing.r_min`` and ``packing.r_max`` (and the ``[materials.*]``
tables its ``MAT_`` zones need); every other setting is the default. Two named members come from
the issue: the 10 x 5 m rectangle with NO settings file, and the 60 x 30 m slope with a berm
(n = 0.16, R 0.15-0.30 m, servo 20 kPa: the issue's case also sets ``servo.stress``).

What the generated members cover (each draws from a seeded ``random.Random``):

* outlines: convex (points on an ellipse) and concave (star-shaped) polygons of 3-40 vertices
  with every interior angle >= 15 degrees, plus a wedge whose tip is exactly 15 degrees;
* holes: CIRCLEs and arches (a rectangle under a half circle: an LWPOLYLINE with bulge 1);
* curved outer edges: LWPOLYLINE bulges, or the whole outline as a LINE/ARC chain;
* delivery regions: none (the whole area), one partial 3DFACE, or several 3DFACEs in strips;
* overlapping ``MAT_`` zones, with their ``[materials.<name>]`` tables (table order = precedence);
* porosity targets in [0.15, 0.25], radius ratios R_max / R_min in [1.5, 3];
* both script dialects (pfc4 and pfc7).

Sizes: the drawing is scaled so that eq. 2 gives about ``target_n`` balls
(S = N pi (R_min + R_max)^2 / (4 (1 - n))).

API (kept stable for the bench script and other branches):
``generated(seed, count, n_range)``, ``ci_slice()``, ``full_family()``,
``rectangle_no_settings(dialect)``, ``slope_berm(dialect)``, ``write_member(member, folder)``.
This module imports ezdxf, so it lives in ``tests/`` (only ``dxf_reader`` imports ezdxf in
``src/``).
"""

from __future__ import annotations

import math
import random
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import ezdxf
import shapely

Point = tuple[float, float]

MIN_ANGLE = 15.0  # smallest interior angle drawn (degrees)
POROSITY_RANGE = (0.15, 0.25)
RATIO_RANGE = (1.5, 3.0)
MATERIAL_POOL = (("sand", 2600.0, 0.5), ("clay", 2500.0, 0.4), ("rock", 2700.0, 0.6))


@dataclass(frozen=True)
class Hole:
    kind: str  # "circle" or "arch"
    centre: Point  # circle centre; arch: middle of the flat bottom
    size: float  # circle radius; arch: half width (= arc radius)
    height: float = 0.0  # arch: height of the straight sides


@dataclass(frozen=True)
class Member:
    name: str
    dialect: str  # "pfc4" or "pfc7"
    outer: tuple[Point, ...]  # counter-clockwise vertices, metres
    bulges: tuple[float, ...] = ()  # per vertex (edge i -> i+1); () = straight edges
    outline: str = "lwpolyline"  # "lwpolyline" or "lines" (LINE/ARC chain)
    holes: tuple[Hole, ...] = ()
    deliveries: tuple[tuple[Point, ...], ...] = ()  # 3DFACE corners (3 or 4); () = whole area
    zones: tuple[tuple[str, tuple[Point, ...]], ...] = ()
    porosity: float | None = None  # None with r_min/r_max: no settings file at all
    r_min: float | None = None
    r_max: float | None = None
    extra_toml: str = ""  # only the named slope member (servo.stress)
    features: tuple[str, ...] = field(default=())

    def settings_toml(self) -> str | None:
        """The settings file: porosity and radii only (plus material tables), or None."""
        if self.porosity is None:
            return None
        lines = [
            "# acceptance family member: only porosity and radii are set",
            "[packing]",
            f"porosity = {self.porosity!r}",
            f"r_min = {self.r_min!r}",
            f"r_max = {self.r_max!r}",
        ]
        if self.extra_toml:
            lines += ["", self.extra_toml.strip()]
        pool = {name: (rho, mu) for name, rho, mu in MATERIAL_POOL}
        for mat in dict.fromkeys(m for m, _ in self.zones):
            rho, mu = pool[mat]
            lines += ["", f"[materials.{mat}]", f"density = {rho!r}", f"friction = {mu!r}"]
        return "\n".join(lines) + "\n"

    def polygon(self) -> shapely.Polygon:
        """The model area (outer minus holes) as drawn, curves flattened (for checks)."""
        outer = shapely.Polygon(flatten(self.outer, self.bulges))
        for h in self.holes:
            outer = outer.difference(hole_polygon(h))
        return outer


# --- geometry helpers ---------------------------------------------------------------------------


def _arc(a: Point, b: Point, bulge: float, step_deg: float = 5.0) -> list[Point]:
    """Points strictly between a and b on the arc of the given bulge (DXF convention:
    bulge = tan(sweep / 4), positive = counter-clockwise)."""
    if bulge == 0.0:
        return []
    sweep = 4.0 * math.atan(bulge)
    chord = math.dist(a, b)
    r = chord / (2.0 * math.sin(abs(sweep) / 2.0))
    mx, my = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
    dx, dy = (b[0] - a[0]) / chord, (b[1] - a[1]) / chord
    h = r * math.cos(sweep / 2.0) * (1.0 if sweep > 0 else -1.0)  # centre left of a CCW arc
    cx, cy = mx - dy * h, my + dx * h
    a0 = math.atan2(a[1] - cy, a[0] - cx)
    k = max(2, int(abs(math.degrees(sweep)) / step_deg))
    return [
        (cx + r * math.cos(a0 + sweep * i / k), cy + r * math.sin(a0 + sweep * i / k))
        for i in range(1, k)
    ]


def _arc_centre(a: Point, b: Point, bulge: float) -> tuple[Point, float, float, float]:
    """(centre, radius, start angle, end angle) in degrees of a bulged edge, CCW from start."""
    sweep = 4.0 * math.atan(bulge)
    chord = math.dist(a, b)
    r = chord / (2.0 * math.sin(abs(sweep) / 2.0))
    mx, my = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
    dx, dy = (b[0] - a[0]) / chord, (b[1] - a[1]) / chord
    h = r * math.cos(sweep / 2.0)
    s = 1.0 if sweep > 0 else -1.0
    c = (mx - dy * h * s, my + dx * h * s)
    ta = math.degrees(math.atan2(a[1] - c[1], a[0] - c[0]))
    tb = math.degrees(math.atan2(b[1] - c[1], b[0] - c[0]))
    return c, r, (ta, tb) if sweep > 0 else (tb, ta)  # type: ignore[return-value]


def flatten(points: Sequence[Point], bulges: Sequence[float] = ()) -> list[Point]:
    out: list[Point] = []
    n = len(points)
    for i, p in enumerate(points):
        out.append(p)
        if bulges and bulges[i]:
            out += _arc(p, points[(i + 1) % n], bulges[i])
    return out


def hole_polygon(h: Hole) -> shapely.Polygon:
    if h.kind == "circle":
        return shapely.Point(h.centre).buffer(h.size, quad_segs=32)
    return shapely.Polygon(flatten(*arch_vertices(h)))


def arch_vertices(h: Hole) -> tuple[list[Point], list[float]]:
    """Arch as a closed LWPOLYLINE: bottom, right side, half circle (bulge 1), left side."""
    x, y, w, t = h.centre[0], h.centre[1], h.size, h.height
    return [(x - w, y), (x + w, y), (x + w, y + t), (x - w, y + t)], [0.0, 0.0, 1.0, 0.0]


def interior_angles(points: Sequence[Point]) -> list[float]:
    """Interior angles (degrees) of a counter-clockwise simple polygon."""
    n = len(points)
    out = []
    for i in range(n):
        ax, ay = points[i - 1]
        bx, by = points[i]
        cx, cy = points[(i + 1) % n]
        a1 = math.atan2(ay - by, ax - bx)
        a2 = math.atan2(cy - by, cx - bx)
        out.append(math.degrees((a1 - a2) % (2 * math.pi)))
    return out


def _scaled(points: Sequence[Point], s: float) -> tuple[Point, ...]:
    return tuple((round(x * s, 4), round(y * s, 4)) for x, y in points)


def _polygon_vertices(rng: random.Random, k: int, concave: bool) -> list[Point]:
    """A simple CCW polygon of k vertices, every interior angle >= MIN_ANGLE (unit size)."""
    for _ in range(10_000):
        gaps = [rng.uniform(0.5, 1.5) for _ in range(k)]
        tot = sum(gaps)
        angles, acc = [], rng.uniform(0, 2 * math.pi)
        for g in gaps:
            angles.append(acc)
            acc += 2 * math.pi * g / tot
        ax, ay = 1.0, rng.uniform(0.5, 1.0)
        pts = []
        for a in angles:
            r = rng.uniform(0.45, 1.0) if concave else 1.0
            pts.append((ax * r * math.cos(a), ay * r * math.sin(a)))
        ang = interior_angles(pts)
        poly = shapely.Polygon(pts)
        if not poly.is_valid or min(ang) < MIN_ANGLE:
            continue
        if concave and k >= 4 and max(ang) <= 180.0:
            continue
        return pts
    raise RuntimeError("no polygon found")  # pragma: no cover - 10,000 tries always succeed


# --- members ------------------------------------------------------------------------------------


def _target_area(n: int, porosity: float, r_min: float, r_max: float) -> float:
    """S for N balls by eq. 2: N = 4 S (1 - n) / (pi (R_min + R_max)^2)."""
    return n * math.pi * (r_min + r_max) ** 2 / (4.0 * (1.0 - porosity))


# the first members are fixed recipes so that even a short slice covers every feature:
# (outline kind, vertices, curved edge, holes, deliveries, zones)
RECIPES = (
    ("convex", 6, "line-arc", (), "partial", 0),
    ("concave", 23, "", ("circle", "arch"), "strips", 2),
    ("wedge15", 3, "", (), "whole", 1),
    ("convex", 40, "bulge", ("arch",), "strips", 3),
)


def _member(rng: random.Random, index: int, target_n: int) -> Member:
    porosity = round(rng.uniform(*POROSITY_RANGE), 3)
    ratio = rng.uniform(*RATIO_RANGE)
    r_min = round(rng.uniform(0.05, 0.2), 3)
    r_max = round(r_min * ratio, 3)
    if index < len(RECIPES):
        kind, k, curve, hole_kinds, mode, nz = RECIPES[index]
    else:
        kind = rng.choice(("convex", "concave", "concave", "wedge15"))
        sizes = (3, 4, 5, 6, 8, 12, 20, 40) if kind == "convex" else (4, 5, 6, 8, 12, 20, 40)
        k = 3 if kind == "wedge15" else rng.choice(sizes)
        curve = rng.choice(("", "bulge", "line-arc")) if kind == "convex" else ""
        hole_kinds = (
            ()
            if kind == "wedge15" or rng.random() < 0.4
            else tuple(rng.choice(("circle", "arch")) for _ in range(rng.choice((1, 2))))
        )
        mode = rng.choice(("whole", "partial", "strips"))
        nz = rng.choice((0, 0, 1, 2, 3))
    if kind == "wedge15":
        # tip at (0, 0): atan(tan 15 deg) = 15 degrees exactly; the other corners 90 and 75
        pts = [(0.0, 0.0), (1.0, 0.0), (1.0, math.tan(math.radians(MIN_ANGLE)))]
    else:
        pts = _polygon_vertices(rng, k, kind == "concave")
    features = [kind, f"{k}v"]
    unit = shapely.Polygon(pts)
    bulges: list[float] = []
    outline = "lwpolyline"
    if curve:
        bulges = [0.0] * k
        bulges[rng.randrange(k)] = round(rng.uniform(0.1, 0.3), 3)  # outward on a CCW ring
        outline = "lines" if curve == "line-arc" else "lwpolyline"
        features.append(curve)
        unit = shapely.Polygon(flatten(pts, bulges))
    scale = math.sqrt(_target_area(target_n, porosity, r_min, r_max) / unit.area)
    clearance = 6.0 * r_max / scale  # holes stay 6 R_max clear of walls
    holes: list[Hole] = []
    for hk in hole_kinds:
        size = rng.uniform(0.08, 0.14) * math.sqrt(unit.area)
        room = unit.buffer(-(size * (2.0 if hk == "arch" else 1.0) + clearance))
        for h0 in holes:
            room = room.difference(hole_polygon(h0).buffer(2.5 * size + clearance))
        if room.is_empty or room.area <= 0:
            continue
        c = _random_point(rng, room)
        h = (
            Hole("arch", (c[0], c[1] - size), size, size * rng.uniform(0.3, 1.0))
            if hk == "arch"
            else Hole("circle", c, size)
        )
        if unit.contains(hole_polygon(h).buffer(clearance)):
            holes.append(h)
            features.append(hk)
    if holes:
        area = unit.area - sum(hole_polygon(h).area for h in holes)
        scale = math.sqrt(_target_area(target_n, porosity, r_min, r_max) / area)
    outer = _scaled(pts, scale)
    holes_m = tuple(
        Hole(
            h.kind,
            (round(h.centre[0] * scale, 4), round(h.centre[1] * scale, 4)),
            round(h.size * scale, 4),
            round(h.height * scale, 4),
        )
        for h in holes
    )
    x0, y0, x1, y1 = shapely.Polygon(flatten(outer, bulges)).bounds
    deliveries: tuple[tuple[Point, ...], ...] = ()
    if mode == "partial":
        xm = x0 + rng.uniform(0.35, 0.7) * (x1 - x0)
        deliveries = (((x0, y0), (xm, y0), (xm, y1), (x0, y1)),)
        features.append("partial-delivery")
    elif mode == "strips":
        parts = rng.choice((2, 3))
        cuts = [y0 + (y1 - y0) * i / parts for i in range(parts + 1)]
        deliveries = tuple(
            ((x0, a), (x1, a), (x1, b), (x0, b)) for a, b in zip(cuts, cuts[1:], strict=False)
        )
        features.append(f"{parts}-deliveries")
    deliveries = tuple(tuple((round(x, 4), round(y, 4)) for x, y in d) for d in deliveries)
    zones: list[tuple[str, tuple[Point, ...]]] = []
    for j, (mat, _, _) in enumerate(MATERIAL_POOL[:nz]):
        a = round(y0 + (y1 - y0) * j / (nz + 1), 4)
        b = round(y0 + (y1 - y0) * (j + 2) / (nz + 1), 4)  # bands overlap by one step
        zones.append((mat, ((x0 - 1, a), (x1 + 1, a), (x1 + 1, b), (x0 - 1, b))))
    if nz:
        features.append(f"{nz}-zones")
    return Member(
        name=f"g{index:02d}-{kind}-{k}v",
        dialect=("pfc4", "pfc7")[index % 2],
        outer=outer,
        bulges=tuple(bulges),
        outline=outline,
        holes=holes_m,
        deliveries=deliveries,
        zones=tuple(zones),
        porosity=porosity,
        r_min=r_min,
        r_max=r_max,
        features=tuple(features),
    )


def _random_point(rng: random.Random, region: shapely.Geometry) -> Point:
    x0, y0, x1, y1 = region.bounds
    for _ in range(10_000):
        p = (rng.uniform(x0, x1), rng.uniform(y0, y1))
        if region.contains(shapely.Point(p)):
            return p
    c = region.representative_point()
    return (c.x, c.y)


def generated(
    seed: int = 9, count: int = 12, n_range: tuple[int, int] = (300, 1500)
) -> list[Member]:
    """``count`` seeded members, each planned for a ball count drawn from ``n_range``."""
    rng = random.Random(seed)
    out = []
    for i in range(count):
        target = rng.randint(*n_range)
        out.append(_member(random.Random(rng.getrandbits(32)), i, target))
    return out


def rectangle_no_settings(dialect: str = "pfc4") -> Member:
    """The issue's plain 10 x 5 m rectangle with no settings file at all (3,089 balls)."""
    return Member(
        name="rect10x5-defaults",
        dialect=dialect,
        outer=((0.0, 0.0), (10.0, 0.0), (10.0, 5.0), (0.0, 5.0)),
        features=("rectangle", "no-settings"),
    )


SLOPE_SERVO = "[servo]\nstress = 2e4"


def slope_berm(dialect: str = "pfc4") -> Member:
    """The issue's 60 x 30 m slope with a berm: 8 walls, 4 DELIVERY faces, 3 overlapping MAT
    zones, n = 0.16, R 0.15-0.30 m, servo 20 kPa (1,356 m2, about 7,160 balls: bench only)."""
    outer = (
        (0.0, 0.0),
        (60.0, 0.0),
        (60.0, 30.0),
        (35.0, 30.0),
        (25.0, 20.0),
        (18.0, 20.0),
        (6.0, 8.0),
        (0.0, 8.0),
    )  # 1,356 m2
    faces = (
        ((0.0, 0.0), (60.0, 0.0), (60.0, 8.0), (0.0, 8.0)),
        ((0.0, 8.0), (60.0, 8.0), (60.0, 20.0), (0.0, 20.0)),  # overhangs the face
        ((18.0, 20.0), (40.0, 20.0), (40.0, 30.0), (18.0, 30.0)),  # overhangs the face
        ((40.0, 20.0), (60.0, 20.0), (60.0, 30.0), (40.0, 30.0)),
    )
    zones = (
        ("rock", ((-1.0, -1.0), (61.0, -1.0), (61.0, 8.0), (-1.0, 4.0))),
        ("clay", ((-1.0, 3.0), (61.0, 3.0), (61.0, 20.0), (-1.0, 20.0))),
        ("sand", ((-1.0, 16.0), (61.0, 16.0), (61.0, 31.0), (-1.0, 31.0))),
    )
    return Member(
        name="slope-berm",
        dialect=dialect,
        outer=outer,
        deliveries=faces,
        zones=zones,
        porosity=0.16,
        r_min=0.15,
        r_max=0.3,
        extra_toml=SLOPE_SERVO,
        features=("slope", "berm", "4-deliveries", "3-zones"),
    )


def ci_slice() -> list[Member]:
    """The members CI runs: small (about 300-1,500 balls each), covering every feature.

    They follow the same four recipes as the full family's g00-g03 but are drawn for another
    size range, so their random details (vertices, hole places, strip counts) differ from those
    members of the same name."""
    return generated(seed=9, count=4, n_range=(300, 900))


def full_family(seed: int = 9, count: int = 24) -> list[Member]:
    """The bench family: the generated members (bigger), the named ones in both dialects."""
    return [
        *generated(seed=seed, count=count, n_range=(500, 4000)),
        rectangle_no_settings("pfc4"),
        rectangle_no_settings("pfc7"),
        slope_berm("pfc4"),
        slope_berm("pfc7"),
    ]


# --- writing ------------------------------------------------------------------------------------


def _doc() -> ezdxf.document.Drawing:
    ezdxf.options.write_fixed_meta_data_for_testing = True  # no timestamps or random GUIDs
    doc = ezdxf.new("R2010", setup=False)
    doc.header["$INSUNITS"] = 6
    for name in ("BOUNDARY", "DELIVERY", *(f"MAT_{m}" for m, _, _ in MATERIAL_POOL)):
        doc.layers.add(name)
    return doc


def write_member(member: Member, folder: Path) -> tuple[Path, Path | None]:
    """Write ``<name>.dxf`` (and ``<name>.toml`` unless the member has no settings) into
    ``folder``; returns both paths (the second None when there is no settings file)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    doc = _doc()
    msp = doc.modelspace()
    b = {"layer": "BOUNDARY"}
    n = len(member.outer)
    bulges = member.bulges or (0.0,) * n
    if member.outline == "lines":
        for i in range(n):
            p, q = member.outer[i], member.outer[(i + 1) % n]
            if bulges[i]:
                c, r, (t0, t1) = _arc_centre(p, q, bulges[i])
                msp.add_arc(c, r, t0, t1, dxfattribs=b)
            else:
                msp.add_line(p, q, dxfattribs=b)
    else:
        msp.add_lwpolyline(
            [(x, y, 0, 0, bb) for (x, y), bb in zip(member.outer, bulges, strict=True)],
            format="xyseb",
            close=True,
            dxfattribs=b,
        )
    for h in member.holes:
        if h.kind == "circle":
            msp.add_circle(h.centre, h.size, dxfattribs=b)
        else:
            pts, bb = arch_vertices(h)
            msp.add_lwpolyline(
                [(x, y, 0, 0, g) for (x, y), g in zip(pts, bb, strict=True)],
                format="xyseb",
                close=True,
                dxfattribs=b,
            )
    for face in member.deliveries:
        corners = list(face) + [face[-1]] * (4 - len(face))
        msp.add_3dface([(x, y, 0.0) for x, y in corners], dxfattribs={"layer": "DELIVERY"})
    for mat, ring in member.zones:
        msp.add_lwpolyline(ring, close=True, dxfattribs={"layer": f"MAT_{mat}"})
    doc.classes.add_required_classes(doc.dxfversion)
    doc.classes.classes = OrderedDict(sorted(doc.classes.classes.items()))
    dxf = folder / f"{member.name}.dxf"
    doc.saveas(dxf)
    text = member.settings_toml()
    toml = None
    if text is not None:
        toml = folder / f"{member.name}.toml"
        toml.write_text(text, encoding="utf-8")
    return dxf, toml


# --- running a member ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """One member built and verified with the public pipeline (``build`` + ``validate``)."""

    name: str
    dialect: str
    features: tuple[str, ...]
    n_balls: int | None  # None: the build refused
    criteria: tuple[tuple[str, float | None, float, bool | None], ...]  # key, value, limit, pass
    passed: bool  # every criterion PASSED (n/a counts as not passed)
    seconds: float
    error: str | None = None  # the build's or replay's one-line error
    servo_cycles: tuple[int, ...] = ()  # cycles of each servo run the script printed, in order

    @property
    def servo_total(self) -> int:
        """All servo cycles of the run (genesis servo + re-balance)."""
        return sum(self.servo_cycles)

    def failing(self) -> list[str]:
        """Keys of criteria that did not pass (failed or could not be measured)."""
        return [k for k, _, _, ok in self.criteria if ok is not True]

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "dialect": self.dialect,
            "features": list(self.features),
            "n_balls": self.n_balls,
            "passed": self.passed,
            "seconds": round(self.seconds, 1),
            "error": self.error,
            "servo_cycles": list(self.servo_cycles),
            "criteria": [
                {"key": k, "value": v, "threshold": t, "passed": ok}
                for k, v, t, ok in self.criteria
            ],
        }


def evaluate(member: Member, folder: Path, *, pictures: bool = False) -> Outcome:
    """Write the member into ``folder``, build its script with the settings file as a user would
    (``<drawing>.toml`` beside the drawing), replay and validate it."""
    import time

    from cad2pfc.errors import Cad2PfcError
    from cad2pfc.pipeline import build, settings_for
    from cad2pfc.replay import ReplayOptions, replay_script
    from cad2pfc.report.validate import planned_model, validate_result

    t0 = time.perf_counter()
    folder = Path(folder) / member.name / member.dialect
    dxf, _ = write_member(member, folder)
    n = None
    try:
        res = build(dxf, folder / "out", settings_for(dxf), dialect=member.dialect)
        n = res.plan.n_total
        # validate_script's path (replay, then measure), keeping the FISH output it drops
        run = replay_script(res.script, ReplayOptions(out_dir=folder / "out"))
        (folder / "out" / "out.txt").write_text("".join(f"{x}\n" for x in run.output))
        model = planned_model(res.script, None, res.plan)
        v = validate_result(run, model, folder / "out", pictures=pictures)
    except Cad2PfcError as exc:
        return Outcome(
            member.name,
            member.dialect,
            member.features,
            n,
            (),
            False,
            time.perf_counter() - t0,
            str(exc),
        )
    crit = tuple(
        (c.key, None if c.value is None else float(c.value), float(c.threshold), c.passed)
        for c in v.report.criteria
    )
    return Outcome(
        member.name,
        member.dialect,
        member.features,
        n,
        crit,
        all(ok is True for *_, ok in crit),
        time.perf_counter() - t0,
        servo_cycles=servo_cycles(run.output),
    )


def servo_cycles(output: Sequence[str]) -> tuple[int, ...]:
    """Cycles of each servo run, from the script's own lines ('servo converged after N cycles',
    'servo stopped at the cycle cap after N cycles')."""
    import re

    pat = re.compile(r"cad2pfc: servo .*?after (\d+) cycles")
    return tuple(int(m.group(1)) for line in output if (m := pat.search(line)))
