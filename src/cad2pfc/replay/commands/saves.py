"""``save`` / ``restore`` (classic) and ``model save`` / ``model restore`` (PFC 6/7): the whole
model state in one file.

What a save holds (the engine arrays via :mod:`cad2pfc.replay.state_io`, the rest in its JSON
"book"): balls and walls with every engine field, groups and group slots, ``ball.extra`` /
``wall.extra`` values, wall names, groups and sidedness, the model domain, contact model table,
default damping, timestep mode, random-number state, ``fish callback`` / ``set fishcall``
registrations, contact bonds (:mod:`.bonds`) and the global FISH state —
functions (their source lines, compiled again on restore) and variables. Evidence (Itasca,
``model restore``, docs.itascacg.com/itasca920/common/kernel/doc/manual/model/commands/
cmd_model.restore.html): "Unless the skip keyword is used, all model state information (including
any defined FISH functions/variables, histories, tables, or model components) is lost and
replaced by the information contained in the file". As PFC does for ``model new`` given while a
FISH function runs, a restore run from inside FISH keeps the current FISH data.

FISH values are stored tagged (pointers, vectors, arrays, maps); a value of a kind that cannot be
stored stops the save with a located message rather than being dropped. The engine's contact
lists are stored with their shear histories and last forces, so ``contact`` FISH loops and
``wall.contactmap`` see the saved contacts right after a restore (PFC's save holds the model's
contacts; jiangnan030-del/pfc-codex-skills@743a111 .../biaxial/3jiaojiaojie.dat restores a
servoed sample and its first servo call sums ``contact.prop(ct,"kn")`` over the wall contacts).
Not stored: histories and the output.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from cad2pfc.errors import ReplayError
from cad2pfc.replay.commands.bonds import book as bond_book
from cad2pfc.replay.commands.bonds import restore as bond_restore
from cad2pfc.replay.commands.cmat import book as cmat_book
from cad2pfc.replay.commands.cmat import restore as cmat_restore
from cad2pfc.replay.commands.ranges import Element, Range
from cad2pfc.replay.fish.builtins import FishArray, FishMap, FishVector
from cad2pfc.replay.fish.lexer import SourceLine
from cad2pfc.replay.host.contacts import Pointer
from cad2pfc.replay.state_io import (
    dump_state,
    find_file,
    load_state,
    read_state_file,
    resolve_inside,
    write_state,
)

if TYPE_CHECKING:  # pragma: no cover
    from cad2pfc.replay.run import Replayer


def _fail(rp: Replayer, msg: str) -> ReplayError:
    return ReplayError(f"{msg}", where=rp.where.at())


# --- FISH values <-> JSON -------------------------------------------------------------------------
def encode_value(v: Any, what: str) -> Any:
    """A FISH value as JSON; ValueError names ``what`` for a kind that cannot be stored."""
    c = v.__class__
    if v is None or c in (bool, int, str):
        return v
    if c is float:
        return {"f": repr(v)}  # round-trip exact, also inf/nan
    if c is FishVector:
        return {"vec": [repr(x) for x in v]}
    if c is Pointer:
        key = v.key
        return {"ptr": [v.kind, list(key) if isinstance(key, tuple) else key]}
    if c is FishArray:
        return {
            "array": v.name,
            "dims": list(v.dims),
            "data": [encode_value(x, what) for x in v.data],
        }
    if c is FishMap:
        return {"map": [[encode_value(k, what), encode_value(x, what)] for k, x in v.items()]}
    raise ValueError(f"{what} holds a {c.__name__} value, which a save cannot store")


def decode_value(d: Any, rp: Replayer) -> Any:
    if not isinstance(d, dict):
        return d
    if "f" in d:
        return float(d["f"])
    if "vec" in d:
        return FishVector(*(float(x) for x in d["vec"]))
    if "ptr" in d:
        kind, key = d["ptr"]
        return Pointer(kind, tuple(key) if isinstance(key, list) else key)
    if "array" in d:
        rt = rp.fish
        arr = FishArray(
            d["array"], tuple(int(x) for x in d["dims"]), rt.limits.max_array_size, rt.pool
        )
        arr.data[:] = [decode_value(x, rp) for x in d["data"]]
        return arr
    if "map" in d:
        m = FishMap(rp.fish.pool)
        for k, x in d["map"]:
            m[decode_value(k, rp)] = decode_value(x, rp)
        return m
    raise ReplayError("restore: damaged FISH value in the state file", where=rp.where.at())


def _extras(rp: Replayer, table: dict[tuple[int, int], Any], kind: str) -> list[list[Any]]:
    try:
        return [
            [k[0], k[1], encode_value(v, f"{kind}.extra({k[0]}, {k[1]})")]
            for k, v in sorted(table.items())
        ]
    except ValueError as exc:
        raise _fail(rp, f"save: {exc}") from None


def _fish_book(rp: Replayer) -> dict[str, Any]:
    defs, values = rp.fish.export_state()
    try:
        enc = {n: encode_value(v, f"FISH variable '{n}'") for n, v in sorted(values.items())}
    except ValueError as exc:
        raise _fail(rp, f"save: {exc}") from None
    return {
        "functions": [[[sl.file, sl.line, sl.text] for sl in lines] for lines in defs],
        "values": enc,
    }


def _book(rp: Replayer) -> dict[str, Any]:
    return {
        "dialect": rp.dialect.name,
        "mass_mode": rp.mass_mode,
        "timestep": list(rp.timestep),
        "safety": rp.safety,
        "groups": {str(k): v for k, v in rp.groups.items()},
        "group_slots": rp.group_slots,
        "ball_extra": _extras(rp, rp.ball_extra, "ball"),
        "wall_order": rp.wall_order,
        "wall_facets": {str(k): v for k, v in rp.wall_facets.items()},
        "wall_names": {str(k): v for k, v in rp.wall_names.items()},
        "wall_groups": {str(k): v for k, v in rp.wall_groups.items()},
        "wall_extra": _extras(rp, rp.wall_extra, "wall"),
        "wall_one_sided": {str(k): v for k, v in rp.wall_one_sided.items()},
        "initial_walls": {
            str(k): [list(map(float, p)), list(map(float, q))]
            for k, (p, q) in rp.initial_walls.items()
        },
        "domain": rp.domain,
        "domain_condition": rp.domain_condition,
        "cmat": rp.cmat,
        "cmat_rules": None if rp.dialect.contact_mode == "classic" else cmat_book(rp),
        "default_damp": rp.default_damp,
        "next_facet": rp.next_facet,
        "one_sided": [bool(x) for x in rp.world.wall_one_sided],
        "bonds": bond_book(rp),  # contact bonds (commands/bonds.py)
        "fish": _fish_book(rp),
        "callbacks": [[f, int(n)] for f, n in rp.callbacks],
        "named_ranges": {  # commands/ranges.py: name -> [elements, union]
            k: [[[e.kind, list(e.values), e.negate] for e in r.elements], r.union]
            for k, r in rp.named_ranges.items()
        },
        "seed": rp.seed,
        "rng": rp.rng.bit_generator.state,
    }


def _with_suffix(rp: Replayer, name: str) -> str:
    """PFC adds its save extension when the name has none (.sav classic, .p2sav PFC 6/7)."""
    name = name.strip()
    if "." not in name.replace("\\", "/").rsplit("/", 1)[-1]:
        name += rp.dialect.save_suffix
    return name


def replay_file(name: str) -> str:
    """The file the replay writes for ``save NAME``: ``NAME.replay.npz``. It is the replay's own
    format, not a PFC save file, so it must not take the name PFC gives its save (a user would
    try to ``restore`` it in PFC)."""
    return name.strip() + REPLAY_SUFFIX


REPLAY_SUFFIX = ".replay.npz"


def save(rp: Replayer, name: str) -> None:
    name = _with_suffix(rp, name)
    data = dump_state(rp.world, _book(rp))
    key = name.strip().lower()
    if key not in rp.saves and len(rp.saves) >= rp.options.max_saves:
        raise _fail(rp, f"save: more than {rp.options.max_saves} different save files")
    rp.saves[key] = data
    if rp.options.out_dir is not None:
        write_state(rp.options.out_dir, replay_file(name), data, rp.where)


def restore(rp: Replayer, name: str) -> None:
    name = _with_suffix(rp, name)
    key = name.strip().lower()
    data = rp.saves.get(key)
    if data is None:
        for base in [rp.options.out_dir, rp.root]:
            if base is None:
                continue
            path = find_file(base, resolve_inside(base, replay_file(name), rp.where, "restore"))
            if path is not None:
                data = read_state_file(path, rp.where)
                break
    if data is None:
        raise _fail(
            rp,
            f"restore: no saved state '{name}' (saved in this run, in the output folder or "
            "beside the script)",
        )
    arrays, book = load_state(data, rp.where)
    from cad2pfc.dem import World

    rp.reset_model()
    rp.mass_mode = book["mass_mode"]
    rp.timestep = (book["timestep"][0], book["timestep"][1])
    rp.safety = float(book["safety"])
    w = World(mass_mode=rp.mass_mode, contact_mode=rp.dialect.contact_mode)
    w.threads = max(1, int(rp.options.threads))
    rp.cmat = book["cmat"]
    if rp.dialect.contact_mode == "cmat":
        w.cmat = rp.cmat
    g = arrays["gravity"]
    rp.gravity = (float(g[0]), float(g[1]))
    w.gravity = g
    ids = arrays.get("b_ball_id", np.zeros(0, np.int64))
    if len(ids):
        pos, rad = arrays["b_pos"], arrays["b_radius"]
        w.add_balls(
            ids,
            pos[:, 0],
            pos[:, 1],
            rad,
            density=arrays["b_density"],
            kn=arrays["b_kn"],
            ks=arrays["b_ks"],
            fric=arrays["b_fric"],
            damp=arrays["b_damp"],
        )
        for f in ("vel", "spin", "color", "fix", "disp"):
            if "b_" + f in arrays:
                getattr(w, f)[:] = arrays["b_" + f]
    wid = arrays.get("w_wall_id", np.zeros(0, np.int64))
    one = arrays["w_one_sided"]
    for k in range(len(wid)):
        p1, p2 = arrays["w_wall_p1"][k], arrays["w_wall_p2"][k]
        w.add_wall(
            int(wid[k]),
            p1[0],
            p1[1],
            p2[0],
            p2[1],
            kn=float(arrays["w_wall_kn"][k]),
            ks=float(arrays["w_wall_ks"][k]),
            fric=float(arrays["w_wall_fric"][k]),
            one_sided=bool(one[k]),
        )
        w.wall_vel[k] = arrays["w_wall_vel"][k]
        w.wall_disp[k] = arrays["w_wall_disp"][k]
    w.time, w.step_count = float(arrays["clock"][0]), int(arrays["clock"][1])
    lists = {k[2:]: v for k, v in arrays.items() if k.startswith("l_")}
    if lists:  # states saved before contacts were stored rebuild them on the next cycle
        from cad2pfc.dem.storage import install_contact_lists

        install_contact_lists(w, lists)
    rp._world = w
    rp.apply_timestep()
    bond_restore(rp, book.get("bonds"))  # contact bonds (commands/bonds.py)
    if rp.dialect.contact_mode != "classic":
        cmat_restore(rp, book.get("cmat_rules"))  # contact model assignment (commands/cmat.py)
    rp.groups = {int(k): v for k, v in book["groups"].items()}
    rp.group_slots = list(book["group_slots"])
    rp.ball_extra = {
        (int(b), int(s)): decode_value(v, rp) for b, s, v in book.get("ball_extra", [])
    }
    rp.wall_order = [int(x) for x in book["wall_order"]]
    rp.wall_facets = {int(k): [int(f) for f in v] for k, v in book["wall_facets"].items()}
    rp.wall_names = {int(k): v for k, v in book["wall_names"].items()}
    rp.wall_groups = {int(k): v for k, v in book.get("wall_groups", {}).items()}
    rp.wall_extra = {
        (int(b), int(s)): decode_value(v, rp) for b, s, v in book.get("wall_extra", [])
    }
    rp.wall_one_sided = {int(k): bool(v) for k, v in book["wall_one_sided"].items()}
    rp.initial_walls = {
        int(k): (np.array(v[0]), np.array(v[1])) for k, v in book["initial_walls"].items()
    }
    rp.domain = tuple(book["domain"]) if book["domain"] else None
    rp.domain_condition = book["domain_condition"]
    rp.default_damp = float(book["default_damp"])
    rp.next_facet = int(book["next_facet"])
    rp.callbacks = [(str(f), int(n)) for f, n in book.get("callbacks", [])]
    rp.named_ranges = {
        k: Range(tuple(Element(e[0], tuple(e[1]), bool(e[2])) for e in els), bool(un))
        for k, (els, un) in book.get("named_ranges", {}).items()
    }
    rp.seed = book.get("seed", rp.seed)
    if "rng" in book:
        rp.rng.bit_generator.state = book["rng"]
    fish = book.get("fish")
    if fish is not None and rp.fish.depth == 0:
        defs = [
            [SourceLine(str(f), int(n), str(t)) for f, n, t in lines] for lines in fish["functions"]
        ]
        values = {n: decode_value(v, rp) for n, v in fish["values"].items()}
        rp.fish.import_state(defs, values)
    rp.changed()
