"""Stage 1: read a DXF drawing into plain closed outlines (the only module that imports ezdxf).

The DXF contract (layer names are settings, see :class:`cad2pfc.config.DrawingSettings`):

* ``BOUNDARY``: closed outlines of the model area. The outer one is the model boundary, outlines
  nested inside it are holes (tunnels, cavities). Accepted: LWPOLYLINE (bulges become arcs),
  POLYLINE (2D, R12 files), CIRCLE, ELLIPSE, closed SPLINE, and chains of LINE/ARC (and open
  polyline) pieces whose ends meet within ``drawing.join_tolerance``. A polyline whose last point
  repeats its first counts as closed.
* ``DELIVERY``: 3DFACE entities (3 or 4 distinct corners, z ignored) and closed outlines; the
  particle delivery regions of the paper.
* ``MAT_<name>``: closed outlines of material zones; ``<name>`` names a ``[materials.<name>]``
  table.
* INSERT (block references) are exploded (recursively); entities on block layer ``0`` take the
  INSERT's layer, as in AutoCAD. Every other layer is ignored and listed.

Conventions: output coordinates are metres in the drawing's own (world) frame: drawing units times
``scale``. No orientation or cleaning is applied here (see :mod:`cad2pfc.geometry`); rings are open
(first point != last). Curves are flattened with the chord (sagitta) tolerance
``drawing.chord_tolerance * packing.r_min``; arc vertices lie on the curve (the flattening and
the LINE/ARC chaining are in :mod:`cad2pfc.dxf_curves`). Every closed polyline or circle's area
is cross-checked against ezdxf's own path flattening; a difference beyond what two flattenings
can give is an error, never silently wrong geometry.

Hostile input: files are read only if they are regular (no FIFO or device) and at most
:data:`MAX_DXF_BYTES`; blocks explode to at most :data:`MAX_ENTITIES` entities (counted from the
block definitions before exploding); coordinates beyond :data:`MAX_COORD` metres, non-finite
numbers and angles are located errors; entity types ezdxf does not know are ignored with a
warning; ezdxf's log records become warnings naming the drawing (never stderr lines); a UTF-8
byte-order mark is read through ``ezdxf.recover``.

Units: ``units`` argument (``--units``) > ``drawing.units`` setting (unless ``auto``) >
``$INSUNITS``; a unitless drawing is taken as metres with a warning.
"""

from __future__ import annotations

import hashlib
import io
import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import ezdxf
import ezdxf.recover
import numpy as np

from cad2pfc.config import UNIT_SCALE, Settings
from cad2pfc.drawing import INSUNITS, Drawing, Outline
from cad2pfc.dxf_curves import (
    Piece,
    arc_points,
    bulge_vertices,
    chain_pieces,
    ring_area,
)
from cad2pfc.errors import Cad2PfcError, DrawingError, printable
from cad2pfc.outputs import read_regular


class _Ctx:
    """Per-read state: tolerances in drawing units, file name for messages."""

    def __init__(self, path: Path, chord: float, join: float) -> None:
        self.path = path
        self.chord = chord
        self.join = join

    def fail(self, what: str) -> DrawingError:
        return DrawingError(f"{self.path}: {what}")


# --- reading -------------------------------------------------------------------------------------


MAX_DXF_BYTES = 256 * 1024 * 1024  # a larger file is refused before it is read
MAX_ENTITIES = 200_000  # entities after exploding blocks (INSERT, MINSERT)
MAX_COORD = 1e12  # |coordinate| in metres; beyond this the maths overflows
_BOM = b"\xef\xbb\xbf"


