"""The MPC's step in the intermediate form: observer, condensed QP and a dual active-set solver.

The step does what :meth:`MPCController.step` does with ``solver: daqp`` (see
:mod:`tensionctl.design.mpc.controller`), with every constant matrix of the condensed QP
(:class:`~tensionctl.design.mpc.CondensedQP`) computed here, at export time:

* measurements to the scaled state ``x̃_0 = (x - x_op) / scale`` (on a damped web through the
  measurement map ``C_y⁻¹``), the disturbance estimate ``d̂ ← d̂ + β (x̃_0 - A x̃_{-1} - B ũ_{-1} - d̂)``
  (not on the first step), the data ``p = [x̃_0, d̂, ũ_{-1}, ỹ_ref]``;
* the QP ``min ½ z' Hc z + (G p + g)' z`` over ``z = [ũ_0..ũ_{N-1}, ε]`` subject to the torque
  limits, ``ε ≥ 0`` and the soft bands ``band_lo - C p ≤ H U + E ε`` and ``H U - E ε ≤ band_hi - C p``,
  written as ``n_c`` one-sided constraints ``n_j' z ≥ b_j(p)``;
* solved by the dual active-set method of Goldfarb and Idnani (Math. Programming 27, 1983) in
  the factored form of Powell (``J = L⁻ᵀ Q`` with ``Hc = L L'`` and ``J' N_A = [R; 0]``, updated by
  Givens rotations as constraints are added and dropped): from the unconstrained minimiser
  ``z_u = Zu p + zu``, repeatedly the most violated constraint is added, dropping active
  constraints whose multiplier would turn negative, until none is violated by more than
  :data:`PRIMAL_TOL`.  Each step starts from the last step's active set: its constraints are
  made active (skipping any that are dependent), the equality-constrained minimiser and its
  multipliers computed, and constraints with a negative multiplier dropped one at a time (a
  dual-feasible start, from which the method proceeds as from the empty set);
* the first move ``ũ_0``, unscaled (``u = u_op + ũ_0 · limit``), clipped at the torque limits.

At most ``iterations`` active-set changes (constraints added or dropped, the warm start's
drops included; re-factorising the last active set is not counted) are made per step.  If the
cap is reached, or the QP is found infeasible (it cannot be: the bands are soft and the torque
box is not empty), the step holds the last input, as :meth:`MPCController.step` does on a
failed solve, and the next step starts from the empty active set.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import scipy.linalg

from ..design.mpc import MPCController
from . import ir
from .build import ExportError, _Builder, _saturate
from .ir import Assign, Bool, Expr, If, Int, Num, Storage, Type, Var

__all__ = ["PRIMAL_TOL", "DEPENDENT_TOL", "QPStatus", "mpc_program", "default_iterations"]

PRIMAL_TOL = 1e-10
"""Largest violation of a constraint the exported solver accepts (scaled units: fractions of a
torque limit, of a tension setpoint or of the line speed); DAQP's in the controller is 1e-9."""

DEPENDENT_TOL = 1e-20
"""A constraint whose normal leaves less than this fraction of its squared length
``n' Hc⁻¹ n`` outside the active constraints' span is dependent on them (not added)."""


class QPStatus:
    """Values of the exported step's ``qp_status`` output."""

    SOLVED = 1
    CAPPED = 2
    INFEASIBLE = 3


def default_iterations(ctrl: MPCController) -> int:
    """Default cap of active-set changes per step: four times the QP's variables (no more than
    that many constraints are active at once), at most the design's ``max_iter``.  The shipped
    designs' MPCs, driven far past their bands and limits (tests/export/test_export_mpc.py),
    needed at most 3.1 times their variables (the nonwoven line's, 539 for 173 variables)."""
    return int(min(ctrl.settings.max_iter, 4 * ctrl.qp.nz))


def _i(x: Expr | int) -> Expr:
    return x if isinstance(x, Expr) else Int(int(x))


class _Code:
    """Statement blocks of the builder (loops and conditionals collect their bodies)."""

    def __init__(self, b: _Builder) -> None:
        self.b = b

    @contextmanager
    def loop(self, i: Var, start: Expr | int, stop: Expr | int):
        saved, self.b.body = self.b.body, []
        yield
        body, self.b.body = tuple(self.b.body), saved
        self.b.body.append(ir.For(i.ref, _i(start), _i(stop), body))

    def block(self, fn) -> tuple:
        saved, self.b.body = self.b.body, []
        fn()
        body, self.b.body = tuple(self.b.body), saved
        return body

    def when(self, cond: Expr, then, orelse=None) -> None:
        """``if cond: then() else: orelse()`` (each a function writing statements)."""
        self.b.body.append(If(((cond, self.block(then)),), self.block(orelse) if orelse else ()))

    def set(self, target, value) -> None:
        self.b.set(target, value)

    def exit(self) -> None:
        self.b.body.append(ir.Exit())


