"""Pictures of the run's histories (matplotlib via :mod:`cad2pfc.report.figure`).

* ``servo.png``       wall stresses / required stress, porosity, unbalanced ratio and KE
                      through the run, with the stages the replay observed
* ``calibration.png`` δ (eq. 17) and porosity error against λ (paper Fig. 4)

Steps are the replay's cycle numbers; ratios are wall stress over the required stress (1 = on
target). Nothing is shown; each function writes one PNG.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cad2pfc.report.figure import _DPI, _plt, _save


def stage_segments(step: np.ndarray, stage: Sequence[str]) -> list[tuple[float, float, str]]:
    """Runs of equal observed stage labels: (first step, last step, label)."""
    segs: list[tuple[float, float, str]] = []
    for s_, lab in zip(np.asarray(step, float), stage, strict=False):
        lab = str(lab)
        if segs and segs[-1][2] == lab:
            segs[-1] = (segs[-1][0], s_, lab)
        else:
            segs.append((s_, s_, lab))
    return segs


def _short(label: str) -> str:
    if label.startswith("expansion: radius change"):
        return "E" + label.rsplit(" ", 1)[-1]
    return {
        "servo: walls moving": "servo",
        "servo after property change": "re-balance",
        "cycling after property change": "after props",
        "cycling": "cycling",
    }.get(label, label)


def _mark_stages(
    axes: Sequence[Any],
    segs: list[tuple[float, float, str]],
    top: Any,
    cap: int | None,
    eq_ratio: float | None = None,
) -> None:
    """Shade alternate stages on every axis, name them above the top one; an expansion stage that
    lasted its cycle cap is flagged 'cap' and explained."""
    capped: list[str] = []
    span = max(segs[-1][1] - segs[0][0], 1.0) if segs else 1.0
    for k, (a, b, lab) in enumerate(segs):
        b2 = segs[k + 1][0] if k + 1 < len(segs) else b
        for ax in axes:
            if k % 2:
                ax.axvspan(a, b2, color="0.92", zorder=0, lw=0)
            ax.axvline(a, color="0.6", lw=0.5, ls=":", zorder=0)
        name = _short(lab)
        if cap and lab.startswith("expansion") and b2 - a >= cap:
            name += " (cap)"
            capped.append(name.split()[0])
        top.text(
            0.5 * (a + b2),
            0.985,
            name,
            transform=top.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=7,
            color="0.2",
            rotation=90 if b2 - a < span / 30 else 0,
        )
    if capped:
        top.text(
            0.99,
            0.03,
            f"{', '.join(capped)} ran to equilibrium.stage_cycle_cap = {cap:,} "
            "cycles with the mean unbalanced ratio still above equilibrium.ratio"
            + (f" = {eq_ratio:g}" if eq_ratio else "")
            + ".\nThe walls are fixed "
            "during expansion, so the wall stress relaxes while the grains rearrange;\n"
            "the servo then restores σ_required.",
            transform=top.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.15",
            bbox={"fc": "white", "ec": "0.7", "alpha": 0.9, "boxstyle": "round"},
        )


def _wall_band(ax: Any, step: np.ndarray, ratio: np.ndarray, n_walls: int) -> None:
    """Walls grouped: median, 10-90 % band and min/max of sigma_wall / sigma_required."""
    ok = np.isfinite(ratio)
    with np.errstate(all="ignore"):
        filled = np.where(ok, ratio, np.nan)
        rows = np.isfinite(filled).any(axis=1)
        q = np.full((len(step), 5), np.nan)
        q[rows] = np.nanpercentile(filled[rows], [0, 10, 50, 90, 100], axis=1).T
    ax.fill_between(
        step, q[:, 1], q[:, 3], color="tab:blue", alpha=0.25, lw=0, label="10-90 % of walls"
    )
    ax.plot(step, q[:, 0], color="tab:blue", lw=0.5, alpha=0.6, label="min / max wall")
    ax.plot(step, q[:, 4], color="tab:blue", lw=0.5, alpha=0.6)
    ax.plot(step, q[:, 2], color="k", lw=1.2, label=f"median of {n_walls} walls")


def servo_png(
    path: Path,
    trace: dict[str, np.ndarray],
    required: float,
    tolerance: float,
    porosity_history: tuple[np.ndarray, np.ndarray] | None = None,
    target: float | None = None,
    title: str = "",
    area: float | None = None,
    stage_cap: int | None = None,
    eq_ratio: float | None = None,
) -> Path:
    """Through the whole run, with the stages the replay observed (trace ``stage``) shaded and
    named on the time axis: (1) sigma_wall / sigma_required of the walls, grouped (median,
    10-90 % band, min/max), on a symmetric-log axis so a wall without contacts shows at zero
    instead of a gap; (2) the same through the servo stages, linear, with the tolerance band;
    (3) porosity 1 - (ball area)/S against step (the method's convergence measure, S = the
    drawn model area) with the target; (4) the mean unbalanced-force ratio and kinetic energy."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(9.5, 11.5), dpi=_DPI, sharex=True)
    ax, sx, px, bx = axes
    step = np.asarray(trace.get("step", []), float)
    stage = [str(x) for x in trace.get("stage", [])]
    segs = stage_segments(step, stage) if len(stage) == len(step) else []
    ws = trace.get("wall_stress")
    if ws is not None and len(step) and np.size(ws):
        ratio = np.asarray(ws, float).reshape(len(step), -1) / required
        nw = ratio.shape[1]
        _wall_band(ax, step, ratio, nw)
        servo = (
            np.array([s_.startswith("servo") for s_ in stage])
            if segs
            else np.zeros(len(step), bool)
        )
        if servo.any():
            k0 = int(np.argmax(servo))
            _wall_band(sx, step[k0:], ratio[k0:], nw)
            # the worst wall at the end, named
            last = ratio[-1]
            if np.isfinite(last).any():
                j = int(np.nanargmax(np.abs(last - 1)))
                wid = np.asarray(trace.get("wall_id", np.arange(1, nw + 1)))[j]
                sx.plot(
                    step[k0:],
                    ratio[k0:, j],
                    color="tab:red",
                    lw=0.8,
                    label=f"wall {int(wid)} (furthest from 1 at the end)",
                )
        else:
            sx.text(
                0.5,
                0.5,
                "the replay saw no wall move (no servo)",
                ha="center",
                transform=sx.transAxes,
                fontsize=9,
            )
    ax.axhline(1.0, color="tab:green", lw=1.2, label="required")
    ax.set_yscale("symlog", linthresh=0.1, linscale=0.5)
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("σ_wall / σ_required")
    ax.legend(fontsize=7, loc="upper right", ncol=2, bbox_to_anchor=(0.95, 0.9))
    sx.axhline(1.0, color="tab:green", lw=1.0)
    sx.axhspan(
        1 - tolerance,
        1 + tolerance,
        color="tab:green",
        alpha=0.2,
        label=f"servo tolerance ±{tolerance:.0%}",
    )
    sx.set_ylim(max(0.0, 1 - 6 * tolerance), 1 + 6 * tolerance)
    sx.set_ylabel("σ_wall / σ_required\n(servo stages)")
    sx.legend(fontsize=7, loc="lower right", ncol=2)
    ba = trace.get("ball_area")
    if area and ba is not None and len(ba) == len(step) and len(step):
        px.plot(
            step,
            1.0 - np.asarray(ba, float) / area,
            color="tab:purple",
            label="porosity 1 - Σπr²/S (drawn area S)",
        )
    if porosity_history is not None:
        px.plot(
            porosity_history[0],
            porosity_history[1],
            color="tab:purple",
            ls="--",
            lw=0.8,
            label="porosity history recorded by the script",
        )
    if target is not None:
        px.axhline(target, color="k", ls="--", lw=0.8, label=f"target {target:g}")
    px.set_ylabel("porosity")
    px.legend(fontsize=7, loc="upper right")
    if len(step):
        v = np.asarray(trace.get("mean_unbalanced", np.zeros(len(step))), float)
        bx.plot(step, v, color="tab:blue", lw=0.9)
        bx.set_yscale("symlog", linthresh=1e-3, linscale=0.5)
        bx.set_ylim(bottom=0.0)
        cx = bx.twinx()
        ke = np.asarray(trace.get("kinetic_energy", np.zeros(len(step))), float)
        cx.plot(step, ke, color="tab:orange", lw=0.8)
        cx.set_yscale(
            "symlog", linthresh=max(float(np.max(ke, initial=0.0)) * 1e-4, 1e-12), linscale=0.5
        )
        cx.set_ylim(bottom=0.0)
        cx.set_ylabel("kinetic energy (J/m)", color="tab:orange")
        ax.set_xlim(step[0], step[-1])
    if eq_ratio:
        bx.axhline(eq_ratio, color="tab:blue", ls="--", lw=0.8)
        bx.text(
            step[0] if len(step) else 0.0,
            eq_ratio,
            f" equilibrium.ratio = {eq_ratio:g}",
            va="bottom",
            fontsize=7,
            color="tab:blue",
        )
    bx.set_ylabel("mean unbalanced ratio", color="tab:blue")
    bx.set_xlabel("step")
    bx.xaxis.get_major_formatter().set_useOffset(False)
    if segs:
        _mark_stages(axes, segs, ax, stage_cap, eq_ratio)
    fig.suptitle(
        title
        or "wall stress, porosity and equilibrium through the run (stages as "
        "observed by the replay; E k = after the k-th radius change)",
        fontsize=9,
    )
    fig.tight_layout()
    _save(fig, path)
    return path


