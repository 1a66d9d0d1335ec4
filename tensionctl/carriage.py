"""Moving rollers: a carriage that travels along one axis and lengthens the spans it carries.

One concept serves dancers and accumulators (festoons).  A carriage at position ``x`` (m; 0 at
the span lengths of the line file) lengthens each of its spans to ``L_j + g x`` (``g`` the
geometry factor: 1 for spans parallel to the travel, ``cos θ`` for inclined ones) and moves at
``ẋ``, which adds ``ℓ̇_p = g ẋ`` to each span's stretch rate (paper Eq. 12's moving-roller term;
the mass balance holds for a moving roller as it stands, MODEL.md).  Newton's law on the carriage
(Pagilla, Siraskar & Dwivedula 2007, "Decentralized control of web processing lines";
Kuhm & Knittel 2010 for the festoon)::

    m ẍ = F - g Σ_j t_j - c ẋ - k x,        F = F0 + η u

with ``F0`` the preload (weights, a spring's preload, a cylinder at constant pressure) and, on an
*actuated* carriage (an active dancer: a force actuator such as a voice coil, a linear motor or a
servo-valve cylinder; Dwivedula & Pagilla 2008), ``η u`` the actuator's force for the input
``u_<carriage>`` (``η`` the force gain, N per unit input; ``u = 0`` at steady state, so the
operating point is the passive carriage's).

A dancer is a carriage with two spans (before and after its roller), a festoon with N strands a
carriage with N spans.  The rollers on a carriage are ordinary idle or driven rollers (their
inertia and friction as for any roller; the carriage's mass includes them).  At steady state
``g Σ t_j = F0 - k x``: the load sets the tension of the carriage's spans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import LineError
from .signals import Signal, SignalKind

__all__ = ["Carriage"]


def _in_range(path: str, value: float, low: float, high: float, unit: str, *, zero: bool = False) -> None:
    """``low <= value <= high`` (``zero``: 0 allowed too), else a :class:`LineError` naming the range:
    the bounds admit every real dancer and festoon and refuse values whose products overflow or
    make the carriage's mode far stiffer than any line (a 1e-300 kg carriage)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LineError(path, f"must be a finite number (got {value!r})")
    if zero and value == 0:
        return
    if not low <= value <= high:
        span = f"between {low:g} and {high:g} {unit}".rstrip()
        raise LineError(path, f"must be {'0 or ' if zero else ''}{span} (got {value!r})")