class _LogSink(logging.Handler):
    """Collects ezdxf's log records during a read so none reaches stderr; the first few become
    warnings naming the drawing."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        try:
            msg = " ".join(record.getMessage().split())
        except Exception:  # noqa: BLE001 - a malformed record is dropped, not raised
            return
        if msg and msg not in self.messages:
            self.messages.append(msg)


@contextmanager
def _quiet_ezdxf() -> Iterator[_LogSink]:
    log = logging.getLogger("ezdxf")
    sink = _LogSink()
    old = log.propagate, log.level
    log.addHandler(sink)
    log.propagate = False
    if log.level == logging.NOTSET or log.level > logging.WARNING:
        log.setLevel(logging.WARNING)
    try:
        yield sink
    finally:
        log.removeHandler(sink)
        log.propagate, _ = old
        log.setLevel(old[1])


def _load(path: Path) -> tuple[Any, bytes]:
    if not path.exists():
        raise DrawingError(f"{path}: no such file")
    if path.is_dir():
        raise DrawingError(f"{path}: not a file")
    try:
        data = read_regular(path, limit=MAX_DXF_BYTES, what="drawing")
    except Cad2PfcError as exc:
        raise DrawingError(str(exc)) from None
    if not data.strip():
        raise DrawingError(f"{path}: empty file, not a DXF drawing")
    if data.startswith(b"AutoCAD Binary DXF"):
        raise DrawingError(f"{path}: binary DXF is not supported; save as ASCII DXF")
    if b"\0" in data[:4096]:
        raise DrawingError(f"{path}: not a DXF file (binary content)")
    lines = data.removeprefix(_BOM).strip().splitlines()
    if not (
        lines[0].strip().isdigit()
        and len(lines) > 1
        and lines[1].strip() in (b"SECTION", b"EOF")
        or lines[0].strip() == b"999"
    ):
        raise DrawingError(f"{path}: not a DXF file (does not start with a DXF SECTION)")
    if lines[-1].strip() != b"EOF":
        raise DrawingError(f"{path}: truncated DXF file (no EOF marker at the end)")
    try:
        if data.startswith(_BOM):  # ezdxf's strict loader refuses the byte-order mark
            doc, _ = ezdxf.recover.read(io.BytesIO(data))
        else:
            doc = ezdxf.readfile(path)
    except Exception as exc:  # noqa: BLE001 - ezdxf raises many types (even StopIteration)
        text = str(exc).strip()
        if isinstance(exc, OSError) and "not a DXF" in text:
            raise DrawingError(f"{path}: not a DXF file") from None
        detail = printable(text.splitlines()[0]) if text else type(exc).__name__
        raise DrawingError(f"{path}: not a valid DXF file ({detail})") from None
    return doc, data


def _units(
    doc: Any, settings: Settings, override: str | None, warnings: list[str], path: Path
) -> tuple[str, float]:
    name = (
        override
        if override is not None
        else (settings.drawing.units if settings.drawing.units != "auto" else None)
    )
    if name is not None:
        if name not in UNIT_SCALE:
            raise DrawingError(
                f"{path}: --units: unknown unit '{name}' (known: {', '.join(UNIT_SCALE)})"
            )
        return name, UNIT_SCALE[name]
    code = int(doc.header.get("$INSUNITS", 0) or 0)
    if code in INSUNITS:
        return INSUNITS[code]
    warnings.append(
        f"{path}: $INSUNITS = {code} (unitless): coordinates taken as metres "
        "(use --units to say otherwise)"
    )
    return "m", 1.0


def _layer_of(e: Any) -> str | None:
    try:
        return str(e.dxf.get("layer", "0"))
    except Exception:  # noqa: BLE001 - an entity type ezdxf does not know has no layer attribute
        return None


def _expand(
    entities: Any, count: list[int], prefix: str = "", layer0: str | None = None, depth: int = 0
) -> Iterator[tuple[Any, str, str | None]]:
    """(entity, handle label, effective layer or None if unknown), INSERTs exploded recursively;
    ``count[0]`` counts every entity produced and stops at :data:`MAX_ENTITIES`."""
    for e in entities:
        count[0] += 1
        try:
            handle = e.dxf.handle
        except Exception:  # noqa: BLE001 - unknown entity types
            handle = None
        if handle is None:  # virtual entity from a block: name its source
            src = getattr(e, "source_of_copy", None)
            handle = src.dxf.handle if src is not None and src.dxf.handle else "?"
        label = f"{prefix}{printable(handle, 40)}"
        if count[0] > MAX_ENTITIES:
            raise DrawingError(
                f"{e.dxftype()} #{label}: more than {MAX_ENTITIES:,} entities "
                "after exploding blocks"
            )
        layer = _layer_of(e)
        if layer0 is not None and layer == "0":
            layer = layer0
        if e.dxftype() == "INSERT":
            if depth > 16:
                raise DrawingError(f"INSERT #{label}: block nesting deeper than 16 levels")
            yield from _expand(
                _explode(e, label, layer, count), count, f"{label}/", layer, depth + 1
            )
        else:
            yield e, label, layer


def _block_total(block: Any, memo: dict[str, int], depth: int) -> int:
    """Entities a block makes when exploded completely (nested INSERT/MINSERT counted with their
    copies), computed from the block definitions without exploding anything; at least
    ``MAX_ENTITIES + 1`` for nesting deeper than 16 levels or a block that contains itself."""
    if block is None:
        return 0
    name = str(block.name)
    if name in memo:
        return memo[name]
    if depth > 16:
        return MAX_ENTITIES + 1
    memo[name] = MAX_ENTITIES + 1  # a block reached again while counting it: a cycle
    total = 0
    for child in block:
        total += 1
        if child.dxftype() == "INSERT":
            total += int(child.mcount) * _block_total(child.block(), memo, depth + 1)
        if total > MAX_ENTITIES:
            break
    memo[name] = total
    return total


def _explode(e: Any, label: str, layer: str | None, count: list[int]) -> Iterator[Any]:
    """The virtual entities of an INSERT/MINSERT, refused before exploding when the copies times
    the block's entities would pass :data:`MAX_ENTITIES`."""
    where = f"INSERT #{label} on layer {layer}"
    try:
        mcount = int(e.mcount)
        size = _block_total(e.block(), {}, 0)
    except Exception as exc:  # noqa: BLE001 - ezdxf raises assorted errors on bad blocks
        raise DrawingError(f"{where}: cannot explode block ({printable(exc)})") from None
    if mcount * max(size, 1) + count[0] > MAX_ENTITIES:
        raise DrawingError(
            f"{where}: block '{printable(e.dxf.get('name', '?'), 60)}' "
            f"x {mcount:,} copies (MINSERT rows x columns) makes more than "
            f"{MAX_ENTITIES:,} entities"
        )
    try:
        copies = list(e.multi_insert()) if mcount > 1 else [e]
        for ins in copies:
            yield from list(ins.virtual_entities())
    except DrawingError:
        raise
    except Exception as exc:  # noqa: BLE001 - ezdxf raises assorted errors on bad blocks
        raise DrawingError(
            f"{where}: cannot explode block "
            f"'{printable(e.dxf.get('name', '?'), 60)}' ({printable(exc)})"
        ) from None


