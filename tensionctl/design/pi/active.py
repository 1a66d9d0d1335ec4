"""The active dancer: a force loop on an actuated carriage, under the zone's tension loop.

Structure (the classical active dancer: Dwivedula, Zhu & Pagilla 2006, "Characteristics of
active and passive dancers: a comparative study", Control Engineering Practice 14; the dancer
model of Pagilla, Siraskar & Dwivedula 2007): the carriage's actuator force feeds back the
zone's load-cell tension error and the carriage's speed,

    η u = -K_t (t_m - r_f) - c_a ẋ,        K_t = K_F g n,

with ``t_m`` the load cell's reading (unfiltered: the loop runs far above the tension loop's
crossover, whose load-cell filter would take it away), ``r_f`` the zone's prefiltered setpoint,
``n`` the carriage's spans and ``g`` its geometry.  The gains follow here from the carriage's
linear equation (``tensionctl.carriage``; derived for this module, not taken from the paper):
with its spans near one tension (``Σ δt_j ≈ n δt_m``: the idler between them passes the load
on),

    m δẍ = η u - g Σ δt_j - c δẋ - k δx  =  -(1 + K_F) g Σ δt_j - (c + c_a) δẋ - k δx,

so the spans pull on the carriage ``1 + K_F`` times harder, as if its mass were ``1 + K_F``
times smaller.  A passive dancer absorbs an entry-speed disturbance only below its natural
frequency ``ω_n = sqrt((k + k_s)/m)`` (``k_s = g² Σ λ_j t'(λ_j)/L_j``, the spans' stiffness:
above ``ω_n`` its mass keeps it still and the spans take the speed difference); with the loop
the band reaches ``ω_a = sqrt((k + (1 + K_F) k_s)/m)``.  The design picks ``ω_a = r ω_n``
(``frequency_ratio`` r), which fixes ``1 + K_F = (m ω_a² - k)/k_s``, and damps that mode to
``damping_ratio`` ζ: ``c + c_a = 2 ζ m ω_a``.  The tension feedback also acts on the zone's
web-roller modes: when one of them turns unstable in the zone's own model (the drive's loop
open) the ratio is lowered by steps of 0.9 until none does.  The tension loop above it is tuned on the zone
with this loop closed.  ``k_s`` comes from the zone's exact linear block, the design's law:
``g Σ_j ∂ṫ_j/∂ẋ`` (each span's tension rate per unit carriage speed is ``t'(λ) λ g / L``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ... import signals as sig
from ...line import Line, Zone
from ..base import DesignError
from .settings import ActiveDancer

__all__ = ["ActiveLoop", "design_active_loop", "close_active"]


@dataclass(frozen=True)
class ActiveLoop:
    """An active-dancer loop: ``u_<carriage> = -(tension_gain (t_m - r_f) + speed_gain ẋ) / force_gain``.

    Attributes
    ----------
    carriage : str
        The actuated carriage; its input is ``u_<carriage>``.
    load_cell : str
        The span whose load cell the loop reads (its zone's setpoint span).
    force_gain : float
        The carriage's η, N per unit input.
    tension_gain : float
        ``K_t``: actuator force per newton of tension error, N/N.
    speed_gain : float
        ``c_a``: actuator force per m/s of carriage speed, N s/m.
    passive_frequency, active_frequency : float
        ``ω_n`` and ``ω_a`` the gains were designed for, rad/s (None: gains from a gain file).
    """

    carriage: str
    load_cell: str
    force_gain: float
    tension_gain: float
    speed_gain: float
    passive_frequency: float | None = None
    active_frequency: float | None = None

    @property
    def input(self) -> str:
        """``u_<carriage>``."""
        return sig.force_input(self.carriage)

    @property
    def speed_measurement(self) -> str:
        """``xdot_<carriage>``: the carriage speed the loop measures."""
        return sig.carriage_speed(self.carriage)


def design_active_loop(line: Line, zone: Zone, A: np.ndarray, states: tuple[str, ...], spec: ActiveDancer | None,
                       sample_time: float | None) -> ActiveLoop | None:
    """The active-dancer loop of ``zone`` (module docstring), or None when the zone has no
    actuated carriage, no load cell (a held carriage: the load sets its tension) or ``spec`` is
    None (``active_dancer: null``).

    Parameters
    ----------
    A : ndarray (n, n)
        The zone block's state matrix ``M⁻¹ C`` (exact form, physical units, design law), 1/s.
    states : tuple of str
        Its states.
    spec : ActiveDancer or None
    sample_time : float or None
        s; the active mode must stay below a fifth of the Nyquist frequency.

    Raises
    ------
    DesignError
        (field ``active_dancer.frequency_ratio``) when the active mode would lie above a fifth of
        the Nyquist frequency or no ratio above 1 leaves the zone's modes stable; (field
        ``active_dancer``) when the spans' stiffness is not positive.
    """
    if spec is None or zone.carriage is None or zone.carriage not in line.actuated or zone.setpoint_span is None:
        return None
    c = line.carriages[zone.carriage]
    iv = states.index(sig.carriage_speed(c.name))
    k_s = c.geometry * sum(A[states.index(sig.tension(n)), iv] for n in c.spans)
    if not k_s > 0.0:
        raise DesignError(f"carriage {c.name!r}: its spans' stiffness on the carriage is {k_s:.4g} N/m, not positive",
                          "active_dancer")
    w_n = math.sqrt((c.stiffness + k_s) / c.mass)
    w_a = spec.frequency_ratio * w_n
    if sample_time and w_a > 0.2 * math.pi / sample_time:
        raise DesignError(f"carriage {c.name!r}: the active dancer's mode {w_a:.4g} rad/s ({spec.frequency_ratio:g} x "
                          f"its natural frequency {w_n:.4g}) is above a fifth of the Nyquist frequency "
                          f"{math.pi / sample_time:.4g} rad/s: lower frequency_ratio or the sample time",
                          "active_dancer.frequency_ratio")
    load_cell = line.spans[zone.setpoint_span].name
    inputs = (sig.motor_input(line.rollers[zone.roller].name), sig.force_input(c.name))
    B = np.zeros((len(states), 2))
    B[iv, 1] = c.force_gain / c.mass
    ratio = spec.frequency_ratio
    while True:  # the largest ratio (down by 0.9 a step) that leaves the zone's own modes stable
        w_a = ratio * w_n
        one_plus_kf = (c.mass * w_a**2 - c.stiffness) / k_s
        loop = ActiveLoop(c.name, load_cell, float(c.force_gain), float((one_plus_kf - 1.0) * c.geometry * len(c.spans)),
                          float(max(0.0, 2.0 * spec.damping_ratio * c.mass * w_a - c.damping)), w_n, w_a)
        # the tension feedback can also drive a web-roller mode of the zone near ω_a: judged with
        # the drive's loop open (cautious: with the drive's speed held instead, a generated
        # 6-span line passed this and then had no stable tension crossover)
        if np.linalg.eigvals(close_active(A, B, states, inputs, loop)[0]).real.max() < 0.0:
            return loop
        ratio *= 0.9
        if ratio <= 1.0:
            raise DesignError(f"carriage {c.name!r}: every active-dancer loop from frequency_ratio "
                              f"{spec.frequency_ratio:g} down to 1 leaves a mode of zone {zone.name!r} unstable "
                              "(its tension feedback drives a web-roller mode); set active_dancer: null",
                              "active_dancer.frequency_ratio")


def close_active(A: np.ndarray, B: np.ndarray, states: tuple[str, ...], inputs: tuple[str, ...],
                 loop: ActiveLoop | None) -> tuple[np.ndarray, np.ndarray]:
    """The zone's model seen by its drive: ``(A, B)`` with the active loop closed (the load
    cell read as the span's tension state) and ``B`` the drive's column only (the first input).

    Parameters
    ----------
    A : ndarray (n, n)
    B : ndarray (n, m)
        Columns in ``inputs`` order: the drive's motor input first, then the carriage's.
    """
    if loop is None:
        return A, B[:, :1]
    b = B[:, inputs.index(loop.input)]
    k = np.zeros(len(states))
    k[states.index(sig.tension(loop.load_cell))] = loop.tension_gain / loop.force_gain
    k[states.index(loop.speed_measurement)] = loop.speed_gain / loop.force_gain
    return A - np.outer(b, k), B[:, :1]
