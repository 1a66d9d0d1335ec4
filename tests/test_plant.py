"""The nonlinear plant against the paper's equations written out by hand, finite
differences, closed-form span responses and conservation of wound area."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lines import FILM, NONWOVEN, build, numeric_jacobian
from tensionctl import NonlinearPlant

LAWS = ["neo-hookean", "hookean"]
TRANSPORTS = ["kinematic", "mass-balance"]


def perturbed_state(plant: NonlinearPlant, rng: np.random.Generator) -> np.ndarray:
    """A state near x0 with every span taut (away from the slack kink at λ = 1)."""
    x = plant.x0.copy()
    v, lam = plant._v, plant._lam
    x[v] *= 1 + 0.05 * rng.standard_normal(plant.n_rollers)
    strain = x[lam] - 1
    x[lam] = 1 + strain * (1 + 0.3 * rng.standard_normal(plant.n_spans)).clip(0.2)
    x[-2:] *= 1 + 0.1 * rng.random(2)
    return x


@pytest.mark.parametrize("roll", ["paper", "momentum"])
@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
@pytest.mark.parametrize("law", LAWS)
def test_speed_equations_are_the_papers_eqs_1_3_4(base, law, roll):
    # paper: Eqs. 1 and 4 as printed, d(J w)/dt = sum of torques; momentum: J dw/dt = sum of
    # torques, i.e. the same without the -J' w term (-2 pi rho b R^2 in the bracket below)
    line = build(base, roll_equation=roll)
    jdot = 1.0 if roll == "paper" else 0.0
    p = NonlinearPlant(line, material=law)
    rng = np.random.default_rng(1)
    x = perturbed_state(p, rng)
    u = p.u0 * (1 + 0.2 * rng.standard_normal(p.n_inputs))
    d = 0.01 * rng.standard_normal(p.n_rollers)
    f = p.rhs(0.0, x, u, d)
    v, lam, R = p.split(x)
    t = p.tensions(x)
    web = line.web
    rho, b, h = web.density, web.width, web.thickness
    torque = dict(zip([line.rollers[i].name for i in line.driven], u))
    for i, r in enumerate(line.rollers):
        eta_u = r.torque_gain * torque[r.name] if r.is_driven else 0.0
        eta_u += d[i]
        if r.is_roll:
            J = r.inertia + math.pi / 2 * rho * b * (R[i] ** 4 - r.core_radius**4)
            wound = h / (2 * math.pi * R[i]) * (J / R[i] ** 2 - jdot * 2 * math.pi * rho * b * R[i] ** 2) * v[i] ** 2
        if i == 0:  # Eq. 1
            rhs = -r.friction / R[i] * v[i] - wound + t[0] * R[i] + eta_u
        elif i == line.n_rollers - 1:  # Eq. 4
            rhs = -r.friction / R[i] * v[i] + wound - t[-1] * R[i] + eta_u
        else:  # Eq. 3 (idle: u = 0)
            J = r.inertia
            rhs = -r.friction / R[i] * v[i] + (t[i] - t[i - 1]) * R[i] + eta_u
        assert f[i] == pytest.approx(rhs / (J / R[i]), rel=1e-12, abs=1e-15)
    # Eqs. 2 and 5: roll radii
    assert f[-2] == pytest.approx(-h / (2 * math.pi) * v[0] / R[0], rel=1e-14)
    assert f[-1] == pytest.approx(h / (2 * math.pi) * v[-1] / R[-1], rel=1e-14)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_stretch_equations(transport, film):
    p = NonlinearPlant(film, transport=transport)
    rng = np.random.default_rng(2)
    x = perturbed_state(p, rng)
    f = p.rhs(0.0, x, p.u0)
    v, lam, _ = p.split(x)
    L = np.array([s.length for s in film.spans])
    if transport == "kinematic":  # Eq. 12 with fixed rollers
        expected = lam * (v[1:] - v[:-1]) / L
    else:  # d/dt (L/λ_j) = v_j/λ_{j-1} - v_{j+1}/λ_j: unstretched length balance
        lam_in = np.concatenate(([p.law.stretch(film.wound_tension)], lam[:-1]))
        expected = -(lam**2) / L * (v[:-1] / lam_in - v[1:] / lam)
    np.testing.assert_allclose(f[p._lam], expected, rtol=1e-12, atol=1e-18)


def damped(base: dict, per_speed: float = 1.0) -> dict:
    """``base`` with a Kelvin-Voigt web whose damping tension at a speed difference of
    ``per_speed`` × the line speed across the shortest span is the smallest setpoint:
    c = t_min L_min / (per_speed v)."""
    out = dict(base)
    t_min = min(s["tension"] for s in base["spans"] if "tension" in s)
    L_min = min(s["length"] for s in base["spans"])
    out["web"] = {**base["web"], "damping": t_min * L_min / (per_speed * base["speed"])}
    return out


@pytest.mark.parametrize("base", [FILM, NONWOVEN, damped(FILM), damped(NONWOVEN)],
                         ids=["film", "nonwoven", "film-damped", "nonwoven-damped"])
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("roll", ["momentum", "paper"])
def test_jacobians_match_central_differences(base, law, transport, roll):
    line = build(base, wound_tension=3.0, roll_equation=roll)
    p = NonlinearPlant(line, material=law, transport=transport)
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = perturbed_state(p, rng)
        u = p.u0 * (1 + 0.3 * rng.standard_normal(p.n_inputs))
        d = 0.02 * rng.standard_normal(p.n_rollers)
        ja = p.jacobian(0.0, x, u, d)
        jn = numeric_jacobian(lambda y: p.rhs(0.0, y, u, d), x)
        scale = np.abs(ja).max(axis=1, keepdims=True) + 1e-300
        np.testing.assert_allclose(ja / scale, jn / scale, atol=2e-7, rtol=0)
        jb = numeric_jacobian(lambda w: p.rhs(0.0, x, w, d), u)
        np.testing.assert_allclose(p.input_jacobian(0.0, x, u), jb, rtol=1e-7, atol=1e-12)
        jd = numeric_jacobian(lambda w: p.rhs(0.0, x, u, w), d)
        np.testing.assert_allclose(p.disturbance_jacobian(0.0, x), jd, rtol=1e-7, atol=1e-12)


def test_jacobian_checker_catches_a_wrong_entry(film):
    """The tolerance above is tight enough to see a 1e-4 relative error in one entry."""
    p = NonlinearPlant(film)
    x = perturbed_state(p, np.random.default_rng(4))
    ja = p.jacobian(0.0, x, p.u0)
    jn = numeric_jacobian(lambda y: p.rhs(0.0, y, p.u0), x)
    i, j = p.state_index("v_lead"), p.state_index("lambda_s2")
    ja[i, j] *= 1 + 1e-4
    scale = np.abs(ja).max(axis=1, keepdims=True)
    assert np.abs(ja / scale - jn / scale).max() > 2e-7


def test_names_and_layout(film):
    p = NonlinearPlant(film)
    assert p.state_names == (
        "v_unwind", "v_idler1", "v_lead", "v_rewind", "lambda_s1", "lambda_s2", "lambda_s3", "R_unwind", "R_rewind",
    )
    assert p.input_names == ("u_unwind", "u_lead", "u_rewind")
    assert p.disturbance_names == ("d_unwind", "d_idler1", "d_lead", "d_rewind")
    assert p.x0.shape == (9,) and p.u0.shape == (3,)
    s = p.signals(p.x0)
    assert s["t_s1"] == pytest.approx(14.0, rel=1e-12) and s["t_s2"] > 14.0
    assert p.state_vector({"v_lead": 2.0})[2] == 2.0


def _held_speed_response(line, transport, v_up, v_down, t_end, law="hookean"):
    """Integrate one span's stretch with the roller speeds held (plant rhs, speeds frozen)."""
    p = NonlinearPlant(line, material=law, transport=transport)
    x = p.x0.copy()
    x[0], x[1] = v_up, v_down
    j = p.state_index("lambda_s1")

    def f(t, y):
        z = x.copy()
        z[j] = y[0]
        return [p.rhs(t, z, p.u0)[j]]

    sol = solve_ivp(f, (0.0, t_end), [p.x0[j]], rtol=1e-11, atol=1e-14, dense_output=True)
    return p, sol


