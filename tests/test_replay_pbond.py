"""Real-script forms of round 4 through the replay: parallel bonds, box expansion, circles,
restored contacts, FISH locals in command blocks, distribute ranges, vector vertices.

Each test cites the real script line it follows (jiangnan030-del/pfc-codex-skills@743a111,
skills/pfc-standard-tests/scripts/canonical/biaxial/, "JN6 biaxial" below) and the Itasca text
the behaviour comes from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cad2pfc.replay import ReplayOptions, ReplayResult, replay_script


def run(tmp_path: Path, text: str, name: str = "s.p2dat") -> ReplayResult:
    p = tmp_path / name
    p.write_text(text)
    return replay_script(p, ReplayOptions(out_dir=tmp_path / "out"))


HEAD = """model new
model domain extent -4 4 -4 4
"""


def test_wall_generate_box_expand_lengthens_each_side_about_its_midpoint(tmp_path: Path) -> None:
    """JN6 biaxial 1chengyang.dat:16 ``wall generate box [-width*0.5] [width*0.5]
    [-height*0.5] [height*0.5] expand 1.5``.  "Use the optional expand keyword to expand each
    side of the box by a factor fe" (PFC 7/9 wall generate keyword, as captured in
    yusong652/itasca-mcp@07bd350 .../commands/wall/generate.json)."""
    w = run(tmp_path, HEAD + "wall generate box -1 1 -2 2 expand 1.5\n").world
    segs = {tuple(np.round(np.r_[w.wall_p1[k], w.wall_p2[k]], 9)) for k in range(w.n_walls)}
    assert segs == {
        (-1.5, -2.0, 1.5, -2.0),  # bottom, 2 long -> 3, centred
        (1.0, -3.0, 1.0, 3.0),  # right, 4 long -> 6
        (1.5, 2.0, -1.5, 2.0),
        (-1.0, 3.0, -1.0, -3.0),
    }
    plain = run(tmp_path, HEAD + "wall generate box -1 1 -2 2\n").world
    assert plain.wall_p1[0] == pytest.approx([-1.0, -2.0])
    with pytest.raises(Exception, match="at least 1"):
        run(tmp_path, HEAD + "wall generate box -1 1 -2 2 expand 0.5\n")


PB = (
    HEAD
    + """ball create id 1 position 0 0 radius 0.5
ball create id 2 position 0.999 0 radius 0.5
ball create id 3 position 1.998 0 radius 0.5
ball attribute density 1000
contact cmat default model linear property kn 1e7 ks 1e7 fric 0.5
contact cmat default type ball-ball model linearpbond method deform emod 1e9 kratio 1.5 ...
                                pb_deform emod 2e9 kratio 2.0 ...
                                property pb_coh 10e6 pb_ten 8e6 pb_fa 50 fric 0.5
