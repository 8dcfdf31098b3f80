"""Contact-list bookkeeping when balls or walls are deleted or reordered (numpy, not per step).

The Verlet lists (see :mod:`cad2pfc.dem.grid`) are CSR rows indexed by ball; deleting or permuting
balls, or deleting walls, maps every surviving entry to the new indices, drops entries that touch
a deleted body and re-sorts the rows, so shear histories survive.  Ball-ball entries keep the
``i < j`` rule (row = smaller index).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cad2pfc.dem.kernels import I_CUR, I_REBUILD

#: the ball arrays of the step kernels' argument list (``kernels.run`` from ``pos`` to ``refr``)
BALL_ARGS = (
    "pos",
    "vel",
    "spin",
    "rot",
    "rad",
    "mass",
    "inertia",
    "gmass",
    "kn",
    "ks",
    "fric",
    "damp",
    "fix",
    "force",
    "moment",
    "cforce",
    "cmom",
    "appf",
    "appm",
    "disp",
    "ksum",
    "refp",
    "refr",
)
#: the wall arrays that follow the wall count
WALL_ARGS = (
    "wall_p1",
    "wall_p2",
    "wall_vel",
    "wall_kn",
    "wall_ks",
    "wall_fric",
    "wall_one",
    "wall_force",
    "wall_nc",
    "wall_kn_sum",
    "wall_disp",
    "wref1",
    "wref2",
)
#: both Verlet lists, ball-ball then ball-wall
LIST_ARGS = (
    "bb_start",
    "bb_j",
    "bb_fs",
    "bb_fn",
    "bb_ft",
    "bb_ov",
    "bw_start",
    "bw_k",
    "bw_fs",
    "bw_fn",
    "bw_ft",
    "bw_ov",
)


def kernel_args(
    balls: dict[str, np.ndarray],
    walls: dict[str, np.ndarray],
    lists: dict[str, np.ndarray],
    n_walls: int,
    n_balls: int,
) -> tuple[Any, ...]:
    """The step kernels' arguments from ``pos`` to ``n`` (``kernels.run``, ``ordered.run_sorted``,
    ``parallel.run_par``, ``bonds.run_bonded``): ball arrays, wall count, wall arrays, lists,
    ball count."""
    return (
        *(balls[k] for k in BALL_ARGS),
        n_walls,
        *(walls[k] for k in WALL_ARGS),
        *(lists[k] for k in LIST_ARGS),
        n_balls,
    )


def remap_ball_lists(L: dict, cur: int, n_old: int, keep: np.ndarray) -> None:
    """New ball ``i`` = old ball ``keep[i]``: remap both lists of buffer ``cur`` in place."""
    newidx = np.full(n_old, -1, np.int64)
    newidx[keep] = np.arange(keep.size)
    for kind in ("bb", "bw"):
        start = L[f"{kind}_start"][cur, : n_old + 1]
        other = L["bb_j" if kind == "bb" else "bw_k"]
        cnt = np.diff(start)
        npair = int(start[-1])
        i_old = np.repeat(np.arange(n_old), cnt)
        i_new = newidx[i_old]
        o_new = other[cur, :npair].astype(np.int64)
        if kind == "bb":
            o_new = newidx[o_new]
            ok = (i_new >= 0) & (o_new >= 0)
        else:
            ok = i_new >= 0
        a_, b_ = i_new[ok], o_new[ok]
        if kind == "bb":
            a_, b_ = np.minimum(a_, b_), np.maximum(a_, b_)
        fs = L[f"{kind}_fs"][cur, :npair][ok]
        o = np.lexsort((b_, a_))
        m = o.size
        L[f"{kind}_start"][cur, : keep.size + 1] = np.concatenate(
            ([0], np.cumsum(np.bincount(a_[o], minlength=keep.size)))
        )
        other[cur, :m] = b_[o]
        L[f"{kind}_fs"][cur, :m] = fs[o]
        for q in ("fn", "ft", "ov"):
            L[f"{kind}_{q}"][:m] = 0.0


def remap_wall_lists(L: dict, cur: int, n: int, nw_old: int, keep: np.ndarray) -> None:
    """New wall ``k`` = old wall ``keep[k]``: remap the ball-wall list of buffer ``cur``."""
    newidx = np.full(nw_old, -1, np.int64)
    newidx[keep] = np.arange(keep.size)
    start = L["bw_start"][cur, : n + 1]
    npair = int(start[-1])
    i_ = np.repeat(np.arange(n), np.diff(start))
    k_ = newidx[L["bw_k"][cur, :npair]]
    ok = k_ >= 0
    m = int(ok.sum())
    L["bw_start"][cur, : n + 1] = np.concatenate(([0], np.cumsum(np.bincount(i_[ok], minlength=n))))
    L["bw_fs"][cur, :m] = L["bw_fs"][cur, :npair][ok]
    L["bw_k"][cur, :m] = k_[ok]
    for q in ("fn", "ft", "ov"):
        L[f"bw_{q}"][:m] = 0.0


def empty_lists(cap_balls: int, cap_pairs: int, cap_wpairs: int) -> dict[str, np.ndarray]:
    """Fresh double-buffered list storage (all rows empty)."""
    return {
        "bb_start": np.zeros((2, cap_balls + 1), np.int64),
        "bb_j": np.zeros((2, cap_pairs), np.int32),
        "bb_fs": np.zeros((2, cap_pairs), np.float64),
        "bb_fn": np.zeros(cap_pairs, np.float64),
        "bb_ft": np.zeros(cap_pairs, np.float64),
        "bb_ov": np.zeros(cap_pairs, np.float64),
        "bw_start": np.zeros((2, cap_balls + 1), np.int64),
        "bw_k": np.zeros((2, cap_wpairs), np.int32),
        "bw_fs": np.zeros((2, cap_wpairs), np.float64),
        "bw_fn": np.zeros(cap_wpairs, np.float64),
        "bw_ft": np.zeros(cap_wpairs, np.float64),
        "bw_ov": np.zeros(cap_wpairs, np.float64),
    }


def save_state(w) -> dict:
    """Everything needed to continue a run exactly: copies of the ball and wall arrays, the
    current contact lists with their shear histories and the settings (plain numpy / Python)."""
    n, nw = w.n_balls, w.n_walls
    cur = int(w._ipar[I_CUR])
    L = w._l
    st: dict = {
        "mass_mode": w.mass_mode,
        "contact_mode": w.contact_mode,
        "cmat": {t: dict(p) for t, p in w.cmat.items()},
        "skin": w.skin,
        "skin_factor": w.skin_factor,
        "threads": w.threads,
        "parallel_min_balls": w.parallel_min_balls,
        "skin_n": w._skin_n,
        "par": w._par.copy(),
        "ipar": w._ipar.copy(),
        "n_balls": n,
        "n_walls": nw,
        "contact_table": None if w.contact_table is None else w.contact_table.copy(),
    }
    for k, a in w._b.items():
        st["b_" + k] = a[:n].copy()
    for k, a in w._w.items():
        st["w_" + k] = a[:nw].copy()
    for kind, other in (("bb", "bb_j"), ("bw", "bw_k")):
        m = int(L[f"{kind}_start"][cur, n])
        st[f"{kind}_start"] = L[f"{kind}_start"][cur, : n + 1].copy()
        st[other] = L[other][cur, :m].copy()
        st[f"{kind}_fs"] = L[f"{kind}_fs"][cur, :m].copy()
        for q in ("fn", "ft", "ov"):
            st[f"{kind}_{q}"] = L[f"{kind}_{q}"][:m].copy()
    return st


def load_state(cls, st: dict):
    """Rebuild a World from :func:`save_state` output."""
    w = cls(mass_mode=st["mass_mode"], contact_mode=st["contact_mode"])
    n, nw = int(st["n_balls"]), int(st["n_walls"])
    w._alloc_balls(max(n, 16))
    w._alloc_walls(max(nw, 4))
    for k in w._b:
        w._b[k][:n] = st["b_" + k]
    for k in w._w:
        w._w[k][:nw] = st["w_" + k]
    w.n_balls, w.n_walls = n, nw
    m1, m2 = len(st["bb_j"]), len(st["bw_k"])
    L = empty_lists(w._b["pos"].shape[0], max(m1 + 64, int(1.5 * m1)), max(m2 + 16, int(1.5 * m2)))
    for kind, other, m in (("bb", "bb_j", m1), ("bw", "bw_k", m2)):
        L[f"{kind}_start"][0, : n + 1] = st[f"{kind}_start"]
        L[other][0, :m] = st[other]
        L[f"{kind}_fs"][0, :m] = st[f"{kind}_fs"]
        for q in ("fn", "ft", "ov"):
            L[f"{kind}_{q}"][:m] = st[f"{kind}_{q}"]
    w._l = L
    w._par[:] = st["par"]
    w._ipar[:] = st["ipar"]
    w._ipar[I_CUR] = 0  # the lists live in buffer 0 now
    w.cmat = {t: dict(p) for t, p in st["cmat"].items()}
    tab = st.get("contact_table")
    w.contact_table = None if tab is None else np.array(tab, dtype=np.float64)
    w.skin, w.skin_factor, w.threads = st["skin"], st["skin_factor"], st["threads"]
    w.parallel_min_balls, w._skin_n = st["parallel_min_balls"], st["skin_n"]
    w._args = None
    return w


def contact_lists(w) -> dict[str, np.ndarray]:
    """Copies of the current contact lists with their shear histories and last forces (the
    contact part of :func:`save_state`), for a caller that stores the bodies itself."""
    n = w.n_balls
    cur = int(w._ipar[I_CUR])
    L = w._l
    out: dict[str, np.ndarray] = {}
    for kind, other in (("bb", "bb_j"), ("bw", "bw_k")):
        m = int(L[f"{kind}_start"][cur, n])
        out[f"{kind}_start"] = L[f"{kind}_start"][cur, : n + 1].copy()
        out[other] = L[other][cur, :m].copy()
        out[f"{kind}_fs"] = L[f"{kind}_fs"][cur, :m].copy()
        for q in ("fn", "ft", "ov"):
            out[f"{kind}_{q}"] = L[f"{kind}_{q}"][:m].copy()
    return out


def install_contact_lists(w, st: dict[str, np.ndarray]) -> None:
    """Put :func:`contact_lists` output back into a world holding the same balls and walls in
    the same order; the next step rebuilds the lists (shear histories carried over)."""
    n = w.n_balls
    if len(st["bb_start"]) != n + 1 or (len(st["bw_k"]) and int(st["bw_k"].max()) >= w.n_walls):
        raise ValueError("contact lists do not match the balls and walls of this world")
    m1, m2 = len(st["bb_j"]), len(st["bw_k"])
    L = empty_lists(w._b["pos"].shape[0], max(m1 + 64, int(1.5 * m1)), max(m2 + 16, int(1.5 * m2)))
    for kind, other, m in (("bb", "bb_j", m1), ("bw", "bw_k", m2)):
        L[f"{kind}_start"][0, : n + 1] = st[f"{kind}_start"]
        L[other][0, :m] = st[other]
        L[f"{kind}_fs"][0, :m] = st[f"{kind}_fs"]
        for q in ("fn", "ft", "ov"):
            L[f"{kind}_{q}"][:m] = st[f"{kind}_{q}"]
    w._l = L
    w._ipar[I_CUR] = 0
    w._ipar[I_REBUILD] = 1
    w._args = None
