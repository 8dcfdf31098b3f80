"""Assembly pictures (matplotlib via :mod:`cad2pfc.report.figure`; nothing is shown).

Every function takes plain arrays and shapely polygons and writes one PNG; none reads files or
prints. Coordinates are local (drawing minus ``origin``). Materials are coloured by
:mod:`cad2pfc.colours` (the settings' ``color`` index), the same in every picture.

* ``packing.png``     balls coloured by material, drawn boundary and servoed walls (paper Fig. 8)
* ``forces.png``      contact force chains: centre-to-centre segments, width and colour ∝ f_n
* ``porosity.png``    local porosity in the measurement circles, and porosity vs wall distance
* ``grading.png``     grain-size distribution: planned (settings) against final (replay)

The run's histories (``servo.png``, ``calibration.png``) are drawn by
:mod:`cad2pfc.report.history_plots`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from cad2pfc.report.figure import (
    _DPI,
    _discs,
    _draw_polygon,
    _figsize,
    _frame,
    _plt,
    _save,
    _walls,
)


def packing_png(
    path: Path,
    xy: np.ndarray,
    r: np.ndarray,
    material: Sequence[str],
    model: shapely.Geometry,
    wall_p1: np.ndarray,
    wall_p2: np.ndarray,
    zones: Sequence[tuple[str, shapely.Geometry]] = (),
    title: str = "",
    origin: Any = None,
    escaped: Sequence[tuple[tuple[float, float], tuple[float, float]]] = (),
    causes: Sequence[str] = (),
    colours: dict[str, str] | None = None,
) -> Path:
    """Balls coloured by material (``colours``: name -> colour, from :mod:`cad2pfc.colours`),
    the drawn boundary (black) and the final walls (red). EVERY ball that escapes in the release
    test is circled where it sits in this (pre-release) state, with an arrow to where it ended
    (x); the colour says the cause (release.CAUSES)."""
    plt = _plt()
    names = sorted(set(material), key=lambda m: (m == "default", m))
    cmap = plt.get_cmap("tab10")
    colour = {m: (colours or {}).get(m, cmap(k % 10)) for k, m in enumerate(names)}
    fig, ax = plt.subplots(figsize=_figsize(model), dpi=_DPI)
    mat = np.asarray(material, dtype=object)
    _discs(ax, xy, r, [colour[m] for m in mat], edgecolors="0.25", linewidths=0.2)
    for m in names:
        ax.scatter([], [], color=colour[m], label=f"{m} ({int(np.sum(mat == m))})")
    for name, poly in zones:
        _draw_polygon(ax, poly, color="0.1", lw=1.0, ls="--")
        c = poly.representative_point()
        ax.annotate(
            name,
            (c.x, c.y),
            fontsize=9,
            color="0.05",
            ha="center",
            va="center",
            weight="bold",
            bbox={
                "boxstyle": "round,pad=0.25",
                "fc": "white",
                "ec": colour.get(name, "0.3"),
                "alpha": 0.85,
            },
        )
    _draw_polygon(ax, model, color="black", lw=1.2, label="drawn boundary")
    _walls(ax, wall_p1, wall_p2, colors="tab:red", linewidths=0.9, label="walls (final)")
    _escapes(ax, escaped, causes)
    frame = model
    if len(escaped):  # widen the frame so every end position is in the picture
        ends = shapely.multipoints(np.array([b for _, b in escaped], dtype=float))
        frame = shapely.union(model, ends).envelope
    _frame(ax, frame, pad=2 * float(np.max(r, initial=0.0)), origin=origin)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax.set_title(title or f"packing: {len(r)} balls")
    fig.tight_layout()
    _save(fig, path)
    return path


_CAUSE_COLOUR = {
    "outside before": "crimson",
    "on the outline": "darkorange",
    "rattler": "magenta",
    "stored energy": "blue",
}


def _escapes(
    ax: Any,
    escaped: Sequence[tuple[tuple[float, float], tuple[float, float]]],
    causes: Sequence[str],
) -> None:
    why = list(causes) if len(causes) == len(escaped) else ["escaped"] * len(escaped)
    for cause in dict.fromkeys(why):
        sel = [k for k, c in enumerate(why) if c == cause]
        a = np.array([escaped[k][0] for k in sel], dtype=float)
        b = np.array([escaped[k][1] for k in sel], dtype=float)
        colour = _CAUSE_COLOUR.get(cause, "crimson")
        for p, q in zip(a, b, strict=True):
            ax.annotate("", q, p, arrowprops={"arrowstyle": "->", "color": colour, "lw": 0.8})
        ax.scatter(
            a[:, 0],
            a[:, 1],
            s=40,
            facecolors="none",
            edgecolors=colour,
            linewidths=1.2,
            label=f"escapes on release, {cause} ({len(sel)})",
        )
        ax.scatter(b[:, 0], b[:, 1], marker="x", s=18, color=colour, linewidths=1.0)


def forces_png(
    path: Path,
    xy: np.ndarray,
    r: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    is_wall: np.ndarray,
    fn: np.ndarray,
    point: np.ndarray,
    model: shapely.Geometry,
    title: str = "",
    origin: Any = None,
) -> Path:
    """Force chains: a segment per active contact (centre to centre, or centre to the wall contact
    point), line width and colour proportional to the normal force."""
    from matplotlib.collections import LineCollection

    plt = _plt()
    fig, ax = plt.subplots(figsize=_figsize(model), dpi=_DPI)
    _discs(ax, xy, r, "none", edgecolors="0.55", linewidths=0.35)
    act = np.asarray(fn) > 0
    i, j, wall, f = np.asarray(i)[act], np.asarray(j)[act], np.asarray(is_wall)[act], fn[act]
    ends = np.where(wall[:, None], np.asarray(point)[act], xy[np.where(wall, 0, j)])
    segs = np.stack([xy[i], ends], axis=1)
    fmax = float(f.max()) if len(f) else 1.0
    bb = ~wall
    order = np.argsort(f[bb])
    lc = LineCollection(
        segs[bb][order],
        linewidths=0.3 + 3.0 * f[bb][order] / fmax,
        cmap="inferno_r",
        array=f[bb][order],
        capstyle="round",
    )
    lc.set_clim(0.0, fmax)
    ax.add_collection(lc)
    if wall.any():  # ball-wall contacts: blue, same width scale, drawn centre -> contact point
        ax.add_collection(
            LineCollection(
                segs[wall],
                linewidths=0.3 + 3.0 * f[wall] / fmax,
                colors="tab:blue",
                capstyle="round",
            )
        )
        ax.plot(
            [],
            [],
            color="tab:blue",
            lw=2,
            label=f"ball-wall contacts ({int(wall.sum())}; width ∝ f_n)",
        )
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.08), fontsize=8, frameon=False)
    if len(f):
        fig.colorbar(lc, ax=ax, label="ball-ball normal contact force (N/m)", shrink=0.8)
    _draw_polygon(ax, model, color="black", lw=1.0)
    _frame(ax, model, pad=2 * float(np.max(r, initial=0.0)), origin=origin)
    ax.set_title(
        title
        or f"contact force chains: {int(bb.sum())} ball-ball and "
        f"{int(wall.sum())} ball-wall contacts, max {fmax:.3g} N/m"
    )
    fig.tight_layout()
    _save(fig, path)
    return path


def porosity_png(
    path: Path,
    centres: np.ndarray,
    porosity: np.ndarray,
    radius: float,
    model: shapely.Geometry,
    target: float,
    bands: Sequence[tuple[float, float, float]] = (),
    title: str = "",
    origin: Any = None,
    spacing: float | None = None,
) -> Path:
    """Local porosity map beside porosity against distance from the walls. Each measurement
    circle (radius ``radius``, centres on a grid of ``spacing``; circles cut by a wall are not
    measured) is drawn as a circle at its centre, shaded by its porosity, at half the spacing so
    neighbours do not overlap; the worst circle is drawn at its true radius. The bands along the
    walls that no circle reaches are shaded with the porosity of their wall-distance bins
    (``bands``: (from, to, porosity) in metres from the walls)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle

    plt = _plt()
    h = spacing if spacing is not None else radius
    w, hh = _figsize(model, 8.0)
    fig, (ax, bx) = plt.subplots(
        1, 2, figsize=(w + 4.0, max(hh, 4.0)), dpi=_DPI, gridspec_kw={"width_ratios": [3, 1.3]}
    )
    values = [float(n) for a, _, n in bands if np.isfinite(n) and a < radius] + list(
        np.asarray(porosity)
    )
    spread = max(0.05, float(np.max(np.abs(np.asarray(values) - target), initial=0.0)))
    norm = Normalize(target - spread, target + spread)
    cmap = plt.get_cmap("coolwarm")
    # the bands along the walls that no measurement circle reaches (centres lie >= radius from
    # the walls), each shaded with its own porosity from the wall-distance bins
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MPath

    for a, b, n0 in bands:
        if a >= radius or not np.isfinite(n0):
            break
        ring = model.buffer(-a).difference(model.buffer(-b)) if np.isfinite(b) else model.buffer(-a)
        parts = (
            []
            if ring.is_empty
            else ([ring] if isinstance(ring, shapely.Polygon) else list(ring.geoms))
        )
        for part in parts:
            rings = [part.exterior, *part.interiors]
            verts = np.concatenate([np.asarray(q.coords) for q in rings])
            codes = np.concatenate(
                [
                    [MPath.MOVETO] + [MPath.LINETO] * (len(q.coords) - 2) + [MPath.CLOSEPOLY]
                    for q in rings
                ]
            )
            ax.add_patch(
                PathPatch(MPath(verts, codes), fc=cmap(norm(n0)), ec="0.5", lw=0.3, zorder=1)
            )
        ax.plot(
            [],
            [],
            "s",
            color=cmap(norm(n0)),
            ms=8,
            label=f"band {a:.3g}-{b:.3g} m from the walls: porosity {n0:.3f}",
        )
    if len(porosity):
        dots = PatchCollection(
            [Circle((x, y), 0.5 * h) for x, y in centres],
            cmap=cmap,
            norm=norm,
            edgecolors="0.4",
            linewidths=0.3,
            zorder=2,
        )
        dots.set_array(np.asarray(porosity, float))
        ax.add_collection(dots)
        fig.colorbar(dots, ax=ax, label="local porosity", shrink=0.8)
        k = int(np.argmax(np.abs(porosity - np.mean(porosity))))
        ax.add_patch(
            Circle(tuple(centres[k]), radius, fill=False, ec="k", lw=1.2, ls="--", zorder=3)
        )
        ax.annotate(
            f"worst {porosity[k]:.3f} (true circle)",
            (centres[k][0], centres[k][1] + 1.1 * radius),
            fontsize=7,
            ha="center",
            va="bottom",
            zorder=4,
            bbox={"fc": "white", "ec": "none", "alpha": 0.8},
        )
    else:
        ax.text(
            0.5,
            0.5,
            "no measurement circle fits inside the model",
            ha="center",
            transform=ax.transAxes,
        )
    _draw_polygon(ax, model, color="black", lw=1.0)
    _frame(ax, model, pad=radius * 0.2, origin=origin)
    if bands:
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.16), fontsize=8, frameon=False)
    ax.set_title(
        title
        or f"local porosity: {len(porosity)} circles of radius {radius:.3g} m on "
        f"a {h:.3g} m grid, drawn at half size (target {target:.3g})",
        fontsize=9,
    )
    if bands:
        width = bands[0][1] - bands[0][0]
        mids = [0.5 * (a + (b if np.isfinite(b) else a + width)) for a, b, _ in bands]
        bx.plot(mids, [n for _, _, n in bands], "o-", color="tab:blue", label="achieved")
        bx.axhline(target, color="k", ls="--", lw=0.8, label="target")
        bx.set_xlabel("distance from the walls (m)")
        bx.set_ylabel("porosity")
        bx.set_title(f"porosity vs wall distance\n(bins of {width:.3g} m)", fontsize=9)
        bx.legend(fontsize=8)
    else:
        bx.axis("off")
    fig.tight_layout()
    _save(fig, path)
    return path


