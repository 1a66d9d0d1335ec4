"""The fast loop report (one closed loop, input sensitivity S_ii for every loop) against the
dense reference (one state-space loop per actuator, :func:`actuator_loop` + :func:`loop_margins`,
and :func:`disk_margin` on :func:`input_loop`).

Tolerances: crossover, phase, gain and delay margins to 1e-6 relative (both paths refine every
crossing to 1e-12 (safeguarded Illinois); what is left is the difference between evaluating ``L_i``
through the modal ``S_ii`` and through the dense loop, ~1e-9 here); infinite margins must agree
exactly.  The reference grid has 8000 points instead of 4000: at 4000 the dense grid of the
winder's MPC loop at u_traction steps over a pair of real phase crossings 1 % apart (161.3 and
162.9 rad/s, GM 28.6 dB) that the fast grid (300 points per decade) finds.  The disk margins
are compared on the same 800-point grid to 1e-6 relative.

Long lines (30 zones and more) fail the closed-loop modal check and are evaluated from the
open-loop modal plant (:class:`PlantModalSensitivity`): its ``Cm P(z)`` must equal
``Cm (zI - Ad)⁻¹ Bd`` from the loop model's own matrices to 1e-9 relative (max-norm per
frequency; measured ~1e-13: the plant's eigenvector condition is ~100), and its margins the
dense ones to the same 1e-6, on the full grids and on the coarse-then-refined grids that the
budgets impose at 100 zones (forced here by lowering the budgets).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tensionctl import design_controller, load_design
from tensionctl.analysis import loops
from tensionctl.analysis.loops import (InputSensitivity, _closed, _grid, actuator_loop, disk_margin, input_loop,
                                       loop_model, loop_report)
from tensionctl.analysis.sensitivity import PlantModalSensitivity
from tensionctl.analysis.margins import loop_margins, response
from tensionctl.studies.bench import generated_line
from tensionctl.design.settings import LQRSettings, PISettings

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))
RTOL = 1e-6


def _same(a: float, b: float, what: str) -> None:
    if math.isinf(a) or math.isinf(b) or math.isnan(a) or math.isnan(b):
        assert (a == b) or (math.isnan(a) and math.isnan(b)), f"{what}: {a} != {b}"
    else:
        assert a == pytest.approx(b, rel=RTOL), what


def _compare_with_dense(ctrl, inputs: list[int] | None = None) -> None:
    lm = loop_model(ctrl)
    rep = loop_report(ctrl)
    w = _grid(lm)
    for i in range(len(lm.inputs)) if inputs is None else inputs:
        L = actuator_loop(lm, i)
        ref = loop_margins(L, points=8000)
        got = rep.actuators[i].margins
        tag = f"{ctrl.name} {lm.inputs[i]}"
        assert got.stable == ref.stable == rep.stable, tag
        _same(got.crossover, ref.crossover, f"{tag} crossover")
        _same(got.phase_margin_deg, ref.phase_margin_deg, f"{tag} phase margin")
        _same(got.gain_margin_db, ref.gain_margin_db, f"{tag} gain margin")
        _same(got.delay_margin, ref.delay_margin, f"{tag} delay margin")
        assert len(got.gain_crossovers) == len(ref.gain_crossovers), tag
        np.testing.assert_allclose(got.gain_crossovers, ref.gain_crossovers, rtol=RTOL, err_msg=tag)
        siso = 1.0 / float(np.max(np.abs(1.0 / (1.0 + response(L, w)) - 0.5)))
        _same(rep.actuators[i].disk_margin, siso, f"{tag} SISO disk margin")
    dm, method = disk_margin(input_loop(lm), w)
    assert rep.disk_method == method
    _same(rep.disk_margin, dm, f"{ctrl.name} MIMO disk margin")


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
def test_shipped_designs_fast_report_matches_dense_loops(path):
    spec = load_design(path)
    for settings in spec.controllers:
        _compare_with_dense(design_controller(settings, spec.line))


@pytest.mark.parametrize("settings", [LQRSettings(name="lqr", schedule_points=1),
                                      PISettings(name="pi", schedule_points=1)], ids=["lqr", "pi"])
def test_generated_line_fast_report_matches_dense_loops(settings):
    line = generated_line(11)  # 6 zones
    _compare_with_dense(design_controller(settings, line))


def test_twenty_zone_line_one_actuator_matches_dense():
    line = generated_line(39)
    ctrl = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
    assert InputSensitivity(loop_model(ctrl)).modal  # the fast (modal) evaluation is the one tested
    _compare_with_dense(ctrl, inputs=[7])


def test_ill_conditioned_closed_loop_falls_back_to_dense_solves():
    # 40 identical zones: eigenvector condition ~1e12, the modal sum is off by ~1e-5 relative;
    # the sensitivity must then come from dense solves, and agree with them
    lm = loop_model(design_controller(LQRSettings(name="lqr", schedule_points=1), generated_line(79)))
    sens = InputSensitivity(lm)
    assert not sens.modal
    w = np.array([0.3, 20.0, 900.0])
    i = 5
    ref = response(actuator_loop(lm, i), w)
    np.testing.assert_allclose(sens.loop(w, np.full(3, i)), ref, rtol=1e-8)
    np.testing.assert_allclose(sens.loops(w)[:, i], ref, rtol=1e-8)


def _thirty_zones():
    # 30 zones: closed-loop eigenvectors cond ~4e9, the closed-loop modal sum fails its check
    return design_controller(LQRSettings(name="lqr", schedule_points=1), generated_line(59))


def test_plant_modal_response_matches_loop_model_matrices():
    lm = loop_model(_thirty_zones())
    plant = PlantModalSensitivity(lm)
    assert plant.usable and plant.error < 1e-12
    rng = np.random.default_rng(7)
    w = np.exp(rng.uniform(math.log(1e-3), math.log(math.pi / lm.dt), 6))
    n = lm.A.shape[0]
    A, Bw, Cz, _ = _closed(lm, np.zeros(len(lm.inputs), bool))
    S = plant.sensitivity(w)
    for wk, Pk, Sk in zip(w, plant.plant_response(w), S):
        z = np.exp(1j * wk * lm.dt)
        ref = lm.Cm @ np.linalg.solve(z * np.eye(n) - lm.A, lm.B)
        assert np.abs(Pk - ref).max() <= 1e-9 * np.abs(ref).max(), wk
        S_ref = np.eye(len(lm.inputs)) + Cz @ np.linalg.solve(z * np.eye(A.shape[0]) - A, Bw)
        assert np.abs(Sk - S_ref).max() <= 1e-9 * np.abs(S_ref).max(), wk


def test_plant_modal_form_rejected_when_it_disagrees_with_the_loop_model():
    lm = loop_model(_thirty_zones())
    bad = dataclasses.replace(lm, B=lm.B * (1 + 1e-7))  # not the hold of (Ac, Bc) any more
    assert not PlantModalSensitivity(bad).usable


@pytest.mark.parametrize("coarse", [False, True], ids=["full-grids", "coarse-grids"])
def test_thirty_zone_line_plant_modal_report_matches_dense(coarse, monkeypatch):
    ctrl = _thirty_zones()
    lm = loop_model(ctrl)
    assert not InputSensitivity(lm).modal
    plant = PlantModalSensitivity(lm)
    assert plant.usable
    if coarse:  # the budgets at 100 zones give strides of ~10; here force ~8 on both grids
        monkeypatch.setattr(loops, "_MARGIN_BUDGET", 4000 * plant.flops_per_frequency(diagonal=True) / 8)
        monkeypatch.setattr(loops, "_DISK_BUDGET", 800 * plant.flops_per_frequency() / 8)
        assert loops._stride(800, plant.flops_per_frequency(), loops._DISK_BUDGET) >= 8
    _compare_with_dense(ctrl, inputs=[0, 14])


class _ResonantLoops:
    """Two synthetic loops with the interface ``_sampled_loops`` needs: an integrator loop
    ``L = 2/(s (s + 1))`` (crossover ~1.2 rad/s), and the same times a lightly damped resonance
    at 40 rad/s (ζ = 0.0003, peak gain ~1700) that lifts |L| above 1 over a band about 0.1 % wide:
    two extra gain crossovers (and a phase crossover) between two coarse grid points."""

    def __init__(self, flops: float):
        self._flops = flops

    def flops_per_frequency(self, diagonal: bool = False) -> float:
        return self._flops

    @staticmethod
    def _L(w: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(w, float)
        base = 2.0 / (s * (s + 1.0))
        w0, z = 40.0, 0.0003
        res = w0**2 / (s**2 + 2 * z * w0 * s + w0**2)
        return np.stack([base, base * (1.0 + res)], axis=-1)

    def loops(self, w: np.ndarray) -> np.ndarray:
        return self._L(w)

    def loop(self, w: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        return self._L(w)[np.arange(len(w)), np.asarray(inputs, int)]


def test_coarse_grid_refines_where_a_narrow_resonance_hides():
    from tensionctl.analysis.loops import _MARGIN_BUDGET, _sampled_loops
    from tensionctl.analysis.margins import grid_margins

    w = np.geomspace(1e-2, 1e3, 20000)  # 0.06 % apart: two points inside the band
    full = _ResonantLoops(flops=1.0)  # within budget: every point
    coarse = _ResonantLoops(flops=40 * _MARGIN_BUDGET / len(w))  # every 40th point first (2.3 % apart)
    ref = grid_margins(full.loop, w, full.loops(w), True)
    wc, Hc = _sampled_loops(coarse, w)
    got = grid_margins(coarse.loop, wc, Hc, True)
    assert len(wc) < len(w) / 4  # it did stay coarse away from the resonance
    assert len(ref[1].gain_crossovers) == 3  # the resonance's pair and the ordinary crossover
    for r, g in zip(ref, got):
        np.testing.assert_allclose(g.gain_crossovers, r.gain_crossovers, rtol=1e-9)
        np.testing.assert_allclose(g.phase_crossovers, r.phase_crossovers, rtol=1e-9)
        assert g.phase_margin_deg == pytest.approx(r.phase_margin_deg, rel=1e-9)
        assert g.gain_margin_db == pytest.approx(r.gain_margin_db, rel=1e-9)
    # and the coarse points alone would have missed the pair
    every = np.r_[np.arange(0, len(w), 40), len(w) - 1]
    alone = grid_margins(full.loop, w[every], full.loops(w[every]), True)
    assert len(alone[1].gain_crossovers) < 3
