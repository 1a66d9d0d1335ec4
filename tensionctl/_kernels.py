"""The compiled kernels of the closed-loop simulator: the nonlinear plant's right-hand side and
RK4 step, the PI and LQR controllers' sampled-data steps (with their feed-forward), and the
closed loop that runs them sample by sample.

The physics is not written here: the plant and the feed-forward call the scalar equations of
:mod:`tensionctl.equations` (the numpy plant's too), compiled and inlined.  numba keys its cache
on each function's own file, so :mod:`tensionctl._jit` names the cache folder after a digest of
the kernel files and the equations (an edit in an inlined callee cannot leave a stale kernel).

Everything here is plain numerical Python written element by element without allocation;
:func:`tensionctl._jit.njit` compiles it.  The numpy code stays the reference: the plant kernel
equals :meth:`tensionctl.NonlinearPlant.rhs` (paper Eqs. 1-5 and 12, or the mass balance; see
:mod:`tensionctl._physics`), the steps equal :meth:`PIController.step` and
:meth:`LQRController.step`, and tests check each of them and whole runs against the numpy loop
of :func:`tensionctl.verify.simulate`.

The kernels' arguments are the named tuples of :mod:`tensionctl._kernel_types` (``P`` the
plant, ``FF`` the feed-forward, ``C`` and ``S`` a controller's constants and memory, ``run``,
``meas``, ``tables``, ``rec`` and ``W`` the loop's); numba compiles a named tuple as a tuple, so
the names cost nothing.  The closed loops allocate nothing (their caller passes ``W``, the
work arrays) and are compiled without numba's reference counting (:func:`tensionctl._jit.njit`
``refcount=False``), which would otherwise count every array of every tuple handed to an
inlined helper, every call: with the counting the loops ran 7-10x slower on the 5-span line
(issue 16); numba structrefs cut that about 2x; flat arguments cannot be inlined past 30 of them
(``benchmarks/bench_kernel_calls.py`` measures the three).
"""

from __future__ import annotations

import math

import numpy as np

from . import equations as _eq
from ._jit import njit

__all__ = ["damped", "feedforward_into", "lqr_step", "pi_step", "rhs_into", "rk4_into", "run_lqr", "run_pi",
           "span_tension", "tension", "rhs_eccentric_into", "run_pi_eccentric", "run_lqr_eccentric"]


# ------------------------------------------------------------------------------------ plant
# the equations (tensionctl.equations), compiled to be inlined: scalar arguments only, so that
# inlining them costs no reference counting
_neo_hookean = njit(inline=True)(_eq.neo_hookean_tension)
_hookean = njit(inline=True)(_eq.hookean_tension)
_roll_inertia = njit(inline=True)(_eq.roll_inertia)
_winding = njit(inline=True)(_eq.winding_factor)
_roller_load = njit(inline=True)(_eq.roller_load)
_speed_rate = njit(inline=True)(_eq.speed_rate)
_feedforward_input = njit(inline=True)(_eq.feedforward_input)
_radius_rate = njit(inline=True)(_eq.radius_rate)
_kinematic = njit(inline=True)(_eq.kinematic_relative_rate)
_mass_balance = njit(inline=True)(_eq.mass_balance_relative_rate)
_speed_rate_r = njit(inline=True)(_eq.speed_rate_reciprocal)
_kinematic_r = njit(inline=True)(_eq.kinematic_relative_rate_reciprocal)
_mass_balance_r = njit(inline=True)(_eq.mass_balance_relative_rate_reciprocal)
_span_length = njit(inline=True)(_eq.span_length)
_moving_rate = njit(inline=True)(_eq.moving_length_relative_rate)
_carriage_acceleration = njit(inline=True)(_eq.carriage_acceleration)


@njit(inline=True)
def tension(lam: float, law: float, stiffness: float) -> float:
    """Span tension at stretch ``lam``, N: Eq. 17 (Neo-Hookean) or Eq. 18 (Hookean), 0 if slack."""
    if lam < 1.0:
        return 0.0
    if law == 0.0:
        return _neo_hookean(lam, stiffness)
    return _hookean(lam, stiffness)


@njit(inline=True)
def damped(t: float, x: np.ndarray, j: int, nr: int, length: np.ndarray, transport: float, lam_wound: float,
           c: float) -> float:
    """Span ``j``'s elastic tension ``t`` (N) at state ``x`` with a damped web's ``c λ̇/λ`` added
    (``c`` N s; ``transport``, ``lam_wound`` as :class:`PlantArrays`), λ̇/λ from the span model,
    clipped at 0; ``t`` itself if slack.  Called only on a damped web, so that the elastic loops
    stay as they were (a branch inside them doubled the closed loop's cost)."""
    lam = x[nr + j]
    if not lam > 1.0:
        return t
    if transport == 0.0:  # λ̇/λ: Eq. 12 (kinematic) or the mass balance
        g = _kinematic(x[j], x[j + 1], length[j])
    else:
        lam_in = lam_wound if j == 0 else x[nr + j - 1]
        g = _mass_balance(lam, lam_in, x[j], x[j + 1], length[j])
    t = t + c * g
    if t < 0.0:  # a web cannot push
        t = 0.0
    return t