def read_drawing(path: Path, settings: Settings, units: str | None = None) -> Drawing:
    """Read ``path`` into a :class:`Drawing` (metres, drawing frame).

    Raises :class:`DrawingError` naming the file, the entity (handle, layer) and what is wrong.
    """
    path = Path(path)
    with _quiet_ezdxf() as sink:
        try:
            return _read(path, settings, units, sink)
        except DrawingError:
            raise
        except (
            ValueError,
            ArithmeticError,
            TypeError,
            AttributeError,
            KeyError,
            IndexError,
        ) as exc:  # ezdxf on a damaged entity; never a traceback
            raise DrawingError(
                f"{path}: damaged drawing ({type(exc).__name__}: {printable(exc)})"
            ) from None


def _read(path: Path, settings: Settings, units: str | None, sink: _LogSink) -> Drawing:
    doc, data = _load(path)
    sha = hashlib.sha256(data).hexdigest()
    warnings: list[str] = []
    unit_name, scale = _units(doc, settings, units, warnings, path)
    ds = settings.drawing
    ctx = _Ctx(
        path,
        chord=ds.chord_tolerance * settings.packing.r_min / scale,
        join=ds.join_tolerance / scale,
    )
    b_layer, d_layer = ds.boundary_layer.upper(), ds.delivery_layer.upper()
    prefix = ds.material_prefix.upper()

    closed: dict[str, list[Outline]] = {}
    pieces: dict[str, list[Piece]] = {}
    layer_names: dict[str, str] = {}
    ignored: set[str] = set()
    try:
        entities = list(_expand(doc.modelspace(), [0]))
    except DrawingError as exc:
        raise ctx.fail(str(exc)) from None
    for e, label, maybe_layer in entities:
        if maybe_layer is None:
            warnings.append(
                f"{path}: {printable(e.dxftype(), 40)} #{label}: entity type not known "
                "to ezdxf (no layer), ignored"
            )
            continue
        layer = maybe_layer
        key = layer.upper()
        relevant = key in (b_layer, d_layer) or (key.startswith(prefix) and len(key) > len(prefix))
        if not relevant:
            ignored.add(layer)
            continue
        layer_names.setdefault(key, layer)
        layer = layer_names[key]
        where = f"{e.dxftype()} #{label} on layer {layer}"
        try:
            got = _convert(e, ctx, allow_face=True)
        except DrawingError as exc:
            raise ctx.fail(f"{where}: {exc}") from None
        if got is None:
            warnings.append(f"{path}: {where}: entity type not used by cad2pfc, ignored")
            continue
        pts, kind, is_closed = got
        if not np.all(np.isfinite(pts)):
            raise ctx.fail(f"{where}: non-finite coordinate")
        if pts.size and float(np.max(np.abs(pts))) * scale > MAX_COORD:
            raise ctx.fail(
                f"{where}: coordinate {float(np.max(np.abs(pts))):.6g} is beyond {MAX_COORD:g} m"
            )
        if is_closed:
            _cross_check(e, pts, ctx, where)
            closed.setdefault(key, []).append(Outline(pts * scale, layer, label, kind))
        else:
            pieces.setdefault(key, []).append(Piece(pts, label, kind))
    for key, plist in pieces.items():
        for pts, handle in chain_pieces(plist, ctx.join, ctx.fail, layer_names[key]):
            closed.setdefault(key, []).append(
                Outline(pts * scale, layer_names[key], handle, "LINE/ARC chain")
            )

    boundaries = tuple(closed.get(b_layer, []))
    warnings += [f"{path}: ezdxf: {printable(m)}" for m in sink.messages[:5]]
    if len(sink.messages) > 5:
        warnings.append(f"{path}: ezdxf: {len(sink.messages) - 5} more messages")
    if not boundaries:
        present = sorted({la for la in map(_layer_of, doc.modelspace()) if la is not None})
        raise ctx.fail(
            f"layer {ds.boundary_layer}: no closed outline on the boundary layer "
            f"(layers in the drawing: {', '.join(present) or 'none'})"
        )
    deliveries = tuple(closed.get(d_layer, []))
    zones = tuple(
        (layer_names[k][len(prefix) :], o)
        for k in sorted(closed)
        if k not in (b_layer, d_layer)
        for o in closed[k]
    )
    return Drawing(
        path=path,
        sha256=sha,
        units=unit_name,
        scale=scale,
        boundaries=boundaries,
        deliveries=deliveries,
        zones=zones,
        ignored_layers=tuple(sorted(ignored)),
        warnings=tuple(warnings),
    )


