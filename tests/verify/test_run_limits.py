"""Every closed-loop run is bounded before it starts: RK4 steps, controller samples and the
recorded values have caps, a run beyond them is refused with a message saying what to change,
and nothing is allocated or integrated first.  Durations and sample times must be positive and
finite."""

from __future__ import annotations

import math
import time

import pytest

from lines import FILM, build
from tensionctl.design import LQRSettings, MPCSettings, design_controller
from tensionctl.verify import Scenario, Step, builtin_scenario, simulate, simulate_linear
from tensionctl.verify.scenarios import MAX_DURATION, find_scenario, scenarios_from
from tensionctl.verify.simulate import (MAX_STEPS, MAX_STEPS_PYTHON, SimulationLimitError, plan_run, runs_compiled,
                                        sample_cap)
from tensionctl.errors import LineError


@pytest.fixture(scope="module")
def film_line():
    return build(FILM)


@pytest.fixture(scope="module")
def lqr(film_line):
    return design_controller(LQRSettings(name="lqr", schedule_points=1), film_line)


def _stiff_line():
    """The film line with a 1e-9 kg m² idler: its speed mode needs hundreds of RK4 steps per 1 ms."""
    rollers = [dict(r) for r in FILM["rollers"]]
    rollers[1]["inertia"] = 1e-9
    return build(FILM, rollers=rollers)


def test_default_caps_and_the_sample_cap():
    assert MAX_STEPS == 20_000_000 and MAX_STEPS_PYTHON == 1_000_000
    assert sample_cap(MAX_STEPS) == 2_000_000 and sample_cap(10) == 1 and sample_cap(1) == 1


def test_a_run_beyond_the_sample_cap_is_refused_at_once(film_line, lqr):
    t0 = time.perf_counter()
    with pytest.raises(SimulationLimitError, match=r"needs 1e\+07 controller samples \(10000 s at 0.001 s\), "
                                                   r"above the cap of 2e\+06.*shorten the duration") as info:
        simulate(film_line, lqr, Scenario("long", 1e4))
    assert time.perf_counter() - t0 < 1.0  # refused, not attempted
    assert (info.value.samples, info.value.cap) == (10_000_001, 2_000_000)
    with pytest.raises(SimulationLimitError, match="controller samples"):
        simulate_linear(film_line, lqr, Scenario("long", 1e4))


def test_max_steps_is_the_knob(film_line, lqr):
    sc = Scenario("short", 0.2, {"s1": (Step(0.05, 0.5),)})
    with pytest.raises(SimulationLimitError, match=r"above the cap of 10 \(a tenth of max_steps 100\)"):
        simulate(film_line, lqr, sc, max_steps=100)
    assert simulate(film_line, lqr, sc, max_steps=2010).status == "ok"  # 201 samples: within 2010 // 10
    with pytest.raises(SimulationLimitError, match=r"needs 4000 RK4 steps \(200 samples × 20 substeps\)"):
        simulate(film_line, lqr, sc, substeps=20, max_steps=2010)
    for bad in (0, -5, 2.5, True, "many"):
        with pytest.raises(ValueError, match="max_steps must be a whole number"):
            simulate(film_line, lqr, sc, max_steps=bad)


def test_a_stiff_plant_is_refused_on_its_rk4_steps_before_it_runs():
    line = _stiff_line()
    plan = plan_run(line, Scenario("s", 1.0), 1e-3)
    assert plan.substeps > 100 and plan.steps == 1000 * plan.substeps
    with pytest.raises(SimulationLimitError, match=r"steps each for the plant's fastest mode.*raise max_steps") as info:
        plan_run(line, Scenario("s", 1.0), 1e-3, max_steps=50_000)
    assert info.value.steps == plan.steps and info.value.cap == 50_000


def test_the_python_engine_has_the_smaller_default_cap(film_line, lqr):
    mpc = design_controller(MPCSettings(name="mpc"), film_line)
    assert not runs_compiled(mpc) and not runs_compiled(lqr, "python")
    sc = Scenario("long", 2e4)  # 2e6 samples of 10 ms: beyond the python cap's 1e5
    with pytest.raises(SimulationLimitError, match=r"a tenth of max_steps 1e\+06"):
        simulate(film_line, mpc, sc)
    with pytest.raises(SimulationLimitError, match=r"a tenth of max_steps 1e\+06"):
        simulate(film_line, lqr, Scenario("long", 200.0), engine="python")


@pytest.mark.parametrize("duration", [math.nan, math.inf, -1.0, 0.0, 2 * MAX_DURATION])
def test_scenario_durations_must_be_positive_finite_and_bounded(film_line, duration):
    with pytest.raises(ValueError, match="duration must be a time in s above 0 and at most"):
        Scenario("bad", duration)
    with pytest.raises(ValueError, match="duration must be"):
        builtin_scenario("setpoint-step", film_line, duration=duration)


def test_bad_sample_times_are_refused(film_line, lqr):
    for Ts in (math.nan, math.inf, -1e-3):
        with pytest.raises(ValueError, match="sample time must be a positive finite time"):
            simulate(film_line, lqr, Scenario("s", 1.0), sample_time=Ts)


def test_file_scenarios_are_bounded(film_line):
    with pytest.raises(LineError) as info:
        scenarios_from([{"name": "huge", "duration": 1e12}], film_line)
    assert info.value.path == "scenarios[0].duration" and "must be at most 100000" in info.value.problem
    ok = scenarios_from([{"name": "long", "duration": MAX_DURATION}], film_line)
    assert ok[0].duration == MAX_DURATION


def test_find_scenario_tells_an_unknown_name_from_a_bad_duration(film_line):
    with pytest.raises(LineError, match="unknown scenario 'nope'; known: default, setpoint-step"):
        find_scenario("nope", film_line)
    assert find_scenario("setpoint-step", film_line, None, 2.0).duration == 2.0