def grading_png(
    path: Path, radius: np.ndarray, r_min: float, r_max: float, title: str = ""
) -> Path:
    """Grain-size distribution, the geotechnical way: percent finer against diameter (log axis),
    by area (= by mass for equal density and unit thickness) and by number. Planned: the
    settings' radii, uniform in [r_min, r_max] by number; final: the replayed balls."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=_DPI)
    d = np.sort(2 * np.asarray(radius, float))
    grid = np.linspace(2 * r_min, 2 * r_max, 200)
    # uniform radius by number: F_n(d) linear; by area ∝ ∫ r² dr -> (d³ - d_min³)/(d_max³ - ...)
    ax.plot(
        grid,
        100 * (grid - grid[0]) / (grid[-1] - grid[0]),
        "--",
        color="0.4",
        label="planned, by number",
    )
    ax.plot(
        grid,
        100 * (grid**3 - grid[0] ** 3) / (grid[-1] ** 3 - grid[0] ** 3),
        "-",
        color="0.4",
        label="planned, by area (mass)",
    )
    if len(d):
        ax.plot(
            d,
            100 * np.arange(1, len(d) + 1) / len(d),
            "--",
            color="tab:red",
            label="final, by number",
        )
        a = np.cumsum(d**2)
        ax.plot(d, 100 * a / a[-1], "-", color="tab:red", label="final, by area (mass)")
        d50 = float(np.interp(50.0, 100 * a / a[-1], d))
        p50 = float(
            np.interp(50.0, 100 * (grid**3 - grid[0] ** 3) / (grid[-1] ** 3 - grid[0] ** 3), grid)
        )
        ax.axhline(50, color="0.8", lw=0.6)
        extra = f"; D50 by mass planned {p50:.4g} m, final {d50:.4g} m"
    else:
        extra = ""
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(plt.FormatStrFormatter("%.3g"))
    ax.xaxis.set_minor_formatter(plt.FormatStrFormatter("%.3g"))
    ax.tick_params(axis="x", which="minor", labelsize=7)
    ax.set_xlabel("grain diameter d = 2R (m)")
    ax.set_ylabel("percent finer (%)")
    ax.set_ylim(0, 100)
    ax.grid(True, which="both", lw=0.3, color="0.85")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title or f"grain-size distribution: {len(d)} balls{extra}", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return path
