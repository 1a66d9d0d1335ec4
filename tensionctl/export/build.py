"""Controllers to the intermediate form: the PI, LQR and state-space steps written out for one controller.

Every number comes from the controller's own arrays at export time: its compiled-step tables
(:func:`tensionctl.design._kernel_arrays.compiled_step`, the arrays :mod:`tensionctl._kernels`
runs), which :meth:`PIController.step`, :meth:`LQRController.step` and
:meth:`StateSpaceController.step` also agree with.  The
statements follow those steps operation by operation, in their order of evaluation:

* schedules: per scheduled zone or block the segment ``k`` of the measured roll radius among
  the schedule radii and the weight ``w`` (clamped at the ends), then every scheduled value as
  ``T[k] + w (T[k+1] - T[k])`` (:func:`tensionctl.design.base.interpolate`);
* PI: load-cell filter and setpoint prefilter (first order, ``exp(-ω_c Ts)``), the tension PI
  giving the speed-reference correction, the speed PI on top of the feed-forward, saturation
  and anti-windup by conditional integration (an integrator that would push a clipped input
  further is held);
* LQR: ``u = u_ff - K_x (x - x_ref) - K_z z``, saturation, and each integral held when its
  growth would push a clipped input further; ``x - x_ref`` is ``y - x_ref``, or on a damped web
  (when the controller carries a measurement map) ``C_y⁻¹ (y - y_op) + (x_op - x_ref)``;
* state space (:mod:`tensionctl.design.statespace`, :func:`tensionctl._kernels_ss.ss_step`):
  ``w = [y - y_op; r - r_op]``, ``u = u_ff + C x + D w`` (sums left to right over the columns),
  saturation, ``x_next = A x + B w``, and each state that anti-windup may hold (``hold``) is held
  when ``C_ij (x_next_j - x_j)`` pushes a clipped input ``i`` further; a continuous system is
  written at its discretisation at the sample time (the matrices the compiled step runs);
* feed-forward: the steady torque at the reference tensions and speed at the measured radii
  plus ``J(R)/(η R) · a`` of the speed reference's change (:class:`~tensionctl.design.base.Feedforward`).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .. import equations as eq
from .._kernel_types import FeedforwardArrays
from ..design.base import Controller, DesignError
from ..design.lqr import LQRController
from ..design.mpc import MPCController
from ..design.mpc.settings import MPCSolver
from ..design.pi import PIController
from ..design.statespace import StateSpaceController
from ..design._kernel_arrays import compiled_step
from ..design.registry import method_entry
from ..signals import SPEED_REFERENCE, SignalKind, signal
from . import ir
from .ir import Assign, Comment, Expr, If, Int, Num, Ref, Signal, Storage, StepProgram, Type, Var

__all__ = ["EXPORTS", "ExportError", "build_program", "refusal"]


class ExportError(DesignError):
    """A controller that cannot be exported (the message says why and what can be)."""


def _f(x: float) -> Num:
    return Num(float(x))


class _Builder:
    """Collects variables and statements."""

    def __init__(self) -> None:
        self.variables: list[Var] = []
        self.body: list = []
        self._names: set[str] = set()

    def var(self, name: str, storage: Storage, type: Type = Type.REAL, size: int | None = None,
            value=None, comment: str = "") -> Var:
        if name.lower() in self._names:  # IEC 61131-3 identifiers are case-insensitive
            raise ValueError(f"variable {name!r} declared twice")
        self._names.add(name.lower())
        v = Var(name, storage, type, size, value, comment)
        self.variables.append(v)
        return v

    def temp(self, name: str, comment: str = "", type: Type = Type.REAL) -> Var:
        return self.var(name, Storage.TEMP, type, comment=comment)

    def const(self, name: str, values: Sequence[float], comment: str = "") -> Var:
        vals = tuple(float(x) for x in values)
        for x in vals:
            if not math.isfinite(x):
                raise ExportError(f"constant {name} ({comment}) is not finite ({x!r})")
        return self.var(name, Storage.CONST, Type.REAL, len(vals), vals, comment)

    def set(self, target: Var | Ref, value: Expr | float, out: list | None = None) -> None:
        (self.body if out is None else out).append(Assign(target.ref if isinstance(target, Var) else target,
                                                          ir.num(value)))

    def let(self, name: str, value: Expr | float, comment: str = "", type: Type = Type.REAL) -> Ref:
        """A new temporary set to ``value``; returns it as an expression."""
        v = self.temp(name, comment, type)
        self.set(v, value)
        return v.ref

    def comment(self, text: str) -> None:
        self.body.append(Comment(text))


class _Segment:
    """Where a measured radius lies in a schedule: ``k``, ``k1`` (``k + 1``, or ``k`` at the
    clamped ends) and ``w``; ``None`` for an unscheduled table (one point)."""

    def __init__(self, k: Ref, k1: Ref, w: Ref) -> None:
        self.k, self.k1, self.w = k, k1, w


def _segment(b: _Builder, tag: str, what: str, radii: np.ndarray, R: Expr) -> _Segment | None:
    """Statements finding the segment of ``R`` in ``radii`` (:func:`~tensionctl.design.base.interpolate`)."""
    n = len(radii)
    if n <= 1:
        return None
    rad = b.const(f"RAD_{tag}", radii, f"schedule radii of {what}, m")
    k = b.temp(f"k_{tag}", f"schedule segment of {what}", Type.INT)
    k1 = b.temp(f"k1_{tag}", f"k_{tag} + 1 (k_{tag} at the clamped ends)", Type.INT)
    w = b.temp(f"w_{tag}", f"interpolation weight of {what} in its segment")
    b.comment(f"{what}: segment of the measured radius among the schedule radii (clamped at the ends)")
    inner_branches = tuple((ir.le(R, rad[j + 1]), (Assign(k.ref, Int(j)),)) for j in range(n - 2))
    inner = If(inner_branches, (Assign(k.ref, Int(n - 2)),)) if inner_branches else Assign(k.ref, Int(0))
    b.body.append(If(
        ((ir.le(R, rad[0]), (Assign(k.ref, Int(0)), Assign(k1.ref, Int(0)), Assign(w.ref, Num(0.0)))),
         (ir.ge(R, rad[n - 1]), (Assign(k.ref, Int(n - 1)), Assign(k1.ref, Int(n - 1)), Assign(w.ref, Num(0.0))))),
        (inner, Assign(k1.ref, k.ref + Int(1)),
         Assign(w.ref, (R - rad[k.ref]) / (rad[k1.ref] - rad[k.ref]))),
    ))
    return _Segment(k.ref, k1.ref, w.ref)


def _at(table: Var, seg: _Segment | None, stride: int = 1, offset: int = 0) -> Expr:
    """The value of ``table`` (point-major, ``stride`` values per schedule point) at the segment."""
    if seg is None:
        return table[offset]

    def idx(k: Ref) -> Expr:
        e: Expr = k if stride == 1 else k * Int(stride)
        return e if offset == 0 else e + Int(offset)

    lo = table[idx(seg.k)]
    hi = table[idx(seg.k1)]
    return lo + seg.w * (hi - lo)


def _is_one(x: float) -> bool:
    return float(x) == 1.0


class _Feedforward:
    """The feed-forward of :class:`~tensionctl.design.base.Feedforward` as statements."""

    def __init__(self, ctrl: Controller, FF: FeedforwardArrays) -> None:
        self.radius, self.inertia, self.friction, self.gain = FF.radius, FF.inertia, FF.friction, FF.gain
        self.roll_sign, self.core, self.t0, self.ratio = FF.roll_sign, FF.core, FF.t0, FF.ratio
        self.zone_of_span, self.setpoint, self.driven, self.u0 = FF.zone_of_span, FF.setpoint, FF.driven, FF.u0
        self.c_h, self.k_rho, self.jdot = FF.c_h, FF.k_rho, FF.jdot
        self.enabled = bool(FF.enabled)
        self.ctrl = ctrl
        self.line = ctrl.line

    def tensions(self, b: _Builder, r_t: Sequence[Expr], spans: Sequence[int]) -> dict[int, Expr]:
        """Steady tension of each span in ``spans`` for zone setpoints ``r_t`` (``Feedforward.tensions``)."""
        out = {}
        for j in spans:
            z = int(self.zone_of_span[j])
            if int(self.setpoint[z]) < 0:  # a zone holding its carriage: its load sets the tension
                out[j] = b.let(f"tff_{j}", _f(self.t0[j]),
                               f"steady tension of span {self.line.spans[j].name} (its carriage's load), N")
                continue
            base = float(self.t0[int(self.setpoint[z])])
            out[j] = b.let(f"tff_{j}", _f(self.t0[j]) + (r_t[z] - _f(base)),
                           f"steady tension of span {self.line.spans[j].name} at the setpoints, N")
        return out

    def needed_spans(self) -> list[int]:
        ns = len(self.t0)
        spans = set()
        for i in (int(i) for i in self.driven):
            if i < ns:
                spans.add(i)
            if i >= 1:
                spans.add(i - 1)
        return sorted(spans)

    def inputs(self, b: _Builder, tff: dict[int, Expr], v_line: Expr, accel: Expr | None, R0: Expr,
               Rn: Expr) -> list[Expr]:
        """Feed-forward input of every driven roller (the steady inputs ``u0`` when off)."""
        if not self.enabled:
            return [_f(u) for u in self.u0]
        out = []
        ns = len(self.t0)
        for a, i in enumerate(int(i) for i in self.driven):
            name = self.line.rollers[i].name
            roller = self.line.rollers[i]
            if roller.is_roll:  # its inertia at the measured radius
                R = R0 if roller is self.line.unwind else Rn
                J = b.let(f"J_{a}", eq.roll_inertia(_f(self.inertia[i]), _f(self.k_rho), R, _f(self.core[i])),
                          f"inertia J(R) of roll {name}, kg m^2")
            else:
                R = _f(self.radius[i])
                J = _f(self.inertia[i])
            ratio = float(self.ratio[i])
            v = v_line if _is_one(ratio) else b.let(f"vff_{a}", _f(ratio) * v_line, f"steady speed of {name}, m/s")
            t_down = tff[i] if i < ns else _f(0.0)
            t_up = tff[i - 1] if i >= 1 else _f(0.0)
            # the equations on expressions: the winding term folds away where roll_sign is 0
            winding = eq.winding_factor(J, R, _f(self.k_rho), _f(self.jdot))
            load = eq.roller_load(v, t_down, t_up, R, winding, _f(self.friction[i]), _f(self.roll_sign[i]),
                                  _f(self.c_h))
            load_v = b.let(f"load_{a}", load, f"friction, winding and tension terms of {name} (J dv/dt - tau R), N m^2")
            out.append(b.let(f"uff_{a}", eq.feedforward_input(load_v, J, _f(ratio), accel, R, _f(self.gain[i])),
                             f"feed-forward input of {name}"))
        return out


def _signals(ctrl: Controller) -> tuple[tuple[Signal, ...], tuple[Signal, ...], tuple[Signal, ...], tuple[Signal, ...]]:
    line = ctrl.line

    def describe(n: str) -> Signal:
        s = signal(n)
        return Signal(n, s.unit, s.description)

    names = ctrl.measurement_names
    meas = tuple(describe(n) for n in names[:-2])
    radii = tuple(describe(n) for n in names[-2:])
    ref = tuple(Signal(n, "N", f"tension setpoint of the zone of span {signal(n).element}")
                if signal(n).kind is SignalKind.TENSION_REFERENCE else describe(n)
                for n in ctrl.reference_names[:-1])
    ref += (Signal(SPEED_REFERENCE, "m/s", f"line speed (surface speed of the master {line.master})"),)
    out = []
    for n, lim in zip(ctrl.input_names, ctrl.limits):
        r = line.rollers[line.roller_index(signal(n).element)]
        out.append(Signal(n, "input", f"motor input of {r.name} (torque = {r.torque_gain:g} N m per unit), "
                                      f"saturated at +-{lim:.6g}"))
    return meas, ref, radii, tuple(out)


def _io(b: _Builder, ctrl: Controller) -> tuple[Var, Var, Var, Var, Var]:
    meas, ref, radii, out = _signals(ctrl)
    return (b.var("meas", Storage.INPUT, size=len(meas), comment="measurements"),
            b.var("ref", Storage.INPUT, size=len(ref), comment="references"),
            b.var("radii", Storage.INPUT, size=len(radii), comment="measured roll radii"),
            b.var("u", Storage.OUTPUT, size=len(out), comment="motor inputs, saturated"),
            b.var("saturated", Storage.OUTPUT, Type.BOOL, size=len(out), comment="input at its limit this step"))


def _saturate(b: _Builder, u_out: Var, sat: Var, u: Sequence[Expr], limits: np.ndarray,
              names: Sequence[str]) -> list[tuple[Ref, Ref]]:
    """Clip each input at ±limit; returns per input the (above, below) flags."""
    flags = []
    b.comment("saturation at the torque limits")
    for a, (ua, lim) in enumerate(zip(u, limits)):
        hi = b.temp(f"hi_{a}", f"{names[a]} clipped at +limit", Type.BOOL)
        lo = b.temp(f"lo_{a}", f"{names[a]} clipped at -limit", Type.BOOL)
        L = b.const(f"LIM_{a}", [lim], f"torque limit of {names[a]}, input units")
        b.set(hi, ir.gt(ua, L[0]))
        b.set(lo, ir.lt(ua, -L[0]))
        b.body.append(If(((hi.ref, (Assign(u_out[a], L[0]),)), (lo.ref, (Assign(u_out[a], -L[0]),))),
                         (Assign(u_out[a], ua),)))
        b.set(sat[a], ir.or_(hi.ref, lo.ref))
        flags.append((hi.ref, lo.ref))
    return flags


def _pushes(flag: tuple[Ref, Ref], effect: Expr) -> Expr:
    """The input is clipped and ``effect`` (the change's effect on it) pushes it further out."""
    hi, lo = flag
    return ir.or_(ir.and_(hi, ir.gt(effect, 0.0)), ir.and_(lo, ir.lt(effect, 0.0)))


def _acceleration(b: _Builder, started: Var, last_v: Var, v_line: Expr, Ts: float, needed: bool) -> Ref | None:
    """The line acceleration (None when the feed-forward, its only user, is off); marks the
    first step done."""
    if not needed:
        b.set(started, ir.Bool(True))
        return None
    accel = b.temp("accel", "line acceleration from the speed reference's change, m/s^2")
    b.comment("line acceleration: change of the speed reference over one sample (0 on the first step)")
    b.body.append(If(((started.ref, (Assign(accel.ref, (v_line - last_v.ref) / _f(Ts)),)),),
                     (Assign(accel.ref, Num(0.0)),)))
    b.set(last_v, v_line)
    b.set(started, ir.Bool(True))
    return accel.ref


def _common_state(b: _Builder) -> tuple[Var, Var]:
    started = b.var("started", Storage.STATE, Type.BOOL, value=False, comment="FALSE until the first step")
    last_v = b.var("last_v", Storage.STATE, value=0.0, comment="speed reference of the last step, m/s")
    return started, last_v


def _pi(ctrl: PIController, Ts: float) -> tuple[_Builder, tuple[str, ...], str]:
    cs = compiled_step(ctrl)
    C = cs.params
    tz, ratio, col, npts, radii_t, kv, kt = C.tz, C.ratio, C.col, C.npts, C.radii, C.kv, C.kt
    tcut, rcut, limits = C.tcut, C.rcut, C.limits
    ff = _Feedforward(ctrl, cs.feedforward)
    b = _Builder()
    meas, ref, radii, u_out, sat = _io(b, ctrl)
    nt, nd = len(tz), len(ratio)
    names = ctrl.input_names
    zones = ctrl.zones
    started, last_v = _common_state(b)
    def zone_of(k: int) -> str:
        return zones[int(tz[k])].zone

    def outer(k: int) -> tuple[str, str, str]:  # what zone k's outer loop measures: its words and unit
        c = zones[int(tz[k])].carriage
        return ("tension", "load-cell tension", "N") if c is None else ("position", f"position of carriage {c}", "m")

    It = [b.var(f"It_{int(tz[k])}", Storage.STATE, value=0.0,
                comment=f"{outer(k)[0]}-loop integrator of zone {zone_of(k)}, m/s") for k in range(nt)]
    Iv = [b.var(f"Iv_{a}", Storage.STATE, value=0.0, comment=f"speed-loop integrator of zone {zones[a].zone}, input")
          for a in range(nd)]
    tf = [b.var(f"tf_{int(tz[k])}", Storage.STATE, value=0.0,
                comment=f"filtered {outer(k)[1]} of zone {zone_of(k)}, {outer(k)[2]}") for k in range(nt)]
    rf = [b.var(f"rf_{int(tz[k])}", Storage.STATE, value=0.0,
                comment=f"prefiltered setpoint of zone {zone_of(k)}, {outer(k)[2]}") for k in range(nt)]
    R0, Rn = radii[0], radii[1]
    v_line = ref[nt]
    used_radii = False
    # schedules and gains
    segs: list[_Segment | None] = []
    for a in range(nd):
        n = int(npts[a])
        if n > 1 and int(col[a]) >= 0:
            segs.append(_segment(b, str(a), f"zone {zones[a].zone} (radius of {zones[a].roll})",
                                 radii_t[a, :n], radii[int(col[a])]))
            used_radii = True
        else:
            segs.append(None)

    def table(name: str, values: np.ndarray, comment: str, a: int) -> Expr:
        n = int(npts[a]) if segs[a] is not None else 1
        T = b.const(name, values[:n], comment)
        e = _at(T, segs[a])
        return e if segs[a] is None else b.let("s_" + name.lower(), e, comment + " at the measured radius")

    kpv, kiv = [], []
    for a in range(nd):
        z = zones[a].zone
        kpv.append(table(f"KPV_{a}", kv[a, :, 0], f"speed-loop kp of zone {z}, input per m/s", a))
        kiv.append(table(f"KIV_{a}", kv[a, :, 1], f"speed-loop ki of zone {z}, input per m", a))
    kpt, kit = [], []
    for k in range(nt):
        a = int(tz[k])
        z = zones[a].zone
        kpt.append(table(f"KPT_{a}", kt[k, :, 0], f"tension-loop kp of zone {z}, m/s per N", a))
        kit.append(table(f"KIT_{a}", kt[k, :, 1], f"tension-loop ki of zone {z}, m/s per N s", a))
    # filters
    b.comment("load-cell filters and setpoint prefilters (first order); the first step starts them at their input")
    b.body.append(If(((ir.not_(started.ref),
                       tuple(Assign(tf[k].ref, meas[k]) for k in range(nt))
                       + tuple(Assign(rf[k].ref, ref[k]) for k in range(nt))),)))

    def lowpass(state: Var, x: Expr, cutoffs: np.ndarray, k: int, what: str, tag: str) -> None:
        a = int(tz[k])
        if math.isinf(cutoffs[k, 0]):
            b.set(state, x)  # no filter: pole exp(-inf) = 0
            return
        if segs[a] is None:
            wc = float(cutoffs[k, 0])
            p = b.const(f"{tag}POLE_{a}", [math.exp(-wc * Ts)],
                        f"pole exp(-wc Ts) of the {what} of zone {zones[a].zone} (wc = {wc:.6g} rad/s)")[0]
        else:
            T = b.const(f"{tag}CUT_{a}", cutoffs[k, : int(npts[a])], f"{what} cut-off of zone {zones[a].zone}, rad/s")
            cut = b.let(f"wc_{tag.lower()}_{a}", _at(T, segs[a]), f"{what} cut-off at the measured radius, rad/s")
            p = b.let(f"p_{tag.lower()}_{a}", ir.exp(-cut * _f(Ts)), f"{what} pole exp(-wc Ts)")
        b.set(state, p * state.ref + (Num(1.0) - p) * x)

    ffx = [float(x) for x in C.ffx]
    rf_old: dict[int, Expr] = {}
    for k in range(nt):
        lowpass(tf[k], meas[k], tcut, k, "load-cell filter", "T")
        if ffx[k] != 0.0:  # a held carriage's zone: the setpoint's rate feeds the drive's speed
            rf_old[k] = b.let(f"rfo_{int(tz[k])}", rf[k].ref, f"last prefiltered setpoint of zone {zone_of(k)}, m")
        lowpass(rf[k], ref[k], rcut, k, "setpoint prefilter", "R")
    b.comment("tension PI: error of the filtered tension, correction of the zone's speed reference")
    e_t = [b.let(f"et_{int(tz[k])}", rf[k].ref - tf[k].ref, f"tension error of zone {zones[int(tz[k])].zone}, N")
           for k in range(nt)]
    dv: dict[int, Expr] = {}
    for k in range(nt):
        corr = kpt[k] * e_t[k] + It[k].ref
        if k in rf_old:  # g N m/s per m/s of the carriage's setpoint rate
            corr = corr + _f(ffx[k]) * ((rf[k].ref - rf_old[k]) / _f(Ts))
        dv[int(tz[k])] = b.let(f"dv_{int(tz[k])}", corr,
                               f"speed-reference correction of zone {zones[int(tz[k])].zone}, m/s")
    accel = _acceleration(b, started, last_v, v_line, Ts, ff.enabled)
    b.comment("feed-forward at the prefiltered setpoints")
    tff = ff.tensions(b, [rf[k].ref for k in range(nt)], ff.needed_spans()) if ff.enabled else {}
    u_ff = ff.inputs(b, tff, v_line, accel, R0, Rn)
    used_radii = used_radii or ff.enabled
    b.comment("speed PI on top of the feed-forward")
    e_v, u = [], []
    for a in range(nd):
        ref_v = v_line if _is_one(ratio[a]) else _f(ratio[a]) * v_line
        if a in dv:
            ref_v = ref_v + dv[a]
        e_v.append(b.let(f"ev_{a}", ref_v - meas[nt + a], f"speed error of zone {zones[a].zone}, m/s"))
        u.append(b.let(f"uc_{a}", u_ff[a] + kpv[a] * e_v[a] + Iv[a].ref, f"unclipped input {names[a]}"))
    flags = _saturate(b, u_out, sat, u, limits, names)
    b.comment("anti-windup: an integrator whose growth would push a clipped input further is held")
    for a in range(nd):
        b.body.append(If(((ir.not_(_pushes(flags[a], kiv[a] * e_v[a])),
                           (Assign(Iv[a].ref, Iv[a].ref + _f(Ts) * kiv[a] * e_v[a]),)),)))
    for k in range(nt):
        a = int(tz[k])
        b.body.append(If(((ir.not_(_pushes(flags[a], kit[k] * e_t[k] * kpv[a])),
                           (Assign(It[k].ref, It[k].ref + _f(Ts) * kit[k] * e_t[k]),)),)))
    desc = (
        "Cascaded PI: per tension zone an outer tension PI on the filtered load-cell tension corrects the",
        "speed reference of the inner speed PI of the zone's driven roller; the master has a speed PI.",
        "u = u_ff + kp_v e_v + I_v, e_v = ratio r_v + (kp_t e_t + I_t) - v, e_t = r_f - t_f.",
        "Anti-windup: conditional integration (an integrator that would push a clipped input further is held).",
        "Feed-forward " + ("on: steady torque at the prefiltered setpoints and measured radii plus J(R) a / (eta R)."
                           if ff.enabled else "off: the steady inputs of the operating point."),
    )
    return b, desc, _radii_use(any(s is not None for s in segs), ff.enabled)


def _statespace(ctrl: StateSpaceController, Ts: float) -> tuple[_Builder, tuple[str, ...], str]:
    cs = compiled_step(ctrl)  # the matrices at the sample time: a continuous system discretised as its step does
    C = cs.params
    A, Bm, Cm, D, y_op, r_op, hold, limits = C.A, C.B, C.Cm, C.D, C.y_op, C.r_op, C.hold, C.limits
    ff = _Feedforward(ctrl, cs.feedforward)
    b = _Builder()
    meas, ref, radii, u_out, sat = _io(b, ctrl)
    n, ny, nr, nu = A.shape[0], len(y_op), len(r_op), len(limits)
    nw = ny + nr
    names = ctrl.input_names
    wnames = list(ctrl.measurement_names[:-2]) + list(ctrl.reference_names)
    started, last_v = _common_state(b)
    x = [b.var(f"x_{j}", Storage.STATE, value=0.0, comment=f"controller state {ctrl.state_names[j]}")
         for j in range(n)]
    R0, Rn = radii[0], radii[1]
    v_line = ref[nr - 1]
    YOP = b.const("YOP", y_op, "operating point of the measurements (meas order), N and m/s")
    ROP = b.const("ROP", r_op, "operating point of the references (ref order), N and m/s")
    cols = "columns: " + ", ".join(wnames)
    MA = b.const("SS_A", A.ravel(), f"A, {n} x {n}, row by row") if n else None
    MB = b.const("SS_B", Bm.ravel(), f"B, {n} x {nw}, row by row; {cols}") if n else None
    MC = b.const("SS_C", Cm.ravel(), f"C, {nu} x {n}, row by row; rows: " + ", ".join(names)) if n else None
    MD = b.const("SS_D", D.ravel(), f"D, {nu} x {nw}, row by row; {cols}")
    b.comment("w = [y - y_op; r - r_op]: deviations from the operating point")
    w = [b.let(f"w_{i}", meas[i] - YOP[i], f"deviation of {wnames[i]}") for i in range(ny)]
    w += [b.let(f"w_{ny + i}", ref[i] - ROP[i], f"deviation of {wnames[ny + i]}") for i in range(nr)]
    accel = _acceleration(b, started, last_v, v_line, Ts, ff.enabled)
    b.comment("feed-forward at the setpoints")
    tff = ff.tensions(b, [ref[k] for k in range(nr - 1)], ff.needed_spans()) if ff.enabled else {}
    u_ff = ff.inputs(b, tff, v_line, accel, R0, Rn)

    def dot(M: ir.Var, row: int, stride: int, terms: Sequence[Expr]) -> Expr | None:
        acc: Expr | None = None
        for c, t in enumerate(terms):
            term = M[row * stride + c] * t
            acc = term if acc is None else acc + term
        return acc

    b.comment("u = u_ff + C x + D w")
    u: list[Expr] = []
    for a in range(nu):
        e: Expr = u_ff[a]
        if n:
            e = e + dot(MC, a, n, [xj.ref for xj in x])
        e = e + dot(MD, a, nw, w)
        u.append(b.let(f"uc_{a}", e, f"unclipped input {names[a]}"))
    flags = _saturate(b, u_out, sat, u, limits, names)
    if n:
        b.comment("x_next = A x + B w")
        xn = [b.let(f"xn_{j}", dot(MA, j, n, [xc.ref for xc in x]) + dot(MB, j, nw, w),
                    f"next value of {ctrl.state_names[j]}") for j in range(n)]
        if hold.any():
            b.comment("anti-windup: a state whose update pushes a clipped input further is held")
        for j in range(n):
            if not hold[j]:
                b.set(x[j], xn[j])
                continue
            dx = b.let(f"dx_{j}", xn[j] - x[j].ref, f"update of {ctrl.state_names[j]} this step")
            worse = [_pushes(flags[a], MC[a * n + j] * dx) for a in range(nu)]
            b.body.append(If(((ir.not_(ir.or_(*worse)), (Assign(x[j].ref, xn[j]),)),)))
    held = [ctrl.state_names[j] for j in range(n) if hold[j]]
    desc = (
        f"Linear state-space controller ({n} states" + (", continuous, discretised at the sample time by "
                                                        f"{ctrl.method.value})" if ctrl.continuous else ")") + ":",
        "x[k+1] = A x[k] + B w[k], u[k] = u_ff[k] + C x[k] + D w[k], w = [y - y_op; r - r_op].",
        ("Anti-windup: a state whose update would push a clipped input further is held (states "
         + ", ".join(held) + ")." if held else "Anti-windup: none (no state may be held)."),
        "Feed-forward " + ("on: steady torque at the setpoints and measured radii plus J(R) a / (eta R)."
                           if ff.enabled else "off: the steady inputs of the operating point."),
    )
    return b, desc, _radii_use(False, ff.enabled)


def _radii_use(scheduled: bool, feedforward: bool) -> str:
    parts = (["gain schedules"] if scheduled else []) + (["feed-forward"] if feedforward else [])
    return " and ".join(parts) if parts else "unused (no schedule, feed-forward off)"


def _lqr(ctrl: LQRController, Ts: float) -> tuple[_Builder, tuple[str, ...], str]:
    cs = compiled_step(ctrl)
    C = cs.params
    kind, elem, int_state, bns, bni, bnu = C.kind, C.elem, C.int_state, C.bns, C.bni, C.bnu
    xrows, urows, zoff, col, npts, radii_t, K, limits = C.xrows, C.urows, C.zoff, C.col, C.npts, C.radii, C.K, C.limits
    # a damped web's measurement map C_y^-1 (CSR) and operating point; none: the measurements are the states
    mptr, mcol, mval, xop = C.mptr, C.mcol, C.mval, C.xop
    ff = _Feedforward(ctrl, cs.feedforward)
    b = _Builder()
    meas, ref, radii, u_out, sat = _io(b, ctrl)
    nx, nz, nb = len(kind), len(int_state), len(bns)
    names = ctrl.input_names
    layout = ctrl.measurement_names[:-2]
    started, last_v = _common_state(b)
    z = [b.var(f"z_{q}", Storage.STATE, value=0.0,
               comment=f"integral of the error of {layout[int(int_state[q])]}") for q in range(nz)]
    R0, Rn = radii[0], radii[1]
    v_line = ref[len(ctrl.reference_names) - 1]
    b.comment("state references: steady tensions at the setpoints, steady speeds at the line speed"
              + ("; a carriage's position x_base + x_coef r (held: its reference; floating: where its spring "
                 "rests at the zone's setpoint), its speed 0" if np.any(kind >= 2) else ""))
    tff = ff.tensions(b, [ref[k] for k in range(len(ctrl.reference_names) - 1)],
                      sorted({int(elem[i]) for i in range(nx) if kind[i] == 0} | set(ff.needed_spans())))
    ratio_all = ff.ratio
    xrs = []
    for i in range(nx):
        if kind[i] == 0:
            xrs.append(tff[int(elem[i])])
        elif kind[i] == 1:
            rt = float(ratio_all[int(elem[i])])
            xrs.append(v_line if _is_one(rt) else _f(rt) * v_line)
        elif kind[i] == 2:  # LQRParams: x_ref = xbase + xcoef r[elem]
            r_i = ref[int(elem[i])]
            xrs.append((r_i if _is_one(C.xcoef[i]) else _f(C.xcoef[i]) * r_i) if C.xbase[i] == 0.0
                       else _f(C.xbase[i]) + _f(C.xcoef[i]) * r_i)
        else:  # a carriage's speed
            xrs.append(_f(0.0))
    d = []
    if len(mptr) == 0:
        for i in range(nx):
            d.append(b.let(f"dx_{i}", meas[i] - xrs[i], f"deviation of {layout[i]} from its reference"))
    else:
        b.comment("damped web: the states from the measurements, x - x_ref = C_y^-1 (y - y_op) + (x_op - x_ref)")
        XOP = b.const("XOP", xop, "operating point of the states (measurement order)")
        MAP = b.const("CYINV", mval, "nonzero entries of the measurement map C_y^-1, row by row")
        ym = {c: b.let(f"ym_{c}", meas[c] - XOP[c], f"measured {layout[c]} from its operating point")
              for c in sorted({int(c) for c in mcol})}
        for i in range(nx):
            acc: Expr | None = None
            for p in range(int(mptr[i]), int(mptr[i + 1])):
                term = MAP[p] * ym[int(mcol[p])]
                acc = term if acc is None else acc + term
            rest = XOP[i] - xrs[i]
            d.append(b.let(f"dx_{i}", rest if acc is None else acc + rest,
                           f"deviation of the state {layout[i]} from its reference"))
    accel = _acceleration(b, started, last_v, v_line, Ts, ff.enabled)
    b.comment("feed-forward at the setpoints")
    u_ff = ff.inputs(b, tff, v_line, accel, R0, Rn)
    u: list[Expr] = list(u_ff)
    gains: dict[tuple[int, int, int], Expr] = {}
    scheduled = False
    for blk in range(nb):
        ns, ni, nu, n = int(bns[blk]), int(bni[blk]), int(bnu[blk]), int(npts[blk])
        bname = ctrl.blocks[blk].name
        seg = None
        if n > 1 and int(col[blk]) >= 0:
            seg = _segment(b, f"b{blk}", f"block {bname} (radius of {ctrl.blocks[blk].roll})",
                           radii_t[blk, :n], radii[int(col[blk])])
            scheduled = True
        npt = n if seg is not None else 1
        nc = ns + ni
        flat = [float(K[blk, p, a, c]) for p in range(npt) for a in range(nu) for c in range(nc)]
        columns = [layout[int(xrows[blk, c])] for c in range(ns)]
        columns += ["z(" + layout[int(int_state[int(zoff[blk]) + c])] + ")" for c in range(ni)]
        T = b.const(f"K_{blk}", flat, f"LQR gains of block {bname}: [schedule point][input][column], "
                                      f"{npt} x {nu} x {nc}; columns: " + ", ".join(columns))
        b.comment(f"block {bname}: u -= K_x (y - x_ref) + K_z z")
        for a in range(nu):
            for c in range(nc):
                e = _at(T, seg, nu * nc, a * nc + c)
                gains[blk, a, c] = e if seg is None else b.let(f"g_{blk}_{a}_{c}", e, "scheduled gain")
            acc_x: Expr | None = None
            for c in range(ns):
                term = gains[blk, a, c] * d[int(xrows[blk, c])]
                acc_x = term if acc_x is None else acc_x + term
            acc_z: Expr | None = None
            for c in range(ni):
                term = gains[blk, a, ns + c] * z[int(zoff[blk]) + c].ref
                acc_z = term if acc_z is None else acc_z + term
            total = acc_x if acc_z is None else (acc_z if acc_x is None else acc_x + acc_z)
            row = int(urows[blk, a])
            if total is not None:
                u[row] = b.let(f"uc_{row}_{blk}", u[row] - total, f"input {names[row]} after block {bname}")
    flags = _saturate(b, u_out, sat, u, limits, names)
    b.comment("anti-windup: an integral whose growth would push a clipped input further is held")
    for blk in range(nb):
        ns, ni, nu = int(bns[blk]), int(bni[blk]), int(bnu[blk])
        for c in range(ni):
            q = int(zoff[blk]) + c
            dz = b.let(f"dz_{q}", _f(Ts) * d[int(int_state[q])], f"change of z_{q} this step")
            worse = [_pushes(flags[int(urows[blk, a])], -gains[blk, a, ns + c] * dz) for a in range(nu)]
            b.body.append(If(((ir.not_(ir.or_(*worse)), (Assign(z[q].ref, z[q].ref + dz),)),)))
    desc = (
        f"LQR ({ctrl.structure.value}) with integral action: u = u_ff - K_x (x - x_ref) - K_z z,",
        "z integrates x - x_ref of each block's integrated output (forward Euler);",
        ("x - x_ref = y - x_ref (the measurements are the states)." if len(mptr) == 0 else
         "damped web: x - x_ref = C_y^-1 (y - y_op) + (x_op - x_ref), the states from the load cells' "
         "t_e + c dlambda/lambda."),
        "Anti-windup: an integral whose growth would push a clipped input further is held.",
        "Feed-forward " + ("on: steady torque at the setpoints and measured radii plus J(R) a / (eta R)."
                           if ff.enabled else "off: the steady inputs of the operating point."),
    )
    return b, desc, _radii_use(scheduled, ff.enabled)


EXPORTS = "PI, LQR, state-space and MPC controllers export (methods pi, lqr, statespace, mpc)"
"""What can be exported, for the refusals' messages."""


def refusal(method: str, sample_time: float | None, name: str) -> ExportError | None:
    """Why a controller with this method and sample time cannot be exported: known from its
    settings, before it is designed.

    Parameters
    ----------
    method : str
        ``pi``, ``lqr``, ``mpc`` or ``statespace``.
    sample_time : float or None
        s; None for a continuous design.
    name : str
        The controller's name (the error names it).

    Returns
    -------
    ExportError or None
        The error to raise (its ``field`` the setting to blame), or None if it exports.
    """
    try:
        entry = method_entry(method)
    except KeyError as exc:
        return ExportError(f"{exc.args[0]}; {EXPORTS}", "method", name)
    if not entry.exportable:
        return ExportError(f"method {method!r} cannot be exported; {EXPORTS}", "method", name)
    if sample_time is None:
        if entry.method.value == "statespace":
            return ExportError("a continuous state-space controller (sample_time: null) cannot be exported: the "
                               "generated step runs once per sample; give it a sample_time (s), at which its "
                               "continuous matrices are discretised (discretize: zoh or tustin)", "sample_time", name)
        return ExportError("a continuous design cannot be exported: the generated step runs once per sample; "
                           "give the controller a sample_time (s) and design it again", "sample_time", name)
    return None


_MAKERS = ((PIController, _pi), (LQRController, _lqr), (StateSpaceController, _statespace))


def build_program(ctrl: Controller, qp_iterations: int | None = None) -> StepProgram:
    """The intermediate form of ``ctrl``'s step.

    Parameters
    ----------
    ctrl : Controller
        A designed PI, LQR, state-space or MPC controller with a sample time.
    qp_iterations : int, optional
        MPC only: the exported QP solver's cap of active-set changes per step (default
        :func:`tensionctl.export.mpc.default_iterations`).

    Returns
    -------
    StepProgram

    Raises
    ------
    ExportError
        For a continuous design, an MPC with ``solver: osqp`` (the exported step solves the
        condensed QP of ``solver: daqp``), or any other controller without a compiled step.
    ValueError
        For ``qp_iterations`` not a positive integer, or given for a controller other than an MPC.
    """
    method = ctrl.settings.method.value
    why = refusal(method, ctrl.sample_time, ctrl.name)
    if why is not None:
        raise why
    if ctrl.line.actuated:  # the exported steps write the motors' inputs only (issue 15's force input: not yet)
        forces = ", ".join(n for n in ctrl.input_names if signal(n).element in
                           {ctrl.line.carriages[k].name for k in ctrl.line.actuated})
        raise ExportError(f"line {ctrl.line.name!r} has an actuated carriage: the exported step has no force input "
                          f"({forces}); C and Structured Text export the motor inputs only. Export a design whose "
                          "carriages are passive (no force_gain)", "line.carriages", ctrl.name)
    Ts = ctrl.sample_time
    if isinstance(ctrl, MPCController):
        if ctrl.solver_kind is not MPCSolver.DAQP:
            raise ExportError(f"an MPC with solver: {ctrl.solver_kind.value} cannot be exported: the exported step "
                              "solves the condensed QP exactly, as solver: daqp does (set solver: daqp)", "solver",
                              ctrl.name)
        from .mpc import mpc_program

        b, desc, radii_use = mpc_program(ctrl, float(Ts), qp_iterations)
    else:
        if qp_iterations is not None:
            raise ValueError(f"qp_iterations applies to an MPC only (controller {ctrl.name!r} is {method})")
        maker = next((fn for cls, fn in _MAKERS if isinstance(ctrl, cls)), None)
        if maker is None:
            raise ExportError(f"a {type(ctrl).__name__} cannot be exported; {EXPORTS}", "method", ctrl.name)
        b, desc, radii_use = maker(ctrl, float(Ts))
    meas, ref, radii, out = _signals(ctrl)
    return StepProgram(ctrl.name, method, ctrl.line.name, float(Ts), desc, meas, ref, radii, out, radii_use,
                       tuple(b.variables), tuple(b.body))