@njit(inline=True)
def span_tension(x: np.ndarray, j: int, P: tuple) -> float:
    """Tension of span ``j`` at state ``x``, N (:meth:`NonlinearPlant.tensions`): the law's, plus on
    a damped web (``P.damping`` = c > 0, N s) ``c λ̇/λ`` from the span model, clipped at 0; 0 if slack."""
    nr = P.radius.shape[0]
    t = tension(x[nr + j], P.law, P.stiffness)
    if P.damping == 0.0:
        return t
    if P.span_carriage[j] >= 0:  # on a carriage: the rate at its length now, with g ẋ / L
        if not x[nr + j] > 1.0:
            return t
        t = t + P.damping * _moving_span_rate(x, j, nr, P)
        return t if t > 0.0 else 0.0
    return damped(t, x, j, nr, P.length, P.transport, P.lam_wound, P.damping)


@njit(inline=True)
def rhs_into(x: np.ndarray, tau: np.ndarray, P: tuple, tens: np.ndarray, out: np.ndarray) -> None:
    """``out = ẋ`` at state ``x`` with roller torques ``tau`` (N m; motor plus disturbance).

    On a line with carriages ``tau`` holds after the rollers' torques each carriage's actuator
    force ``η u`` (N, 0 on a passive one; :meth:`NonlinearPlant.kernel_loads`), shape
    (n_rollers + n_carriages,).  ``tens`` (n_spans,) is scratch space; on return it holds the
    span tensions at ``x``.
    """
    radius, inertia, friction, roll_sign, core, length = P.radius, P.inertia, P.friction, P.roll_sign, P.core, P.length
    c_h, k_rho, law, stiff, transport, lam_wound, jdot = P.c_h, P.k_rho, P.law, P.stiffness, P.transport, \
        P.lam_wound, P.jdot
    inv_length, inv_inertia = P.inv_length, P.inv_inertia
    nr = radius.shape[0]
    ns = length.shape[0]
    inv_in = P.inv_lam_wound
    for j in range(ns):  # tensions (Eqs. 17 / 18) and stretch rates λ̇ = λ g (Eq. 12 or the mass balance)
        lam = x[nr + j]
        inv = 1.0 / lam  # first: the Neo-Hookean law's 1/λ is then the same value (one division per span)
        tens[j] = tension(lam, law, stiff)
        if transport == 0.0:
            out[nr + j] = lam * _kinematic_r(x[j], x[j + 1], inv_length[j])
        else:
            out[nr + j] = lam * _mass_balance_r(lam, inv_in, x[j], x[j + 1], inv_length[j])
        inv_in = inv
    if P.damping != 0.0:  # a damped web: c λ̇/λ
        for j in range(ns):
            tens[j] = damped(tens[j], x, j, nr, length, transport, lam_wound, P.damping)
        if P.car_mass.shape[0] > 0:
            carriage_tensions_into(x, P, tens)
    roll_state = P.roll_state
    for i in range(nr):  # roller speeds, Eqs. 1, 3, 4 times R/J
        t_down = tens[i] if i < ns else 0.0
        t_up = tens[i - 1] if i >= 1 else 0.0
        if roll_state[i] >= 0:  # a roll: its radius is a state and its inertia grows with it
            R = x[roll_state[i]]
            J = _roll_inertia(inertia[i], k_rho, R, core[i])
            load = _roller_load(x[i], t_down, t_up, R, _winding(J, R, k_rho, jdot), friction[i], roll_sign[i], c_h)
            out[i] = _speed_rate(load, tau[i], R, J)
        else:  # roll_sign 0: no winding term (roller_load takes any finite factor there)
            R = radius[i]
            load = _roller_load(x[i], t_down, t_up, R, 0.0, friction[i], roll_sign[i], c_h)
            out[i] = _speed_rate_r(load, tau[i], R, inv_inertia[i])
    for i in range(nr):  # roll radii, Eqs. 2, 5
        if roll_state[i] >= 0:
            out[roll_state[i]] = _radius_rate(roll_sign[i], c_h, x[i], x[roll_state[i]])
    if P.car_mass.shape[0] > 0:
        carriages_into(x, P, tau, tens, out)


