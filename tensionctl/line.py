"""Physical description of a roll-to-roll line: web, rollers, spans and tension zones.

Indexing follows the paper with 0-based spans: rollers ``0..n`` in web order (0 is the
unwind roll, ``n`` the rewind roll), and span ``j`` (``0..n-1``) is the free web between
roller ``j`` and roller ``j + 1`` (the paper's span ``j + 1``).

Every element is a frozen dataclass that checks its own values; :class:`Line` checks the
topology (roller kinds, span count, master, one tension setpoint per zone, positive steady
tension everywhere).  Errors are :class:`~tensionctl.errors.LineError` with a field path.
Lines are usually read from YAML with :func:`tensionctl.load_line`; they can be built in
code as well (``Line(name=..., web=Web(...), ...)``).
"""

from __future__ import annotations

import enum
import functools
import math
import re
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable, Mapping, NamedTuple

import numpy as np
from scipy.optimize import brentq

from . import equations as eq
from .carriage import Carriage
from .errors import LineError, shorten
from .layout import PlantLayout
from .signals import Signal, SignalKind
from .materials import MaterialKind, MaterialLaw, material_law

__all__ = ["Carriage", "RollerKind", "RollEquation", "Transport", "ZoneKind", "Web", "Roller", "Span", "Zone", "Line", "Range", "RANGES",
           "MAX_NAME_LENGTH", "MAX_ROLLERS", "STRAIN_RANGE",
           "RELAXATION_RANGE"]

_NAME = re.compile(r"^[A-Za-z0-9_-]+$")

MAX_NAME_LENGTH = 64
"""Longest name of a line, roller or span (signal names are built from them)."""

MAX_ROLLERS = 1000
"""Most rollers a line may have (the longest real lines, festoons and dryer sections
included, have a few hundred)."""


class Range(NamedTuple):
    """Plausible values of one physical input: ``low <= value <= high`` (``zero``: 0 also allowed)."""

    low: float
    high: float
    unit: str
    why: str
    zero: bool = False

    def text(self) -> str:
        span = f"between {_num(self.low)} and {_num(self.high)} {self.unit}".rstrip()  # a ratio has no unit
        return f"must be 0 or {span}" if self.zero else f"must be {span}"


def _num(x: float) -> str:
    """``1e-4``, ``0.1``, ``20``, ``1e12``: a bound as a person writes it."""
    if x == 0 or not math.isfinite(x) or 1e-2 <= abs(x) < 1e3:
        return f"{x:g}"
    mantissa, exponent = f"{x:.6e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


_RADIUS = Range(1e-4, 10.0, "m", "0.1 mm (fine wire and fibre guides) to 10 m (Yankee dryers are under 3 m, "
                "jumbo reels about 2 m in radius)")

RANGES: dict[str, Range] = {
    "youngs_modulus": Range(1e3, 1e12, "Pa", "soft gels and foams (kPa) to diamond and graphene (about 1 TPa), "
                            "the stiffest solids"),
    "width": Range(1e-4, 20.0, "m", "0.1 mm ribbons to twice the widest paper and film machines (about 10 m)"),
    "thickness": Range(1e-7, 0.1, "m", "0.1 um (free-standing films start at about 0.5 um) to 10 cm"),
    "density": Range(1.0, 3e4, "kg/m3", "silica aerogel (a few kg/m3) to above osmium (22 600 kg/m3)"),
    "speed": Range(1e-5, 200.0, "m/s", "0.6 mm/min (slow coating lines) to twice the fastest wire drawing "
                   "(about 100 m/s; paper machines run below 40 m/s)"),
    "wound_tension": Range(0.0, 1e7, "N", "as a tension setpoint; 0 (no tension wound in, the default) allowed"),
    "radius": _RADIUS,
    "core_radius": _RADIUS,
    "full_radius": _RADIUS,
    "inertia": Range(1e-9, 1e7, "kg m2", "a 5 mm steel guide pin 20 mm long has 1e-8, a Yankee dryer about 1e6. "
                     "The fastest mode grows as 1/sqrt(J): at 1e-9 the shipped lines need 1e6-1e7 integration "
                     "steps per simulated second, at 1e-12 thirty times more"),
    "friction": Range(1e-15, 1e4, "N m s/rad", "0 is a frictionless roller (valid: the physical model works, the "
                      "paper's scaled form does not exist); a positive value below 1e-15 is no real bearing (write "
                      "0) and makes the scaling, which divides by it, overflow", zero=True),
    "torque_gain": Range(1e-6, 1e7, "N m per unit input", "torque per unit input: micro drives commanded in N m "
                         "(1e-6) to the largest reel drives at a normalised input (about 1e6 N m)"),
    "rated_torque": Range(1e-6, 1e7, "N m", "rated torque of the motor (motor side): micro drives (1e-6 N m) to the "
                          "largest reel and mill drives (about 1e6 N m)"),
    "rated_speed": Range(1e-3, 1e5, "rad/s", "rated speed of the motor (motor side, rad/s: 1 rpm = 2 pi/60 rad/s): "
                         "direct-drive torque motors at a few rpm to spindles at about 100 000 rpm (1e4 rad/s)"),
    "gear_ratio": Range(1e-3, 1e4, "", "motor revolutions per roller revolution: step-up gears (below 1) to worm and "
                        "multi-stage gearboxes (about 1000:1)"),
    "length": Range(1e-3, 1e3, "m", "1 mm between nip rollers to 1 km (festoons and ovens are at most a few 100 m)"),
    "tension": Range(1e-6, 1e7, "N", "0.1 mg of force (below any load cell; fine fibres run at 1e-2) to 10 MN "
                     "(steel strip lines: about 1 MN); the strain check bounds it against the web"),
    "load_cell_gain": Range(0.5, 2.0, "", "a load cell's calibration, its reading over the true tension (1, the "
                            "default, is a perfect cell): a cell off by a factor of 2 either way is broken, not "
                            "miscalibrated (field cells drift by a few per cent)"),
    "damping": Range(1e-12, 1e14, "N s", "Kelvin-Voigt damping c of the web (0, the default, is elastic): the "
                     "relaxation time c/(E A) check bounds it against the web (at most 100 s; films and nonwovens "
                     "measure from milliseconds to some tens of seconds); 1e14 is the stiffest web (E A about 2e12 N) "
                     "at 50 s; a positive value below 1e-12 is no measurable damping (write 0)", zero=True),
}
"""The documented plausibility range of every physical input (README, *Plausible values*):
each admits every real line with room to spare, and refuses values such as 1e308 or 1e-308
whose products and quotients overflow or vanish in the model."""

