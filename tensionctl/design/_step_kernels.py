"""Compiled sampled-data steps of the PI and LQR controllers (and their feed-forward).

These are the steps of :meth:`PIController.step` and :meth:`LQRController.step` written
element by element without allocation, for the compiled closed-loop simulator
(:mod:`tensionctl.verify._loop_kernels`); the Python methods stay the reference and the tests
check the two step for step.  Each controller hands its gains and schedules over as arrays
(``kernel_arrays()``) and its memory as arrays the kernel updates in place
(``kernel_state()``, written back by ``kernel_state_done()``).

Layouts (all float64 unless marked int):

* feed-forward ``FF = (radius, inertia, friction, gain, roll_sign, core, t0, ratio,
  zone_of_span (int), setpoint (int), driven (int), [c_h, k_rho, enabled], u0)``;
* schedules: ``radii`` (rows, P) padded, ``npts`` (int, rows) valid points per row, ``col``
  (int, rows) the roll whose radius schedules the row (0 unwind, 1 rewind, -1 none: the
  row's first radius).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = ["feedforward_into", "lqr_step", "pi_step"]


@njit
def _sign(a: float) -> float:
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return a  # 0 (or nan), as np.sign


@njit
def _where(radii: np.ndarray, npts: int, R: float) -> tuple:
    """``(k, w, exact)`` of :func:`tensionctl.design.base.interpolate` on ``radii[:npts]``:
    the value is ``v[k]`` if ``exact`` else ``v[k] + w (v[k+1] - v[k])``."""
    if npts == 1 or R <= radii[0]:
        return 0, 0.0, True
    if R >= radii[npts - 1]:
        return npts - 1, 0.0, True
    k = 0
    while radii[k] < R:  # searchsorted (left)
        k += 1
    k = min(k - 1, npts - 2)
    return k, (R - radii[k]) / (radii[k + 1] - radii[k]), False


@njit
def _at(v0: float, v1: float, w: float, exact: bool) -> float:
    return v0 if exact else v0 + w * (v1 - v0)


@njit
def _radius(col: int, first: float, R0: float, Rn: float) -> float:
    if col == 0:
        return R0
    if col == 1:
        return Rn
    return first


@njit
def _ff_tensions(FF: tuple, r_t: np.ndarray, out: np.ndarray) -> None:
    """Steady span tensions for zone setpoints ``r_t`` (:meth:`Feedforward.tensions`)."""
    t0, zone_of_span, setpoint = FF[6], FF[8], FF[9]
    for j in range(t0.shape[0]):
        z = zone_of_span[j]
        out[j] = t0[j] + (r_t[z] - t0[setpoint[z]])


@njit
def feedforward_into(FF: tuple, r_t: np.ndarray, v_line: float, accel: float, R0: float, Rn: float,
                     t_work: np.ndarray, out: np.ndarray) -> None:
    """Feed-forward input of every driven roller (:class:`Feedforward`), or the steady input
    ``u0`` when the design has feed-forward off."""
    radius, inertia, friction, gain, roll_sign, core = FF[0], FF[1], FF[2], FF[3], FF[4], FF[5]
    ratio, driven, sc, u0 = FF[7], FF[10], FF[11], FF[12]
    if sc[2] == 0.0:
        for a in range(driven.shape[0]):
            out[a] = u0[a]
        return
    c_h, k_rho = sc[0], sc[1]
    nr = radius.shape[0]
    ns = t_work.shape[0]
    _ff_tensions(FF, r_t, t_work)
    for a in range(driven.shape[0]):
        i = driven[a]
        R = radius[i]
        J = inertia[i]
        if i == 0:
            R = R0
            J += 0.25 * k_rho * (R**4 - core[i] ** 4)
        elif i == nr - 1:
            R = Rn
            J += 0.25 * k_rho * (R**4 - core[i] ** 4)
        v = ratio[i] * v_line
        t_down = t_work[i] if i < ns else 0.0
        t_up = t_work[i - 1] if i >= 1 else 0.0
        R2 = R * R
        wound = roll_sign[i] * c_h * (J / R2 - k_rho * R2) * (v * v)
        load = -friction[i] * v + wound + (t_down - t_up) * R2
        out[a] = (-load + J * ratio[i] * accel) / (R * gain[i])


@njit
def _acceleration(mem: np.ndarray, v_line: float, dt: float) -> float:
    """Line acceleration from the speed reference's change (``mem[0]``: last reference, nan at start)."""
    accel = 0.0 if math.isnan(mem[0]) else (v_line - mem[0]) / dt
    mem[0] = v_line
    return accel


