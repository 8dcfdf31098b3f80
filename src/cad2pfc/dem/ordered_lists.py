"""Lists and sums of the ordered engine (:mod:`cad2pfc.dem.ordered`): the cell order of the
sorted copy, its Verlet lists (built in the serial kernel's partner order, moved between the
canonical and the sorted rows, indexed by incoming contact) and the passes that add each
contact's stored force to its balls and walls in the serial kernel's order.  The conventions and
why the bits are the serial kernel's: :mod:`cad2pfc.dem.ordered`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cad2pfc.dem.grid import _grid, _wall_cells, list_rows
from cad2pfc.dem.kernels import (
    I_CUR,
    I_NBB,
    I_NBW,
    I_NREBUILD,
    I_REBUILD,
    P_SKIN,
)


@njit(cache=True)
def cell_order(n, pos, rad, skin):
    """Ball indices sorted by neighbour-list cell (rows of cells), stable within a cell."""
    return _grid(n, pos, rad, skin)[6]


@njit(cache=True)
def prepare_keyed(n, pos, rad, skin, nw, wp1, wp2, inv):
    """:func:`grid.prepare` on sorted rows: the same cells, each cell's balls in canonical order
    (``inv[c]`` = sorted row of canonical ball ``c``)."""
    lox, loy, h, nx, ny, start, order, cell = _grid(n, pos, rad, skin)
    fill = start[:-1].copy()
    for t in range(n):
        s = inv[t]
        c = cell[s]
        order[fill[c]] = s
        fill[c] += 1
    rmax = 0.0
    for i in range(n):
        if rad[i] > rmax:
            rmax = rad[i]
    ncell = nx * ny
    reach = 0.7072 * h + rmax + skin
    cw_start = np.zeros(ncell + 1, np.int64)
    cw = np.empty(0, np.int64)
    _wall_cells(nw, wp1, wp2, lox, loy, h, nx, ny, reach, cw_start, cw, False)
    for c in range(ncell):
        cw_start[c + 1] += cw_start[c]
    cw = np.empty(cw_start[ncell], np.int64)
    _wall_cells(nw, wp1, wp2, lox, loy, h, nx, ny, reach, cw_start, cw, True)
    return nx, ny, start, order, cell, cw_start, cw


@njit(cache=True)
def move_lists(n, rowmap, colmap, cur, sst, sj, sfs, sfn, sft, sov, dst, dj, dfs, dfn, dft, dov):
    """Copy one CSR list (buffer ``cur``) so that destination row r is source row
    ``rowmap[r]``, partners mapped through ``colmap`` (none: ball-wall lists)."""
    m = 0
    for r in range(n):
        a = rowmap[r]
        dst[cur, r] = m
        for p in range(sst[cur, a], sst[cur, a + 1]):
            q = sj[cur, p]
            dj[cur, m] = colmap[q] if colmap.shape[0] > 0 else q
            dfs[cur, m] = sfs[cur, p]
            dfn[m] = sfn[p]
            dft[m] = sft[p]
            dov[m] = sov[p]
            m += 1
    dst[cur, n] = m


@njit(cache=True)
def index_lists(n, inv, cur, bb_start, bb_j, bw_start, in_start, in_p, bw_seq):
    """Per ball, its incoming ball-ball entries in canonical order of the row owner
    (``in_start``/``in_p``, CSR); all ball-wall entries in canonical row order (``bw_seq``)."""
    for i in range(n + 1):
        in_start[i] = 0
    for p in range(bb_start[cur, n]):
        in_start[bb_j[cur, p] + 1] += 1
    for i in range(n):
        in_start[i + 1] += in_start[i]
    fill = in_start[:n].copy()
    m = 0
    for t in range(n):
        s = inv[t]
        for p in range(bb_start[cur, s], bb_start[cur, s + 1]):
            j = bb_j[cur, p]
            in_p[fill[j]] = p
            fill[j] += 1
        for p in range(bw_start[cur, s], bw_start[cur, s + 1]):
            bw_seq[m] = p
            m += 1


@njit(cache=True, parallel=True)
def rebuild_sorted(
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
):
    """:func:`kernels.rebuild` on sorted rows (chunks as :func:`parallel.rebuild_par`): the
    serial lists, rows and partners in sorted indices; False when a buffer is too small."""
    cur = ipar[I_CUR]
    new = 1 - cur
    skin = par[P_SKIN]
    nx, ny, start, order, cell, cw_start, cw = prepare_keyed(n, pos, rad, skin, nw, wp1, wp2, inv)
    if nchunk == 1:
        m, m2 = list_rows(
            0,
            n,
            key,
            pos,
            rad,
            skin,
            wp1,
            wp2,
            nx,
            ny,
            start,
            order,
            cell,
            cw_start,
            cw,
            bb_start,
            bb_j,
            bb_fs,
            bw_start,
            bw_k,
            bw_fs,
            cur,
            bb_start[new],
            bb_j[new],
            bb_fs[new],
            bw_start[new],
            bw_k[new],
            bw_fs[new],
        )
        ipar[I_NBB] = m
        ipar[I_NBW] = m2
        if m > bb_j.shape[1] or m2 > bw_k.shape[1]:
            ipar[I_REBUILD] = 1
            return False
        bb_start[new, n] = m
        bw_start[new, n] = m2
    else:
        counts = np.zeros((nchunk, 2), np.int64)
        for c in prange(nchunk):
            m, m2 = list_rows(
                bounds[c],
                bounds[c + 1],
                key,
                pos,
                rad,
                skin,
                wp1,
                wp2,
                nx,
                ny,
                start,
                order,
                cell,
                cw_start,
                cw,
                bb_start,
                bb_j,
                bb_fs,
                bw_start,
                bw_k,
                bw_fs,
                cur,
                bb_start[new],
                tj[c],
                tfs[c],
                bw_start[new],
                tk[c],
                twfs[c],
            )
            counts[c, 0] = m
            counts[c, 1] = m2
        offs = np.zeros((nchunk + 1, 2), np.int64)
        fits = True
        for c in range(nchunk):
            offs[c + 1, 0] = offs[c, 0] + counts[c, 0]
            offs[c + 1, 1] = offs[c, 1] + counts[c, 1]
            if counts[c, 0] > tj.shape[1] or counts[c, 1] > tk.shape[1]:
                fits = False
        ipar[I_NBB] = offs[nchunk, 0]
        ipar[I_NBW] = offs[nchunk, 1]
        if not fits or offs[nchunk, 0] > bb_j.shape[1] or offs[nchunk, 1] > bw_k.shape[1]:
            ipar[I_REBUILD] = 1
            return False
        for c in prange(nchunk):
            o = offs[c, 0]
            ow = offs[c, 1]
            for i in range(bounds[c], bounds[c + 1]):
                bb_start[new, i] += o
                bw_start[new, i] += ow
            for q in range(counts[c, 0]):
                bb_j[new, o + q] = tj[c, q]
                bb_fs[new, o + q] = tfs[c, q]
            for q in range(counts[c, 1]):
                bw_k[new, ow + q] = tk[c, q]
                bw_fs[new, ow + q] = twfs[c, q]
        bb_start[new, n] = offs[nchunk, 0]
        bw_start[new, n] = offs[nchunk, 1]
    for i in range(n):
        refp[i, 0] = pos[i, 0]
        refp[i, 1] = pos[i, 1]
        refr[i] = rad[i]
    for k in range(nw):
        wref1[k, 0] = wp1[k, 0]
        wref1[k, 1] = wp1[k, 1]
        wref2[k, 0] = wp2[k, 0]
        wref2[k, 1] = wp2[k, 1]
    index_lists(n, inv, new, bb_start, bb_j, bw_start, in_start, in_p, bw_seq)
    ipar[I_CUR] = new
    ipar[I_REBUILD] = 0
    ipar[I_NREBUILD] += 1
    return True


@njit(cache=True)
def gather_rows(i0, i1, in_start, in_p, out, act, own, cforce, cmom, ksum):
    """Contact sums of balls i0..i1-1 in the serial kernel's order (module docstring)."""
    for i in range(i0, i1):
        fx = 0.0
        fy = 0.0
        mz = 0.0
        kk = 0.0
        for q in range(in_start[i], in_start[i + 1]):
            p = in_p[q]
            if act[p]:
                fx += out[p, 0]
                fy += out[p, 1]
                mz -= out[p, 2]
                kk += out[p, 3]
        fx += own[i, 0]
        fy += own[i, 1]
        mz += own[i, 2]
        kk += own[i, 3]
        cforce[i, 0] = fx
        cforce[i, 1] = fy
        cmom[i] = mz
        ksum[i] = kk


@njit(cache=True)
def wall_sums(n, nw, cur, bw_start, bw_k, bw_seq, wout, wact, wforce, wnc, wknsum):
    """Force, active contacts and k_n sum per wall, over the entries in canonical row order."""
    for k in range(nw):
        wforce[k, 0] = 0.0
        wforce[k, 1] = 0.0
        wnc[k] = 0
        wknsum[k] = 0.0
    for q in range(bw_start[cur, n]):
        p = bw_seq[q]
        if wact[p]:
            k = bw_k[cur, p]
            wforce[k, 0] += wout[p, 0]
            wforce[k, 1] += wout[p, 1]
            wnc[k] += 1
            wknsum[k] += wout[p, 2]
