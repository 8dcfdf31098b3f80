"""Run the acceptance family (issue 9, item 6) and print the table.

    python bench/family.py [--slice] [--count K] [--seed S] [--only NAME ...] [-o OUT] [--json F]

Every member is built with its settings file (porosity and radii only, plus the material tables
of its zones; the 10 x 5 m rectangle has none) and verified exactly as ``cad2pfc build --verify``
does. Columns: drawing, dialect, N, one column per report criterion (PASS/FAIL/n/a), overall,
seconds, servo cycles (each servo run the script printed: genesis servo + re-balance).
``--json`` (default ``OUT/family.json``) keeps every measured value. The generator is
``tests/family.py`` (it writes DXF with ezdxf, so it is not part of the package).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_family():
    """``tests/family.py`` under a name that cannot clash with this script."""
    spec = importlib.util.spec_from_file_location("cad2pfc_family", ROOT / "tests" / "family.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


SHORT = {
    "porosity_error": "n_err",
    "zone_porosity_error": "zone_err",
    "homogeneity_cov": "CoV",
    "wall_stress_error": "wall_err",
    "mean_stress_error": "p_err",
    "deviator_ratio": "q/s",
    "overlap_mean": "ovl",
    "overlap_max": "ovl_max",
    "floater_fraction": "float",
    "coordination": "Z",
    "fabric_anisotropy": "fabric",
    "unbalanced_ratio": "unbal",
    "delta": "delta%",
    "release_escapes": "escapes",
}


def table(outcomes) -> list[str]:
    keys = list(dict.fromkeys(k for o in outcomes for k, *_ in o.criteria))
    heads = [SHORT.get(k, k) for k in keys]
    rows = [["drawing", "dialect", "N", *heads, "overall", "s", "servo"]]
    for o in outcomes:
        by = {k: (v, ok) for k, v, _, ok in o.criteria}
        cells = []
        for k in keys:
            if k not in by:
                cells.append("-")
                continue
            v, ok = by[k]
            mark = {True: "", False: "FAIL ", None: "n/a "}[ok]
            cells.append(f"{mark}{v:.3g}" if v is not None else f"{mark}-")
        rows.append(
            [
                o.name,
                o.dialect,
                str(o.n_balls or "-"),
                *cells,
                "PASS" if o.passed else ("ERROR" if o.error else "FAIL"),
                f"{o.seconds:.0f}",
                "+".join(str(c) for c in o.servo_cycles) or "-",
            ]
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    for o in outcomes:
        if o.error:
            lines.append(f"{o.name} ({o.dialect}): {o.error}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slice", action="store_true", help="only the CI slice (and the rectangle)")
    ap.add_argument("--count", type=int, default=24, help="generated members (default 24)")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--only", nargs="*", help="member names to run (prefix match)")
    ap.add_argument("--dialect", choices=("pfc4", "pfc7"), help="run members in this dialect only")
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "out" / "family")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    F = load_family()
    members = (
        [*F.ci_slice(), F.rectangle_no_settings("pfc4")]
        if a.slice
        else F.full_family(seed=a.seed, count=a.count)
    )
    if a.only:
        members = [m for m in members if any(m.name.startswith(p) for p in a.only)]
    if a.dialect:
        members = [m for m in members if m.dialect == a.dialect]
    outcomes = []
    t0 = time.perf_counter()
    for m in members:
        o = F.evaluate(m, a.out)
        outcomes.append(o)
        print(
            f"[{len(outcomes)}/{len(members)}] {m.name} {m.dialect}: N={o.n_balls} "
            f"{'PASS' if o.passed else 'FAIL ' + ', '.join(o.failing() or ['error'])} "
            f"({o.seconds:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
    for line in table(outcomes):
        print(line)
    passed = sum(o.passed for o in outcomes)
    print(
        f"{passed} of {len(outcomes)} members pass every criterion "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    path = a.json or a.out / "family.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps({"seed": a.seed, "members": [o.to_dict() for o in outcomes]}, indent=1) + "\n",
        encoding="utf-8",
    )
    return 0 if passed == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