@njit
def _saturate(u: np.ndarray, limits: np.ndarray, hit: np.ndarray, push: np.ndarray) -> None:
    """Clip ``u`` in place at ±limits; ``hit`` where clipped, ``push`` the sign of the excess."""
    for a in range(u.shape[0]):
        s = min(max(u[a], -limits[a]), limits[a])
        hit[a] = s != u[a]
        push[a] = _sign(u[a] - s)
        u[a] = s


@njit
def pi_step(y: np.ndarray, r: np.ndarray, dt: float, C: tuple, S: tuple, FF: tuple,
            u: np.ndarray, hit: np.ndarray) -> None:
    """One step of the cascaded PI (:meth:`PIController.step`).

    ``C = (tz (int), ratio, col (int), npts (int), radii, kv (nd, P, 2), kt (nt, P, 2),
    tcut (nt, P), rcut (nt, P), limits)``: tension zones' driven index, steady speed ratios,
    schedules, PI gains, load-cell filter and prefilter cut-offs (rad/s, inf: none), torque
    limits.  ``S = (It, Iv, tf, rf, mem, work, t_work)``: integrators, filter states,
    ``mem = [last speed reference (nan at start), 1 before the first step]``, scratch
    ``work`` (8, max(nd, nt)) and ``t_work`` (n_spans,).
    """
    tz, ratio, col, npts, radii, kv, kt, tcut, rcut, limits = C
    It, Iv, tf, rf, mem, work, t_work = S
    nt, nd = tz.shape[0], ratio.shape[0]
    R0, Rn = y[nt + nd], y[nt + nd + 1]
    v_line = r[nt]
    dv, kpv, push, e_t, kpt, kit, kiv, e_v = work[0], work[1], work[2], work[3], work[4], work[5], work[6], work[7]
    for a in range(nd):
        dv[a] = 0.0
    first = mem[1] != 0.0
    for k in range(nt):
        zi = tz[k]
        n = npts[zi]
        R = _radius(col[zi], radii[zi, 0], R0, Rn)
        j, w, exact = _where(radii[zi], n, R)
        j1 = min(j + 1, n - 1)
        kpt[k] = _at(kt[k, j, 0], kt[k, j1, 0], w, exact)
        kit[k] = _at(kt[k, j, 1], kt[k, j1, 1], w, exact)
        cut = math.inf if math.isinf(tcut[k, 0]) else _at(tcut[k, j], tcut[k, j1], w, exact)
        rc = math.inf if math.isinf(rcut[k, 0]) else _at(rcut[k, j], rcut[k, j1], w, exact)
        if first:
            tf[k] = y[k]
            rf[k] = r[k]
        pole = math.exp(-cut * dt)
        tf[k] = pole * tf[k] + (1.0 - pole) * y[k]
        rpole = math.exp(-rc * dt)
        rf[k] = rpole * rf[k] + (1.0 - rpole) * r[k]
        e_t[k] = rf[k] - tf[k]
        dv[zi] = kpt[k] * e_t[k] + It[k]
    mem[1] = 0.0
    accel = _acceleration(mem, v_line, dt)
    feedforward_into(FF, rf, v_line, accel, R0, Rn, t_work, u)
    for a in range(nd):
        n = npts[a]
        R = _radius(col[a], radii[a, 0], R0, Rn)
        j, w, exact = _where(radii[a], n, R)
        j1 = min(j + 1, n - 1)
        kpv[a] = _at(kv[a, j, 0], kv[a, j1, 0], w, exact)
        kiv[a] = _at(kv[a, j, 1], kv[a, j1, 1], w, exact)
        e_v[a] = ratio[a] * v_line + dv[a] - y[nt + a]
        u[a] = u[a] + kpv[a] * e_v[a] + Iv[a]
    _saturate(u, limits, hit, push)
    for a in range(nd):  # anti-windup: hold an integrator that would push a clipped input further
        if not (hit[a] and _sign(kiv[a] * e_v[a]) == push[a]):
            Iv[a] += dt * kiv[a] * e_v[a]
    for k in range(nt):
        zi = tz[k]
        if not (hit[zi] and _sign(kit[k] * e_t[k] * kpv[zi]) == push[zi]):
            It[k] += dt * kit[k] * e_t[k]


