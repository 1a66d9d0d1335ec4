"""The LQR's settings (``method: lqr``), mapped one-to-one from a design file."""

from __future__ import annotations

import enum
from typing import Annotated, Literal

from pydantic import Field, Strict


from ..settings_base import Positive, Fraction, Flag, Method, _Settings


class Structure(str, enum.Enum):
    """LQR structure: one design per zone (couplings ignored) or one for the whole line."""

    DECENTRALISED = "decentralised"
    CENTRALISED = "centralised"



TUNING_KNOBS: tuple[str, ...] = ("tension_deviation", "speed_deviation", "integral_time", "input_fraction")
"""The settings ``tensionctl tune`` scales for an LQR (Bryson's allowed deviations)."""


class LQRSettings(_Settings):
    """Linear-quadratic regulator with integral action, per zone or for the whole line.

    Weights follow Bryson's rule: each state and integral weighted by 1/(allowed deviation)²,
    each input by 1/(allowed input)²."""

    method: Literal[Method.LQR] = Method.LQR
    structure: Structure = Structure.DECENTRALISED
    """``decentralised``: per zone on its own M⁻¹C, M⁻¹B (couplings ignored); ``centralised``: whole line."""
    tension_deviation: Fraction = 0.05
    """Allowed tension deviation, as a fraction of the zone setpoint."""
    speed_deviation: Fraction = 0.01
    """Allowed speed deviation, as a fraction of the line speed (a carriage's speed ``xdot_<c>``
    too: it changes its spans' stretch rate by ``g ẋ / L``, as a roller's speed by ``δv / L``)."""
    position_deviation: Fraction = 0.1
    """Allowed carriage position deviation ``x_<c>`` (a dancer, an accumulator), as a fraction of
    its half-stroke ``(x_max - x_min)/2`` (lines with carriages only)."""
    integral_time: Positive = 0.5
    """Allowed integral of the tracking error is (allowed deviation) × this time, s."""
    input_fraction: Positive = 0.5
    """Allowed input deviation, as a fraction of the torque limit."""
    schedule_points: Annotated[int, Strict(), Field(ge=1, le=50)] = 5
    """Radii from core to full roll for the unwind and rewind zones (decentralised only)."""
    feedforward: Flag = True
    """Steady-state and inertia torque feed-forward."""
    guard_margins: Flag = True
    """Sampled designs: raise an input's weight (×4 at a time, at most 8 times) until the loop at
    that input, on the model it is designed on, stays stable with its gain ×2, ×½ and ×e^{±j30°}
    (6 dB and 30°: :data:`tensionctl.design.interconnect.GUARD_GAINS`).  A discrete LQR has no
    guaranteed margins: Bryson's weights on a stiff web at 1 kHz put the roll drives' crossover
    at 1600-2000 rad/s (ωT ≈ 2), with 1.8 dB and 16° left.  A continuous LQR keeps 60° and
    [-6 dB, ∞) by itself and is not changed."""