@dataclass(frozen=True)
class Carriage:
    """A carriage carrying one or more rollers (a dancer, a festoon accumulator).

    Attributes
    ----------
    name : str
        Unique name (letters, digits, ``_``, ``-``); its states are ``x_<name>`` (m) and
        ``xdot_<name>`` (m/s).
    spans : tuple of str
        Names of the consecutive spans it lengthens (a dancer: the two spans around its roller).
    mass : float
        Moving mass m, kg: carriage plus the rollers on it (their rotational inertia is the
        rollers' own).
    damping : float
        Viscous damping c of the carriage's guide (and of a cylinder), N s/m (>= 0).
    preload : float
        Load F0 pushing towards longer spans, N: weights, a spring's preload, or a pneumatic
        cylinder at constant pressure.  At steady state ``g Σ t_j = F0 - k x``.
    stroke : tuple of float
        ``(x_min, x_max)``, m: the travel between its end stops, holding ``x = 0``.  Reaching an
        end stop is an event of a run, never a silent clip.
    stiffness : float
        Spring rate k, N/m (>= 0; 0 for weights or a cylinder).
    geometry : float
        Lengthening g of each span per unit of travel (0 < g <= 1; 1 for spans parallel to the
        travel); each span's tension pulls the carriage back with ``g t_j``.
    position : float or None
        Position setpoint, m (the classical dancer-position loop: the zone's drive holds the
        carriage here while the load sets the tension).  None: the carriage floats at
        ``x = (F0 - g Σ t_j)/k`` given the zone's tension setpoint (a spring-loaded dancer; needs
        ``stiffness > 0``).
    force_gain : float or None
        Force gain η of the carriage's actuator, N per unit input: the load is
        ``F = F0 + η u_<name>``.  None (the default): a passive carriage, no input.
    force_limit : float or None
        The largest force the actuator gives, N (``|η u| <= force_limit``; its rating: a
        cylinder's area times its pressure range, a voice coil's peak force).  Given with
        ``force_gain`` and only with it; controllers clip ``u_<name>`` at ``force_limit / η``.
    """

    name: str
    spans: tuple[str, ...]
    mass: float
    damping: float
    preload: float
    stroke: tuple[float, float]
    stiffness: float = 0.0
    geometry: float = 1.0
    position: float | None = None
    force_gain: float | None = None
    force_limit: float | None = None

    def __post_init__(self) -> None:
        from .line import _check_name  # the line's name rule (line imports this module)

        _check_name("name", self.name)
        object.__setattr__(self, "spans", tuple(self.spans))
        if not self.spans:
            raise LineError("spans", "a carriage carries at least one span")
        if len(set(self.spans)) != len(self.spans):
            raise LineError("spans", f"a span is listed twice ({', '.join(self.spans)})")
        _in_range("mass", self.mass, 1e-4, 1e6, "kg")  # a 0.1 g dancer arm to a 1000 t festoon carriage
        _in_range("damping", self.damping, 1e-9, 1e9, "N s/m", zero=True)
        _in_range("preload", self.preload, 1e-6, 1e8, "N")  # the spans' strain check bounds it against the web
        _in_range("stiffness", self.stiffness, 1e-6, 1e10, "N/m", zero=True)
        _in_range("geometry", self.geometry, 1e-3, 1.0, "")  # cos of the strands' angle to the travel
        stroke = tuple(self.stroke)
        if len(stroke) != 2:
            raise LineError("stroke", f"must be [x_min, x_max] in m (got {len(stroke)} values)")
        for k, v in enumerate(stroke):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > 1e3:
                raise LineError(f"stroke[{k}]", f"must be a finite number of metres, at most 1000 in size (got {v!r})")
        lo, hi = (float(v) for v in stroke)
        if not lo <= 0.0 <= hi or not lo < hi:
            raise LineError("stroke", f"[{lo:g}, {hi:g}] m must hold x = 0 (the span lengths of the line file) "
                            "with x_min < x_max")
        object.__setattr__(self, "stroke", (lo, hi))
        if self.position is not None:
            p = self.position
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p):
                raise LineError("position", f"must be a finite number of metres (got {p!r})")
            if not lo < p < hi:
                raise LineError("position", f"setpoint {p:g} m is not inside the stroke [{lo:g}, {hi:g}] m")
            object.__setattr__(self, "position", float(p))
        self._check_actuator()

    def _check_actuator(self) -> None:
        """``force_gain`` and ``force_limit`` come together, finite and positive (a negative gain
        is a sign convention the file should not carry: F pushes towards longer spans)."""
        if (self.force_gain is None) != (self.force_limit is None):
            given, missing = ("force_gain", "force_limit") if self.force_limit is None else ("force_limit", "force_gain")
            raise LineError(missing, f"an actuated carriage needs both force_gain and force_limit ({given} is given, "
                            f"{missing} is not); a passive carriage has neither")
        if self.force_gain is None:
            return
        _in_range("force_gain", self.force_gain, 1e-9, 1e9, "N per unit input")
        _in_range("force_limit", self.force_limit, 1e-6, 1e8, "N")
        object.__setattr__(self, "force_gain", float(self.force_gain))
        object.__setattr__(self, "force_limit", float(self.force_limit))

    @property
    def states(self) -> tuple[Signal, ...]:
        """The plant states this carriage declares: its position and its speed."""
        return (Signal(SignalKind.POSITION, self.name), Signal(SignalKind.CARRIAGE_SPEED, self.name))

    @property
    def actuated(self) -> bool:
        """True for a carriage with a force actuator (:attr:`force_gain` given): it has an input."""
        return self.force_gain is not None

    @property
    def input_limit(self) -> float:
        """The largest ``|u_<name>|``, in input units: ``force_limit / force_gain``.

        Raises
        ------
        ValueError
            For a passive carriage (it has no input).
        """
        if self.force_gain is None or self.force_limit is None:
            raise ValueError(f"carriage {self.name!r} is passive: it has no input")
        return self.force_limit / self.force_gain

    @property
    def position_controlled(self) -> bool:
        """True when the zone holds the carriage at :attr:`position` (the load sets the tension)."""
        return self.position is not None