@njit
def _gain(K: np.ndarray, b: int, j: int, j1: int, w: float, exact: bool, a: int, c: int) -> float:
    return _at(K[b, j, a, c], K[b, j1, a, c], w, exact)


@njit
def lqr_step(y: np.ndarray, r: np.ndarray, dt: float, C: tuple, S: tuple, FF: tuple,
             u: np.ndarray, hit: np.ndarray) -> None:
    """One step of the LQR with integral action (:meth:`LQRController.step`).

    ``C = (kind (int, nx), elem (int, nx), int_state (int, nz), ns (int, nb), ni (int, nb),
    nu (int, nb), xrows (int, nb × max ns), urows (int, nb × max nu), zoff (int, nb),
    col (int, nb), npts (int, nb), radii (nb, P), K (nb, P, max nu, max ns + max ni),
    limits)``: the layout of the measured states (``kind`` 0 tension of span ``elem``, 1 speed
    of roller ``elem``), the integrated states, and each block's rows, columns and gain
    schedule.  ``S = (z, mem, x_ref, e_int, push, t_work)``: integrals, ``mem = [last speed
    reference (nan at start)]`` and scratch.
    """
    kind, elem, int_state, bns, bni, bnu, xrows, urows, zoff, col, npts, radii, K, limits = C
    z, mem, x_ref, e_int, push, t_work = S
    nx = kind.shape[0]
    R0, Rn = y[nx], y[nx + 1]
    v_line = r[r.shape[0] - 1]
    ratio = FF[7]
    _ff_tensions(FF, r, t_work)
    for i in range(nx):
        x_ref[i] = t_work[elem[i]] if kind[i] == 0 else ratio[elem[i]] * v_line
    accel = _acceleration(mem, v_line, dt)
    feedforward_into(FF, r, v_line, accel, R0, Rn, t_work, u)
    for q in range(int_state.shape[0]):
        e_int[q] = y[int_state[q]] - x_ref[int_state[q]]
    for b in range(bns.shape[0]):
        n = npts[b]
        j, w, exact = _where(radii[b], n, _radius(col[b], radii[b, 0], R0, Rn))
        j1 = min(j + 1, n - 1)
        ns, ni = bns[b], bni[b]
        for a in range(bnu[b]):
            acc_x = 0.0
            for c in range(ns):
                s = xrows[b, c]
                acc_x += _gain(K, b, j, j1, w, exact, a, c) * (y[s] - x_ref[s])
            acc_z = 0.0
            for c in range(ni):
                acc_z += _gain(K, b, j, j1, w, exact, a, ns + c) * z[zoff[b] + c]
            u[urows[b, a]] -= acc_x + acc_z
    _saturate(u, limits, hit, push)
    for b in range(bns.shape[0]):  # anti-windup: hold an integral that would push a clipped input further
        n = npts[b]
        j, w, exact = _where(radii[b], n, _radius(col[b], radii[b, 0], R0, Rn))
        j1 = min(j + 1, n - 1)
        ns = bns[b]
        for c in range(bni[b]):
            q = zoff[b] + c
            dz = dt * e_int[q]
            worsen = False
            for a in range(bnu[b]):
                effect = -_gain(K, b, j, j1, w, exact, a, ns + c)
                i = urows[b, a]
                if hit[i] and effect != 0.0 and _sign(effect * dz) == push[i]:
                    worsen = True
            if not worsen:
                z[q] += dz
