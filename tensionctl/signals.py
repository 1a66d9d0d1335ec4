"""Signals with a typed kind: one home for the text names of states, measurements, inputs and
references.

Code asks a signal's :class:`SignalKind` and element (``signal("t_s1").kind is
SignalKind.TENSION``, ``.element == "s1"``) and builds names with the constructors below
(``tension("s1") == "t_s1"``); the text names themselves stay what files, plots and
python-control labels show::

    v_<roller>     surface speed, m/s              (a plant state; a measurement)
    lambda_<span>  stretch, 1                      (a plant state)
    R_<roll>       roll radius, m                  (a plant state; a measurement)
    t_<span>       span tension, N                 (a measurement: the load cell)
    u_<roller>     motor input of a driven roller  (torque = torque_gain × u)
    u_<carriage>   force input of an actuated carriage (force = force_gain × u; the inputs after the motors')
    d_<roller>     torque disturbance, N m
    r_t_<span>     tension setpoint of a zone, N   (a reference)
    r_v            line speed, m/s                 (a reference: the master's surface speed)
    x_<carriage>   carriage position, m            (a plant state; 0 at the line file's span lengths)
    xdot_<carriage> carriage speed, m/s            (a plant state)
    F_<carriage>   load force on a carriage, N     (a reported signal)
    r_x_<carriage> position setpoint of a carriage, m (a reference: a zone that holds its dancer)
    theta_<roll>   rotation angle of an eccentric roll, rad (a plant state when a run's scenario sets one)
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

__all__ = ["SignalKind", "Signal", "signal", "speed", "stretch", "radius", "tension", "motor_input",
           "force_input", "disturbance", "tension_reference", "SPEED_REFERENCE", "position", "carriage_speed", "carriage_force", "position_reference"]


class SignalKind(enum.Enum):
    """What a signal is; the value is its name prefix."""

    SPEED = "v"
    STRETCH = "lambda"
    RADIUS = "R"
    TENSION = "t"
    INPUT = "u"
    DISTURBANCE = "d"
    TENSION_REFERENCE = "r_t"
    SPEED_REFERENCE = "r_v"
    POSITION = "x"
    POSITION_REFERENCE = "r_x"
    CARRIAGE_SPEED = "xdot"
    CARRIAGE_FORCE = "F"
    ANGLE = "theta"

    @property
    def unit(self) -> str:
        """SI unit of the signal (``1`` for a stretch and a motor input)."""
        return _UNITS[self]

    @property
    def is_reference(self) -> bool:
        """True for a reference (a zone's tension or carriage-position setpoint, the line speed)."""
        return self in (SignalKind.TENSION_REFERENCE, SignalKind.POSITION_REFERENCE, SignalKind.SPEED_REFERENCE)

    def describe(self, element: str | None) -> str:
        """The signal in words, for headers and generated code."""
        return _WORDS[self].format(element)


_UNITS = {SignalKind.SPEED: "m/s", SignalKind.STRETCH: "1", SignalKind.RADIUS: "m", SignalKind.TENSION: "N",
          SignalKind.INPUT: "1", SignalKind.DISTURBANCE: "N m", SignalKind.TENSION_REFERENCE: "N",
          SignalKind.SPEED_REFERENCE: "m/s", SignalKind.POSITION: "m", SignalKind.POSITION_REFERENCE: "m", SignalKind.CARRIAGE_SPEED: "m/s",
          SignalKind.CARRIAGE_FORCE: "N", SignalKind.ANGLE: "rad"}
_WORDS = {SignalKind.SPEED: "surface speed of roller {}", SignalKind.STRETCH: "stretch of span {}",
          SignalKind.RADIUS: "radius of roll {}", SignalKind.TENSION: "tension of span {}",
          SignalKind.INPUT: "motor input of roller {}", SignalKind.DISTURBANCE: "torque disturbance on roller {}",
          SignalKind.TENSION_REFERENCE: "tension setpoint of span {}", SignalKind.SPEED_REFERENCE: "line speed",
          SignalKind.POSITION: "position of carriage {}", SignalKind.POSITION_REFERENCE: "position setpoint of carriage {}", SignalKind.CARRIAGE_SPEED: "speed of carriage {}",
          SignalKind.CARRIAGE_FORCE: "load force on carriage {}", SignalKind.ANGLE: "rotation angle of roll {}"}
# longest prefix first: "r_t_" before "t_"
_PREFIXES = sorted((k for k in SignalKind if k is not SignalKind.SPEED_REFERENCE), key=lambda k: -len(k.value))


@dataclass(frozen=True)
class Signal:
    """A signal: its kind and the element (roller, span or roll name) it belongs to.

    Attributes
    ----------
    kind : SignalKind
    element : str or None
        The roller, span or roll; None for the line-speed reference.
    """

    kind: SignalKind
    element: str | None = None

    def __post_init__(self) -> None:
        if (self.element is None) != (self.kind is SignalKind.SPEED_REFERENCE):
            raise ValueError(f"a {self.kind.name.lower()} signal {'has no' if self.element else 'needs an'} element")

    @property
    def name(self) -> str:
        """The text name (``t_s1``, ``r_v``)."""
        return self.kind.value if self.element is None else f"{self.kind.value}_{self.element}"

    @property
    def unit(self) -> str:
        return self.kind.unit

    @property
    def description(self) -> str:
        return self.kind.describe(self.element)

    def __str__(self) -> str:
        return self.name


@functools.lru_cache(maxsize=4096)
def signal(name: str) -> Signal:
    """The :class:`Signal` of a text name.

    Raises
    ------
    ValueError
        For a name that is no signal of the convention (module doc), naming it.
    """
    if name == SignalKind.SPEED_REFERENCE.value:
        return Signal(SignalKind.SPEED_REFERENCE)
    for kind in _PREFIXES:
        prefix = kind.value + "_"
        if name.startswith(prefix) and len(name) > len(prefix):
            return Signal(kind, name[len(prefix):])
    raise ValueError(f"{name!r} is not a signal name (v_<roller>, lambda_<span>, R_<roll>, t_<span>, "
                     "u_<roller>, d_<roller>, r_t_<span>, x_<carriage>, xdot_<carriage>, F_<carriage>, r_x_<carriage>, theta_<roll> or r_v)")


def speed(roller: str) -> str:
    """``v_<roller>``."""
    return Signal(SignalKind.SPEED, roller).name


def stretch(span: str) -> str:
    """``lambda_<span>``."""
    return Signal(SignalKind.STRETCH, span).name


def radius(roll: str) -> str:
    """``R_<roll>``."""
    return Signal(SignalKind.RADIUS, roll).name


def tension(span: str) -> str:
    """``t_<span>``."""
    return Signal(SignalKind.TENSION, span).name


def motor_input(roller: str) -> str:
    """``u_<roller>``."""
    return Signal(SignalKind.INPUT, roller).name


def force_input(carriage: str) -> str:
    """``u_<carriage>``: the input of an actuated carriage (names are unique across rollers,
    spans and carriages, so it cannot clash with a motor's)."""
    return Signal(SignalKind.INPUT, carriage).name


def disturbance(roller: str) -> str:
    """``d_<roller>``."""
    return Signal(SignalKind.DISTURBANCE, roller).name


def tension_reference(span: str) -> str:
    """``r_t_<span>``."""
    return Signal(SignalKind.TENSION_REFERENCE, span).name


def position(carriage: str) -> str:
    """``x_<carriage>``."""
    return Signal(SignalKind.POSITION, carriage).name


def position_reference(carriage: str) -> str:
    """``r_x_<carriage>``."""
    return Signal(SignalKind.POSITION_REFERENCE, carriage).name


def carriage_speed(carriage: str) -> str:
    """``xdot_<carriage>``."""
    return Signal(SignalKind.CARRIAGE_SPEED, carriage).name


def carriage_force(carriage: str) -> str:
    """``F_<carriage>``."""
    return Signal(SignalKind.CARRIAGE_FORCE, carriage).name


SPEED_REFERENCE: str = SignalKind.SPEED_REFERENCE.value
"""``r_v``, the line-speed reference."""
