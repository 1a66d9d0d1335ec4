"""An out-of-round (eccentric) roll: the model of issue 15's ``eccentric-roll`` scenario.

A wound roll whose outer surface is a circle of radius ``R`` (the wound radius the plant already
carries) centred a distance ``e`` (the eccentricity, m) off its axis of rotation.  With ``θ`` the
roll's angle (``θ̇ = ω = v/R``, ``v`` the plant's surface-speed state of the roll) and the web
leaving along a fixed direction, the tangent point's distance from the axis measured normal to
the web is::

    R_eff(t) = R(t) + e sin(θ + φ)

(``φ`` the phase of the eccentricity at ``θ = 0``).  It enters the model twice, exactly for a
rigid circle and a straight span:

* the web's speed at the roll, ``v_web = ω R_eff = v (1 + e sin(θ + φ)/R)``: what the span
  next to the roll sees in place of ``v`` (the surface point at the tangent has that speed
  along the web; Branca, Pagilla & Reid 2013, "Governing equations for web tension and web
  velocity in the presence of nonideal rollers", ASME J. Dyn. Sys. Meas. Control 135(1), who
  write the same effect as a span length ``L - e cos(θ + φ')`` whose rate adds to the span's
  speed difference: to first order in ``e/L`` and in the strain the two forms are the same);
* the moment arm of that span's tension about the roll's axis, ``t R_eff`` in place of
  ``t R`` (the same geometry: the web's line of action lies ``R_eff`` from the axis), so that
  the tension's power ``t v_web`` equals its torque times ``ω``.

Equivalently, to first order in ``e``: a speed disturbance ``ω e sin(θ + φ)`` at the roll's end
of its span and a torque disturbance ``± t e sin(θ + φ)`` on the roll (``+`` on the unwind, whose
span leaves it, ``-`` on the rewind, whose span arrives), periodic at the rotation
frequency ``ω``: the periodic oscillation of tension that Branca, Pagilla & Reid (2013) measure
and model next to eccentric rollers and out-of-round material rolls.  The roll keeps its inertia on the mean radius (``J(R)``, paper Eq. 3): the
wound mass's offset ``e`` changes ``J`` by ``m e²``, about ``(e/R)²`` of it (1e-5 at 0.2 mm on a
65 mm roll), and its weight's torque (``m g e sin θ``) is left out as the literature's models
leave it.  The web leaves the roll at ``ωR``, the mean rate, so the wound radius still shrinks
as paper Eq. 2 says (``Ṙ = -h v/(2π R)``).

Where it is set: a run's scenario (``eccentric_roll: {roller, eccentricity, phase}`` in a design
file, or the built-in ``eccentric-roll``), never the line file, since the run-out belongs to
the roll on the stand now, not to the line: :func:`eccentric_roll` checks it against the line.
The plant then has one more state, ``theta_<roll>`` (rad), after the carriages' (only then).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import LineError, shorten
from .layout import PlantLayout
from .line import Line
from .signals import Signal, SignalKind

__all__ = ["EccentricRoll", "eccentric_roll", "MAX_ECCENTRICITY_OF_CORE", "MAX_ECCENTRICITY_OF_SPAN",
           "DEFAULT_ECCENTRICITY", "arm_ratio"]

MAX_ECCENTRICITY_OF_CORE = 0.1
"""Largest eccentricity as a fraction of the roll's core radius: beyond a tenth of it the roll
is a cam, not an out-of-round roll (a 76 mm core's run-out is a fraction of a millimetre,
under 1 % of its radius), and the span's direction and wrap angle, which the model keeps fixed,
swing by more than a few degrees on short spans."""

MAX_ECCENTRICITY_OF_SPAN = 0.01
"""Largest eccentricity as a fraction of the length of the span next to the roll: the model
keeps the span's length and direction (the span breathes by ``±e``, a change of ``e/L`` that
stays below 1 %)."""

DEFAULT_ECCENTRICITY = 2.0e-4
"""The built-in scenario's eccentricity, m: 0.2 mm, a typical total indicated run-out of a wound
film or paper roll on its core (roll run-out tolerances of converting lines are 0.1-0.5 mm; a
demanding user accepts 0.2 mm and no more) and small enough for the linear reference
(``e/R`` of 0.3 % on the shipped 70 mm unwind)."""


@dataclass(frozen=True)
class EccentricRoll:
    """An out-of-round roll (module doc).

    Attributes
    ----------
    roller : str
        The roll: the line's unwind or rewind.
    eccentricity : float
        ``e``, m (>= 0; 0 is a round roll with its angle as a state).
    phase : float
        ``φ``, rad: ``R_eff = R + e sin(θ + φ)``, ``θ`` 0 at the start of the run.
    """

    roller: str
    eccentricity: float
    phase: float = 0.0

    def angle_signal(self) -> Signal:
        """``theta_<roll>``, the roll's angle state (rad)."""
        return Signal(SignalKind.ANGLE, self.roller)

    def layout(self, round_layout: PlantLayout) -> PlantLayout:
        """The plant's layout with the roll's angle after the round line's states."""
        return PlantLayout.of(round_layout.signals + (self.angle_signal(),))


