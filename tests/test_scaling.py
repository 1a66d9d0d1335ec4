"""Scaled parameters: the scaled equations (paper Eqs. 23-26) rebuilt from them reproduce
the physical plant, and the closed forms the paper gives."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from lines import FILM, NONWOVEN, build
from tensionctl import NeoHookean, NonlinearPlant, ScalingError, scaled_parameters


@pytest.mark.parametrize("roll", ["paper", "momentum"])
@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
def test_scaled_equations_reproduce_the_physical_plant(base, roll):
    line = build(base, roll_equation=roll)
    sp = scaled_parameters(line)
    p = NonlinearPlant(line)  # kinematic transport, Neo-Hookean: the paper's model
    rng = np.random.default_rng(5)
    x = p.x0.copy()
    x[p._v] *= 1 + 0.02 * rng.standard_normal(p.n_rollers)
    x[p._lam] = 1 + (x[p._lam] - 1) * (1 + 0.2 * rng.random(p.n_spans))
    x[-2:] *= 1.05
    u = p.u0 * (1 + 0.1 * rng.standard_normal(p.n_inputs))
    f = p.rhs(0.0, x, u)
    v, lam, R = p.split(x)
    vt = v / sp.v_ref
    tt = p.tensions(x) / sp.t_ref
    u_of = dict(zip([line.rollers[i].name for i in line.driven], u))
    n = line.n_rollers - 1
    for i, r in enumerate(line.rollers):
        q = sp.rollers[r.name]
        dvt = f[i] / sp.v_ref
        if i == 0:  # Eq. 23 with ψ, ξ at the state's radius
            Rt = R[0] / r.core_radius
            psi = (q.k * (Rt**4 - 1) + 1) / Rt
            xi = (q.k * (3 * Rt**4 + 1) - 1) / Rt**3 if roll == "paper" else -psi / Rt**2
            rhs = -vt[0] / Rt + q.tau * q.beta / q.phi * xi * vt[0] ** 2 + q.alpha * Rt * tt[0] + q.omega * u_of[r.name]
            lhs = q.tau * psi * dvt
        elif i == n:  # rewind (MODEL.md)
            Rt = R[n] / r.core_radius
            psi = (q.k * (Rt**4 - 1) + 1) / Rt
            xi = (q.k * (3 * Rt**4 + 1) - 1) / Rt**3 if roll == "paper" else -psi / Rt**2
            rhs = -vt[n] / Rt - q.tau * q.beta / q.phi * xi * vt[n] ** 2 - q.alpha * Rt * tt[-1] + q.omega * u_of[r.name]
            lhs = q.tau * psi * dvt
        else:  # Eq. 25
            lhs = q.tau * dvt + vt[i]
            rhs = q.alpha * (tt[i] - tt[i - 1]) + (q.omega * u_of[r.name] if r.is_driven else 0.0)
        assert lhs == pytest.approx(rhs, rel=1e-10, abs=1e-12 * max(1.0, abs(rhs)))
    # Eq. 26: γ dt̃/dt = κ (ṽ_i - ṽ_{i-1}), κ at the state's stretch (Eq. 26 numerator)
    nh = NeoHookean(line.web.youngs_modulus, line.web.area)
    dtt = nh.stiffness(lam) * f[p._lam] / sp.t_ref
    for j, s in enumerate(line.spans):
        g = sp.spans[s.name].gamma
        kappa = nh.kappa(lam[j], sp.lambda_ref)
        assert g * dtt[j] == pytest.approx(kappa * (vt[j + 1] - vt[j]), rel=1e-9)
    # Eq. 24: φ dR̃/dt = -β ṽ / R̃
    q0 = sp.rollers[line.rollers[0].name]
    Rt0 = R[0] / line.rollers[0].core_radius
    assert q0.phi * f[-2] / line.rollers[0].core_radius == pytest.approx(-q0.beta * vt[0] / Rt0, rel=1e-12)


def test_roll_parameters_reduce_to_the_seeds_solid_core_form(film):
    # ρ̄0 J̄0 with a solid core of density ρ_r and width b_r: J_r = (π/2) ρ_r b_r r0⁴
    sp = scaled_parameters(film)
    web, roll = film.web, film.rollers[0]
    rho_r, b_r = 2700.0, 0.32
    J_r = math.pi / 2 * rho_r * b_r * roll.core_radius**4
    J_m = roll.inertia - J_r
    assert J_m > 0
    rho_bar, J_bar = web.density * web.width / (rho_r * b_r), J_r / (J_r + J_m)
    assert sp.rollers["unwind"].k == pytest.approx(rho_bar * J_bar, rel=1e-13)
    p = sp.rollers["unwind"]
    assert p.tau == roll.inertia / roll.friction
    assert p.alpha == pytest.approx(14.0 * roll.core_radius**2 / (roll.friction * 1.0), rel=1e-14)
    assert p.omega == pytest.approx(roll.core_radius / (roll.friction * 1.0), rel=1e-14)
    assert p.phi == pytest.approx(2 * math.pi * roll.core_radius, rel=1e-14)
    assert p.beta == web.thickness / roll.core_radius
    assert sp.rollers["idler1"].omega is None


def test_reference_defaults_and_kappa_bar(nonwoven):
    sp = scaled_parameters(nonwoven)
    assert sp.t_ref == 120.0 and sp.v_ref == 0.8
    c = sp.spans["c"]  # the span at t_ref: Eq. 32 / 33 exactly
    assert c.t_tilde == 1.0
    assert c.kappa_bar == pytest.approx(nonwoven.web.law("neo-hookean").kappa_bar(sp.lambda_ref), rel=1e-14)
    assert c.kappa_bar_star == pytest.approx(nonwoven.web.law("hookean").kappa_bar(sp.lambda_ref_star), rel=1e-14)
    assert c.relative_difference > 0.3  # large strain: the laws differ a lot
    sp2 = scaled_parameters(nonwoven, t_ref=60.0, v_ref=1.6)
    assert sp2.spans["d"].t_tilde == 1.0 and sp2.spans["c"].t_tilde == 2.0
    assert sp2.spans["a"].gamma == pytest.approx(1.0 / 1.6)


def test_frictionless_roller_has_no_scaled_form_but_the_plant_works():
    data = copy.deepcopy(FILM)
    data["rollers"][1]["friction"] = 0.0
    line = build(data)
    with pytest.raises(ScalingError, match="idler1.*zero bearing friction.*no scaled form"):
        scaled_parameters(line)
    p = NonlinearPlant(line)
    assert np.abs(p.rhs(0.0, p.x0, p.u0)[:-2]).max() < 1e-9  # m/s², 1/s; a 1e-6 torque error gives ~1e-5
    with pytest.raises(ScalingError, match="t_ref must be positive"):
        scaled_parameters(build(FILM), t_ref=-1.0)
