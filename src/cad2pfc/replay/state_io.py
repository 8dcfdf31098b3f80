"""Confined file paths for untrusted scripts, and the replay's own save/restore format.

Paths
-----
``call``, ``save`` and ``restore`` names are resolved relative to a base folder (the script's
folder, or the output folder). Absolute paths, drive letters and any path whose resolved location is
outside the base (``../x``, symlinks out) are refused with a ReplayError. Backslashes count as
separators.

State format
------------
``save NAME`` writes a NumPy ``.npz`` archive (``allow_pickle`` never used) holding the ball and
wall arrays of the engine, the model settings (gravity, timestep mode), time/step, and the replay's
own bookkeeping (groups, wall facets, names) as a JSON string. The file is named after the name
the script gave plus ``.replay.npz`` (``save grav.sav`` writes ``grav.sav.replay.npz``): it is not
a PFC save file and must not look like one. The engine's contact lists are stored with their
shear histories and last forces; the global FISH state (functions and variables) travels in the
JSON book (see :mod:`cad2pfc.replay.commands.saves` for what a save holds and its evidence).
"""

from __future__ import annotations

import io
import json
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from cad2pfc.errors import Cad2PfcError, ReplayError
from cad2pfc.outputs import read_regular, write_bytes
from cad2pfc.replay.script.reader import SourceLine

MAX_STATE_BYTES = 512 * 1024 * 1024  # refuse to write a state file larger than this


def _relative_parts(name: str) -> tuple[str, ...]:
    raw = name.strip().strip("'\"").replace("\\", "/")
    return tuple(p for p in PurePosixPath(raw).parts if p not in ("", "."))


def write_state(out_dir: Path, name: str, data: bytes, where: SourceLine) -> Path:
    """Write a ``save`` file into ``out_dir`` (contained: see :mod:`cad2pfc.outputs`; no link
    is followed, neither at the name nor at its temporary file)."""
    resolve_inside(out_dir, name, where, "save")  # the located message for ../, /abs, links
    try:
        return write_bytes(Path(out_dir).joinpath(*_relative_parts(name)), data, root=out_dir)
    except Cad2PfcError as exc:
        raise ReplayError(f"save: {exc}", where=where.at()) from None


def read_state_file(path: Path, where: SourceLine) -> bytes:
    """The bytes of a ``restore`` file: a regular file (no FIFO/device) of at most
    :data:`MAX_STATE_BYTES`."""
    try:
        return read_regular(path, limit=MAX_STATE_BYTES, what="saved state")
    except Cad2PfcError as exc:
        raise ReplayError(f"restore: {exc}", where=where.at()) from None


def resolve_inside(base: Path, name: str, where: SourceLine, what: str) -> Path:
    """``base / name`` if it stays inside ``base``; else ReplayError naming the line."""
    raw = name.strip().strip("'\"").replace("\\", "/")
    if not raw:
        raise ReplayError(f"{what}: empty file name", where=where.at())
    pure = PurePosixPath(raw)
    if pure.is_absolute() or (len(raw) > 1 and raw[1] == ":") or raw.startswith("~"):
        raise ReplayError(
            f"{what}: absolute path '{name}' is not allowed (paths are relative to {base})",
            where=where.at(),
        )
    root = base.resolve()
    target = (root / Path(*pure.parts)).resolve()
    try:
        target.relative_to(root)
    except ValueError:
        raise ReplayError(
            f"{what}: path '{name}' leaves the folder {root}", where=where.at()
        ) from None
    return target


_BALL_FIELDS = (
    "ball_id",
    "pos",
    "vel",
    "spin",
    "radius",
    "density",
    "kn",
    "ks",
    "fric",
    "damp",
    "color",
    "fix",
    "disp",
)
_WALL_FIELDS = (
    "wall_id",
    "wall_p1",
    "wall_p2",
    "wall_vel",
    "wall_kn",
    "wall_ks",
    "wall_fric",
    "wall_disp",
)


def dump_state(world: Any, book: dict[str, Any]) -> bytes:
    """Serialise the engine state and the replay bookkeeping ``book`` (JSON-able) to npz bytes."""
    n, nw = world.n_balls, len(world.wall_id)
    arrays: dict[str, np.ndarray] = {}
    for f in _BALL_FIELDS:
        if hasattr(world, f):
            arrays["b_" + f] = np.asarray(getattr(world, f))[:n].copy()
    for f in _WALL_FIELDS:
        if hasattr(world, f):
            arrays["w_" + f] = np.asarray(getattr(world, f))[:nw].copy()
    arrays["w_one_sided"] = np.asarray(book.get("one_sided", [True] * nw), dtype=bool)
    arrays["gravity"] = np.asarray(world.gravity, dtype=float)
    arrays["clock"] = np.array([float(world.time), float(world.step_count)])
    if hasattr(world, "_l"):  # the contacts with their shear histories (PFC saves contacts)
        from cad2pfc.dem.storage import contact_lists

        arrays.update({"l_" + k: v for k, v in contact_lists(world).items()})
    arrays["book"] = np.frombuffer(json.dumps(book, sort_keys=True).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle
    data = buf.getvalue()
    if len(data) > MAX_STATE_BYTES:
        raise ReplayError(f"state is {len(data)} bytes, more than the limit {MAX_STATE_BYTES}")
    return data


def load_state(data: bytes, where: SourceLine) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and bookkeeping from :func:`dump_state` bytes."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        book = json.loads(bytes(arrays.pop("book")).decode())
    except Exception as exc:  # noqa: BLE001 - any damage in the file is one message
        raise ReplayError(
            f"restore: not a cad2pfc replay state file ({exc})", where=where.at()
        ) from None
    return arrays, book


def find_file(root: Path, target: Path) -> Path | None:
    """``target`` (inside ``root``, from :func:`resolve_inside`) if it is a file, else the one file
    whose path below ``root`` matches it ignoring case (scripts written on Windows name
    ``fishcall.FIS`` as ``fishcall.fis``); None if there is none or more than one."""
    if target.is_file():
        return target
    root = root.resolve()
    try:
        parts = target.relative_to(root).parts
    except ValueError:
        return None
    here = root
    for k, part in enumerate(parts):
        exact = here / part
        if exact.exists():
            here = exact
            continue
        try:
            hits = [p for p in here.iterdir() if p.name.lower() == part.lower()]
        except OSError:
            return None
        if len(hits) != 1:
            return None
        here = hits[0]
        if k < len(parts) - 1 and not here.is_dir():
            return None
    found = here.resolve()
    try:
        found.relative_to(root)  # a link matched by name must not lead out of the folder
    except ValueError:
        return None
    return found if found.is_file() else None