TWO_ROLL = {
    "name": "two-roll",
    "web": {"material": "hookean", "youngs_modulus": 2.0e9, "width": 0.2, "thickness": 2.0e-5, "density": 1000},
    "speed": 2.0,
    "rollers": [
        {"name": "unwind", "kind": "unwind", "core_radius": 0.04, "radius": 0.1, "inertia": 0.01, "friction": 1e-3},
        {"name": "rewind", "kind": "rewind", "core_radius": 0.04, "radius": 0.05, "inertia": 0.01, "friction": 1e-3},
    ],
    "spans": [{"name": "s1", "length": 1.5, "tension": 20.0}],
}


def test_mass_balance_speed_step_is_first_order_with_time_constant_L_over_v():
    line = build(TWO_ROLL, transport="mass-balance", wound_tension=5.0)
    EA = line.web.youngs_modulus * line.web.area
    L, v = 1.5, 2.0
    p0 = NonlinearPlant(line, transport="mass-balance")
    v0, v1 = p0.x0[0], p0.x0[1]
    dv = 1e-3 * v1
    p, sol = _held_speed_response(line, "mass-balance", v0, v1 + dv, 20 * L / v)
    lam_w = 1 + 5.0 / EA
    lam0 = p0.x0[p0.state_index("lambda_s1")]
    K = lam_w * (v1 + dv) / v0  # new steady stretch
    r = (v1 + dv) / L  # logistic rate: time constant L / v
    t = np.linspace(0, 20 * L / v, 200)
    closed = K / (1 + (K / lam0 - 1) * np.exp(-r * t))  # exact solution of λ̇ = (λ/L)(v1 - v0 λ/λ_w)
    np.testing.assert_allclose(sol.sol(t)[0], closed, rtol=1e-10)
    # Whitworth/Shelton: first order, τ = L/v, steady change ≈ EA Δv / v
    t_final = EA * (sol.sol(t[-1])[0] - 1)
    assert t_final - 20.0 == pytest.approx(EA * dv / v, rel=0.01)
    at_tau = EA * (sol.sol(L / (v1 + dv))[0] - 1) - 20.0
    assert at_tau / (t_final - 20.0) == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_kinematic_speed_step_integrates_the_speed_difference():
    line = build(TWO_ROLL)
    EA = line.web.youngs_modulus * line.web.area
    L, v = 1.5, 2.0
    dv = 1e-4 * v
    p, sol = _held_speed_response(line, "kinematic", v, v + dv, 10.0)
    lam0 = 1 + 20.0 / EA
    t = np.linspace(0, 10.0, 100)
    # Eq. 12: λ̇/λ = Δv/L  =>  λ = λ0 exp(Δv t / L): no steady state, the tension ramps
    np.testing.assert_allclose(sol.sol(t)[0], lam0 * np.exp(dv * t / L), rtol=1e-10)
    ramp = EA * (sol.sol(t)[0] - lam0)
    assert ramp[-1] == pytest.approx((EA + 20.0) * dv / L * 10.0, rel=1e-3)


