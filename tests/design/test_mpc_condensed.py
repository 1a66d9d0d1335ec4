"""The condensed MPC QP (solver: daqp): its prediction matrices equal the stacked sparse QP's, its
first move equals an independent tight-tolerance reference (Clarabel on the cvxpy problem) on
sequences without active constraints, with torque limits binding, and on the nonwoven design;
hot and cold starts agree; failed solves are reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lines import NONWOVEN, build
from tensionctl.design import MPCSettings, cvxpy_problem, design_controller, design_mpc, load_design
from tensionctl.design.base import DesignError
from tensionctl.design.mpc import prediction_matrices

cp = pytest.importorskip("cvxpy")
pytest.importorskip("daqp")

TOL = 1e-8
"""The goal: the first move within 1e-8 of the torque limit of the reference."""

CLARABEL = {"solver": "CLARABEL", "tol_gap_abs": 1e-14, "tol_gap_rel": 1e-14, "tol_feas": 1e-14, "max_iter": 500}
"""Clarabel's tolerances. Its first move converges on the condensed QP's as they shrink (measured, a
step of the bound-active sequence, scaled inputs: 7e-6 at 1e-8, 1.2e-6 at 1e-10, 1.3e-8 at 1e-12,
2e-10 at 1e-14): at 1e-14 the reference is 50 times tighter than the 1e-8 asked of the QP."""

DESIGNS = Path(__file__).resolve().parents[2] / "designs"


@pytest.fixture(scope="module")
def line4():
    return build(NONWOVEN, master="master")


def _tight_limits(ctrl, factor=1.3):
    """Torque limits ``factor`` × each steady input (at least 0.05): bind in any large move."""
    return {name[2:]: float(max(factor * abs(u), 0.05)) for name, u in zip(ctrl.input_names, ctrl.u0)}


def _closed_loop(ctrl, refs, steps):
    """Closed loop on the controller's own discrete model; yields (step, u_last, r) after each step."""
    y_op = ctrl.measurements_at_operating_point()
    x = np.zeros(ctrl.n)
    for k in range(steps):
        r = refs(k)
        u_last = ctrl._u_prev.copy()
        u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
        yield k, u_last, r
        x = ctrl.Ad @ x + ctrl.Bd @ (u - ctrl.u0)


def _check_against_clarabel(ctrl, refs, steps, every=1):
    """Every ``every``-th step's first move against Clarabel on the cvxpy problem; returns the
    share of checked steps where a torque limit binds on the plan and how the steps were solved."""
    prob, par, (X, U, _) = cvxpy_problem(ctrl)
    binding, sources = [], []
    for k, u_last, r in _closed_loop(ctrl, refs, steps):
        sources.append(ctrl.qp.last_source)
        if k % every:
            continue
        par["x0"].value, par["d"].value, par["u_last"].value, par["y_ref"].value = (
            ctrl._x_prev, ctrl._d, u_last, ctrl._y_ref(r))
        prob.solve(**CLARABEL)
        assert prob.status == "optimal"
        first = ctrl.prediction.u[0]
        np.testing.assert_allclose(first, U.value[0] * ctrl.limits + ctrl.u0, rtol=0, atol=TOL * ctrl.limits.max(),
                                   err_msg=f"step {k}")
        p = ctrl.prediction
        binding.append(bool(np.any(np.abs(np.abs(p.u) - ctrl.limits) <= 1e-9 * ctrl.limits)))
    assert ctrl.info.failed_steps == 0
    return float(np.mean(binding)), sources


def test_prediction_matrices_equal_the_stacked_sparse_equalities(line4):
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=12), line4)
    Fx, Fd, H = prediction_matrices(ctrl.As, ctrl.Bs, ctrl.horizon)
    rng = np.random.default_rng(3)
    x0, d = rng.standard_normal(ctrl.n), rng.standard_normal(ctrl.n)
    U = rng.standard_normal(ctrl.horizon * ctrl.m)
    X = Fx @ x0 + Fd @ d + H @ U
    # the sparse QP's equality rows, A_eq [X; U; ε] = rhs (from qp_vectors), hold for this X
    nX, nU, nE = ctrl._sizes
    q, lo, hi = ctrl.qp_vectors(x0, d, np.zeros(ctrl.m), np.zeros(len(ctrl.tracked)))
    z = np.concatenate([X, U, np.zeros(nE)])
    residual = ctrl.A_qp[:nX] @ z - lo[:nX]
    assert np.abs(residual).max() <= 1e-12 * max(1.0, np.abs(X).max())
    np.testing.assert_array_equal(lo[:nX], hi[:nX])
    # and the condensed cost is the sparse one with X substituted (same minimiser)
    qp = ctrl.qp
    p = np.concatenate([x0, d, 0.1 * rng.standard_normal(ctrl.m), rng.standard_normal(len(ctrl.tracked))])
    q, _, _ = ctrl.qp_vectors(p[: ctrl.n], p[ctrl.n : 2 * ctrl.n], p[2 * ctrl.n : 2 * ctrl.n + ctrl.m],
                              p[2 * ctrl.n + ctrl.m :])
    eps = np.abs(rng.standard_normal(nE))
    zc = np.concatenate([U, eps])
    Xp = qp.states(p, zc)
    zs = np.concatenate([Xp, U, eps])
    sparse = 0.5 * zs @ (ctrl.P_qp @ zs) + q @ zs
    condensed = 0.5 * zc @ qp.Hc @ zc + (qp.G @ p + qp.g) @ zc
    z0 = np.concatenate([qp.states(p, np.zeros_like(zc)), np.zeros(nU + nE)])
    constant = 0.5 * z0 @ (ctrl.P_qp @ z0) + q @ z0  # the cost at U = 0, ε = 0: no decision variable in it
    assert condensed + constant == pytest.approx(sparse, rel=1e-11, abs=1e-11)