RELAXATION_RANGE = Range(0.0, 100.0, "s", "relaxation time c / (E A) of a damped web: viscoelastic films and "
                         "nonwovens measure from milliseconds to some tens of seconds; beyond 100 s the damping would "
                         "dominate the elastic tension on every line time scale", zero=True)
"""Plausible relaxation time of the web's Kelvin-Voigt damping (a cross-field check of :class:`Web`)."""

STRAIN_RANGE = Range(1e-9, 10.0, "", "tension / (E A) of every span at the operating point: below 1e-9 the stretch "
                     "is 1 to double precision (16 digits) and the tension is lost; above 1000 % no web holds")


class RollerKind(str, enum.Enum):
    """What a roller is: the unwind roll, an idle roller, a driven roller, the rewind roll."""

    UNWIND = "unwind"
    IDLE = "idle"
    DRIVEN = "driven"
    REWIND = "rewind"


class Transport(str, enum.Enum):
    """Span model for the stretch dynamics.

    ``MASS_BALANCE``
        The classical span model (Whitworth and Shelton; Brandenburg; Koç et al. 2002),
        ``λ̇ = (λ/L) (v_i - v_{i-1} λ_i / λ_{i-1})``: web that enters a span carries the stretch
        of the span upstream, so a held speed difference gives a steady tension.  The default.
    ``KINEMATIC``
        The paper's Eq. 12, ``λ̇/λ = (v_i - v_{i-1}) / L``: follows a fixed piece of material
        and misses the web that enters and leaves the span, so a held speed difference makes the
        stretch grow as ``λ0 exp(Δv t / L)`` with no steady state; the high-frequency limit of the
        mass balance.
    """

    KINEMATIC = "kinematic"
    MASS_BALANCE = "mass-balance"


class RollEquation(str, enum.Enum):
    """Momentum balance of a roll whose radius changes as it winds.

    ``MOMENTUM``
        The control-volume balance ``J dω/dt = Σ τ`` (Shelton; Whitworth; Pagilla et al.;
        MapleSim's Web Handling Library): the web leaving (joining) the roll at its surface
        speed carries away (brings) the angular momentum ``ρ b h R v²`` that cancels the
        ``J̇ ω`` term.  With ``v = ω R``: ``J v̇ = R Σ τ + J v Ṙ / R``.  The default.
    ``PAPER``
        The paper's Eqs. 1 and 4 as printed (and Koç et al. 2002), ``d(J ω)/dt = Σ τ``:
        ``J v̇ = R Σ τ + J v Ṙ / R - J̇ v``, ``J̇ = 2π ρ b R³ Ṙ``; a free roll (no torque,
        tension or friction) spins up at ``ρ b h R v² / J``.
    """

    MOMENTUM = "momentum"
    PAPER = "paper"


class ZoneKind(str, enum.Enum):
    """Role of a tension zone in the line."""

    UNWIND = "unwind"
    MASTER = "master"
    PROCESS = "process"
    REWIND = "rewind"


