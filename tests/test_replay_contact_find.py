"""``contact.find`` and contact forces read through a found contact (issue 13).

Evidence:

* Itasca's contact.find page (PFC 7.0 manual, copy funj-student/itasca-docs-cn@13a9280
  ``doc/common/contact/doc/contact_manual/contact_fish/contact_utilities/fish_contact.find.html``):
  "If only two arguments are given, the second argument id is the contact ID. If three are
  given, the second and third are the IDs of the pieces ... if the contact is between pieces of
  the same type, the order is ignored."
* The real script JN6 = jiangnan030-del/pfc-codex-skills@743a111
  ``skills/pfc-contact-models/scripts/canonical/linear-model-pfc6/1faxiang.dat:5-21``: two balls
  touching, ``[ct=contact.find("ball-ball",1)]`` before any cycle, then ``force =
  contact.force.global.y(ct)`` in a ``whilestepping`` function during ``model solve time 1``: the
  pointer outlives cycling and the contact exists before the first force pass.
* Direction: the contact plane normal points "from piece 1 to piece 2" (contact resolution page,
  ``doc/pfc/docproject/source/manual/pfc_model_components/contacts/contact_resolution.html``
  eq. 2) and the linear force is ``F^l = -F_n^l n_c + F_s^l`` with ``F_n^l = k_n g_s < 0`` in
  compression (linear model page ``doc/common/contactmodel/linear/doc/manual/cmlinear.html``
  eqs. 3, 5): the contact force is the force on end2.
* A bonded linearpbond contact carries the linear force plus the bond's ("the parallel bond
  component acts in parallel with the linear component", linearpbond page; ``dem/pbond.py``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cad2pfc.errors import Cad2PfcError
from cad2pfc.replay import ReplayOptions, replay_script

TWO = (
    "model new\nmodel domain extent -10 10\n"
    "ball create id 1 position 0 1 radius 1\nball create id 2 position 0 -1 radius 1\n"
    "ball attribute density 3e3\nball fix vel spin\nball attribute vel 0 -0.1 range id 1\n"
)


def _run(tmp_path: Path, text: str, name: str = "f.p2dat"):
    p = tmp_path / name
    p.write_text(text)
    return replay_script(p, ReplayOptions(out_dir=tmp_path / "out"))


def _hist(res, name: str) -> list[float]:
    return [float(v) for v in res.histories[name][:, 1]]


def test_found_contact_outlives_cycling_and_reads_the_force_on_end2(tmp_path: Path) -> None:
    text = TWO + (
        "cmat default model linear property kn 1e7 ks 1e7 fric 0.5\nmodel clean\n"
        '[ct=contact.find("ball-ball",1)]\n'
        "def jiance\n  whilestepping\n  force=contact.force.global.y(ct)\n"
        "  fn=contact.force.normal(ct)\nend\n"
        "history id 1 @force\nhistory id 2 @fn\n"
        "model mechanical timestep fix 1e-4\nmodel cycle 1000\n"
        "[io.out(string(ball.pos.y(ball.find(1))))]\n"
    )
    res = _run(tmp_path, text)
    # ball 1 (end1, above) pushed down 0.1 m/s: overlap 1e-5 m per step, force on ball 2 down
    y1 = float(res.output[-1])
    overlap = 2.0 - (y1 - (-1.0))
    assert overlap == pytest.approx(0.01, rel=1e-6)
    fy, fn = _hist(res, "force"), _hist(res, "fn")
    assert fy[0] < 0 < fn[0]
    assert fy[-1] == pytest.approx(-1e7 * (overlap - 1e-5), rel=1e-3)
    assert fn[-1] == pytest.approx(-fy[-1])


def test_three_argument_find_names_the_pieces_in_either_order(tmp_path: Path) -> None:
    text = TWO + (
        "cmat default model linear property kn 1e7 ks 1e7\n"
        "model mechanical timestep fix 1e-4\nmodel cycle 5\n"
        "[a=contact.find('ball-ball',2,1)]\n[b=contact.find('ball-ball',1,2)]\n"
        "[io.out(string(contact.force.normal(a)) + ' ' + string(contact.force.normal(b)))]\n"
    )
    fa, fb = (float(x) for x in _run(tmp_path, text).output[-1].split())
    # 0.1 m/s for 5 steps of 1e-4 s; the force of the last pass is from 4 steps' overlap
    assert fa == fb == pytest.approx(1e7 * 4e-5, rel=1e-6)


@pytest.mark.parametrize(
    "find",
    [
        "[ct=contact.find('ball-ball',2)]",  # a contact ID other than the sole contact's 1
        "[ct=contact.find('ball-ball',1,3)]",  # balls 1 and 3 do not touch
    ],
)
def test_contact_ids_are_not_guessed(tmp_path: Path, find: str) -> None:
    text = TWO + "ball create id 3 position 5 5 radius 1\ncmat default model linear\n" + find + "\n"
    with pytest.raises(Cad2PfcError, match=r"f\.p2dat:10: .*contact\.find"):
        _run(tmp_path, text)


def test_id_1_with_two_contacts_of_the_type_is_refused(tmp_path: Path) -> None:
    text = TWO + (
        "ball create id 3 position 2 1 radius 1\ncmat default model linear\n"
        "[ct=contact.find('ball-ball',1)]\n"
    )
    with pytest.raises(Cad2PfcError, match=r"f\.p2dat:10: contact\.find.*2 ball-ball contacts"):
        _run(tmp_path, text)


def test_bonded_contact_force_is_linear_plus_bond(tmp_path: Path) -> None:
    """JN6 ``linearpbond-model-pfc6/1faxiang.dat:22-34``: pb_kn 5e6 on A = 2 R = 2 gives a bond
    normal stiffness 1e7, the linear part kn 1e7: compressed together, twice the linear force."""
    text = TWO + (
        "cmat default model linearpbond property kn 1e7 ks 1e7 fric 0.5 "
        "pb_kn 5e6 pb_ks 5e6 pb_coh 1e9 pb_ten 1e9 pb_fa 50\nmodel clean\n"
        "contact method bond gap 0.1\n"
        "[ct=contact.find('ball-ball',1)]\n"
        "model mechanical timestep fix 1e-4\nmodel cycle 100\n"
        "[io.out(string(contact.force.normal(ct)))]\n"
        "[io.out(string(ball.pos.y(ball.find(1))))]\n"
    )
    res = _run(tmp_path, text)
    fn, y1 = float(res.output[-2]), float(res.output[-1])
    overlap = 2.0 - (y1 + 1.0)
    # linear 1e7 x overlap and bond 1e7 x the summed normal increments (without the bond's
    # share the force would be half)
    assert fn == pytest.approx(2 * 1e7 * overlap, rel=1e-2)


def test_found_contact_survives_save_and_restore(tmp_path: Path) -> None:
    """JN6 ``linear-model-pfc6/2qiexiang.dat:1,6`` reads ``ct`` of the restored
    ``faxiang`` save."""
    first = TWO + (
        "cmat default model linear property kn 1e7 ks 1e7\nmodel clean\n"
        '[ct=contact.find("ball-ball",1)]\nmodel cycle 10\nmodel save "faxiang"\n'
    )
    _run(tmp_path, first, "a.p2dat")
    second = (
        'model restore "faxiang"\nball attribute vel 0 0 range id 1\nmodel cycle 1\n'
        "[io.out(string(contact.force.normal(ct)))]\n"
    )
    res = _run(tmp_path, second, "b.p2dat")
    assert float(res.output[-1]) > 0
