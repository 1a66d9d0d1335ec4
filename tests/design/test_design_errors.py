"""Designs that cannot be met, and numerical failures inside a design, reach the user as one
error naming the controller, the zone and the setting to change; through
:func:`~tensionctl.design.base.design_from_file` also the file and the field path
(``FILE: controllers[k].speed_bandwidth: ...``).  And the settings' bounds on counts and sample
times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lines import FILM, build
from tensionctl import LineFileError, design_controller
from tensionctl.design import LQRSettings, MPCSettings, PISettings, controller_settings
from tensionctl.design.base import DesignError, blame, design_error_in_file, design_from_file, numerics
from tensionctl.errors import LineError


@pytest.fixture(scope="module")
def film():
    return build(FILM)


def test_a_crossover_above_nyquist_names_the_controller_and_the_field(film):
    with pytest.raises(DesignError) as info:
        design_controller(PISettings(name="fast", speed_bandwidth=1e5), film)
    exc = info.value
    assert (exc.controller, exc.field) == ("fast", "speed_bandwidth")
    assert str(exc).startswith("controller 'fast': zone 'unwind': crossover 100000 rad/s is above the Nyquist")
    assert "sample time 0.001 s" in str(exc)


def test_a_zone_override_is_the_field_it_names(film):
    settings = PISettings(name="zoned", loops={"rewind": {"speed_bandwidth": 5e4}})
    with pytest.raises(DesignError) as info:
        design_controller(settings, film)
    assert info.value.field == "loops.rewind.speed_bandwidth"


def test_a_torque_limit_below_the_steady_input(film):
    with pytest.raises(DesignError) as info:
        design_controller(LQRSettings(name="weak", torque_limits={"unwind": 0.1}), film)
    assert (info.value.controller, info.value.field) == ("weak", "torque_limits.unwind")
    assert "torque limit 0.1 of u_unwind is not above its steady input" in str(info.value)


def test_design_from_file_gives_the_file_error(film):
    settings = MPCSettings(name="weak-mpc", torque_limits={"unwind": 0.1})
    with pytest.raises(LineFileError) as info:
        design_from_file(settings, film, "line.yaml", 3)
    exc = info.value
    assert (exc.file, exc.path) == ("line.yaml", "controllers[3].torque_limits.unwind")
    assert str(exc).startswith("line.yaml: controllers[3].torque_limits.unwind: controller 'weak-mpc': torque limit")
    assert exc.__cause__ is None and "\n" not in str(exc)
    ok = design_from_file(PISettings(name="pi", schedule_points=1), film, "line.yaml", 0)
    assert ok.name == "pi"


def test_an_error_without_a_field_points_at_the_controller():
    exc = design_error_in_file(DesignError("zone 'a': no solution", controller="lqr"), "f.yaml", 1)
    assert str(exc) == "f.yaml: controllers[1]: controller 'lqr': zone 'a': no solution"


def test_numerical_failures_become_design_errors_naming_the_place():
    with pytest.raises(DesignError, match=r"^zone 'unwind' at R = 0.05 m: numerical failure \(Singular matrix\)"):
        with numerics("zone 'unwind' at R = 0.05 m"):
            np.linalg.solve(np.zeros((2, 2)), np.ones(2))
    with pytest.raises(DesignError, match="numerical failure"):
        with numerics("x"):
            np.linalg.eigvals(np.full((2, 2), np.nan))
    with pytest.raises(DesignError) as info:
        with blame("tension_bandwidth"):
            raise DesignError("zone 'b': no stable crossover")
    assert info.value.field == "tension_bandwidth"
    with pytest.raises(DesignError) as info:  # the field closest to the cause wins
        with blame("tension_bandwidth"):
            raise DesignError("zone 'b': too fast", "loops.b.tension_bandwidth")
    assert info.value.field == "loops.b.tension_bandwidth"


def test_a_singular_model_inside_a_design_names_controller_and_zone(film, monkeypatch):
    import tensionctl.design.lqr.controller as lqr

    def singular(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(lqr, "_augment", singular)
    with pytest.raises(DesignError, match=r"^controller 'lqr': zone 'unwind' at R = .* m: numerical failure "
                                          r"\(Singular matrix\)"):
        design_controller(LQRSettings(name="lqr"), film)


# ------------------------------------------------------------------ bounds of the settings


@pytest.mark.parametrize("method", ["pi", "lqr", "mpc"])
@pytest.mark.parametrize("Ts, words", [(1e-9, "must be from 1e-06 to 10 s: faster than any drive samples"),
                                       (1e-7, "must be from 1e-06 to 10 s"),
                                       (11.0, "its Nyquist frequency would be below"),
                                       (0.0, "must be positive (got 0.0)"),
                                       (math.inf, "must be finite")])
def test_sample_time_bounds(method, Ts, words):
    with pytest.raises(LineError) as info:
        controller_settings({"name": "c", "method": method, "sample_time": Ts}, "controllers[2]")
    assert info.value.path == "controllers[2].sample_time"
    assert words in info.value.problem, info.value.problem


def test_sample_time_bounds_hold_in_code_too():
    for Ts in (1e-6, 10.0):
        assert PISettings(name="c", sample_time=Ts).sample_time == Ts
    with pytest.raises(ValueError):
        PISettings(name="c", sample_time=1e-9)


@pytest.mark.parametrize("value, words", [(10**12, "must be at most 1e+06"), (1e12, "must be a whole number"),
                                          (2**31, "must be at most 1e+06"), (5, "must be at least 10")])
def test_max_iter_is_an_int_osqp_accepts(value, words):
    with pytest.raises(LineError) as info:
        controller_settings({"name": "m", "method": "mpc", "max_iter": value})
    assert info.value.path == "controllers[0].max_iter" and words in info.value.problem
    assert controller_settings({"name": "m", "method": "mpc", "max_iter": 1_000_000}).max_iter == 1_000_000
