"""The time step of contacts with viscous dashpots (``dp_nratio``, ``dp_sratio``).

Evidence: Itasca's linear contact model reports to the time-step calculation the stiffness
``kn / c_n^2`` (``ks / c_s^2``) with ``c = sqrt(1 + beta^2) - beta`` while its dashpot is on, as
copied in the PFC 7 user model marcoprevitali/macroelement-doubletwist-PFC7@b2bea01
``contactmodel/example/macroelement_june2022.cpp`` (``updateEffectiveStiffness``: "// account for
viscous damping ... ``correct.rx() = sqrt(1.0 + dpProps_->dp_nratio_*dpProps_->dp_nratio_) -
dpProps_->dp_nratio_;`` ... ``ret /= (correct*correct);``"), and PFC takes the step from
``sqrt(m / k_tran)`` of that stiffness (PFC 7.0 manual, timestep_constraints.html eq. 11, copy in
funj-student/itasca-docs-cn). Real script with such dashpots: jaysenzstar-alt/
PFC2D-GPR-NSGAIII-Dataset@5aa4430 ``generation_sources/1-make_sample.p2dat:7`` ``cmat default
property dp_nratio 0.5``; without the factor its servo stage (``2-yuya.p2dat``) kept 0.6 J of
kinetic energy and let balls out of the box.
"""

from __future__ import annotations

import math
from pathlib import Path

from cad2pfc.dem.contact_table import dt_stiffness
from cad2pfc.replay import ReplayOptions, replay_script


def test_dashpot_divides_the_step_stiffness_by_the_square_of_sqrt_one_plus_beta2_minus_beta() -> (
    None
):
    assert dt_stiffness(3.0, 2.0, 0.0, 0.0) == 5.0
    c = math.sqrt(1.25) - 0.5
    assert math.isclose(dt_stiffness(1e6, 0.0, 0.5, 0.0), 1e6 / c**2)
    assert math.isclose(dt_stiffness(1e6, 4e5, 0.5, 0.2), 1e6 / c**2 + 4e5 / (1.04**0.5 - 0.2) ** 2)


def _chain(tmp_path: Path, dp: float, cycles: int):
    """Ten equal balls in a row, pressed between two walls, started in their zigzag mode (the
    highest one: neighbours move against each other), no local damping."""
    lines = [
        "model new",
        "model domain extent -1 12 -2 2",
        f"contact cmat default model linear property kn 1e6 ks 0 dp_nratio {dp}",
        "wall create vertices 0.01 -1 0.01 1 id 1",
        f"wall create vertices {0.5 + 0.99 * 9 + 0.49:.6f} -1 {0.5 + 0.99 * 9 + 0.49:.6f} 1 id 2",
    ]
    for k in range(10):
        lines.append(f"ball create id {k + 1} position {0.5 + 0.99 * k:.6f} 0 radius 0.5")
    lines.append("ball attribute density 1000")
    for k in range(10):
        v = 1e-3 if k % 2 == 0 else -1e-3
        lines.append(f"ball attribute velocity-x {v} range id {k + 1}")
    lines.append(f"model cycle {cycles}")
    lines.append("[io.out(string(global.timestep))]")
    p = tmp_path / f"chain{dp}.p2dat"
    p.write_text("\n".join(lines) + "\n")
    res = replay_script(p, ReplayOptions())
    return res.world, float(res.output[-1])


def test_a_dashpot_chain_in_its_zigzag_mode_loses_energy_instead_of_gaining_it(
    tmp_path: Path,
) -> None:
    """Each ball touches two neighbours (a ball or a wall) with kn = 1e6, ks = 0, all overlaps
    0.01 (a static equilibrium). With dp_nratio 0.5 the step is 0.8 sqrt(m / (2 kn / c^2)); before
    the factor it was 0.8 sqrt(m / (2 kn)) and the half-step dashpot pumped energy into this mode
    (omega dt = 1.13, beyond the damped leapfrog's limit once both neighbours' dashpots act), now
    the chain calms down as a damped chain must. Without dashpots the step is unchanged."""
    m = 1000 * math.pi * 0.25
    start = 0.5 * 10 * m * 1e-6  # (1/2) sum m v^2 at the start
    w, dt = _chain(tmp_path, 0.5, 400)
    c = math.sqrt(1.25) - 0.5
    assert math.isclose(dt, 0.8 * math.sqrt(m / (2e6 / c**2)), rel_tol=1e-9)
    assert w.kinetic_energy() < 0.01 * start
    _, dt0 = _chain(tmp_path, 0.0, 10)
    assert math.isclose(dt0, 0.8 * math.sqrt(m / 2e6), rel_tol=1e-9)
