"""``ball distribute`` (issue 13, coverage 2): balls with overlaps until the target porosity.

Evidence: docs.itascacg.com/pfc700/pfc/pfcmodule/doc/manual/ball_manual/ball_commands/
cmd_ball.distribute.html — "Distribute balls with overlaps. This process ceases when a target
porosity (not accounting for overlap) is achieved." Used by every sample generator in the issue's
set, e.g. jiangnan030-del/pfc-codex-skills@743a111 skills/pfc-basics/scripts/canonical/
legacy-basics-reference/006-ball-distribute.p2dat ``ball distribute porosity 0.1 radius 0.5 0.75
box -5.0 5.0`` and weixiong-hue/2-D-PFC5.0-shear-band-model@362b79e Create_sample.p2dat
``ball distribute porosity 0.01 resolution 1 radius [rad] [rad] group 'shear_ball' range ...``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cad2pfc.errors import ScriptError
from cad2pfc.replay import ReplayOptions, replay_script

HEAD = "model new\nmodel domain extent -10 10\nmodel random 10001\n"


def run(tmp_path: Path, text: str):
    p = tmp_path / "s.p2dat"
    p.write_text(text)
    return replay_script(p, ReplayOptions())


@pytest.mark.parametrize(
    "seed, por, r1, r2", [(1, 0.1, 0.5, 0.75), (7, 0.3, 0.2, 0.2), (23, 0.5, 0.1, 0.4)]
)
def test_distribute_stops_at_the_target_porosity(
    tmp_path: Path, seed: int, por: float, r1: float, r2: float
) -> None:
    text = (
        f"model new\nmodel domain extent -10 10\nmodel random {seed}\n"
        "ball create id 5 position 9 9 radius 0.1\n"
        f"ball distribute porosity {por} radius {r1} {r2} box -5 5 -4 4 group 'g'\n"
    )
    res = run(tmp_path, text)
    w = res.world
    new = w.ball_id[: w.n_balls] != 5
    r, p = w.radius[: w.n_balls][new], w.pos[: w.n_balls][new]
    area = 10.0 * 8.0
    phi = 1 - np.sum(np.pi * r**2) / area
    last = np.pi * r[-1] ** 2 / area
    assert phi <= por < phi + last + 1e-12  # the last ball crosses the target
    assert r.min() >= r1 and r.max() <= r2
    assert (p[:, 0] - r >= -5).all() and (p[:, 0] + r <= 5).all()
    assert (p[:, 1] - r >= -4).all() and (p[:, 1] + r <= 4).all()
    assert list(w.ball_id[: w.n_balls][new]) == list(range(6, 6 + len(r)))  # ids continue
    assert all(g == ("g",) for g, k in zip(res.ball_groups, new, strict=True) if k)
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    overlap = (d < (r[:, None] + r[None, :])) & ~np.eye(len(r), dtype=bool)
    assert overlap.any() or por >= 0.5  # overlaps are allowed (and expected)
    again = run(tmp_path, text)
    assert np.array_equal(again.world.pos, w.pos)  # same seed, same balls
    assert math.isfinite(phi)


@pytest.mark.parametrize(
    "extra, what",
    [
        ("resolution 0.5", "ball distribute resolution 0.5"),
        ("range circle center 0 0 radius 1", "ball distribute range circle"),
        ("gauss", "ball distribute gauss"),
    ],
)
def test_distribute_refuses_what_it_cannot_do(tmp_path: Path, extra: str, what: str) -> None:
    with pytest.raises(ScriptError, match=rf"s\.p2dat:4: {what}"):
        run(tmp_path, HEAD + f"ball distribute porosity 0.2 radius 0.1 0.2 {extra}\n")


def test_distribute_needs_a_domain(tmp_path: Path) -> None:
    with pytest.raises(Exception, match=r"s\.p2dat:2: ball distribute: set the model domain"):
        run(tmp_path, "model new\nball distribute porosity 0.2 radius 0.1 0.2 box -1 1\n")


def test_generate_cubic_fills_the_box(tmp_path: Path) -> None:
    """``ball generate ... cubic`` (cmd_ball.generate.html: "a regular, cubic packing results that
    entirely fills the specified region. The lowest radius, fradlow, is used for the ball radii so
    that the ball centroids are 2*fradlow units apart in each axial direction"; used by
    jiangnan030-del/pfc-codex-skills legacy-basics-reference/002-ball-generate.p2dat:3-8)."""
    res = run(tmp_path, HEAD + "ball generate radius 0.5 0.8 box -2 2 -1 1 cubic group 'c'\n")
    w = res.world
    assert w.n_balls == 8 and set(w.radius[:8]) == {0.5}
    assert sorted(set(np.round(w.pos[:8, 0], 12))) == [-1.5, -0.5, 0.5, 1.5]
    assert sorted(set(np.round(w.pos[:8, 1], 12))) == [-0.5, 0.5]
    # "Specifying idhi does not affect the behavior of cubic or hexagonal"; "Ball IDs are chosen
    # sequentially" from idlow (same page, id keyword; 002-ball-generate.p2dat:8-13 ``cubic ...
    # id 1 500`` on a box that holds 14,400)
    w = run(tmp_path, HEAD + "ball generate radius 0.5 0.8 box -2 2 -1 1 cubic id 3 5\n").world
    assert sorted(w.ball_id[: w.n_balls].tolist()) == list(range(3, 11))
