"""The compiled step of the generic linear state-space controller and the closed loop that runs
it (:class:`tensionctl.design.statespace.StateSpaceController`).

Its own file, so that it is written next to the plant's kernels without editing them: it reuses
their observation, integration, feed-forward and saturation helpers from
:mod:`tensionctl._kernels` (inlined by numba into :func:`run_ss`).  numba's cache of
:func:`run_ss` must therefore be invalidated when :mod:`tensionctl._kernels` changes:
:mod:`tensionctl._jit` keys its cache on every ``tensionctl/_kernels*.py`` file.

Its arguments are the named tuples of :mod:`tensionctl._kernel_types` (the controller's
:class:`~tensionctl._kernel_types.StateSpaceParams` and
:class:`~tensionctl._kernel_types.StateSpaceMemory`, the plant's, feed-forward's and loop's as
:mod:`tensionctl._kernels`).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from ._kernels import _acceleration, _advance, _observe, _saturate, _sign, feedforward_into

__all__ = ["ss_step", "run_ss", "run_ss_eccentric"]


@njit(inline=True)
def ss_step(y: np.ndarray, r: np.ndarray, dt: float, C: tuple, S: tuple, FF: tuple,
            u: np.ndarray, hit: np.ndarray) -> None:
    """One step of the state-space controller (:meth:`StateSpaceController.step`):
    ``u = clip(u_ff + Cm x + D w)``, ``x <- A x + B w`` with conditional anti-windup.

    ``y`` (n_y + 2,) measurements then the roll radii (m), ``r`` (n_r,) references, ``dt`` s;
    writes ``u`` (n_u,) and ``hit`` (bool, n_u).
    """
    A, B, Cm, D, y_op, r_op, hold, limits = C.A, C.B, C.Cm, C.D, C.y_op, C.r_op, C.hold, C.limits
    x, mem, w, xn, push, t_work = S.x, S.mem, S.w, S.x_next, S.push, S.t_work
    ny, nr, n, nu = y_op.shape[0], r_op.shape[0], x.shape[0], u.shape[0]
    nw = ny + nr
    R0, Rn = y[ny], y[ny + 1]
    v_line = r[nr - 1]
    for i in range(ny):
        w[i] = y[i] - y_op[i]
    for i in range(nr):
        w[ny + i] = r[i] - r_op[i]
    accel = _acceleration(mem, v_line, dt)
    feedforward_into(FF, r, v_line, accel, R0, Rn, t_work, u)
    for a in range(nu):
        acc_x = 0.0
        for j in range(n):
            acc_x += Cm[a, j] * x[j]
        acc_w = 0.0
        for i in range(nw):
            acc_w += D[a, i] * w[i]
        u[a] = u[a] + acc_x + acc_w
    _saturate(u, limits, hit, push)
    any_hit = False
    for a in range(nu):
        if hit[a]:
            any_hit = True
    for j in range(n):
        acc = 0.0
        for c in range(n):
            acc += A[j, c] * x[c]
        acc_w = 0.0
        for i in range(nw):
            acc_w += B[j, i] * w[i]
        xn[j] = acc + acc_w
    for j in range(n):
        held = False
        if any_hit and hold[j]:  # anti-windup: hold a state whose update pushes a clipped input further
            dx = xn[j] - x[j]
            for a in range(nu):
                if hit[a] and Cm[a, j] != 0.0 and _sign(Cm[a, j] * dx) == push[a]:
                    held = True
        if not held:
            x[j] = xn[j]


@njit(refcount=False)
def run_ss(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
           FF: tuple, W: tuple) -> tuple:
    """The closed loop under the state-space step (``C``, ``S``, ``FF``: its arrays) from state
    ``x`` (advanced in place), ``W`` its work arrays; returns ``(samples completed,
    right-hand-side evaluations)``, as :func:`tensionctl._kernels.run_pi` (and, as it, compiled
    without reference counting)."""
    if P.damping != 0.0:
        return _run_ss_damped(x, P, run, meas, tables, rec, C, S, FF, W)
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, False):
            return k, calls
        ss_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec.U.shape[1], calls


@njit(refcount=False)
def _run_ss_damped(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
                   FF: tuple, W: tuple) -> tuple:
    """:func:`run_ss` on a damped web (its own loop, as :func:`tensionctl._kernels._run_pi_damped`:
    ``_observe``'s damping pass is compiled in only here)."""
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, True):
            return k, calls
        ss_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec.U.shape[1], calls


@njit(refcount=False)
def run_ss_eccentric(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple,
                     S: tuple, FF: tuple, W: tuple) -> tuple:
    """:func:`run_ss` on a plant with an eccentric roll (an elastic web; its own loop, as
    :func:`tensionctl._kernels.run_pi_eccentric`)."""
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, False):
            return k, calls
        ss_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens, True)
    return rec.U.shape[1], calls
