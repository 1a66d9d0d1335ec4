"""MPC: constraints hold on the predicted trajectory, OSQP agrees with the cvxpy formulation,
reference steps are tracked without offset on the linear model."""

from __future__ import annotations

import numpy as np
import pytest

from lines import NONWOVEN, build
from tensionctl.design import MPCSettings, cvxpy_problem, design_mpc


@pytest.fixture(scope="module")
def line4():
    return build(NONWOVEN, master="master")  # unwind, master, pull1, pull2, rewind: 5 zones


def _simulate(ctrl, r, steps, disturbance=None, x0=None):
    """Closed loop on the controller's own discrete linear model (deviations)."""
    y_op = ctrl.measurements_at_operating_point()
    x = np.zeros(ctrl.n) if x0 is None else x0
    d = np.zeros(ctrl.m) if disturbance is None else disturbance
    for _ in range(steps):
        u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
        x = ctrl.Ad @ x + ctrl.Bd @ (u - ctrl.u0 + d)
    return x


def test_reference_step_is_tracked_without_offset(line4):
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=20), line4)
    r = ctrl.references_at_operating_point()
    r[1] *= 1.05  # +5 % on the second tension zone
    d = 0.01 * np.ones(ctrl.m)  # constant torque disturbance: removed by the disturbance model
    x = _simulate(ctrl, r, 1500, disturbance=d)
    y = ctrl.Cy @ (x + ctrl.x_op)
    target = np.concatenate([r[:-1], [r[-1] * ctrl.ff.speed_ratio[line4.master_index]]])
    np.testing.assert_allclose(y, target, rtol=1e-4)
    assert ctrl.info.failed_steps == 0


def test_constraints_hold_on_the_predicted_trajectory(line4):
    # limits 1.3 × the steady inputs: tight enough to bind during a large step
    limits = {"unwind": 6.9, "master": 3.2, "pull1": 1.0, "pull2": 4.7, "rewind": 6.3}
    settings = MPCSettings(name="mpc", sample_time=0.01, horizon=20, eps=1e-6, max_iter=20000,
                           torque_limits=limits, tension_band=(0.8, 1.2))
    ctrl = design_mpc(settings, line4)
    r = ctrl.references_at_operating_point()
    r[0] *= 1.5  # asks for more than the band allows: the band and the torque limits bind
    y_op = ctrl.measurements_at_operating_point()
    x = np.zeros(ctrl.n)
    for _ in range(60):
        u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
        x = ctrl.Ad @ x + ctrl.Bd @ (u - ctrl.u0)
        p = ctrl.prediction
        tol = 1e-4  # OSQP tolerance, scaled units
        assert np.all(np.abs(p.u) <= ctrl.limits * (1 + tol))
        lo, hi = ctrl.band
        xs = p.x / ctrl.scale
        assert np.all(xs >= lo - p.slack - tol) and np.all(xs <= hi + p.slack + tol)
    t0 = ctrl.model.states.index("t_a")
    assert p.x[:, t0].max() <= 1.2 * line4.spans[0].tension * (1 + 1e-3)  # the band caps the step


