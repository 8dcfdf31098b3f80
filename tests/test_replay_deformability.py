"""``contact cmat default|add ... method deformability emod E kratio k`` (issue 13).

Evidence: the 2D deformability method of Itasca's linear-family contact models, as copied in the
PFC 7 user model marcoprevitali/macroelement-doubletwist-PFC7@b2bea01
``contactmodel/example/macroelement_june2022.cpp`` (``case kwDeformability``): "``rsq(std::max(
c->getEnd1Curvature().y(), c->getEnd2Curvature().y()))`` ... ``rsum += 1.0 /
c->getEnd1Curvature().y()`` ... ``kn_ = 2.0 * emod / (rsq * rsum);`` ``ks_ = (krat == 0.0) ? 0.0
: kn_ / krat;`` ``setInheritance(1, false); setInheritance(2, false);``" -- so ball-ball ``kn = 2E
min(R1, R2)/(R1 + R2)``, ball-facet (a flat facet has curvature 0) ``kn = 2E``, and kn/ks are no
longer inherited from ``ball property``. Scripts that use it: jaysenzstar-alt/
PFC2D-GPR-NSGAIII-Dataset@5aa4430 ``generation_sources/1-make_sample.p2dat:6`` ``cmat default
model linear method deform emod 1.0e9 kratio 0.0``; SALTYf1SH/twin_pfc_sim@e760654
``yuya-new.dat`` ``contact cmat default model linear method deformability emod 100e6 kratio 1.5``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cad2pfc.errors import Cad2PfcError
from cad2pfc.replay import ReplayOptions, replay_script

HEAD = (
    "model new\nmodel domain extent -2 2\n"
    "contact cmat default model linear method deformability emod 1e6 kratio 2.0\n"
    "wall create vertices -1 -1 1 -1 id 1\n"
    "ball create id 1 position 0 0 radius 0.1\nball create id 2 position 0.38 0 radius 0.3\n"
    "ball create id 3 position 0.9 -0.95 radius 0.1\n"
    "ball attribute density 1000\n"
)
REPORT = (
    "fish define report\n"
    "  loop foreach local c contact.list\n"
    "    io.out(type.pointer(c) + ' ' + string(contact.prop(c, 'kn')) + ' '"
    " + string(contact.prop(c, 'ks')))\n"
    "  endloop\nend\nmodel cycle 1\n[report]\n"
)


def _run(tmp_path: Path, text: str):
    p = tmp_path / "d.p2dat"
    p.write_text(text)
    return replay_script(p, ReplayOptions())


def _stiffness(res) -> dict[str, tuple[float, float]]:
    out = {}
    for line in res.output:
        typ, kn, ks = line.split()
        out[typ] = (float(kn), float(ks))
    return out


def test_deformability_stiffness_follows_the_radii(tmp_path: Path) -> None:
    got = _stiffness(_run(tmp_path, HEAD + REPORT))
    # ball-ball R 0.1 and 0.3: 2 * 1e6 * 0.1 / 0.4; ks = kn / 2; ball-facet: 2 * 1e6
    assert got["ball-ball"] == pytest.approx((5e5, 2.5e5))
    assert got["ball-facet"] == pytest.approx((2e6, 1e6))


def test_deformability_contacts_do_not_inherit_ball_properties(tmp_path: Path) -> None:
    text = HEAD + "ball property kn 10.0 ks 10.0\nwall property kn 10.0 ks 10.0\n" + REPORT
    got = _stiffness(_run(tmp_path, text))
    assert got["ball-ball"] == pytest.approx((5e5, 2.5e5))
    assert got["ball-facet"] == pytest.approx((2e6, 1e6))


def test_kratio_zero_gives_no_shear_stiffness(tmp_path: Path) -> None:
    got = _stiffness(_run(tmp_path, HEAD.replace("kratio 2.0", "kratio 0.0") + REPORT))
    assert got["ball-ball"] == pytest.approx((5e5, 0.0))


def test_pfc5_cmat_deform_spelling(tmp_path: Path) -> None:
    """1-make_sample.p2dat:6 spelling: bare ``cmat default ... method deform ... krat``."""
    text = (
        "new\ndomain extent -2 2\ncmat default model linear method deform emod 1e6 krat 2.0\n"
        "cmat default property dp_nratio 0.5\n"
        "ball create id 1 position 0 0 radius 0.1\nball create id 2 position 0.38 0 radius 0.3\n"
        "ball attribute density 1000\n"
        "def report\n  loop foreach local c contact.list\n"
        "    io.out(string(contact.prop(c, 'kn')))\n  endloop\nend\ncycle 1\n[report]\n"
    )
    res = _run(tmp_path, text)
    assert res.dialect == "pfc5" and float(res.output[0]) == pytest.approx(5e5)


@pytest.mark.parametrize(
    "line",
    [
        "contact cmat default model linear property kn 1e5 method deformability emod 1e6 "
        "kratio 1\n",
        "contact cmat default model linear method deformability emod 1e6\n",
        "contact cmat default model linearcbond method deformability emod -1 kratio 1\n",
    ],
)
def test_ambiguous_or_incomplete_deformability_is_refused_with_its_line(
    tmp_path: Path, line: str
) -> None:
    p = tmp_path / "bad.p2dat"
    p.write_text("model new\nmodel domain extent -2 2\n" + line)
    with pytest.raises(Cad2PfcError, match=r"bad\.p2dat:3"):
        replay_script(p, ReplayOptions())


def test_cmat_apply_with_deformability_makes_the_normal_force_kn_times_overlap_at_once(
    tmp_path: Path,
) -> None:
    """Why the JN6 biaxial chain springs apart at ``3jiaojiaojie.dat:6-10`` (issue 13).

    Itasca's linear model page (PFC 7.0 manual, copy funj-student/itasca-docs-cn@1f89717
    ``doc/common/contactmodel/linear/doc/manual/cmlinear.html``): eq. (5) "F_n^l = k_n g_s,
    g_s < 0 ... M_l = 0 (absolute update)"; property table "lin_mode ... 0: update is absolute",
    default 0; note "When M_l = 0, the normal component of the linear force is automatically
    overwritten at the next force-displacement calculation"; eq. (17) the deformability method
    "k_n := A E*/L ... A = 2 r t, 2D (t = 1), r = min(R1, R2) ball-ball, R1 ball-facet; L = R1 +
    R2 ball-ball, R1 ball-facet". So an overlap made under kn = 1e7 carries kn_new x overlap one
    step after ``contact cmat apply`` with ``emod 1e9`` (ball-ball 1e9, ball-facet 2e9: a
    200-fold jump of the wall stress of a sample servoed at kn 1e7, as in that chain).
    """
    text = (
        "model new\nmodel domain extent -2 2\n"
        "contact cmat default model linear property kn 1e7 ks 1e7\n"
        "wall create vertices -1 -0.095 1 -0.095 id 1\n"
        "ball create id 1 position 0 0 radius 0.1\nball create id 2 position 0.19 0 radius 0.1\n"
        "ball attribute density 1000\nball fix velocity spin\n"
        "fish define report\n  loop foreach local c contact.list\n"
        "    io.out(type.pointer(c) + ' ' + string(contact.force.normal(c)))\n"
        "  endloop\nend\nmodel cycle 1\n[report]\n"
        "contact cmat default type ball-ball model linear method deform emod 1e9 kratio 1.5\n"
        "contact cmat default type ball-facet model linear method deform emod 1e9 kratio 1.5\n"
        "contact cmat apply\nmodel cycle 1\n[report]\n"
    )
    res = _run(tmp_path, text)

    def forces(lines: list[str]) -> dict[str, list[float]]:
        out: dict[str, list[float]] = {}
        for line in lines:
            typ, f = line.split()
            out.setdefault(typ, []).append(float(f))
        return out

    fb, fa = forces(res.output[:3]), forces(res.output[3:])
    # overlaps: ball-ball 0.01, each ball on the wall 0.005
    assert fb["ball-ball"] == pytest.approx([1e7 * 0.01])
    assert fb["ball-facet"] == pytest.approx([1e7 * 0.005] * 2)
    assert fa["ball-ball"] == pytest.approx([1e9 * 0.01])
    assert fa["ball-facet"] == pytest.approx([2e9 * 0.005] * 2)
