"""Range phrases (``range id 1 20 group sand not``) -> boolean masks over balls or walls.

Elements (both dialects; keywords may be shortened to a unique prefix):

* ``id a [b]``                      ids a..b inclusive (one id if b is missing)
* ``group name [slot s]``           balls whose group (in slot s, or in any slot) is ``name``
* ``x a b`` / ``position-x a b``    centre x in [a, b]; likewise ``y`` / ``position-y``
* ``circle center cx cy radius r``  centre within r of (cx, cy)
* ``annulus center cx cy radius r1 r2``  centre distance in [r1, r2]
* ``polygon vertices v1 v2 v3 ...``  centre inside the polygon (vertices as FISH vectors or
  number pairs; balls only; jiangnan030-del/pfc-codex-skills@743a111 .../ucs/3liewen.dat:29
  ``ball delete range polygon vertices @pos1 @pos2 @pos3 @pos4``)
* ``name 'n'``                      walls with that name (PFC7)
* ``nrange s`` / ``named-range s``  the named range ``s`` (``range name s ...`` in PFC 5,
  ``model range create s ...`` in PFC 6+), as one element (a trailing ``not`` negates all of it)
* a trailing ``not`` negates the element before it; ``any`` (PFC 5 and 7 also ``union``) combines
  elements with OR instead of AND.

Named ranges: Itasca ``model range`` (PFC 7.0 manual, copy funj-student/itasca-docs-cn@13a9280
``doc/common/kernel/doc/manual/model/commands/cmd_model.range.html``): "Create/delete a named
range. Creating a named range 'pre-defines' a range that, subsequently, can be applied ... using
the named-range keyword in a command's range phrase", its example ``zone cmodel assign
mohr-coulomb range union named-range 'sw corner' named-range 'nw corner'`` (both corners: union
is OR); the PFC 5 spelling JN6 ``legacy-basics-reference/012-range-name.p2dat:17,26`` ``range name
bookends union x 0 200 x 800 1000`` / ``ball delete range nrange bookends not group middle not``.
A named range is looked up when a command uses it, and kept in saves (``commands/saves.py``).

Positions are ball centres in script coordinates (metres).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cad2pfc.errors import ReplayError
from cad2pfc.replay.commands.args import Args, spellings

if TYPE_CHECKING:  # pragma: no cover
    from cad2pfc.replay.run import Replayer

ELEMENTS = spellings(
    "id",
    ("group", "gr"),
    ("x", "position-x", "pos-x"),
    ("y", "position-y", "pos-y"),
    "circle",
    "annulus",
    "polygon",
    "name",
    "not",
    ("any", "union"),
    ("nrange", "named-range"),
    ("contact", "contact-type"),
)


@dataclass(frozen=True)
class Element:
    kind: str
    values: tuple
    negate: bool = False


@dataclass(frozen=True)
class Range:
    elements: tuple[Element, ...]
    union: bool = False

    @property
    def empty(self) -> bool:
        return not self.elements


def parse_range(a: Args) -> Range:
    """Parse after the word ``range`` up to the end of the command."""
    elems: list[Element] = []
    union = False
    while not a.at_end():
        kind = a.keyword(ELEMENTS)
        if kind == "not":
            if not elems:
                raise a.error("'not' must follow a range element")
            last = elems.pop()
            elems.append(Element(last.kind, last.values, not last.negate))
            continue
        if kind == "any":
            union = True
            continue
        if kind == "id":
            lo = a.integer("an id")
            hi = a.maybe_number()
            elems.append(Element("id", (lo, int(hi) if hi is not None else lo)))
        elif kind == "group":
            name = a.string("a group name")
            slot = None
            if a.try_keyword("slot"):
                slot = a.string("a slot name")
            elems.append(Element("group", (name.lower(), slot.lower() if slot else None)))
        elif kind in ("x", "y"):
            x0, x1 = a.number(), a.number()
            elems.append(Element(kind, (min(x0, x1), max(x0, x1))))
        elif kind in ("circle", "annulus"):
            a.try_keyword("center", "centre")
            cx, cy = a.number(), a.number()
            a.keyword(spellings(("radius", "rad")))
            r1 = a.number()
            r2 = a.number() if kind == "annulus" else None
            if r2 is None:
                r1, r2 = 0.0, r1
            elems.append(Element("circle", (cx, cy, r1, r2)))
        elif kind == "polygon":
            a.keyword(spellings("vertices"))
            xy = a.coords_until_keyword()
            if len(xy) < 6 or len(xy) % 2:
                raise a.error(f"polygon vertices: need 3 or more 2D points, got {len(xy)} numbers")
            elems.append(Element("polygon", tuple(xy)))
        elif kind == "name":
            elems.append(Element("name", (a.string().lower(),)))
        elif kind == "contact":
            a.try_keyword("type")
            elems.append(Element("contact", (a.string().lower(),)))
        elif kind == "nrange":
            elems.append(Element("nrange", (a.string("a named range").lower(),)))
    return Range(tuple(elems), union)


def define_range(a: Args) -> None:
    """``s <range elements>`` after ``range name`` (PFC 5) / ``model range create`` (PFC 6+)."""
    rp = a.ctx
    name = a.string("a range name").lower()
    rng = parse_range(a)
    if rng.empty:
        raise a.error(f"named range '{name}' needs one or more range elements")
    rp.named_ranges[name] = rng


def named(rp: Replayer, name: str) -> Range:
    """The named range ``name`` (module docstring); an unknown name is an error with its line."""
    got = rp.named_ranges.get(name)
    if got is None:
        raise ReplayError(f"range nrange '{name}': no such named range", where=rp.where.at())
    return got


def ball_rows(rng: Range, rp: Replayer) -> np.ndarray:
    """World rows of the balls in ``rng``, ascending (``np.nonzero(ball_mask(...))``).

    A range that is one id or a short id run (``range id a a``, ``range id a b`` with at most
    ``max(64, N / 64)`` ids) is looked up in the replayer's id -> row index: O(k) per command
    instead of an O(N) mask, so a FISH loop that issues one such command per ball (the materials
    block) stays linear in N.  Everything else, and a world with repeated ids, takes the mask.
    """
    els = rng.elements
    if len(els) == 1 and els[0].kind == "id" and not els[0].negate:
        lo, hi = els[0].values
        n = rp.world.n_balls
        if hi < lo:
            return np.zeros(0, dtype=np.intp)
        if hi - lo + 1 <= max(64, n // 64):
            index = rp.ball_index()
            if len(index) == n:  # ids unique: the index holds every ball
                rows = [index[b] for b in range(lo, hi + 1) if b in index]
                rows.sort()
                return np.array(rows, dtype=np.intp)
    return np.nonzero(ball_mask(rng, rp))[0]


def ball_mask(rng: Range, rp: Replayer) -> np.ndarray:
    """Boolean mask over the world's balls (world order)."""
    w = rp.world
    n = w.n_balls
    if rng.empty:
        return np.ones(n, dtype=bool)
    masks = []
    for el in rng.elements:
        if el.kind == "id":
            m = (w.ball_id[:n] >= el.values[0]) & (w.ball_id[:n] <= el.values[1])
        elif el.kind == "group":
            name, slot = el.values
            m = np.array([rp.ball_in_group(int(b), name, slot) for b in w.ball_id[:n]], dtype=bool)
        elif el.kind in ("x", "y"):
            c = w.pos[:n, 0 if el.kind == "x" else 1]
            m = (c >= el.values[0]) & (c <= el.values[1])
        elif el.kind == "circle":
            cx, cy, r1, r2 = el.values
            d = np.hypot(w.pos[:n, 0] - cx, w.pos[:n, 1] - cy)
            m = (d >= r1) & (d <= r2)
        elif el.kind == "polygon":
            m = _inside(np.asarray(el.values).reshape(-1, 2), w.pos[:n])
        elif el.kind == "contact":
            m = np.ones(n, dtype=bool)
        elif el.kind == "nrange":
            m = ball_mask(named(rp, el.values[0]), rp)
        else:  # name: balls have no names
            m = np.zeros(n, dtype=bool)
        masks.append(~m if el.negate else m)
    return _combine(masks, rng.union)