@njit(inline=True)
def rhs_eccentric_into(x: np.ndarray, tau: np.ndarray, P: tuple, tens: np.ndarray, out: np.ndarray) -> None:
    """:func:`rhs_into` of a plant with an eccentric roll (:mod:`tensionctl.eccentric`; ``P.ecc_index``
    the roll and its angle): the round plant's ``ẋ`` with the web's speed at the roll,
    ``v R_eff/R``, swapped into ``x`` for the spans, then the roll's own rows at its true speed
    (:func:`eccentric_roll_into`); ``x`` is left as it was.  Only the eccentric loops call it, so
    the round plant's loops compile as they were."""
    ie = P.ecc_index[0]
    v = x[ie]
    arm = 1.0 + P.ecc_e * math.sin(x[P.ecc_index[1]] + P.ecc_phase) / x[P.roll_state[ie]]
    x[ie] = v * arm
    rhs_into(x, tau, P, tens, out)
    x[ie] = v
    eccentric_roll_into(x, tau, P, tens, out, ie, arm)


@njit(inline=True)
def eccentric_roll_into(x: np.ndarray, tau: np.ndarray, P: tuple, tens: np.ndarray, out: np.ndarray, i: int,
                        arm: float) -> None:
    """The eccentric roll ``i``'s rows of ``ẋ`` (:mod:`tensionctl.eccentric`), after :func:`rhs_into`
    has written the round plant's at the web's speed (:func:`rhs_eccentric_into`): its speed
    (Eqs. 1, 4 with the tension's moment arm ``R_eff = arm R``), its radius (Eqs. 2, 5) and its
    angle ``θ̇ = v/R``, at its true speed ``x[i]``; ``tens`` the span tensions."""
    ns = P.length.shape[0]
    R = x[P.roll_state[i]]
    J = _roll_inertia(P.inertia[i], P.k_rho, R, P.core[i])
    t_down = arm * tens[i] if i < ns else 0.0
    t_up = arm * tens[i - 1] if i >= 1 else 0.0
    load = _roller_load(x[i], t_down, t_up, R, _winding(J, R, P.k_rho, P.jdot), P.friction[i], P.roll_sign[i], P.c_h)
    out[i] = _speed_rate(load, tau[i], R, J)
    out[P.roll_state[i]] = _radius_rate(P.roll_sign[i], P.c_h, x[i], R)
    out[P.ecc_index[1]] = x[i] / R


@njit(inline=True)
def _moving_span_rate(x: np.ndarray, j: int, nr: int, P: tuple) -> float:
    """``λ̇/λ`` of span ``j`` on a carriage, 1/s: the span model at its length now ``L + g x``
    plus the moving-roller term ``g ẋ / L`` (paper Eq. 12; :func:`stretch_rate_ratio`)."""
    k = P.span_carriage[j]
    geom = P.span_geometry[j]
    L_t = _span_length(P.length[j], geom, x[P.car_x[k]])
    lam = x[nr + j]
    if P.transport == 0.0:
        g = _kinematic(x[j], x[j + 1], L_t)
    else:
        lam_in = P.lam_wound if j == 0 else x[nr + j - 1]
        g = _mass_balance(lam, lam_in, x[j], x[j + 1], L_t)
    return g + _moving_rate(geom, x[P.car_v[k]], L_t)


@njit(inline=True)
def carriage_tensions_into(x: np.ndarray, P: tuple, tens: np.ndarray) -> None:
    """On a damped web, the tension of every span on a carriage with its moving-roller rate:
    ``law(λ) + c λ̇/λ`` clipped at 0 (0 if slack), overwriting :func:`damped`'s fixed-span value."""
    nr = P.radius.shape[0]
    for j in range(P.length.shape[0]):
        if P.span_carriage[j] < 0:
            continue
        lam = x[nr + j]
        t = tension(lam, P.law, P.stiffness)
        if lam > 1.0:
            t = t + P.damping * _moving_span_rate(x, j, nr, P)
            if t < 0.0:
                t = 0.0
        tens[j] = t


@njit(inline=True)
def carriages_into(x: np.ndarray, P: tuple, tau: np.ndarray, tens: np.ndarray, out: np.ndarray) -> None:
    """The carriages' part of ``ẋ`` (:mod:`tensionctl.carriage`), after :func:`rhs_into` has
    written the fixed-span model everywhere: the spans on a carriage get their stretch rate at
    their length now with the moving-roller term (on a damped web, their tension with it,
    which :func:`carriage_tensions_into` gave the rollers before); each carriage's
    ``ẍ = (F0 + η u - g Σ t_j - c ẋ - k x)/m`` (``tens`` the span tensions, ``tau[n_rollers + k]``
    carriage ``k``'s actuator force ``η u``, N)."""
    nr = P.radius.shape[0]
    ns = P.length.shape[0]
    nc = P.car_mass.shape[0]
    sc = P.span_carriage
    for j in range(ns):
        if sc[j] >= 0:
            out[nr + j] = x[nr + j] * _moving_span_rate(x, j, nr, P)
    for k in range(nc):
        total = 0.0
        for j in range(ns):
            if sc[j] == k:
                total += tens[j]
        xs, vs = P.car_x[k], P.car_v[k]
        out[xs] = x[vs]
        out[vs] = _carriage_acceleration(P.car_preload[k] + tau[nr + k], total, x[xs], x[vs], P.car_mass[k], P.car_damping[k],
                                         P.car_stiffness[k], P.car_geometry[k])


