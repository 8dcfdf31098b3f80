"""Shared matplotlib plumbing for the report pictures (Agg backend, imported lazily).

Conventions: coordinates are local (drawing minus ``origin``); axis labels name the origin and
tick labels never use matplotlib's offset notation; every picture is written through the
contained atomic writer (:func:`cad2pfc.outputs.write_bytes`), never shown.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely

_DPI = 130


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    """PNG bytes in memory, then the contained atomic writer (no link is followed)."""
    import io

    from cad2pfc.outputs import write_bytes

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", bbox_inches="tight")
    finally:
        _plt().close(fig)
    write_bytes(path, buf.getvalue())


def _draw_polygon(ax: Any, geom: shapely.Geometry, **kw: Any) -> None:
    parts = [geom] if isinstance(geom, shapely.Polygon) else list(getattr(geom, "geoms", []))
    first = True
    for p in parts:
        for ring in [p.exterior, *p.interiors]:
            x, y = np.asarray(ring.coords).T
            ax.plot(x, y, label=kw.pop("label", None) if first else None, **kw)
            first = False


def _frame(ax: Any, model: shapely.Geometry, pad: float, origin: Any = None) -> None:
    x0, y0, x1, y1 = model.bounds
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ox, oy = (0.0, 0.0) if origin is None else (float(origin[0]), float(origin[1]))
    ax.set_xlabel(f"x - {ox:.10g} (m)" if ox else "x (m)")
    ax.set_ylabel(f"y - {oy:.10g} (m)" if oy else "y (m)")
    ax.ticklabel_format(useOffset=False, style="plain")


def _figsize(model: shapely.Geometry, width: float = 9.0) -> tuple[float, float]:
    x0, y0, x1, y1 = model.bounds
    aspect = (y1 - y0) / max(x1 - x0, 1e-12)
    return width, float(np.clip(width * aspect + 1.2, 3.5, 12.0))


def _discs(ax: Any, xy: np.ndarray, r: np.ndarray, colors: Any, **kw: Any) -> Any:
    from matplotlib.collections import EllipseCollection

    coll = EllipseCollection(
        2 * r,
        2 * r,
        np.zeros(len(r)),
        units="xy",
        offsets=xy,
        offset_transform=ax.transData,
        facecolors=colors,
        **kw,
    )
    ax.add_collection(coll)
    return coll


def _walls(ax: Any, p1: np.ndarray, p2: np.ndarray, **kw: Any) -> None:
    from matplotlib.collections import LineCollection

    if len(p1):
        # matplotlib's stub types segments as Sequence[ArrayLike]; its docs also take an
        # (N, 2, 2) array, which is what this passes
        segs = np.stack([p1, p2], axis=1)
        ax.add_collection(LineCollection(segs, **kw))  # type: ignore[arg-type]
