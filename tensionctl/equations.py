"""The line's equations, written once: branch-free scalar functions of the physics.

Every module that evaluates the physics calls these: the numpy plant and its Jacobian
(:mod:`tensionctl._physics`, :mod:`tensionctl.plant`), the operating point, the line's roll
inertia, the scaled parameters, the feed-forward, the compiled kernels (:mod:`tensionctl._kernels`
compiles each of them with numba and inlines it) and the generated drive and FMU code
(:mod:`tensionctl.export` evaluates them on its expression types).  A test
(``tests/test_equations.py``) fails if another module writes the roller balance or the roll
inertia itself.

The functions use only ``+ - * /`` and ``**`` with a small integer exponent and contain no
branch, so that the same source runs on Python floats, broadcasts over numpy arrays, compiles
in numba's nopython mode and builds expression trees of generated code.  They do not call each
other (numba compiles each one on its own).  What depends on a case (a slack span, which law,
which rollers are rolls) stays with the caller.

Conventions: ``k_rho = 2πρb`` (kg/m²) so that ``dJ/dR = k_rho R³``; ``c_h = h/(2π)`` (m);
``roll_sign`` -1 for the unwind, +1 for the rewind, 0 for any other roller; ``jdot`` 1 for the
paper's roll equation ``d(Jω)/dt = Στ`` and 0 for the momentum balance ``J ω̇ = Στ`` (the
default, see :class:`tensionctl.line.RollEquation`).
"""

from __future__ import annotations

__all__ = [
    "neo_hookean_tension", "neo_hookean_stiffness", "hookean_tension",
    "roll_inertia", "roll_inertia_slope", "winding_factor", "winding_factor_slope",
    "roller_load", "speed_rate", "feedforward_input", "radius_rate",
    "kinematic_relative_rate", "mass_balance_relative_rate",
    "speed_rate_reciprocal", "kinematic_relative_rate_reciprocal", "mass_balance_relative_rate_reciprocal",
    "span_length", "moving_length_relative_rate", "carriage_acceleration",
]


# ------------------------------------------------------------------------- tension laws
def neo_hookean_tension(lam, GA):
    """Neo-Hookean tension ``GA (λ - 1/λ²)``, N (paper Eq. 17; valid for ``λ >= 1``).

    Evaluated as ``GA (λ - (1/λ)(1/λ))``: the compiled kernels share the one division ``1/λ``
    with the next span's mass balance (:func:`mass_balance_relative_rate_reciprocal`)."""
    return GA * (lam - (1.0 / lam) * (1.0 / lam))


def neo_hookean_stiffness(lam, GA):
    """``dt/dλ = GA (1 + 2/λ³)`` of the Neo-Hookean law, N (derivative of Eq. 17)."""
    return GA * (1.0 + 2.0 / (lam * lam * lam))


def hookean_tension(lam, EA):
    """Hookean tension ``EA (λ - 1)``, N (paper Eq. 18; valid for ``λ >= 1``)."""
    return EA * (lam - 1.0)


# ------------------------------------------------------------------------------ rollers
def roll_inertia(J_c, k_rho, R, r_c):
    """Inertia of a roll of radius ``R`` on a core of radius ``r_c``, kg m².

    ``J(R) = J_c + (π/2) ρ b (R⁴ - r_c⁴)`` (paper Eq. 3), ``J_c`` the core, shaft and motor's
    inertia (kg m²), ``k_rho = 2πρb`` (kg/m²).
    """
    return J_c + 0.25 * k_rho * (R**4 - r_c**4)


def roll_inertia_slope(k_rho, R):
    """``dJ/dR = k_rho R³`` of :func:`roll_inertia`, kg m."""
    return k_rho * R**3


def winding_factor(J, R, k_rho, jdot):
    """``J/R² - j k_rho R²``, kg: the factor of ``s c_h v²`` in a roll's load (paper Eqs. 1, 4).

    The ``J/R²`` part is the kinematics of ``v = ωR`` with ``Ṙ = s c_h v/R``; the
    ``-k_rho R²`` part (``jdot = 1`` only) the paper's ``J̇ ω`` term.
    """
    return J / (R * R) - jdot * k_rho * (R * R)


def winding_factor_slope(J, J_slope, R, k_rho, jdot):
    """``d/dR`` of :func:`winding_factor` with ``J = J(R)``, ``J_slope = dJ/dR``, kg/m."""
    return J_slope / (R * R) - 2.0 * J / (R * R * R) - 2.0 * jdot * k_rho * R


def roller_load(v, t_down, t_up, R, winding, friction, roll_sign, c_h):
    """``J v̇ - τ R`` of one roller: friction, winding and tension terms, N m².

    ``-b_f v + s c_h w v² + (t_down - t_up) R²`` (paper Eqs. 1, 3, 4 times ``R``): ``v`` its
    surface speed (m/s), ``t_down`` the tension of the span leaving it and ``t_up`` of the one
    arriving (N, 0 where there is none), ``R`` its radius (m), ``winding`` w its
    :func:`winding_factor` (kg; any finite value where ``roll_sign = 0``), ``friction`` b_f
    (N m s).  Idle and driven rollers have ``roll_sign = 0``.
    """
    return -friction * v + roll_sign * c_h * winding * (v * v) + (t_down - t_up) * (R * R)