@njit(inline=True)
def rk4_into(x: np.ndarray, tau: np.ndarray, P: tuple, h: float, steps: int, k1_out: np.ndarray,
             work: np.ndarray, tens: np.ndarray, eccentric: bool = False) -> int:
    """Advance ``x`` in place by ``steps`` classical RK4 steps of ``h`` s with ``tau`` held.

    ``k1_out`` receives ``ẋ`` at the initial state (the first stage); ``work`` is scratch of
    shape (5, n_states): the four stages and the stage state.  One call site of the
    right-hand side (the stages loop), so that it is compiled once.  Returns the number of
    right-hand-side evaluations.  ``eccentric`` (a constant at each call site: only the
    eccentric loops pass True, so the others compile without it) takes
    :func:`rhs_eccentric_into` for the right-hand side.
    """
    n = x.shape[0]
    xt = work[4]
    for s in range(steps):
        for i in range(n):
            xt[i] = x[i]
        for stage in range(4):
            k = work[stage]
            if eccentric:
                rhs_eccentric_into(xt, tau, P, tens, k)
            else:
                rhs_into(xt, tau, P, tens, k)
            c = h if stage == 2 else 0.5 * h
            if stage < 3:
                for i in range(n):
                    xt[i] = x[i] + c * k[i]
        if s == 0:
            for i in range(n):
                k1_out[i] = work[0, i]
        for i in range(n):
            x[i] = x[i] + (h / 6.0) * (work[0, i] + 2.0 * work[1, i] + 2.0 * work[2, i] + work[3, i])
    return 4 * steps


# ------------------------------------------------------------------------------ controllers
@njit(inline=True)
def _sign(a: float) -> float:
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return a  # 0 (or nan), as np.sign


@njit(inline=True)
def _where(radii: np.ndarray, row: int, npts: int, R: float) -> tuple:
    """``(k, w, exact)`` of :func:`tensionctl.design.base.interpolate` on ``radii[row, :npts]``:
    the value is ``v[k]`` if ``exact`` else ``v[k] + w (v[k+1] - v[k])``.  The table and its row,
    not a view of the row."""
    if npts == 1 or R <= radii[row, 0]:
        return 0, 0.0, True
    if R >= radii[row, npts - 1]:
        return npts - 1, 0.0, True
    k = 0
    while radii[row, k] < R:  # searchsorted (left)
        k += 1
    k = min(k - 1, npts - 2)
    return k, (R - radii[row, k]) / (radii[row, k + 1] - radii[row, k]), False


@njit(inline=True)
def _at(v0: float, v1: float, w: float, exact: bool) -> float:
    return v0 if exact else v0 + w * (v1 - v0)


@njit(inline=True)
def _radius(col: int, first: float, R0: float, Rn: float) -> float:
    if col == 0:
        return R0
    if col == 1:
        return Rn
    return first


@njit(inline=True)
def _ff_tensions(FF: tuple, r_t: np.ndarray, out: np.ndarray) -> None:
    """Steady span tensions for zone references ``r_t`` (:meth:`Feedforward.tensions`)."""
    t0, zone_of_span, setpoint = FF.t0, FF.zone_of_span, FF.setpoint
    for j in range(t0.shape[0]):
        z = zone_of_span[j]
        if setpoint[z] < 0:  # a zone holding its carriage at a position: its load sets the tension
            out[j] = t0[j]
        else:
            out[j] = t0[j] + (r_t[z] - t0[setpoint[z]])


@njit(inline=True)
def feedforward_into(FF: tuple, r_t: np.ndarray, v_line: float, accel: float, R0: float, Rn: float,
                     t_work: np.ndarray, out: np.ndarray) -> None:
    """Feed-forward input of every driven roller (:class:`Feedforward`), or the steady input
    ``u0`` when the design has feed-forward off."""
    if FF.enabled == 0.0:  # checked before the arrays are read: reading them costs as much
        u0 = FF.u0
        for a in range(u0.shape[0]):
            out[a] = u0[a]
        return
    for a in range(FF.driven.shape[0], out.shape[0]):  # an actuated carriage's input: 0 at steady state
        out[a] = 0.0
    radius, inertia, friction, gain, roll_sign, core = FF.radius, FF.inertia, FF.friction, FF.gain, FF.roll_sign, \
        FF.core
    ratio, driven = FF.ratio, FF.driven
    c_h, k_rho, jdot = FF.c_h, FF.k_rho, FF.jdot
    ns = t_work.shape[0]
    _ff_tensions(FF, r_t, t_work)
    for a in range(driven.shape[0]):
        i = driven[a]
        R = radius[i]
        J = inertia[i]
        if roll_sign[i] != 0.0:  # a roll (by its kind): at its measured radius
            R = R0 if roll_sign[i] < 0.0 else Rn
            J = _roll_inertia(J, k_rho, R, core[i])
        v = ratio[i] * v_line
        t_down = t_work[i] if i < ns else 0.0
        t_up = t_work[i - 1] if i >= 1 else 0.0
        load = _roller_load(v, t_down, t_up, R, _winding(J, R, k_rho, jdot), friction[i], roll_sign[i], c_h)
        out[a] = _feedforward_input(load, J, ratio[i], accel, R, gain[i])


