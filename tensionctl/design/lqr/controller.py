"""LQR with integral action: decentralised (per zone, couplings ignored, then checked on the
whole interconnected line) or centralised (the whole line).

Per block (a zone, or the line): states ``x`` (its tensions and speeds; a zone with a carriage,
a dancer or an accumulator, also its position ``x_<c>`` and speed ``xdot_<c>``), integrals ``z``
of the tracking errors of the regulated outputs (:meth:`Line.zone_output`: the zone's load-cell
tension, or the position of the carriage a zone holds; the master's speed), inputs ``u``.  The
cost ``∫ x'Qx + z'Q_z z + u'Ru`` has Bryson weights: 1/(allowed deviation)² (a carriage's
position: ``position_deviation`` of its half-stroke; its speed: ``speed_deviation`` of the line
speed).  Continuous designs solve the CARE; sampled designs the DARE of the zero-order-hold model
with forward-Euler integrators.  The law is ``u = u_ff - K_x (x - x_ref) - K_z z``.

State references: a tension its zone's steady tension at the reference (a held zone keeps its
steady tensions: the load sets them); a speed the line-speed reference times its roller's
speed ratio; a held carriage's position its reference ``r_x_<c>``; a floating (spring-loaded)
carriage's position its steady ``(F0 - g Σ t_j)/k``, which moves with its zone's setpoint by
``δx = -g n δr_t / k`` (its ``n`` spans all shift with the setpoint); a carriage speed 0.

The states are the linear model's: on a damped web (``web.damping``) its tension states are the
elastic tensions t_e, while a load cell reads ``t_e + c λ̇/λ``.  The controller recovers the
state from its measurements through the model's (square, invertible) measurement map
``y - y_op = C_y (x - x_op)``: ``x - x_ref = C_y⁻¹ (y - y_op) - (x_ref - x_op)``, so the
measurement feedback is ``K C_y⁻¹`` (an elastic web has ``C_y = I`` and skips it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import control
import numpy as np
import scipy.linalg

from ... import signals as sig
from ..._kernel_types import LQRMemory, LQRParams, contiguous, ints, padded
from ...signals import SignalKind, signal
from ...line import Line
from ...linear import linearize
from ...linear.build import ModelCache
from ...linear.model import zoh
from ...operating import operating_point
from ..interconnect import LinePlant, close, fragile_inputs
from ..base import Controller, DesignError, check_material, designs, interpolate, numerics, schedule_radii, torque_limits
from .settings import LQRSettings, Structure

__all__ = ["LQRBlock", "LQRDesign", "LQRController", "design_lqr", "interconnected_check", "InterconnectedCheck",
           "measurement_map"]


@dataclass(frozen=True)
class LQRDesign:
    """One Riccati solve, kept so that its invariants can be checked.

    ``A``, ``B`` are the augmented (integrator) matrices the design used, ``P`` the Riccati
    solution, ``K`` the gain; ``discrete`` tells which Riccati equation holds.
    """

    block: str
    radius: float | None
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    K: np.ndarray
    discrete: bool

    def riccati_residual(self) -> float:
        """Norm of the Riccati equation's left-hand side, relative to ‖Q‖ + ‖A'P + PA‖."""
        A, B, Q, R, P = self.A, self.B, self.Q, self.R, self.P
        if self.discrete:
            G = R + B.T @ P @ B
            res = A.T @ P @ A - P - A.T @ P @ B @ np.linalg.solve(G, B.T @ P @ A) + Q
            scale = np.linalg.norm(A.T @ P @ A) + np.linalg.norm(P) + np.linalg.norm(Q)
        else:
            res = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q
            scale = 2 * np.linalg.norm(A.T @ P) + np.linalg.norm(Q)
        return float(np.linalg.norm(res) / scale)

    def closed_loop_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A - self.B @ self.K)


@dataclass(frozen=True)
class LQRBlock:
    """Gains of one block: a zone (decentralised) or the whole line (centralised).

    Attributes
    ----------
    name : str
    states : tuple of str
        Its states (``t_<span>``, ``v_<roller>``), the order of K's first columns.
    integrals : tuple of str
        The outputs whose tracking error is integrated, the order of K's last columns.
    inputs : tuple of str
        ``u_<roller>`` it drives, the order of K's rows.
    roll : str or None
        Roll whose radius schedules K (decentralised unwind / rewind zones).
    radii : ndarray
        Schedule radii, m.
    K : ndarray (n_radii, n_inputs, n_states + n_integrals)
    """

    name: str
    states: tuple[str, ...]
    integrals: tuple[str, ...]
    inputs: tuple[str, ...]
    roll: str | None
    radii: np.ndarray
    K: np.ndarray


def _deviation(line: Line, op, settings: LQRSettings) -> Callable[[str], float]:
    """Allowed deviation (Bryson) of a state by name: a tension ``tension_deviation`` of its
    zone's setpoint (a held zone, which has none: of the span's steady tension), a roller's or a
    carriage's speed ``speed_deviation`` of the line speed, a carriage's position
    ``position_deviation`` of its half-stroke."""
    span_scale = {}
    for z in line.zones:
        for j in z.spans:
            span = line.spans[j].name
            span_scale[span] = (line.spans[z.setpoint_span].tension if z.setpoint_span is not None
                                else op.tension[span])
    half_stroke = {c.name: 0.5 * (c.stroke[1] - c.stroke[0]) for c in line.carriages}

    def dev(name: str) -> float:
        s = sig.signal(name)
        if s.kind is SignalKind.TENSION:
            return settings.tension_deviation * span_scale[s.element]
        if s.kind is SignalKind.POSITION:
            return settings.position_deviation * half_stroke[s.element]
        return settings.speed_deviation * line.speed  # v_<roller>, xdot_<carriage>

    return dev


def _weights(line: Line, states, integrals, op, settings: LQRSettings, limits: np.ndarray) -> tuple:
    """Bryson's ``Q`` (states, then integrals: the integrated output's deviation times
    ``integral_time``) and ``R``."""
    dev = _deviation(line, op, settings)
    d = [dev(s) for s in states] + [dev(n) * settings.integral_time for n in integrals]
    Q = np.diag(1.0 / np.square(d))
    R = np.diag(1.0 / np.square(settings.input_fraction * limits))
    return Q, R


def _regulated(line: Line) -> tuple[str, ...]:
    """What the integrals track, one per zone in zone order: :meth:`Line.zone_output` (a tension,
    or a held carriage's position), the master's speed for the master zone."""
    return tuple(line.zone_output(z).name if line.zone_output(z) is not None else sig.speed(line.master)
                 for z in line.zones)


def _solve(A, B, Q, R, discrete: bool, what: str):
    try:
        if discrete:
            P = scipy.linalg.solve_discrete_are(A, B, Q, R)
            K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        else:
            P = scipy.linalg.solve_continuous_are(A, B, Q, R)
            K = np.linalg.solve(R, B.T @ P)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"{what}: the Riccati equation has no stabilising solution ({exc})") from None
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(K))):
        raise DesignError(f"{what}: the Riccati solution is not finite (the model or the weights are too "
                          "ill-conditioned)")
    return P, K


GUARD_STEPS = 8
"""At most this many ×4 raises of a fragile input's weight (:attr:`LQRSettings.guard_margins`)."""


def _guarded(A, B, Q, R, Ts, what: str, guard: bool):
    """:func:`_solve`, then for a sampled design with ``guard`` the weight of every input whose
    loop fails :data:`~tensionctl.design.interconnect.GUARD_GAINS` raised ×4 and solved again, up
    to :data:`GUARD_STEPS` times; returns ``(P, K, R)`` (R as used).  A loop still fragile after
    that is returned as it is (``tensionctl check`` judges it)."""
    P, K = _solve(A, B, Q, R, bool(Ts), what)
    if not (guard and Ts):
        return P, K, R
    for _ in range(GUARD_STEPS):
        bad = fragile_inputs(A, B, K, True)
        if not bad:
            break
        R = R.copy()
        R[bad, bad] *= 4.0
        P, K = _solve(A, B, Q, R, True, what)
    return P, K, R


def _augment(A, B, Ci, Ts):
    n, ni, m = A.shape[0], Ci.shape[0], B.shape[1]
    if Ts:
        Ad, Bd = zoh(A, B, Ts)
        Aa = np.block([[Ad, np.zeros((n, ni))], [Ts * Ci, np.eye(ni)]])
        Ba = np.vstack([Bd, np.zeros((ni, m))])
    else:
        Aa = np.block([[A, np.zeros((n, ni))], [Ci, np.zeros((ni, ni))]])
        Ba = np.vstack([B, np.zeros((ni, m))])
    return Aa, Ba


@dataclass(frozen=True)
class InterconnectedCheck:
    """The designed gains on the whole line with its couplings (linear model).

    Attributes
    ----------
    stable : bool
    abscissa_blocks : float
        Worst closed-loop spectral abscissa (1/s) of the blocks alone (for discrete designs the
        equivalent ``ln|z|/Ts``).
    abscissa_line : float
        Spectral abscissa of the interconnected closed loop, same units.
    """

    stable: bool
    abscissa_blocks: float
    abscissa_line: float

    @property
    def couplings_benign(self) -> bool:
        """Stable, and the slowest mode no more than halved in decay rate by the couplings."""
        return self.stable and self.abscissa_line <= 0.5 * self.abscissa_blocks


@designs
def design_lqr(settings: LQRSettings, line: Line) -> "LQRController":
    """Design the LQR (decentralised or centralised) for ``line``."""
    material = check_material(line, settings.material)
    Ts = settings.sample_time
    op = operating_point(line, material)
    # the motors, then the actuated carriages' force inputs (Bryson on the force limit)
    limits = dict(zip(line.input_names, torque_limits(line, op, settings.torque_limits)))
    regulated = _regulated(line)
    blocks, designs = [], []
    models = ModelCache(line, material)
    master = sig.speed(line.master)
    if settings.structure is Structure.CENTRALISED:
        with numerics("centralised LQR: linear model of the line"):
            model = linearize(line, "exact", material=material)
            A = np.asarray(np.linalg.solve(np.diag(model.M), model.C_full.toarray()))
            B = model.B_u.toarray() / model.M[:, None]
            # the zones' regulated outputs (tensions, held positions), then the master's speed
            integrals = tuple(n for n in regulated if n != master) + (master,)
            Ci = np.zeros((len(integrals), model.n_states))
            for k, name in enumerate(integrals):
                Ci[k, model.states.index(name)] = 1.0
            Aa, Ba = _augment(A, B, Ci, Ts)
            Q, R = _weights(line, model.states, integrals, op, settings, np.array([limits[u] for u in model.inputs]))
        with numerics("centralised LQR"):
            P, K, R = _guarded(Aa, Ba, Q, R, Ts, "centralised LQR", settings.guard_margins)
        designs.append(LQRDesign("line", None, Aa, Ba, Q, R, P, K, bool(Ts)))
        blocks.append(LQRBlock("line", model.states, integrals, model.inputs, None,
                               np.array([0.0]), K[None, :, :]))
    else:
        for zi, z in enumerate(line.zones):
            roller = line.rollers[z.roller]
            roll = roller.name if roller.is_roll else None
            radii = schedule_radii(line, z.roller, settings.schedule_points) if roll else np.array([roller.radius])
            Ks = []
            for R_ in radii:
                where = f"zone {z.name!r} at R = {R_:.4g} m"
                with numerics(where):
                    model = models.get({roll: float(R_)} if roll else None)
                    blk = model.zones[z.name]
                    A = np.linalg.solve(blk.M, blk.C)
                    B = np.linalg.solve(blk.M, blk.B)
                    integ = (regulated[zi],)
                    Ci = np.zeros((1, len(blk.states)))
                    Ci[0, blk.states.index(integ[0])] = 1.0
                    Aa, Ba = _augment(A, B, Ci, Ts)
                    Q, R = _weights(line, blk.states, integ, op, settings, np.array([limits[u] for u in blk.inputs]))
                    P, K, R = _guarded(Aa, Ba, Q, R, Ts, where, settings.guard_margins)
                designs.append(LQRDesign(z.name, float(R_) if roll else None, Aa, Ba, Q, R, P, K, bool(Ts)))
                Ks.append(K)
            blocks.append(LQRBlock(z.name, blk.states, integ, blk.inputs, roll, np.asarray(radii, float), np.array(Ks)))
    return LQRController(settings, line, material, tuple(blocks), tuple(designs))


def measurement_map(line: Line, material, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray] | None:
    """``(C_y⁻¹, x_op)`` of a full-state controller measuring ``names`` (every state of the
    line's exact linear model, in model order) on a damped web; None on an elastic one, whose
    measurements are the states (``C_y = I``).

    ``C_y`` (:meth:`LinearModel.measurement_matrix`) does not depend on the roll radii (the
    steady speeds and stretches do not), so one map serves every schedule point.

    Raises
    ------
    DesignError
        If the measured tensions do not determine the states (``C_y`` singular or nearly so: on
        a mass-balance span whose ``c v / (L dt/dλ)`` is close to 1 the damping cancels the
        stretch's own effect on the reading).
    """
    if line.web.damping == 0.0:
        return None
    model = linearize(line, "exact", material=material)
    if tuple(model.states) != tuple(names):
        raise DesignError("measurement map: the controller's states are not the model's")  # pragma: no cover
    Cy = model.measurement_matrix(names)
    if not np.linalg.cond(Cy) < 1e10:
        raise DesignError(f"the measured tensions of the damped web (damping {line.web.damping:g} N s) do not "
                          "determine the elastic tensions (the measurement map is singular); a full-state design "
                          "cannot run on load cells here", "controllers")
    x_op = np.array([model.x_op[n] for n in names])
    return np.linalg.inv(Cy), x_op


class LQRController(Controller):
    """State-feedback LQR with integral action, feed-forward, anti-windup and radius schedules.

    Measurements: every state of the linear model (all span tensions, all roller speeds; a
    full-state design assumes them measured or estimated) and the roll radii.  On a damped web
    the measured tensions are the load cells' ``t_e + c λ̇/λ``; the step maps them to the
    model's states by ``C_y⁻¹`` (module docstring).
    """

    def __init__(self, settings: LQRSettings, line: Line, material, blocks: tuple[LQRBlock, ...],
                 designs: tuple[LQRDesign, ...]) -> None:
        super().__init__(settings, line, material)
        self.blocks = blocks
        self.designs = designs
        self.structure = settings.structure
        self._layout = linearize_layout(line)
        names = self._layout
        self._state_index = {n: i for i, n in enumerate(names)}
        roll_names = (line.unwind.name, line.rewind.name)
        self._roll_col = [None if b.roll is None else roll_names.index(b.roll) for b in blocks]
        self._x_rows = [np.array([self._state_index[s] for s in b.states], int) for b in blocks]
        self._u_rows = [np.array([self.input_names.index(u) for u in b.inputs], int) for b in blocks]
        self._integrals = [name for b in blocks for name in b.integrals]
        self._int_rows = np.array([self._state_index[n] for n in self._integrals], int)
        mapped = measurement_map(line, material, self._layout)
        self._meas_map, self._x_op = (None, None) if mapped is None else mapped
        self._pos_ref, self._pos_base, self._pos_coef = self._position_references()
        self._reset_state()

    def _position_references(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The carriage states' references, affine in one reference each: ``x_ref[i] = base[i] +
        coef[i] r[ref[i]]`` for ``x_<c>`` (a held carriage: its ``r_x_<c>``, base 0, coef 1; a
        floating one: ``(F0 - g Σ t_j)/k`` at its zone's tension reference, base ``x_op + g n t_sp
        / k``, coef ``-g n / k``, with ``n`` its spans and ``t_sp`` the zone's steady setpoint);
        ``ref`` -1 elsewhere (``xdot_<c>``: 0; tensions and speeds: the feed-forward's)."""
        line = self.line
        ref_at = {name: k for k, name in enumerate(self.reference_names)}
        zone_of_carriage = {z.carriage: z for z in line.zones if z.carriage is not None}
        n = len(self._layout)
        ref, base, coef = np.full(n, -1, np.int64), np.zeros(n), np.zeros(n)
        for i, name in enumerate(self._layout):
            s = sig.signal(name)
            if s.kind is not SignalKind.POSITION:
                continue
            k = next(k for k, c in enumerate(line.carriages) if c.name == s.element)
            c, z = line.carriages[k], zone_of_carriage[k]
            if c.position_controlled:
                ref[i], coef[i] = ref_at[sig.position_reference(c.name)], 1.0
            else:
                sp = line.spans[z.setpoint_span]
                slope = c.geometry * len(c.spans) / c.stiffness
                ref[i], coef[i] = ref_at[sig.tension_reference(sp.name)], -slope
                base[i] = self.op.position[c.name] + slope * self.op.tension[sp.name]
        return ref, base, coef

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self._layout + (sig.radius(self.line.unwind.name), sig.radius(self.line.rewind.name))

    def _reset_state(self) -> None:
        self._z = np.zeros(len(getattr(self, "_integrals", ())))

    def gain_at(self, block: int, R0: float, Rn: float) -> np.ndarray:
        b = self.blocks[block]
        col = self._roll_col[block]
        if col is None:
            return b.K[0]
        return interpolate(b.radii, b.K, (R0, Rn)[col])

    def _references(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State reference (all states) and integral references from the reference vector."""
        r_t, v_line = r[:-1], r[-1]
        t_ref = self.ff.tensions(r_t)
        v_ref = self.ff.speed_ratio * v_line
        x_ref = np.empty(len(self._layout))
        for i, name in enumerate(self._layout):
            s = sig.signal(name)
            if s.kind is SignalKind.TENSION:
                x_ref[i] = t_ref[self.line.span_index(s.element)]
            elif s.kind is SignalKind.SPEED:
                x_ref[i] = v_ref[self.line.roller_index(s.element)]
            elif s.kind is SignalKind.POSITION:
                x_ref[i] = self._pos_base[i] + self._pos_coef[i] * r[self._pos_ref[i]]
            else:  # a carriage's speed: at rest
                x_ref[i] = 0.0
        return x_ref, np.array([x_ref[self._state_index[n]] for n in self._integrals])

    # ------------------------------------------------------ compiled step
    def kernel_arrays(self, dt: float | None = None) -> tuple[LQRParams, LQRMemory]:
        """This controller's constants and memory for the compiled step (:func:`tensionctl._kernels.lqr_step`;
        ``dt`` unused: the kernel takes the time step at each call)."""
        line, blocks = self.line, self.blocks
        sigs = [signal(n) for n in self._layout]
        # kinds: 0 tension of span elem, 1 speed of roller elem, 2 carriage position
        # (xbase + xcoef r[elem]), 3 carriage speed (reference 0)
        codes = {SignalKind.TENSION: 0, SignalKind.SPEED: 1, SignalKind.POSITION: 2, SignalKind.CARRIAGE_SPEED: 3}
        kind = ints([codes[s.kind] for s in sigs])
        elem = ints([line.span_index(s.element) if s.kind is SignalKind.TENSION else
                     line.roller_index(s.element) if s.kind is SignalKind.SPEED else
                     self._pos_ref[i] if s.kind is SignalKind.POSITION else 0 for i, s in enumerate(sigs)])
        int_state = ints([self._state_index[n] for n in self._integrals])
        nb = len(blocks)
        bns, bni, bnu = (ints([len(getattr(b, f)) for b in blocks]) for f in ("states", "integrals", "inputs"))
        width = max(len(b.radii) for b in blocks)
        mx, mu = int(bns.max()), int(bnu.max())
        mc = int((bns + bni).max())
        xrows, urows = np.zeros((nb, mx), np.int64), np.zeros((nb, mu), np.int64)
        K = np.zeros((nb, width, mu, mc))
        for b, blk in enumerate(blocks):
            xrows[b, : bns[b]] = self._x_rows[b]
            urows[b, : bnu[b]] = self._u_rows[b]
            n = len(blk.radii)
            K[b, :n, : bnu[b], : bns[b] + bni[b]] = blk.K
            K[b, n:] = K[b, n - 1]
        zoff = ints(np.concatenate(([0], np.cumsum(bni)[:-1])))
        # a damped web's measurement map C_y⁻¹ (LQRController._meas_map) in CSR form; empty: none
        if self._meas_map is None:
            mptr, mcol, mval, xop = ints([]), ints([]), np.zeros(0), np.zeros(0)
        else:
            Mm = np.asarray(self._meas_map, float)
            nz = Mm != 0.0
            mptr = ints(np.concatenate(([0], np.cumsum(nz.sum(axis=1)))))
            mcol = ints(np.nonzero(nz)[1])
            mval = Mm[nz]
            xop = np.asarray(self._x_op, float)
        params = LQRParams(kind=kind, elem=elem, int_state=int_state, bns=bns, bni=bni, bnu=bnu, xrows=xrows,
                           urows=urows, zoff=zoff, col=ints([-1 if c is None else c for c in self._roll_col]),
                           npts=ints([len(b.radii) for b in blocks]),
                           radii=padded([np.asarray(b.radii, float) for b in blocks], width), K=K,
                           limits=np.asarray(self.limits, float), mptr=mptr, mcol=mcol, mval=mval, xop=xop,
                           xbase=np.asarray(self._pos_base, float), xcoef=np.asarray(self._pos_coef, float))
        state = LQRMemory(z=self._z.copy(), mem=np.array([math.nan if self._last_v_ref is None else self._last_v_ref]),
                          x_ref=np.zeros(len(kind)), e_int=np.zeros(len(int_state)),
                          push=np.zeros(len(self.input_names)), t_work=np.zeros(line.n_spans), dev=np.zeros(len(kind)))
        return contiguous(params), contiguous(state)

    def restore_kernel_memory(self, S: LQRMemory) -> np.ndarray:
        """Take the memory the compiled step left in ``S``; returns its ``mem`` array."""
        self._z = S.z.copy()
        return S.mem

    def step(self, measurements, references, dt: float | None = None) -> np.ndarray:
        dt = self._dt(dt)
        y = self._vector(measurements, self.measurement_names)
        r = self._vector(references, self.reference_names)
        x, (R0, Rn) = y[:-2], y[-2:]
        x_ref, z_ref = self._references(r)
        accel = self._acceleration(r[-1], dt)
        u_ff = self.ff(r[:-1], r[-1], accel, R0, Rn) if self.settings.feedforward else self.u0
        u = u_ff.copy()
        if self._meas_map is None:
            dev = x - x_ref
        else:  # a damped web: the state from the load cells' t_e + c λ̇/λ
            dev = self._meas_map @ (x - self._x_op) + (self._x_op - x_ref)
        e_int = dev[self._int_rows]
        zi = 0
        dz_effect = np.zeros((len(self.input_names), len(self._z)))
        for k, b in enumerate(self.blocks):
            K = self.gain_at(k, R0, Rn)
            ns, ni = len(b.states), len(b.integrals)
            xs = dev[self._x_rows[k]]
            u[self._u_rows[k]] -= K[:, :ns] @ xs + K[:, ns:] @ self._z[zi : zi + ni]
            dz_effect[np.ix_(self._u_rows[k], np.arange(zi, zi + ni))] = -K[:, ns:]
            zi += ni
        u_sat, hit = self._saturate(u)
        # anti-windup: hold an integral whose growth would push a saturated input further
        push = np.sign(u - u_sat)
        dz = dt * e_int
        worsen = np.any(hit[:, None] & (np.sign(dz_effect * dz[None, :]) == push[:, None]) & (dz_effect != 0), axis=0)
        self._z += np.where(worsen, 0.0, dz)
        return u_sat

    def as_statespace(self, discrete: bool | None = None,
                      radii: tuple[float, float] | None = None) -> control.StateSpace:
        discrete = self.sample_time is not None if discrete is None else discrete
        if discrete and self.sample_time is None:
            raise ValueError(f"controller {self.name!r} is continuous; give discrete=False")
        R0, Rn = (self.line.unwind.radius, self.line.rewind.radius) if radii is None else radii
        nx, nz, nu = len(self._layout), len(self._z), len(self.input_names)
        nr = len(self.reference_names)
        G = self._reference_map(nx, nr)
        Kx = np.zeros((nu, nx))
        Kz = np.zeros((nu, nz))
        zi = 0
        for k, b in enumerate(self.blocks):
            K = self.gain_at(k, R0, Rn)
            ns, ni = len(b.states), len(b.integrals)
            Kx[np.ix_(self._u_rows[k], self._x_rows[k])] = K[:, :ns]
            Kz[np.ix_(self._u_rows[k], np.arange(zi, zi + ni))] = K[:, ns:]
            zi += ni
        Ci = np.zeros((nz, nx))
        for k, name in enumerate(self._integrals):
            Ci[k, self._state_index[name]] = 1.0
        A = np.zeros((nz, nz))
        My = np.eye(nx) if self._meas_map is None else self._meas_map  # state deviation = My (y - y_op)
        B = np.hstack([Ci @ My, -Ci @ G])
        C = -Kz
        D = np.hstack([-Kx @ My, Kx @ G])
        names = dict(
            states=[f"Z_{n}" for n in self._integrals],
            inputs=list(self._layout) + list(self.reference_names),
            outputs=list(self.input_names),
            name=self.name,
        )
        if discrete:
            T = self.sample_time
            return control.ss(np.eye(nz), T * B, C, D, T, **names)
        return control.ss(A, B, C, D, **names)


    def _reference_map(self, nx: int, nr: int) -> np.ndarray:
        """``G`` (nx, nr): ``δx_ref = G δr``; a tension follows its zone's setpoint reference (a
        held zone's: none), a speed the line-speed reference times its roller's speed ratio, a
        carriage's position as :meth:`_position_references` says, its speed none (lookups by
        dict: the name searches were O(n²) on long lines)."""
        line = self.line
        span_at = {s.name: j for j, s in enumerate(line.spans)}
        roller_at = {r.name: i for i, r in enumerate(line.rollers)}
        ref_at = {name: k for k, name in enumerate(self.reference_names)}
        # a held zone's tensions follow no reference (its load sets them)
        setpoint_ref = {j: ref_at[sig.tension_reference(line.spans[z.setpoint_span].name)]
                        for z in line.zones if z.setpoint_span is not None for j in z.spans}
        G = np.zeros((nx, nr))
        for i, name in enumerate(self._layout):
            s = sig.signal(name)
            if s.kind is SignalKind.TENSION:
                if span_at[s.element] in setpoint_ref:
                    G[i, setpoint_ref[span_at[s.element]]] = 1.0
            elif s.kind is SignalKind.SPEED:
                G[i, -1] = self.ff.speed_ratio[roller_at[s.element]]
            elif s.kind is SignalKind.POSITION:
                G[i, self._pos_ref[i]] = self._pos_coef[i]
        return G


def linearize_layout(line: Line) -> tuple[str, ...]:
    """State names of the line's linear model, in model order."""
    from ...linear.build import StateLayout

    return StateLayout.of(line).names


def interconnected_check(controller: LQRController, plant_material=None) -> InterconnectedCheck:
    """Close the designed LQR around the whole line's linear model (couplings included)."""
    line = controller.line
    plant = LinePlant.of(line, plant_material or controller.material, controller.sample_time)
    line_abs = close(plant, controller.as_statespace()).abscissa
    current = linearize(line, "exact", material=controller.material)
    block_abs = max(_block_abscissa(controller, k, current) for k in range(len(controller.blocks)))
    return InterconnectedCheck(bool(line_abs < 0), block_abs, line_abs)


def _block_abscissa(controller: LQRController, k: int, model) -> float:
    """Closed-loop spectral abscissa of block ``k`` alone at the line's current radii."""
    line, b, Ts = controller.line, controller.blocks[k], controller.sample_time
    rows = [model.states.index(s) for s in b.states]
    cols = [model.inputs.index(u) for u in b.inputs]
    A = (model.C_full.toarray() / model.M[:, None])[np.ix_(rows, rows)]
    B = (model.B_u.toarray() / model.M[:, None])[np.ix_(rows, cols)]
    Ci = np.zeros((len(b.integrals), len(rows)))
    for i, name in enumerate(b.integrals):
        Ci[i, b.states.index(name)] = 1.0
    Aa, Ba = _augment(A, B, Ci, Ts)
    K = controller.gain_at(k, line.unwind.radius, line.rewind.radius)
    ev = np.linalg.eigvals(Aa - Ba @ K)
    return float(np.log(np.abs(ev).max()) / Ts) if Ts else float(ev.real.max())