def eccentric_roll(line: Line, roller: str, eccentricity: float, phase: float = 0.0) -> EccentricRoll:
    """An :class:`EccentricRoll` on ``line``, checked.

    Raises
    ------
    LineError
        With the field (``roller``, ``eccentricity``, ``phase``) and the problem: not one of the
        line's rolls, a negative or non-finite eccentricity, one not small against the core radius
        (:data:`MAX_ECCENTRICITY_OF_CORE`) or the span next to the roll
        (:data:`MAX_ECCENTRICITY_OF_SPAN`), a non-finite phase, or a damped web (not modelled yet:
        its tension reads the web's speed, which the load cells' and the result's tensions would
        need too).
    """
    names = [r.name for r in line.rollers]
    if not isinstance(roller, str) or roller not in names:
        raise LineError("roller", f"no such roller {shorten(roller)}; the rolls are {line.unwind.name} and "
                        f"{line.rewind.name}")
    roll = line.rollers[names.index(roller)]
    if not roll.is_roll:
        raise LineError("roller", f"{roller!r} is a {roll.kind.value} roller, not a roll: an eccentric roll is the "
                        f"unwind ({line.unwind.name}) or the rewind ({line.rewind.name})")
    for key, value in (("eccentricity", eccentricity), ("phase", phase)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise LineError(key, f"must be a finite number (got {shorten(value)})")
    if eccentricity < 0:
        raise LineError("eccentricity", f"must not be negative (got {eccentricity!r} m)")
    core = float(roll.core_radius)
    if eccentricity > MAX_ECCENTRICITY_OF_CORE * core:
        raise LineError("eccentricity", f"{eccentricity:g} m is not small against the core radius {core:g} m of "
                        f"{roller!r}: at most {MAX_ECCENTRICITY_OF_CORE:g} of it ({MAX_ECCENTRICITY_OF_CORE * core:g} m)")
    k = names.index(roller)
    span = line.spans[k if k < line.n_spans else k - 1]
    if eccentricity > MAX_ECCENTRICITY_OF_SPAN * span.length:
        raise LineError("eccentricity", f"{eccentricity:g} m is not small against span {span.name} "
                        f"({span.length:g} m) next to the roll: at most {MAX_ECCENTRICITY_OF_SPAN:g} of it")
    if line.web.damping != 0.0:
        raise LineError("roller", "an eccentric roll on a damped web (web.damping > 0) is not modelled yet")
    return EccentricRoll(roller, float(eccentricity), float(phase))


def arm_ratio(eccentricity: float, theta, phase: float, R):
    """``R_eff / R = 1 + e sin(θ + φ)/R``: the web speed and the tension's moment arm at the roll
    over their round values (module doc); broadcasts over arrays."""
    return 1.0 + eccentricity * np.sin(theta + phase) / R


# ------------------------------------------------------------------ the plant's equations
# NonlinearPlant (tensionctl.plant) calls these when its run sets an eccentric roll: ``plant``
# is that plant, ``plant._round`` the same line's round plant (the states before the angle).
def _parts(plant, x: np.ndarray) -> tuple[int, int, float, float, float, float, float]:
    """``(i, iR, v, R, arm, s, c)``: the roll's index (its speed state), its radius state, its
    surface speed ``v = ωR`` (m/s) and wound radius (m), ``R_eff/R`` and ``sin``, ``cos`` of
    ``θ + φ``."""
    ecc = plant.eccentric
    i = plant.line.roller_index(ecc.roller)
    iR = plant.layout.radius(ecc.roller)
    v, R, angle = float(x[i]), float(x[iR]), float(x[-1]) + ecc.phase
    s, c = math.sin(angle), math.cos(angle)
    return i, iR, v, R, 1.0 + ecc.eccentricity * s / R, s, c


def web_state(plant, x: np.ndarray) -> np.ndarray:
    """The round plant's state that the spans see: ``x`` without the angle and with the roll's
    speed replaced by the web's speed at it, ``v R_eff/R`` (module doc)."""
    x = np.asarray(x, float)
    i, _, v, _, arm, _, _ = _parts(plant, x)
    xr = x[:-1].copy()
    xr[i] = v * arm
    return xr


def _roll_row(plant, x: np.ndarray, u, d) -> tuple[float, float, float, float, float, float, float]:
    """The roll's own equation (paper Eqs. 1, 4 with the tension's moment arm ``R_eff``,
    :func:`tensionctl.equations.roller_load` on the arm-scaled tensions) at its true speed:
    ``(v̇, load + τR, J, dJ/dR, net tension, winding factor, τ)``."""
    from . import equations as eq

    a = plant._arr
    i, iR, v, R, arm, _, _ = _parts(plant, x)
    tens = plant._round.tensions(x[:-1])  # elastic: the stretches alone
    ns = plant.n_spans
    t_down = float(tens[i]) if i < ns else 0.0
    t_up = float(tens[i - 1]) if i >= 1 else 0.0
    J = eq.roll_inertia(float(a.inertia[i]), float(a.k_rho), R, float(a.core[i]))
    w = eq.winding_factor(J, R, float(a.k_rho), float(a.jdot))
    tau = float(plant._torque(np.asarray(u, float)[: len(plant._driven)], d)[i])
    load = eq.roller_load(v, arm * t_down, arm * t_up, R, w, float(a.friction[i]), float(a.roll_sign[i]), float(a.c_h))
    net = eq.roller_load(0.0, t_down, t_up, 1.0, 0.0, 0.0, 0.0, 0.0)  # the tension term at unit radius
    return eq.speed_rate(load, tau, R, J), load + tau * R, J, eq.roll_inertia_slope(float(a.k_rho), R), net, w, tau


def rhs(plant, t: float, x: np.ndarray, u, d) -> np.ndarray:
    """``ẋ`` of the plant with an eccentric roll: the round plant's at :func:`web_state` (the
    spans see the web's speed), the roll's own row at its true speed with the moment arm
    ``R_eff``, its radius rate at its true speed (paper Eq. 2 or 5) and ``θ̇ = v/R``."""
    from . import equations as eq

    x = np.asarray(x, float)
    f = plant._round.rhs(t, web_state(plant, x), u, d)
    i, iR, v, R, _, _, _ = _parts(plant, x)
    f[i] = _roll_row(plant, x, u, d)[0]
    f[iR] = eq.radius_rate(float(plant._arr.roll_sign[i]), float(plant._arr.c_h), v, R)
    return np.append(f, v / R)


def jacobian(plant, t: float, x: np.ndarray, u, d) -> np.ndarray:
    """``∂f/∂x`` of :func:`rhs`: the round plant's Jacobian at :func:`web_state` with the chain
    rule through ``v_web = v (1 + e sin(θ + φ)/R)`` on the spans' rows, and the roll's own,
    radius and angle rows written out (elastic web)."""
    from . import equations as eq

    x = np.asarray(x, float)
    a, ecc = plant._arr, plant.eccentric
    e = ecc.eccentricity
    i, iR, v, R, arm, s, c = _parts(plant, x)
    n = plant.n_states
    q = n - 1  # the angle
    jac = np.zeros((n, n))
    jac[:q, :q] = plant._round.jacobian(t, web_state(plant, x), u, d)
    spans = plant._lam
    dweb = jac[spans, i].copy()  # ∂(stretch rates)/∂v_web
    jac[spans, i] = dweb * arm  # ∂v_web/∂v = R_eff/R
    jac[spans, q] = dweb * v * e * c / R  # ∂v_web/∂θ
    jac[spans, iR] += dweb * (-v * e * s / R**2)  # ∂v_web/∂R
    # the roll's row: J v̇ = -b v + s c_h w v² + net R R_eff + τ R   (net = t_down - t_up)
    _, N, J, dJ, net, w, tau = _roll_row(plant, x, u, d)
    sign, c_h = float(a.roll_sign[i]), float(a.c_h)
    jac[i, :] = 0.0
    jac[i, i] = (-float(a.friction[i]) + 2.0 * sign * c_h * w * v) / J
    k = np.asarray(plant.law.stiffness(x[spans]), float)
    ns = plant.n_spans
    if i < ns:
        jac[i, spans.start + i] = k[i] * R * R * arm / J
    if i >= 1:
        jac[i, spans.start + i - 1] = -k[i - 1] * R * R * arm / J
    dgeom = eq.winding_factor_slope(J, dJ, R, float(a.k_rho), float(a.jdot))
    dN = sign * c_h * dgeom * v * v + net * (2.0 * R + e * s) + tau
    jac[i, iR] = dN / J - N * dJ / J**2
    jac[i, q] = net * R * e * c / J
    # the radius (Ṙ = s c_h v / R) and the angle (θ̇ = v / R) at the true speed
    jac[iR, :] = 0.0
    jac[iR, i] = sign * c_h / R
    jac[iR, iR] = -sign * c_h * v / R**2
    jac[q, i] = 1.0 / R
    jac[q, iR] = -v / R**2
    return jac