@njit(inline=True)
def _acceleration(mem: np.ndarray, v_line: float, dt: float) -> float:
    """Line acceleration from the speed reference's change (``mem[0]``: last reference, nan at start)."""
    accel = 0.0 if math.isnan(mem[0]) else (v_line - mem[0]) / dt
    mem[0] = v_line
    return accel


@njit(inline=True)
def _saturate(u: np.ndarray, limits: np.ndarray, hit: np.ndarray, push: np.ndarray) -> None:
    """Clip ``u`` in place at ±limits; ``hit`` where clipped, ``push`` the sign of the excess."""
    for a in range(u.shape[0]):
        s = min(max(u[a], -limits[a]), limits[a])
        hit[a] = s != u[a]
        push[a] = _sign(u[a] - s)
        u[a] = s


@njit(inline=True)
def _pole(cache: np.ndarray, k: int, at: int, cut: float, dt: float) -> float:
    """``exp(-cut dt)``, the pole of a first-order filter sampled at ``dt``, recomputed only when
    ``cut`` or ``dt`` changed since the last call for row ``k``: a filter without a schedule
    costs no exponential per step."""
    if cache[k, at] != cut or cache[k, at + 1] != dt:
        cache[k, at], cache[k, at + 1], cache[k, at + 2] = cut, dt, math.exp(-cut * dt)
    return cache[k, at + 2]


@njit(inline=True)
def pi_step(y: np.ndarray, r: np.ndarray, dt: float, C: tuple, S: tuple, FF: tuple,
            u: np.ndarray, hit: np.ndarray) -> None:
    """One step of the cascaded PI (:meth:`PIController.step`): ``C`` its
    :class:`~tensionctl._kernel_types.PIParams`, ``S`` its :class:`~tensionctl._kernel_types.PIMemory`
    (updated in place), ``FF`` the feed-forward; writes ``u`` and ``hit``."""
    tz, ratio, col, npts, radii, kv, kt = C.tz, C.ratio, C.col, C.npts, C.radii, C.kv, C.kt
    tcut, rcut, limits = C.tcut, C.rcut, C.limits
    It, Iv, tf, rf, mem, poles = S.It, S.Iv, S.tf, S.rf, S.mem, S.poles
    nt, nd = tz.shape[0], ratio.shape[0]
    R0, Rn = y[y.shape[0] - 2], y[y.shape[0] - 1]  # after the active dancers' carriage speeds
    v_line = r[nt]
    dv, kpv, kiv, e_v, push = S.dv, S.kpv, S.kiv, S.e_v, S.push  # scratch
    e_t, kpt, kit = S.e_t, S.kpt, S.kit
    for a in range(nd):
        dv[a] = 0.0
    first = mem[1] != 0.0
    for k in range(nt):
        zi = tz[k]
        n = npts[zi]
        R = _radius(col[zi], radii[zi, 0], R0, Rn)
        j, w, exact = _where(radii, zi, n, R)
        j1 = min(j + 1, n - 1)
        kpt[k] = _at(kt[k, j, 0], kt[k, j1, 0], w, exact)
        kit[k] = _at(kt[k, j, 1], kt[k, j1, 1], w, exact)
        cut = math.inf if math.isinf(tcut[k, 0]) else _at(tcut[k, j], tcut[k, j1], w, exact)
        rc = math.inf if math.isinf(rcut[k, 0]) else _at(rcut[k, j], rcut[k, j1], w, exact)
        if first:
            tf[k] = y[k]
            rf[k] = r[k]
        pole = _pole(poles, k, 0, cut, dt)
        tf[k] = pole * tf[k] + (1.0 - pole) * y[k]
        rpole = _pole(poles, k, 3, rc, dt)
        rf_old = rf[k]
        rf[k] = rpole * rf[k] + (1.0 - rpole) * r[k]
        e_t[k] = rf[k] - tf[k]
        dv[zi] = kpt[k] * e_t[k] + It[k]
        if C.ffx[k] != 0.0:  # a held carriage: the speed its moving setpoint asks of the drive
            dv[zi] = dv[zi] + C.ffx[k] * (rf[k] - rf_old) / dt
    mem[1] = 0.0
    if C.trim_partner.shape[0] > 0:  # trim: pair, the zones' trims through the trim map
        _trim_into(C, S, R0, Rn)
    accel = _acceleration(mem, v_line, dt)
    feedforward_into(FF, rf, v_line, accel, R0, Rn, S.t_work, u)
    for a in range(nd):
        n = npts[a]
        R = _radius(col[a], radii[a, 0], R0, Rn)
        j, w, exact = _where(radii, a, n, R)
        j1 = min(j + 1, n - 1)
        kpv[a] = _at(kv[a, j, 0], kv[a, j1, 0], w, exact)
        kiv[a] = _at(kv[a, j, 1], kv[a, j1, 1], w, exact)
        e_v[a] = ratio[a] * v_line + dv[a] - y[nt + a]
        u[a] = u[a] + kpv[a] * e_v[a] + Iv[a]
    for m in range(C.act_u.shape[0]):  # an active dancer: η u = -K_t (t_m - r_f) - c_a ẋ
        q = C.act_t[m]
        u[C.act_u[m]] = -(C.act_kt[m] * (y[q] - rf[q]) + C.act_kv[m] * y[C.act_v[m]])
    _saturate(u, limits, hit, push)
    for a in range(nd):  # anti-windup: hold an integrator that would push a clipped input further
        if not (hit[a] and _sign(kiv[a] * e_v[a]) == push[a]):
            Iv[a] += dt * kiv[a] * e_v[a]
    for k in range(nt):
        zi = tz[k]
        if not (hit[zi] and _sign(kit[k] * e_t[k] * kpv[zi]) == push[zi]):
            It[k] += dt * kit[k] * e_t[k]