def wall_mask(rng: Range, rp: Replayer) -> np.ndarray:
    """Boolean mask over PFC walls in ``rp.wall_order`` (not facets); a position element tests the
    wall's position (the mean of its facets' end points)."""
    ids = list(rp.wall_order)
    return _piece_mask(rng, rp, ids, lambda: [rp.wall_position(i) for i in ids])


def facet_mask(rng: Range, rp: Replayer) -> tuple[list[int], np.ndarray]:
    """(facet ids, mask) over every facet of every wall: ``id``, ``name``, ``group`` test the
    facet's wall, a position element tests the facet's centroid (its midpoint in 2D). Itasca range
    phrase, ``extent`` modifier (PFC 7.0 manual, copy funj-student/itasca-docs-cn@13a9280
    ``doc/common/module/doc/manual/range_manual/range_commands/rangephrasereference.html``): without
    ``extent`` "an object is in the range if only its centroid position lies in the range element"
    (translated from the copy's "若未指定，则只需形心位置位于范围元素内即认为该对象在范围内")."""
    rows = rp.wall_rows()
    owners: list[int] = []
    fids: list[int] = []
    pts: list[np.ndarray] = []
    w = rp.world
    for wid in rp.wall_order:
        for f, r in zip(rp.wall_facets[wid], rows.get(wid, []), strict=False):
            owners.append(wid)
            fids.append(f)
            pts.append(0.5 * (w.wall_p1[r] + w.wall_p2[r]))
    return fids, _piece_mask(rng, rp, owners, lambda: pts)