def _check_number(path: str, value: float, *, positive: bool = True, key: str | None = None) -> None:
    """Raise LineError unless ``value`` is finite and > 0 (or >= 0), and inside ``RANGES[key]``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LineError(path, f"must be a number (got {shorten(value)})")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int beyond a double's range
        raise LineError(path, f"must be a number of magnitude below about 1.8e308 (got {shorten(value)})") from None
    if not finite:
        raise LineError(path, f"must be finite (got {value!r})")
    if positive and value <= 0:
        raise LineError(path, f"must be positive (got {shorten(value)})")
    if not positive and value < 0:
        raise LineError(path, f"must not be negative (got {shorten(value)})")
    if key is not None:
        r = RANGES[key]
        if not (r.low <= value <= r.high or (r.zero and value == 0)):
            raise LineError(path, f"{r.text()} (got {shorten(value)})")


def _check_name(path: str, name: str) -> None:
    if not isinstance(name, str) or not _NAME.fullmatch(name):  # match() would let a trailing newline through
        raise LineError(path, f"name must be letters, digits, '_' and '-' only (got {shorten(name)})")
    if len(name) > MAX_NAME_LENGTH:
        raise LineError(path, f"name must be at most {MAX_NAME_LENGTH} characters (got {len(name)}: {shorten(name, 40)})")


def _names(names: Iterable[str], most: int = 8) -> str:
    """``a, b, c`` for a message; a long list is cut after ``most`` names."""
    names = list(names)
    text = ", ".join(names[:most])
    return text + f", ... ({len(names)} in all)" if len(names) > most else text


@dataclass(frozen=True)
class Web:
    """The web material and its cross-section.

    Attributes
    ----------
    material : MaterialKind
        Material law of the plant: ``neo-hookean`` (paper Eq. 17) or ``hookean`` (Eq. 18).
    youngs_modulus : float
        Young's modulus E, Pa.  For the Neo-Hookean law the shear modulus is G = E/3.
    width : float
        Web width b_w, m.
    thickness : float
        Web thickness h_w, m.
    density : float
        Web density ρ_w, kg/m³ (enters the wound-roll inertia).
    damping : float
        Kelvin-Voigt damping c, N s (tension per unit stretch rate, >= 0; default 0, an elastic
        web).  A stretched span carries ``t = law(λ) + c λ̇/λ`` (clipped at 0: a web cannot
        push); its relaxation time ``c / (E A)`` must be at most :data:`RELAXATION_RANGE` high.
    """

    material: MaterialKind
    youngs_modulus: float
    width: float
    thickness: float
    density: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "material", MaterialKind(self.material))
        except ValueError:
            allowed = ", ".join(k.value for k in MaterialKind)
            raise LineError("material", f"unknown material {shorten(self.material)}; expected one of: {allowed}") from None
        for name in ("youngs_modulus", "width", "thickness", "density"):
            _check_number(name, getattr(self, name), key=name)
        _check_number("damping", self.damping, positive=False, key="damping")
        object.__setattr__(self, "damping", float(self.damping))
        tau = self.relaxation_time
        if tau > RELAXATION_RANGE.high:
            raise LineError("damping", f"relaxation time c/(E A) = {tau:.4g} s (E A = {self.youngs_modulus * self.area:.4g} "
                            f"N) is above {_num(RELAXATION_RANGE.high)} s: check the damping, the modulus and the "
                            f"web's width and thickness (got {shorten(self.damping)})")

    @property
    def area(self) -> float:
        """Undeformed cross-section A = b_w h_w, m²."""
        return self.width * self.thickness

    @property
    def relaxation_time(self) -> float:
        """Kelvin-Voigt relaxation (retardation) time ``c / (E A)``, s; 0 for an elastic web."""
        return self.damping / (self.youngs_modulus * self.area)

    def law(self, material: MaterialKind | str | None = None) -> MaterialLaw:
        """The material law of this web (or of ``material`` with this web's E and A)."""
        return material_law(self.material if material is None else material, self.youngs_modulus, self.area)


@dataclass(frozen=True)
class Roller:
    """One roller or roll.

    Attributes
    ----------
    name : str
        Unique name (letters, digits, ``_``, ``-``).
    kind : RollerKind
        ``unwind``, ``idle``, ``driven`` or ``rewind``.
    radius : float
        Radius R, m.  For the unwind and rewind rolls the current radius of the wound roll.
    inertia : float
        Moment of inertia J, kg m².  For the unwind and rewind rolls the core plus motor
        inertia J_c; the wound web's inertia is added from the current radius.
    friction : float
        Viscous bearing friction b_f, N m s/rad (>= 0).  The paper's scaling divides by it.
    torque_gain : float or None
        Motor gain η: torque = η u, N m per unit input.  1 by default for driven rollers and
        rolls; an idle roller has no motor and takes none.
    core_radius : float or None
        Core radius r_c, m (unwind and rewind only, required there).
    full_radius : float or None
        Radius of a full roll, m (unwind and rewind only).  Default: the unwind's current
        radius; for the rewind the radius that holds all the web of the full unwind roll.
    rated_torque : float or None
        Rated torque of the roller's motor, N m, motor side (driven rollers and rolls only,
        optional; given together with ``rated_speed``): the torque base of the drive's per-unit
        parameters (:mod:`tensionctl.export.units`).  Not used by the model.
    rated_speed : float or None
        Rated speed of the motor, rad/s, motor side (with ``rated_torque``): the speed base.
    gear_ratio : float or None
        Motor revolutions per roller revolution (an ideal gearbox: roller torque = gear_ratio ×
        motor torque, motor speed = gear_ratio × roller angular speed); 1 by default for driven
        rollers and rolls, none on idle rollers.  ``torque_gain`` stays the roller-side torque
        per unit input: the model does not use the gear ratio.
    """

    name: str
    kind: RollerKind
    radius: float
    inertia: float
    friction: float
    torque_gain: float | None = None
    core_radius: float | None = None
    full_radius: float | None = None
    rated_torque: float | None = None
    rated_speed: float | None = None
    gear_ratio: float | None = None

    def __post_init__(self) -> None:
        _check_name("name", self.name)
        try:
            object.__setattr__(self, "kind", RollerKind(self.kind))
        except ValueError:
            allowed = ", ".join(k.value for k in RollerKind)
            raise LineError("kind", f"unknown roller kind {shorten(self.kind)}; expected one of: {allowed}") from None
        _check_number("radius", self.radius, key="radius")
        _check_number("inertia", self.inertia, key="inertia")
        _check_number("friction", self.friction, positive=False, key="friction")
        if self.kind is RollerKind.IDLE:
            if self.torque_gain is not None:
                raise LineError("torque_gain", "an idle roller has no motor; remove torque_gain or make it driven")
        elif self.torque_gain is None:
            object.__setattr__(self, "torque_gain", 1.0)
        else:
            _check_number("torque_gain", self.torque_gain, key="torque_gain")
        self._check_drive()
        if self.is_roll:
            if self.core_radius is None:
                raise LineError("core_radius", f"required for the {self.kind.value} roll")
            _check_number("core_radius", self.core_radius, key="core_radius")
            if self.radius < self.core_radius:
                raise LineError("radius", f"roll radius {self.radius} m is below its core radius {self.core_radius} m")
            if self.full_radius is not None:
                _check_number("full_radius", self.full_radius, key="full_radius")
                if self.radius > self.full_radius:
                    raise LineError("radius", f"roll radius {self.radius} m is above its full radius {self.full_radius} m")
        else:
            for key in ("core_radius", "full_radius"):
                if getattr(self, key) is not None:
                    raise LineError(key, f"only the unwind and rewind rolls have a {key} (this roller is {self.kind.value})")

    def _check_drive(self) -> None:
        """The drive's ratings and gearbox: none on an idle roller; rated torque and speed together."""
        keys = ("rated_torque", "rated_speed", "gear_ratio")
        if self.kind is RollerKind.IDLE:
            for key in keys:
                if getattr(self, key) is not None:
                    raise LineError(key, f"an idle roller has no motor; remove {key} or make it driven")
            return
        if self.gear_ratio is None:
            object.__setattr__(self, "gear_ratio", 1.0)
        for key in keys:
            if getattr(self, key) is not None:
                _check_number(key, getattr(self, key), key=key)
        for key, other in (("rated_torque", "rated_speed"), ("rated_speed", "rated_torque")):
            if getattr(self, key) is not None and getattr(self, other) is None:
                raise LineError(other, f"required with {key}: the drive's per-unit parameters need both bases")

    @property
    def rated(self) -> bool:
        """The drive has rated torque and speed (its per-unit parameters can be given)."""
        return self.rated_torque is not None and self.rated_speed is not None

    @property
    def is_roll(self) -> bool:
        """True for the unwind and rewind rolls (time-varying radius and inertia)."""
        return self.kind in (RollerKind.UNWIND, RollerKind.REWIND)

    @property
    def is_driven(self) -> bool:
        """True for rollers with a torque input (driven rollers and both rolls)."""
        return self.kind is not RollerKind.IDLE

    @property
    def states(self) -> tuple[Signal, ...]:
        """The plant states this roller declares: its surface speed, and a roll its radius."""
        own = (Signal(SignalKind.SPEED, self.name),)
        return own + ((Signal(SignalKind.RADIUS, self.name),) if self.is_roll else ())


@dataclass(frozen=True)
class Span:
    """A free span of web between two consecutive rollers.

    Attributes
    ----------
    name : str
        Unique name.
    length : float
        Geometric span length L, m (constant: rollers do not move).
    tension : float or None
        Tension setpoint t, N, on the zone's load-cell span; exactly one span per tension
        zone has one.  The other spans of the zone take their steady-state value.
    load_cell_gain : float
        The span's load cell reads ``load_cell_gain * t`` (dimensionless; 1, the default, is a
        perfect cell; :data:`RANGES` bounds it to [0.5, 2]): a calibration error.  Only the
        verification side sees it (the simulator's measurements, the linear margins of
        :func:`tensionctl.analysis.loop_model.loop_model`); a design is made as if the cell
        were perfect, as a designer who does not know the error would.
    """

    name: str
    length: float
    tension: float | None = None
    load_cell_gain: float = 1.0

    def __post_init__(self) -> None:
        _check_name("name", self.name)
        _check_number("length", self.length, key="length")
        if self.tension is not None:
            _check_number("tension", self.tension, key="tension")
        _check_number("load_cell_gain", self.load_cell_gain, key="load_cell_gain")

    @property
    def states(self) -> tuple[Signal, ...]:
        """The plant state this span declares: its stretch."""
        return (Signal(SignalKind.STRETCH, self.name),)


@dataclass(frozen=True)
class Zone:
    """A tension zone: the web between two consecutive driven rollers and its owner.

    Driven rollers upstream of the master own the spans downstream of them up to the next
    driven roller; those downstream of the master own the spans upstream of them back to
    the previous driven roller; the master speed roller owns no tension (MODEL.md).

    Attributes
    ----------
    name : str
        Name of the owning driven roller (zones are named by their actuator).
    kind : ZoneKind
        ``unwind``, ``master``, ``process`` or ``rewind``.
    roller : int
        Index of the owning driven roller.
    spans : tuple of int
        Indices of the spans in the zone, in web order (empty for the master).
    idlers : tuple of int
        Indices of the idle rollers inside the zone, in web order.
    setpoint_span : int or None
        Index of the span that carries the zone's setpoint and load cell (None for the master,
        and for a zone whose carriage is held at a position: its load sets the tension).
    carriage : int or None
        Index in :attr:`Line.carriages` of the carriage on the zone's spans, if any.
    """

    name: str
    kind: ZoneKind
    roller: int
    spans: tuple[int, ...]
    idlers: tuple[int, ...]
    setpoint_span: int | None
    carriage: int | None = None

    @property
    def is_master(self) -> bool:
        """True for the master speed zone."""
        return self.kind is ZoneKind.MASTER


def _upstream_tension(roller: "Roller", k: int, t_down: float, idler_speed: Callable[[int, float], float]) -> float:
    """Solve ``t = t_down - b_f v_k(t) / R²`` for the tension upstream of idle roller ``k``.

    The residual ``t - t_down + b_f v_k(t)/R²`` grows with ``t`` (a roller after a more
    stretched span runs no slower), so the root is bracketed by (0, t_down].  Returns a
    value <= 0 when even a slack span could not balance the drag.
    """
    drag = roller.friction / roller.radius**2

    def residual(t: float) -> float:
        return t - t_down + drag * idler_speed(k, t)

    at_zero = residual(0.0)
    if at_zero >= 0:
        return -at_zero if at_zero > 0 else 0.0
    if residual(t_down) <= 0:  # frictionless idler
        return t_down
    return float(brentq(residual, 0.0, t_down, xtol=1e-16 * t_down, rtol=4 * np.finfo(float).eps))


def _propagate(line: "Line", zone: Zone, s: int, t_s: float, idler_speed: Callable[[int, float], float],
               t: np.ndarray) -> None:
    """Fill ``t`` over ``zone``'s spans from span ``s`` at tension ``t_s`` across the idlers."""
    t[s] = t_s
    for j in range(s + 1, zone.spans[-1] + 1):  # downstream: explicit
        r = line.rollers[j]
        t[j] = t[j - 1] + r.friction * idler_speed(j, t[j - 1]) / r.radius**2
    for j in range(s - 1, zone.spans[0] - 1, -1):  # upstream: implicit in t[j]
        t[j] = _upstream_tension(line.rollers[j + 1], j + 1, t[j + 1], idler_speed)
        if t[j] <= 0:
            t[zone.spans[0] : j] = t[j]
            break


def carriage_load(carriage: Carriage) -> float:
    """What the carriage's spans carry at its steady position, N: ``F0 - k x`` with ``x`` the
    position setpoint (``g Σ t_j`` equals it at rest)."""
    return carriage.preload - carriage.stiffness * (carriage.position or 0.0)


def _held_zone_tensions(line: "Line", zone: Zone, idler_speed: Callable[[int, float], float],
                        t: np.ndarray) -> None:
    """Steady tensions of a zone whose carriage is held at its position setpoint: the zone's
    tensions (propagated across its idlers) such that ``g Σ t_j = F0 - k x`` over the carriage's
    spans.  Raises :class:`LineError` when the load cannot carry the idlers' drag."""
    c = line.carriages[zone.carriage]
    spans = [line.span_index(n) for n in c.spans]
    anchor = spans[0]
    target = carriage_load(c) / c.geometry

    def excess(t_a: float) -> float:
        _propagate(line, zone, anchor, t_a, idler_speed, t)
        return float(sum(t[j] for j in spans)) - target

    # Σ t_j grows with t_a; at t_a -> 0 it is at most the drags, at t_a = target at least target
    lo, hi = 1e-12 * target, target
    k = line.carriages.index(c)
    if excess(lo) >= 0 or not np.all(t[list(zone.spans)] > 0):
        _propagate(line, zone, anchor, lo, idler_speed, t)
        raise LineError(f"line.carriages[{k}].preload",
                        f"carriage {c.name!r}: its load F0 - k x = {carriage_load(c):.6g} N cannot carry the drag of "
                        f"the idlers in zone {zone.name!r} (the web would go slack): it needs more than "
                        f"{c.geometry * float(sum(max(t[j], 0.0) for j in spans)):.4g} N")
    while excess(hi) < 0:
        hi *= 2.0
    t_a = brentq(excess, lo, hi, xtol=1e-16 * target, rtol=4 * np.finfo(float).eps)
    _propagate(line, zone, anchor, t_a, idler_speed, t)


def steady_tensions(line: "Line", idler_speed: Callable[[int, float], float]) -> np.ndarray:
    """Steady span tensions of every zone, propagated from its setpoint across the idlers.

    Across an idle roller ``k`` (between spans ``k-1`` and ``k``) the steady roller equation
    (paper Eq. 3 with u = 0) gives ``t_k = t_{k-1} + b_fk v_k / R_k²``.  A zone whose carriage
    is held at a position (:attr:`Carriage.position`) takes the tensions that its load balances,
    ``g Σ t_j = F0 - k x`` over the carriage's spans.

    Parameters
    ----------
    line : Line
    idler_speed : callable ``(k, t_upstream) -> v_k``
        Steady surface speed of idle roller ``k`` (m/s) given the tension of the span just
        upstream of it (the mass-balance model makes the speed depend on that span's stretch).

    Returns
    -------
    ndarray, shape (n_spans,)
        Tensions, N.  A value <= 0 marks a span that would go slack; callers decide.
    """
    t = np.full(len(line.spans), np.nan)
    for zone in line.zones:
        if zone.setpoint_span is not None:
            _propagate(line, zone, zone.setpoint_span, line.spans[zone.setpoint_span].tension, idler_speed, t)
        elif zone.carriage is not None:
            _held_zone_tensions(line, zone, idler_speed, t)
    return t


def carriage_positions(line: "Line", tensions: np.ndarray) -> np.ndarray:
    """Steady position of every carriage, m: its setpoint, or for a floating (spring-loaded) one
    ``x = (F0 - g Σ t_j)/k`` at the span tensions ``tensions`` (N)."""
    x = np.zeros(len(line.carriages))
    for k, c in enumerate(line.carriages):
        if c.position is not None:
            x[k] = c.position
        else:
            x[k] = (c.preload - c.geometry * sum(tensions[line.span_index(n)] for n in c.spans)) / c.stiffness
    return x


@dataclass(frozen=True)
class Line:
    """A roll-to-roll line: web, rollers in web order, spans between them, tension zones.

    Attributes
    ----------
    name : str
        Name of the line.
    web : Web
        Web material and cross-section.
    speed : float
        Line speed v_ref, m/s: the master roller's steady surface speed.
    rollers : tuple of Roller
        Rollers in web order; the first is the unwind roll, the last the rewind roll.
    spans : tuple of Span
        One fewer than rollers; span ``j`` lies between rollers ``j`` and ``j + 1``.
    transport : Transport
        Span model: ``mass-balance`` (classical, default) or ``kinematic`` (paper Eq. 12).
    wound_tension : float
        Tension wound into the unwind roll, N (>= 0): the stretch of the web entering the
        first span in the mass-balance model.  Unused by the kinematic model.
    master : str or None
        Name of the speed-controlled roller; default the first driven roller after the unwind.
    roll_equation : RollEquation
        The rolls' momentum balance: ``momentum`` (default) or ``paper`` (Eqs. 1 and 4).
    carriages : tuple of Carriage
        Moving rollers: dancers and accumulators (:mod:`tensionctl.carriage`); none by default.
    zones : tuple of Zone
        Derived: the tension zones in web order (one per driven roller).
    """

    name: str
    web: Web
    speed: float
    rollers: tuple[Roller, ...]
    spans: tuple[Span, ...]
    transport: Transport = Transport.MASS_BALANCE
    wound_tension: float = 0.0
    master: str | None = None
    roll_equation: RollEquation = RollEquation.MOMENTUM
    carriages: tuple[Carriage, ...] = ()
    zones: tuple[Zone, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_name("line.name", self.name)
        object.__setattr__(self, "rollers", tuple(self.rollers))
        object.__setattr__(self, "spans", tuple(self.spans))
        try:
            object.__setattr__(self, "transport", Transport(self.transport))
        except ValueError:
            allowed = ", ".join(k.value for k in Transport)
            raise LineError("line.transport", f"unknown transport {shorten(self.transport)}; expected one of: {allowed}") from None
        try:
            object.__setattr__(self, "roll_equation", RollEquation(self.roll_equation))
        except ValueError:
            allowed = ", ".join(k.value for k in RollEquation)
            raise LineError("line.roll_equation", f"unknown roll equation {shorten(self.roll_equation)}; "
                            f"expected one of: {allowed}") from None
        _check_number("line.speed", self.speed, key="speed")
        _check_number("line.wound_tension", self.wound_tension, positive=False, key="wound_tension")
        self._check_kinds()
        self._check_names()
        object.__setattr__(self, "carriages", tuple(self.carriages))
        self._check_carriages()
        self._resolve_full_radii()
        self._resolve_master()
        object.__setattr__(self, "zones", self._build_zones())
        self._check_steady_tension()
        self._check_carriage_positions()

    # ------------------------------------------------------------------ checks
    def _check_kinds(self) -> None:
        rollers, spans = self.rollers, self.spans
        if len(rollers) < 2:
            raise LineError("line.rollers", f"a line needs at least an unwind and a rewind roll (got {len(rollers)} roller(s))")
        if len(rollers) > MAX_ROLLERS:
            raise LineError("line.rollers", f"a line has at most {MAX_ROLLERS} rollers (got {len(rollers)})")
        if rollers[0].kind is not RollerKind.UNWIND:
            raise LineError("line.rollers[0].kind", f"the first roller must be the unwind roll (got {rollers[0].kind.value})")
        last = len(rollers) - 1
        if rollers[last].kind is not RollerKind.REWIND:
            raise LineError(f"line.rollers[{last}].kind", f"the last roller must be the rewind roll (got {rollers[last].kind.value})")
        for i, r in enumerate(rollers[1:last], start=1):
            if r.is_roll:
                raise LineError(f"line.rollers[{i}].kind", f"only the first roller may be an unwind and only the last a rewind (got {r.kind.value})")
        if len(spans) != len(rollers) - 1:
            raise LineError(
                "line.spans",
                f"expected {len(rollers) - 1} spans (one fewer than the {len(rollers)} rollers), got {len(spans)}",
            )

    def _check_names(self) -> None:
        seen: dict[str, str] = {}
        items = [(f"line.rollers[{i}].name", r.name) for i, r in enumerate(self.rollers)]
        items += [(f"line.spans[{j}].name", s.name) for j, s in enumerate(self.spans)]
        for path, name in items:
            if name in seen:
                raise LineError(path, f"duplicate name {shorten(name)} (already used at {seen[name]})")
            seen[name] = path

    def _check_carriages(self) -> None:
        """Each carriage's spans exist, are consecutive, lie on no other carriage, and stay
        longer than zero over its stroke."""
        spans = {s.name: j for j, s in enumerate(self.spans)}
        names = {r.name for r in self.rollers} | set(spans)
        owner: dict[int, str] = {}
        seen: set[str] = set()
        for k, c in enumerate(self.carriages):
            path = f"line.carriages[{k}]"
            if not isinstance(c, Carriage):
                raise LineError(path, f"must be a Carriage (got {type(c).__name__})")
            if c.name in names or c.name in seen:
                raise LineError(f"{path}.name", f"duplicate name {shorten(c.name)} (a roller, span or carriage has it)")
            seen.add(c.name)
            idx = []
            for q, n in enumerate(c.spans):
                if n not in spans:
                    raise LineError(f"{path}.spans[{q}]", f"unknown span {shorten(n)}; spans are: {_names(spans)}")
                idx.append(spans[n])
            if idx != list(range(idx[0], idx[0] + len(idx))):
                raise LineError(f"{path}.spans", f"the spans of carriage {c.name!r} must be consecutive, in web order "
                                f"(got {', '.join(c.spans)})")
            for j in idx:
                if j in owner:
                    raise LineError(f"{path}.spans", f"span {self.spans[j].name!r} is already on carriage {owner[j]!r}")
                owner[j] = c.name
                L_min = self.spans[j].length + c.geometry * c.stroke[0]
                if not L_min > 0:
                    raise LineError(f"{path}.stroke", f"at x_min = {c.stroke[0]:g} m span {self.spans[j].name!r} would be "
                                    f"{L_min:.4g} m long; the stroke must keep every span longer than 0")

    def zone_output(self, zone: Zone) -> Signal | None:
        """What a zone regulates: the tension of its load-cell span, or the position of the
        carriage it holds; None for the master (a speed)."""
        if zone.setpoint_span is not None:
            return Signal(SignalKind.TENSION, self.spans[zone.setpoint_span].name)
        if zone.carriage is not None:
            return Signal(SignalKind.POSITION, self.carriages[zone.carriage].name)
        return None

    def zone_reference(self, zone: Zone) -> Signal | None:
        """The reference of :meth:`zone_output`: ``r_t_<span>`` or ``r_x_<carriage>`` (None for the master)."""
        out = self.zone_output(zone)
        if out is None:
            return None
        kind = SignalKind.TENSION_REFERENCE if out.kind is SignalKind.TENSION else SignalKind.POSITION_REFERENCE
        return Signal(kind, out.element)

    def zone_setpoint(self, zone: Zone) -> float | None:
        """The value of :meth:`zone_reference` in the line file: the tension setpoint (N) or the
        carriage's position setpoint (m)."""
        if zone.setpoint_span is not None:
            return self.spans[zone.setpoint_span].tension
        if zone.carriage is not None:
            return self.carriages[zone.carriage].position
        return None

    @functools.cached_property
    def reference_tension(self) -> float:
        """The default t_ref of the scaled and linear models, N: the largest tension setpoint, or
        without one (every zone holds a carriage, whose load sets the tension) the largest
        steady tension."""
        setpoints = [s.tension for s in self.spans if s.tension is not None]
        if setpoints:
            return max(setpoints)
        return float(np.max(steady_tensions(self, lambda k, t_up: self.speed)))

    @functools.cached_property
    def carriage_of_span(self) -> dict[int, int]:
        """Span index -> index of the carriage that carries it (spans on no carriage absent)."""
        return {self.span_index(n): k for k, c in enumerate(self.carriages) for n in c.spans}

    def _check_carriage_positions(self) -> None:
        """A floating (spring-loaded) carriage's steady position lies inside its stroke."""
        if not self.carriages:
            return
        t = steady_tensions(self, lambda k, t_up: self.speed)
        x = carriage_positions(self, t)
        for k, c in enumerate(self.carriages):
            if c.position is not None:
                continue
            lo, hi = c.stroke
            if not lo < x[k] < hi:
                load = c.geometry * sum(t[self.span_index(n)] for n in c.spans)
                need = (load + c.stiffness * lo, load + c.stiffness * hi)
                raise LineError(f"line.carriages[{k}].preload",
                                f"carriage {c.name!r}: with its spans at {load:.6g} N in all (g Σ t) it would rest at "
                                f"x = {x[k]:.4g} m, outside its stroke [{lo:g}, {hi:g}] m: the preload must lie "
                                f"between {need[0]:.6g} and {need[1]:.6g} N")

    def _resolve_full_radii(self) -> None:
        rollers = list(self.rollers)
        unwind, rewind = rollers[0], rollers[-1]
        full_u = unwind.full_radius if unwind.full_radius is not None else unwind.radius
        rollers[0] = replace(unwind, full_radius=full_u)
        if rewind.full_radius is None:
            # holds all the web now on both rolls once the unwind is empty (equal wound area,
            # equal web thickness): pi (R_full² - R_rewind²) = pi (R_unwind² - r_core,unwind²).
            # It stays the same as the rolls wind, and is never below the rewind's radius, so a
            # line part-way through a roll is accepted as it stands
            full_r = math.sqrt(rewind.radius**2 + unwind.radius**2 - unwind.core_radius**2)
            if full_r > RANGES["full_radius"].high:
                raise LineError(f"line.rollers[{len(rollers) - 1}].full_radius",
                                f"the default full radius {full_r:.6g} m (all the web of both rolls on the rewind) is "
                                f"above {RANGES['full_radius'].high:g} m; set full_radius")
            rollers[-1] = replace(rewind, full_radius=full_r)
        object.__setattr__(self, "rollers", tuple(rollers))

    def _resolve_master(self) -> None:
        names = [r.name for r in self.rollers]
        if self.master is None:
            master = next(r.name for r in self.rollers[1:] if r.is_driven)
            object.__setattr__(self, "master", master)
            return
        if self.master not in names:
            raise LineError("line.master", f"unknown roller {shorten(self.master)}; rollers are: {_names(names)}")
        if not self.rollers[names.index(self.master)].is_driven:
            raise LineError("line.master", f"roller {shorten(self.master)} is idle; the master must be driven")

    def _build_zones(self) -> tuple[Zone, ...]:
        driven = [i for i, r in enumerate(self.rollers) if r.is_driven]
        m = self.roller_index(self.master)
        zones = []
        for pos, d in enumerate(driven):
            if d == m:
                kind, spans = ZoneKind.MASTER, range(0)
            elif d < m:  # owns the spans downstream up to the next driven roller
                spans = range(d, driven[pos + 1])
                kind = ZoneKind.UNWIND if d == 0 else ZoneKind.PROCESS
            else:  # owns the spans upstream back to the previous driven roller
                spans = range(driven[pos - 1], d)
                kind = ZoneKind.REWIND if d == len(self.rollers) - 1 else ZoneKind.PROCESS
            spans = tuple(spans)
            idlers = tuple(j + 1 for j in spans[:-1])
            setpoints = [j for j in spans if self.spans[j].tension is not None]
            names = _names(self.spans[j].name for j in spans)
            carriage = self._zone_carriage(self.rollers[d].name, spans, kind)
            held = carriage is not None and self.carriages[carriage].position is not None
            if held:
                if setpoints:
                    c = self.carriages[carriage]
                    raise LineError(f"line.spans[{setpoints[0]}].tension",
                                    f"tension zone {self.rollers[d].name!r} holds carriage {c.name!r} at position "
                                    f"{c.position:g} m, so its load sets the tension; remove the tension setpoint "
                                    "(or the carriage's position, and give it a stiffness, for a spring-loaded dancer "
                                    "under tension control)")
                zones.append(Zone(self.rollers[d].name, kind, d, spans, idlers, None, carriage))
                continue
            if carriage is not None and self.carriages[carriage].stiffness == 0:
                c = self.carriages[carriage]
                raise LineError(f"line.carriages[{carriage}]",
                                f"carriage {c.name!r} has no stiffness and no position setpoint: with the tension of "
                                f"zone {self.rollers[d].name!r} set by its load cell the carriage has no rest position "
                                "(its load alone sets the tension). Give it a position (the dancer-position loop) or "
                                "a stiffness (a spring-loaded dancer)")
            if spans and not setpoints:
                raise LineError(
                    f"line.spans[{spans[0]}].tension" if len(spans) == 1 else "line.spans",
                    f"tension zone {self.rollers[d].name!r} (spans {names}) has no tension setpoint; "
                    "give exactly one of its spans a tension",
                )
            if len(setpoints) > 1:
                raise LineError(
                    f"line.spans[{setpoints[1]}].tension",
                    f"tension zone {self.rollers[d].name!r} (spans {names}) has {len(setpoints)} tension setpoints "
                    f"({_names(self.spans[j].name for j in setpoints)}); give exactly one",
                )
            zones.append(Zone(self.rollers[d].name, kind, d, spans, idlers, setpoints[0] if setpoints else None,
                              carriage))
        return tuple(zones)

    def _zone_carriage(self, zone: str, spans: tuple[int, ...], kind: ZoneKind) -> int | None:
        """The carriage on a zone's spans (None if none); a carriage across two zones, two
        carriages in one zone, or one in the master's place are errors."""
        found = sorted({self.carriage_of_span[j] for j in spans if j in self.carriage_of_span})
        if len(found) > 1:
            raise LineError(f"line.carriages[{found[1]}]", f"tension zone {zone!r} carries two carriages "
                            f"({self.carriages[found[0]].name!r}, {self.carriages[found[1]].name!r}); at most one")
        if not found:
            return None
        k = found[0]
        outside = [n for n in self.carriages[k].spans if self.span_index(n) not in spans]
        if outside:
            raise LineError(f"line.carriages[{k}].spans", f"carriage {self.carriages[k].name!r} reaches beyond tension "
                            f"zone {zone!r} (span {outside[0]!r} belongs to another zone); its spans must lie in one zone")
        return k

    def _check_steady_tension(self) -> None:
        t = steady_tensions(self, lambda k, t_up: self.speed)
        for zone in self.zones:
            for j in zone.spans:
                if not t[j] > 0:
                    drag = _names(self.rollers[k].name for k in zone.idlers)
                    raise LineError(
                        f"line.spans[{j}]",
                        f"steady tension in span {self.spans[j].name!r} would be {t[j]:.4g} N <= 0: the friction "
                        f"of the idlers ({drag}) is larger than "
                        + (f"the setpoint {self.spans[zone.setpoint_span].tension} N" if zone.setpoint_span is not None
                           else f"the load of carriage {self.carriages[zone.carriage].name!r}")
                        + f" of zone {zone.name!r} can carry",
                    )
        EA = self.web.youngs_modulus * self.web.area
        lo, hi = STRAIN_RANGE.low, STRAIN_RANGE.high
        for j, tj in enumerate(t):
            strain = tj / EA
            if not lo <= strain <= hi:
                path = f"line.spans[{j}].tension" if self.spans[j].tension is not None else f"line.spans[{j}]"
                raise LineError(
                    path,
                    f"steady tension {tj:.4g} N in span {self.spans[j].name!r} is a strain t/(E A) of {strain:.3g} "
                    f"(E A = {EA:.4g} N); it must be between {_num(lo)} and {_num(hi)} (1000 %): check the tension, "
                    "the modulus and the web's width and thickness",
                )

    # ----------------------------------------------------------- look-ups
    @functools.cached_property
    def _index(self) -> tuple[dict[str, int], dict[str, int]]:
        """Roller and span positions by name (built once: the line is immutable)."""
        return {r.name: i for i, r in enumerate(self.rollers)}, {s.name: j for j, s in enumerate(self.spans)}

    def roller_index(self, name: str) -> int:
        """Index of the roller called ``name`` (KeyError if there is none)."""
        try:
            return self._index[0][name]
        except KeyError:
            raise KeyError(f"line {self.name!r} has no roller {name!r}") from None

    def span_index(self, name: str) -> int:
        """Index of the span called ``name`` (KeyError if there is none)."""
        try:
            return self._index[1][name]
        except KeyError:
            raise KeyError(f"line {self.name!r} has no span {name!r}") from None

    def zone(self, name: str) -> Zone:
        """The zone owned by the driven roller ``name``."""
        for z in self.zones:
            if z.name == name:
                return z
        raise KeyError(f"line {self.name!r} has no zone {shorten(name)}; zones: {_names(z.name for z in self.zones)}")

    @property
    def n_rollers(self) -> int:
        return len(self.rollers)

    @property
    def n_spans(self) -> int:
        return len(self.spans)

    @functools.cached_property
    def driven(self) -> tuple[int, ...]:
        """Indices of the rollers with a torque input, in web order (rolls included)."""
        return tuple(i for i, r in enumerate(self.rollers) if r.is_driven)

    @functools.cached_property
    def actuated(self) -> tuple[int, ...]:
        """Indices in :attr:`carriages` of the actuated carriages (a force input each), in order:
        their inputs ``u_<carriage>`` follow the driven rollers' in every input vector."""
        return tuple(k for k, c in enumerate(self.carriages) if c.actuated)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Every input of the line: ``u_<roller>`` of the driven rollers (web order), then
        ``u_<carriage>`` of the actuated carriages."""
        return tuple(Signal(SignalKind.INPUT, self.rollers[i].name).name for i in self.driven) + tuple(
            Signal(SignalKind.INPUT, self.carriages[k].name).name for k in self.actuated)

    @property
    def master_index(self) -> int:
        return self.roller_index(self.master)

    @property
    def law(self) -> MaterialLaw:
        """The web's material law."""
        return self.web.law()

    def roll_inertia(self, index: int, radius: float | np.ndarray | None = None) -> float | np.ndarray:
        """Inertia of roller ``index`` in kg m², with the wound web for the rolls.

        ``J(R) = J_c + (π/2) ρ_w b_w (R⁴ - r_c⁴)`` (MODEL.md) for the unwind and rewind rolls at
        ``radius`` (default: their current radius); the constant ``inertia`` otherwise.
        """
        r = self.rollers[index]
        if not r.is_roll:
            return r.inertia
        R = r.radius if radius is None else radius
        return eq.roll_inertia(r.inertia, 2.0 * math.pi * self.web.density * self.web.width, R, r.core_radius)

    def with_radii(self, radii: Mapping[str, float]) -> "Line":
        """A copy with the unwind and/or rewind roll at other radii (m), checked.

        Parameters
        ----------
        radii : mapping of roll name to radius
            Only the unwind and rewind rolls take a radius; it must lie in [core, full].
        """
        rollers = list(self.rollers)
        for name, R in radii.items():
            try:
                i = self.roller_index(name)
            except KeyError:
                raise LineError("radius", f"line {self.name!r} has no roller {shorten(name)}") from None
            r = rollers[i]
            if not r.is_roll:
                raise LineError(f"radius.{name}", f"only the unwind and rewind rolls have a variable radius ({name!r} is {r.kind.value})")
            _check_number(f"radius.{name}", R)
            if not r.core_radius <= R <= r.full_radius:
                raise LineError(f"radius.{name}", f"radius {R} m outside [core {r.core_radius} m, full {r.full_radius:.6g} m]")
            rollers[i] = replace(r, radius=float(R))
        return replace(self, rollers=tuple(rollers))

    def replace(self, **changes: object) -> "Line":
        """A copy with some fields changed (re-validated)."""
        return replace(self, **changes)

    def iter_rolls(self) -> Iterable[int]:
        """Indices of the rolls (unwind, then rewind), found by their kind."""
        return tuple(i for i, r in enumerate(self.rollers) if r.is_roll)

    @property
    def unwind(self) -> Roller:
        """The unwind roll."""
        return next(r for r in self.rollers if r.kind is RollerKind.UNWIND)

    @property
    def rewind(self) -> Roller:
        """The rewind roll."""
        return next(r for r in self.rollers if r.kind is RollerKind.REWIND)

    @property
    def rolls(self) -> tuple[Roller, ...]:
        """The rolls, unwind first."""
        return tuple(r for r in self.rollers if r.is_roll)

    @functools.cached_property
    def layout(self) -> PlantLayout:
        """The plant's state layout: what the rollers and spans declare (:mod:`tensionctl.layout`)."""
        return PlantLayout.of([s for r in self.rollers for s in r.states] + [s for sp in self.spans for s in sp.states]
                              + [s for c in self.carriages for s in c.states])
