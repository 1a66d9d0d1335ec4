"""Shared checks of controller steps for the tests (imported as ``from steps import ...``, as
``lines``): a compiled step against the controller's own over random sequences, and a
controller's step responses to small deviations (for comparison with its linear form)."""

from __future__ import annotations

import numpy as np


def assert_compiled_steps_match(ctrl, cs, step, line, *, steps: int = 400, kick: int = 40, seed: int = 3,
                                past: bool = False) -> int:
    """Step ``ctrl`` (its own :meth:`step`) and the compiled ``step`` with ``cs`` (its
    :class:`~tensionctl.design._kernel_arrays.CompiledStep`) side by side from the operating
    point over ``steps`` random measurements and references (0.2 % noise), the roll radii drawn
    between the line's core and full radii (``past``: 10 % beyond each end too), every ``kick``
    steps a saturating kick (measurements ×3) so that the anti-windup branches run; the inputs
    to rtol 1e-12 and the same saturated inputs at each step.  Returns the steps that saturated,
    asserted strictly between 0 and ``steps``."""
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    dt = ctrl.sample_time or 1e-3
    rng = np.random.default_rng(seed)
    u, hit = np.empty(len(ctrl.input_names)), np.zeros(len(ctrl.input_names), bool)
    lo = np.array([line.rollers[0].core_radius, line.rollers[-1].core_radius])
    hi = np.array([line.rollers[0].full_radius, line.rollers[-1].full_radius])
    saturated = 0
    for k in range(steps):
        y = y0 * (1 + 2e-3 * rng.standard_normal(len(y0)))
        y[-2:] = lo + (hi - lo) * rng.random(2) * 1.2 - 0.1 * (hi - lo) if past else lo + (hi - lo) * rng.random(2)
        r = r0 * (1 + 2e-3 * rng.standard_normal(len(r0)))
        if k % kick == kick // 2:
            y[:-2] *= 3.0  # a kick that saturates, so the anti-windup branches run
        ref = ctrl.step(y, r, dt=dt)
        step(y, r, dt, cs.params, cs.state, cs.feedforward, u, hit)
        np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-12 * np.abs(ctrl.limits).max())
        assert tuple(n for n, h in zip(ctrl.input_names, hit) if h) == ctrl.info.saturated
        saturated += bool(hit.any())
    assert 0 < saturated < steps  # both branches exercised
    return saturated


def step_differences(ctrl, y0: np.ndarray, r0: np.ndarray, dys: np.ndarray, drs: np.ndarray) -> np.ndarray:
    """``ctrl``'s inputs over the sequence of measurement deviations ``dys`` (steps, n_meas: all
    but the two roll radii, which stay at ``y0``'s) and reference deviations ``drs`` from
    ``y0``, ``r0``, minus its inputs with none (each run from a reset and one step at ``y0``,
    ``r0``): the response a linear form must reproduce, shape (steps, n_inputs)."""
    n = dys.shape[1]
    runs = []
    for scale in (1.0, 0.0):
        ctrl.reset()
        ctrl.step(y0, r0)
        runs.append(np.array([ctrl.step(np.concatenate([y0[:n] + scale * dy, y0[-2:]]), r0 + scale * dr)
                              for dy, dr in zip(dys, drs)]))
    return runs[0] - runs[1]


def linear_response(ss, dys: np.ndarray, drs: np.ndarray) -> np.ndarray:
    """The discrete linear system ``ss``'s outputs from rest over the inputs ``[dy, dr]`` of
    :func:`step_differences` (steps, n_outputs)."""
    x = np.zeros(ss.nstates)
    out = []
    for dy, dr in zip(dys, drs):
        w = np.concatenate([dy, dr])
        out.append(ss.C @ x + ss.D @ w)
        x = ss.A @ x + ss.B @ w
    return np.array(out)
