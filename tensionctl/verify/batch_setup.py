"""The batched kernel's set-up of many lines at once: for lines of one structure (the Monte Carlo
sweep's, which differ in their parameters only), the plant arrays, the operating point and the
RK4 steps per sample of every line, computed on arrays with the lines on one axis instead of one
:class:`~tensionctl.plant.NonlinearPlant` and :func:`~tensionctl.verify.simulate.plan_run` per
line (whose Python overhead, about 0.4 ms a line, cost as much as half a ten-second run).

What it computes is what those compute, by the same equations in the same order
(:mod:`tensionctl.equations`, the material laws, :func:`tensionctl.line.steady_tensions`'
propagation, :meth:`NonlinearPlant.jacobian`'s entries), so that every line's values equal the
one-line path's (a test holds the states, arrays, Jacobians and step counts equal on random
lines of both laws, span models and roll equations).  Scalar powers are taken as the one-line
path takes them (Python's ``**`` on a float, which numpy's array power can differ from by an
ulp).

Where the equations do not allow it (:func:`bulk_unsupported`: an idler upstream of a zone's load
cell, whose tension the one-line path finds by a root search; carriages; a damped web; a
scenario that sets the radii) the caller uses the one-line path; a line whose operating point
needs the one-line path's fall-backs (a mass-balance flow that does not settle in its 30 steps, a
slack span) or whose step count is near a cap is flagged in :attr:`BulkPlans.fallback`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import equations as _eq
from ..line import Line, RollEquation, RollerKind, Transport
from ..materials import MaterialKind, material_law
from ..signals import SignalKind
from .scenarios import Scenario

__all__ = ["BulkPlans", "bulk_plans", "bulk_unsupported", "bulk_jacobians", "unmodelled", "has_unmodelled_fields", "MODELLED"]

_SETTLE = 4e-16
"""The mass-balance flow's fixed point has settled when a step moves it by less than this
fraction (:func:`tensionctl.operating.operating_point`'s test)."""

_DENSE = 80
"""Largest plant whose stiffest mode :func:`~tensionctl.verify.simulate.plan_run` finds by a dense
eigendecomposition (this module's way); a longer one goes the one-line path."""

_FLOW_STEPS = 30
"""Fixed-point steps before :func:`~tensionctl.operating.operating_point` falls back to a root
search (a line that needs it takes the one-line path)."""


@dataclass(frozen=True)
class BulkPlans:
    """The runs of ``B`` lines of one structure, on arrays (lines on the last axis).

    Attributes
    ----------
    radius, inertia, friction, gain : ndarray (n_rollers, B)
        :class:`~tensionctl._kernel_types.PlantArrays`' per roller (m, kg m², N m s, torque gain).
    length : ndarray (n_spans, B)
        m.
    c_h, k_rho, stiffness, lam_wound : ndarray (B,)
        ``h/(2π)`` (m), ``2πρb`` (kg/m²), ``G A`` or ``E A`` (N), the wound-in stretch.
    x0 : ndarray (n_states, B)
        The operating points, in the plant's state layout.
    u0 : ndarray (n_inputs, B)
        The inputs that hold them.
    rate : ndarray (B,)
        Largest |eigenvalue| of each plant's Jacobian at its operating point, 1/s.
    substeps : ndarray of int (B,)
        RK4 steps per controller sample (:func:`~tensionctl.verify.simulate.plan_run`'s sizing).
    stretch_limit : ndarray (B,)
        The stretch at 100 times the largest setpoint (beyond it a run has diverged).
    fallback : ndarray of bool (B,)
        Lines whose values above are not computed: they take the one-line path.
    """

    radius: np.ndarray
    inertia: np.ndarray
    friction: np.ndarray
    gain: np.ndarray
    length: np.ndarray
    c_h: np.ndarray
    k_rho: np.ndarray
    stiffness: np.ndarray
    lam_wound: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    rate: np.ndarray
    substeps: np.ndarray
    stretch_limit: np.ndarray
    fallback: np.ndarray


MODELLED = {
    "Line": {"name", "web", "speed", "rollers", "spans", "transport", "wound_tension", "master", "roll_equation",
             "carriages"},
    "Web": {"material", "youngs_modulus", "width", "thickness", "density", "damping"},
    "Roller": {"name", "kind", "radius", "inertia", "friction", "torque_gain", "core_radius", "full_radius",
               "rated_torque", "rated_speed", "gear_ratio"},
    "Span": {"name", "length", "tension", "load_cell_gain"},  # the gain: the kernel's measurement (meas_gain)
}
"""The fields of a line's elements that the batched kernel and this module know (carriages and a
damped web are refused on their own).  A field added to the model later (an eccentric unwind, an
actuated carriage) is not modelled here until it is added: :func:`unmodelled` names it."""


def unmodelled(line: Line) -> str | None:
    """The first field of ``line``'s elements that is set (not its default) and not in
    :data:`MODELLED`, as ``rollers[2].eccentricity``; None when there is none."""
    import dataclasses

    items = [("line", line), ("web", line.web), *((f"rollers[{i}]", r) for i, r in enumerate(line.rollers)),
             *((f"spans[{j}]", s) for j, s in enumerate(line.spans))]
    for path, obj in items:
        known = next((MODELLED[c.__name__] for c in type(obj).__mro__ if c.__name__ in MODELLED), set())
        for f in dataclasses.fields(obj):
            if not f.init or f.name in known:
                continue
            default = f.default if f.default is not dataclasses.MISSING else \
                f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING
            if default is dataclasses.MISSING or getattr(obj, f.name) != default:
                return f"{path}.{f.name}"
    return None


def has_unmodelled_fields(line: Line) -> bool:
    """Whether the classes of ``line``'s elements have any field outside :data:`MODELLED` (set or
    not): when not, no line of these classes needs :func:`unmodelled`'s check."""
    import dataclasses

    objs = [line, line.web, *line.rollers, *line.spans]
    for cls in {type(o) for o in objs}:
        known = next((MODELLED[c.__name__] for c in cls.__mro__ if c.__name__ in MODELLED), set())
        if any(f.init and f.name not in known for f in dataclasses.fields(cls)):
            return True
    return False


def bulk_unsupported(line: Line, scenario: Scenario | None = None) -> str | None:
    """Why :func:`bulk_plans` cannot set up lines of ``line``'s structure (None: it can)."""
    field = unmodelled(line)
    if field:
        return f"{field} (not modelled here)"
    if line.carriages:
        return "carriages"
    if line.web.damping != 0.0:
        return "a damped web"
    if scenario is not None and scenario.radii:
        return "a scenario that sets the roll radii"
    if scenario is not None and scenario.eccentric is not None:
        return "a scenario with an eccentric roll"
    for z in line.zones:
        if z.setpoint_span is not None and z.setpoint_span != z.spans[0]:
            return f"zone {z.name!r} has spans upstream of its load cell (found by a root search)"
    kinds = {s.kind for s in line.layout.signals}
    if not kinds <= {SignalKind.SPEED, SignalKind.STRETCH, SignalKind.RADIUS}:
        return "states other than speeds, stretches and radii"
    if len(line.layout) > _DENSE:
        return f"more than {_DENSE} states (the one-line path sizes the step by ARPACK)"
    return None


def _spow(a: np.ndarray, e: int) -> np.ndarray:
    """``a ** e`` element by element as Python's float power (the one-line path's scalar powers)."""
    return np.array([float(x) ** e for x in np.ravel(a)]).reshape(np.shape(a))


def _stretch(unit, t: np.ndarray, EA: np.ndarray) -> np.ndarray:
    """Each line's ``law.stretch(t)`` with its own ``E A``: the laws' strain depends on
    ``t / (E A)`` only, so the unit law (E A = 1, which divides exactly) at ``t / EA``."""
    return 1.0 + np.asarray(unit.strain(t / EA), float)


def bulk_plans(lines: list[Line], scenario: Scenario, sample_time: float, samples: int,
               max_steps: int) -> BulkPlans:
    """The plants, operating points and step counts of ``lines`` (one structure, no
    :func:`bulk_unsupported` reason; the material and span model their own), for runs of
    ``samples`` controller samples of ``sample_time`` s under a cap of ``max_steps`` RK4 steps.

    Every line's values equal what :class:`~tensionctl.plant.NonlinearPlant` and
    :func:`~tensionctl.verify.simulate.plan_run` give it, bar the lines flagged
    :attr:`BulkPlans.fallback` (for which nothing is computed).
    """
    line0 = lines[0]
    B, nr, ns = len(lines), line0.n_rollers, line0.n_spans
    rollers = [ln.rollers for ln in lines]
    col = lambda f: np.array([[f(r) for r in rs] for rs in rollers], float).T  # noqa: E731  (n_rollers, B)
    radius, inertia, friction = col(lambda r: r.radius), col(lambda r: r.inertia), col(lambda r: r.friction)
    gain = col(lambda r: r.torque_gain if r.is_driven else 0.0)
    length = np.array([[s.length for s in ln.spans] for ln in lines], float).T
    sign = np.array([{RollerKind.UNWIND: -1.0, RollerKind.REWIND: 1.0}.get(r.kind, 0.0) for r in line0.rollers])
    core = np.array([r.core_radius if r.is_roll else 0.0 for r in line0.rollers])
    c_h = np.array([ln.web.thickness / (2.0 * math.pi) for ln in lines])
    k_rho = np.array([2.0 * math.pi * ln.web.density * ln.web.width for ln in lines])
    laws = [ln.web.law() for ln in lines]
    kind = laws[0].kind
    EA = np.array([lw.EA for lw in laws])
    stiffness = np.array([lw.GA if kind is MaterialKind.NEO_HOOKEAN else lw.EA for lw in laws])
    unit = material_law(kind, 1.0, 1.0)
    speed = np.array([ln.speed for ln in lines])
    lam_w = _stretch(unit, np.array([ln.wound_tension for ln in lines]), EA)
    iu, ir = 0, nr - 1
    jdot = 1.0 if line0.roll_equation is RollEquation.PAPER else 0.0
    fallback = np.zeros(B, bool)

    # ---- steady tensions (tensionctl.line.steady_tensions: each zone from its load cell downstream)
    drag_r2 = _spow(radius, 2)  # r.radius**2 of the propagation

    def tensions_at(v_of) -> np.ndarray:
        t = np.full((ns, B), np.nan)
        for z in line0.zones:
            if z.setpoint_span is None:
                continue
            s = z.setpoint_span
            t[s] = line0.spans[s].tension
            for j in range(s + 1, z.spans[-1] + 1):
                t[j] = t[j - 1] + friction[j] * v_of(t[j - 1]) / drag_r2[j]
        return t

    master = line0.master_index
    if line0.transport is Transport.KINEMATIC:
        t = tensions_at(lambda t_up: speed)
        flow = None
    else:  # tensionctl.operating: the flow's fixed point q <- v_ref / λ_master(q), line by line in step
        def lam_master(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            t_q = tensions_at(lambda t_up: q * _stretch(unit, np.maximum(t_up, 0.0), EA))
            slack = ~np.all(t_q > 0, axis=0)
            lam = lam_w if master == 0 else _stretch(unit, np.where(slack, 1.0, t_q[master - 1]), EA)
            return lam, slack

        q = speed / lam_w
        settled = np.zeros(B, bool)
        for _ in range(_FLOW_STEPS):
            lam, slack = lam_master(q)
            fallback |= slack & ~settled
            q_new = speed / lam
            now = np.abs(q_new - q) <= _SETTLE * q_new
            q = np.where(settled, q, q_new)
            settled |= now
            if np.all(settled | fallback):
                break
        fallback |= ~settled
        flow = q
        t = tensions_at(lambda t_up: q * _stretch(unit, np.maximum(t_up, 0.0), EA))
    fallback |= ~np.all(t > 0, axis=0)
    t = np.where(fallback, 1.0, t)  # placeholders where the one-line path takes over
    lam = _stretch(unit, t, EA)
    v = np.repeat(speed[None, :], nr, axis=0) if flow is None else flow * np.concatenate((lam_w[None, :], lam))

    # ---- inputs that hold it (operating._compute), the state, the Jacobian and the step count
    R = radius
    J = inertia.copy()
    for i in (iu, ir):  # Eq. 3 from its one home, in Python floats as the one-line path evaluates it
        J[i] = np.array([_eq.roll_inertia(float(j), float(k), float(r), float(c))
                         for j, k, r, c in np.broadcast(inertia[i], k_rho, R[i], core[i])]).reshape(np.shape(J[i]))
    load = _load(v, t, R, J, friction, sign, c_h, k_rho, jdot)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(gain > 0, -load / (R * gain), 0.0)
    driven = list(line0.driven)
    layout = line0.layout
    x0 = np.empty((len(layout), B))
    names = [r.name for r in line0.rollers]
    spans = [s.name for s in line0.spans]
    for k, s in enumerate(layout.signals):
        if s.kind is SignalKind.SPEED:
            x0[k] = v[names.index(s.element)]
        elif s.kind is SignalKind.STRETCH:
            x0[k] = lam[spans.index(s.element)]
        else:
            x0[k] = R[names.index(s.element)]
    tau = np.zeros((nr, B))
    tau[driven] = gain[driven] * u[driven]
    roll_state = [layout.radius(line0.rollers[i].name) for i in (iu, ir)]
    jac = bulk_jacobians(v, lam, R, J, tau, friction, sign, length, c_h, k_rho, jdot, EA, stiffness, kind,
                         line0.transport, lam_w, roll_state)
    rate = np.abs(np.linalg.eigvals(np.moveaxis(jac, -1, 0))).max(axis=1)
    per_sample = sample_time * rate / 0.5
    steps = np.ceil(np.minimum(per_sample, 1e15))
    far = ~np.isfinite(rate) | ((samples - 1) * steps > max_steps)
    fallback |= far  # the one-line path says why (a limit error, a Jacobian that is not finite)
    substeps = np.where(fallback, 1, np.maximum(1, steps)).astype(np.int64)
    top = max([s.tension for s in line0.spans if s.tension is not None], default=1.0)
    stretch_limit = _stretch(unit, np.full(B, 100.0 * top), EA)
    return BulkPlans(radius, inertia, friction, gain, length, c_h, k_rho, stiffness, lam_w, x0, u[driven], rate,
                     substeps, stretch_limit, fallback)


def _load(v, t, R, J, friction, sign, c_h, k_rho, jdot) -> np.ndarray:
    """``J v̇ - τ R`` of every roller of every line (:meth:`tensionctl._physics.LineArrays.load`)."""
    from .. import equations as eq

    zero = np.zeros((1, v.shape[1]))
    t_pad = np.concatenate((zero, t, zero))
    winding = eq.winding_factor(J, R, k_rho, jdot)
    return eq.roller_load(v, t_pad[1:], t_pad[:-1], R, winding, friction, sign[:, None], c_h)


def bulk_jacobians(v, lam, R, J, tau, friction, sign, length, c_h, k_rho, jdot, EA, stiffness, kind, transport,
                   lam_w, roll_state) -> np.ndarray:
    """Every line's :meth:`~tensionctl.plant.NonlinearPlant.jacobian` at its state (an elastic
    web, fixed rollers), shape (n_states, n_states, B); the arguments per line on their last axis
    (``v``, ``R``, ``J``, ``tau``, ``friction`` (n_rollers, B), ``lam``, ``length`` (n_spans, B),
    ``c_h``, ``k_rho``, ``EA``, ``stiffness`` (the law's G A or E A), ``lam_w`` (B,)), ``sign``
    the rollers' roll signs, ``roll_state`` the unwind's and rewind's radius states."""
    from .. import equations as eq

    nr, B = v.shape
    ns = lam.shape[0]
    n = nr + ns + 2
    jac = np.zeros((n, n, B))
    iv, il = np.arange(nr), nr + np.arange(ns)
    on = lam >= 1.0
    if kind is MaterialKind.NEO_HOOKEAN:
        t = np.where(on, eq.neo_hookean_tension(lam, stiffness), 0.0)
        k = np.where(on, eq.neo_hookean_stiffness(lam, stiffness), 0.0)
    else:
        t = np.where(on, eq.hookean_tension(lam, EA), 0.0)
        k = np.where(on, np.broadcast_to(EA, lam.shape), 0.0)
    load = _load(v, t, R, J, friction, sign, c_h, k_rho, jdot)
    geom = eq.winding_factor(J, R, k_rho, jdot)
    jac[iv, iv] = (-friction + 2.0 * sign[:, None] * c_h * geom * v) / J
    jac[iv[:-1], il] = k * R[:-1] ** 2 / J[:-1]
    jac[iv[1:], il] += -k * R[1:] ** 2 / J[1:]
    zero = np.zeros((1, B))
    t_pad = np.concatenate((zero, t, zero))
    net = t_pad[1:] - t_pad[:-1]
    N = load + tau * R
    for i, col in ((0, roll_state[0]), (nr - 1, roll_state[1])):
        dJ = k_rho * _spow(R[i], 3)
        dgeom = eq.winding_factor_slope(J[i], dJ, R[i], k_rho, jdot)
        dN = sign[i] * c_h * dgeom * _spow(v[i], 2) + 2.0 * net[i] * R[i] + tau[i]
        jac[i, col] = dN / J[i] - N[i] * dJ / _spow(J[i], 2)
    L = length
    if transport is Transport.KINEMATIC:
        jac[il, il] = (v[1:] - v[:-1] + 0.0) / L
        jac[il, iv[1:]] = lam / L
        jac[il, iv[:-1]] = -lam / L
    else:
        lam_in = np.concatenate((lam_w[None, :], lam[:-1]))
        jac[il, il] = (v[1:] - 2.0 * v[:-1] * lam / lam_in + 0.0) / L
        jac[il[1:], il[:-1]] = (v[:-1] * lam**2 / (lam_in**2 * L))[1:]
        jac[il, iv[1:]] = lam / L
        jac[il, iv[:-1]] = -(lam**2) / (lam_in * L)
    r0, rn = roll_state
    jac[r0, 0] = -c_h / R[0]
    jac[r0, r0] = c_h * v[0] / _spow(R[0], 2)
    jac[rn, nr - 1] = c_h / R[nr - 1]
    jac[rn, rn] = -c_h * v[nr - 1] / _spow(R[nr - 1], 2)
    return jac
