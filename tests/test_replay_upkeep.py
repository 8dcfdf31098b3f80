"""Housekeeping commands from real PFC scripts (issue 13): ``model deterministic``, ``model clean``
/ PFC 5.0 ``clean``, PFC 5.0 ``list @x``, ``calm``, ``set timestep``, ``set fish callback``, and
the PFC 5.0 detection of bare ``solve``/``set``/``save`` next to PFC 5+ syntax.

Evidence (the public script lines; rules in ``cad2pfc.replay.commands.upkeep``):
SALTYf1SH/twin_pfc_sim@e760654 ``yuya-new.dat:3`` ``model deterministic off`` and
``pingheng-new.dat:7`` ``model clean all`` (after ``wall delete walls range id 3``);
jiangnan030-del/pfc-codex-skills@743a111 ``legacy-basics-reference/001-ball-create.p2dat:33``
``clean``; jaysenzstar-alt/PFC2D-GPR-NSGAIII-Dataset@5aa4430 (PFC2D 5.00) ``model_files/
44-ucs.p2dat:69`` ``list @peak_stress``, ``generation_sources/1-make_sample.p2dat:23/26``
``set timestep scale`` / ``calm``, ``generation_sources/2-yuya.p2dat:64`` ``set fish callback
1.0 @servo_walls`` and ``model_files/3-bonded.p2dat:30`` ``set fish callback 1.0 remove
@servo_walls``, ``fracture.fis`` ``set fish callback bond_break @add_crack`` (refused).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cad2pfc.errors import Cad2PfcError
from cad2pfc.replay import ReplayOptions, check_script, replay_script
from cad2pfc.replay.script.reader import detect_dialect

BOX7 = (
    "model new\nmodel domain extent -2 2\ncontact cmat default model linear property kn 1e6\n"
    "wall generate box -1 1\nball create id 1 position 0 0 radius 0.1\n"
    "ball attribute density 1000\n"
)


def _run(tmp_path: Path, text: str, name: str = "s.p2dat"):
    p = tmp_path / name
    p.write_text(text)
    return replay_script(p, ReplayOptions())


def test_model_deterministic_and_clean_leave_the_run_unchanged(tmp_path: Path) -> None:
    """The same script with and without ``model deterministic off`` / ``model clean all`` gives
    byte-identical ball states: both have no effect on the mechanics (module docstring)."""
    tail = "ball attribute velocity-x 1.0\nmodel cycle 200\n"
    plain = _run(tmp_path, BOX7 + tail, "a.p2dat").world
    extra = BOX7.replace("model new\n", "model new\nmodel deterministic off\n")
    extra += "model clean all\nmodel clean\n"
    other = _run(tmp_path, extra + tail, "b.p2dat").world
    assert plain.pos.tobytes() == other.pos.tobytes()
    assert plain.vel.tobytes() == other.vel.tobytes()


def test_model_deterministic_rejects_a_bad_switch(tmp_path: Path) -> None:
    p = tmp_path / "d.p2dat"
    p.write_text(BOX7 + "model deterministic maybe\n")
    with pytest.raises(Cad2PfcError, match=r"d\.p2dat:7"):
        replay_script(p, ReplayOptions())


def test_pfc5_list_prints_fish_values_and_clean_calm_are_accepted(tmp_path: Path) -> None:
    text = (
        "new\ndomain extent -1 1\ncmat default model linear property kn 1e6\n"
        "ball create id 1 position 0 0 radius 0.1\nball attribute density 1000 velocity-x 2.0\n"
        "[peak_stress = 12.5]\n[n = 3]\ncycle 10\nclean\ncalm\nlist @peak_stress @n\n"
        "list ball\n"
    )
    p = tmp_path / "l.p2dat"
    p.write_text(text)
    assert detect_dialect(p, text) == "pfc5"
    res = replay_script(p, ReplayOptions())
    assert res.output == ("peak_stress = 12.5", "n = 3")
    assert float(abs(res.world.vel[0]).max()) == 0.0  # `calm` = model calm


def test_pfc5_list_needs_at_names(tmp_path: Path) -> None:
    p = tmp_path / "l.p2dat"
    p.write_text("new\ndomain extent -1 1\n[a = 1]\nlist @a 3\n")
    with pytest.raises(Cad2PfcError, match=r"l\.p2dat:4"):
        replay_script(p, ReplayOptions())


def test_pfc5_set_fish_callback_runs_and_removes_the_function(tmp_path: Path) -> None:
    text = (
        "new\ndomain extent -1 1\nball create id 1 position 0 0 radius 0.1\n"
        "ball attribute density 1000\n[k = 0]\ndef tick\n  k = k + 1\nend\n"
        "set fish callback  1.0 @tick\ncycle 5\nset fish callback 1.0 remove @tick\ncycle 5\n"
        "list @k\n"
    )
    res = _run(tmp_path, text)
    assert res.dialect == "pfc5" and res.output == ("k = 5",)


def test_pfc5_set_fish_callback_on_an_event_is_refused_with_its_line(tmp_path: Path) -> None:
    p = tmp_path / "e.p2dat"
    p.write_text("new\ndomain extent -1 1\ndef f\nend\nset fish callback bond_break @f\n")
    with pytest.raises(Cad2PfcError, match=r"e\.p2dat:5: .*event"):
        replay_script(p, ReplayOptions())


def test_pfc5_set_timestep_scale_is_model_mechanical_timestep_scale(tmp_path: Path) -> None:
    body = "ball create id 1 position 0 0 radius 0.1\nball attribute density 1000\n"
    five = _run(
        tmp_path,
        "new\ndomain extent -1 1\ncmat default model linear property kn 1e6\n"
        + body
        + "set timestep scale\ncycle 3\n",
        "five.p2dat",
    )
    seven = _run(
        tmp_path,
        "model new\nmodel domain extent -1 1\ncontact cmat default model linear property kn 1e6\n"
        + body
        + "model mechanical timestep scale\nmodel cycle 3\n",
        "seven.p2dat",
    )
    assert five.dialect == "pfc5" and seven.dialect == "pfc7"
    assert five.world.dt == seven.world.dt


def test_bare_pfc5_forms_next_to_pfc5_syntax_mean_pfc5(tmp_path: Path) -> None:
    """2-yuya.p2dat starts ``restore unbonded`` and uses ``set fish callback``, ``solve
    fishhalt``, ``save``, inline ``[...]``: PFC 5.0 (its REPRODUCE.md: PFC2D 5.00); the check
    passes it in full."""
    text = (
        "restore unbonded\n[txx = -1e6]\ndef stop_me\n  stop_me = 1\nend\n"
        "set fish callback 1.0 @stop_me\nhistory id 1 @txx\nsolve fishhalt @stop_me\nsave yuya\n"
    )
    p = tmp_path / "2-yuya.p2dat"
    p.write_text(text)
    assert detect_dialect(p, text) == "pfc5"
    rep = check_script(p)
    assert rep.dialect == "pfc5" and rep.unsupported == 0, rep.problems


def test_contactless_ball_steps_with_the_stiffness_it_would_inherit(tmp_path: Path) -> None:
    """JN6 ``legacy-basics-reference/030-ball-distribute.p2dat``: ``cmat default model linear``
    (no values, kn = ks = 0 in the slot), ``wall property kn 1e7 ks 1e7 fric 0.3``, ``ball
    property kn 2e6 ks 2e6 fric 0.2`` ("the linear contact model (with kn=1e6)", its comment:
    the inherited series value), ``set gravity 10.0``, ``cycle 1000 calm 100``. A ball with no
    contact used to take the slot's 0 stiffness, the step fell back to 1 s and the ball fell
    through the box; it now steps with the stiffness a like pair would inherit (kernels
    docstring, an engine choice: PFC's own kinematic bound for such balls is not implemented)."""
    text = (
        "new\ndomain extent -10.0 10.0\ncmat default model linear\n"
        "wall generate box -5.0 5.0 onewall\nball create id 100 radius 0.6\n"
        "ball attribute density 1000 damp 0.7\nwall property kn 1e7 ks 1e7 fric 0.3\n"
        "ball property kn 2e6 ks 2e6 fric 0.2\nset gravity 10.0\ncycle 1000 calm 100\n"
    )
    res = _run(tmp_path, text, "fall.p2dat")
    w = res.world
    mass = 1000 * 3.141592653589793 * 0.36
    assert w.dt < 0.1 * (mass / 4e6) ** 0.5 * 10  # the ball's own 2e6 + 2e6, not 1 s
    # resting on the floor y = -5 with the weight 1131 N/m... / 1.67e6 N/m overlap (~0.007 m)
    assert -5.05 < float(w.pos[0, 1]) - 0.6 < -4.99


def test_cmat_proximity_zero_is_the_default_and_other_values_are_refused(tmp_path: Path) -> None:
    """JN6 ``001-ball-create.p2dat:29`` ``cmat default model linear property kn 1e6 proximity
    0.0``: 0 is the default contact-creation distance (rule 6 of docs/pfc-semantics.md)."""
    ok = "new\ndomain extent -1 1\ncmat default model linear property kn 1e6 proximity 0.0\n"
    assert _run(tmp_path, ok, "p0.p2dat").dialect == "pfc5"
    p = tmp_path / "p1.p2dat"
    p.write_text(ok.replace("proximity 0.0", "proximity 0.1"))
    with pytest.raises(Cad2PfcError, match=r"p1\.p2dat:3: .*proximity"):
        replay_script(p, ReplayOptions())


def test_echo_line_prints_its_values(tmp_path: Path) -> None:
    """KC7 ``fish_functions.p2fis:115`` ``echo-line @modified_x_min`` (in a command block)."""
    text = (
        "model new\nmodel domain extent -1 1\n[x = 2.5]\n"
        "fish define f\n  command\n    echo-line @x\n  end_command\nend\n[f]\necho-line 'a' @x\n"
    )
    assert _run(tmp_path, text, "e.p2dat").output == ("2.5", "a 2.5")


def test_wall_delete_facets_and_by_wall_or_facet(tmp_path: Path) -> None:
    """JN6 ``017-box.p2dat:12-18``: ``wall delete facets range id 1``, ``wall delete range id 2
    by facet``, ``wall delete walls range id 3``; JN6 ``014-example-2.p2dat:43`` ``wall delete
    facets range y -10 -3`` (its comment: judged by the facet centroid) deletes the facets whose
    centroid is in the range, and "Walls with no facets are deleted" (DOC7
    ``cmd_wall_delete.html``)."""
    head = "new\ndomain extent -10 10\nwall generate id 1 box -5.0 5.0\n"
    text = head + (
        "wall delete facets range id 1\nwall delete range id 2 by facet\n"
        "wall delete walls range id 3\n"
    )
    res = _run(tmp_path, text, "w.p2dat")
    assert sorted(set(res.world.wall_id.tolist())) != [] and res.world.n_walls == 1
    res = _run(tmp_path, head + "wall delete facets range y -10 -3\n", "wy.p2dat")
    assert sorted(res.wall_facets) == [2, 3, 4]  # the bottom wall (centroid y = -5) is gone
    one = "new\ndomain extent -10 10\nwall generate id 1 box -5.0 5.0 one-wall\n"
    res = _run(tmp_path, one + "wall delete facets range y -10 -3\n", "wo.p2dat")
    assert list(res.wall_facets) == [1] and len(res.wall_facets[1]) == 3
    mid_y = 0.5 * (res.world.wall_p1[:3, 1] + res.world.wall_p2[:3, 1])
    assert sorted(mid_y.tolist()) == [0.0, 0.0, 5.0]  # the bottom facet (centroid y -5) went
    res = _run(tmp_path, one + "wall delete facets\n", "wa.p2dat")
    assert res.world.n_walls == 0 and not res.wall_facets
