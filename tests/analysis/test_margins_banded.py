"""The banded evaluator (:class:`BandedSensitivity`: block-tridiagonal sweeps on the loop matrix)
against dense solves of the closed loop and against the open-loop modal path it replaces at scale.

Tolerances: ``S`` to 1e-9 relative (max-norm; each ``S_ii`` relative to itself to 1e-8), as the
open-loop modal plant is held to its matrices (measured ~1e-11); the loop report's margins to
1e-9 between the two paths (both refine every crossing to 1e-12 on the same grids; measured
~1e-12).  The margins against the dense one-loop-at-a-time reference and the closed-loop
eigenvalues are in test_margins_scale.py and test_margins_eigen.py (their long lines now take
this path).

The true error of ``S`` (the self-check's estimate and the PI loops at 40 zones) is measured
against :func:`_refined_S`: the loop matrix written out here from the loop model's matrices
(every entry kept, no ordering, no blocks), solved densely and refined with its residual in
extended precision (``np.clongdouble``, 64-bit significand on x86-64), which shares nothing
with the sweeps.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from tensionctl import design_controller
from tensionctl.analysis import banded
from tensionctl.analysis.banded import BandedSensitivity
from tensionctl.analysis.loops import InputSensitivity, _closed, loop_model, loop_report
from tensionctl.analysis.sensitivity import PlantModalSensitivity
from tensionctl.design.settings import LQRSettings, PISettings
from tensionctl.studies.bench import generated_line

RTOL = 1e-9

LINES = [(31, 1.0, "lqr"), (39, 3.0, "lqr"), (59, 2.0, "lqr")]


def _settings(kind: str):
    return LQRSettings(name="lqr", schedule_points=1) if kind == "lqr" else PISettings(name="pi", schedule_points=1)


def _dense_S(lm, w):
    A, Bw, Cz, _ = _closed(lm, np.zeros(len(lm.inputs), bool))
    n = A.shape[0]
    out = []
    for wk in w:
        z = np.exp(1j * wk * lm.dt) if lm.dt else 1j * wk
        out.append(np.eye(len(lm.inputs)) + Cz @ np.linalg.solve(z * np.eye(n) - A, Bw))
    return np.array(out)


def _refined_S(lm, w):
    """``S`` at ``w`` (rad/s, shape (F,)), shape (F, m, m): the plant-input rows and columns of
    ``M(z)⁻¹`` (module docstring of :mod:`tensionctl.analysis.banded`; ``z = e^(jω dt)``, or
    ``jω`` for a continuous loop), dense LU solves refined three times with the residual in
    extended precision."""
    n, nk, m = lm.A.shape[0], lm.Ak.shape[0], len(lm.inputs)
    K = np.block([[lm.A, np.zeros((n, nk)), -lm.B], [lm.Bk @ lm.Cm, lm.Ak, np.zeros((nk, m))],
                  [-lm.Dk @ lm.Cm, -lm.Ck, -np.eye(m)]])
    E = np.r_[np.ones(n + nk), np.zeros(m)]
    Ew = np.zeros((K.shape[0], m))
    Ew[n + nk + np.arange(m), np.arange(m)] = 1.0
    K_ext, E_ext = K.astype(np.longdouble), E.astype(np.longdouble)
    out = []
    for wk in w:
        z = np.exp(1j * wk * lm.dt) if lm.dt else 1j * wk
        z_ext = np.exp(1j * np.longdouble(wk) * np.longdouble(lm.dt)) if lm.dt else 1j * np.longdouble(wk)
        M = z * np.diag(E) - K
        X = np.linalg.solve(M, Ew)
        for _ in range(3):
            X_ext = X.astype(np.clongdouble)
            R = (z_ext * E_ext[:, None]) * X_ext - K_ext @ X_ext - Ew
            X = X - np.linalg.solve(M, R.astype(complex))
        out.append(X[n + nk:])
    return np.array(out)


def _error(S, d, ref):
    """The self-check's measure of the error of ``S`` (F, m, m) and ``d`` (F, m, its diagonal as
    swept) against ``ref``: max-norm relative to ``max(1, |S|)``, each ``S_ii`` relative to
    ``max(|S_ii|, banded._S_FLOOR)``."""
    rd = np.diagonal(ref, axis1=1, axis2=2)
    scale = np.maximum(np.abs(rd), banded._S_FLOOR)
    full = max(float(np.abs(S[k] - ref[k]).max()) / max(1.0, float(np.abs(ref[k]).max())) for k in range(len(ref)))
    return max(full, float(np.max(np.abs(np.diagonal(S, axis1=1, axis2=2) - rd) / scale)),
               float(np.max(np.abs(d - rd) / scale)))


@pytest.mark.parametrize("spans,speed,kind", LINES, ids=[f"{s}spans-{v}mps-{k}" for s, v, k in LINES])
def test_banded_sensitivity_equals_dense_solves(spans, speed, kind):
    lm = loop_model(design_controller(_settings(kind), generated_line(spans, speed=speed)), disturbances=False)
    ev = BandedSensitivity(lm, InputSensitivity(lm, try_modal=False).poles)
    assert ev.usable and ev.error < RTOL
    assert ev.block < 0.25 * (lm.A.shape[0] + lm.Ak.shape[0] + len(lm.inputs))  # it is banded
    rng = np.random.default_rng(spans)
    top = math.pi / lm.dt if lm.dt else 1e4
    w = np.exp(rng.uniform(math.log(1e-4), math.log(top), 5))
    ref = _dense_S(lm, w)
    S = ev.sensitivity(w)
    d = ev.sensitivity_diagonal(w)
    rd = np.diagonal(ref, axis1=1, axis2=2)
    for k in range(len(w)):
        assert np.abs(S[k] - ref[k]).max() <= RTOL * max(1.0, np.abs(ref[k]).max()), w[k]
    # each S_ii relative to itself: 1e-8 (small S_ii at low frequency, where the integrators
    # drive it towards 0, loses digits in either solve; measured 1.5e-9 at 1e-4 rad/s)
    assert np.max(np.abs(d - rd) / np.abs(rd)) <= 10 * RTOL
    assert np.max(np.abs(np.diagonal(S, axis1=1, axis2=2) - rd) / np.abs(rd)) <= 10 * RTOL
    # loop(): the same S_ii, frequencies and inputs in any order, repeated
    idx = rng.integers(0, len(lm.inputs), 12)
    at = rng.integers(0, len(w), 12)
    np.testing.assert_allclose(ev.loop(w[at], idx), 1.0 / rd[at, idx] - 1.0, rtol=1e-8)


def test_banded_sensitivity_equals_the_open_loop_modal_path():
    lm = loop_model(design_controller(_settings("lqr"), generated_line(59)), disturbances=False)
    ev, pm = BandedSensitivity(lm), PlantModalSensitivity(lm)
    assert ev.usable and pm.usable
    w = np.geomspace(1e-3, math.pi / lm.dt, 40)
    a, b = ev.sensitivity(w), pm.sensitivity(w)
    assert np.abs(a - b).max() <= RTOL * max(1.0, np.abs(b).max())
    np.testing.assert_allclose(ev.loops(w), pm.loops(w), rtol=1e-8)
    assert ev.flops_per_frequency() == pm.flops_per_frequency()  # the same grids either way
    assert ev.flops_per_frequency(diagonal=True) == pm.flops_per_frequency(diagonal=True)


def test_short_lines_are_not_banded():
    # short lines: a block above a quarter of the unknowns (the closed loop is modal there)
    short = BandedSensitivity(loop_model(design_controller(_settings("lqr"), generated_line(11)), disturbances=False))
    assert not short.usable and short.block == 0 and short.blocks == ()


def _pi_zones(spans):
    # zone-at-a-time PI (coupling: zone): the sweeps see the same kind of loop (two integrators in
    # cascade per zone) as after the whole-line guard, which costs 15-20 s at 40 zones here; this
    # loop is unstable (spectral radius 1.004 at 40 zones), and S is still defined (no pole on
    # the unit circle)
    return loop_model(design_controller(PISettings(name="pi", schedule_points=1, coupling="zone"),
                                        generated_line(spans)), disturbances=False)


def test_pi_loops_at_40_zones_take_the_banded_path_and_equal_a_refined_reference():
    # The PI loops at 30 zones and more were refused by the check before (error ~2e-6): with the
    # unknowns in reverse Cuthill-McKee order, a block boundary left an integrator's state in a
    # leading block and its output row in a later one, an open integrator there (pivots of order
    # |z - 1|², 3e-11 at 1e-3 rad/s).  Each controller's unknowns, its plant input and the states
    # it measures now share a block.  The sweeps' answer equals the refined reference to the
    # check's own estimate; a sweep or an order that went wrong would be refused by the check
    # (usable False) or be off here.
    lm = _pi_zones(79)
    assert len(lm.inputs) == 41  # 40 tension zones and the master speed
    ev = BandedSensitivity(lm, InputSensitivity(lm, try_modal=False).poles)
    na = lm.A.shape[0] + lm.Ak.shape[0] + len(lm.inputs)
    assert ev.usable and ev.error <= banded._CHECK_RTOL
    assert ev.block <= 0.1 * na and sum(ev.blocks) == na  # banded: blocks of 27 of 361 unknowns
    rng = np.random.default_rng(40)
    w = np.r_[1e-3, np.exp(rng.uniform(math.log(1e-4), math.log(math.pi / lm.dt), 5))]
    ref = _refined_S(lm, w)
    err = _error(ev.sensitivity(w), ev.sensitivity_diagonal(w), ref)
    assert err <= max(2.0 * ev.error, 1e-13), (err, ev.error)
    # and the dense closed loop, the path the report took before: the same S to the error the
    # dense solves make (S_ii of 2e-8 at 1e-3 rad/s: 4e-8 of itself, an absolute 1e-15)
    dense = _dense_S(lm, w)
    assert _error(dense, np.diagonal(dense, axis1=1, axis2=2), ref) <= 1e-9
    assert np.abs(ev.sensitivity(w) - dense).max() <= 1e-12


@functools.cache
def _thirty_zones(kind):
    # designed once for both PI cases (the whole-line guard costs 5-7 s of CPU at 30 zones)
    return loop_model(design_controller(_settings(kind), generated_line(59)), disturbances=False)


def _truncated(rank):
    """:func:`banded._low_rank` with its factors cut to at most ``rank`` columns (a wrong rank)."""
    full = banded._low_rank

    def cut(M, scale):
        U, V = full(M, scale)
        return U[:, :rank], V[:, :rank]
    return cut


@pytest.mark.parametrize("kind,grouped,rank", [("pi", False, None), ("pi", True, None), ("lqr", True, None),
                                               ("pi", True, 3), ("lqr", True, 3)],
                         ids=["pi-unknowns-ordered-alone", "pi", "lqr", "pi-rank-3", "lqr-rank-3"])
def test_the_banded_self_check_estimates_its_true_error(kind, grouped, rank, monkeypatch):
    # the self-check's estimate (one step of refinement on the full loop matrix, at 1e-3 rad/s
    # and at the pole nearest the stability boundary) against the true error of the unchecked
    # sweeps there, measured against the extended-precision reference, at 30 zones.  With the
    # groups: 7e-11 (PI) and 5e-11 (LQR).  The PI loops with every unknown ordered on its own
    # (the order before the groups: an integrator and its output row in different blocks, pivots
    # of order |z - 1|²) lost digits in the sweeps on whole blocks (explicit inverses of the
    # pivot blocks: 1.1e-8, refused); the interface sweeps (solves for the few columns the
    # interfaces need) hold them to 6.3e-11 there, as with the groups.  The couplings' factors
    # cut to rank 3 (their fourth singular value is 1e-12 of the largest) put 3e-9 (LQR) and
    # 1e-8 (PI) on S: the check refuses them.  Above 1e-10 the estimate follows the true error
    # (a sweep that went wrong unseen would fail the factor); below, at rounding level, one step
    # of refinement in double precision need not see all of it (LQR: 6e-13 estimated), and only
    # its being small is asserted.
    monkeypatch.setattr(banded, "_blocked_order", functools.partial(banded._blocked_order, grouped=grouped))
    if rank is not None:
        monkeypatch.setattr(banded, "_low_rank", _truncated(rank))
    lm = _thirty_zones(kind)
    poles = InputSensitivity(lm, try_modal=False).poles
    checked = BandedSensitivity(lm, poles)
    p = poles[np.argmax(np.abs(poles))]
    w = np.array([1e-3, max(abs(np.angle(p)) / lm.dt, 1e-2)])
    ev = BandedSensitivity(lm, check=False)
    true = _error(ev.sensitivity(w), ev.sensitivity_diagonal(w), _refined_S(lm, w))
    if rank is None:
        assert ev._rank == (4 if grouped else 9)  # the couplings' numerical rank
        assert true <= 1e-10 and checked.error <= 1e-10 and checked.usable, (true, checked.error)
    else:
        assert ev._rank == rank
        assert true > RTOL and not checked.usable
        assert 0.25 * true <= checked.error <= 4.0 * true, (true, checked.error)


def test_banded_check_refuses_a_loop_matrix_with_too_much_dropped(monkeypatch):
    lm = loop_model(design_controller(_settings("lqr"), generated_line(39)), disturbances=False)
    monkeypatch.setattr(banded, "_DROP", 1e-4)  # drops entries that matter
    ev = BandedSensitivity(lm)
    assert not ev.usable and ev.error > RTOL


def test_loop_report_banded_equals_the_previous_path():
    ctrl = design_controller(_settings("lqr"), generated_line(59))  # 30 zones: closed loop not modal
    lm = loop_model(ctrl, disturbances=False)
    assert not InputSensitivity(lm).modal and BandedSensitivity(lm).usable
    new, old = loop_report(ctrl), loop_report(ctrl, banded=False)
    assert new.stable == old.stable and new.disk_method == old.disk_method
    assert new.disk_margin == pytest.approx(old.disk_margin, rel=RTOL)
    for a, b in zip(new.actuators, old.actuators):
        for f in ("gain_margin_db", "phase_margin_deg", "delay_margin", "crossover"):
            x, y = getattr(a.margins, f), getattr(b.margins, f)
            assert (x == y) if not (math.isfinite(x) and math.isfinite(y)) else x == pytest.approx(y, rel=RTOL), f
        np.testing.assert_allclose(a.margins.gain_crossovers, b.margins.gain_crossovers, rtol=RTOL)
        np.testing.assert_allclose(a.margins.phase_crossovers, b.margins.phase_crossovers, rtol=RTOL)
        assert a.disk_margin == pytest.approx(b.disk_margin, rel=RTOL)


def _whole_block_S(ev, w):
    """``S`` (F, m, m) and ``S_ii`` (F, m) at ``w`` (rad/s) by the sweeps on whole blocks (before
    the couplings were factored): ``g_k = (M_kk - M_k,k-1 g_k-1 M_k-1,k)⁻¹``, ``G_kk = g_k + g_k
    M_k,k+1 G_k+1,k+1 M_k+1,k g_k`` for ``S_ii``, block substitution with the plant inputs' unit
    columns for ``S``; on the evaluator's blocks (entries below ``_DROP`` dropped), one
    frequency at a time."""
    S, d = [], []
    for z in ev._z(w):
        N, sl = ev._N, ev._sl
        g = []
        for k in range(N):
            D = z * np.diag(ev._Ep[sl[k]]) - ev._Kd[k]
            g.append(np.linalg.inv(D - ev._Ml[k - 1] @ g[k - 1] @ ev._Mu[k - 1] if k else D))
        G = [g[N - 1]]
        for k in range(N - 2, -1, -1):
            G.insert(0, g[k] + g[k] @ ev._Mu[k] @ G[0] @ ev._Ml[k] @ g[k])
        d.append(np.concatenate([np.diagonal(Gk) for Gk in G])[ev._wpos])
        y = []
        for k in range(N):
            y.append(g[k] @ (ev._Ew[sl[k]] - ev._Ml[k - 1] @ y[k - 1] if k else ev._Ew[sl[k]]))
        for k in range(N - 2, -1, -1):
            y[k] = y[k] - g[k] @ ev._Mu[k] @ y[k + 1]
        S.append(np.concatenate(y)[ev._wpos])
    return np.array(S), np.array(d)


SWEEPS = [(31, "lqr", 1e-3), (61, "lqr", 1e-3), (41, "pi", 1e-3), (41, "lqr", None), (41, "pi", None)]


@pytest.mark.parametrize("spans,kind,dt", SWEEPS,
                         ids=[f"{s}spans-{k}-{'sampled' if dt else 'continuous'}" for s, k, dt in SWEEPS])
def test_the_interface_sweeps_equal_whole_block_sweeps_and_dense_solves(spans, kind, dt):
    # the sweeps on the couplings' low-rank factors (interface Green's functions of a few rows
    # and columns per block) against the same recursions on whole blocks and against dense
    # solves of the loop matrix with every entry kept, refined in extended precision: S and
    # each S_ii to the check's tolerance and measure (_CHECK_RTOL), on LQR and zone-at-a-time PI
    # loops, sampled (couplings of rank 4) and continuous (rank 1-2)
    settings = (LQRSettings(name="lqr", schedule_points=1, sample_time=dt) if kind == "lqr" else
                PISettings(name="pi", schedule_points=1, sample_time=dt, coupling="zone"))
    lm = loop_model(design_controller(settings, generated_line(spans)), disturbances=False)
    assert lm.dt == dt
    ev = BandedSensitivity(lm, InputSensitivity(lm, try_modal=False).poles)
    assert ev.usable and len(ev.blocks) > 3 and 0 < ev._rank < ev.block // 2  # factored: the point
    rng = np.random.default_rng(spans)
    top = math.pi / dt if dt else 1e3
    w = np.r_[1e-3, np.exp(rng.uniform(math.log(1e-4), math.log(top), 6))]
    S, d = ev.sensitivity(w), ev.sensitivity_diagonal(w)
    assert _error(S, d, _refined_S(lm, w)) <= banded._CHECK_RTOL
    S_blocks, d_blocks = _whole_block_S(ev, w)
    assert _error(S, d, S_blocks) <= banded._CHECK_RTOL
    assert _error(S_blocks, d_blocks, S) <= banded._CHECK_RTOL  # and the diagonal sweep on whole blocks


def test_low_rank_keeps_the_singular_values_above_the_accepted_row_perturbation():
    # a coupling with zero rows and columns and singular values 1 ... 1e-17 on rows of scale 100
    # (the zero rows' scale, 1e-3, does not count): the factors keep the singular values whose
    # dropped tail could put more than _ROW_PERTURBATION of the scale on a row (1-norm), the
    # least rank that holds every row to it; zero rows and columns stay zero
    rng = np.random.default_rng(4)
    q, scale = 6, np.array([100.0, 1e-3, 100, 100, 1e-3, 100, 1e-3, 100])
    bound = banded._ROW_PERTURBATION * 100
    U0, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    V0, _ = np.linalg.qr(rng.standard_normal((q, 5)))
    for sv, rank in (([1, 1e-3, 1e-8, 1e-11, 1e-15], 4), ([1, 1e-3, 1e-8, 1e-11, 5e-14], 5),
                     ([1, 1e-3, 1e-8, 3e-14, 1e-17], 3)):
        sv = np.array(sv)
        M = np.zeros((8, 9))
        M[np.ix_([0, 2, 3, 5, 7], [1, 2, 4, 5, 6, 8])] = U0 @ np.diag(sv) @ V0.T
        U, V = banded._low_rank(M, scale)
        assert U.shape == (8, rank) and V.shape == (9, rank), sv
        # the dropped part (from the known singular values) within the bound on every row, and
        # one singular value fewer would not be (the bound's test: sqrt(q) times its norm)
        tail = [math.sqrt(q) * float(np.linalg.norm(sv[r:])) for r in (rank, rank - 1)]
        assert np.abs((U0[:, rank:] * sv[rank:]) @ V0[:, rank:].T).sum(axis=1).max() <= tail[0]
        assert tail[0] <= bound < tail[1]
        # and the factors' product is M to that and rounding (1e-16 of the largest, 1)
        assert np.abs(M - U @ V.T).sum(axis=1).max() <= bound + q * 1e-16
        assert not U[[1, 4, 6]].any() and not V[[0, 3, 7]].any()
    U, V = banded._low_rank(np.zeros((3, 4)), np.ones(3))
    assert U.shape == (3, 0) and V.shape == (4, 0)


@pytest.mark.parametrize("sweep", ["_diagonal", "_full"])
def test_banded_check_refuses_a_sweep_that_disagrees_with_the_substitution(sweep, monkeypatch):
    # the check holds each sweep to the block substitution's columns (which the residual on the
    # full loop matrix holds to M): one entry of S_ii, or one coupling S_ij (i != j) of the full
    # sweep, off by 1e-6 is refused (S_ii relative to max(|S_ii|, _S_FLOOR): 3.5e-3 at 1e-3 rad/s;
    # S_ij relative to max(1, |S|): 1e-6); unperturbed the same loops pass
    lm = loop_model(design_controller(_settings("lqr"), generated_line(39)), disturbances=False)
    assert BandedSensitivity(lm).usable
    true = getattr(BandedSensitivity, sweep)

    def off(self, z):
        out = true(self, z).copy()
        out[(..., 3) if sweep == "_diagonal" else (..., 3, 4)] += 1e-6
        return out
    monkeypatch.setattr(BandedSensitivity, sweep, off)
    ev = BandedSensitivity(lm)
    assert not ev.usable and ev.error > 100 * banded._CHECK_RTOL