# --- entity conversion (drawing units) -----------------------------------------------------------


def _cross_check(e: Any, pts: np.ndarray, ctx: _Ctx, where: str) -> None:
    """The ring's area against ezdxf's own path flattening (an independent computation of the
    same curves); a difference beyond what two flattenings within the chord tolerance can give is
    refused rather than passed on as silently wrong geometry."""
    if e.dxftype() not in ("LWPOLYLINE", "POLYLINE", "CIRCLE"):
        return
    span = float(np.hypot(*np.ptp(pts, axis=0)))
    # never finer than 1e-5 of the outline's size: bounded cost (ezdxf flattens in Python), and
    # coarser than our own cap of CURVE_SEGMENTS_MAX chords per turn
    dist = max(ctx.chord, 1e-5 * span)
    try:
        from ezdxf import path as ezpath

        ref = np.array([[v.x, v.y] for v in ezpath.make_path(e).flattening(dist)], dtype=float)
    except Exception:  # noqa: BLE001 - no independent path for this entity: nothing to compare
        return
    if len(ref) < 3 or not np.all(np.isfinite(ref)):
        return
    ours, theirs = ring_area(pts), ring_area(ref)
    perim = float(np.sum(np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)))
    # ezdxf turns bulges into cubic Béziers (radial error up to 2.7e-4 r per quarter turn)
    allowed = 2.0 * (dist + 3e-4 * span) * perim + 1e-9 * max(ours, theirs)
    if abs(ours - theirs) > allowed:
        raise ctx.fail(
            f"{where}: outline area {ours:.9g} differs from ezdxf's independent "
            f"reading {theirs:.9g} (drawing units squared); the curve data are "
            "inconsistent"
        )


def _to_wcs(e: Any, pts: np.ndarray) -> np.ndarray:
    """OCS -> WCS for planar entities with a non-default extrusion (mirrored blocks)."""
    ocs = e.ocs()
    if not ocs.transform:
        return pts
    elev = float(e.dxf.get("elevation", 0.0) or 0.0) if e.dxftype() == "LWPOLYLINE" else 0.0
    out = [ocs.to_wcs((x, y, elev)) for x, y in pts]
    return np.array([[v.x, v.y] for v in out], dtype=float)


