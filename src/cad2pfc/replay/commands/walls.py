"""PFC 6/7 ``wall generate`` shapes other than ``box`` (2D): ``circle``.

Evidence: the ``wall generate`` keyword text of PFC 7.0/9.0 (Itasca; as captured in
yusong652/itasca-mcp@07bd350 src/itasca_mcp/knowledge/resources/pfc/command_docs/commands/wall/
generate.json, and the PFC 7.0 manual page pfc/pfcmodule/doc/manual/wall_manual/wall_commands/
cmd_wall_generate.html in the copy funj-student/itasca-docs-cn@13a9280): "circle keyword ...
(2D ONLY) Generate a closed circle" with ``position`` (centre, origin by default), ``radius``
(1.0 by default) and ``resolution`` ("facet length smaller than fres*frad; 0.1 by default").
Keywords ``id``, ``name``, ``group`` "must be given prior to any additional keywords".

Reading: the circle is the regular polygon with the fewest facets whose chord ``2 r sin(pi/n)``
is smaller than ``fres * r``; its first vertex lies on the +x axis through the centre (where
PFC starts is not documented; another start only turns the polygon by less than one facet).
The circle is one wall of n two-sided facets, as PFC's walls are two-sided by default.
``point`` and ``plane`` stay refused: the segment direction of a 2D point wall and the sense of
a 2D plane's dip are not in the text.

Facets: ``wall delete facets`` (and plain ``wall delete``) "Delete facets. Walls with no facets
are deleted" (PFC 7.0 manual ``cmd_wall_delete.html`` in the copy above: "删除面片。没有面片的墙将被
删除。"); which facets a range holds is :func:`cad2pfc.replay.commands.ranges.facet_mask`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from cad2pfc.replay.commands.actions import Step
from cad2pfc.replay.commands.args import Args, spellings, unsupported

if TYPE_CHECKING:  # pragma: no cover
    from cad2pfc.replay.run import Replayer

_NO_SURFACE = {"kn": float("nan"), "ks": float("nan"), "fric": float("nan")}
SHAPES = ("box", "circle")


def circle_facets(n_res: float) -> int:
    """Fewest facets n with chord 2 sin(pi/n) < ``n_res`` (the unit circle)."""
    if not 0.0 < n_res < 2.0:
        raise ValueError(f"circle resolution {n_res:g} must be in (0, 2)")
    n = 3
    while 2.0 * math.sin(math.pi / n) >= n_res:
        n += 1
    return n


def wall_generate(a: Args, box: Callable[[Args], Step], need_domain: Callable[..., None]) -> Step:
    """Dispatch ``wall generate`` on its shape keyword: ``box`` as before, ``circle`` here
    (``need_domain``: :func:`cad2pfc.replay.commands.pfc7.bodies.need_domain`)."""
    shape = next((t.low for t in a.toks[a.i :] if t.low in ("circle", "point", "plane")), None)
    if shape is None:
        return box(a)
    if shape != "circle":
        raise unsupported(a.where, f"wall generate {shape}", list(SHAPES))
    rp = a.ctx
    wid, name, group = None, None, None
    centre, radius, res = (0.0, 0.0), 1.0, 0.1
    while not a.at_end():
        kw = a.keyword(spellings("id", "name", "group", "circle"))
        if kw == "id":
            wid = a.integer()
        elif kw == "name":
            name = a.string()
        elif kw == "group":
            group = a.string()
            if a.try_keyword("slot"):
                a.string()
        else:
            while not a.at_end():
                sub = a.keyword(spellings(("position", "pos"), ("radius", "rad"), "resolution"))
                if sub == "position":
                    xy = a.coords_until_keyword()
                    if len(xy) != 2:
                        raise a.error("circle position needs one 2D point")
                    centre = (xy[0], xy[1])
                elif sub == "radius":
                    radius = a.number()
                else:
                    res = a.number()
    if not radius > 0.0:
        raise a.error(f"circle radius {radius:g} must be positive")
    if not 0.0 < res < 2.0:
        raise a.error(f"circle resolution {res:g} must be in (0, 2)")
    n = circle_facets(res)
    cx, cy = centre
    pts = [
        (cx + radius * math.cos(2 * math.pi * k / n), cy + radius * math.sin(2 * math.pi * k / n))
        for k in range(n + 1)
    ]
    segs = [(*pts[k], *pts[k + 1]) for k in range(n)]
    need_domain(rp, "wall generate", declared=True)

    def generate() -> None:
        need_domain(rp, "wall generate")
        new = wid if wid is not None else max(rp.wall_order, default=0) + 1
        rp.create_wall(new, segs, one_sided=False, name=name, **_NO_SURFACE)
        if group is not None:
            rp.wall_groups[new] = group.lower()

    return generate


def delete_facets(rp: Replayer, fids: list[int]) -> None:
    """Delete the facets ``fids`` (script facet ids) from the engine and from their walls; a wall
    left without facets is deleted (module docstring)."""
    fidx = rp.facet_index()
    rows = sorted(fidx[f] for f in fids if f in fidx)
    if rows:
        rp.world.delete_walls(np.array(rows, dtype=np.int64))
    gone = set(fids)
    for wid in list(rp.wall_order):
        left = [f for f in rp.wall_facets[wid] if f not in gone]
        if left:
            rp.wall_facets[wid] = left
        else:
            rp.wall_facets.pop(wid)
            rp.wall_order.remove(wid)
    rp.changed()