def mpc_program(ctrl: MPCController, Ts: float, iterations: int | None = None) -> tuple[_Builder, tuple[str, ...], str]:
    """The MPC's step (``solver: daqp``'s condensed QP) as statements; see the module docstring.

    Parameters
    ----------
    ctrl : MPCController
    Ts : float
        Sample time, s.
    iterations : int, optional
        Cap of active-set changes per step (default :func:`default_iterations`).

    Returns
    -------
    builder, description, radii use
    """
    if iterations is None:
        iterations = default_iterations(ctrl)
    if not isinstance(iterations, int) or isinstance(iterations, bool) or iterations < 1:
        raise ValueError(f"the QP's iteration cap must be a positive integer (got {iterations!r})")
    qp = ctrl.qp  # read only: the condensed QP's matrices
    n, m, N = ctrl.n, ctrl.m, ctrl.horizon
    ny = len(ctrl.tracked)
    nU, nz = N * m, qp.nz
    nX = N * n
    npar = 2 * n + m + ny
    # one-sided constraints n_j' z >= b_j, in blocks
    c_up, c_eps, c_bl = nU, 2 * nU, 2 * nU + n
    c_bu = c_bl + nX
    nc = c_bu + nX
    L = np.linalg.cholesky(qp.Hc)
    J0 = scipy.linalg.solve_triangular(L, np.eye(nz), lower=True).T  # L^-T, upper triangular
    for what, arr in (("Hc", qp.Hc), ("Zu", qp.Zu), ("J0", J0)):
        if not np.all(np.isfinite(arr)):
            raise ExportError(f"the MPC's condensed QP ({what}) is not finite", "method", ctrl.name)

    b = _Builder()
    code = _Code(b)
    meas_names, ref_names = ctrl.measurement_names, ctrl.reference_names
    meas = b.var("meas", Storage.INPUT, size=len(meas_names) - 2, comment="measurements")
    ref = b.var("ref", Storage.INPUT, size=len(ref_names), comment="references")
    radii = b.var("radii", Storage.INPUT, size=2, comment="measured roll radii")
    u_out = b.var("u", Storage.OUTPUT, size=m, comment="motor inputs, saturated")
    sat = b.var("saturated", Storage.OUTPUT, Type.BOOL, size=m, comment="input at its limit this step")
    status = b.var("qp_status", Storage.OUTPUT, Type.INT,
                   comment="QP of the last step: 1 solved, 2 iteration cap reached (last input held), 3 infeasible")
    n_iter = b.var("qp_iter", Storage.OUTPUT, Type.INT,
                   comment="active-set changes (constraints added or dropped) in the last step")
    n_act = b.var("qp_active", Storage.OUTPUT, Type.INT, comment="active constraints at the last step's solution")
    stale = b.var("model_stale", Storage.OUTPUT, Type.BOOL,
                  comment="a roll radius moved past relinearise from the design radii (the controller would "
                          "re-linearise; this code keeps its model)")
    # memory
    started = b.var("started", Storage.STATE, Type.BOOL, value=False, comment="FALSE until the first step")
    xprev = b.var("xprev", Storage.STATE, size=n, value=(0.0,) * n, comment="last measured state deviation, scaled")
    dhat = b.var("dhat", Storage.STATE, size=n, value=(0.0,) * n, comment="disturbance estimate, scaled")
    uprev = b.var("uprev", Storage.STATE, size=m, value=(0.0,) * m,
                  comment="last applied input deviation, scaled (fractions of the torque limits)")
    nws = b.var("nws", Storage.STATE, Type.INT, value=0, comment="constraints in the warm start's active set")
    ws = b.var("ws", Storage.STATE, Type.INT, size=nz, value=(0,) * nz,
               comment="the last step's active set (constraint indices), the warm start")
    # work arrays
    def work(name: str, size: int, comment: str, type: Type = Type.REAL) -> Var:
        return b.var(name, Storage.WORK, type, size=size, comment=comment)

    xs = work("xs", n, "measured state deviation x0, scaled")
    par = work("par", npar, "the QP's data p = [x0, d, u_last, y_ref]")
    z = work("z", nz, "iterate: inputs over the horizon and slacks, scaled")
    z0 = work("z0", nz, "unconstrained minimiser Zu p + zu")
    blo = work("bndlo", nX, "lower band bounds band_lo - C p")
    bhi = work("bndhi", nX, "upper band bounds band_hi - C p")
    hu = work("hu", nX, "H U, the predicted states' dependence on the inputs")
    Jw = work("Jw", nz * nz, "J = L^-T Q, row by row")
    Rw = work("Rw", nz * nz, "R, upper triangular, row by row (J' N_active = [R; 0])")
    dv = work("dv", nz, "J' n of the constraint being added")
    sz = work("sz", nz, "primal step direction")
    rv = work("rv", nz, "dual step direction (active constraints)")
    nv = work("nv", nz, "normal of a constraint")
    lam = work("lam", nz, "multipliers of the active constraints")
    wv = work("wv", nz, "R^-T (b - N' z0) of the warm start")
    act = work("act", nz, "active constraints (indices, in factorisation order)", Type.INT)
    isact = work("isact", nc, "TRUE where a constraint is active", Type.BOOL)
    # integers and scalars of one step
    ints = {nm: b.temp(nm, what, Type.INT) for nm, what in (
        ("ia", "loop index"), ("ib", "loop index"), ("ic", "loop index"), ("it", "solver pass"),
        ("nq", "number of active constraints"), ("ip", "constraint being added"),
        ("jx", "a constraint's index"), ("rr", "a band row"), ("phase", "0 pick, 1 step, 2 warm start"),
        ("iters", "active-set changes this step"), ("kd", "position of the constraint to drop"))}
    ia, ib, ic, it = ints["ia"], ints["ib"], ints["ic"], ints["it"]
    nq, ip, jx, rr, phase, iters, kd = (ints[k] for k in ("nq", "ip", "jx", "rr", "phase", "iters", "kd"))
    reals = {nm: b.temp(nm, what) for nm, what in (
        ("acc", "sum"), ("bj", "a constraint's bound"), ("sj", "a constraint's slack"), ("smin", "most violated slack"),
        ("lp", "multiplier of the constraint being added"), ("t1", "partial step length"), ("t2", "full step length"),
        ("tt", "step length"), ("nsz", "squared length of the primal direction"), ("dd", "squared length of J' n"),
        ("gc", "Givens cosine"), ("gs", "Givens sine"), ("gh", "Givens hypotenuse"), ("gx", "rotated value"),
        ("gy", "rotated value"))}
    acc, bj, sj, smin, lp, t1, t2, tt, nsz, dd, gc, gs, gh, gx, gy = (reals[k] for k in (
        "acc", "bj", "sj", "smin", "lp", "t1", "t2", "tt", "nsz", "dd", "gc", "gs", "gh", "gx", "gy"))
    full = b.temp("full", "the primal direction is not zero (the constraint is independent)", Type.BOOL)
    add = b.temp("addp", "full step: the constraint becomes active", Type.BOOL)

    # constants
    XOP = b.const("XOP", ctrl.x_op, "operating point of the states (meas order)")
    SCALE = b.const("SCALE", ctrl.scale, "scale of each state (its zone setpoint, line speed or half-stroke)")
    AS = b.const("AMAT", ctrl.As.ravel(), f"A of the scaled model, {n} x {n}, row by row")
    BS = b.const("BMAT", ctrl.Bs.ravel(), f"B of the scaled model, {n} x {m}, row by row")
    U0 = b.const("U0", ctrl.u0, "steady inputs at the operating point")
    LIM = b.const("LIMS", ctrl.limits, "torque limits, input units")
    YOP = b.const("YOP", ctrl._y_op, "tracked outputs at the operating point")
    ZU = b.const("ZU", qp.Zu.ravel(), f"Zu = -Hc^-1 G, {nz} x {npar}, row by row")
    ZU0 = b.const("ZU0", qp.zu, "zu = -Hc^-1 g")
    CM = b.const("CM", qp.C[:, : 2 * n].ravel(), f"[Fx Fd], the predicted states' dependence on x0 and d, "
                 f"{nX} x {2 * n}, row by row")
    HB = b.const("HB", qp.H.ravel(), f"H, the predicted states' dependence on the inputs, {nX} x {nU}, row by row")
    BLO = b.const("BLO", qp.band_lo, "lower soft bands of the predicted states, scaled deviations")
    BHI = b.const("BHI", qp.band_hi, "upper soft bands of the predicted states, scaled deviations")
    ZLO = b.const("ZLO", qp.z_lo[:nU], "lower torque limits over the horizon, scaled deviations")
    ZHI = b.const("ZHI", qp.z_hi[:nU], "upper torque limits over the horizon, scaled deviations")
    J0C = b.const("J0", J0.ravel(), f"L^-T with Hc = L L', {nz} x {nz}, row by row")
    col = tuple(int(k % n) for k in range(nX))
    BCOL = b.var("BCOL", Storage.CONST, Type.INT, nX, col, "slack (state) of each band row")
    MMAP = None if ctrl._meas_map is None else b.const("MMAP", ctrl._meas_map.ravel(),
                                                        f"measurement map C_y^-1, {n} x {n}, row by row")
    ptol, deptol = PRIMAL_TOL, DEPENDENT_TOL

    def idx(row: Expr | int, stride: int, c: Expr | int) -> Expr:
        r = _i(row)
        base = r if stride == 1 else r * Int(stride)
        return base + _i(c) if not (isinstance(c, int) and c == 0) else base

    # ------------------------------------------------------------ observer and data
    b.comment("measured state deviation, scaled" + (" (damped web: through the measurement map)" if MMAP else ""))
    with code.loop(ia, 0, n):
        if MMAP is None:
            code.set(xs[ia.ref], (meas[ia.ref] - XOP[ia.ref]) / SCALE[ia.ref])
        else:
            code.set(acc, 0.0)
            with code.loop(ib, 0, n):
                code.set(acc, acc.ref + MMAP[idx(ia.ref, n, ib.ref)] * (meas[ib.ref] - XOP[ib.ref]))
            code.set(xs[ia.ref], acc.ref / SCALE[ia.ref])
    b.comment("disturbance estimate d += beta (x0 - A x_last - B u_last - d), from the second step on")
    beta = float(ctrl.settings.disturbance_gain)

    def update_d() -> None:
        with code.loop(ia, 0, n):
            code.set(acc, xs[ia.ref])
            with code.loop(ib, 0, n):
                code.set(acc, acc.ref - AS[idx(ia.ref, n, ib.ref)] * xprev[ib.ref])
            with code.loop(ib, 0, m):
                code.set(acc, acc.ref - BS[idx(ia.ref, m, ib.ref)] * uprev[ib.ref])
            code.set(dhat[ia.ref], dhat[ia.ref] + Num(beta) * (acc.ref - dhat[ia.ref]))

    code.when(started.ref, update_d)
    with code.loop(ia, 0, n):
        code.set(xprev[ia.ref], xs[ia.ref])
    code.set(started, Bool(True))
    b.comment("p = [x0, d, u_last, y_ref]; y_ref: the tracked outputs' references from the operating point")
    with code.loop(ia, 0, n):
        code.set(par[ia.ref], xs[ia.ref])
        code.set(par[ia.ref + Int(n)], dhat[ia.ref])
    with code.loop(ia, 0, m):
        code.set(par[ia.ref + Int(2 * n)], uprev[ia.ref])
    with code.loop(ia, 0, ny - 1):
        code.set(par[ia.ref + Int(2 * n + m)], ref[ia.ref] - YOP[ia.ref])
    ratio = float(ctrl._master_ratio)
    code.set(par[npar - 1], (ref[ny - 1] if ratio == 1.0 else Num(ratio) * ref[ny - 1]) - YOP[ny - 1])
    b.comment("whether a roll radius moved past relinearise (this code keeps the model at the design radii)")
    if ctrl._radius_tol is None:
        code.set(stale, Bool(False))
        used_radii = "unused (the model is held at the design radii)"
    else:
        R0, Rn = (float(r) for r in ctrl._built_radii)
        tol0, toln = (float(t) for t in ctrl._radius_tol)
        code.set(stale, ir.or_(ir.gt(ir.abs_(radii[0] - Num(R0)), Num(tol0)),
                               ir.gt(ir.abs_(radii[1] - Num(Rn)), Num(toln))))
        used_radii = "model_stale only (the model is held at the design radii)"
    b.comment("unconstrained minimiser z0 = Zu p + zu; band bounds band - C p")
    with code.loop(ia, 0, nz):
        code.set(acc, ZU0[ia.ref])
        with code.loop(ib, 0, npar):
            code.set(acc, acc.ref + ZU[idx(ia.ref, npar, ib.ref)] * par[ib.ref])
        code.set(z0[ia.ref], acc.ref)
        code.set(z[ia.ref], acc.ref)
    with code.loop(ia, 0, nX):
        code.set(acc, 0.0)
        with code.loop(ib, 0, 2 * n):
            code.set(acc, acc.ref + CM[idx(ia.ref, 2 * n, ib.ref)] * par[ib.ref])
        code.set(blo[ia.ref], BLO[ia.ref] - acc.ref)
        code.set(bhi[ia.ref], BHI[ia.ref] - acc.ref)

    # ------------------------------------------------------------ solver pieces
    def load_normal(j: Expr) -> None:
        """nv := n_j, bj := b_j of constraint j."""
        with code.loop(ic, 0, nz):
            code.set(nv[ic.ref], 0.0)

        def band(sign: float, bound: Var) -> tuple:
            def f() -> None:
                code.set(rr, j - Int(c_bl if sign > 0 else c_bu))
                with code.loop(ic, 0, nU):
                    h = HB[idx(rr.ref, nU, ic.ref)]
                    code.set(nv[ic.ref], h if sign > 0 else -h)
                code.set(nv[BCOL[rr.ref] + Int(nU)], 1.0)
                code.set(bj, bound[rr.ref] if sign > 0 else -bound[rr.ref])
            return code.block(f)

        b.body.append(If((
            (ir.lt(j, Int(c_up)), (Assign(nv[j], Num(1.0)), Assign(bj.ref, ZLO[j]))),
            (ir.lt(j, Int(c_eps)), (Assign(nv[j - Int(c_up)], Num(-1.0)), Assign(bj.ref, -ZHI[j - Int(c_up)]))),
            (ir.lt(j, Int(c_bl)), (Assign(nv[j - Int(c_eps) + Int(nU)], Num(1.0)), Assign(bj.ref, Num(0.0)))),
            (ir.lt(j, Int(c_bu)), band(1.0, blo)),
        ), band(-1.0, bhi)))

    def dot_nv(vec: Var) -> Expr:
        """acc := nv' vec; returns acc."""
        code.set(acc, 0.0)
        with code.loop(ic, 0, nz):
            code.set(acc, acc.ref + nv[ic.ref] * vec[ic.ref])
        return acc.ref

    def rotate_J(a: Expr, a1: Expr) -> None:
        """Columns a, a1 of J by the Givens rotation (gc, gs)."""
        with code.loop(ic, 0, nz):
            code.set(gx, Jw[idx(ic.ref, nz, a)])
            code.set(gy, Jw[idx(ic.ref, nz, a1)])
            code.set(Jw[idx(ic.ref, nz, a)], gc.ref * gx.ref + gs.ref * gy.ref)
            code.set(Jw[idx(ic.ref, nz, a1)], gc.ref * gy.ref - gs.ref * gx.ref)

    def add_constraint(j: Expr) -> None:
        """Make constraint j active: rotate dv (= J' n_j) to zero below position nq, update J, R."""
        with code.loop(ia, 0, nz - 1):  # i = nz-1 down to nq+1: ib = nz-1-ia
            code.set(ib, Int(nz - 1) - ia.ref)

            def rot() -> None:
                code.set(gh, ir.sqrt(dv[ib.ref - Int(1)] * dv[ib.ref - Int(1)] + dv[ib.ref] * dv[ib.ref]))
                code.set(gc, dv[ib.ref - Int(1)] / gh.ref)
                code.set(gs, dv[ib.ref] / gh.ref)
                code.set(dv[ib.ref - Int(1)], gh.ref)
                code.set(dv[ib.ref], 0.0)
                rotate_J(ib.ref - Int(1), ib.ref)

            code.when(ir.and_(ir.gt(ib.ref, nq.ref), ir.ne(dv[ib.ref], Num(0.0))), rot)
        with code.loop(ia, 0, nq.ref + Int(1)):
            code.set(Rw[idx(ia.ref, nz, nq.ref)], dv[ia.ref])
        code.set(act[nq.ref], j)
        code.set(isact[j], Bool(True))

    def drop_constraint() -> None:
        """Remove the active constraint at position kd: shift, then restore R's triangle."""
        code.set(isact[act[kd.ref]], Bool(False))
        with code.loop(ia, kd.ref, nq.ref - Int(1)):
            code.set(act[ia.ref], act[ia.ref + Int(1)])
            code.set(lam[ia.ref], lam[ia.ref + Int(1)])
            with code.loop(ib, 0, ia.ref + Int(2)):
                code.set(Rw[idx(ib.ref, nz, ia.ref)], Rw[idx(ib.ref, nz, ia.ref + Int(1))])
        with code.loop(ia, kd.ref, nq.ref - Int(1)):
            def rot() -> None:
                code.set(gh, ir.sqrt(gx.ref * gx.ref + gy.ref * gy.ref))
                code.set(gc, gx.ref / gh.ref)
                code.set(gs, gy.ref / gh.ref)
                with code.loop(ib, ia.ref, nq.ref - Int(1)):
                    code.set(t1, Rw[idx(ia.ref, nz, ib.ref)])
                    code.set(t2, Rw[idx(ia.ref + Int(1), nz, ib.ref)])
                    code.set(Rw[idx(ia.ref, nz, ib.ref)], gc.ref * t1.ref + gs.ref * t2.ref)
                    code.set(Rw[idx(ia.ref + Int(1), nz, ib.ref)], gc.ref * t2.ref - gs.ref * t1.ref)
                code.set(Rw[idx(ia.ref + Int(1), nz, ia.ref)], 0.0)
                rotate_J(ia.ref, ia.ref + Int(1))

            code.set(gx, Rw[idx(ia.ref, nz, ia.ref)])
            code.set(gy, Rw[idx(ia.ref + Int(1), nz, ia.ref)])
            code.when(ir.ne(gy.ref, Num(0.0)), rot)
        code.set(nq, nq.ref - Int(1))

    def j_times_nv() -> None:
        """dv := J' nv; dd := |dv|^2."""
        code.set(dd, 0.0)
        with code.loop(ia, 0, nz):
            code.set(acc, 0.0)
            with code.loop(ib, 0, nz):
                code.set(acc, acc.ref + Jw[idx(ib.ref, nz, ia.ref)] * nv[ib.ref])
            code.set(dv[ia.ref], acc.ref)
            code.set(dd, dd.ref + acc.ref * acc.ref)

    # ------------------------------------------------------------ warm start: the last active set
    b.comment("dual active-set QP solver (Goldfarb-Idnani); J := L^-T, no constraint active")
    with code.loop(ia, 0, nz * nz):
        code.set(Jw[ia.ref], J0C[ia.ref])
    with code.loop(ia, 0, nc):
        code.set(isact[ia.ref], Bool(False))
    code.set(nq, Int(0))
    b.comment("warm start: make the last step's active constraints active again (a dependent one is skipped)")
    with code.loop(it, 0, nws.ref):
        code.set(jx, ws[it.ref])
        load_normal(jx.ref)
        j_times_nv()
        code.set(nsz, 0.0)
        with code.loop(ia, nq.ref, nz):
            code.set(nsz, nsz.ref + dv[ia.ref] * dv[ia.ref])

        def do_add() -> None:
            add_constraint(jx.ref)
            code.set(nq, nq.ref + Int(1))

        code.when(ir.gt(nsz.ref, Num(deptol) * dd.ref), do_add)
    code.set(phase, Int(0))
    code.when(ir.gt(nq.ref, Int(0)), lambda: code.set(phase, Int(2)))
    code.set(iters, Int(0))
    code.set(status, Int(QPStatus.CAPPED))
    code.set(ip, Int(-1))
    code.set(lp, 0.0)

    def warm_phase() -> None:
        b.comment("the equality-constrained minimiser on the active set: w = R^-T (b - N' z0), lam = R^-1 w, "
                  "z = z0 + J1 w")
        with code.loop(ia, 0, nq.ref):
            code.set(jx, act[ia.ref])
            load_normal(jx.ref)
            code.set(sj, bj.ref - dot_nv(z0))
            with code.loop(ib, 0, ia.ref):
                code.set(sj, sj.ref - Rw[idx(ib.ref, nz, ia.ref)] * wv[ib.ref])
            code.set(wv[ia.ref], sj.ref / Rw[idx(ia.ref, nz, ia.ref)])
        with code.loop(ia, 0, nq.ref):
            code.set(ib, nq.ref - Int(1) - ia.ref)
            code.set(sj, wv[ib.ref])
            with code.loop(ic, ib.ref + Int(1), nq.ref):
                code.set(sj, sj.ref - Rw[idx(ib.ref, nz, ic.ref)] * lam[ic.ref])
            code.set(lam[ib.ref], sj.ref / Rw[idx(ib.ref, nz, ib.ref)])
        with code.loop(ia, 0, nz):
            code.set(acc, z0[ia.ref])
            with code.loop(ib, 0, nq.ref):
                code.set(acc, acc.ref + Jw[idx(ia.ref, nz, ib.ref)] * wv[ib.ref])
            code.set(z[ia.ref], acc.ref)
        code.set(kd, Int(-1))
        code.set(smin, 0.0)
        with code.loop(ia, 0, nq.ref):
            code.when(ir.lt(lam[ia.ref], smin.ref), lambda: (code.set(smin, lam[ia.ref]), code.set(kd, ia.ref)))

        def drop() -> None:
            b.comment("a negative multiplier: drop that constraint (iteration cap: give up)")
            code.when(ir.ge(iters.ref, Int(iterations)), lambda: code.exit())
            drop_constraint()
            code.set(iters, iters.ref + Int(1))

        code.when(ir.ge(kd.ref, Int(0)), drop, lambda: code.set(phase, Int(0)))

    def pick_phase() -> None:
        b.comment("the most violated constraint (none by more than the tolerance: solved)")
        with code.loop(ia, 0, nX):
            code.set(acc, 0.0)
            with code.loop(ib, 0, nU):
                code.set(acc, acc.ref + HB[idx(ia.ref, nU, ib.ref)] * z[ib.ref])
            code.set(hu[ia.ref], acc.ref)
        code.set(smin, Num(-ptol))
        code.set(ip, Int(-1))

        def consider(j: Expr, s: Expr) -> None:
            code.set(sj, s)
            code.when(ir.and_(ir.lt(sj.ref, smin.ref), ir.not_(isact[j])),
                      lambda: (code.set(smin, sj.ref), code.set(ip, j)))

        with code.loop(ia, 0, nU):
            consider(ia.ref, z[ia.ref] - ZLO[ia.ref])
            consider(ia.ref + Int(c_up), ZHI[ia.ref] - z[ia.ref])
        with code.loop(ia, 0, n):
            consider(ia.ref + Int(c_eps), z[ia.ref + Int(nU)])
        with code.loop(ia, 0, nX):
            e = z[BCOL[ia.ref] + Int(nU)]
            consider(ia.ref + Int(c_bl), hu[ia.ref] + e - blo[ia.ref])
            consider(ia.ref + Int(c_bu), e - hu[ia.ref] + bhi[ia.ref])

        def solved() -> None:
            code.set(status, Int(QPStatus.SOLVED))
            code.exit()

        code.when(ir.lt(ip.ref, Int(0)), solved)
        code.set(lp, 0.0)
        code.set(phase, Int(1))

    def step_phase() -> None:
        b.comment("step towards constraint ip: primal direction J2 J2' n, dual direction R^-1 J1' n")
        code.when(ir.ge(iters.ref, Int(iterations)), lambda: code.exit())
        load_normal(ip.ref)
        j_times_nv()
        with code.loop(ia, 0, nz):
            code.set(acc, 0.0)
            with code.loop(ib, nq.ref, nz):
                code.set(acc, acc.ref + Jw[idx(ia.ref, nz, ib.ref)] * dv[ib.ref])
            code.set(sz[ia.ref], acc.ref)
        with code.loop(ia, 0, nq.ref):
            code.set(ib, nq.ref - Int(1) - ia.ref)
            code.set(sj, dv[ib.ref])
            with code.loop(ic, ib.ref + Int(1), nq.ref):
                code.set(sj, sj.ref - Rw[idx(ib.ref, nz, ic.ref)] * rv[ic.ref])
            code.set(rv[ib.ref], sj.ref / Rw[idx(ib.ref, nz, ib.ref)])
        b.comment("partial step: the first active multiplier to reach zero")
        code.set(kd, Int(-1))
        code.set(t1, 0.0)
        with code.loop(ia, 0, nq.ref):
            def candidate() -> None:
                code.set(tt, lam[ia.ref] / rv[ia.ref])
                code.when(ir.or_(ir.lt(kd.ref, Int(0)), ir.lt(tt.ref, t1.ref)),
                          lambda: (code.set(t1, tt.ref), code.set(kd, ia.ref)))
            code.when(ir.gt(rv[ia.ref], Num(0.0)), candidate)
        b.comment("full step: constraint ip holds with equality")
        code.set(nsz, 0.0)
        with code.loop(ia, nq.ref, nz):
            code.set(nsz, nsz.ref + dv[ia.ref] * dv[ia.ref])
        code.set(full, ir.gt(nsz.ref, Num(deptol) * dd.ref))
        code.set(sj, dot_nv(z) - bj.ref)
        code.set(t2, 0.0)
        code.when(full.ref, lambda: code.set(t2, -sj.ref / nsz.ref))

        def infeasible() -> None:
            code.set(status, Int(QPStatus.INFEASIBLE))
            code.exit()

        code.when(ir.and_(ir.not_(full.ref), ir.lt(kd.ref, Int(0))), infeasible)
        code.set(add, ir.and_(full.ref, ir.or_(ir.lt(kd.ref, Int(0)), ir.le(t2.ref, t1.ref))))
        code.set(tt, t1.ref)
        code.when(add.ref, lambda: code.set(tt, t2.ref))

        def primal() -> None:
            with code.loop(ia, 0, nz):
                code.set(z[ia.ref], z[ia.ref] + tt.ref * sz[ia.ref])

        code.when(full.ref, primal)
        with code.loop(ia, 0, nq.ref):
            code.set(lam[ia.ref], lam[ia.ref] - tt.ref * rv[ia.ref])
        code.set(lp, lp.ref + tt.ref)

        def do_add() -> None:
            add_constraint(ip.ref)
            code.set(lam[nq.ref], lp.ref)
            code.set(nq, nq.ref + Int(1))
            code.set(phase, Int(0))

        def do_drop() -> None:
            code.set(lam[kd.ref], 0.0)
            drop_constraint()

        code.when(add.ref, do_add, do_drop)
        code.set(iters, iters.ref + Int(1))

    b.comment(f"at most {iterations} active-set changes; each pass makes one (or ends the solve)")
    with code.loop(it, 0, iterations + 1):
        code.when(ir.eq(phase.ref, Int(2)), warm_phase)
        code.when(ir.eq(phase.ref, Int(0)), pick_phase)
        code.when(ir.eq(phase.ref, Int(1)), step_phase)
    code.set(n_iter, iters.ref)
    code.set(n_act, nq.ref)

    # ------------------------------------------------------------ first move
    b.comment("solved: apply the first move and keep the active set; otherwise hold the last input, start cold")
    u_first = [b.temp(f"us_{a}", f"first move of input {a}, scaled") for a in range(m)]

    def keep() -> None:
        for a in range(m):
            code.set(u_first[a], z[a])
        with code.loop(ia, 0, nq.ref):
            code.set(ws[ia.ref], act[ia.ref])
        code.set(nws, nq.ref)

    def hold() -> None:
        for a in range(m):
            code.set(u_first[a], uprev[a])
        code.set(nws, Int(0))

    code.when(ir.eq(status.ref, Int(QPStatus.SOLVED)), keep, hold)
    uc = [b.let(f"uc_{a}", U0[a] + u_first[a].ref * LIM[a], f"unclipped input {ctrl.input_names[a]}")
          for a in range(m)]
    _saturate(b, u_out, sat, uc, ctrl.limits, ctrl.input_names)
    for a in range(m):
        code.set(uprev[a], (u_out[a] - U0[a]) / LIM[a])
    relin = ctrl.settings.relinearise
    desc = (
        f"Offset-free linear MPC, horizon {N}: disturbance estimate d += beta (x0 - A x_last - B u_last - d), "
        f"beta = {beta:g};",
        f"each step the condensed QP ({nz} variables: the inputs over the horizon and {n} slacks; {nc} one-sided "
        "constraints:",
        "torque limits, slack >= 0, soft tension/speed/stroke bands) is solved exactly by a dual active-set method",
        "(Goldfarb-Idnani, Cholesky factor of the Hessian precomputed, Givens updates), warm-started from the last",
        f"step's active set; at most {iterations} active-set changes per step. qp_status: 1 solved (no constraint "
        f"violated by more than {ptol:g},",
        "every multiplier >= 0), 2 the cap was reached, 3 infeasible (cannot happen: the bands are soft): then "
        "the step holds",
        "the last input (as MPCController on a failed solve) and the next step starts from no active constraint.",
        "qp_iter: the active-set changes made; qp_active: the constraints active at the solution.",
        f"The model is held at the design radii ({ctrl._built_radii[0]:g} m, {ctrl._built_radii[1]:g} m)"
        + (f"; model_stale is TRUE where a radius moved past relinearise = {relin:g} of its core-to-full range"
           " (the controller would re-linearise there: export again at those radii)." if relin is not None
           else " (relinearise: null)."),
    )
    return b, desc, used_radii