def test_first_move_is_exact_without_active_constraints(line4):
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15), line4)
    r0 = ctrl.references_at_operating_point()

    def refs(k):
        r = r0.copy()
        if k >= 5:
            r[1] *= 1.05
        return r

    binding, sources = _check_against_clarabel(ctrl, refs, 40)
    assert binding == 0.0
    assert sources.count("region") >= 30  # the unconstrained law's region held (the test is exercised)


@pytest.mark.parametrize("path", ["dual", "daqp"])
def test_first_move_is_exact_with_torque_limits_binding(line4, path):
    # "dual": the compiled dual active-set solve where the last active set's test fails (the
    # default); "daqp": without it, DAQP solves those steps (as where the dual solve fails)
    base = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15), line4)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, torque_limits=_tight_limits(base)), line4)
    r0 = ctrl.references_at_operating_point()
    if path == "daqp":
        ctrl.qp._dual = None

    def refs(k):  # a square wave on two zones: the limits bind while the tensions move
        r = r0.copy()
        r[0] *= 1 + 0.1 * np.sign(np.sin(2 * np.pi * k / 30))
        r[1] *= 1 - 0.1 * np.sign(np.sin(2 * np.pi * k / 22))
        return r

    binding, sources = _check_against_clarabel(ctrl, refs, 60)
    assert binding >= 0.5  # the sequence binds the limits
    assert path in sources and "region" in sources  # both ways of solving are checked
    assert ({"dual", "daqp"} - {path}).isdisjoint(sources)


def test_a_failed_dual_solve_falls_back_to_daqp(line4):
    from tensionctl.design.mpc import _dual

    base = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15), line4)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, torque_limits=_tight_limits(base)), line4)
    r0 = ctrl.references_at_operating_point()
    calls = []

    def failing(*args):
        calls.append(1)
        return _dual.FAILED, 0, 0

    ctrl.qp._dual = failing
    binding, sources = _check_against_clarabel(ctrl, lambda k: r0 * (1.1 if k % 20 < 10 else 0.9), 30, every=3)
    assert binding > 0 and calls and sources.count("daqp") == len(calls) and "dual" not in sources


def test_the_compiled_region_test_equals_its_numpy_form(line4):
    # the active-set test of each step's region (compiled, multipliers by the triangular solves of
    # W_SS's Cholesky factor) against its numpy form (without numba: scipy's cho_solve) on the
    # binding square wave: the same verdict, the same solution
    base = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15), line4)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, torque_limits=_tight_limits(base)), line4)
    r0 = ctrl.references_at_operating_point()
    qp, held, failed, region = ctrl.qp, 0, 0, None
    for _ in _closed_loop(ctrl, lambda k: r0 * (1.1 if k % 20 < 10 else 0.9), 60):
        # the region this step started from, on this step's data (it fails where the set moved)
        tested, region, p = region, qp._region, ctrl._p
        if tested is None:
            continue
        a, b = qp._test(tested, p), qp._test_numpy(tested, p)
        assert (a is None) == (b is None)
        if a is not None:
            held += 1
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        else:
            failed += 1
        np.testing.assert_allclose(tested.L @ tested.L.T, qp.W[np.ix_(tested.rows, tested.rows)], rtol=1e-12)
    assert held and failed  # both verdicts seen


