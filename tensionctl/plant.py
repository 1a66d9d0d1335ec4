"""The full nonlinear plant of a line in physical units.

State (in this order)::

    x = [v_<roller> for every roller,        m/s   roller surface speeds
         lambda_<span> for every span,       -     span stretches (paper Eq. 10)
         R_<unwind>, R_<rewind>,             m     roll radii
         x_<carriage> for every carriage,    m     carriage positions (0 at the file's span lengths)
         xdot_<carriage> for every carriage] m/s   carriage speeds

Inputs ``u_<roller>`` for every driven roller (unwind and rewind included): the motor input,
torque = torque_gain × u; then ``u_<carriage>`` for every actuated carriage (an active dancer):
its actuator's force ``force_gain × u`` adds to the preload (:attr:`Line.input_names`).
Optional torque disturbances ``d_<roller>`` (N m) act on every roller.

Equations: roller speeds (paper Eqs. 1, 3, 4; see :mod:`tensionctl._physics`), roll radii
(Eqs. 2, 5) and the stretch of each span:

* kinematic (paper Eq. 12, fixed rollers): ``λ̇_j = λ_j (v_{j+1} - v_j) / L_j``;
* mass balance: ``λ̇_j = (λ_j / L_j)(v_{j+1} - v_j λ_j / λ_{j-1})``, with the stretch of the
  wound-in tension entering the first span.

On a carriage (a dancer, an accumulator: :mod:`tensionctl.carriage`) a span is ``L_j + g x``
long and its stretch rate gains the moving-roller term ``λ_j g ẋ / L_j(t)`` (Eq. 12's
``ℓ̇_p``; the mass balance ``d/dt(L/λ) = v_in/λ_in - v_out/λ`` gives the same); the carriage
obeys ``m ẍ = F - g Σ t_j - c ẋ - k x`` with ``F = F0 + η u_<carriage>`` (``η u`` only on an
actuated carriage).

Tension follows from stretch by the material law, so a slack span (λ < 1, zero tension)
needs no special treatment.  A viscoelastic web (line key ``web.damping``, c in N s; a
Kelvin-Voigt element) adds ``c λ̇_j/λ_j`` from the span's transport equation:
``t_j = max(0, law(λ_j) + c λ̇_j/λ_j)`` on a stretched span, 0 on a slack one (a web cannot
push).  That total tension drives the rollers and is what :meth:`NonlinearPlant.tensions`
returns (the load cells' reading); it depends on the speeds as well as the stretches.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import eccentric as _ecc
from . import equations as eq
from ._kernel_types import PlantArrays, contiguous
from .eccentric import EccentricRoll
from ._physics import LineArrays, damped_tension, damped_tension_partials, stretch_rate_ratio
from . import signals as sig
from .line import Line, Transport
from .materials import MaterialKind, MaterialLaw
from .operating import OperatingPoint, operating_point
from .signals import SignalKind

__all__ = ["NonlinearPlant"]

Array = NDArray[np.float64]


class NonlinearPlant:
    """Nonlinear model of a line: ``ẋ = f(t, x, u, d)``.

    Parameters
    ----------
    line : Line
    material : MaterialKind or str, optional
        Tension-stretch law of the plant; default the line's.
    transport : Transport or str, optional
        Span model; default the line's.
    eccentric : EccentricRoll, optional
        An out-of-round roll (:mod:`tensionctl.eccentric`, set by a run's scenario): the plant
        gets its angle ``theta_<roll>`` as one more state, last, and the spans see the web's
        speed at ``R + e sin(θ + φ)``; default none.

    Attributes
    ----------
    state_names, input_names, disturbance_names : tuple of str
        Signal names (see module docstring).
    x0 : ndarray (n_states,)
        State at the operating point (current roll radii).
    u0 : ndarray (n_inputs,)
        Inputs that hold it (radius rates aside).
    operating_point : OperatingPoint
    law : MaterialLaw
    transport : Transport
    """

    def __init__(
        self,
        line: Line,
        material: MaterialKind | str | None = None,
        transport: Transport | str | None = None,
        eccentric: EccentricRoll | None = None,
    ) -> None:
        self.line = line
        self.law: MaterialLaw = line.web.law(material)
        self.transport = line.transport if transport is None else Transport(transport)
        self._arr = LineArrays.from_line(line)
        n_r, n_s = line.n_rollers, line.n_spans
        self.n_rollers, self.n_spans = n_r, n_s
        self.eccentric = eccentric
        # an eccentric roll: the round line's states, then its angle; the round plant gives the rest
        self.layout = line.layout if eccentric is None else eccentric.layout(line.layout)
        self._round = None if eccentric is None else NonlinearPlant(line, material, transport)
        self.n_states = len(self.layout)
        self._v = self.layout.block(SignalKind.SPEED)
        self._lam = self.layout.block(SignalKind.STRETCH)
        self._iR = (self.layout.radius(line.unwind.name), self.layout.radius(line.rewind.name))
        self._ix = self.layout.block(SignalKind.POSITION)
        self._ixd = self.layout.block(SignalKind.CARRIAGE_SPEED)
        self._driven = np.array(line.driven, dtype=int)
        self._lam_wound = float(self.law.stretch(line.wound_tension))

        self.state_names: tuple[str, ...] = self.layout.names
        self.input_names: tuple[str, ...] = line.input_names
        self._actuated = np.array(line.actuated, dtype=int)
        self.disturbance_names: tuple[str, ...] = tuple(sig.disturbance(r.name) for r in line.rollers)

        self.operating_point: OperatingPoint = operating_point(line, self.law.kind, self.transport)
        op = self.operating_point
        steady = {SignalKind.SPEED: op.speed, SignalKind.STRETCH: op.stretch,
                  SignalKind.RADIUS: {r.name: r.radius for r in line.rolls}, SignalKind.POSITION: op.position,
                  SignalKind.CARRIAGE_SPEED: {c.name: 0.0 for c in line.carriages},
                  SignalKind.ANGLE: {} if eccentric is None else {eccentric.roller: 0.0}}
        self.x0: Array = np.array([steady[s.kind][s.element] for s in self.layout.signals], float)
        # an actuated carriage's steady input is 0: its preload carries the spans' steady tensions
        self.u0: Array = np.array([op.torque[line.rollers[i].name] for i in line.driven]
                                  + [0.0] * len(line.actuated), float)

    # ------------------------------------------------------------ helpers
    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    def state_index(self, name: str) -> int:
        """Position of the state called ``name`` in ``x``."""
        return self.layout.index(name)

    def input_index(self, name: str) -> int:
        """Position of the input called ``name`` in ``u``."""
        return self.input_names.index(name)

    @property
    def damping(self) -> float:
        """Kelvin-Voigt damping c of the web, N s (0: elastic)."""
        return self._arr.damping

    def tensions(self, x: ArrayLike) -> Array:
        """Span tensions at state ``x``, N, in span order: what acts on the rollers and what a
        load cell measures.

        ``law(λ)``, plus on a damped web ``c λ̇/λ`` from the span's transport equation (it needs
        the speeds, which ``x`` holds), clipped at 0 (a web cannot push); 0 on a slack span.

        Parameters
        ----------
        x : array_like (..., n_states)
            One state, or states along the last axis (a trajectory of shape (n_samples, n_states)).

        Returns
        -------
        ndarray (..., n_spans)
        """
        x = np.asarray(x, float)
        lam = x[..., self._lam]
        return self._span_tensions(x[..., self._v], lam, *self._moving(x))

    def elastic_tensions(self, x: ArrayLike) -> Array:
        """``law(λ)`` of every span at state(s) ``x`` (last axis), N: the tensions without the
        damping term (the linear model's tension states)."""
        x = np.asarray(x, float)
        return np.asarray(self.law.tension(x[..., self._lam]), float)

    def stretch_rates(self, x: ArrayLike) -> Array:
        """``λ̇/λ`` of every span at state(s) ``x`` (last axis), 1/s, from the span model."""
        x = np.asarray(x, float)
        if self.eccentric is not None:  # the spans see the web's speed at the eccentric roll
            return np.apply_along_axis(lambda z: self._round.stretch_rates(_ecc.web_state(self, z)), -1, x)
        lam = x[..., self._lam]
        return stretch_rate_ratio(x[..., self._v], lam, *self._moving_in(x, lam))

    def _moving(self, x: Array) -> tuple[Array, tuple[Array, Array] | None]:
        """``(L, moving)``: the spans' lengths now and, with carriages, ``(g, ẋ)`` per span
        (:func:`~tensionctl._physics.stretch_rate_ratio`); ``(L, None)`` on a line without."""
        a = self._arr
        if not a.n_carriages:
            return a.length, None
        return a.span_lengths(x[..., self._ix]), (a.span_geometry, a.span_speeds(x[..., self._ixd]))

    def _moving_in(self, x: Array, lam: Array) -> tuple:
        L, moving = self._moving(x)
        return L, self._lam_in_of(lam), moving

    def _lam_in_of(self, lam: Array) -> Array | None:
        """Stretch of the web entering each span (mass balance), None for kinematic transport."""
        if self.transport is Transport.KINEMATIC:
            return None
        if lam.ndim == 1:
            return self._lam_in(lam)
        return np.concatenate((np.full(lam.shape[:-1] + (1,), self._lam_wound), lam[..., :-1]), axis=-1)

    def _span_tensions(self, v: Array, lam: Array, length: Array, moving: tuple[Array, Array] | None) -> Array:
        elastic = np.asarray(self.law.tension(lam), float)
        c = self._arr.damping
        if c == 0.0:
            return elastic
        return damped_tension(elastic, lam, stretch_rate_ratio(v, lam, length, self._lam_in_of(lam), moving), c)

    def tension_jacobian(self, x: ArrayLike) -> Array:
        """``∂t/∂x`` of the span tensions :meth:`tensions`, shape (n_spans, n_states), N per
        unit of each state: ``dt/dλ`` on the own stretch, and on a damped web the ``c λ̇/λ``
        terms on both rollers' speeds (and, mass balance, the upstream span's stretch); zero
        rows where a span is slack or its tension clipped at 0."""
        v, lam, _ = self.split(x)
        n_s, n_r = self.n_spans, self.n_rollers
        D = np.zeros((n_s, self.n_states))
        js = np.arange(n_s)
        k = np.asarray(self.law.stiffness(lam), float)
        if self._arr.damping == 0.0:
            D[js, n_r + js] = k
            return D
        L, lam_in, moving = self._moving_in(np.asarray(x, float), lam)
        p = damped_tension_partials(np.asarray(self.law.tension(lam), float), k, v, lam, L, lam_in,
                                    self._arr.damping, moving)
        D[js, n_r + js] = p["lam"]
        D[js[1:], n_r + js[1:] - 1] = p["lam_in"][1:]
        D[js, js] = p["v_up"]
        D[js, js + 1] = p["v_down"]
        if moving is not None:
            on = np.flatnonzero(self._arr.span_carriage >= 0)
            car = self._arr.span_carriage[on]
            D[on, self._ix.start + car] = p["x"][on]
            D[on, self._ixd.start + car] = p["xdot"][on]
        return D

    def split(self, x: ArrayLike) -> tuple[Array, Array, Array]:
        """``(v, λ, R_all)``: speeds, stretches and all roller radii at state ``x``."""
        x = np.asarray(x, float)
        return x[self._v], x[self._lam], self._arr.radii(x[self._iR[0]], x[self._iR[1]])

    def _torque(self, u: ArrayLike, d: ArrayLike | None) -> Array:
        tau = np.zeros(self.n_rollers)
        tau[self._driven] = self._arr.gain[self._driven] * np.asarray(u, float)[: len(self._driven)]
        if d is not None:
            tau += np.asarray(d, float)
        return tau

    def actuator_forces(self, u: ArrayLike) -> Array:
        """The actuators' forces ``η u_<carriage>`` of every carriage, N, shape (n_carriages,)
        (0 on a passive one); ``u`` all the inputs, in :attr:`input_names` order."""
        a = self._arr
        F = np.zeros(a.n_carriages)
        if len(self._actuated):
            F[self._actuated] = a.car_gain[self._actuated] * np.asarray(u, float)[len(self._driven):]
        return F

    def forces(self, u: ArrayLike) -> Array:
        """The load ``F = F0 + η u_<carriage>`` of every carriage, N, shape (n_carriages,)
        (``F0`` alone on a passive one); ``u`` all the inputs, in :attr:`input_names` order."""
        return self._arr.car_preload + self.actuator_forces(u)

    def kernel_loads(self, u: ArrayLike, d: ArrayLike | None = None) -> Array:
        """What the compiled right-hand side takes for inputs ``u`` and torque disturbances ``d``
        (:func:`tensionctl._kernels.rhs_into`'s ``tau``): every roller's torque (N m), then
        every carriage's actuator force ``η u`` (N; 0 on a passive one), shape
        (n_rollers + n_carriages,)."""
        return np.concatenate((self._torque(u, d), self.actuator_forces(u)))

    def _lam_in(self, lam: Array) -> Array:
        return np.concatenate(([self._lam_wound], lam[:-1]))

    # --------------------------------------------------------------- model
    def rhs(self, t: float, x: ArrayLike, u: ArrayLike, d: ArrayLike | None = None) -> Array:
        """State derivative ``ẋ`` (paper Eqs. 1-5 and 12, or the mass balance).

        Parameters
        ----------
        t : float
            Time, s (the model is autonomous; kept for ODE-solver signatures).
        x : array_like (n_states,)
        u : array_like (n_inputs,)
            Motor inputs of the driven rollers, then the actuated carriages' force inputs, in
            ``input_names`` order.
        d : array_like (n_rollers,), optional
            Torque disturbances, N m, in ``disturbance_names`` order.
        """
        if self.eccentric is not None:
            return _ecc.rhs(self, t, x, u, d)
        x = np.asarray(x, float)
        v, lam, R = self.split(x)
        a = self._arr
        J = a.inertias(R)
        L, moving = self._moving(x)
        tension = self._span_tensions(v, lam, L, moving)
        dv = a.speed_rate(v, tension, R, J, self._torque(u, d))
        lam_in = None if self.transport is Transport.KINEMATIC else self._lam_in(lam)
        dlam = lam * stretch_rate_ratio(v, lam, L, lam_in, moving)  # λ̇ = λ g
        u_, r_ = a.unwind, a.rewind
        dR0, dRn = a.radius_rate(v[u_], v[r_], R[u_], R[r_])
        if not a.n_carriages:
            return np.concatenate((dv, dlam, [dR0, dRn]))
        xc, xd = x[self._ix], x[self._ixd]
        ddx = eq.carriage_acceleration(self.forces(u), a.tension_sums(tension), xc, xd, a.car_mass, a.car_damping,
                                       a.car_stiffness, a.car_geometry)
        return np.concatenate((dv, dlam, [dR0, dRn], xd, ddx))

    def jacobian(self, t: float, x: ArrayLike, u: ArrayLike, d: ArrayLike | None = None) -> Array:
        """Analytic ``∂f/∂x``, shape (n_states, n_states).

        On a damped web the roller rows take the tension's own derivatives
        (:meth:`tension_jacobian`): besides ``dt/dλ`` the speed-to-speed terms ``± c R²/(J L)``
        of the spans on either side (and, mass balance, the upstream stretch's term).
        """
        if self.eccentric is not None:
            return _ecc.jacobian(self, t, x, u, d)
        x = np.asarray(x, float)
        v, lam, R = self.split(x)
        a = self._arr
        n_r, n_s = self.n_rollers, self.n_spans
        J = a.inertias(R)
        L, moving = self._moving(x)
        tension = self._span_tensions(v, lam, L, moving)
        k = np.asarray(self.law.stiffness(lam), float)
        tau = self._torque(u, d)
        jac = np.zeros((self.n_states, self.n_states))
        iv = np.arange(n_r)
        il = n_r + np.arange(n_s)

        # roller speeds
        geom = eq.winding_factor(J, R, a.k_rho, a.jdot)
        jac[iv, iv] = (-a.friction + 2.0 * a.roll_sign * a.c_h * geom * v) / J
        # t_down of roller i is span i (i < n); t_up is span i-1 (i >= 1)
        DT = self.tension_jacobian(x)
        if a.damping == 0.0:
            jac[iv[:-1], il] = k * R[:-1] ** 2 / J[:-1]
            jac[iv[1:], il] += -k * R[1:] ** 2 / J[1:]
        else:  # the damped tension depends on the speeds and (mass balance) the upstream stretch too
            jac[iv[:-1]] += (R[:-1] ** 2 / J[:-1])[:, None] * DT
            jac[iv[1:]] -= (R[1:] ** 2 / J[1:])[:, None] * DT
        t_pad = np.concatenate(([0.0], tension, [0.0]))
        net = t_pad[1:] - t_pad[:-1]
        N = a.load(v, tension, R, J) + tau * R
        iu, ir = a.unwind, a.rewind
        for i, col in ((iu, self._iR[0]), (ir, self._iR[1])):
            dJ = eq.roll_inertia_slope(a.k_rho, R[i])
            dgeom = eq.winding_factor_slope(J[i], dJ, R[i], a.k_rho, a.jdot)
            dN = a.roll_sign[i] * a.c_h * dgeom * v[i] ** 2 + 2.0 * net[i] * R[i] + tau[i]
            jac[i, col] = dN / J[i] - N[i] * dJ / J[i] ** 2

        # stretches (L: the spans' lengths now; a carriage's g ẋ adds to the numerator)
        dv_span = v[1:] - v[:-1]
        Lx = 0.0 if moving is None else moving[0] * moving[1]
        if self.transport is Transport.KINEMATIC:
            jac[il, il] = (dv_span + Lx) / L
            jac[il, iv[1:]] = lam / L
            jac[il, iv[:-1]] = -lam / L
        else:
            lam_in = self._lam_in(lam)
            jac[il, il] = (v[1:] - 2.0 * v[:-1] * lam / lam_in + Lx) / L
            jac[il[1:], il[:-1]] = (v[:-1] * lam**2 / (lam_in**2 * L))[1:]
            jac[il, iv[1:]] = lam / L
            jac[il, iv[:-1]] = -(lam**2) / (lam_in * L)
        if moving is not None:  # λ̇ = λ g(ẋ, L(x)): ∂/∂ẋ = λ γ/L, ∂/∂x = -λ̇ γ/L
            on = np.flatnonzero(a.span_carriage >= 0)
            car = a.span_carriage[on]
            lam_in = None if self.transport is Transport.KINEMATIC else self._lam_in(lam)
            dlam = lam * stretch_rate_ratio(v, lam, L, lam_in, moving)
            gam = a.span_geometry[on]
            jac[il[on], self._ixd.start + car] = lam[on] * gam / L[on]
            jac[il[on], self._ix.start + car] = -dlam[on] * gam / L[on]
            # carriages: ẋ' = ẍ = (F0 - g Σ t_j - c ẋ - k x)/m
            ix = np.arange(self._ix.start, self._ix.stop)
            ixd = np.arange(self._ixd.start, self._ixd.stop)
            jac[ix, ixd] = 1.0
            for kc in range(a.n_carriages):
                rows = a.span_carriage == kc
                jac[ixd[kc]] -= a.car_geometry[kc] * DT[rows].sum(axis=0) / a.car_mass[kc]
            jac[ixd, ix] -= a.car_stiffness / a.car_mass
            jac[ixd, ixd] -= a.car_damping / a.car_mass

        # radii
        r0, rn = self._iR
        jac[r0, iu] = -a.c_h / R[iu]
        jac[r0, r0] = a.c_h * v[iu] / R[iu] ** 2
        jac[rn, ir] = a.c_h / R[ir]
        jac[rn, rn] = -a.c_h * v[ir] / R[ir] ** 2
        return jac

    def input_jacobian(self, t: float, x: ArrayLike, u: ArrayLike | None = None) -> Array:
        """``∂f/∂u``, shape (n_states, n_inputs): ``η_i R_i / J_i`` on the driven speeds, and
        ``η_k / m_k`` on an actuated carriage's speed (``ẍ = (F0 + η u - ...)/m``)."""
        _, _, R = self.split(x)
        a = self._arr
        J = a.inertias(R)
        B = np.zeros((self.n_states, self.n_inputs))
        nd = len(self._driven)
        B[self._driven, np.arange(nd)] = a.gain[self._driven] * R[self._driven] / J[self._driven]
        act = self._actuated
        if len(act):
            B[self._ixd.start + act, nd + np.arange(len(act))] = a.car_gain[act] / a.car_mass[act]
        return B

    def disturbance_jacobian(self, t: float, x: ArrayLike) -> Array:
        """``∂f/∂d``, shape (n_states, n_rollers): ``R_i / J_i`` on every roller speed."""
        _, _, R = self.split(x)
        J = self._arr.inertias(R)
        E = np.zeros((self.n_states, self.n_rollers))
        E[np.arange(self.n_rollers), np.arange(self.n_rollers)] = R / J
        return E

    def kernel_arrays(self) -> PlantArrays:
        """The plant's parameters for the compiled kernels (:mod:`tensionctl._kernels`).

        Raises
        ------
        NotImplementedError
            For a law the kernels do not know (never run as another one).
        """
        a = self._arr
        kinds = {MaterialKind.NEO_HOOKEAN: (0.0, "GA"), MaterialKind.HOOKEAN: (1.0, "EA")}
        if self.law.kind not in kinds:
            raise NotImplementedError(f"the compiled kernels have no {self.law.kind.value} law "
                                      f"(they know {', '.join(k.value for k in kinds)}); use engine 'python'")
        law, attr = kinds[self.law.kind]
        return contiguous(PlantArrays(
            radius=a.radius, inertia=a.inertia, friction=a.friction, gain=a.gain, roll_sign=a.roll_sign,
            core=a.core, length=a.length, inv_length=1.0 / a.length, inv_inertia=1.0 / a.inertia,
            inv_lam_wound=1.0 / self._lam_wound, c_h=float(a.c_h), k_rho=float(a.k_rho), law=law,
            stiffness=float(getattr(self.law, attr)),
            transport=0.0 if self.transport is Transport.KINEMATIC else 1.0, lam_wound=self._lam_wound,
            jdot=float(a.jdot), damping=float(a.damping),
            roll_state=np.array([self.layout.radius(r.name) if r.is_roll else -1 for r in self.line.rollers],
                                np.int64),
            span_carriage=a.span_carriage.astype(np.int64), span_geometry=a.span_geometry, car_mass=a.car_mass,
            car_damping=a.car_damping, car_stiffness=a.car_stiffness, car_preload=a.car_preload,
            car_geometry=a.car_geometry, car_gain=a.car_gain,
            car_input=np.array([len(self._driven) + list(self._actuated).index(k) if k in self._actuated else -1
                                for k in range(a.n_carriages)], np.int64),
            car_x=np.arange(self._ix.start, self._ix.stop, dtype=np.int64),
            car_v=np.arange(self._ixd.start, self._ixd.stop, dtype=np.int64), **self._eccentric_arrays()))

    def _eccentric_arrays(self) -> dict[str, float | np.ndarray]:
        """The eccentric roll's fields of :class:`PlantArrays` (none: the defaults, a round plant)."""
        ecc = self.eccentric
        if ecc is None:
            return {}
        index = np.array([self.line.roller_index(ecc.roller), self.layout.index(ecc.angle_signal())], np.int64)
        return {"ecc_index": index, "ecc_e": float(ecc.eccentricity), "ecc_phase": float(ecc.phase)}

    def signals(self, x: ArrayLike) -> dict[str, float]:
        """Named values at state ``x``: the states plus the tensions ``t_<span>`` (N, damping
        included: :meth:`tensions`)."""
        x = np.asarray(x, float)
        out = dict(zip(self.state_names, map(float, x)))
        out.update({sig.tension(s.name): float(t) for s, t in zip(self.line.spans, self.tensions(x))})
        return out

    def __repr__(self) -> str:
        return (
            f"NonlinearPlant({self.line.name!r}, material={self.law.kind.value!r}, "
            f"transport={self.transport.value!r}, states={self.n_states}, inputs={self.n_inputs})"
        )

    def state_vector(self, values: dict[str, float], base: Sequence[float] | None = None) -> Array:
        """A state vector from named values (others from ``base``, default ``x0``)."""
        x = np.array(self.x0 if base is None else base, float)
        for name, value in values.items():
            x[self.state_index(name)] = value
        return x
