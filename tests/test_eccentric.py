"""The eccentric roll's model (:mod:`tensionctl.eccentric`): its checks naming the field, the
plant with the roll's angle as a state against the round plant (e = 0), against the geometry of
an offset circle, its Jacobian against finite differences, and the compiled right-hand side
against the numpy one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lines import FILM, NONWOVEN, build, numeric_jacobian
from tensionctl import NonlinearPlant
from tensionctl.eccentric import EccentricRoll, arm_ratio, eccentric_roll
from tensionctl.errors import LineError
from tensionctl.verify.scenarios import builtin_scenario, scenarios_from

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def film():
    return build(FILM)


def test_the_checks_name_the_field(film):
    with pytest.raises(LineError, match="roller.*not a roll"):
        eccentric_roll(film, "idler1", 1e-4)
    with pytest.raises(LineError, match="roller.*no such roller"):
        eccentric_roll(film, "nope", 1e-4)
    with pytest.raises(LineError, match="eccentricity.*must not be negative"):
        eccentric_roll(film, "unwind", -1e-4)
    with pytest.raises(LineError, match="eccentricity.*not small against the core radius"):
        eccentric_roll(film, "unwind", 0.0041)  # core 40 mm: at most 4 mm
    eccentric_roll(film, "unwind", 0.0039)
    with pytest.raises(LineError, match="phase.*finite"):
        eccentric_roll(film, "unwind", 1e-4, math.inf)
    with pytest.raises(LineError, match="eccentricity.*finite"):
        eccentric_roll(film, "unwind", math.nan)
    damped = film.replace(web=type(film.web)(**{**vars(film.web), "damping": 10.0}))
    with pytest.raises(LineError, match="damped web"):
        eccentric_roll(damped, "unwind", 1e-4)
    assert eccentric_roll(film, "rewind", 1e-4, 0.5) == EccentricRoll("rewind", 1e-4, 0.5)


def test_a_design_file_scenario_names_the_field_path(film):
    raw = [{"name": "ok", "duration": 2.0, "eccentric_roll": {"roller": "unwind", "eccentricity": 2e-4, "phase": 1.0}},
           {"name": "bad", "duration": 2.0, "eccentric_roll": {"roller": "lead", "eccentricity": 2e-4}}]
    with pytest.raises(LineError) as info:
        scenarios_from(raw, film)
    assert info.value.path == "scenarios[1].eccentric_roll.roller"
    (ok,) = scenarios_from(raw[:1], film)
    assert ok.eccentric == EccentricRoll("unwind", 2e-4, 1.0)
    with pytest.raises(LineError) as info:
        scenarios_from([{"name": "neg", "duration": 2.0, "eccentric_roll": {"roller": "unwind", "eccentricity": -1.0}}],
                       film)
    assert info.value.path.startswith("scenarios[0].eccentric_roll.eccentricity")
    with pytest.raises(LineError) as info:
        scenarios_from([{"name": "typo", "duration": 2.0, "eccentric_roll": {"roller": "unwind", "eccentrcity": 1e-4}}],
                       film)
    assert "eccentric_roll" in info.value.path


def test_the_builtin_scenario(film):
    sc = builtin_scenario("eccentric-roll", film)
    assert sc.eccentric == EccentricRoll("unwind", 2e-4, 0.0)
    revolution = 2 * math.pi * film.unwind.radius / film.speed
    assert sc.duration == 10.0 and 0.5 * sc.duration >= 10 * revolution
    big = build(FILM, rollers=[{**FILM["rollers"][0], "radius": 0.4}, *FILM["rollers"][1:]])  # turns slower
    assert builtin_scenario("eccentric-roll", big).duration > 10.0
    tiny = build(FILM, rollers=[{**FILM["rollers"][0], "core_radius": 0.001, "radius": 0.065}, *FILM["rollers"][1:]])
    assert builtin_scenario("eccentric-roll", tiny).eccentric.eccentricity == pytest.approx(0.5 * 0.1 * 0.001)


def test_the_moment_arm_is_the_tangent_line_of_an_offset_circle():
    """Independent geometry: a circle of radius R whose centre sits e off the axis at angle
    θ + φ; the web leaves it along +x from its top.  The web's line of action is y = c_y + R, its
    distance from the axis is the moment arm, and the surface point there moves along the web at
    ω times it."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        R, e, th, ph, w = 0.05 + rng.random(), 1e-3 * rng.random(), 10 * rng.random(), rng.random() * 6, rng.random()
        centre = e * np.array([math.cos(th + ph - math.pi / 2), math.sin(th + ph - math.pi / 2)])
        centre = np.array([-centre[1], centre[0]])  # rotated by 90 degrees: sin(θ + φ) upwards
        top = centre + np.array([0.0, R])
        distance = top[1]  # of the line y = top_y from the origin
        velocity = w * np.array([-top[1], top[0]])  # ω k × p, anticlockwise
        assert distance == pytest.approx(R * arm_ratio(e, th, ph, R), rel=1e-13)
        assert -velocity[0] == pytest.approx(w * R * arm_ratio(e, th, ph, R), rel=1e-13)