def calibration_png(
    path: Path,
    lam: np.ndarray,
    delta: np.ndarray,
    porosity_error: np.ndarray,
    best: float | None,
    predicted: np.ndarray | None = None,
    lam_zero: float | None = None,
    failed: Sequence[tuple[float, str]] = (),
) -> Path:
    """δ (eq. 17, %) against λ, in the spirit of the paper's Figure 4, with the porosity error.
    ``failed``: (λ, reason) of points whose replay failed, marked with a red cross on the axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=_DPI)
    order = np.argsort(lam)
    if len(failed):
        fl = np.array([f[0] for f in failed], float)
        ax.plot(
            fl,
            np.zeros(len(fl)),
            "x",
            color="tab:red",
            ms=10,
            mew=2,
            clip_on=False,
            label=f"failed ({len(fl)}; reasons in calibration.csv)",
        )
    ax.plot(lam[order], delta[order], "o-", color="tab:blue", label="δ measured (replay)")
    if predicted is not None:
        ax.plot(
            lam[order],
            predicted[order],
            "--",
            color="tab:blue",
            alpha=0.5,
            label="δ predicted (eq. 17)",
        )
    if best is not None:
        ax.axvline(best, color="tab:green", ls=":", label=f"smallest measured δ: λ = {best:.3g}")
    if lam_zero is not None:
        ax.axvline(
            lam_zero,
            color="tab:purple",
            ls="--",
            lw=0.9,
            label=f"ΔS = 0 (interpolated): λ = {lam_zero:.3g}",
        )
    ax.set_xlabel("λ = Σ ξ_i")
    ax.set_ylabel("δ (%)", color="tab:blue")
    bx = ax.twinx()
    bx.plot(
        lam[order],
        100 * np.asarray(porosity_error)[order],
        "s-",
        color="tab:red",
        ms=4,
        label="|n - n_target|",
    )
    bx.set_ylabel("porosity error (percentage points)", color="tab:red")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = bx.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper center")
    ax.set_title("calibration: area change δ against the total exponent λ")
    fig.tight_layout()
    _save(fig, path)
    return path
