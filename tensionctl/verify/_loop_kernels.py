"""The sampled-data closed loop as compiled kernels: the plant integrated by fixed-step RK4
(:mod:`tensionctl._plant_kernel`) under a compiled PI or LQR step
(:mod:`tensionctl.design._step_kernels`), with measurement noise, the load-cell filter,
zero-order hold and the divergence check of :func:`tensionctl.verify.simulate`.

The run records raw arrays (state and inputs at every sample, which inputs were clipped, the
stretch rates); :func:`tensionctl.verify.simulate` turns them into signals, events and metrics
exactly as it does for its Python loop.

``run = (h, substeps (int), Ts, speed_limit, tension_limit, lc_pole, driven (int))``; ``meas = (kind (int),
index (int), is_tension (bool))`` with ``kind`` 0 span tension, 1 roller speed, 2 roll radius;
``tables = (r (n, n_refs), d (n, n_rollers), noise (n or 0, n_meas))``; ``rec = (X (n, n_states),
U (n, n_inputs), HIT (n, n_inputs) bool, DLAM (n, n_spans))``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .._plant_kernel import rk4_into, rhs_into, tension
from ..design._step_kernels import lqr_step, pi_step

__all__ = ["run_lqr", "run_pi"]


@njit
def _observe(k: int, x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple,
             y: np.ndarray, y_filt: np.ndarray) -> bool:
    """Record the state of sample ``k`` and form the measurements ``y``; False if the state has
    left the physical range (the run stops there)."""
    radius, sc = P[0], P[7]
    nr, ns = radius.shape[0], P[6].shape[0]
    speed_limit, tension_limit, lc_pole = run[3], run[4], run[5]
    kind, index, is_t = meas
    X = rec[0]
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    for i in range(nr):
        if not abs(x[i]) < speed_limit:
            return False
    for j in range(ns):
        if not tension(x[nr + j], sc[2], sc[3]) < tension_limit:
            return False
    for i in range(x.shape[0]):
        X[k, i] = x[i]
    noise = tables[2]
    for m in range(y.shape[0]):
        if kind[m] == 0:
            y[m] = tension(x[nr + index[m]], sc[2], sc[3])
        elif kind[m] == 1:
            y[m] = x[index[m]]
        else:
            y[m] = x[nr + ns + index[m]]
        if noise.shape[0] > 0:
            y[m] = y[m] + noise[k, m]
        if lc_pole != 0.0:
            if k > 0 and is_t[m]:
                y_filt[m] = lc_pole * y_filt[m] + (1 - lc_pole) * y[m]
            else:
                y_filt[m] = y[m]
            y[m] = y_filt[m]
    return True


@njit
def _advance(k: int, x: np.ndarray, u: np.ndarray, hit: np.ndarray, P: tuple, run: tuple, tables: tuple,
             rec: tuple, tau: np.ndarray, k1: np.ndarray, work: np.ndarray, tens: np.ndarray) -> int:
    """Record the inputs of sample ``k`` and integrate to the next sample with them held;
    returns the right-hand-side evaluations spent."""
    gain = P[3]
    h, substeps, driven = run[0], run[1], run[6]
    d = tables[1]
    _, U, HIT, DLAM = rec
    nr = tau.shape[0]
    ns = DLAM.shape[1]
    for a in range(u.shape[0]):
        U[k, a] = u[a]
        HIT[k, a] = hit[a]
    for i in range(nr):
        tau[i] = d[k, i]
    for a in range(driven.shape[0]):
        tau[driven[a]] = gain[driven[a]] * u[a] + d[k, driven[a]]
    if k == U.shape[0] - 1:  # last sample: only its stretch rates
        rhs_into(x, tau, P, tens, k1)
        calls = 1
    else:
        calls = rk4_into(x, tau, P, h, substeps, k1, work, tens)
    for j in range(ns):
        DLAM[k, j] = k1[nr + j]
    return calls


@njit
def _scratch(x: np.ndarray, P: tuple, meas: tuple, rec: tuple) -> tuple:
    ny, m = meas[0].shape[0], rec[1].shape[1]
    return (np.empty(ny), np.empty(ny), np.empty(m), np.zeros(m, np.bool_), np.empty(P[0].shape[0]),
            np.empty(x.shape[0]), np.empty((5, x.shape[0])), np.empty(rec[3].shape[1]))


@njit
def run_pi(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
           FF: tuple) -> tuple:
    """The closed loop under the PI step (``C``, ``S``, ``FF``: its arrays) from state ``x``
    (advanced in place); returns ``(samples completed, right-hand-side evaluations)``."""
    y, y_filt, u, hit, tau, k1, work, tens = _scratch(x, P, meas, rec)
    calls = 0
    for k in range(rec[1].shape[0]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt):
            return k, calls
        pi_step(y, tables[0][k], run[2], C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec[1].shape[0], calls


@njit
def run_lqr(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
            FF: tuple) -> tuple:
    """As :func:`run_pi`, under the LQR step."""
    y, y_filt, u, hit, tau, k1, work, tens = _scratch(x, P, meas, rec)
    calls = 0
    for k in range(rec[1].shape[0]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt):
            return k, calls
        lqr_step(y, tables[0][k], run[2], C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec[1].shape[0], calls