@njit(inline=True)
def _trim_into(C: tuple, S: tuple, R0: float, Rn: float) -> None:
    """The drives' speed-reference trims ``T dv`` in place of the zones' ``dv`` (``S.dv``; ``T``
    :func:`tensionctl.design.pi.trim.trim_matrix` at the speed loops' gains and the drives' radii
    now: the fixed ``C.trim_cascade``, and minus ``g_k / g_p`` at the partner ``p`` of each
    paired zone ``k``, ``g = k_p,v η / R``), as :meth:`PIController.step` applies it."""
    dv, out, kpv = S.dv, S.dv_out, S.kpv
    col, npts, radii, kv = C.col, C.npts, C.radii, C.kv
    cascade, partner, tgain, trad = C.trim_cascade, C.trim_partner, C.trim_gain, C.trim_radius
    nd = dv.shape[0]
    for a in range(nd):  # every drive's speed-loop gain first: a pair's share needs its partner's
        n = npts[a]
        j, w, exact = _where(radii, a, n, _radius(col[a], radii[a, 0], R0, Rn))
        kpv[a] = _at(kv[a, j, 0], kv[a, min(j + 1, n - 1), 0], w, exact)
    for i in range(nd):
        acc = 0.0
        for k in range(nd):
            acc += cascade[i, k] * dv[k]
        out[i] = acc
    for k in range(nd):
        p = partner[k]
        if p >= 0:
            gk = kpv[k] * tgain[k] / _radius(col[k], trad[k], R0, Rn)
            gp = kpv[p] * tgain[p] / _radius(col[p], trad[p], R0, Rn)
            out[p] -= gk / gp * dv[k]
    for i in range(nd):
        dv[i] = out[i]


@njit(inline=True)
def _gain(K: np.ndarray, b: int, j: int, j1: int, w: float, exact: bool, a: int, c: int) -> float:
    return _at(K[b, j, a, c], K[b, j1, a, c], w, exact)