@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
def test_wound_area_is_conserved_and_inertia_follows_radius(base):
    line = build(base)
    p = NonlinearPlant(line)
    h = line.web.thickness
    n = p.n_states

    def f(t, y):  # plant state plus the web length that left the unwind and reached the rewind
        dx = p.rhs(t, y[:n], p.u0)
        return np.concatenate((dx, [y[0], y[p.n_rollers - 1]]))

    sol = solve_ivp(f, (0.0, 3.0), np.concatenate((p.x0, [0.0, 0.0])), rtol=1e-11, atol=1e-13, method="LSODA")
    y = sol.y[:, -1]
    R0a, Rna = p.x0[-2], p.x0[-1]
    R0b, Rnb = y[n - 2], y[n - 1]
    out_len, in_len = y[n], y[n + 1]
    assert math.pi * (R0a**2 - R0b**2) == pytest.approx(h * out_len, rel=1e-8)
    assert math.pi * (Rnb**2 - Rna**2) == pytest.approx(h * in_len, rel=1e-8)
    assert R0b < R0a and Rnb > Rna
    # inertia of a wound hollow cylinder: ½ m (R² + r_c²), m = ρ b π (R² - r_c²), plus core and motor
    web = line.web
    for idx, R in ((0, R0b), (line.n_rollers - 1, Rnb)):
        roll = line.rollers[idx]
        mass = web.density * web.width * math.pi * (R**2 - roll.core_radius**2)
        expected = roll.inertia + 0.5 * mass * (R**2 + roll.core_radius**2)
        assert line.roll_inertia(idx, R) == pytest.approx(expected, rel=1e-13)
        J = p._arr.inertias(p.split(y[:n])[2])[idx]
        assert J == pytest.approx(expected, rel=1e-13)


def test_slack_span_has_no_tension_and_the_plant_keeps_going(film):
    p = NonlinearPlant(film)
    x = p.x0.copy()
    x[p.state_index("lambda_s2")] = 0.999
    f = p.rhs(0.0, x, p.u0)
    assert p.tensions(x)[1] == 0.0
    assert np.all(np.isfinite(f))
    jac = p.jacobian(0.0, x, p.u0)
    assert jac[p.state_index("v_idler1"), p.state_index("lambda_s2")] == 0.0


@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
def test_a_free_roll_keeps_its_spin_under_the_momentum_balance(base):
    # no torque, no tension, no friction: J dw/dt = 0 (momentum), while the paper's
    # d(J w)/dt = 0 spins an unwinding roll up at rho b h R v^2 / J (in w: v/R of it per R)
    rollers = [dict(r, friction=0.0) for r in base["rollers"]]
    for roll in ("momentum", "paper"):
        line = build(base, rollers=rollers, roll_equation=roll)
        p = NonlinearPlant(line)
        x = p.x0.copy()
        x[p._lam] = 1.0  # every span slack: no tension on the rolls
        f = p.rhs(0.0, x, np.zeros(p.n_inputs))
        v, _, R = p.split(x)
        for i, side in ((0, -2), (line.n_rollers - 1, -1)):
            w_dot = f[i] / R[i] - v[i] * f[side] / R[i] ** 2  # d(v/R)/dt
            if roll == "momentum":
                assert abs(w_dot) <= 1e-12 * v[i] / R[i]
            else:
                web = line.web
                r = line.rollers[i]
                J = r.inertia + math.pi / 2 * web.density * web.width * (R[i] ** 4 - r.core_radius**4)
                Jdot = 2 * math.pi * web.density * web.width * R[i] ** 3 * f[side]
                assert w_dot == pytest.approx(-Jdot * (v[i] / R[i]) / J, rel=1e-10)