def _close_if_repeated(pts: np.ndarray, closed: bool, tol: float) -> tuple[np.ndarray, bool]:
    if len(pts) >= 2 and np.hypot(*(pts[0] - pts[-1])) <= tol:
        return pts[:-1], True
    return pts, closed


def _convert(e: Any, ctx: _Ctx, allow_face: bool) -> tuple[np.ndarray, str, bool] | None:
    """Entity -> (points in drawing units, kind, closed) or None for an unused type."""
    t = e.dxftype()
    if t == "LWPOLYLINE":
        xyb = [(float(x), float(y), float(b)) for x, y, b in e.get_points("xyb")]
        if len(xyb) < 2:
            raise DrawingError("polyline with fewer than 2 vertices")
        pts = _to_wcs(e, bulge_vertices(xyb, bool(e.closed), ctx.chord))
        pts, closed = _close_if_repeated(pts, bool(e.closed), ctx.join)
        return pts, "LWPOLYLINE", closed
    if t == "POLYLINE":
        if not (e.is_2d_polyline or e.is_3d_polyline):
            return None
        xyb = [
            (float(v.dxf.location.x), float(v.dxf.location.y), float(v.dxf.get("bulge", 0.0)))
            for v in e.vertices
        ]
        if len(xyb) < 2:
            raise DrawingError("polyline with fewer than 2 vertices")
        pts = bulge_vertices(xyb, bool(e.is_closed), ctx.chord)
        if e.is_2d_polyline:
            pts = _to_wcs(e, pts)
        pts, closed = _close_if_repeated(pts, bool(e.is_closed), ctx.join)
        return pts, "POLYLINE", closed
    if t == "CIRCLE":
        c = np.array([e.dxf.center.x, e.dxf.center.y], dtype=float)
        pts = arc_points(c, float(e.dxf.radius), -math.pi / 2, 2 * math.pi, ctx.chord)[:-1]
        return _to_wcs(e, pts), "CIRCLE", True
    if t == "ARC":
        c = np.array([e.dxf.center.x, e.dxf.center.y], dtype=float)
        a0, a1 = math.radians(e.dxf.start_angle), math.radians(e.dxf.end_angle)
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise DrawingError(
                f"non-finite angle (start {e.dxf.start_angle!r}, end {e.dxf.end_angle!r} degrees)"
            )
        sweep = (a1 - a0) % (2 * math.pi) or 2 * math.pi
        pts = _to_wcs(e, arc_points(c, float(e.dxf.radius), a0, sweep, ctx.chord))
        return pts, "ARC", False
    if t == "LINE":
        s, f = e.dxf.start, e.dxf.end
        return np.array([[s.x, s.y], [f.x, f.y]], dtype=float), "LINE", False
    if t in ("ELLIPSE", "SPLINE"):
        try:
            pts = np.array([[v.x, v.y] for v in e.flattening(ctx.chord)], dtype=float)
        except Exception as exc:  # noqa: BLE001 - ezdxf construction errors on bad curves
            raise DrawingError(f"cannot flatten curve ({exc})") from None
        if t == "ELLIPSE":
            full = abs((e.dxf.end_param - e.dxf.start_param) % (2 * math.pi)) < 1e-12
            pts, closed = _close_if_repeated(pts, full, ctx.join)
            return pts, "ELLIPSE", closed
        pts, closed = _close_if_repeated(pts, bool(e.closed), ctx.join)
        return pts, "SPLINE", closed
    if t == "3DFACE" and allow_face:
        corners = np.array([[v.x, v.y] for v in e.wcs_vertices()], dtype=float)
        if not np.all(np.isfinite(corners)):
            raise DrawingError("non-finite coordinate")
        distinct: list[np.ndarray] = []
        for c in corners:
            if all(np.hypot(*(c - d)) > ctx.join for d in distinct):
                distinct.append(c)
        if len(distinct) < 3:
            raise DrawingError(f"degenerate 3DFACE: only {len(distinct)} distinct corners")
        pts = np.array(distinct)
        if float(np.max(np.abs(pts))) > MAX_COORD:
            raise DrawingError(f"coordinate {float(np.max(np.abs(pts))):.6g} is out of range")
        x, y = pts[:, 0] - pts[:, 0].mean(), pts[:, 1] - pts[:, 1].mean()
        area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        span = float(np.ptp(pts, axis=0).max())
        if abs(area2) <= 1e-12 * span * span:
            raise DrawingError("degenerate 3DFACE: corners are collinear (zero area)")
        return pts, "3DFACE", True
    return None