def test_the_compiled_dual_solve_equals_its_python_form(line4):
    # the kernel as plain Python (its loops run by the interpreter) on the data of steps where the
    # last active set's test failed, from the active set the compiled solve started from
    from tensionctl.design.mpc import _dual

    base = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15), line4)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, torque_limits=_tight_limits(base)), line4)
    r0 = ctrl.references_at_operating_point()
    qp = ctrl.qp
    compiled, seen = qp._dual, []

    def both(*args):
        out = compiled(*args)
        S = args[9]
        if len(seen) < 3 and out[0] == _dual.OK:
            args2 = list(args)
            args2[9], args2[10] = seen_start[0].copy(), seen_start[1].copy()
            args2[12] = False  # fresh work arrays: no factor kept
            work = [np.zeros_like(w) for w in args[16:]]
            res = _dual.dual_active_set(*args2[:16], *work)
            seen.append((out, S[: out[1]].copy(), args[-1].copy(), res, args2[9][: res[1]], work[-1]))
        return out

    def start(*args):
        seen_start[:] = [args[9].copy(), args[10].copy()]
        return both(*args)

    seen_start = [None, None]
    qp._dual = start
    for _ in _closed_loop(ctrl, lambda k: r0 * (1.1 if k % 20 < 10 else 0.9), 40):
        if len(seen) >= 3:
            break
    assert len(seen) == 3
    for (code, n, its), rows, z, (code2, n2, its2), rows2, z2 in seen:
        assert (code, n, its) == (code2, n2, its2)
        np.testing.assert_array_equal(rows, rows2)
        np.testing.assert_allclose(z, z2, rtol=0, atol=1e-12)  # the kept factor against a fresh one


def test_first_move_is_exact_on_the_nonwoven_design():
    design = load_design(DESIGNS / "nonwoven-large-strain.yaml")
    ctrl = design_controller(design.controller("mpc"), design.line)
    r0 = ctrl.references_at_operating_point()

    def refs(k):
        r = r0.copy()
        if k >= 3:
            r[0] *= 1.3  # a large step on the unwind zone
        return r

    _check_against_clarabel(ctrl, refs, 30, every=3)


def test_hot_start_gives_the_cold_start_solution(line4):
    base = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15), line4)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, torque_limits=_tight_limits(base)), line4)
    r0 = ctrl.references_at_operating_point()
    ref = design_mpc(ctrl.settings, line4).qp  # a second QP, solved cold every time
    checked = 0
    for k, _, _ in _closed_loop(ctrl, lambda k: r0 * (1.1 if k % 20 < 10 else 0.95), 40):
        p = ctrl._solution.p
        z_cold, status = ref.solve(p, hot=False)
        assert status == "solved" and ref.last_source == "daqp"
        np.testing.assert_allclose(ctrl._solution.z, z_cold, rtol=0, atol=1e-10)
        checked += ref.iterations > 1
    assert checked > 10  # cold solves that had to find an active set


def test_a_failed_solve_is_reported_and_the_input_held(line4):
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=15, max_iter=10), line4)
    y_op, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    u_first = ctrl.step(y_op, r0)
    assert ctrl.info.status == "solved" and ctrl.info.failed_steps == 0
    # a measurement that is not a number: no QP solve, the last input held and the step counted
    bad = y_op.copy()
    bad[0] = np.nan
    u = ctrl.step(bad, r0)
    assert ctrl.info.status == "non-finite data" and ctrl.info.failed_steps == 1
    np.testing.assert_array_equal(u, u_first)
    assert ctrl.prediction is None
    # an iteration limit DAQP cannot meet: a cold solve of a far-away state with 10 iterations
    ctrl.reset()
    far = y_op.copy()
    far[: ctrl.n] += 0.5 * ctrl.scale
    qp = ctrl.qp
    p = np.concatenate([(far[: ctrl.n] - ctrl.x_op) / ctrl.scale, np.zeros(ctrl.n), np.zeros(ctrl.m),
                        np.zeros(len(ctrl.tracked))])
    z, status = qp.solve(p, hot=False)
    assert z is None and status == "maximum iterations reached"


def test_a_missing_solver_is_a_design_error(line4, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "daqp" else real(name, *a))
    with pytest.raises(DesignError, match="solver 'daqp' is not installed") as info:
        design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=10, solver="daqp"), line4)
    assert info.value.field == "solver"
    design_mpc(MPCSettings(name="mpc", sample_time=0.01, horizon=10, solver="osqp"), line4)  # OSQP still works


def test_first_move_is_exact_on_a_generated_line_with_binding_limits():
    """A line none of the designs tuned for (the benchmark's generator: 7 spans, alternating idle
    and driven rollers, a stiff film), limits that bind on a setpoint square wave: the DAQP step's
    first move equals Clarabel's on every step."""
    from tensionctl.studies.bench import generated_line

    line = generated_line(7)
    # the weights as given (guard_margins off): this holds the solver, on a law whose limits bind often
    base = design_mpc(MPCSettings(name="mpc", sample_time=0.005, horizon=12, guard_margins=False), line)
    ctrl = design_mpc(MPCSettings(name="mpc", sample_time=0.005, horizon=12, torque_limits=_tight_limits(base),
                                  guard_margins=False), line)
    r0 = ctrl.references_at_operating_point()

    def refs(k):
        r = r0.copy()
        r[0] *= 1 + 0.15 * np.sign(np.sin(2 * np.pi * k / 24))
        return r

    binding, sources = _check_against_clarabel(ctrl, refs, 48)
    assert binding > 0.2, binding  # the limits bind in a good share of the steps
    assert "dual" in sources or "daqp" in sources