@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("roll", ["unwind", "rewind"])
def test_a_round_roll_with_an_angle_is_the_round_plant(base, transport, roll):
    line = build(base, roll_equation="paper")
    round_ = NonlinearPlant(line, transport=transport)
    p = NonlinearPlant(line, transport=transport, eccentric=EccentricRoll(roll, 0.0, 0.3))
    assert p.state_names == round_.state_names + (f"theta_{roll}",)
    assert p.x0[-1] == 0.0 and np.array_equal(p.x0[:-1], round_.x0)
    rng = np.random.default_rng(1)
    x = np.append(round_.x0 * (1 + 1e-3 * rng.standard_normal(round_.n_states)), 2.0)
    u, d = round_.u0 * 1.1, 0.01 * rng.standard_normal(round_.n_rollers)
    f = p.rhs(0.0, x, u, d)
    np.testing.assert_allclose(f[:-1], round_.rhs(0.0, x[:-1], u, d), rtol=1e-15, atol=1e-15 * np.abs(f).max())
    i = line.roller_index(roll)
    assert f[-1] == x[i] / x[p.layout.radius(roll)]
    jac = p.jacobian(0.0, x, u, d)
    np.testing.assert_allclose(jac[:-1, :-1], round_.jacobian(0.0, x[:-1], u, d), rtol=1e-14, atol=1e-300)


def _taut(p: NonlinearPlant, rng: np.random.Generator) -> np.ndarray:
    """A state near ``p.x0`` with every span taut, the roll at a random angle."""
    x = p.x0.copy()
    x[p._v] *= 1 + 0.05 * rng.standard_normal(p.n_rollers)
    strain = x[p._lam] - 1
    x[p._lam] = 1 + strain * (1 + 0.3 * rng.standard_normal(p.n_spans)).clip(0.2)
    x[list(p._iR)] *= 1 + 0.1 * rng.random(2)
    x[-1] = 20 * rng.random()
    return x


def _lines():
    from pathlib import Path

    from tensionctl.design import load_design

    dancer = load_design(Path(__file__).resolve().parents[1] / "designs" / "opp-film-dancer.yaml").line
    return [pytest.param(build(FILM, wound_tension=3.0), id="film"), pytest.param(build(NONWOVEN), id="nonwoven"),
            pytest.param(dancer, id="dancer")]


@pytest.mark.parametrize("line", _lines())
@pytest.mark.parametrize("law", ["neo-hookean", "hookean"])
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("equation", ["momentum", "paper"])
@pytest.mark.parametrize("roll", ["unwind", "rewind"])
def test_the_jacobian_matches_central_differences(line, law, transport, equation, roll):
    line = line.replace(roll_equation=equation)
    core = next(r for r in line.rollers if r.name == roll).core_radius
    p = NonlinearPlant(line, material=law, transport=transport, eccentric=EccentricRoll(roll, 0.05 * core, 0.7))
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = _taut(p, rng)
        u = p.u0 * (1 + 0.3 * rng.standard_normal(p.n_inputs))
        d = 0.02 * rng.standard_normal(p.n_rollers)
        ja = p.jacobian(0.0, x, u, d)
        jn = numeric_jacobian(lambda y: p.rhs(0.0, y, u, d), x)
        scale = np.abs(ja).max(axis=1, keepdims=True) + 1e-300
        np.testing.assert_allclose(ja / scale, jn / scale, atol=2e-7, rtol=0)
        q, i = p.n_states - 1, line.roller_index(roll)
        assert ja[i, q] != 0.0 and ja[p.n_rollers + (i if i < p.n_spans else i - 1), q] != 0.0  # the angle acts


def test_the_jacobian_check_sees_a_wrong_angle_entry(film):
    p = NonlinearPlant(film, eccentric=EccentricRoll("unwind", 1e-3, 0.2))
    x = p.x0.copy()
    x[-1] = 1.0
    ja = p.jacobian(0.0, x, p.u0)
    jn = numeric_jacobian(lambda y: p.rhs(0.0, y, p.u0), x)
    ja[p.state_index("lambda_s1"), -1] *= 1 + 1e-4
    scale = np.abs(ja).max(axis=1, keepdims=True)
    assert np.abs(ja / scale - jn / scale).max() > 2e-7


@pytest.mark.parametrize("line", _lines())
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("roll", ["unwind", "rewind"])
def test_the_plant_kernel_equals_the_numpy_plant(line, transport, roll):
    pytest.importorskip("numba")
    from tensionctl._kernels import rhs_eccentric_into

    p = NonlinearPlant(line, transport=transport, eccentric=EccentricRoll(roll, 1e-3, 0.4))
    P = p.kernel_arrays()
    assert tuple(P.ecc_index) == (line.roller_index(roll), p.n_states - 1)
    assert NonlinearPlant(line).kernel_arrays().ecc_index.shape == (0,)  # a round plant's
    for a in P:  # the kernels' types: contiguous float64/int64 arrays and Python floats, as a round plant's
        assert (isinstance(a, np.ndarray) and a.flags.c_contiguous and a.dtype in (np.float64, np.int64)) \
            or type(a) is float, type(a)
    loads = getattr(p, "kernel_loads", None)  # the rollers' torques (and any carriage's actuator force)
    rng = np.random.default_rng(7)
    out, tens = np.empty(p.n_states), np.empty(p.n_spans)
    for _ in range(20):
        x = _taut(p, rng)
        keep = x.copy()
        u = p.u0 * (1 + rng.standard_normal(p.n_inputs))
        d = rng.standard_normal(p.n_rollers)
        ref = p.rhs(0.0, x, u, d)
        rhs_eccentric_into(x, loads(u, d) if loads else p._torque(u, d), P, tens, out)
        np.testing.assert_array_equal(x, keep)  # the roll's speed is put back
        np.testing.assert_allclose(out, ref, rtol=1e-13, atol=64 * EPS * np.abs(ref).max())
