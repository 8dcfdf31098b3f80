"""Pieces that touch now: the contacts PFC holds at this moment (surface gap <= 0), from the
engine's positions; no replay state (imported by ``commands/cmat.py`` and ``host/contacts.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def geometric_contacts(w: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ball pairs and ball-segment pairs that touch or overlap now (gap <= 0): the contacts PFC
    holds at this moment (its contacts exist before the next cycle's force pass)."""
    from cad2pfc.dem.bonds import candidate_pairs

    n = w.n_balls
    if n == 0:
        e = np.zeros(0, np.int64)
        return e, e, np.zeros(0, bool)
    pi, pj = candidate_pairs(n, w.pos, w.radius, np.ones(n, np.bool_), 0.0)
    bi, bk = [], []
    for k in range(w.n_walls):
        a, b = w.wall_p1[k], w.wall_p2[k]
        e = b - a
        l2 = float(e @ e)
        t = np.clip(((w.pos - a) @ e) / l2, 0.0, 1.0) if l2 > 0 else np.zeros(n)
        d = np.hypot(*(a + t[:, None] * e - w.pos).T)
        hit = np.nonzero(d <= w.radius)[0]
        if w.wall_one_sided[k] and hit.size:
            side = e[0] * (w.pos[hit, 1] - a[1]) - e[1] * (w.pos[hit, 0] - a[0]) > 0
            hit = hit[side]
        bi.append(hit)
        bk.append(np.full(hit.size, k, np.int64))
    wi = np.concatenate(bi) if bi else np.zeros(0, np.int64)
    wk = np.concatenate(bk) if bk else np.zeros(0, np.int64)
    i = np.concatenate([pi, wi]).astype(np.int64)
    j = np.concatenate([pj, wk]).astype(np.int64)
    return i, j, np.concatenate([np.zeros(pi.size, bool), np.ones(wi.size, bool)])
