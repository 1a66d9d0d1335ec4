"""The numbers the report's frequency and step figures draw (tensionctl.analysis.figures) against
independent computations: the marked margins are loop_margins' of the same loop (and the check's
loop_report, a second path), the phase at the gain crossover is -180 + PM and |L| is 1 there, the
Nyquist curve touches the disk of its disk margin, the law difference is the largest dB gap of
the two laws' loops, and the step window follows the crossover and the settling times."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import tensionctl as tc
from tensionctl.analysis.figures import (COINCIDE_DB, coincident_groups, disk, gang_curves, law_difference,
                                         loop_curves, siso_disk_margin, step_window, tension_crossover)
from tensionctl.analysis.loop_model import loop_model
from tensionctl.analysis.loops import actuator_loop, loop_report
from tensionctl.analysis.margins import loop_margins, response
from tensionctl.design.gains import design_controller
from tensionctl.materials import MaterialKind

OPP = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture(scope="module")
def film():
    design = tc.load_design(OPP)
    controllers = [design_controller(s, design.line) for s in design.controllers]
    return design.line, controllers, loop_curves(controllers, design.line)


def test_marks_are_loop_margins_and_the_phase_at_crossover_is_minus_180_plus_pm(film) -> None:
    line, controllers, curves = film
    assert len(curves) == len(controllers) * 2 * 3  # two laws, three plant inputs
    for c in curves:
        ctrl = next(k for k in controllers if k.name == c.controller)
        lm = loop_model(ctrl, line, c.law, disturbances=False)
        m = loop_margins(actuator_loop(lm, lm.inputs.index(c.input)))
        assert c.margins.phase_margin_deg == m.phase_margin_deg and c.margins.pm_frequency == m.pm_frequency
        assert c.margins.gain_margin_db == m.gain_margin_db and c.margins.gm_frequency == m.gm_frequency
        wc, mag, phase = c.pm_point()
        assert wc == m.pm_frequency and abs(mag) < 1e-6  # |L| = 1 at the gain crossover
        assert phase % 360.0 == pytest.approx((-180.0 + m.phase_margin_deg) % 360.0, abs=1e-6)
        # the mark lies on the drawn phase curve (same branch), up to the grid's interpolation
        assert phase == pytest.approx(np.interp(np.log(wc), np.log(c.w), c.phase_deg), abs=3.0)
        wp, gmag, gphase = c.gm_point()
        assert wp == m.gm_frequency and abs(gmag) == pytest.approx(m.gain_margin_db, abs=1e-6)
        assert gphase % 360.0 == pytest.approx(180.0, abs=1e-6)


def test_marks_agree_with_the_check_path(film) -> None:
    """loop_report (the check's margins: input sensitivity, another evaluation) gives the same margins."""
    line, controllers, curves = film
    for ctrl in controllers:
        rep = loop_report(ctrl, line)
        for a in rep.actuators:
            c = next(x for x in curves
                     if x.controller == ctrl.name and x.input == a.input and x.law is line.web.material)
            assert c.margins.phase_margin_deg == pytest.approx(a.margins.phase_margin_deg, abs=1e-6)
            assert c.margins.gain_margin_db == pytest.approx(a.margins.gain_margin_db, abs=1e-6)
            # the sampled disk margin of the Nyquist figure against the check's (its grid is coarser)
            assert siso_disk_margin(c.L)[0] == pytest.approx(a.disk_margin, rel=2e-2)


def test_nyquist_curve_touches_its_disk(film) -> None:
    _, _, curves = film
    for c in curves:
        alpha, k = siso_disk_margin(c.L)
        if alpha >= 2:
            continue
        centre, radius = disk(alpha)
        dist = np.abs(c.L - centre)
        assert dist.min() >= radius * (1 - 1e-9)  # outside the disk everywhere
        assert dist[k] == pytest.approx(radius, rel=1e-9)  # and on its edge at the worst frequency
        lo, hi = centre - radius, centre + radius  # the real-axis ends: the disk margin's gain range
        assert lo == pytest.approx(-(1 + alpha / 2) / (1 - alpha / 2))
        assert hi == pytest.approx(-(1 - alpha / 2) / (1 + alpha / 2))


def test_law_difference_and_coincident_controllers(film) -> None:
    line, controllers, curves = film
    diffs = {d.controller: d for d in law_difference(curves)}
    for name in diffs:
        gaps = []
        for inp in ("u_unwind", "u_lead", "u_rewind"):
            neo = next(c for c in curves
                       if c.controller == name and c.input == inp and c.law is MaterialKind.NEO_HOOKEAN)
            hk = next(c for c in curves if c.controller == name and c.input == inp and c.law is MaterialKind.HOOKEAN)
            gaps.append(np.max(np.abs(20 * np.log10(np.abs(response(hk.system, hk.w)))
                                      - 20 * np.log10(np.abs(response(neo.system, neo.w))))))
        assert diffs[name].max_db == pytest.approx(max(gaps), rel=1e-9)
    # pi (Neo-Hookean design) and pi-hookean (Hookean design) at 0.12 % strain: one trace, said so
    groups = coincident_groups(curves, line.web.material)
    assert (["pi", "pi-hookean"] in [g for g, _ in groups]) and all(w < COINCIDE_DB for _, w in groups)
    assert ["lqr"] in [g for g, _ in groups] and ["mpc"] in [g for g, _ in groups]


def test_gang_of_four_closed_forms(film) -> None:
    line, controllers, curves = film
    gang = gang_curves(controllers[2:3], line)  # lqr
    for g in gang:
        L = next(c for c in curves if c.controller == "lqr" and c.input == g.input and c.law is line.web.material)
        assert np.allclose(g.S + g.T, 1.0) and np.allclose(g.S, 1 / (1 + L.L), rtol=1e-8)


class _Run:
    def __init__(self, t, r, settle):
        self.time, self.signals, self.metrics = t, {"r_t_s1": r}, {"z": {"settling_time": settle}}


def test_step_window() -> None:
    t = np.arange(0, 6, 1e-3)
    r = np.where(t >= 1.0, 15.0, 14.0)
    assert step_window({"a": (_Run(t, r, 0.2), None)}, crossover=20.0) == pytest.approx((0.95, 1.5))
    assert step_window({"a": (_Run(t, r, 2.0), None)}, crossover=20.0) == pytest.approx((0.7, 4.0))
    assert step_window({"a": (_Run(t, r, math.inf), None)}, crossover=1.0) == pytest.approx((0.0, t[-1]))  # clipped


def test_tension_crossover_is_the_slowest_tension_loop(film) -> None:
    line, _, curves = film
    wc = tension_crossover(curves, line)
    tension = [c.margins.crossover for c in curves
               if c.input in ("u_unwind", "u_rewind") and c.law is line.web.material]
    assert wc == min(tension)
