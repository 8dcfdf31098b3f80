"""The ordered engine: the step of :func:`kernels.run` on a cell-sorted copy of the balls.

Why: the replay keeps the balls in script order, which for a generated script is random in
space, so the partners of a ball lie anywhere in memory and almost every partner access misses
the caches (and two threads gain nothing: every chunk touches every part of the arrays).  The
ordered engine steps a copy of the ball arrays sorted along rows of neighbour-list cells
(:class:`cad2pfc.dem.mirror.Mirror` keeps it and the World's arrays in step); nothing the
caller sees changes order: indices, ids, the contact snapshot and every sum keep the order of
the World's arrays (its *canonical* order, ``perm[s]`` = canonical index of sorted row ``s``).

The result is :func:`kernels.run`'s bit for bit, for any number of chunks (threads):

* a list row belongs to the ball of lower canonical index and holds its partners of higher
  canonical index in the serial order (cells of the 3x3 stencil in turn, within a cell in
  canonical order: :func:`prepare_keyed`), so every contact is evaluated with the same
  operands, in the same operations, as in the serial kernel (:func:`contact_rows`);
* the force pass (:func:`contact_rows`) writes each contact's force on the partner to the
  contact (``out``: fx, fy, a_j F_s, k_n + k_s) and the row's own sums to ``own``; no two rows
  write the same memory, so chunks run in parallel with no private accumulators;
* :func:`.ordered_lists.gather_rows` then adds, per ball, the forces of its incoming contacts
  in ascending canonical order of the row owner (``in_p``, built with the lists by
  :func:`.ordered_lists.index_lists`) and then its own row sum: exactly the serial kernel's
  sequence of additions, starting from 0.0;
* wall sums run over the ball-wall entries in canonical row order (``bw_seq``), serially.

Time step, integration and the Verlet test are per ball (the two largest displacements and the
smallest ``m/k`` do not depend on the order), so they are :mod:`cad2pfc.dem.kernels`' own rows.
Extra memory: 41 bytes per list entry of capacity (``out``, ``act``, ``in_p``), 25 per ball-wall
entry, 40 per ball (``own``, ``in_start``), plus the sorted copy of the ball arrays (~230 bytes
per ball) and, with more than one chunk, rebuild scratch as in :mod:`cad2pfc.dem.parallel`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad2pfc.dem.contact_table import _series, bb_row, bw_row, dt_stiffness
from cad2pfc.dem.kernels import (
    DT_AUTO,
    DT_FIX,
    I_CUR,
    I_DTMODE,
    I_MODE,
    I_REBUILD,
    I_STEP,
    P_DT,
    P_GX,
    P_GY,
    P_SKIN,
    P_TIME,
    dt_rows,
    finish_dt,
    integrate_rows,
    merge_top_two,
    move_walls,
    rebuild_due,
    top_two,
)
from cad2pfc.dem.ordered_lists import (
    gather_rows,
    rebuild_sorted,
    wall_sums,
)


@njit(cache=True)
def contact_rows(
    i0,
    i1,
    pos,
    vel,
    spin,
    rad,
    mass,
    kn,
    ks,
    fric,
    wp1,
    wp2,
    wvel,
    wkn,
    wks,
    wfric,
    wone,
    bb_start,
    bb_j,
    bb_fs,
    bb_fn,
    bb_ft,
    bb_ov,
    bw_start,
    bw_k,
    bw_fs,
    bw_fn,
    bw_ft,
    bw_ov,
    cur,
    mode,
    cm,
    ccls,
    wcls,
    dt,
    out,
    act,
    wout,
    wact,
    own,
):
    """The force pass of rows i0..i1-1: each contact's force on its partner to ``out``/``wout``
    (``act``/``wact`` 1 where the contact is active), each row's own sums to ``own``.

    The contact law is :func:`kernels.ball_rows`' line for line (only the partner and wall
    accumulation became the ``out``/``wout`` stores; ``tests/test_dem_ordered.py`` compares
    the two bit for bit): a shared per-contact function cost 2.5x in the force pass."""
    bdn = 0.0
    bds = 0.0
    wdn = 0.0
    wds = 0.0
    for i in range(i0, i1):
        xi = pos[i, 0]
        yi = pos[i, 1]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = spin[i]
        ri = rad[i]
        fxi = 0.0
        fyi = 0.0
        mi = 0.0
        ki = 0.0
        for p in range(bb_start[cur, i], bb_start[cur, i + 1]):
            j = bb_j[cur, p]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            rj = rad[j]
            s = ri + rj
            d2 = dx * dx + dy * dy
            if d2 >= s * s:
                bb_fs[cur, p] = 0.0
                bb_fn[p] = 0.0
                bb_ft[p] = 0.0
                bb_ov[p] = 0.0
                act[p] = 0
                continue
            d = math.sqrt(d2)
            if d > 0.0:
                nx = dx / d
                ny = dy / d
            else:
                nx = 1.0
                ny = 0.0
            u = s - d
            if mode == 0:
                k_n = _series(kn[i], kn[j])
                k_s = _series(ks[i], ks[j])
                mu = min(fric[i], fric[j])
            else:
                k_n, k_s, mu, bdn, bds = bb_row(cm, ccls, i, j, kn, ks, fric, rad)
            ai = ri - 0.5 * u
            aj = rj - 0.5 * u
            rvx = vel[j, 0] - vxi
            rvy = vel[j, 1] - vyi
            vn = rvx * nx + rvy * ny
            vs = -rvx * ny + rvy * nx - wi * ai - spin[j] * aj
            fn = k_n * u
            fs = bb_fs[cur, p] - k_s * vs * dt
            lim = mu * fn
            slide = False
            if fs > lim:
                fs = lim
                slide = True
            elif fs < -lim:
                fs = -lim
                slide = True
            bb_fs[cur, p] = fs
            if bdn > 0.0 or bds > 0.0:
                meff = mass[i] * mass[j] / (mass[i] + mass[j])
                if bdn > 0.0:
                    fn -= 2.0 * bdn * math.sqrt(meff * k_n) * vn
                if bds > 0.0 and not slide:
                    fs -= 2.0 * bds * math.sqrt(meff * k_s) * vs
            bb_fn[p] = fn
            bb_ft[p] = fs
            bb_ov[p] = u
            fx = fn * nx - fs * ny
            fy = fn * ny + fs * nx
            act[p] = 1
            out[p, 0] = fx
            out[p, 1] = fy
            out[p, 2] = aj * fs
            kk = dt_stiffness(k_n, k_s, bdn, bds)
            out[p, 3] = kk
            fxi -= fx
            fyi -= fy
            mi -= ai * fs
            ki += kk
        for p in range(bw_start[cur, i], bw_start[cur, i + 1]):
            k = bw_k[cur, p]
            ax = wp1[k, 0]
            ay = wp1[k, 1]
            ex = wp2[k, 0] - ax
            ey = wp2[k, 1] - ay
            l2 = ex * ex + ey * ey
            sp = 0.0
            if l2 > 0.0:
                sp = ((xi - ax) * ex + (yi - ay) * ey) / l2
                if sp < 0.0:
                    sp = 0.0
                elif sp > 1.0:
                    sp = 1.0
            dx = ax + sp * ex - xi
            dy = ay + sp * ey - yi
            d2 = dx * dx + dy * dy
            inside = d2 < ri * ri
            if inside and wone[k]:
                inside = ex * (yi - ay) - ey * (xi - ax) > 0.0
            if not inside:
                bw_fs[cur, p] = 0.0
                bw_fn[p] = 0.0
                bw_ft[p] = 0.0
                bw_ov[p] = 0.0
                wact[p] = 0
                continue
            d = math.sqrt(d2)
            if d > 0.0:
                nx = dx / d
                ny = dy / d
            else:  # centre on the wall line: push along the inward normal
                ll = math.sqrt(l2) if l2 > 0.0 else 1.0
                nx = ey / ll
                ny = -ex / ll
            u = ri - d
            if mode == 0:
                k_n = _series(kn[i], wkn[k])
                k_s = _series(ks[i], wks[k])
                mu = min(fric[i], wfric[k])
            else:
                k_n, k_s, mu, wdn, wds = bw_row(cm, ccls, wcls, i, k, kn, ks, fric, wkn, wks, wfric)
            ai = ri - 0.5 * u
            rvx = wvel[k, 0] - vxi
            rvy = wvel[k, 1] - vyi
            vn = rvx * nx + rvy * ny
            vs = -rvx * ny + rvy * nx - wi * ai
            fn = k_n * u
            fs = bw_fs[cur, p] - k_s * vs * dt
            lim = mu * fn
            slide = False
            if fs > lim:
                fs = lim
                slide = True
            elif fs < -lim:
                fs = -lim
                slide = True
            bw_fs[cur, p] = fs
            if wdn > 0.0:
                fn -= 2.0 * wdn * math.sqrt(mass[i] * k_n) * vn
            if wds > 0.0 and not slide:
                fs -= 2.0 * wds * math.sqrt(mass[i] * k_s) * vs
            bw_fn[p] = fn
            bw_ft[p] = fs
            bw_ov[p] = u
            fx = fn * nx - fs * ny
            fy = fn * ny + fs * nx
            wact[p] = 1
            wout[p, 0] = fx
            wout[p, 1] = fy
            wout[p, 2] = k_n
            fxi -= fx
            fyi -= fy
            mi -= ai * fs
            ki += dt_stiffness(k_n, k_s, wdn, wds)
        own[i, 0] = fxi
        own[i, 1] = fyi
        own[i, 2] = mi
        own[i, 3] = ki


@njit(cache=True, parallel=True)
def run_sorted(
    nsteps,
    nchunk,
    key,
    inv,
    par,
    ipar,
    cm,
    ccls,
    wcls,
    pos,
    vel,
    spin,
    rot,
    rad,
    mass,
    inertia,
    gmass,
    kn,
    ks,
    fric,
    damp,
    fix,
    force,
    moment,
    cforce,
    cmom,
    appf,
    appm,
    disp,
    ksum,
    refp,
    refr,
    nw,
    wp1,
    wp2,
    wvel,
    wkn,
    wks,
    wfric,
    wone,
    wforce,
    wnc,
    wknsum,
    wdisp,
    wref1,
    wref2,
    bb_start,
    bb_j,
    bb_fs,
    bb_fn,
    bb_ft,
    bb_ov,
    bw_start,
    bw_k,
    bw_fs,
    bw_fn,
    bw_ft,
    bw_ov,
    n,
    out,
    act,
    wout,
    wact,
    own,
    in_start,
    in_p,
    bw_seq,
    vt,
    tmp,
    tj,
    tfs,
    tk,
    twfs,
):
    """Run up to ``nsteps`` steps on ``nchunk`` chunks; returns (steps done, status), status 1:
    grow the list buffers (``ipar[I_NBB]``/``ipar[I_NBW]`` hold the sizes needed).

    ``vt`` = (d1, d2, known): the two largest Verlet displacements the last step of the previous
    call measured, valid while ``known`` is 1 (the mirror clears it whenever anything but this
    kernel may have written positions, radii or their references: :class:`.mirror.Mirror`).
    The first step then needs no pass over the balls to take them again: a per-step call (the
    replay's every-step FISH) costs what a step inside a long call does.  The values are the
    ones that pass would find (the same arithmetic on the same numbers), so the bits do not
    change."""
    mode = ipar[I_MODE]
    dtmode = ipar[I_DTMODE]
    bounds = np.empty(nchunk + 1, np.int64)
    for c in range(nchunk + 1):
        bounds[c] = c * n // nchunk
    known = vt[2] != 0.0
    vt[2] = 0.0
    for s in range(nsteps):
        if s == 0 and not known:  # later steps: tmp holds what the integrator measured
            for c in prange(nchunk):
                tmp[c, 0], tmp[c, 1] = top_two(bounds[c], bounds[c + 1], pos, rad, refp, refr)
        if s == 0 and known:
            d1 = vt[0]
            d2 = vt[1]
        else:
            d1, d2 = merge_top_two(nchunk, tmp)
        if ipar[I_REBUILD] != 0 or rebuild_due(d1, d2, nw, wp1, wp2, wref1, wref2, par[P_SKIN]):
            ok = rebuild_sorted(
                n,
                nchunk,
                bounds,
                key,
                inv,
                par,
                ipar,
                pos,
                rad,
                refp,
                refr,
                nw,
                wp1,
                wp2,
                wref1,
                wref2,
                bb_start,
                bb_j,
                bb_fs,
                bw_start,
                bw_k,
                bw_fs,
                tj,
                tfs,
                tk,
                twfs,
                in_start,
                in_p,
                bw_seq,
            )
            if not ok:
                return s, 1
        cur = ipar[I_CUR]
        dt_prev = par[P_DT]
        for c in prange(nchunk):
            contact_rows(
                bounds[c],
                bounds[c + 1],
                pos,
                vel,
                spin,
                rad,
                mass,
                kn,
                ks,
                fric,
                wp1,
                wp2,
                wvel,
                wkn,
                wks,
                wfric,
                wone,
                bb_start,
                bb_j,
                bb_fs,
                bb_fn,
                bb_ft,
                bb_ov,
                bw_start,
                bw_k,
                bw_fs,
                bw_fn,
                bw_ft,
                bw_ov,
                cur,
                mode,
                cm,
                ccls,
                wcls,
                dt_prev,
                out,
                act,
                wout,
                wact,
                own,
            )
        # one parallel region: gather the contact sums, then (when the step length does not
        # depend on the contacts: fixed step or density scaling) integrate right away
        dt_fixed = dtmode != DT_AUTO
        dt_known = finish_dt(0.0, dtmode, par)
        for c in prange(nchunk):
            gather_rows(bounds[c], bounds[c + 1], in_start, in_p, out, act, own, cforce, cmom, ksum)
            if dtmode != DT_FIX:
                tmp[c, 2] = dt_rows(
                    bounds[c],
                    bounds[c + 1],
                    mass,
                    inertia,
                    rad,
                    kn,
                    ks,
                    ksum,
                    mode,
                    cm,
                    dtmode,
                    par,
                )
            if dt_fixed:
                tmp[c, 0], tmp[c, 1] = integrate_rows(
                    bounds[c],
                    bounds[c + 1],
                    pos,
                    vel,
                    spin,
                    rot,
                    mass,
                    inertia,
                    gmass,
                    damp,
                    fix,
                    force,
                    moment,
                    cforce,
                    cmom,
                    appf,
                    appm,
                    disp,
                    par[P_GX],
                    par[P_GY],
                    dt_known,
                    rad,
                    refp,
                    refr,
                )
        wall_sums(n, nw, cur, bw_start, bw_k, bw_seq, wout, wact, wforce, wnc, wknsum)
        if dt_fixed:
            dt = dt_known
        else:
            best = 1e300
            for c in range(nchunk):
                if tmp[c, 2] < best:
                    best = tmp[c, 2]
            dt = finish_dt(best, dtmode, par)
            for c in prange(nchunk):
                tmp[c, 0], tmp[c, 1] = integrate_rows(
                    bounds[c],
                    bounds[c + 1],
                    pos,
                    vel,
                    spin,
                    rot,
                    mass,
                    inertia,
                    gmass,
                    damp,
                    fix,
                    force,
                    moment,
                    cforce,
                    cmom,
                    appf,
                    appm,
                    disp,
                    par[P_GX],
                    par[P_GY],
                    dt,
                    rad,
                    refp,
                    refr,
                )
        move_walls(nw, wp1, wp2, wvel, wdisp, dt)
        par[P_DT] = dt
        par[P_TIME] += dt
        ipar[I_STEP] += 1
    if nsteps > 0:
        vt[0], vt[1] = merge_top_two(nchunk, tmp)
        vt[2] = 1.0
    return nsteps, 0
