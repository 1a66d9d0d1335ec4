"""The linear form of a gain-scheduled controller at other roll radii (``as_statespace(radii=)``,
used by the loop analysis over the envelope) is what ``step`` does with those radii measured."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tensionctl import load_design
from tensionctl.design import LQRSettings, PISettings, design_controller
from tensionctl.verify.envelope import roll_radii

ROOT = Path(__file__).resolve().parents[2]


def _response(ctrl, radii, steps=120, seed=1):
    """u(deviations) - u(no deviations), with the rolls measured at ``radii``: the controller's
    linear response there (its schedules are constant at fixed radii)."""
    rng = np.random.default_rng(seed)
    y0 = ctrl.measurements_at_operating_point().copy()
    r0 = ctrl.references_at_operating_point()
    y0[-2:] = radii
    n_meas = len(ctrl.measurement_names) - 2
    dys = 1e-3 * rng.standard_normal((steps, n_meas)) * np.abs(y0[:n_meas])
    drs = 1e-3 * rng.standard_normal((steps, len(r0))) * np.abs(r0)
    runs = []
    for scale in (1.0, 0.0):
        ctrl.reset()
        ctrl.step(y0, r0)
        runs.append(np.array([ctrl.step(np.concatenate([y0[:n_meas] + scale * dy, y0[-2:]]), r0 + scale * dr)
                              for dy, dr in zip(dys, drs)]))
    return runs[0] - runs[1], dys, drs


def _linear(ss, dys, drs):
    x = np.zeros(ss.nstates)
    out = []
    for dy, dr in zip(dys, drs):
        w = np.concatenate([dy, dr])
        out.append(ss.C @ x + ss.D @ w)
        x = ss.A @ x + ss.B @ w
    return np.array(out)


@pytest.mark.parametrize("settings", [PISettings(name="pi", feedforward=False),
                                      LQRSettings(name="lqr", feedforward=False)], ids=["pi", "lqr"])
def test_linear_form_at_other_radii_is_the_step_there(settings):
    line = load_design(ROOT / "designs" / "process-line-6span.yaml").line
    ctrl = design_controller(settings, line)
    ctrl.limits = ctrl.limits * 1e6  # no saturation: the linear form has none
    far = roll_radii(line, 5)[-1]  # unwind empty, rewind full: far from the file's radii
    got, dys, drs = _response(ctrl, far)
    there = _linear(ctrl.as_statespace(radii=far), dys, drs)
    scale = np.abs(got).max()
    np.testing.assert_allclose(got, there, atol=1e-9 * scale)
    # and the form at the file's radii is a different controller (the schedule matters here)
    here = _linear(ctrl.as_statespace(), dys, drs)
    assert np.abs(here - got).max() > 1e-3 * scale
