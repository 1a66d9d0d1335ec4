"""Closed-loop tension bandwidths against python-control: the loop interconnected by signal
names from the plant's and the controller's named systems, and ``control.bandwidth``."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

from tensionctl import load_design
from tensionctl.analysis.bandwidth import tension_bandwidths
from tensionctl.design import design_controller
from tensionctl.linear import linearize

ROOT = Path(__file__).resolve().parents[2]


def _reference(ctrl, line):
    m = linearize(line, "exact")
    # every state measured (the LQR and the MPC feed back all of them; an elastic web's sensors
    # read the states themselves)
    full = m.ss
    plant = control.ss(full.A, full.B, np.eye(m.n_states), 0, states=list(m.states), inputs=list(full.input_labels),
                       outputs=list(m.states))
    K = ctrl.as_statespace()
    if K.isdtime(strict=True):
        plant = control.sample_system(plant, K.dt, "zoh")
    refs = [n for n in K.input_labels if n.startswith("r_")]
    outs = ["t_" + r[4:] for r in refs if r.startswith("r_t_")]
    loop = control.interconnect([plant, K], inplist=refs, outlist=outs, inputs=refs, outputs=outs,
                                check_unused=False)
    dt = K.dt if K.isdtime(strict=True) else None
    w = np.logspace(-4, np.log10(np.pi / dt if dt else 1e5), 4000)[:-1]
    out = {}
    for o in outs:  # python-control's frequency response of the interconnected loop, -3 dB from DC
        sub = loop[o, "r_" + o]
        mag = np.abs(sub(np.exp(1j * w * dt) if dt else 1j * w))
        dc = abs(complex(sub(1.0 if dt else 0.0)))
        k = int(np.argmax(mag < dc / np.sqrt(2.0)))
        out[o[2:]] = float(np.exp(np.interp(np.log(dc / np.sqrt(2.0)), np.log([mag[k], mag[k - 1]]),
                                            np.log([w[k], w[k - 1]]))))
    return out


@pytest.mark.parametrize("file,name", [("opp-film-4roll", "pi"), ("opp-film-4roll", "lqr"),
                                       ("winder-3motor", "pi"), ("process-line-6span", "mpc")])
def test_bandwidth_agrees_with_python_control(file, name):
    d = load_design(ROOT / "designs" / f"{file}.yaml")
    ctrl = design_controller(d.controller(name), d.line)
    got = tension_bandwidths(ctrl, d.line)
    want = _reference(ctrl, d.line)
    assert set(got) == set(want)
    for span, w in want.items():
        assert got[span] == pytest.approx(w, rel=2e-3), span


def test_a_faster_tension_loop_has_a_wider_closed_loop_bandwidth():
    from tensionctl.design import PISettings
    d = load_design(ROOT / "designs" / "opp-film-4roll.yaml")
    slow = tension_bandwidths(design_controller(PISettings(name="a", tension_bandwidth=1.0), d.line), d.line)
    fast = tension_bandwidths(design_controller(PISettings(name="b", tension_bandwidth=4.0), d.line), d.line)
    for span in slow:
        assert fast[span] > 2.0 * slow[span]
        assert 0.5 < slow[span] < 5.0  # near the 1 rad/s crossover asked for


@pytest.mark.parametrize("name", ["pi", "lqr", "mpc"])
def test_bode_crossover_mark_is_the_loop_phase_margin(name):
    """The phase margin a Bode figure writes at the crossover (grid point) agrees with the
    refined loop-at-a-time margin of :mod:`tensionctl.analysis.margins` to the grid's spacing."""
    from tensionctl.analysis.loops import actuator_loop, loop_margins, loop_model
    from tensionctl.analysis.margins import response
    from tensionctl.analysis.plots import crossover_phase_margin

    d = load_design(ROOT / "designs" / "opp-film-4roll.yaml")
    ctrl = design_controller(d.controller(name), d.line)
    lm = loop_model(ctrl, d.line)
    for k, inp in enumerate(lm.inputs):
        sys = actuator_loop(lm, k)
        top = np.pi / lm.dt if lm.dt else 1e5
        w = np.logspace(-3, np.log10(top), 20000)[:-1]
        found = crossover_phase_margin(response(sys, w), w)
        ref = loop_margins(sys).phase_margin_deg
        if found is None:
            assert not np.isfinite(ref), inp
        else:
            assert found[2] == pytest.approx(ref, abs=0.5), inp