def _piece_mask(
    rng: Range, rp: Replayer, owners: list[int], points: Callable[[], list[np.ndarray]]
) -> np.ndarray:
    """Mask over wall pieces (walls or facets) whose wall ids are ``owners``; ``points()`` gives
    the position each position element tests."""
    n = len(owners)
    if rng.empty:
        return np.ones(n, dtype=bool)
    at: np.ndarray | None = None

    def where() -> np.ndarray:
        nonlocal at
        if at is None:
            at = np.array(points(), dtype=float).reshape(n, 2)
        return at

    masks = []
    for el in rng.elements:
        if el.kind == "id":
            m = np.array([el.values[0] <= i <= el.values[1] for i in owners], dtype=bool)
        elif el.kind == "name":
            m = np.array([rp.wall_names.get(i, "") == el.values[0] for i in owners], dtype=bool)
        elif el.kind == "group":
            m = np.array([rp.wall_groups.get(i, "") == el.values[0] for i in owners], dtype=bool)
        elif el.kind in ("x", "y"):
            c = where()[:, 0 if el.kind == "x" else 1]
            m = (el.values[0] <= c) & (c <= el.values[1])
        elif el.kind == "circle":
            cx, cy, r1, r2 = el.values
            d = np.hypot(where()[:, 0] - cx, where()[:, 1] - cy)
            m = (r1 <= d) & (d <= r2)
        elif el.kind == "polygon":
            raise ReplayError(
                "range polygon selects balls only here, not walls", where=rp.where.at()
            )
        elif el.kind == "nrange":
            m = _piece_mask(named(rp, el.values[0]), rp, owners, points)
        else:
            m = np.ones(n, dtype=bool)
        masks.append(~m if el.negate else m)
    return _combine(masks, rng.union)


def _inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points strictly inside the closed polygon (even-odd ray casting)."""
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if y1 == y2:
            continue
        cross = (y1 > y) != (y2 > y)
        xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= cross & (x < xc)
    return inside


def _combine(masks: list[np.ndarray], union: bool) -> np.ndarray:
    out = masks[0].copy()
    for m in masks[1:]:
        out = (out | m) if union else (out & m)
    return out
