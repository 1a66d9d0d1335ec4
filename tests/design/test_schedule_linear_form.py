"""The linear form of a gain-scheduled controller at other roll radii (``as_statespace(radii=)``,
used by the loop analysis over the envelope) is what ``step`` does with those radii measured."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tensionctl import load_design
from tensionctl.design import LQRSettings, PISettings, design_controller
from tensionctl.verify.envelope import roll_radii
from steps import linear_response, step_differences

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
    return step_differences(ctrl, y0, r0, dys, drs), dys, drs


@pytest.mark.parametrize("settings", [PISettings(name="pi", feedforward=False),
                                      LQRSettings(name="lqr", feedforward=False)], ids=["pi", "lqr"])
def test_linear_form_at_other_radii_is_the_step_there(settings):
    line = load_design(ROOT / "designs" / "process-line-6span.yaml").line
    ctrl = design_controller(settings, line)
    ctrl.limits = ctrl.limits * 1e6  # no saturation: the linear form has none
    far = roll_radii(line, 5)[-1]  # unwind empty, rewind full: far from the file's radii
    got, dys, drs = _response(ctrl, far)
    there = linear_response(ctrl.as_statespace(radii=far), dys, drs)
    scale = np.abs(got).max()
    np.testing.assert_allclose(got, there, atol=1e-9 * scale)
    # and the form at the file's radii is a different controller (the schedule matters here)
    here = linear_response(ctrl.as_statespace(), dys, drs)
    assert np.abs(here - got).max() > 1e-3 * scale


def _mpc_settings(**kw):
    from tensionctl.design import MPCSettings
    return MPCSettings(name="mpc", sample_time=0.01, horizon=10, eps=1e-10, max_iter=200000,
                       tension_band=(0.01, 100.0), speed_band=(0.0, 100.0), **kw)


def test_mpc_relinearises_where_the_rolls_are_and_its_linear_form_follows():
    """Measured far from its design radii, the MPC rebuilds its model there: its steps are then
    those of an MPC designed there, and ``as_statespace(radii=)`` is the law it runs."""
    line = load_design(ROOT / "designs" / "opp-film-4roll.yaml").line
    far = roll_radii(line, 5)[-1]
    a = design_controller(_mpc_settings(), line)
    there = line.with_radii({line.rollers[0].name: far[0], line.rollers[-1].name: far[1]})
    b = design_controller(_mpc_settings(), there)
    rng = np.random.default_rng(2)
    y0, r0 = b.measurements_at_operating_point(), b.references_at_operating_point()
    n = len(y0) - 2
    ss = a.as_statespace(radii=far)
    z = np.zeros(ss.nstates)
    for k in range(25):
        dy = 1e-4 * rng.standard_normal(n) * b.scale if k else np.zeros(n)
        dr = 1e-4 * rng.standard_normal(len(r0)) * np.abs(r0) if k else np.zeros(len(r0))
        ua = a.step(np.concatenate([y0[:n] + dy, y0[-2:]]), r0 + dr)
        ub = b.step(np.concatenate([y0[:n] + dy, y0[-2:]]), r0 + dr)
        np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-7 * b.limits.max())
        w = np.concatenate([dy, dr])
        np.testing.assert_allclose(ua - b.u0, ss.C @ z + ss.D @ w, atol=1e-6 * b.limits.max())
        z = ss.A @ z + ss.B @ w
    assert a.info.relinearised == 1 and b.info.relinearised == 0
    # and without re-linearising the law stays the design radii's, a different one there
    fixed = design_controller(_mpc_settings(relinearise=None), line)
    assert np.allclose(fixed.as_statespace(radii=far).D, fixed.as_statespace().D)
    assert not np.allclose(ss.D, fixed.as_statespace().D, rtol=1e-3)
