"""Read a LAMMPS run of an ``in.<stem>`` deck back into the inputs of the validation report.

The deck (:mod:`cad2pfc.lammps`) writes, beside itself: ``<stem>.final.dump`` (every atom at the
final state: id type radius x y vx vy omegaz, the undamped unbalanced force of the balls, the
force fx fy on the wall particles), ``<stem>.contacts.dump`` (every neighbour pair: atom ids,
distance, normal force, tangential force on the first atom), ``<stem>.trace.txt`` (unbalanced
ratio and every wall's stress each gain interval), ``<stem>.release.dump`` (ball centres after the
release test) and ``<stem>.release.txt`` (kinetic energies and the largest displacement during
it).  :func:`read_run` turns them into a :class:`LammpsRun` carrying the same
:class:`~cad2pfc.model_info.Snapshot` and :class:`~cad2pfc.release.ReleaseResult` the replay
path builds, so :func:`cad2pfc.validate.validate_result` writes the same report.

Conventions: positions local (drawing minus ``origin``); a ball's contacts with the particles of
one wall are merged into one ball-wall contact (force = their sum, normal along the summed normal
force, overlap = the largest), as the replay has one contact per ball and wall segment; the
contact force is the force by body i on body j (``F_n n + F_s``, the engine's convention); the
wall's current segment is its drawn extended segment ``q1 -> q2`` moved by the mean displacement
of its particles; masses ``rho pi r^2`` with the material densities.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import shapely

from cad2pfc.errors import ScriptError
from cad2pfc.lammps import WALL_CONTACTS, deck_filenames, material_names
from cad2pfc.report.model_info import ModelInfo, Snapshot
from cad2pfc.report.release import CAUSES, ON_OUTLINE, ReleaseResult


def is_lammps_deck(script: Path) -> bool:
    """A deck written by the lammps dialect: ``in.<stem>`` with ``<stem>.data`` beside it."""
    p = Path(script)
    return p.name.startswith("in.") and (p.parent / f"{p.name[3:]}.data").is_file()


def run_lammps(
    deck: Path,
    ranks: int = 1,
    lmp: str | None = None,
    timeout: float | None = None,
    stall: float | None = None,
) -> float:
    """Run ``deck`` with LAMMPS in its folder (``mpirun -np ranks`` when ranks > 1); seconds.

    ``timeout``: wall seconds for the whole run (then ``subprocess.TimeoutExpired``);
    ``stall``: seconds without the log growing (the deck flushes it at the end of every run
    command, at most a few hundred cycles apart), then :class:`ScriptError` naming the last
    step logged: a run stuck in an MPI collective (one rank stopped on an error the others
    never reach) spins without output, where a slow run on a loaded machine still logs. Both
    stop mpirun and every rank."""
    import time

    exe = lmp or os.environ.get("LMP", "lmp")
    if shutil.which(exe) is None:
        raise ScriptError(
            f"{deck}: LAMMPS ('{exe}') is not on PATH; run "
            f"'mpirun -np K lmp -in {Path(deck).name}' where LAMMPS is installed"
        )
    names = deck_filenames(Path(deck).name[3:])
    cmd = [exe, "-in", Path(deck).name, "-log", names["log"], "-screen", "none", "-nocite"]
    if ranks > 1:
        # OpenMPI (Debian's lammps): ranks not pinned and yielding while they wait, so on a
        # workstation shared with other work a descheduled rank does not stall the others
        # (measured at 10,178 balls, load average 16-18 on 2 cores: pinned and busy-polling,
        # 2 ranks did not finish the first 100 steps in 85 s; with these two, 100 steps in 20 s)
        mpi = ["mpirun", "--allow-run-as-root", "--oversubscribe", "--bind-to", "none"]
        cmd = [*mpi, "--mca", "mpi_yield_when_idle", "1", "-np", str(ranks), *cmd]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    # its own process group, so a timeout or Ctrl-C stops mpirun and every rank it started;
    # stderr to a file (a pipe nobody reads while LAMMPS runs could fill and block it)
    log = Path(deck).parent / names["log"]
    with tempfile.TemporaryFile("w+") as err_file:
        p = subprocess.Popen(
            cmd,
            cwd=Path(deck).parent,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err_file,
            text=True,
            start_new_session=True,
        )
        try:
            why = _watch(p, log, t0, timeout, stall)
        except BaseException:  # KeyboardInterrupt
            why = "interrupted"
            raise
        finally:
            if why:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait()
        err_file.seek(0)
        stderr = err_file.read()
    if why.startswith("timeout"):
        raise subprocess.TimeoutExpired(cmd, timeout or 0.0)
    if why:
        steps = re.findall(r"^\s+(\d+)\s+\d+\s", log.read_text(errors="replace"), re.M)
        raise ScriptError(
            f"{deck}: LAMMPS on {ranks} rank(s) stopped by cad2pfc: {why}; last logged step "
            f"{steps[-1] if steps else 'none'} ({names['log']})"
        )
    if p.returncode != 0:
        tail = log.read_text(errors="replace")[-600:] if log.is_file() else stderr[-600:]
        err = [ln for ln in tail.splitlines() if ln.startswith("ERROR")]
        raise ScriptError(
            f"{deck}: LAMMPS failed (exit {p.returncode}): "
            f"{err[-1] if err else tail.strip()[-300:]}"
        )
    return time.perf_counter() - t0


def _watch(
    p: subprocess.Popen[str], log: Path, t0: float, timeout: float | None, stall: float | None
) -> str:
    """Wait for ``p``; '' when it ended, else why it was given up (timeout or stalled log)."""
    import time

    size, seen = -1, time.perf_counter()
    while p.poll() is None:
        try:
            p.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass
        now = time.perf_counter()
        grown = log.stat().st_size if log.is_file() else -1
        if grown != size:
            size, seen = grown, now
        if timeout is not None and now - t0 > timeout:
            return "timeout"
        if stall is not None and now - seen > stall:
            return f"no output for {stall:g} s (stalled)"
    return ""


def _dump(path: Path) -> tuple[int, list[str], np.ndarray]:
    """(timestep, column names, rows) of a one-frame LAMMPS text dump (atom or local)."""
    if not path.is_file():
        raise ScriptError(f"{path}: LAMMPS output missing (run the deck first)")
    lines = path.read_text().splitlines()
    step = int(lines[lines.index("ITEM: TIMESTEP") + 1])
    k = next(i for i, ln in enumerate(lines) if ln.startswith(("ITEM: ATOMS", "ITEM: ENTRIES")))
    cols = lines[k].split()[2:]
    rows = [ln.split() for ln in lines[k + 1 :] if ln.strip()]
    arr = np.array(rows, float).reshape(len(rows), len(cols))
    return step, cols, arr


def _table(path: Path) -> np.ndarray:
    """Rows of a ``fix ave/time`` file (comment lines start with '#')."""
    if not path.is_file():
        raise ScriptError(f"{path}: LAMMPS output missing (run the deck first)")
    rows = [
        ln.split() for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")
    ]
    return np.array(rows, float) if rows else np.zeros((0, 1))


@dataclass(frozen=True)
class LammpsRun:
    """What :func:`cad2pfc.validate.validate_result` needs from a run (replay-result shaped)."""

    script: str
    dialect: str
    cycles: int
    stop_reason: str
    elapsed: float
    initial_walls: dict[int, tuple[np.ndarray, np.ndarray]]
    trace: dict[str, np.ndarray]
    histories: dict[str, Any]
    warnings: tuple[str, ...]
    measured: Any  # (Snapshot, ReleaseResult | None)


class _Stiffness(Protocol):
    """What the reader needs of a ball type (ContactSettings or Material)."""

    @property
    def density(self) -> float: ...
    @property
    def kn(self) -> float: ...
    @property
    def ks(self) -> float: ...


def _kinds(model: ModelInfo) -> tuple[list[str], dict[int, _Stiffness]]:
    s = model.settings
    names = material_names([m for m, _ in model.zones], s.zones.default_material)
    props: dict[int, _Stiffness] = {1: s.contact}
    for k, n in enumerate(names):
        props[k + 2] = s.material(n)
    return names, props


def _series(a: float, b: float) -> float:
    return a * b / (a + b) if a + b > 0 else 0.0


def read_run(deck: Path, model: ModelInfo, elapsed: float = 0.0) -> LammpsRun:
    """Read the dumps of a finished run of ``deck`` (see the module docstring)."""
    deck = Path(deck)
    folder, names = deck.parent, deck_filenames(deck.name[3:])
    st = model.settings
    o = model.origin
    mats, props = _kinds(model)
    wall_lo = len(mats) + 2
    step, cols, a = _dump(folder / names["final"])
    col = {c: i for i, c in enumerate(cols)}
    typ = a[:, col["type"]].astype(int)
    isball = typ < wall_lo
    b = a[isball]
    ids = b[:, col["id"]].astype(np.int64)
    pos = b[:, [col["x"], col["y"]]] - o
    rad = b[:, col["radius"]]
    vel = b[:, [col["vx"], col["vy"]]]
    force = b[:, [col["f_c2p_sf[1]"], col["f_c2p_sf[2]"]]]
    btype = typ[isball]
    dens = np.array([props[t].density for t in btype], float)
    mass = dens * np.pi * rad**2
    ke = float(
        0.5 * np.sum(mass * np.sum(vel**2, axis=1))
        + 0.5 * np.sum(0.5 * mass * rad**2 * b[:, col["omegaz"]] ** 2)
    )
    material = tuple(mats[t - 2] if t >= 2 else "genesis" for t in btype)

    # walls: drawn extended segments moved by their particles' mean displacement
    from cad2pfc.plan_json import plan_json_name

    pj = folder / plan_json_name(deck.name)
    plan = json.loads((pj if pj.is_file() else folder / "plan.json").read_text(encoding="utf-8"))
    q = {
        int(w["id"]): (np.asarray(w["q1"], float), np.asarray(w["q2"], float))
        for w in plan["walls"]
    }
    _, dcols, d0 = _data_atoms(folder / names["data"])
    wall_ids = np.array(sorted(q), np.int64)
    w_p1, w_p2, w_f = [], [], []
    wrows = a[~isball]
    for wid in wall_ids:
        t = wall_lo + int(wid) - 1
        now = wrows[wrows[:, col["type"]].astype(int) == t]
        start = d0[d0[:, 1].astype(int) == t]
        shift = (
            now[:, [col["x"], col["y"]]].mean(axis=0) - start[:, [4, 5]].mean(axis=0)
            if len(now)
            else np.zeros(2)
        )
        w_p1.append(q[wid][0] + shift - o)
        w_p2.append(q[wid][1] + shift - o)
        w_f.append(now[:, [col["fx"], col["fy"]]].sum(axis=0) if len(now) else np.zeros(2))

    contacts, strain = _contacts(folder / names["contacts"], a, col, wall_lo, props, st, o)
    ci, cj, cw, fn, cf, cn, cp, co = contacts
    fmag = np.hypot(cf[:, 0], cf[:, 1])
    mean_c = float(fmag[co > 0].mean()) if np.any(co > 0) else 0.0
    fu = np.hypot(force[:, 0], force[:, 1])
    snap = Snapshot(
        ids=ids,
        pos=pos,
        radius=rad,
        vel=vel,
        force=force,
        material=material,
        c_i=ci,
        c_j=cj,
        c_wall=cw,
        c_fn=fn,
        c_force=cf,
        c_normal=cn,
        c_point=cp,
        c_overlap=co,
        wall_ids=wall_ids,
        wall_p1=np.array(w_p1).reshape(-1, 2),
        wall_p2=np.array(w_p2).reshape(-1, 2),
        wall_force=np.array(w_f).reshape(-1, 2),
        mean_unbalanced=float(fu.mean() / mean_c) if mean_c > 0 else 0.0,
        max_unbalanced=float(fu.max() / mean_c) if mean_c > 0 else 0.0,
        kinetic_energy=ke,
    )
    loaded = fn > 0  # contacts per ball before the release (for the escape causes)
    ncont = np.bincount(ci[loaded], minlength=len(rad)) + np.bincount(
        cj[loaded & ~cw], minlength=len(rad)
    )
    release = _release(
        folder, names, model, ids, pos, rad, strain, len(wall_ids), ncont[: len(rad)]
    )
    tr = _table(folder / names["trace"])
    trace = {}
    if tr.shape[0] and tr.shape[1] == len(wall_ids) + 2:
        trace = {"step": tr[:, 0], "mean_unbalanced": tr[:, 1], "wall_stress": tr[:, 2:]}
    init = {int(k): (v[0], v[1]) for k, v in q.items()}
    log = folder / names["log"]
    done = log.is_file() and "\ncad2pfc: done" in log.read_text(errors="replace")
    return LammpsRun(
        script=str(deck),
        dialect="lammps",
        cycles=step,
        stop_reason="completed" if done else "the LAMMPS log lacks 'cad2pfc: done'",
        elapsed=elapsed,
        initial_walls=init,
        trace=trace,
        histories={},
        warnings=(),
        measured=(snap, release),
    )


def _data_atoms(path: Path) -> tuple[int, list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("Atoms"))
    rows = [ln.split() for ln in lines[k + 1 :] if ln.strip()]
    return 0, ["id", "type", "diameter", "density", "x", "y", "z"], np.array(rows, float)


def _contacts(
    path: Path,
    atoms: np.ndarray,
    col: dict[str, int],
    wall_lo: int,
    props: dict[int, _Stiffness],
    st: Any,
    o: np.ndarray,
):
    """Active contacts in Snapshot form (ball-wall merged per wall) and their strain energy."""
    _, _, c = _dump(path)
    index = {int(i): k for k, i in enumerate(atoms[:, col["id"]].astype(int))}
    typ = atoms[:, col["type"]].astype(int)
    xy = atoms[:, [col["x"], col["y"]]]
    r = atoms[:, col["radius"]]
    ball_rows = np.flatnonzero(typ < wall_lo)
    ball_index = {int(k): n for n, k in enumerate(ball_rows)}
    cc = st.contact
    bb: list[tuple[Any, ...]] = []
    bw: dict[tuple[int, int], list[Any]] = {}  # (ball, wall) -> [force, n sum, u, row]
    strain = 0.0
    for row in c:
        i, j = index[int(row[0])], index[int(row[1])]
        d, f_n, fs = row[2], row[3], row[4:6]  # fs: tangential force on atom i
        u = r[i] + r[j] - d
        if u <= 0:
            continue
        n_ij = (xy[j] - xy[i]) / d
        f_on_i = -f_n * n_ij + fs
        ti, tj = typ[i], typ[j]
        wi, wj = ti >= wall_lo, tj >= wall_lo
        ki = props.get(ti) if not wi else None
        kj = props.get(tj) if not wj else None
        if wi or wj:
            ball = j if wi else i
            kb = kj if wi else ki
            if kb is None:
                raise ScriptError(f"{path}: contact of two wall particles (types {ti}, {tj})")
            kn = _series(kb.kn, cc.wall_kn) / WALL_CONTACTS  # per wall particle (lammps.py)
            ks = _series(kb.ks, cc.wall_ks) / WALL_CONTACTS
        elif ki is None or kj is None:
            raise ScriptError(
                f"{path}: contact of atom types {ti}, {tj}: not ball types of the deck"
            )
        else:
            kn, ks = _series(ki.kn, kj.kn), _series(ki.ks, kj.ks)
        strain += f_n**2 / (2 * kn) if kn > 0 else 0.0
        strain += float(fs @ fs) / (2 * ks) if ks > 0 else 0.0
        if wi and wj:
            continue
        if not (wi or wj):
            a_, b_ = (i, j) if ball_index[i] < ball_index[j] else (j, i)
            f_ab = -f_on_i if a_ == i else f_on_i  # force by a_ on b_
            n = (xy[b_] - xy[a_]) / d
            point = xy[a_] + (r[a_] - u / 2) * n
            bb.append((ball_index[a_], ball_index[b_], f_n, f_ab, n, point, u))
        else:
            wall = (ti if wi else tj) - wall_lo
            f_on_ball = f_on_i if ball == i else -f_on_i
            n_bw = (xy[j if ball == i else i] - xy[ball]) / d  # ball -> wall particle
            acc = bw.setdefault((ball_index[ball], wall), [np.zeros(2), np.zeros(2), 0.0, ball])
            acc[0] += -f_on_ball
            acc[1] += f_n * n_bw
            acc[2] = max(acc[2], u)
    rows = []
    for a_, b_, f_n, f, n, p, u in bb:
        rows.append((a_, b_, False, f_n, f, n, p, u))
    for (bi, w), (f, nsum, u, brow) in sorted(bw.items()):
        fnm = float(np.hypot(*nsum))
        n = nsum / fnm if fnm > 0 else np.zeros(2)
        rows.append((bi, w, True, fnm, f, n, xy[brow] + (r[brow] - u / 2) * n, u))
    if not rows:
        z2 = np.zeros((0, 2))
        return (
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            np.zeros(0, bool),
            np.zeros(0),
            z2,
            z2,
            z2,
            np.zeros(0),
        ), strain
    out = (
        np.array([x[0] for x in rows], np.int64),
        np.array([x[1] for x in rows], np.int64),
        np.array([x[2] for x in rows], bool),
        np.array([x[3] for x in rows], float),
        np.array([x[4] for x in rows], float),
        np.array([x[5] for x in rows], float),
        np.array([x[6] for x in rows], float) - o,
        np.array([x[7] for x in rows], float),
    )
    return out, strain


def _release(
    folder: Path,
    names: dict[str, str],
    model: ModelInfo,
    ids: np.ndarray,
    start: np.ndarray,
    rad: np.ndarray,
    strain: float,
    walls: int,
    ncont: np.ndarray,
) -> ReleaseResult:
    _, cols, a = _dump(folder / names["release"])
    col = {c: i for i, c in enumerate(cols)}
    order = {int(i): k for k, i in enumerate(a[:, col["id"]].astype(int))}
    end = np.array([a[order[int(i)], [col["x"], col["y"]]] for i in ids]) - model.origin
    log = _table(folder / names["release_log"])
    poly = model.model()
    shapely.prepare(poly)
    before = ~shapely.contains_xy(poly, start[:, 0], start[:, 1])
    after = ~shapely.contains_xy(poly, end[:, 0], end[:, 1])
    r_mean = float(np.mean(rad))
    disp = np.hypot(*(end - start).T)
    sel = np.flatnonzero(after)  # every escaped ball, with its cause (report.release)
    clear = shapely.distance(poly.boundary, shapely.points(start)) >= ON_OUTLINE * rad
    cause = np.where(before, 0, np.where(~clear, 1, np.where(ncont < 2, 2, 3)))
    why = tuple(CAUSES[int(c)] for c in cause[sel])
    far = 0.0
    if after.any():
        far = float(shapely.distance(poly, shapely.points(end[after])).max()) / r_mean
    ke = log[:, 1] + log[:, 2] if log.shape[0] and log.shape[1] >= 4 else np.zeros(1)
    dmax = float(max(log[:, 3].max() if log.shape[0] and log.shape[1] >= 4 else 0.0, disp.max()))
    return ReleaseResult(
        cycles=int(model.settings.report.release_cycles),
        balls=len(ids),
        escaped=int(after.sum()),
        outside_before=int((after & before).sum()),
        escaped_ids=tuple(int(x) for x in ids[after]),
        escaped_start=tuple((float(x), float(y)) for x, y in start[sel]),
        escaped_end=tuple((float(x), float(y)) for x, y in end[sel]),
        escaped_cause=why,
        causes=tuple((c, why.count(c)) for c in CAUSES),
        max_outside=far,
        max_displacement=dmax / r_mean,
        mean_displacement=float(disp.mean()) / r_mean,
        kinetic_energy_peak=float(ke.max()),
        kinetic_energy_final=float(ke[-1]),
        strain_energy_before=strain,
        walls_removed=walls,
        bonds_removed=0,
    )


def read_lammps_deck(deck: Path, model: ModelInfo, ranks: int = 1) -> LammpsRun:
    """The run of ``deck`` read back; LAMMPS is run first (``ranks`` ranks) when the final dump
    is missing or older than the deck."""
    deck = Path(deck)
    final = deck.parent / deck_filenames(deck.name[3:])["release"]
    elapsed = 0.0
    if not final.is_file() or final.stat().st_mtime < deck.stat().st_mtime:
        elapsed = run_lammps(deck, ranks)
    return read_run(deck, model, elapsed)
