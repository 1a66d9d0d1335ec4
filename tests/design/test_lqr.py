"""LQR: Riccati residuals, closed-loop eigenvalues per zone and for the whole line,
consistency of the sampled step with the linear form."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lines import FILM, build
from tensionctl import load_line
from tensionctl.design import LQRSettings, design_lqr, interconnected_check

DESIGNS = sorted((Path(__file__).resolve().parents[2] / "designs").glob("*.yaml"))
LQR_LINES = DESIGNS
"""The shipped lines an LQR designs on: all of them, the dancer lines (a held and a spring-loaded
carriage, its position and speed in the unwind zone's block) included."""
STRONGLY_COUPLED = {"foil-5span"}
"""Lines whose web couples the zones strongly: on the stiff foil the decentralised continuous
LQR's slowest mode decays at under half the rate of its blocks' (continuous: -0.62 against -1.33 1/s)."""


@pytest.mark.parametrize("path", LQR_LINES, ids=lambda p: p.stem)
@pytest.mark.parametrize("structure", ["decentralised", "centralised"])
@pytest.mark.parametrize("Ts", [None, 1e-3], ids=["continuous", "1kHz"])
def test_riccati_and_closed_loop_eigenvalues(path, structure, Ts):
    line = load_line(path)
    ctrl = design_lqr(LQRSettings(name="lqr", structure=structure, sample_time=Ts), line)
    for d in ctrl.designs:
        # the solver's own accuracy: relative residual near machine precision times conditioning
        assert d.riccati_residual() < 1e-8, (d.block, d.radius)
        ev = d.closed_loop_eigenvalues()
        if Ts:
            assert np.abs(ev).max() < 1.0
        else:
            assert ev.real.max() < 0.0
    check = interconnected_check(ctrl)
    assert check.stable, check
    if path.stem in STRONGLY_COUPLED and structure == "decentralised":
        assert not check.couplings_benign, check  # the finding that makes the line a tuning case
    else:
        assert check.couplings_benign, check


def test_decentralised_blocks_are_the_zones_and_scheduled(nonwoven):
    ctrl = design_lqr(LQRSettings(name="lqr", schedule_points=4), nonwoven)
    assert [b.name for b in ctrl.blocks] == [z.name for z in nonwoven.zones]
    unwind = ctrl.blocks[0]
    assert unwind.roll == "unwind" and unwind.K.shape == (4, 1, 3)
    assert unwind.integrals == ("t_a",)
    assert ctrl.blocks[1].integrals == ("v_master",)
    assert not np.allclose(unwind.K[0], unwind.K[-1])  # the roll's inertia changes the gain


def test_hookean_design_on_a_neo_hookean_plant_at_large_strain(nonwoven):
    hk = design_lqr(LQRSettings(name="lqr", material="hookean"), nonwoven)
    check = interconnected_check(hk, plant_material="neo-hookean")
    assert check.stable  # the paper's point is a different model, not necessarily instability


@pytest.mark.parametrize("structure", ["decentralised", "centralised"])
def test_sampled_step_equals_the_linear_form(structure):
    line = build(FILM)
    ctrl = design_lqr(LQRSettings(name="lqr", structure=structure, feedforward=False, schedule_points=1), line)
    ctrl.limits = ctrl.limits * 1e6
    rng = np.random.default_rng(3)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    ss = ctrl.as_statespace()
    x = np.zeros(ss.nstates)
    n = len(y0) - 2
    for _ in range(100):
        dy = 1e-3 * rng.standard_normal(n) * np.abs(y0[:n])
        dr = 1e-3 * rng.standard_normal(len(r0)) * np.abs(r0)
        u = ctrl.step(np.concatenate([y0[:n] + dy, y0[-2:]]), r0 + dr)
        w = np.concatenate([dy, dr])
        np.testing.assert_allclose(u - ctrl.u0, ss.C @ x + ss.D @ w, rtol=1e-9, atol=1e-12)
        x = ss.A @ x + ss.B @ w


def test_integral_action_removes_offset_on_the_linear_model(film):
    """A tension setpoint step on the discrete linear plant settles with zero error."""
    from tensionctl.linear import linearize

    ctrl = design_lqr(LQRSettings(name="lqr", sample_time=1e-3), film)
    model = linearize(film, material=ctrl.material)
    dm = model.discretize(1e-3)
    m = len(model.inputs)
    x = np.zeros(model.n_states)  # deviations, model state order == controller measurement order
    r = ctrl.references_at_operating_point()
    r[0] += 1.0  # +1 N on the unwind zone
    y_op = ctrl.measurements_at_operating_point()
    d = np.zeros(m)
    d[0] = 0.02  # and a constant torque disturbance on the unwind
    for _ in range(20000):
        u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
        x = dm.Ad @ x + dm.Bd[:, :m] @ (u - ctrl.u0 + d)
    t1 = model.states.index("t_" + film.spans[0].name)
    assert x[t1] == pytest.approx(1.0, abs=1e-6)
    assert x[model.states.index(f"v_{film.master}")] == pytest.approx(0.0, abs=1e-9)
