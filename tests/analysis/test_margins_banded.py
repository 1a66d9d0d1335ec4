"""The banded evaluator (:class:`BandedSensitivity`: block-tridiagonal sweeps on the loop matrix)
against dense solves of the closed loop and against the open-loop modal path it replaces at scale.

Tolerances: ``S`` to 1e-9 relative (max-norm; each ``S_ii`` relative to itself to 1e-8), as the
open-loop modal plant is held to its matrices (measured ~1e-11); the loop report's margins to
1e-9 between the two paths (both refine every crossing to 1e-12 on the same grids; measured
~1e-12).  The margins against the dense one-loop-at-a-time reference and the closed-loop
eigenvalues are in test_margins_scale.py and test_margins_eigen.py (their long lines now take
this path).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tensionctl import design_controller
from tensionctl.analysis import banded
from tensionctl.analysis.banded import BandedSensitivity
from tensionctl.analysis.loops import InputSensitivity, _closed, actuator_loop, loop_model, loop_report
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


def test_short_lines_are_not_banded_and_pi_loops_are_refused_by_the_check():
    # short lines: half-bandwidth above a quarter of the unknowns (the closed loop is modal there)
    short = BandedSensitivity(loop_model(design_controller(_settings("lqr"), generated_line(11)), disturbances=False))
    assert not short.usable and short.block == 0
    # decentralised PI at 30 zones: the block sweeps (no pivoting between blocks) were measured
    # off by ~1e-6; the check sees it and the report takes the open-loop modal path
    pi = BandedSensitivity(loop_model(design_controller(_settings("pi"), generated_line(59)), disturbances=False))
    assert not pi.usable and RTOL < pi.error < math.inf


@pytest.mark.parametrize("kind", ["pi", "lqr"])
def test_the_banded_self_check_estimates_its_true_error(kind):
    # the self-check's estimate (one step of refinement on the full loop matrix) against the true
    # error of the unchecked sweeps' S_ii at its low check frequency, 1e-3 rad/s, where the error
    # is largest: the reference is each input's loop broken with every other loop closed
    # (actuator_loop, a dense solve), S_ii = 1 / (1 + L_i).  Measured: PI 1.37e-6 both ways
    # (refused: its leading blocks' inverses grow like 1/w^2 towards z = 1, 2.4e11 at 1e-3 rad/s,
    # against 1/w for the LQR, 1.1e7; no pivoting between blocks keeps that growth), LQR 4.12e-10
    # both ways (accepted).  A sweep that went wrong unseen would fail the factor 2 here.
    lm = loop_model(design_controller(_settings(kind), generated_line(59)), disturbances=False)
    checked = BandedSensitivity(lm, InputSensitivity(lm, try_modal=False).poles)
    d = BandedSensitivity(lm, check=False).sensitivity_diagonal(np.array([1e-3]))[0]
    z = np.exp(1j * 1e-3 * lm.dt)
    ref = []
    for i in range(len(lm.inputs)):
        L = actuator_loop(lm, i)
        A, B, C, D = (np.asarray(x) for x in (L.A, L.B, L.C, L.D))
        ref.append(1.0 / (1.0 + (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0]))
    true = float(np.max(np.abs(d - np.array(ref)) / np.abs(ref)))
    assert 0.5 * true <= checked.error <= 2.0 * true + 1e-13
    assert checked.usable == (kind == "lqr") and checked.usable == (checked.error <= banded._CHECK_RTOL)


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