@njit(inline=True)
def lqr_step(y: np.ndarray, r: np.ndarray, dt: float, C: tuple, S: tuple, FF: tuple,
             u: np.ndarray, hit: np.ndarray) -> None:
    """One step of the LQR with integral action (:meth:`LQRController.step`): ``C`` its
    :class:`~tensionctl._kernel_types.LQRParams` (on a damped web with the measurement map
    ``C_y⁻¹`` in CSR form: state deviation ``C_y⁻¹ (y - xop) + xop - x_ref``; ``mptr`` empty: the
    measurements are the states), ``S`` its :class:`~tensionctl._kernel_types.LQRMemory`."""
    kind, elem, int_state, bns, bni, bnu = C.kind, C.elem, C.int_state, C.bns, C.bni, C.bnu
    xrows, urows, zoff, col, npts, radii, K, limits = C.xrows, C.urows, C.zoff, C.col, C.npts, C.radii, C.K, C.limits
    mptr, mcol, mval, xop = C.mptr, C.mcol, C.mval, C.xop
    z, mem, x_ref, e_int, push, t_work, dev = S.z, S.mem, S.x_ref, S.e_int, S.push, S.t_work, S.dev
    nx = kind.shape[0]
    R0, Rn = y[nx], y[nx + 1]
    v_line = r[r.shape[0] - 1]
    ratio = FF.ratio
    _ff_tensions(FF, r, t_work)
    xbase, xcoef = C.xbase, C.xcoef
    for i in range(nx):
        k = kind[i]
        if k == 0:
            x_ref[i] = t_work[elem[i]]
        elif k == 1:
            x_ref[i] = ratio[elem[i]] * v_line
        elif k == 2:  # a carriage's position: its reference, or where a floating one rests
            x_ref[i] = xbase[i] + xcoef[i] * r[elem[i]]
        else:  # a carriage's speed
            x_ref[i] = 0.0
    accel = _acceleration(mem, v_line, dt)
    feedforward_into(FF, r, v_line, accel, R0, Rn, t_work, u)
    if mptr.shape[0] == 0:
        for i in range(nx):
            dev[i] = y[i] - x_ref[i]
    else:  # a damped web: the state from the load cells' t_e + c λ̇/λ
        for i in range(nx):
            acc = 0.0
            for p in range(mptr[i], mptr[i + 1]):
                acc += mval[p] * (y[mcol[p]] - xop[mcol[p]])
            dev[i] = acc + (xop[i] - x_ref[i])
    for q in range(int_state.shape[0]):
        e_int[q] = dev[int_state[q]]
    for b in range(bns.shape[0]):
        n = npts[b]
        j, w, exact = _where(radii, b, n, _radius(col[b], radii[b, 0], R0, Rn))
        j1 = min(j + 1, n - 1)
        ns, ni = bns[b], bni[b]
        for a in range(bnu[b]):
            acc_x = 0.0
            for c in range(ns):
                s = xrows[b, c]
                acc_x += _gain(K, b, j, j1, w, exact, a, c) * dev[s]
            acc_z = 0.0
            for c in range(ni):
                acc_z += _gain(K, b, j, j1, w, exact, a, ns + c) * z[zoff[b] + c]
            u[urows[b, a]] -= acc_x + acc_z
    _saturate(u, limits, hit, push)
    for b in range(bns.shape[0]):  # anti-windup: hold an integral that would push a clipped input further
        n = npts[b]
        j, w, exact = _where(radii, b, n, _radius(col[b], radii[b, 0], R0, Rn))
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


# ------------------------------------------------------------------------------------- loop
@njit(inline=True)
def _observe(k: int, x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple,
             y: np.ndarray, y_filt: np.ndarray, damped_web: bool) -> bool:
    """Record the state of sample ``k`` and form the measurements ``y``; False if the state has
    left the physical range (the run stops there).  ``damped_web`` (a constant at each call
    site, so that the elastic loop compiles without the damping pass) adds ``c λ̇/λ`` to the
    measured tensions.  Each measurement is its sensor's reading: the true value times
    ``meas.gain`` (a load cell's calibration; 1, exact in floating point, for the others), then
    the noise, then the load-cell filter."""
    nr, ns = P.radius.shape[0], P.length.shape[0]
    speed_limit, stretch_limit, lc_pole = run.speed_limit, run.stretch_limit, run.lc_pole
    kind, index, is_t = meas.kind, meas.index, meas.is_tension
    X = rec.X
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    for i in range(nr):
        if not abs(x[i]) < speed_limit:
            return False
    for j in range(ns):
        if not x[nr + j] < stretch_limit:  # the tension limit, through the monotonic law
            return False
    for i in range(x.shape[0]):
        X[i, k] = x[i]
    noise = tables.noise
    for m in range(y.shape[0]):
        if kind[m] == 0:
            y[m] = tension(x[nr + index[m]], P.law, P.stiffness)
        elif kind[m] == 1:
            y[m] = x[index[m]]
        else:  # a roll's radius: the state the layout holds it in
            y[m] = x[index[m]]
    if damped_web:  # the load cells read c λ̇/λ too
        for m in range(y.shape[0]):
            if kind[m] == 0:
                y[m] = damped(y[m], x, index[m], nr, P.length, P.transport, P.lam_wound, P.damping)
    gain = meas.gain
    for m in range(y.shape[0]):
        y[m] = gain[m] * y[m]  # the sensor's calibration, on the damped web's whole reading too
        if noise.shape[0] > 0:
            y[m] = y[m] + noise[k, m]
        if lc_pole != 0.0:
            if k > 0 and is_t[m]:
                y_filt[m] = lc_pole * y_filt[m] + (1 - lc_pole) * y[m]
            else:
                y_filt[m] = y[m]
            y[m] = y_filt[m]
    return True


