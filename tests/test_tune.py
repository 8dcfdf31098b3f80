"""build --verify --tune: the closed loop (issue 9, item 4).

Unit tests pin the knob guard, the secant step for lambda (eqs. 15-17), the score and the tuned
TOML; two real runs check that the loop changes what it says, that the script it leaves replays
to PASS, and that the budget and the CLI's messages hold."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cad2pfc.cli import app
from cad2pfc.config import Settings, load_settings, settings_from_dict, with_overrides
from cad2pfc.errors import ConfigError
from cad2pfc.tune import Attempt, Budget, secant_lambda, settings_toml, tune
from cad2pfc.tune_knobs import DEFAULT_KNOBS, LAMBDA, Knob, apply, check_knobs, score

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def small_wedge(tmp_path: Path) -> Settings:
    text = (SAMPLES / "wedge" / "wedge.toml").read_text()
    text = re.sub(r"(?m)^r_min = .*$", "r_min = 0.14", text)
    text = re.sub(r"(?m)^r_max = .*$", "r_max = 0.21", text)
    cfg = tmp_path / "wedge_small.toml"
    cfg.write_text(text)
    return load_settings(cfg)


@pytest.mark.parametrize(
    "key",
    [
        "report.release_escapes",
        "report.delta",
        "packing.porosity",
        "packing.r_min",
        "packing.r_max",
        "servo.stress",
    ],
)
def test_knobs_may_not_touch_targets_or_thresholds(key):
    with pytest.raises(ConfigError, match=f"knob '{re.escape(key)}'"):
        check_knobs([Knob(key, (1.0,), "", ("delta",))], Settings())


def test_knobs_for_missing_keys_are_skipped():
    """A knob whose key the settings lack is dropped; so is one whose ``unless`` key they have
    (contact.friction steps aside while packing.genesis_friction exists: see tune.py)."""
    keys = [k.key for k in check_knobs(DEFAULT_KNOBS, Settings())]
    assert "packing.genesis_friction" in keys and LAMBDA in keys
    assert "contact.friction" not in keys  # its `unless` key exists
    assert all(not k.startswith("report.") for k in keys)
    assert check_knobs([Knob("packing.no_such_key", (1,), "", ("delta",))], Settings()) == ()
    # with the `unless` key missing, the knob is kept; with its own key missing, it is skipped
    kept = Knob("contact.friction", (0.1,), "", ("delta",), unless="packing.no_such_key")
    assert check_knobs([kept], Settings()) == (kept,)
    gone = Knob("contact.no_such_key", (0.1,), "", ("delta",), unless="packing.no_such_key")
    assert check_knobs([gone], Settings()) == ()


def _attempt(ds: float, lam: float = 1.0, eta: float = 1.5, area: float = 100.0) -> Attempt:
    return Attempt(
        1,
        {},
        "",
        False,
        ("delta",),
        {},
        (1, 0.0),
        Path("."),
        0.0,
        area_change=ds,
        lam=lam,
        eta=eta,
        area=area,
    )


def test_secant_lambda_follows_the_area_change():
    # walls moved out by 4 % of S: the assembly overfilled; lambda' = 1 + ln(100/104)/(2 ln 1.5)
    assert secant_lambda(_attempt(4.0)) == pytest.approx(
        1 + math.log(100 / 104) / (2 * math.log(1.5)), abs=1e-4
    )
    assert secant_lambda(_attempt(4.0)) == pytest.approx(0.9516, abs=1e-4)
    assert secant_lambda(_attempt(-4.0)) > 1.0  # walls moved in: expand more
    assert secant_lambda(_attempt(0.0)) == 1.0
    assert secant_lambda(_attempt(-200.0)) is None  # S + dS <= 0: no step


def test_lambda_rescales_the_stages_and_other_knobs_override():
    st = apply(Settings(), {LAMBDA: 1.2, "contact.friction": 0.1})
    assert st.packing.stages == pytest.approx([0.72, 0.24, 0.12, 0.06, 0.06])
    assert st.contact.friction == 0.1 and Settings().contact.friction == 0.3


def test_score_orders_by_failures_then_exceedance():
    limits = {"delta": (5.0, "<="), "coordination": (3.0, ">="), "release_escapes": (0.0, "<=")}
    a = score(["delta"], {"delta": 6.0}, limits)
    b = score(["delta"], {"delta": 10.0}, limits)
    c = score(["delta", "coordination"], {"delta": 5.1, "coordination": 2.9}, limits)
    assert a == (1, pytest.approx(0.2)) and a < b < c
    assert score(["release_escapes"], {"release_escapes": 3.0}, limits) == (1, 3.0)
    assert score(["build"], {}, limits)[0] > c[0]


def test_tuned_toml_reads_back_to_the_same_settings(tmp_path):
    st = with_overrides(small_wedge(tmp_path), {"contact.friction": 0.1, "equilibrium.ratio": 1e-4})
    path = tmp_path / "tuned.toml"
    path.write_text(settings_toml(st))
    back = load_settings(path)
    assert back.to_dict() == st.to_dict()
    assert [m.name for m in back.materials] == [m.name for m in st.materials]
    import tomllib

    assert settings_from_dict(tomllib.loads(path.read_text())).contact.friction == 0.1


def test_secant_step_on_an_under_expanded_schedule(tmp_path):
    """lambda = 0.9: the servo pulls the walls in (delta about 9 %, fails). One secant step from
    the measured dS must land near the zero crossing: |dS| shrinks at least five-fold."""
    st = with_overrides(small_wedge(tmp_path), {"packing.stages": [0.54, 0.18, 0.09, 0.045, 0.045]})
    knobs = [k for k in DEFAULT_KNOBS if k.key == LAMBDA]
    seen = []
    r = tune(
        SAMPLES / "wedge" / "wedge.dxf",
        tmp_path / "out",
        st,
        dialect="pfc7",
        budget=Budget(attempts=2),
        knobs=knobs,
        progress=seen.append,
    )
    first, second = r.attempts
    assert seen == [first, second]
    assert "delta" in first.failing and first.area_change < 0
    want = first.lam + math.log(first.area / (first.area + first.area_change)) / (
        2 * math.log(first.eta)
    )
    assert second.changes == {LAMBDA: pytest.approx(want, abs=1e-4)} and second.lam > 0.9
    assert second.change.startswith("packing.lambda 0.9 -> ") and "delta = " in second.change
    assert abs(second.area_change) < abs(first.area_change) / 5
    assert second.values["delta"] < 5.0 < first.values["delta"]
    assert r.best is second and (tmp_path / "out" / "tune" / "attempt_2").is_dir()
    assert len(r.attempts) == 2 and r.reason in (
        "attempt budget (2) used",
        "every criterion passes",
    )
    assert (tmp_path / "out" / "tune.json").is_file() and r.settings_file.is_file()
    assert load_settings(r.settings_file).packing.stages == pytest.approx(
        apply(st, second.changes).packing.stages
    )


@pytest.mark.slow
def test_tune_leaves_a_script_whose_replay_passes(tmp_path):
    """The small wedge (about 150 balls) with a servo cycle cap of 1000, too few for the walls to
    reach the required stress (the first attempt fails on wall stress and, from that unfinished
    state, on release escapes), built with --verify --tune:
    the tuner raises servo.cycle_cap, says so, and the outcome passes; the script in OUT passes
    `cad2pfc validate` (a fresh replay), and tuned.toml rebuilds it byte for byte."""
    import json

    dxf = SAMPLES / "wedge" / "wedge.dxf"
    cfg = tmp_path / "w.toml"
    cfg.write_text(settings_toml(with_overrides(small_wedge(tmp_path), {"servo.cycle_cap": 1000})))
    out = tmp_path / "out"
    r = CliRunner().invoke(
        app,
        [
            "build",
            str(dxf),
            "-c",
            str(cfg),
            "-d",
            "pfc7",
            "-o",
            str(out),
            "--verify",
            "--tune",
            "--tune-attempts",
            "4",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "attempt 1: the settings as given" in r.output and "overall: PASS" in r.output
    log = json.loads((out / "tune.json").read_text())
    first, last = log["attempts"][0], log["attempts"][-1]
    assert not first["passed"] and "wall_stress_error" in first["failing"]
    assert log["passed"] and last["passed"] and len(log["attempts"]) > 1
    # something was changed, and printed: the servo got more cycles
    assert last["changes"].get("servo.cycle_cap", 0) > 1000
    assert last["change"].startswith("servo.cycle_cap 1000 -> ") and "->" in last["change"]
    assert last["change"].split(" (")[0] in r.output
    assert load_settings(out / "tuned.toml").servo.cycle_cap == last["changes"]["servo.cycle_cap"]
    script = out / f"{dxf.stem}.p2dat"
    v = CliRunner().invoke(app, ["validate", str(script), "-o", str(tmp_path / "v")])
    assert v.exit_code == 0 and "overall: PASS" in v.output, v.output
    again = CliRunner().invoke(
        app,
        [
            "build",
            str(dxf),
            "-c",
            str(out / "tuned.toml"),
            "-d",
            "pfc7",
            "-o",
            str(tmp_path / "again"),
        ],
    )
    assert again.exit_code == 0, again.output
    assert (tmp_path / "again" / script.name).read_bytes() == script.read_bytes()


def test_time_budget_stops_and_says_what_could_not_be_met(tmp_path):
    """The first attempt takes more than the 1 s budget: no second attempt; exit 1 naming the
    failing criteria; the best (first) attempt's script, report and settings stay in OUT."""
    import json

    cfg = tmp_path / "w.toml"
    st = with_overrides(small_wedge(tmp_path), {"packing.stages": [0.54, 0.18, 0.09, 0.045, 0.045]})
    cfg.write_text(settings_toml(st))
    r = CliRunner().invoke(
        app,
        [
            "build",
            str(SAMPLES / "wedge" / "wedge.dxf"),
            "-c",
            str(cfg),
            "-d",
            "pfc7",
            "-o",
            str(tmp_path / "o"),
            "--verify",
            "--tune",
            "--tune-attempts",
            "5",
            "--tune-seconds",
            "1",
        ],
    )
    assert r.exit_code == 1
    assert "time budget (1 s) would be exceeded" in r.output
    assert re.search(r"could not meet: .*delta", r.output)
    log = json.loads((tmp_path / "o" / "tune.json").read_text())
    assert len(log["attempts"]) == 1 and not log["passed"] and "delta" in log["unmet"]
    assert (tmp_path / "o" / "tuned.toml").is_file() and (tmp_path / "o" / "report.md").is_file()
    assert (tmp_path / "o" / "wedge.p2dat").is_file()


def test_tune_needs_verify_and_a_positive_budget(tmp_path):
    r = CliRunner().invoke(
        app, ["build", str(SAMPLES / "wedge" / "wedge.dxf"), "-o", str(tmp_path / "o"), "--tune"]
    )
    assert r.exit_code == 2 and "--tune needs --verify" in r.output
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match="tune-attempts"):
        Budget(attempts=0).check()
    with pytest.raises(ConfigError, match="tune-seconds"):
        Budget(seconds=0).check()


def test_next_change_skips_candidates_the_settings_reject():
    """A knob value the settings refuse (here m < 1) is skipped, not a crash."""
    from cad2pfc.tune import _next_change

    best = Attempt(
        1,
        {},
        "",
        False,
        ("build",),
        {},
        (10_000, math.inf),
        Path("."),
        0.0,
        error="placement failed",
    )
    knobs = [Knob("packing.m", (0.5, 3.0), "", ("build",))]
    tried: set = set()
    key, value, _, crit = _next_change(best, knobs, Settings(), tried)
    assert (key, value, crit) == ("packing.m", 3.0, "build") and ("packing.m", 0.5) in tried