def speed_rate(load, torque, R, J):
    """Surface acceleration ``v̇ = (load + τ R)/J`` of a roller, m/s² (``load`` from
    :func:`roller_load`, ``torque`` τ = η u + d in N m)."""
    return (load + torque * R) / J


def speed_rate_reciprocal(load, torque, R, inv_J):
    """:func:`speed_rate` with ``1/J`` given (``inv_J``, 1/(kg m²)), m/s²: the compiled kernels
    divide once per run for a roller of fixed inertia instead of once per right-hand side."""
    return (load + torque * R) * inv_J


def feedforward_input(load, J, ratio, accel, R, gain):
    """Motor input ``u = (J ratio a - load)/(R η)`` that gives a roller the surface acceleration
    ``ratio · a`` (``a`` the line's, m/s²; ``ratio`` its steady speed over the line speed)
    against ``load`` (:func:`roller_load`): :func:`speed_rate` solved for ``τ = η u``."""
    return (-load + J * ratio * accel) / (R * gain)


def radius_rate(roll_sign, c_h, v, R):
    """``Ṙ = s c_h v / R`` of a roll, m/s (paper Eqs. 2, 5: the unwind shrinks, s = -1; the
    rewind grows, s = +1)."""
    return roll_sign * c_h * v / R


# -------------------------------------------------------------------------------- spans
def kinematic_relative_rate(v_up, v_down, L):
    """``g = λ̇/λ = (v_down - v_up)/L`` of a span, 1/s (paper Eq. 12 with fixed rollers: the span's
    stretch rate is ``λ̇ = λ g``)."""
    return (v_down - v_up) / L


def kinematic_relative_rate_reciprocal(v_up, v_down, inv_L):
    """:func:`kinematic_relative_rate` with ``1/L`` given (``inv_L``, 1/m), 1/s."""
    return (v_down - v_up) * inv_L


def mass_balance_relative_rate(lam, lam_in, v_up, v_down, L):
    """``g = λ̇/λ = (v_down - v_up λ/λ_in)/L`` of a span, 1/s (the mass balance
    ``d/dt(L/λ) = v_up/λ_in - v_down/λ``; ``lam_in`` the stretch of the web entering it; the
    stretch rate is ``λ̇ = λ g``)."""
    return (v_down - v_up * lam / lam_in) / L


def mass_balance_relative_rate_reciprocal(lam, inv_lam_in, v_up, v_down, inv_L):
    """:func:`mass_balance_relative_rate` with the reciprocals given: ``inv_lam_in = 1/λ_in``
    and ``inv_L = 1/L`` (1/m), 1/s.  The compiled kernels compute each span's ``1/λ`` once per
    right-hand side (its Neo-Hookean tension needs it too) and ``1/L`` once per run: one
    division per span instead of three."""
    return (v_down - v_up * (lam * inv_lam_in)) * inv_L


# ---------------------------------------------------------------------------- carriages
def span_length(L, geometry, x):
    """``L(t) = L + g x`` of a span on a carriage, m: ``L`` its length in the line file (carriage
    at ``x = 0``), ``geometry`` g the span's lengthening per unit of carriage travel (1 for a span
    parallel to the travel), ``x`` the carriage position (m)."""
    return L + geometry * x


def moving_length_relative_rate(geometry, xdot, L_t):
    """``ℓ̇_p / L = g ẋ / L(t)`` of a span on a moving carriage, 1/s: the moving-roller term of
    paper Eq. 12, added to the span's :func:`kinematic_relative_rate` or
    :func:`mass_balance_relative_rate` (both evaluated at the span's length ``L_t`` now).  The
    mass balance ``d/dt(L/λ) = v_up/λ_in - v_down/λ`` gives the same term for a moving roller
    (MODEL.md; Pagilla, Siraskar & Dwivedula 2007)."""
    return geometry * xdot / L_t


def carriage_acceleration(force, tension_sum, x, xdot, mass, damping, stiffness, geometry):
    """``ẍ = (F - g Σ t_j - c ẋ - k x) / m`` of a carriage, m/s² (Newton's law on the carriage:
    Pagilla, Siraskar & Dwivedula 2007; Kuhm & Knittel 2010): ``force`` F the load (preload plus
    actuator, N, pushing towards longer spans), ``tension_sum`` Σ t_j of its spans (N), ``x``,
    ``xdot`` its position (m) and speed (m/s), ``mass`` m (kg), ``damping`` c (N s/m),
    ``stiffness`` k (N/m), ``geometry`` g (each span's tension pulls the carriage back with
    ``g t_j``: virtual work with ``L_j = L_j0 + g x``)."""
    return (force - geometry * tension_sum - damping * xdot - stiffness * x) / mass