def test_osqp_and_cvxpy_give_the_same_solution(line4):
    import cvxpy as cp

    # OSQP's answer converges on the interior-point one as its tolerance shrinks (measured:
    # 8e-2 at eps 1e-5, 1e-2 at 1e-7, 4e-5 at 1e-9, 4e-6 at 1e-10, scaled inputs)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, eps=1e-10, max_iter=400000,
                                  solver="osqp"), line4)
    rng = np.random.default_rng(7)
    x0 = 0.02 * rng.standard_normal(ctrl.n)
    d = 1e-3 * rng.standard_normal(ctrl.n)
    u_last = 0.05 * rng.standard_normal(ctrl.m)
    y_ref = 0.05 * rng.standard_normal(len(ctrl.tracked)) / ctrl.scale[[ctrl.model.states.index(t) for t in ctrl.tracked]]
    q, l, u = ctrl.qp_vectors(x0, d, u_last, y_ref)
    ctrl.solver.update(q=q, l=l, u=u)
    res = ctrl.solver.solve(raise_error=False)
    assert str(res.info.status) == "solved"
    prob, par, (X, U, eps) = cvxpy_problem(ctrl)
    par["x0"].value, par["d"].value, par["u_last"].value, par["y_ref"].value = x0, d, u_last, y_ref
    assert prob.is_dpp()
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    nX, nU, nE = ctrl._sizes
    U_osqp = res.x[nX : nX + nU].reshape(ctrl.horizon, ctrl.m)
    np.testing.assert_allclose(U_osqp, U.value, atol=2e-5)
    # same optimum: OSQP's objective lacks the constant y_ref'Q y_ref per step and u_last'R u_last
    const = ctrl.horizon * y_ref @ ctrl.Qy @ y_ref + u_last @ ctrl.Rd_s @ u_last
    assert res.info.obj_val + const == pytest.approx(prob.value, rel=1e-6, abs=1e-9)


def test_closed_loop_first_move_agrees_with_cvxpy(line4):
    """Every step of a closed-loop run (warm starts and all) applies the first move of the cvxpy
    problem, solved by Clarabel, for the estimate the step used."""
    import cvxpy as cp

    eps = 1e-6
    # the weights as given (guard_margins off): the tolerance below is measured at input_rate_weight 1e-2
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, eps=eps, max_iter=200000, solver="osqp",
                                  guard_margins=False), line4)
    prob, par, (X, U, _) = cvxpy_problem(ctrl)
    y_op, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    # OSQP stops on residuals relative to the largest cost terms: the soft-band penalty (100)
    # lets the dual residual reach ~100 eps and the input-rate weight (1e-2) turns that into an
    # input error of up to ~1e4 eps (measured: largest 1.5e-3 of the limit at eps 1e-6)
    tol = ctrl.settings.soft_penalty / ctrl.settings.input_rate_weight * eps
    x = np.zeros(ctrl.n)
    moves = []
    for k in range(40):
        r = r0.copy()
        if k >= 5:
            r[1] *= 1.05  # setpoint step on the second tension zone
        u_last = ctrl._u_prev.copy()
        u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
        par["x0"].value, par["d"].value, par["u_last"].value, par["y_ref"].value = (
            ctrl._x_prev, ctrl._d, u_last, ctrl._y_ref(r))
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        first = ctrl.prediction.u[0]
        np.testing.assert_allclose(first, U.value[0] * ctrl.limits + ctrl.u0, rtol=0, atol=tol * ctrl.limits.max(),
                                   err_msg=f"step {k}")
        moves.append(first)
        x = ctrl.Ad @ x + ctrl.Bd @ (u - ctrl.u0)
    assert ctrl.info.failed_steps == 0
    assert np.ptp(moves, axis=0).max() > 10 * tol * ctrl.limits.max()  # the step moved the inputs


def test_unconstrained_law_equals_the_linear_form(line4):
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, eps=1e-10, max_iter=200000,
                                  tension_band=(0.01, 100.0), speed_band=(0.0, 100.0)), line4)
    ss = ctrl.as_statespace()
    rng = np.random.default_rng(1)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    n = len(y0) - 2
    z = np.zeros(ss.nstates)
    ctrl.step(y0, r0)  # first step primes the estimator at the operating point
    z = ss.A @ z + ss.B @ np.zeros(ss.ninputs)
    for _ in range(30):
        dy = 1e-4 * rng.standard_normal(n) * ctrl.scale
        dr = 1e-4 * rng.standard_normal(len(r0)) * np.abs(r0)
        u = ctrl.step(np.concatenate([y0[:n] + dy, y0[-2:]]), r0 + dr)
        w = np.concatenate([dy, dr])
        np.testing.assert_allclose(u - ctrl.u0, ss.C @ z + ss.D @ w, atol=1e-6 * ctrl.limits.max())
        z = ss.A @ z + ss.B @ w
