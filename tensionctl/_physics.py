"""The line's equations of motion as vectorised array functions (shared by the operating
point and the nonlinear plant, so that both evaluate exactly the same physics).

Rollers ``i = 0..n``, spans ``j = 0..n-1`` (span ``j`` between rollers ``j`` and ``j+1``).
Roller surface speed (paper Eqs. 1, 3, 4), written for every roller at once::

    J_i v̇_i = -b_fi v_i + s_i (h/2π)(J_i/R_i² - j 2πρ b R_i²) v_i² + (t_down - t_up) R_i² + τ_i R_i

with ``s = -1`` for the unwind, ``+1`` for the rewind, 0 otherwise, ``j = 0`` for the
momentum balance ``J ω̇ = Σ τ`` (:class:`RollEquation` ``momentum``, the default: the
``J v Ṙ / R`` term is the kinematics of ``v = ω R``, ``Ṙ = s (h/2π) v / R``) and ``j = 1`` for
the paper's ``d(J ω)/dt = Σ τ`` (``paper``: adds ``-J̇ v``, ``J̇ = 2πρ b R³ Ṙ``), ``t_down`` the tension of
the span leaving the roller (0 for the rewind), ``t_up`` that of the span arriving (0 for the
unwind), and ``τ_i = η_i u_i + d_i`` the motor plus disturbance torque.  This is Eq. 1 (and
Eq. 4) multiplied by ``R/J``.  Roll radii (Eqs. 2, 5): ``Ṙ_0 = -h v_0/(2π R_0)``,
``Ṙ_n = +h v_n/(2π R_n)``.  Roll inertia ``J(R) = J_c + (π/2) ρ b (R⁴ - r_c⁴)``.

Span tension (Kelvin-Voigt web, :attr:`~tensionctl.line.Web.damping` ``c``, N s)::

    t_j = max(0, law(λ_j) + c g_j)  for λ_j > 1,   0 for λ_j <= 1 (slack: a web cannot push)

with ``g_j = λ̇_j/λ_j`` the span's stretch rate per unit stretch from its transport equation:
``(v_{j+1} - v_j)/L_j`` (kinematic, paper Eq. 12) or ``(v_{j+1} - v_j λ_j/λ_{j-1})/L_j`` (mass
balance, ``λ_{-1}`` the wound-in stretch).  ``c = 0`` (elastic) gives ``law(λ)`` itself.  This
total tension is what acts on the rollers and what a load cell measures.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from . import equations as eq
from .line import Line, RollEquation, RollerKind

__all__ = ["LineArrays", "stretch_rate_ratio", "damped_tension", "damped_tension_partials"]


def stretch_rate_ratio(v: np.ndarray, lam: np.ndarray, length: np.ndarray, lam_in: np.ndarray | None,
                       moving: "tuple[np.ndarray, np.ndarray] | None" = None) -> np.ndarray:
    """``g = λ̇/λ`` of every span, 1/s: ``(v_{j+1} - v_j)/L_j`` (``lam_in`` None: kinematic,
    paper Eq. 12) or ``(v_{j+1} - v_j λ_j/λ_in,j)/L_j`` (mass balance; ``lam_in`` the stretch of
    the web entering each span).  Written as the compiled kernel writes it (same roundings).

    ``moving``: ``(geometry, xdot)`` per span on a line with carriages (g and the carriage speed,
    0 on fixed spans; ``length`` then the spans' lengths now, ``L + g x``): adds the moving-roller
    term ``g ẋ / L`` (paper Eq. 12's ``ℓ̇_p/L``)."""
    if lam_in is None:
        g = eq.kinematic_relative_rate(v[..., :-1], v[..., 1:], length)
    else:
        g = eq.mass_balance_relative_rate(lam, lam_in, v[..., :-1], v[..., 1:], length)
    if moving is not None:
        g = g + eq.moving_length_relative_rate(moving[0], moving[1], length)
    return g


def damped_tension(elastic: np.ndarray, lam: np.ndarray, g: np.ndarray, damping: float) -> np.ndarray:
    """Kelvin-Voigt span tension ``max(0, law(λ) + c g)`` where ``λ > 1``, 0 where slack, N.

    Parameters
    ----------
    elastic : ndarray
        ``law(λ)``, N.
    lam : ndarray
        Stretches.
    g : ndarray
        ``λ̇/λ``, 1/s (:func:`stretch_rate_ratio`).
    damping : float
        c, N s; 0 returns ``elastic`` itself.
    """
    if damping == 0.0:
        return elastic
    total = np.maximum(elastic + damping * g, 0.0)
    return np.where(lam > 1.0, total, 0.0)


def damped_tension_partials(elastic: np.ndarray, stiffness: np.ndarray, v: np.ndarray, lam: np.ndarray,
                            length: np.ndarray, lam_in: np.ndarray | None, damping: float,
                            moving: "tuple[np.ndarray, np.ndarray] | None" = None) -> dict[str, np.ndarray]:
    """Partial derivatives of the damped span tension ``t_j`` (:func:`damped_tension`).

    Returns a mapping of arrays, shape (n_spans,), zero where the span is slack or the tension
    clipped at 0:

    ``lam``
        ``∂t_j/∂λ_j = dt/dλ + c ∂g_j/∂λ_j``, N.
    ``lam_in``
        ``∂t_j/∂λ_{j-1} = c v_j λ_j / (λ_{j-1}² L_j)`` (mass balance; 0 for span 0, whose entering
        stretch is the constant wound-in one, and for kinematic transport), N.
    ``v_up``, ``v_down``
        ``∂t_j/∂v_j = -c λ_j/(λ_in L_j)`` (kinematic: ``-c/L_j``) and ``∂t_j/∂v_{j+1} = c/L_j``, N s/m.
    ``x``, ``xdot`` (with ``moving``, :func:`stretch_rate_ratio`)
        ``∂t_j/∂x = -c g_j γ_j/L_j`` and ``∂t_j/∂ẋ = c γ_j/L_j`` of the span's carriage (``γ`` its
        geometry, 0 on fixed spans; ``L`` the span's length now), N/m and N s/m.
    """
    g = stretch_rate_ratio(v, lam, length, lam_in, moving)
    active = (lam > 1.0) & (elastic + damping * g > 0.0)
    zero = np.zeros_like(lam)
    if lam_in is None:
        d_lam, d_in, d_up = zero, zero, -damping / length
    else:
        d_lam = -damping * v[:-1] / (lam_in * length)
        d_in = damping * v[:-1] * lam / (lam_in**2 * length)
        d_in[0] = 0.0
        d_up = -damping * lam / (lam_in * length)
    d_down = damping / length
    out = {"lam": stiffness + d_lam, "lam_in": d_in, "v_up": d_up + zero, "v_down": d_down + zero}
    if moving is not None:
        out["x"] = -damping * g * moving[0] / length
        out["xdot"] = damping * moving[0] / length
    return {k: np.where(active, a, 0.0) for k, a in out.items()}


def _carriage_arrays(line: Line) -> dict[str, np.ndarray]:
    cars = line.carriages
    on = line.carriage_of_span
    sc = np.array([on.get(j, -1) for j in range(line.n_spans)], dtype=np.int64)
    return {
        "span_carriage": sc,
        "span_geometry": np.array([cars[k].geometry if k >= 0 else 0.0 for k in sc], float),
        "car_mass": np.array([c.mass for c in cars], float),
        "car_damping": np.array([c.damping for c in cars], float),
        "car_stiffness": np.array([c.stiffness for c in cars], float),
        "car_preload": np.array([c.preload for c in cars], float),
        "car_geometry": np.array([c.geometry for c in cars], float),
        "car_gain": np.array([c.force_gain or 0.0 for c in cars], float),
    }


@dataclass(frozen=True)
class LineArrays:
    """Parameters of a line as arrays, for vectorised evaluation.

    Attributes
    ----------
    radius : ndarray (n+1,)
        Roller radii, m (rolls: their radius in the line description).
    inertia : ndarray (n+1,)
        Constant inertia, kg m² (rolls: core plus motor, J_c).
    friction, gain : ndarray (n+1,)
        b_f (N m s) and η (0 for idle rollers).
    roll_sign : ndarray (n+1,)
        -1 for the unwind, +1 for the rewind, 0 otherwise.
    core : ndarray (n+1,)
        Core radius r_c for the rolls, 0 otherwise, m.
    length : ndarray (n,)
        Span lengths, m.
    c_h : float
        ``h / (2π)``, m.
    k_rho : float
        ``2π ρ b``, kg/m² (so that ``dJ/dR = k_rho R³``).
    jdot : float
        1 where the roll equation keeps the ``J̇ ω`` term (``paper``), 0 for ``momentum``.
    damping : float
        Kelvin-Voigt damping c of the web, N s (0: elastic).
    span_carriage : ndarray of int (n,)
        Index of the carriage that carries each span, -1 for a fixed span.
    span_geometry : ndarray (n,)
        Geometry factor g of each span's carriage (0 for a fixed span).
    car_mass, car_damping, car_stiffness, car_preload, car_geometry : ndarray (n_carriages,)
        Each carriage's m (kg), c (N s/m), k (N/m), F0 (N) and g (:class:`~tensionctl.carriage.Carriage`).
    car_gain : ndarray (n_carriages,)
        Each carriage's force gain η, N per unit input (0 for a passive carriage).
    """

    radius: np.ndarray
    inertia: np.ndarray
    friction: np.ndarray
    gain: np.ndarray
    roll_sign: np.ndarray
    core: np.ndarray
    length: np.ndarray
    c_h: float
    k_rho: float
    jdot: float = 0.0
    damping: float = 0.0
    span_carriage: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    span_geometry: np.ndarray = field(default_factory=lambda: np.zeros(0))
    car_mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    car_damping: np.ndarray = field(default_factory=lambda: np.zeros(0))
    car_stiffness: np.ndarray = field(default_factory=lambda: np.zeros(0))
    car_preload: np.ndarray = field(default_factory=lambda: np.zeros(0))
    car_geometry: np.ndarray = field(default_factory=lambda: np.zeros(0))
    car_gain: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def from_line(cls, line: Line) -> "LineArrays":
        rollers = line.rollers
        sign = {RollerKind.UNWIND: -1.0, RollerKind.REWIND: 1.0}
        return cls(
            radius=np.array([r.radius for r in rollers], float),
            inertia=np.array([r.inertia for r in rollers], float),
            friction=np.array([r.friction for r in rollers], float),
            gain=np.array([r.torque_gain if r.is_driven else 0.0 for r in rollers], float),
            roll_sign=np.array([sign.get(r.kind, 0.0) for r in rollers], float),
            core=np.array([r.core_radius if r.is_roll else 0.0 for r in rollers], float),
            length=np.array([s.length for s in line.spans], float),
            c_h=line.web.thickness / (2.0 * math.pi),
            k_rho=2.0 * math.pi * line.web.density * line.web.width,
            jdot=1.0 if line.roll_equation is RollEquation.PAPER else 0.0,
            damping=float(line.web.damping),
            **_carriage_arrays(line),
        )

    @property
    def n_carriages(self) -> int:
        return int(self.car_mass.shape[0])

    def span_lengths(self, x_car: np.ndarray) -> np.ndarray:
        """Every span's length now, m: ``L + g x`` on a carriage (``x_car`` the carriages'
        positions, shape (..., n_carriages)), ``L`` on a fixed span."""
        if not self.n_carriages:
            return self.length
        on = self.span_carriage >= 0
        x = np.where(on, x_car[..., np.maximum(self.span_carriage, 0)], 0.0)
        return np.where(on, eq.span_length(self.length, self.span_geometry, x), self.length)

    def span_speeds(self, xdot_car: np.ndarray) -> np.ndarray:
        """The carriage speed of each span, m/s (0 on a fixed span), shape (..., n)."""
        on = self.span_carriage >= 0
        return np.where(on, xdot_car[..., np.maximum(self.span_carriage, 0)], 0.0)

    def tension_sums(self, t: np.ndarray) -> np.ndarray:
        """``Σ t_j`` over each carriage's spans, N, shape (..., n_carriages)."""
        out = np.zeros(t.shape[:-1] + (self.n_carriages,))
        for k in range(self.n_carriages):
            out[..., k] = t[..., self.span_carriage == k].sum(axis=-1)
        return out

    # --------------------------------------------------------------- rollers
    @functools.cached_property
    def unwind(self) -> int:
        """Index of the unwind roll (found by its kind: ``roll_sign`` -1)."""
        return int(np.flatnonzero(self.roll_sign < 0)[0])

    @functools.cached_property
    def rewind(self) -> int:
        """Index of the rewind roll (``roll_sign`` +1)."""
        return int(np.flatnonzero(self.roll_sign > 0)[0])

    def radii(self, R_unwind: float, R_rewind: float) -> np.ndarray:
        """All roller radii with the rolls at the given radii, m."""
        R = self.radius.copy()
        R[self.unwind], R[self.rewind] = R_unwind, R_rewind
        return R

    def inertias(self, R: np.ndarray) -> np.ndarray:
        """Inertia of every roller at radii ``R`` (wound web added on the rolls), kg m²."""
        J = self.inertia.copy()
        for i in (self.unwind, self.rewind):
            J[i] = eq.roll_inertia(self.inertia[i], self.k_rho, R[i], self.core[i])
        return J

    def load(self, v: np.ndarray, t: np.ndarray, R: np.ndarray, J: np.ndarray) -> np.ndarray:
        """``J v̇ - τ R`` of every roller: friction, wound-mass and tension terms, N m² (module doc)."""
        t_pad = np.concatenate(([0.0], t, [0.0]))
        winding = eq.winding_factor(J, R, self.k_rho, self.jdot)
        return eq.roller_load(v, t_pad[1:], t_pad[:-1], R, winding, self.friction, self.roll_sign, self.c_h)

    def speed_rate(self, v: np.ndarray, t: np.ndarray, R: np.ndarray, J: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """Acceleration of every roller surface, m/s² (paper Eqs. 1, 3, 4)."""
        return eq.speed_rate(self.load(v, t, R, J), torque, R, J)

    def radius_rate(self, v0: float, vn: float, R0: float, Rn: float) -> tuple[float, float]:
        """``(Ṙ_0, Ṙ_n)``, m/s (paper Eqs. 2, 5)."""
        return eq.radius_rate(-1.0, self.c_h, v0, R0), eq.radius_rate(1.0, self.c_h, vn, Rn)
