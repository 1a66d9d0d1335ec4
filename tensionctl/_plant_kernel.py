"""The nonlinear plant's right-hand side and RK4 step as compiled kernels.

Exactly the equations of :meth:`tensionctl.NonlinearPlant.rhs` (see :mod:`tensionctl._physics`
for the roller equations, paper Eqs. 1-5, and :mod:`tensionctl.plant` for the span equations,
Eq. 12 or the mass balance), written element by element without allocation so that a
fixed-step integration costs a few hundred nanoseconds per step on a short line.  The plant's
parameters travel as the tuple :meth:`NonlinearPlant.kernel_arrays` returns::

    (radius, inertia, friction, gain, roll_sign, core, length, scalars)

with ``scalars = [c_h, k_rho, law, stiffness, transport, lam_wound]``: ``law`` 0 for
Neo-Hookean (``stiffness`` = G A), 1 for Hookean (``stiffness`` = E A); ``transport`` 0 for
kinematic, 1 for mass balance.  Tests check these kernels against the numpy plant.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit

__all__ = ["rhs_into", "rk4_into", "tension"]


@njit
def tension(lam: float, law: float, stiffness: float) -> float:
    """Span tension at stretch ``lam``, N: Eq. 17 (Neo-Hookean) or Eq. 18 (Hookean), 0 if slack."""
    if lam < 1.0:
        return 0.0
    if law == 0.0:
        return stiffness * (lam - 1.0 / (lam * lam))
    return stiffness * (lam - 1.0)


@njit
def rhs_into(x: np.ndarray, tau: np.ndarray, P: tuple, tens: np.ndarray, out: np.ndarray) -> None:
    """``out = ẋ`` at state ``x`` with roller torques ``tau`` (N m; motor plus disturbance).

    ``tens`` (n_spans,) is scratch space; on return it holds the span tensions at ``x``.
    """
    radius, inertia, friction, _, roll_sign, core, length, sc = P
    c_h, k_rho, law, stiff, transport, lam_wound = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5]
    nr = radius.shape[0]
    ns = length.shape[0]
    for j in range(ns):
        tens[j] = tension(x[nr + j], law, stiff)
    R0 = x[nr + ns]
    Rn = x[nr + ns + 1]
    for i in range(nr):
        R = radius[i]
        J = inertia[i]
        if i == 0:
            R = R0
            J += 0.25 * k_rho * (R**4 - core[i] ** 4)
        elif i == nr - 1:
            R = Rn
            J += 0.25 * k_rho * (R**4 - core[i] ** 4)
        v = x[i]
        t_down = tens[i] if i < ns else 0.0
        t_up = tens[i - 1] if i >= 1 else 0.0
        R2 = R * R
        wound = roll_sign[i] * c_h * (J / R2 - k_rho * R2) * (v * v)
        load = -friction[i] * v + wound + (t_down - t_up) * R2
        out[i] = (load + tau[i] * R) / J
    for j in range(ns):
        lam = x[nr + j]
        if transport == 0.0:
            out[nr + j] = lam * (x[j + 1] - x[j]) / length[j]
        else:
            lam_in = lam_wound if j == 0 else x[nr + j - 1]
            out[nr + j] = lam / length[j] * (x[j + 1] - x[j] * lam / lam_in)
    out[nr + ns] = -c_h * x[0] / R0
    out[nr + ns + 1] = c_h * x[nr - 1] / Rn


@njit
def rk4_into(x: np.ndarray, tau: np.ndarray, P: tuple, h: float, steps: int, k1_out: np.ndarray,
             work: np.ndarray, tens: np.ndarray) -> int:
    """Advance ``x`` in place by ``steps`` classical RK4 steps of ``h`` s with ``tau`` held.

    ``k1_out`` receives ``ẋ`` at the initial state (the first stage); ``work`` is scratch of
    shape (5, n_states).  Returns the number of right-hand-side evaluations.
    """
    n = x.shape[0]
    k2, k3, k4, xt = work[0], work[1], work[2], work[3]
    k1 = work[4]
    for s in range(steps):
        rhs_into(x, tau, P, tens, k1)
        if s == 0:
            for i in range(n):
                k1_out[i] = k1[i]
        for i in range(n):
            xt[i] = x[i] + 0.5 * h * k1[i]
        rhs_into(xt, tau, P, tens, k2)
        for i in range(n):
            xt[i] = x[i] + 0.5 * h * k2[i]
        rhs_into(xt, tau, P, tens, k3)
        for i in range(n):
            xt[i] = x[i] + h * k3[i]
        rhs_into(xt, tau, P, tens, k4)
        for i in range(n):
            x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return 4 * steps