contact cmat apply
model mechanical timestep fix 1e-6
model cycle 1
contact method bond gap 0.001
"""
)


def test_cmat_linearpbond_slot_makes_parallel_bonds_with_its_properties(tmp_path: Path) -> None:
    """JN6 biaxial 3jiaojiaojie.dat:6-8 and 19: ``contact cmat default type ball-ball model
    linearpbond method deform emod 1e9 kratio 1.5 pb_deform emod 1e9 kratio 1.5 property
    pb_coh 10e6 pb_ten 10e6 pb_fa 50 fric 0.5`` then ``contact method bond gap [rdmin]``.  The
    earlier ``cmat default model linear property kn ks`` (1chengyang.dat:27) does not block the
    later deformability.  Bond stiffness kn_bar = E_bar/(R1+R2), ks_bar = kn_bar/kappa_bar
    (cmlinearpbond eq. 16), held as kn_bar * A with A = 2 R_bar, R_bar = min(R1, R2) (eq. 5)."""
    res = run(tmp_path, PB)
    w = res.world
    st = w.bond_state()
    assert w.n_bonds == 2 and list(st["kind"]) == [1, 1] and res.bonds == ()
    assert st["kn"] == pytest.approx([2e9 / 1.0 * 1.0] * 2)  # (2e9 / (0.5 + 0.5)) * 2 * 0.5
    assert st["ks"] == pytest.approx([1e9 * 1.0] * 2)
    assert list(st["n_strength"]) == [8e6, 8e6] and list(st["s_strength"]) == [10e6, 10e6]
    assert st["tanfa"] == pytest.approx([np.tan(np.radians(50))] * 2)


def test_parallel_bonds_and_contacts_survive_save_and_restore(tmp_path: Path) -> None:
    """A save holds the contacts (JN6 biaxial 3jiaojiaojie.dat:1 restores the servoed sample and
    the servo's first call sums ``contact.prop(ct,"kn")`` over ``wall.contactmap``) and the
    parallel bonds with their forces."""
    text = PB + (
        "ball attribute velocity-x 0.01 range id 3\nball fix velocity spin\nmodel cycle 50\n"
        "model save 'b'\n"
    )
    first = run(tmp_path, text)
    before = first.world.bond_state()
    after = run(tmp_path, "model restore 'b'\n", name="r.p2dat").world
    st = after.bond_state()
    assert after.n_bonds == 2
    for k in ("kind", "kn", "ks", "n_strength", "fn", "rb", "tanfa"):
        assert st[k] == pytest.approx(before[k])
    assert len(after.contacts()) == len(first.world.contacts()) > 0


def test_restored_wall_contacts_are_seen_before_the_first_cycle(tmp_path: Path) -> None:
    body = HEAD + (
        "wall generate box -1 1 -1 1\nball create id 1 position 0 -0.51 radius 0.5\n"
        "ball attribute density 1000\ncontact cmat default model linear property kn 1e6\n"
        "model cycle 1\nmodel save 'w'\n"
    )
    run(tmp_path, body)
    probe = (
        "model restore 'w'\n[n = 0]\n"
        "fish define count\n  loop foreach ct wall.contactmap(wall.find(1))\n    n = n + 1\n"
        "  endloop\nend\n[count]\n[io.out('n = ' + string(n))]\n"
    )
    res = run(tmp_path, probe, name="p.p2dat")
    assert "n = 1" in res.output


def test_wall_generate_circle_facets_shorter_than_resolution_times_radius(tmp_path: Path) -> None:
    """JN6 legacy-basics-reference/018-circle.p2dat:4-11 ``wall generate group circles id 1 name
    circle1 circle position 0.0 0.0 radius 3.0 resolution 0.1``: "Generate a closed circle ...
    resolution: facet length smaller than fres*frad" (PFC 7 wall generate keyword text)."""
    text = HEAD + (
        "wall generate group circles id 1 name circle1 circle position 0.0 0.0 radius 3.0 "
        "resolution 0.1\n"
    )
    res = run(tmp_path, text)
    w = res.world
    n = w.n_walls
    assert n == 63  # fewest n with 2 sin(pi/n) < 0.1
    lengths = np.hypot(*(w.wall_p2[:n] - w.wall_p1[:n]).T)
    assert lengths.max() < 0.1 * 3.0 and lengths.max() > 0.29  # as long as allowed
    assert np.allclose(np.hypot(*w.wall_p1[:n].T), 3.0)  # vertices on the circle
    assert res.wall_facets[1] and len(res.wall_facets[1]) == 63  # one wall


def test_plain_wall_delete_by_position_deletes_the_facets_whose_centroid_is_in_range(
    tmp_path: Path,
) -> None:
    """018-circle.p2dat:19 ``wall delete range x 0 @xx y 0 3.0``: "If neither the walls nor
    facets keywords are given, then facets are deleted" (PFC 7 wall delete, MCP text); "Delete
    facets. Walls with no facets are deleted" (DOC7 ``cmd_wall_delete.html``); a range element
    without ``extent`` holds an object when "only its centroid position lies in the range element"
    (DOC7 ``doc/common/module/doc/manual/range_manual/range_commands/rangephrasereference.html``,
    ``extent``). The circle keeps its other facets, as one wall."""
    circle = HEAD + (
        "wall generate id 1 circle position 0.0 0.0 radius 3.0 resolution 0.1\n"
        "[xx = 3.0 * math.cos(30*math.degrad)]\n"
    )
    before = run(tmp_path, circle).world
    mid = 0.5 * (before.wall_p1[: before.n_walls] + before.wall_p2[: before.n_walls])
    inside = (mid[:, 0] >= 0) & (mid[:, 0] <= 3 * np.cos(np.radians(30)))
    inside &= (mid[:, 1] >= 0) & (mid[:, 1] <= 3.0)
    assert 5 < inside.sum() < 63
    res = run(tmp_path, circle + "wall delete range x 0 @xx y 0 3.0\n")
    w = res.world
    assert w.n_walls == 63 - inside.sum()
    left = 0.5 * (w.wall_p1[: w.n_walls] + w.wall_p2[: w.n_walls])
    kept = {tuple(np.round(p, 9)) for p in left}
    assert kept == {tuple(np.round(p, 9)) for p in mid[~inside]}
    assert list(res.wall_facets) == [1] and len(res.wall_facets[1]) == w.n_walls
    box = run(tmp_path, HEAD + "wall generate box -1 1\nwall delete range x 0 2 y 0 3.0\n")
    assert box.world.n_walls == 2 and sorted(box.wall_facets) == [1, 4]  # right, top gone
    w = run(tmp_path, HEAD + "wall generate box -1 1\nwall delete walls range x 0.5 2\n").world
    assert w.n_walls == 3  # 'walls' deletes whole walls by their position (the right side)


def test_a_functions_local_is_seen_by_at_in_its_command_block(tmp_path: Path) -> None:
    """SALTYf1SH/twin_pfc_sim@e760654 fenceng-new.dat:44-48 ``local layerName = string(i)`` /
    ``command`` / ``ball group @layerName slot 'layer' range position-y @yposDown @yposUp`` /
    ``endcommand``: a real PFC 7 script names a FISH local with ``@`` in a command block; and
    kchiama/DEM_PFC2D_Biaxial_Stress_Test@2a18584 fish_functions.p2fis:122 with ``[ ]``."""
    text = HEAD + (
        "ball create id 1 position 0 0 radius 0.5\nball create id 2 position 2 0 radius 0.5\n"
        "fish define layers\n  loop local i (1, 2)\n    local name = string(i)\n"
        "    local lo = (i - 1) * 2.0 - 0.1\n    local hi = lo + 0.2\n    command\n"
        "      ball group @name slot 'layer' range position-x @lo [hi]\n"
        "    endcommand\n  endloop\nend\n[layers]\n"
    )
    res = run(tmp_path, text)
    assert [g.get("layer") for g in res.ball_group_slots] == ["1", "2"]


def test_ball_distribute_range_x_y_is_the_region(tmp_path: Path) -> None:
    """Gentlefaner/PFC@a28bbea chengyan.p2dat:28 ``ball distribute porosity @poro radius @rmin
    @rmax range x [-w*0.5] [w*0.5] y [-h*0.5] [h*0.5]``: "The optional range is applied to each
    ball during generation to ensure that the final distribution satisfies the target" (PFC 7.0
    ball distribute).  The rectangle is the region for the balls and for the porosity."""
    text = (
        "new\ndomain extent -4 4\nset random 10001\n"
        "ball distribute porosity 0.2 radius 0.05 0.1 range x -1 1 y -0.5 0.5\n"
    )
    w = run(tmp_path, text, name="s.p2dat").world
    x, y, r = w.pos[: w.n_balls, 0], w.pos[: w.n_balls, 1], w.radius[: w.n_balls]
    assert (x - r >= -1).all() and (x + r <= 1).all() and (y - r >= -0.5).all()
    area = float(np.sum(np.pi * r * r))
    assert 0.8 * 2.0 <= area < 0.8 * 2.0 + np.pi * 0.1**2  # porosity of the 2 x 1 rectangle
    with pytest.raises(Exception, match="ball distribute range circle"):
        run(tmp_path, text.replace("range x -1 1 y -0.5 0.5", "range circle center 0 0 radius 1"))


def test_radius_limits_larger_first_are_the_interval_with_a_warning(tmp_path: Path) -> None:
    """SALTYf1SH/twin_pfc_sim@e760654 yuya-new.dat:19,35: ``rdmax=0.4``, ``rdmin=0.5``, ``ball
    distribute porosity @poro radius @rdmin @rdmax box ...``."""
    text = HEAD + "model random 10001\nball distribute porosity 0.5 radius 0.5 0.4 box -3 3\n"
    res = run(tmp_path, text)
    r = res.world.radius[: res.world.n_balls]
    assert r.min() >= 0.4 and r.max() <= 0.5 and r.max() > r.min()
    assert any("larger limit comes first" in m for m in res.warnings)


def test_fish_vectors_as_wall_vertices_and_polygon_range(tmp_path: Path) -> None:
    """JN6 ucs/3liewen.dat:25-29: ``wall create vertices @pos1 @pos2 @pos2 @pos3 ...`` with FISH
    vectors, then ``ball delete range polygon vertices @pos1 @pos2 @pos3 @pos4`` (a ball is in
    the range when its centre is inside; MCP's PFC range check "range polygon vertices (0,0,0)
    (10,0,0) (10,10,0) (0,10,0)" selects x > 0 and y > 0)."""
    text = HEAD + (
        "[p1 = vector(-1,-1)]\n[p2 = vector(1,-1)]\n[p3 = vector(1,1)]\n[p4 = vector(-1,1)]\n"
        "wall create vertices @p1 @p2 @p2 @p3 @p3 @p4 @p4 @p1\n"
        "ball create id 1 position 0 0 radius 0.1\nball create id 2 position 0.5 1.5 radius 0.1\n"
        "ball create id 3 position 0.9 0.9 radius 0.1\n"
        "ball delete range polygon vertices @p1 @p2 @p3 @p4\n"
    )
    res = run(tmp_path, text)
    w = res.world
    assert w.n_walls == 4 and list(w.ball_id[: w.n_balls]) == [2]
    assert w.wall_p1[0] == pytest.approx([-1, -1]) and w.wall_p2[0] == pytest.approx([1, -1])
