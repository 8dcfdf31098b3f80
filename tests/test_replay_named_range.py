"""Named ranges: PFC 5 ``range name s ...`` / PFC 6+ ``model range create s ...`` and the range
element ``nrange s`` / ``named-range s`` (issue 13).

Evidence: Itasca ``model range`` (PFC 7.0 manual, copy funj-student/itasca-docs-cn@13a9280
``doc/common/kernel/doc/manual/model/commands/cmd_model.range.html``): "Create/delete a named
range. Creating a named range 'pre-defines' a range that, subsequently, can be applied ... using
the named-range keyword in a command's range phrase"; its example ``zone cmodel assign
mohr-coulomb range union named-range 'sw corner' named-range 'nw corner'`` assigns both corners
(``union``: OR). The PFC 5 spelling is the real script jiangnan030-del/pfc-codex-skills@743a111
``skills/pfc-basics/scripts/canonical/legacy-basics-reference/012-range-name.p2dat:17,21,26``:
``range name bookends union x 0 200 x 800 1000``, ``ball group middle range x 500 600``, ``ball
delete range nrange bookends not group middle not`` (keeps the bookends and the middle group).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cad2pfc.errors import Cad2PfcError
from cad2pfc.replay import ReplayOptions, replay_script

BALLS = "".join(
    f"ball create id {k} position {x} 10 radius 1\n"
    for k, x in enumerate((100, 300, 550, 700, 900), start=1)
)


def _ids(tmp_path: Path, text: str, name: str = "r.p2dat") -> list[int]:
    p = tmp_path / name
    p.write_text(text)
    res = replay_script(p, ReplayOptions(out_dir=tmp_path / "out"))
    return sorted(int(b) for b in res.world.ball_id[: res.world.n_balls])


def test_pfc5_named_range_union_and_not(tmp_path: Path) -> None:
    text = (
        "new\ndomain extent 0 1000\n" + BALLS + "range name bookends union x 0 200 x 800 1000\n"
        "ball group middle range x 500 600\n"
        "ball delete range nrange bookends not group middle not\n"
    )
    assert _ids(tmp_path, text) == [1, 3, 5]


def test_pfc7_model_range_create_and_named_range(tmp_path: Path) -> None:
    text = (
        "model new\nmodel domain extent 0 1000\n"
        + BALLS
        + "model range create 'west' position-x 0 400\n"
        "ball delete range named-range 'west'\n"
    )
    assert _ids(tmp_path, text, "r7.p2dat") == [3, 4, 5]


def test_unknown_named_range_is_an_error_with_its_line(tmp_path: Path) -> None:
    p = tmp_path / "u.p2dat"
    p.write_text("new\ndomain extent 0 1000\n" + BALLS + "ball delete range nrange nowhere\n")
    with pytest.raises(Cad2PfcError, match=r"u\.p2dat:8: .*no such named range"):
        replay_script(p, ReplayOptions())


def test_a_new_model_forgets_named_ranges(tmp_path: Path) -> None:
    p = tmp_path / "n.p2dat"
    p.write_text(
        "new\ndomain extent 0 1000\nrange name a x 0 1\nnew\ndomain extent 0 1000\n"
        + BALLS
        + "ball delete range nrange a\n"
    )
    with pytest.raises(Cad2PfcError, match=r"n\.p2dat:11: .*no such named range"):
        replay_script(p, ReplayOptions())


def test_named_range_survives_save_and_restore(tmp_path: Path) -> None:
    (tmp_path / "a.p2dat").write_text(
        "new\ndomain extent 0 1000\n" + BALLS + "range name ends union x 0 200 x 800 1000\n"
        "save 'r'\n"
    )
    _ids(tmp_path, (tmp_path / "a.p2dat").read_text(), "a.p2dat")
    assert _ids(tmp_path, "restore 'r'\nball delete range nrange ends\n", "b.p2dat") == [2, 3, 4]
