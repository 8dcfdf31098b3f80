"""Stage 2: turn the drawing's outlines into the model geometry (walls, regions, zones).

Glossary and conventions
------------------------
* **Local coordinates.** ``Geometry.origin`` (the boundary's bounding-box minimum, floored to a
  whole metre) is subtracted from every drawing coordinate, so survey coordinates (5e5, 4e6) keep
  full precision in the arithmetic. Everything in :class:`Geometry` is local, in metres; add
  ``origin`` back for output.
* **Winding.** The outer ring is counter-clockwise and holes clockwise, so the particle domain is
  on the LEFT of every wall p1 -> p2 (the paper's rule, its Figure 3). The inward unit normal of a
  wall with direction d = (dx, dy)/|d| is n_in = (-dy, dx).
* **Rings** start at their lowest-then-leftmost vertex; wall ids are 1..W, outer ring first, then
  holes ordered by their lowest-then-leftmost vertex.
* **Interior angle** at a corner: degrees on the domain side; < 180 convex, > 180 reflex.
* **Corner extension.** At a convex corner both walls are extended past the corner by
  e = ``geometry.corner_extension * packing.r_max`` (q1/q2), so that when the walls move outward
  a little along their normals (the servo relieving an over-stressed wall) no gap opens at the
  corner. An extension that would enter the particle domain (a narrow slot) is dropped, with a
  warning. At a reflex corner (interior angle theta > 180 deg) an extension would stick into the
  particle domain, so none is made (q == p). There, walls moving *outward* overlap (no gap), and
  walls moving *inward* by s open a gap of 2 s sin((theta - 180 deg) / 2) <= 2 s, which no ball
  passes while s < R_min; the servo moves walls by small fractions of R (eq. 14).
* **Zones** are kept as drawn (a particle belongs to the first zone, in precedence order, that
  contains its centre: eq. 18); their ``area`` is the part inside the model.
* Only numpy and shapely (validity, clipping, triangulation); ezdxf is never imported here.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon

from cad2pfc.config import Settings
from cad2pfc.drawing import Drawing, Outline
from cad2pfc.errors import GeometryError
from cad2pfc.rings import (
    clean_ring,
    interior_angles,
    lowest_left,
    orient,
    point_in_polygon,
    segment_frames,
    signed_area,
    start_lowest_left,
)

__all__ = ["Wall", "Region", "Zone", "Geometry", "build_geometry", "point_in_polygon"]


@dataclass(frozen=True)
class Wall:
    """One boundary segment p1 -> p2 (local), particle domain on its left."""

    id: int
    ring: int
    p1: np.ndarray
    p2: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    length: float
    normal: np.ndarray
    angle1: float
    angle2: float

    def __repr__(self) -> str:
        return (
            f"<Wall {self.id} ring {self.ring}: ({self.p1[0]:.4g}, {self.p1[1]:.4g}) -> "
            f"({self.p2[0]:.4g}, {self.p2[1]:.4g}), D={self.length:.4g}>"
        )


@dataclass(frozen=True)
class Region:
    """A delivery region clipped to the model area (local, CCW)."""

    name: str
    handle: str
    polygon: np.ndarray
    area: float
    triangles: np.ndarray

    def __repr__(self) -> str:
        return f"<Region {self.name} #{self.handle}: area {self.area:.6g} m2>"


@dataclass(frozen=True)
class Zone:
    """A material zone as drawn (local, CCW); area = part inside the model."""

    material: str
    handle: str
    polygon: np.ndarray
    area: float

    def __repr__(self) -> str:
        return f"<Zone {self.material} #{self.handle}: area {self.area:.6g} m2>"


@dataclass(frozen=True)
class Geometry:
    """The model: outer ring, holes, walls, delivery regions and zones (local coordinates)."""

    source: Drawing
    origin: np.ndarray
    outer: np.ndarray
    holes: tuple[np.ndarray, ...]
    area: float
    walls: tuple[Wall, ...]
    regions: tuple[Region, ...]
    zones: tuple[Zone, ...]
    sharp_corners: tuple[tuple[float, float, float], ...]
    warnings: tuple[str, ...]

    def domain(self) -> Polygon:
        """The particle domain as a shapely polygon (local)."""
        return Polygon(self.outer, list(self.holes))

    def to_drawing(self, points: np.ndarray) -> np.ndarray:
        """Local -> drawing coordinates (metres)."""
        return np.asarray(points, dtype=float) + self.origin

    def __repr__(self) -> str:
        return (
            f"<Geometry {self.source.path.name}: S={self.area:.6g} m2, "
            f"{len(self.holes)} holes, {len(self.walls)} walls, {len(self.regions)} regions, "
            f"{len(self.zones)} zones>"
        )


# --- helpers -------------------------------------------------------------------------------------


class _Ctx:
    def __init__(self, drawing: Drawing, origin: np.ndarray, settings: Settings) -> None:
        self.drawing = drawing
        self.origin = origin
        self.settings = settings

    def where(self, o: Outline) -> str:
        return f"{self.drawing.path}: {o.describe()}"

    def at(self, xy: np.ndarray | tuple[float, float]) -> str:
        """A local point as drawing coordinates in drawing units."""
        p = (np.asarray(xy, dtype=float) + self.origin) / self.drawing.scale
        return f"({p[0]:.10g}, {p[1]:.10g})"


def _origin(outlines: tuple[Outline, ...]) -> np.ndarray:
    lo = np.min(np.vstack([o.points for o in outlines]), axis=0)
    return np.floor(lo)


def _reason_point(reason: str) -> np.ndarray | None:
    m = re.search(r"\[\s*([-+0-9.eE]+)\s+([-+0-9.eE]+)", reason)
    return np.array([float(m.group(1)), float(m.group(2))]) if m else None


def _ring(o: Outline, ctx: _Ctx, what: str) -> np.ndarray:
    """Local, cleaned, validated ring (winding as drawn)."""
    if not np.all(np.isfinite(o.points)):
        raise GeometryError(f"{ctx.where(o)}: non-finite coordinate")
    pts = o.points - ctx.origin
    span = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0
    ring = clean_ring(
        pts,
        dup_tol=max(1e-12, 1e-9 * span),
        collinear_tol=ctx.settings.geometry.collinear_tolerance,
    )
    if len(ring) < 3:
        raise GeometryError(
            f"{ctx.where(o)}: {what} has zero area (fewer than 3 distinct points "
            f"near {ctx.at(pts[0])})"
        )
    centred = ring - ring.mean(axis=0)
    flat = np.linalg.svd(centred, compute_uv=False)[-1] <= 1e-12 * max(span, 1e-300) * len(ring)
    tiny = not abs(signed_area(ring)) > 1e-12 * span * span
    if flat or (tiny and shapely.LinearRing(ring).is_simple):
        raise GeometryError(f"{ctx.where(o)}: {what} has zero area (near {ctx.at(ring[0])})")
    poly = Polygon(ring)
    if not poly.is_valid:
        reason = shapely.is_valid_reason(poly)
        p = _reason_point(reason)
        loc = f" at {ctx.at(p)}" if p is not None else ""
        kind = reason.split("[")[0]
        raise GeometryError(f"{ctx.where(o)}: {what} intersects itself{loc} ({kind})")
    return ring


def _walls(
    rings: list[np.ndarray], ext: float, domain: Polygon, warnings: list[str], ctx: _Ctx
) -> tuple[list[Wall], list[tuple[float, float, float]]]:
    walls: list[Wall] = []
    corners: list[tuple[float, float, float]] = []
    shapely.prepare(domain)

    def extend(p: np.ndarray, u: np.ndarray, angle: float) -> np.ndarray:
        if angle >= 180.0 or ext <= 0:
            return p.copy()
        q = p + ext * u
        probe = LineString([p + 1e-6 * ext * u, q])
        if domain.intersects(probe):
            warnings.append(
                f"{ctx.drawing.path}: corner at {ctx.at(p)}: wall extension would "
                "enter the particle domain; not extended"
            )
            return p.copy()
        return q

    for k, ring in enumerate(rings):
        u, length, normal = segment_frames(ring)
        ang = interior_angles(ring)
        n = len(ring)
        for i in range(n):
            p1, p2 = ring[i].copy(), ring[(i + 1) % n].copy()
            a1, a2 = float(ang[i]), float(ang[(i + 1) % n])
            walls.append(
                Wall(
                    id=len(walls) + 1,
                    ring=k,
                    p1=p1,
                    p2=p2,
                    q1=extend(p1, -u[i], a1),
                    q2=extend(p2, u[i], a2),
                    length=float(length[i]),
                    normal=normal[i].copy(),
                    angle1=a1,
                    angle2=a2,
                )
            )
        corners.extend((float(ring[i, 0]), float(ring[i, 1]), float(ang[i])) for i in range(n))
    return walls, corners


def _parts(geom: shapely.Geometry) -> list[Polygon]:
    if isinstance(geom, Polygon):
        return [geom] if geom.area > 0 else []
    if isinstance(geom, MultiPolygon) or hasattr(geom, "geoms"):
        return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and g.area > 0]
    return []


def triangulate(geom: shapely.Geometry) -> np.ndarray:
    """(t, 3, 2) triangles covering a polygon or multipolygon (constrained Delaunay)."""
    tris = []
    for part in _parts(geom):
        for t in shapely.constrained_delaunay_triangles(part).geoms:
            c = np.asarray(t.exterior.coords)[:3]
            if abs(signed_area(c)) > 0:
                tris.append(orient(c, ccw=True))
    return np.array(tris, dtype=float).reshape(-1, 3, 2)


# --- the stage -----------------------------------------------------------------------------------


def _boundary(drawing: Drawing, ctx: _Ctx) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """Find the outer ring and holes; check nesting, touching and crossing."""
    outs = drawing.boundaries
    rings = [_ring(o, ctx, "boundary outline") for o in outs]
    polys = [Polygon(r) for r in rings]
    for i in range(len(polys)):
        for j in range(i + 1, len(polys)):
            hit = polys[i].boundary.intersection(polys[j].boundary)
            if not hit.is_empty:
                p = np.asarray(hit.representative_point().coords[0])
                raise GeometryError(
                    f"{ctx.where(outs[j])}: touches or crosses {outs[i].describe()} at {ctx.at(p)}"
                )
    depth = [
        sum(1 for j in range(len(polys)) if j != i and polys[j].contains(polys[i]))
        for i in range(len(polys))
    ]
    tops = [i for i, d in enumerate(depth) if d == 0]
    if len(tops) > 1:
        names = ", ".join(outs[i].describe() for i in tops)
        raise GeometryError(
            f"{drawing.path}: layer {outs[tops[0]].layer}: more than one outer "
            f"boundary ({names}); exactly one outline may enclose the others"
        )
    for i, d in enumerate(depth):
        if d > 1:
            raise GeometryError(
                f"{ctx.where(outs[i])}: lies inside a hole; islands inside holes are not supported"
            )
    top = tops[0]
    outer = start_lowest_left(orient(rings[top], ccw=True))
    holes = sorted(
        (start_lowest_left(orient(rings[i], ccw=False)) for i in range(len(rings)) if i != top),
        key=lowest_left,
    )
    return outer, holes, [outs[i].describe() for i in range(len(outs)) if i != top]


def _regions(drawing: Drawing, ctx: _Ctx, domain: Polygon, warnings: list[str]) -> list[Region]:
    if not drawing.deliveries:
        return [
            Region(
                name="region1",
                handle="",
                polygon=np.asarray(domain.exterior.coords)[:-1],
                area=float(domain.area),
                triangles=triangulate(domain),
            )
        ]
    regions = []
    for k, o in enumerate(drawing.deliveries, start=1):
        ring = orient(_ring(o, ctx, "delivery region"), ccw=True)
        poly = Polygon(ring)
        clipped = poly.intersection(domain)
        parts = _parts(clipped)
        area = float(sum(p.area for p in parts))
        if area <= 1e-12 * poly.area:
            raise GeometryError(
                f"{ctx.where(o)}: delivery region lies entirely outside the "
                f"model area (near {ctx.at(ring[0])})"
            )
        if area < poly.area * (1 - 1e-9):
            warnings.append(
                f"{ctx.where(o)}: delivery region is partly outside the model area "
                f"or over a hole; clipped from {poly.area:.6g} to {area:.6g} m2"
            )
        if len(parts) > 1:
            warnings.append(
                f"{ctx.where(o)}: clipping splits the delivery region into "
                f"{len(parts)} parts; balls are drawn over all of them"
            )
        big = max(parts, key=lambda p: p.area)
        outline = start_lowest_left(orient(np.asarray(big.exterior.coords)[:-1], ccw=True))
        regions.append(
            Region(
                name=f"region{k}",
                handle=o.handle,
                polygon=outline,
                area=area,
                triangles=triangulate(shapely.MultiPolygon(parts)),
            )
        )
    union = shapely.union_all([Polygon(r.polygon) for r in regions]).intersection(domain)
    total = sum(r.area for r in regions)
    if total > union.area * (1 + 1e-6):
        warnings.append(
            f"{drawing.path}: delivery regions overlap ({total - union.area:.6g} m2 "
            "counted twice); eq. 4 shares N by each region's own area"
        )
    if union.area < domain.area * (1 - 1e-6):
        warnings.append(
            f"{drawing.path}: delivery regions leave {domain.area - union.area:.6g} m2 "
            "of the model area uncovered; no balls start there"
        )
    return regions


def _zones(drawing: Drawing, ctx: _Ctx, domain: Polygon) -> list[Zone]:
    settings = ctx.settings
    names = {m.name.lower(): m.name for m in settings.materials}
    zones = []
    for material, o in drawing.zones:
        name = material if material in names.values() else names.get(material.lower())
        if name is None:
            raise GeometryError(
                f"{ctx.where(o)}: material '{material}' has no "
                f"[materials.{material}] table in {settings.source}"
            )
        ring = start_lowest_left(orient(_ring(o, ctx, "material zone"), ccw=True))
        inside = float(Polygon(ring).intersection(domain).area)
        if inside <= 1e-12 * Polygon(ring).area:
            raise GeometryError(
                f"{ctx.where(o)}: material zone has no area inside the model "
                f"(near {ctx.at(ring[0])})"
            )
        zones.append(Zone(material=name, handle=o.handle, polygon=ring, area=inside))
    order = settings.zone_order()
    rank = {n: i for i, n in enumerate(order)}
    return sorted(zones, key=lambda z: rank.get(z.material, len(order)))  # stable in drawing order


def build_geometry(drawing: Drawing, settings: Settings) -> Geometry:
    """Orient, clean and check the outlines; make walls, clipped regions and zones (local)."""
    for o in (*drawing.boundaries, *drawing.deliveries, *(z for _, z in drawing.zones)):
        if not np.all(np.isfinite(o.points)):
            raise GeometryError(f"{drawing.path}: {o.describe()}: non-finite coordinate")
    origin = _origin(drawing.boundaries)
    ctx = _Ctx(drawing, origin, settings)
    warnings = list(drawing.warnings)
    outer, holes, _ = _boundary(drawing, ctx)
    domain = Polygon(outer, holes)
    area = signed_area(outer) + sum(signed_area(h) for h in holes)
    ext = settings.geometry.corner_extension * settings.packing.r_max
    size = float(np.hypot(*np.ptp(outer, axis=0)))
    if ext > 100.0 * size:  # walls reaching 1e308 m overflow the script's domain arithmetic
        raise GeometryError(
            f"{drawing.path}: {settings.source}: geometry.corner_extension = "
            f"{settings.geometry.corner_extension:g} x R_max extends the walls by "
            f"{ext:.4g} m, more than 100 times the model size ({size:.4g} m)"
        )
    walls, corners = _walls([outer, *holes], ext, domain, warnings, ctx)
    short = min(w.length for w in walls)
    if short < 2 * settings.packing.r_min:
        warnings.append(
            f"{drawing.path}: shortest wall is {short:.4g} m, below one particle "
            f"diameter (2 R_min = {2 * settings.packing.r_min:.4g} m)"
        )
    sharp = tuple(c for c in corners if c[2] < settings.geometry.sharp_angle)
    for x, y, a in sharp:
        warnings.append(
            f"{drawing.path}: sharp corner at {ctx.at((x, y))}: interior angle "
            f"{a:.3g} deg < {settings.geometry.sharp_angle:g} deg"
        )
    regions = _regions(drawing, ctx, domain, warnings)
    zones = _zones(drawing, ctx, domain)
    if not math.isfinite(area) or area <= 0:
        raise GeometryError(f"{drawing.path}: model area is not positive ({area})")
    return Geometry(
        source=drawing,
        origin=origin,
        outer=outer,
        holes=tuple(holes),
        area=area,
        walls=tuple(walls),
        regions=tuple(regions),
        zones=tuple(zones),
        sharp_corners=sharp,
        warnings=tuple(warnings),
    )
