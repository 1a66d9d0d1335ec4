"""Roll changes on an accumulator: the profile against its definition, the refusals that name
the limit, and the shipped festoon's splice on the nonlinear plant (mass on the strands, the
exit tension, the carriage's travel, the unwind at standstill)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import tensionctl as tc
from tensionctl.errors import LineError
from tensionctl.verify.scenarios import RollChange, builtin_scenario, find_scenario, roll_change_profile, scenarios_from
from tensionctl.verify.simulate import simulate
from steps import linear_response, step_differences

ROOT = Path(__file__).resolve().parents[2]
FESTOON = ROOT / "designs" / "festoon-accumulator.yaml"
SPRING = ROOT / "designs" / "opp-film-spring-dancer.yaml"


@pytest.fixture(scope="module")
def festoon():
    return tc.load_design(FESTOON)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_the_profile_is_the_integral_of_the_stopped_fraction(sign):
    prof = RollChange(start=0.7, ramp=0.9, hold=1.3, rate=0.25, sign=sign)
    t = np.linspace(0.0, 5.0, 200001)
    s = prof.speed_fraction(t)
    assert s[0] == 1.0 and s[-1] == 1.0 and s[np.searchsorted(t, 2.0)] == 0.0
    ref = sign * prof.rate * np.concatenate(([0.0], np.cumsum(0.5 * ((1 - s)[1:] + (1 - s)[:-1]) * np.diff(t))))
    assert np.abs(prof.on(t) - ref).max() <= 1e-9
    assert prof.on(np.array([10.0]))[0] == pytest.approx(sign * prof.travel, rel=1e-15)
    assert prof(1.0) == pytest.approx(float(prof.on(np.array([1.0]))[0]), rel=1e-15)


def test_a_stop_longer_than_the_stroke_holds_is_refused_with_the_longest_it_holds(festoon):
    line = festoon.line
    with pytest.raises(LineError, match=r"a hold of at most (\d+\.\d+) s") as info:
        roll_change_profile(line, "festoon", 1.0, 1.0, 60.0)
    text = str(info.value)
    most = float(text.split("at most ")[1].split(" s")[0])
    roll_change_profile(line, "festoon", 1.0, 1.0, most * (1 - 1e-3))  # just inside: accepted
    with pytest.raises(LineError):
        roll_change_profile(line, "festoon", 1.0, 1.0, most * (1 + 1e-3))


def test_only_a_carriage_its_zone_holds_can_supply_a_roll_change(festoon):
    spring = tc.load_design(SPRING).line
    with pytest.raises(LineError, match="not held at a position"):
        roll_change_profile(spring, "dancer", 1.0, 1.0, 1.0)
    with pytest.raises(LineError, match="no such carriage"):
        roll_change_profile(festoon.line, "nope", 1.0, 1.0, 1.0)
    with pytest.raises(LineError, match="no carriage held"):
        builtin_scenario("roll-change", spring)


@pytest.mark.parametrize("entry,path,words", [
    ({"carriage": "nope", "start": 1.0, "ramp": 1.0, "hold": 1.0}, "scenarios[0].roll_change.carriage", "no such"),
    ({"carriage": "festoon", "start": 1.0, "ramp": 1.0, "hold": 30.0}, "scenarios[0].roll_change.hold", "at most"),
    ({"carriage": "festoon", "start": 9.0, "ramp": 1.0, "hold": 3.0}, "scenarios[0].roll_change", "after"),
    ({"carriage": "festoon", "start": 1.0, "ramp": 0.0, "hold": 3.0}, "scenarios[0].roll_change.ramp", ""),
])
def test_a_bad_roll_change_in_a_design_file_names_its_field(festoon, entry, path, words):
    with pytest.raises(LineError) as info:
        scenarios_from([{"name": "s", "duration": 10.0, "roll_change": entry}], festoon.line)
    assert info.value.path.startswith(path), info.value
    assert words in str(info.value)


@pytest.fixture(scope="module")
def splice(festoon):
    ctrl = tc.design_controller(festoon.controller("pi"), festoon.line)
    sc = find_scenario("splice", festoon.line, festoon.scenarios)
    return ctrl, sc, simulate(festoon.line, ctrl, sc)


def test_the_festoon_supplies_the_web_while_the_unwind_stands(festoon, splice):
    line = festoon.line
    ctrl, sc, run = splice
    prof = sc.position_changes["festoon"][0]
    m = run.carriages["festoon"]
    assert run.status == "ok"
    # the carriage travels what the stop needs, (v/(g N)) (ramp + hold), and the loop follows it
    x = np.asarray(run.signals["x_festoon"])
    assert x[-1] == pytest.approx(-prof.travel, rel=0.01)
    assert prof.rate == pytest.approx(line.speed * 0.99 / 8, rel=0.02)  # the unwind's steady speed over g N
    # the unwind comes to (about) standstill and back
    v = np.asarray(run.signals["v_unwind"])
    assert m["roll_change_min_speed"] < 0.05 and v[-1] == pytest.approx(v[0], rel=1e-3)
    # the web on the strands changes by what flows in minus out (trapezoid on 1 ms samples)
    assert m["mass_residual"] < 1e-7
    assert m["roll_change_tension_dev_pct"] < 2.0 and m["stroke_margin"] > 0.05


def test_the_kinematic_span_model_does_not_conserve_the_web_on_the_strands(festoon, splice):
    ctrl, sc, run = splice
    kin = simulate(festoon.line, ctrl, sc, transport="kinematic")
    assert kin.carriages["festoon"]["mass_residual"] > 1e3 * run.carriages["festoon"]["mass_residual"]


def test_the_roll_change_requirement_fails_a_band_the_run_does_not_hold(festoon, splice):
    from tensionctl.forms import ModelForm
    from tensionctl.studies.check import CheckRow, _judge_roll_change
    from tensionctl.verify.envelope import envelope_from, envelope_points
    from tensionctl.verify.requirements import RollChangeRequirements

    ctrl, sc, run = splice
    points = envelope_points(festoon.line, envelope_from(None))[:1]
    form = ModelForm.of(festoon.line)
    dev = run.carriages["festoon"]["roll_change_tension_dev_pct"]
    for band, margin, fails in ((2 * dev, 0.0, 0), (0.5 * dev, 0.0, 1), (2 * dev, 1.0, 1)):
        row = CheckRow("f", ctrl.name, "pi", form.material.value, True, 0, 0, 0, "")
        _judge_roll_change(row, ctrl, form, points, RollChangeRequirements(tension_band_pct=band, stroke_margin=margin), sc)
        assert len(row.failures) == fails, row.failures
        assert row.roll_change_dev_pct == pytest.approx(dev, rel=1e-9)
        assert math.isfinite(row.roll_change_stroke_margin)


def test_the_drive_follows_the_stop_without_running_backwards(festoon, splice):
    """The position loop's speed feed-forward (g N times the prefiltered setpoint's rate) gives
    the unwind the stop itself: it slows to standstill and not past it (without the feed-forward
    it ran backwards at 12 % of its speed); both engines alike."""
    ctrl, sc, run = splice
    assert list(ctrl._ffx) == [8.0, 0.0]  # +g N on the unwind's zone (it feeds the strands); the rewind's is a tension loop
    m = run.carriages["festoon"]
    assert -1e-3 <= m["roll_change_min_speed"] < 0.02
    py = simulate(festoon.line, ctrl, sc, engine="python")
    for name in ("v_unwind", "x_festoon", "t_out", "u_unwind"):
        a, b = np.asarray(run.signals[name]), np.asarray(py.signals[name])
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max(), name


def test_the_linear_form_carries_the_position_feedforward(festoon):
    """as_statespace (discrete) equals step() on random deviations of every measurement and
    reference, the carriage's position setpoint included (feed-forward of the steady torques
    off and limits lifted: the linear form has neither)."""
    from tensionctl.design import PISettings, design_controller

    ctrl = design_controller(PISettings(name="pi", sample_time=0.001, feedforward=False,
                                        loops={"pull": {"speed_bandwidth": 80.0}}), festoon.line)
    ctrl.limits = ctrl.limits * 1e6
    assert ctrl._ffx[0] == 8.0
    rng = np.random.default_rng(4)
    y0, r0 = ctrl.measurements_at_operating_point().copy(), ctrl.references_at_operating_point()
    n_meas = len(ctrl.measurement_names) - 2
    steps = 150
    dys = 1e-3 * rng.standard_normal((steps, n_meas)) * np.maximum(np.abs(y0[:n_meas]), 1e-2)
    drs = 1e-3 * rng.standard_normal((steps, len(r0))) * np.maximum(np.abs(r0), 1.0)
    got = step_differences(ctrl, y0, r0, dys, drs)
    np.testing.assert_allclose(got, linear_response(ctrl.as_statespace(), dys, drs), atol=1e-9 * np.abs(got).max())
    # without the feed-forward's rows the two differ: the test sees it
    ctrl._ffx = np.zeros_like(ctrl._ffx)
    assert np.abs(linear_response(ctrl.as_statespace(), dys, drs) - got).max() > 1e-3 * np.abs(got).max()