@njit(inline=True)
def _advance(k: int, x: np.ndarray, u: np.ndarray, hit: np.ndarray, P: tuple, run: tuple, tables: tuple,
             rec: tuple, tau: np.ndarray, k1: np.ndarray, work: np.ndarray, tens: np.ndarray,
             eccentric: bool = False) -> int:
    """Record the inputs of sample ``k`` and integrate to the next sample with them held;
    returns the right-hand-side evaluations spent.  ``tau``: the rollers' torques, then the
    carriages' actuator forces ``η u`` (the inputs after the motors', ``P.car_input``).
    ``eccentric``: the plant has an eccentric roll (:func:`rk4_into`)."""
    gain = P.gain
    h, substeps, driven = run.h, run.substeps, run.driven
    d = tables.d
    U, HIT, DLAM = rec.U, rec.HIT, rec.DLAM
    nr = P.radius.shape[0]
    ns = DLAM.shape[0]
    for a in range(u.shape[0]):
        U[a, k] = u[a]
        HIT[a, k] = hit[a]
    for i in range(nr):
        tau[i] = d[k, i]
    for a in range(driven.shape[0]):
        tau[driven[a]] = gain[driven[a]] * u[a] + d[k, driven[a]]
    for c in range(P.car_mass.shape[0]):  # an actuated carriage's force η u (0 on a passive one)
        tau[nr + c] = P.car_gain[c] * u[P.car_input[c]] if P.car_input[c] >= 0 else 0.0
    if k == U.shape[1] - 1:  # last sample: only its stretch rates
        if eccentric:
            rhs_eccentric_into(x, tau, P, tens, k1)
        else:
            rhs_into(x, tau, P, tens, k1)
        calls = 1
    else:
        calls = rk4_into(x, tau, P, h, substeps, k1, work, tens, eccentric)
    for j in range(ns):
        DLAM[j, k] = k1[nr + j]
    return calls


@njit(refcount=False)
def run_pi(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
           FF: tuple, W: tuple) -> tuple:
    """The closed loop under the PI step (``C``, ``S``, ``FF``: its arrays) from state ``x``
    (advanced in place), ``W`` its work arrays (:class:`~tensionctl._kernel_types.Scratch`);
    returns ``(samples completed, right-hand-side evaluations)``.  Compiled without reference
    counting (it allocates nothing): counting every array of every named tuple handed to the
    inlined helpers made it 7-10x slower (issue 16)."""
    if P.damping != 0.0:
        return _run_pi_damped(x, P, run, meas, tables, rec, C, S, FF, W)
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, False):
            return k, calls
        pi_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec.U.shape[1], calls


@njit(refcount=False)
def _run_pi_damped(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
                   FF: tuple, W: tuple) -> tuple:
    """:func:`run_pi` on a damped web (its own loop: a damping branch in the elastic loop, even
    never taken, cost 6 % there)."""
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, True):
            return k, calls
        pi_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec.U.shape[1], calls


@njit(refcount=False)
def run_lqr(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
            FF: tuple, W: tuple) -> tuple:
    """As :func:`run_pi`, under the LQR step."""
    if P.damping != 0.0:
        return _run_lqr_damped(x, P, run, meas, tables, rec, C, S, FF, W)
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, False):
            return k, calls
        lqr_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec.U.shape[1], calls


@njit(refcount=False)
def _run_lqr_damped(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple, S: tuple,
                    FF: tuple, W: tuple) -> tuple:
    """:func:`run_lqr` on a damped web (see :func:`_run_pi_damped`)."""
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, True):
            return k, calls
        lqr_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens)
    return rec.U.shape[1], calls


@njit(refcount=False)
def run_pi_eccentric(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple,
                     S: tuple, FF: tuple, W: tuple) -> tuple:
    """:func:`run_pi` on a plant with an eccentric roll (:mod:`tensionctl.eccentric`; an elastic web):
    its own loop, which the simulator picks (:meth:`~tensionctl.design._kernel_arrays.KernelKind.loop`),
    so that the round plant's loops are compiled as they were."""
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, False):
            return k, calls
        pi_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens, True)
    return rec.U.shape[1], calls


@njit(refcount=False)
def run_lqr_eccentric(x: np.ndarray, P: tuple, run: tuple, meas: tuple, tables: tuple, rec: tuple, C: tuple,
                      S: tuple, FF: tuple, W: tuple) -> tuple:
    """:func:`run_lqr` on a plant with an eccentric roll (see :func:`run_pi_eccentric`)."""
    y, y_filt, u, hit, tau, k1, work, tens = W
    calls = 0
    for k in range(rec.U.shape[1]):
        if not _observe(k, x, P, run, meas, tables, rec, y, y_filt, False):
            return k, calls
        lqr_step(y, tables.r[k], run.Ts, C, S, FF, u, hit)
        calls += _advance(k, x, u, hit, P, run, tables, rec, tau, k1, work, tens, True)
    return rec.U.shape[1], calls
