"""The batched closed-loop kernel: many runs of one PI controller on plants whose parameters
differ per run, advanced together sample by sample (the Monte Carlo sweep's engine,
:mod:`tensionctl.verify.batch`).

Every per-run quantity has the runs on its last axis (:mod:`tensionctl._batch_types`) and the
innermost loops run over the runs, so that the arithmetic of one element (a span's tension, a
roller's speed rate, a loop's error) for all the runs compiles to SIMD instructions.  The
physics is not written here: the plant calls the scalar equations of :mod:`tensionctl.equations`
and the helpers of :mod:`tensionctl._kernels` (the single-run kernels), inlined, in the same
order of operations, so that each run equals :func:`tensionctl._kernels.run_pi` on its plant to
rounding (a test holds the metrics to 1e-12).

What it keeps is what the sweep needs, accumulated as it runs instead of recorded: the
ingredients of :func:`tensionctl.verify.result.zone_metrics` per zone on windows the caller
computes once for the batch (:class:`~tensionctl._batch_types.BatchMetrics`), the inputs'
peaks, the first slack and saturation samples, and where each run stopped; no time series.

Supported: the cascaded PI (any schedule, filters, feed-forward on or off) on an elastic web
(Neo-Hookean or Hookean, kinematic or mass-balance spans, either roll equation) with rollers,
spans and rolls only; each run's load cells with their own gains (``BatchTables.meas_gain``).
:mod:`tensionctl.verify.batch` refuses anything else before calling it.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from ._kernels import _at, _feedforward_input, _kinematic_r, _mass_balance_r, _radius_rate, _roll_inertia, \
    _roller_load, _sign, _speed_rate, _speed_rate_r, _winding, tension

__all__ = ["rhs_batch", "rk4_batch", "run_pi_batch"]


@njit(inline=True)
def rhs_batch(x: np.ndarray, tau: np.ndarray, P: tuple, tens: np.ndarray, out: np.ndarray) -> None:
    """``out = ẋ`` of every run (``x``, ``tau``, ``out`` with the runs on the last axis), as
    :func:`tensionctl._kernels.rhs_into` on each, to the bit (the same reciprocal forms: ``1/L``,
    ``1/J``, ``1/λ_wound`` divided here, the single run's plant holds them); ``tens`` (n_spans, B)
    scratch."""
    radius, inertia, friction, roll_sign, core, length = P.radius, P.inertia, P.friction, P.roll_sign, P.core, P.length
    c_h, k_rho, law, stiff, transport, lam_wound, jdot = P.c_h, P.k_rho, P.law, P.stiffness, P.transport, \
        P.lam_wound, P.jdot
    roll_state = P.roll_state
    nr, ns, B = radius.shape[0], length.shape[0], x.shape[1]
    for j in range(ns):  # Eqs. 17 / 18
        for b in range(B):
            tens[j, b] = tension(x[nr + j, b], law, stiff[b])
    for i in range(nr):  # roller speeds, Eqs. 1, 3, 4 times R/J
        rs = roll_state[i]
        sign = roll_sign[i]
        has_down, has_up = i < ns, i >= 1
        jd, ju = min(i, ns - 1), max(i - 1, 0)
        if rs >= 0:  # a roll: its radius is a state and its inertia grows with it
            ci = core[i]
            for b in range(B):
                R = x[rs, b]
                J = _roll_inertia(inertia[i, b], k_rho[b], R, ci)
                t_down = tens[jd, b] if has_down else 0.0
                t_up = tens[ju, b] if has_up else 0.0
                load = _roller_load(x[i, b], t_down, t_up, R, _winding(J, R, k_rho[b], jdot), friction[i, b], sign,
                                    c_h[b])
                out[i, b] = _speed_rate(load, tau[i, b], R, J)
        else:  # roll_sign 0: no winding term
            for b in range(B):
                R = radius[i, b]
                t_down = tens[jd, b] if has_down else 0.0
                t_up = tens[ju, b] if has_up else 0.0
                load = _roller_load(x[i, b], t_down, t_up, R, 0.0, friction[i, b], sign, c_h[b])
                out[i, b] = _speed_rate_r(load, tau[i, b], R, 1.0 / inertia[i, b])
    for j in range(ns):  # stretches: Eq. 12 (kinematic) or the mass balance
        if transport == 0.0:
            for b in range(B):
                out[nr + j, b] = x[nr + j, b] * _kinematic_r(x[j, b], x[j + 1, b], 1.0 / length[j, b])
        elif j == 0:
            for b in range(B):
                lam = x[nr, b]
                out[nr, b] = lam * _mass_balance_r(lam, 1.0 / lam_wound[b], x[0, b], x[1, b], 1.0 / length[0, b])
        else:
            for b in range(B):
                lam = x[nr + j, b]
                out[nr + j, b] = lam * _mass_balance_r(lam, 1.0 / x[nr + j - 1, b], x[j, b], x[j + 1, b],
                                                       1.0 / length[j, b])
    for i in range(nr):  # roll radii, Eqs. 2, 5
        rs = roll_state[i]
        if rs >= 0:
            for b in range(B):
                out[rs, b] = _radius_rate(roll_sign[i], c_h[b], x[i, b], x[rs, b])


@njit(inline=True)
def rk4_batch(x: np.ndarray, tau: np.ndarray, P: tuple, h: float, steps: int, work: np.ndarray,
              tens: np.ndarray) -> None:
    """``steps`` classical RK4 steps of every run (:func:`tensionctl._kernels.rk4_into`);
    ``work`` (5, n_states, B) scratch."""
    n, B = x.shape[0], x.shape[1]
    xt = work[4]
    for s in range(steps):
        for i in range(n):
            for b in range(B):
                xt[i, b] = x[i, b]
        for stage in range(4):
            k = work[stage]
            rhs_batch(xt, tau, P, tens, k)
            c = h if stage == 2 else 0.5 * h
            if stage < 3:
                for i in range(n):
                    for b in range(B):
                        xt[i, b] = x[i, b] + c * k[i, b]
        for i in range(n):
            for b in range(B):
                x[i, b] = x[i, b] + (h / 6.0) * (work[0, i, b] + 2.0 * work[1, i, b] + 2.0 * work[2, i, b]
                                                 + work[3, i, b])


@njit(inline=True)
def _schedule(radii: np.ndarray, row: int, npts: int, col: int, R0: np.ndarray, Rn: np.ndarray,
              k_out: np.ndarray, w_out: np.ndarray, ex_out: np.ndarray, cnt: np.ndarray) -> None:
    """:func:`tensionctl._kernels._where` for every run at its scheduling radius, without a
    search loop: in ascending radii the first point at or above ``R`` is the count below it."""
    B = R0.shape[0]
    if npts == 1 or col < 0:
        for b in range(B):
            k_out[b], w_out[b], ex_out[b] = 0, 0.0, 1.0
        return
    for b in range(B):
        cnt[b] = 0
    for p in range(npts):
        rp = radii[row, p]
        for b in range(B):
            R = R0[b] if col == 0 else Rn[b]
            cnt[b] += 1 if rp < R else 0
    lo_r, hi_r = radii[row, 0], radii[row, npts - 1]
    for b in range(B):
        R = R0[b] if col == 0 else Rn[b]
        if R <= lo_r:
            k_out[b], w_out[b], ex_out[b] = 0, 0.0, 1.0
        elif R >= hi_r:
            k_out[b], w_out[b], ex_out[b] = npts - 1, 0.0, 1.0
        else:
            k = min(cnt[b] - 1, npts - 2)
            k_out[b] = k
            w_out[b] = (R - radii[row, k]) / (radii[row, k + 1] - radii[row, k])
            ex_out[b] = 0.0


@njit(inline=True)
def _measure(x: np.ndarray, k: int, nr: int, r_t: np.ndarray, law: float, stiff: np.ndarray, M: tuple, out: tuple,
             y_t: np.ndarray, e_abs: np.ndarray) -> None:
    """Sample ``k``'s part of :func:`tensionctl.verify.result.zone_metrics` for every zone and run,
    on the windows ``M`` (:class:`~tensionctl._batch_types.BatchMetrics`): the IAE's sum of
    |t - r| (Neumaier's compensated sum: within a few roundings of numpy's pairwise sum), the
    largest |t - r| / |r| on the regulation and speed-change windows, and on the last setpoint
    change's window the step's peak and its last sample outside the settling band.  ``y_t``,
    ``e_abs`` (nz, B) scratch."""
    nz, B = M.span.shape[0], x.shape[1]
    in_ramp = M.ramp[k]
    for q in range(nz):
        js = M.span[q]
        rq = r_t[k, q]
        for b in range(B):
            yv = tension(x[nr + js, b], law, stiff[b])
            e = abs(yv - rq)
            s = out.iae_sum[q, b]
            t = s + e
            out.iae_comp[q, b] += ((s - t) + e) if s >= e else ((e - t) + s)
            out.iae_sum[q, b] = t
            y_t[q, b] = yv
            e_abs[q, b] = e
        ar = abs(rq)
        if M.regulation[k, q]:
            for b in range(B):
                out.reg_max[q, b] = max(out.reg_max[q, b], e_abs[q, b] / ar)
        if in_ramp:
            for b in range(B):
                out.ramp_max[q, b] = max(out.ramp_max[q, b], e_abs[q, b] / ar)
        if M.step_first[q] <= k < M.step_end[q]:
            before, size, band = M.step_before[q], M.step_size[q], M.band
            for b in range(B):
                seg = (y_t[q, b] - before) / size
                out.step_peak[q, b] = max(out.step_peak[q, b], seg)
                if not abs(seg - 1.0) <= band:
                    out.step_out[q, b] = k


@njit
def run_pi_batch(x: np.ndarray, P: tuple, run: tuple, tab: tuple, C: tuple, S: tuple, FF: tuple, M: tuple,
                 out: tuple) -> int:
    """The closed loops of ``B`` runs under one cascaded PI (``C``: its
    :class:`~tensionctl._kernel_types.PIParams`; ``S`` the runs' memory; ``FF`` its
    feed-forward), from the states ``x`` (n_states, B; advanced in place), each as
    :func:`tensionctl._kernels.run_pi` on its plant; the metrics ``M`` asks for go to ``out``.
    Accumulates into ``out`` (:class:`~tensionctl._batch_types.BatchOutput`) the tension
    zones' metrics on the windows ``M`` (:func:`_measure`) and each input's peak; returns the
    samples advanced (fewer than the tables' when every run stopped early)."""
    nr, ns, B = P.radius.shape[0], P.length.shape[0], x.shape[1]
    nx = x.shape[0]
    tz, ratio, col, npts, radii, kv, kt = C.tz, C.ratio, C.col, C.npts, C.radii, C.kv, C.kt
    tcut, rcut, limits = C.tcut, C.rcut, C.limits
    It, Iv, tf, rf, last_v = S.It, S.Iv, S.tf, S.rf, S.last_v
    nt, nd = tz.shape[0], ratio.shape[0]
    kind, index, is_t, z, sd, mg = tab.meas_kind, tab.meas_index, tab.is_tension, tab.z, tab.noise_sd, tab.meas_gain
    nm = kind.shape[0]
    n = tab.r_t.shape[0]
    dt, lc_pole = run.Ts, run.lc_pole
    law, stiff = P.law, P.stiffness
    # scratch
    y = np.empty((nm, B))
    y_filt = np.empty((nm, B))
    u = np.empty((nd, B))
    hit = np.zeros((nd, B), np.bool_)
    push = np.empty((nd, B))
    tau = np.empty((nr, B))
    work = np.empty((5, nx, B))
    tens = np.empty((ns, B))
    active = np.ones(B, np.bool_)
    ok = np.ones(B, np.bool_)
    slack = np.zeros(B, np.bool_)
    anyhit = np.zeros(B, np.bool_)
    v_line = np.empty(B)
    accel = np.empty(B)
    dvz = np.empty((nd, B))
    kpv, kiv, e_v = np.empty((nd, B)), np.empty((nd, B)), np.empty((nd, B))
    kpt, kit, e_t = np.empty((nt, B)), np.empty((nt, B)), np.empty((nt, B))
    kj = np.empty(B, np.int64)
    kw = np.empty(B)
    kex = np.empty(B)
    cnt = np.empty(B, np.int64)
    t_work = np.empty((ns, B))
    R0 = np.empty(B)
    Rn = np.empty(B)
    nz = M.span.shape[0]
    y_t = np.empty((nz, B))
    e_abs = np.empty((nz, B))
    pole_t, pole_r = np.empty(nt), np.empty(nt)
    for q in range(nt):  # a cut-off that is not scheduled: its pole once (tensionctl._kernels._pole)
        pole_t[q] = math.nan if math.isnan(S.cut_t[q]) else math.exp(-S.cut_t[q] * dt)
        pole_r[q] = math.nan if math.isnan(S.cut_r[q]) else math.exp(-S.cut_r[q] * dt)
    for b in range(B):
        out.last[b] = n
    for k in range(n):
        # ---- observe (tensionctl._kernels._observe): stop a run that left the physical range
        # (element by element with the runs innermost, so that the checks compile to SIMD too)
        for b in range(B):
            ok[b] = True
        for i in range(nx):
            for b in range(B):
                ok[b] = ok[b] & math.isfinite(x[i, b])
        for i in range(nr):
            for b in range(B):
                ok[b] = ok[b] & (abs(x[i, b]) < run.speed_limit[b])
        for j in range(ns):
            for b in range(B):
                ok[b] = ok[b] & (x[nr + j, b] < run.stretch_limit[b])
        alive = 0
        for b in range(B):
            stop = active[b] & ~ok[b]
            out.last[b] = k if stop else out.last[b]
            active[b] = active[b] & ok[b]
            alive += 1 if active[b] else 0
        if alive == 0:
            return k
        for m in range(nm):
            km, im = kind[m], index[m]
            if km == 0:  # a load cell: its reading, its own gain times the tension
                for b in range(B):
                    y[m, b] = mg[m, b] * tension(x[nr + im, b], law, stiff[b])
            else:
                for b in range(B):
                    y[m, b] = x[im, b]
            if z.shape[0] > 0:
                zk = z[k, m]
                for b in range(B):
                    y[m, b] = y[m, b] + sd[m, b] * zk
            if lc_pole != 0.0:
                filt = k > 0 and is_t[m]
                for b in range(B):
                    if filt:
                        y_filt[m, b] = lc_pole * y_filt[m, b] + (1 - lc_pole) * y[m, b]
                    else:
                        y_filt[m, b] = y[m, b]
                    y[m, b] = y_filt[m, b]
        # ---- the record (what zone_metrics reads) and the slack event (_events)
        for b in range(B):
            slack[b] = False
        for j in range(ns):
            for b in range(B):
                slack[b] = slack[b] | (x[nr + j, b] < 1.0)
        for b in range(B):
            out.slack_first[b] = k if active[b] & slack[b] & (out.slack_first[b] < 0) else out.slack_first[b]
        _measure(x, k, nr, tab.r_t, law, stiff, M, out, y_t, e_abs)
        # ---- the cascaded PI (tensionctl._kernels.pi_step), run by run in the innermost loops
        r_t = tab.r_t
        ym_r0, ym_rn = nt + nd, nt + nd + 1
        for b in range(B):
            R0[b] = y[ym_r0, b]
            Rn[b] = y[ym_rn, b]
            v_line[b] = tab.speed[b] + tab.dv[k]
        for a in range(nd):
            for b in range(B):
                dvz[a, b] = 0.0
        first = S.first[0] != 0.0
        for q in range(nt):
            zi = tz[q]
            n_ = npts[zi]
            pt, pr = pole_t[q], pole_r[q]
            rq = r_t[k, q]
            if (n_ == 1 or col[zi] < 0) and not math.isnan(pt) and not math.isnan(pr):
                # not scheduled: the gains and poles of the first point for every run (_where's exact case)
                kp0, ki0 = kt[q, 0, 0], kt[q, 0, 1]
                for b in range(B):
                    kpt[q, b] = kp0
                    kit[q, b] = ki0
                    if first:
                        tf[q, b] = y[q, b]
                        rf[q, b] = rq
                    tf[q, b] = pt * tf[q, b] + (1.0 - pt) * y[q, b]
                    rf[q, b] = pr * rf[q, b] + (1.0 - pr) * rq
                    e_t[q, b] = rf[q, b] - tf[q, b]
                    dvz[zi, b] = kp0 * e_t[q, b] + It[q, b]
                continue
            _schedule(radii, zi, npts[zi], col[zi], R0, Rn, kj, kw, kex, cnt)
            t_inf, r_inf = math.isinf(tcut[q, 0]), math.isinf(rcut[q, 0])
            for b in range(B):
                j = kj[b]
                j1 = min(j + 1, n_ - 1)
                w, exact = kw[b], kex[b] != 0.0
                kpt[q, b] = _at(kt[q, j, 0], kt[q, j1, 0], w, exact)
                kit[q, b] = _at(kt[q, j, 1], kt[q, j1, 1], w, exact)
                if first:
                    tf[q, b] = y[q, b]
                    rf[q, b] = rq
                pole = pt
                if math.isnan(pt):
                    cut = math.inf if t_inf else _at(tcut[q, j], tcut[q, j1], w, exact)
                    pole = math.exp(-cut * dt)
                rpole = pr
                if math.isnan(pr):
                    rc = math.inf if r_inf else _at(rcut[q, j], rcut[q, j1], w, exact)
                    rpole = math.exp(-rc * dt)
                tf[q, b] = pole * tf[q, b] + (1.0 - pole) * y[q, b]
                rf[q, b] = rpole * rf[q, b] + (1.0 - rpole) * rq
                e_t[q, b] = rf[q, b] - tf[q, b]
                dvz[zi, b] = kpt[q, b] * e_t[q, b] + It[q, b]
        S.first[0] = 0.0
        for b in range(B):  # tensionctl._kernels._acceleration
            accel[b] = 0.0 if math.isnan(last_v[b]) else (v_line[b] - last_v[b]) / dt
            last_v[b] = v_line[b]
        # feed-forward (tensionctl._kernels.feedforward_into) at the filtered setpoints
        if FF.enabled == 0.0:
            for a in range(nd):
                for b in range(B):
                    u[a, b] = FF.u0[a]
        else:
            for j in range(ns):
                zj = FF.zone_of_span[j]
                t0j, t0s = FF.t0[j], FF.t0[FF.setpoint[zj]]
                for b in range(B):
                    t_work[j, b] = t0j + (rf[zj, b] - t0s)
            for a in range(nd):
                i = FF.driven[a]
                sign = FF.roll_sign[i]
                has_down, has_up = i < ns, i >= 1
                jd, ju = min(i, ns - 1), max(i - 1, 0)
                for b in range(B):
                    R = FF.radius[i]
                    J = FF.inertia[i]
                    if sign != 0.0:
                        R = R0[b] if sign < 0.0 else Rn[b]
                        J = _roll_inertia(J, FF.k_rho, R, FF.core[i])
                    v = FF.ratio[i] * v_line[b]
                    t_down = t_work[jd, b] if has_down else 0.0
                    t_up = t_work[ju, b] if has_up else 0.0
                    load = _roller_load(v, t_down, t_up, R, _winding(J, R, FF.k_rho, FF.jdot), FF.friction[i], sign,
                                        FF.c_h)
                    u[a, b] = _feedforward_input(load, J, FF.ratio[i], accel[b], R, FF.gain[i])
        for a in range(nd):
            n_ = npts[a]
            lim = limits[a]
            ra = ratio[a]
            if n_ == 1 or col[a] < 0:  # not scheduled
                kp0, ki0 = kv[a, 0, 0], kv[a, 0, 1]
                for b in range(B):
                    kpv[a, b] = kp0
                    kiv[a, b] = ki0
                    e_v[a, b] = ra * v_line[b] + dvz[a, b] - y[nt + a, b]
                    ua = u[a, b] + kp0 * e_v[a, b] + Iv[a, b]
                    s = min(max(ua, -lim), lim)
                    hit[a, b] = s != ua
                    push[a, b] = _sign(ua - s)
                    u[a, b] = s
                continue
            _schedule(radii, a, npts[a], col[a], R0, Rn, kj, kw, kex, cnt)
            for b in range(B):
                j = kj[b]
                j1 = min(j + 1, n_ - 1)
                w, exact = kw[b], kex[b] != 0.0
                kpv[a, b] = _at(kv[a, j, 0], kv[a, j1, 0], w, exact)
                kiv[a, b] = _at(kv[a, j, 1], kv[a, j1, 1], w, exact)
                e_v[a, b] = ratio[a] * v_line[b] + dvz[a, b] - y[nt + a, b]
                ua = u[a, b] + kpv[a, b] * e_v[a, b] + Iv[a, b]
                s = min(max(ua, -lim), lim)  # tensionctl._kernels._saturate
                hit[a, b] = s != ua
                push[a, b] = _sign(ua - s)
                u[a, b] = s
        for a in range(nd):  # anti-windup: hold an integrator that would push a clipped input further
            for b in range(B):
                held = hit[a, b] and _sign(kiv[a, b] * e_v[a, b]) == push[a, b]
                grown = Iv[a, b] + dt * kiv[a, b] * e_v[a, b]
                Iv[a, b] = Iv[a, b] if held else grown
        for q in range(nt):
            zi = tz[q]
            for b in range(B):
                held = hit[zi, b] and _sign(kit[q, b] * e_t[q, b] * kpv[zi, b]) == push[zi, b]
                grown = It[q, b] + dt * kit[q, b] * e_t[q, b]
                It[q, b] = It[q, b] if held else grown
        # ---- the inputs' record and events
        for b in range(B):
            anyhit[b] = False
        for a in range(nd):
            for b in range(B):
                h = active[b] & hit[a, b]
                anyhit[b] = anyhit[b] | h
                out.sat_first[a, b] = k if h & (out.sat_first[a, b] < 0) else out.sat_first[a, b]
        for b in range(B):
            out.sat_steps[b] += 1 if anyhit[b] else 0
        for a in range(nd):
            for b in range(B):
                out.peak_u[a, b] = max(out.peak_u[a, b], abs(u[a, b]))
        if k == n - 1:
            break
        # ---- advance (tensionctl._kernels._advance)
        for i in range(nr):
            dki = tab.d[k, i]
            for b in range(B):
                tau[i, b] = dki
        for a in range(nd):
            i = run.driven[a]
            dki = tab.d[k, i]
            for b in range(B):
                tau[i, b] = P.gain[i, b] * u[a, b] + dki
        rk4_batch(x, tau, P, run.h, run.substeps, work, tens)
    return n
