"""Scenarios for closed-loop runs: reference profiles, disturbances, initial radii, noise.

A :class:`Scenario` gives, at each time, the tension setpoint of every tension zone, the position
setpoint of every carriage a zone holds, and the line speed (its references), and a torque
disturbance on each roller.  The built-in ones are made from the line's operating point by
:func:`builtin_scenario`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Annotated, Any, Mapping, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError

from ..eccentric import DEFAULT_ECCENTRICITY, MAX_ECCENTRICITY_OF_CORE, MAX_ECCENTRICITY_OF_SPAN, EccentricRoll, \
    eccentric_roll
from ..errors import LineError
from ..line import Line

__all__ = ["Step", "Ramp", "RollChange", "EccentricRoll", "roll_change_profile", "Scenario", "ScenarioKind", "builtin_scenario", "scenarios_from", "find_scenario",
           "MAX_DURATION"]

MAX_DURATION = 1e5
"""Longest run a design file or an option may ask for, s (about 28 h of line time; tension
transients last seconds, a run-down of a large roll hours).  Within it, the simulator's caps
on RK4 steps and samples still apply (:data:`tensionctl.verify.simulate.MAX_STEPS`)."""


@dataclass(frozen=True)
class Step:
    """A step of ``size`` at ``time`` (s), in the signal's unit."""

    time: float
    size: float

    def __call__(self, t: float) -> float:
        return self.size if t >= self.time else 0.0

    def on(self, t: np.ndarray) -> np.ndarray:
        """The profile at every time in ``t`` (the same values as calling it at each)."""
        return np.where(t >= self.time, self.size, 0.0)


@dataclass(frozen=True)
class Ramp:
    """A ramp from 0 at ``start`` to ``size`` at ``end`` (s), held after."""

    start: float
    end: float
    size: float

    def __call__(self, t: float) -> float:
        if t <= self.start:
            return 0.0
        if t >= self.end:
            return self.size
        return self.size * (t - self.start) / (self.end - self.start)

    def on(self, t: np.ndarray) -> np.ndarray:
        """The profile at every time in ``t`` (the same values as calling it at each)."""
        mid = self.size * (t - self.start) / (self.end - self.start)
        return np.where(t <= self.start, 0.0, np.where(t >= self.end, self.size, mid))


@dataclass(frozen=True)
class RollChange:
    """The position-setpoint offset of an accumulator during a roll change, m.

    The end of the line next to the accumulator (the entry, for an unwind roll change) ramps
    from its speed to standstill over ``ramp`` s from ``start``, holds for ``hold`` s, and ramps
    back; the far end runs on, so the carriage supplies (or takes up) the web: it travels at
    ``rate (1 - s(t))`` with ``s`` the near end's speed fraction and ``rate = v / (g N)`` (``v`` the
    near end's steady speed, ``g N`` the web one metre of travel stores: the festoon's steady
    speed, Kuhm & Knittel 2010).  ``sign`` -1: the carriage empties (the entry stops), +1: it
    fills (the exit stops).  The zone's position loop then makes the near end follow: the
    plant from a speed trim to the position is an integrator, so the PI's type-2 loop tracks the
    ramps of this profile without steady error.
    """

    start: float
    ramp: float
    hold: float
    rate: float
    sign: float = -1.0

    @property
    def end(self) -> float:
        """When the near end is back at speed, s."""
        return self.start + 2.0 * self.ramp + self.hold

    @property
    def travel(self) -> float:
        """The carriage's whole travel, m (``rate (ramp + hold)``)."""
        return self.rate * (self.ramp + self.hold)

    def on(self, t: np.ndarray) -> np.ndarray:
        """The offset at every time in ``t``: ``sign rate ∫ (1 - s) dt`` in closed form."""
        t = np.asarray(t, float)
        r, h = self.ramp, self.hold
        a = np.clip(t - self.start, 0.0, r)  # into the ramp down
        b = np.clip(t - self.start - r, 0.0, h)  # into the hold
        c = np.clip(t - self.start - r - h, 0.0, r)  # into the ramp up
        stopped = a * a / (2.0 * r) + b + (c - c * c / (2.0 * r))
        return self.sign * self.rate * stopped

    def __call__(self, t: float) -> float:
        return float(self.on(np.array([t]))[0])

    def speed_fraction(self, t: np.ndarray) -> np.ndarray:
        """``s(t)``: the near end's speed over its steady speed (1 outside the change)."""
        t = np.asarray(t, float)
        down = 1.0 - np.clip(t - self.start, 0.0, self.ramp) / self.ramp
        up = np.clip(t - self.start - self.ramp - self.hold, 0.0, self.ramp) / self.ramp
        return np.where(t < self.start + self.ramp + self.hold, down, up)


def _accumulator(line: Line, carriage: str) -> tuple[float, float, float, float]:
    """``(rate, sign, room, v)`` of a roll change on ``carriage``: the carriage's travel speed
    with its zone's drive stopped (``v / (g N)``, m/s), -1 when it empties (the drive feeds its
    spans: the entry) or +1 when it fills, the travel its stroke leaves from its setpoint that way
    (m), and the drive's steady speed ``v`` (m/s).  LineError for a carriage no zone holds."""
    from ..operating import operating_point

    names = {c.name: k for k, c in enumerate(line.carriages)}
    if carriage not in names:
        raise LineError("carriage", f"no such carriage; carriages: {', '.join(names) or 'none'}")
    k = names[carriage]
    c = line.carriages[k]
    zone = next((z for z in line.zones if z.carriage == k), None)
    if zone is None or c.position is None:
        raise LineError("carriage", f"carriage {carriage!r} is not held at a position by its zone (give it a "
                        "position): a roll change moves the position setpoint of an accumulator")
    v = operating_point(line).speed[line.rollers[zone.roller].name]
    upstream = zone.roller <= zone.spans[0]  # the drive feeds the carriage's spans: the entry
    room = (c.position - c.stroke[0]) if upstream else (c.stroke[1] - c.position)
    return v / (c.geometry * len(c.spans)), -1.0 if upstream else 1.0, room, v


def roll_change_profile(line: Line, carriage: str, start: float, ramp: float, hold: float) -> RollChange:
    """The :class:`RollChange` of ``line``'s accumulator ``carriage`` (a carriage its zone holds
    at a position): its near end is the zone's drive (the entry when the zone lies upstream of
    the master, the exit downstream), at its steady speed.

    Raises
    ------
    LineError
        For a carriage that no zone holds, or a stroke too short for the stop (the message says
        how long a stop the stroke holds).
    """
    rate, sign, room, v = _accumulator(line, carriage)
    prof = RollChange(float(start), float(ramp), float(hold), rate, sign)
    if prof.travel >= room:
        most = room / rate - ramp
        raise LineError("hold", f"the stop needs {prof.travel:.4g} m of travel of carriage {carriage!r} but its stroke "
                        f"leaves {room:.4g} m from its setpoint: at {v:.4g} m/s it allows a hold "
                        f"of at most {max(most, 0.0):.4g} s with {ramp:g} s ramps")
    return prof


@dataclass(frozen=True)
class Scenario:
    """A closed-loop run.

    Attributes
    ----------
    name : str
    duration : float
        Simulated time, s.
    tension_changes : mapping span -> tuple of Step/Ramp
        Changes of each zone's setpoint (by its load-cell span), N.
    speed_changes : tuple of Step/Ramp
        Changes of the line speed, m/s.
    torque_disturbances : mapping roller -> tuple of Step/Ramp
        Torque on a roller, N m.
    radii : mapping roll -> float
        Initial roll radii (default the line's), m.
    noise : mapping signal kind -> float
        Measurement noise standard deviation: ``"t"`` (N), ``"v"`` (m/s).
    seed : int
        Seed of the measurement noise.
    position_changes : mapping carriage -> tuple of Step/Ramp/RollChange
        Changes of the position setpoint of a carriage its zone holds, m.
    load_cell_filter : float or None
        Time constant of a first-order filter on every measured tension (the load cell and its
        amplifier), s; None for none.
    eccentric : EccentricRoll or None
        An out-of-round roll for the whole run (:mod:`tensionctl.eccentric`: the plant gets its
        angle as a state, and the run reports each span's tension ripple at the rotation
        frequency); None: every roll is round.
    """

    name: str
    duration: float
    tension_changes: Mapping[str, tuple] = field(default_factory=dict)
    speed_changes: tuple = ()
    torque_disturbances: Mapping[str, tuple] = field(default_factory=dict)
    radii: Mapping[str, float] = field(default_factory=dict)
    noise: Mapping[str, float] = field(default_factory=dict)
    seed: int = 0
    load_cell_filter: float | None = None
    position_changes: Mapping[str, tuple] = field(default_factory=dict)
    eccentric: EccentricRoll | None = None

    def __post_init__(self) -> None:
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and 0 < d <= MAX_DURATION):
            raise ValueError(f"scenario {self.name!r}: duration must be a time in s above 0 and at most "
                             f"{MAX_DURATION:g} (got {d!r})")

    def references(self, t: float, base_tension: Mapping[str, float], base_speed: float) -> tuple[dict[str, float], float]:
        """Setpoints by load-cell span (N) and the line speed (m/s) at time ``t``."""
        tens = {s: v + sum(f(t) for f in self.tension_changes.get(s, ())) for s, v in base_tension.items()}
        return tens, base_speed + sum(f(t) for f in self.speed_changes)

    def positions(self, times: np.ndarray, base: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Position setpoint of every carriage of ``base`` (its setpoint in the line file, m) at
        every time of ``times``, m."""
        t = np.asarray(times, float)
        out = {}
        for name, x0 in base.items():
            acc = np.full_like(t, float(x0))
            for f in self.position_changes.get(name, ()):
                acc = acc + f.on(t)
            out[name] = acc
        return out

    def disturbance(self, t: float, rollers: tuple[str, ...]) -> np.ndarray:
        """Torque disturbance on every roller at ``t``, N m."""
        return np.array([sum(f(t) for f in self.torque_disturbances.get(r, ())) for r in rollers], float)

    def tables(self, times: np.ndarray, spans: tuple[str, ...], base_tension: Mapping[str, float],
               base_speed: float, rollers: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`references` and :meth:`disturbance` at every time of ``times`` at once.

        Returns
        -------
        r_t : ndarray (n_times, n_spans)
            Setpoints of the load-cell ``spans`` (in that order), N.
        r_v : ndarray (n_times,)
            Line speed, m/s.
        d : ndarray (n_times, n_rollers)
            Torque disturbance on every roller of ``rollers``, N m.
        """
        t = np.asarray(times, float)

        def total(base: float, profiles) -> np.ndarray:
            acc = np.zeros_like(t)  # summed in the order references() sums, from 0
            for f in profiles:
                acc = acc + f.on(t)
            return base + acc

        r_t = np.empty((len(t), len(spans)))  # filled a column at a time (no stacked copies)
        for k, s in enumerate(spans):
            r_t[:, k] = total(base_tension[s], self.tension_changes.get(s, ()))
        d = np.zeros((len(t), len(rollers)))  # a roller without a disturbance keeps its zeros
        for i, r in enumerate(rollers):
            if self.torque_disturbances.get(r):
                d[:, i] = total(0.0, self.torque_disturbances[r])
        return r_t, total(base_speed, self.speed_changes), d


class ScenarioKind(str, enum.Enum):
    """The built-in scenarios."""

    DEFAULT = "default"
    SETPOINT_STEP = "setpoint-step"
    SPEED_RAMP = "speed-ramp"
    TORQUE_DISTURBANCE = "torque-disturbance"
    RUN_DOWN = "run-down"
    LARGE_STRAIN = "large-strain"
    ROLL_CHANGE = "roll-change"
    ECCENTRIC_ROLL = "eccentric-roll"


def builtin_scenario(kind: ScenarioKind | str, line: Line, duration: float | None = None) -> Scenario:
    """A built-in scenario for ``line``.

    * ``setpoint-step``: +5 % on every tension zone's setpoint at 1 s.
    * ``speed-ramp``: line speed up by 20 % over 2 s from 1 s, and back down from 5 s.
    * ``torque-disturbance``: a step of 5 % of the master's steady torque scale
      (0.1 N m at least) on the first driven roller after the master, at 1 s.
    * ``run-down``: the unwind starts a tenth of the way from its core to its full radius and
      empties towards the core at the line speed (gain schedules exercised; with thin webs the
      radius changes slowly, so this is a gentle test).
    * ``large-strain``: every setpoint +50 % at 1 s (a large-strain excursion on soft webs).
    * ``roll-change``: the first accumulator a zone holds at a position supplies the web while
      its zone's drive ramps to standstill over 1 s from 1 s, holds for half of the stop its
      stroke allows, and ramps back (:class:`RollChange`); 4 s after.
    * ``eccentric-roll``: the unwind out of round by :data:`~tensionctl.eccentric.DEFAULT_ECCENTRICITY`
      (0.2 mm, a typical wound roll's run-out; less where the line's core or first span is too
      small for it: half the largest the model allows), phase 0, at constant references; long
      enough (10 s at least) that its second half, where the ripple is measured, holds 10
      revolutions at the starting radius.
    * ``default``: the setpoint step, then the speed ramp.

    ``duration`` (s) replaces the scenario's own; it must be positive, finite and at most
    :data:`MAX_DURATION`.
    """
    kind = ScenarioKind(kind)
    zones = [line.spans[z.setpoint_span] for z in line.zones if z.setpoint_span is not None]

    def _length(default: float) -> float:
        return default if duration is None else duration

    if kind is ScenarioKind.SETPOINT_STEP:
        return Scenario("setpoint-step", _length(6.0), {s.name: (Step(1.0, 0.05 * s.tension),) for s in zones})
    if kind is ScenarioKind.SPEED_RAMP:
        dv = 0.2 * line.speed
        return Scenario("speed-ramp", _length(10.0), speed_changes=(Ramp(1.0, 3.0, dv), Ramp(5.0, 7.0, -dv)))
    if kind is ScenarioKind.TORQUE_DISTURBANCE:
        m = line.master_index
        target = next((r.name for r in line.rollers[m + 1 :] if r.is_driven), line.unwind.name)
        return Scenario("torque-disturbance", _length(6.0), torque_disturbances={target: (Step(1.0, 0.1),)})
    if kind is ScenarioKind.RUN_DOWN:
        u = line.unwind
        start = u.core_radius + 0.1 * (u.full_radius - u.core_radius)
        return Scenario("run-down", _length(20.0), radii={u.name: start})
    if kind is ScenarioKind.ROLL_CHANGE:
        held = [c for c in line.carriages if c.position is not None]
        if not held:
            raise LineError("scenario", f"line {line.name!r} has no carriage held at a position (an accumulator) to "
                            "supply the web during a roll change")
        c = held[0]
        ramp = 1.0
        rate, _, room, _ = _accumulator(line, c.name)
        hold = max(0.5 * (room / rate - ramp), 0.0)
        prof = roll_change_profile(line, c.name, 1.0, ramp, hold)
        return Scenario("roll-change", _length(prof.end + 4.0), position_changes={c.name: (prof,)})
    if kind is ScenarioKind.ECCENTRIC_ROLL:
        u = line.unwind
        e = min(DEFAULT_ECCENTRICITY, 0.5 * MAX_ECCENTRICITY_OF_CORE * u.core_radius,
                0.5 * MAX_ECCENTRICITY_OF_SPAN * line.spans[0].length)
        revolution = 2.0 * math.pi * u.radius / line.speed
        return Scenario("eccentric-roll", _length(max(10.0, min(20.0 * revolution, MAX_DURATION))),
                        eccentric=eccentric_roll(line, u.name, e))
    if kind is ScenarioKind.LARGE_STRAIN:
        return Scenario("large-strain", _length(8.0), {s.name: (Ramp(1.0, 3.0, 0.5 * s.tension),) for s in zones})
    dv = 0.2 * line.speed
    return Scenario(
        "default",
        _length(12.0),
        {s.name: (Step(1.0, 0.05 * s.tension),) for s in zones},
        speed_changes=(Ramp(5.0, 7.0, dv), Ramp(9.0, 11.0, -dv)),
    )


# ------------------------------------------------------------- design-file scenarios
_Num = Annotated[float, Strict(), Field(allow_inf_nan=False)]
_Pos = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
_NonNeg = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _SpanStep(_S):
    span: str
    time: _NonNeg
    size: _Num


class _SpanRamp(_S):
    span: str
    start: _NonNeg
    end: _Pos
    size: _Num


class _TimeStep(_S):
    time: _NonNeg
    size: _Num


class _TimeRamp(_S):
    start: _NonNeg
    end: _Pos
    size: _Num


class _RollerStep(_S):
    roller: str
    time: _NonNeg
    size: _Num


class _RollChange(_S):
    carriage: str
    start: _NonNeg
    ramp: _Pos
    hold: _NonNeg


class _EccentricRoll(_S):
    roller: str
    eccentricity: _NonNeg
    phase: _Num = 0.0


class _Noise(_S):
    tension: _NonNeg = 0.0
    speed: _NonNeg = 0.0


class ScenarioSchema(_S):
    """One entry of a design file's ``scenarios`` list (SI units)."""

    name: Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_-]+$")]
    duration: Annotated[float, Strict(), Field(gt=0, le=MAX_DURATION, allow_inf_nan=False)]
    tension_steps: list[_SpanStep] = []
    tension_ramps: list[_SpanRamp] = []
    speed_steps: list[_TimeStep] = []
    speed_ramps: list[_TimeRamp] = []
    torque_steps: list[_RollerStep] = []
    radii: dict[str, _Pos] = {}
    noise: _Noise = _Noise()
    load_cell_filter: Optional[_Pos] = None
    seed: Annotated[int, Strict(), Field(ge=0)] = 0
    roll_change: Optional[_RollChange] = None
    eccentric_roll: Optional[_EccentricRoll] = None


def scenarios_from(raw: Any, line: Line) -> tuple[Scenario, ...]:
    """Scenarios of a design file's ``scenarios`` list, checked against ``line``.

    Raises
    ------
    LineError
        With the field path (``scenarios[i]....``) and the problem.
    """
    from ..design.settings import plain_schema_error

    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise LineError("scenarios", f"must be a list (got {type(raw).__name__})")
    load_cells = {line.spans[z.setpoint_span].name for z in line.zones if z.setpoint_span is not None}
    rollers = {r.name for r in line.rollers}
    out, names = [], set()
    for i, entry in enumerate(raw):
        path = f"scenarios[{i}]"
        try:
            sc = ScenarioSchema.model_validate(entry)
        except ValidationError as exc:
            raise plain_schema_error(exc, ScenarioSchema, path) from None
        if sc.name in names or sc.name in {k.value for k in ScenarioKind}:
            raise LineError(f"{path}.name", f"{sc.name!r} is already a scenario name")
        names.add(sc.name)
        for k, st in enumerate(sc.tension_steps):
            if st.span not in load_cells:
                raise LineError(f"{path}.tension_steps[{k}].span", f"not a zone's setpoint span; those are: {', '.join(sorted(load_cells))}")
        for k, rp in enumerate(sc.tension_ramps):
            if rp.span not in load_cells:
                raise LineError(f"{path}.tension_ramps[{k}].span", f"not a zone's setpoint span; those are: {', '.join(sorted(load_cells))}")
        for key, ramps in (("tension_ramps", sc.tension_ramps), ("speed_ramps", sc.speed_ramps)):
            for k, rp in enumerate(ramps):
                if rp.end <= rp.start:
                    raise LineError(f"{path}.{key}[{k}].end", "must be after start")
        for k, st in enumerate(sc.torque_steps):
            if st.roller not in rollers:
                raise LineError(f"{path}.torque_steps[{k}].roller", f"no such roller; rollers: {', '.join(r.name for r in line.rollers)}")
        try:
            line.with_radii(dict(sc.radii))
        except LineError as exc:
            raise LineError(f"{path}.{exc.path}", exc.problem) from None
        changes: dict[str, tuple] = {}
        for st in sc.tension_steps:
            changes[st.span] = changes.get(st.span, ()) + (Step(st.time, st.size),)
        for rp in sc.tension_ramps:
            changes[rp.span] = changes.get(rp.span, ()) + (Ramp(rp.start, rp.end, rp.size),)
        torques: dict[str, tuple] = {}
        for st in sc.torque_steps:
            torques[st.roller] = torques.get(st.roller, ()) + (Step(st.time, st.size),)
        positions: dict[str, tuple] = {}
        if sc.roll_change is not None:
            rc = sc.roll_change
            try:
                prof = roll_change_profile(line, rc.carriage, rc.start, rc.ramp, rc.hold)
            except LineError as exc:
                raise LineError(f"{path}.roll_change.{exc.path}", exc.problem) from None
            if prof.end > sc.duration:
                raise LineError(f"{path}.roll_change", f"the roll change ends at {prof.end:g} s, after the scenario's "
                                f"duration {sc.duration:g} s")
            positions[rc.carriage] = (prof,)
        ecc = None
        if sc.eccentric_roll is not None:
            er = sc.eccentric_roll
            try:
                ecc = eccentric_roll(line.with_radii(dict(sc.radii)), er.roller, er.eccentricity, er.phase)
            except LineError as exc:
                raise LineError(f"{path}.eccentric_roll.{exc.path}", exc.problem) from None
        out.append(Scenario(
            name=sc.name,
            duration=sc.duration,
            tension_changes=changes,
            speed_changes=tuple(Step(s.time, s.size) for s in sc.speed_steps)
            + tuple(Ramp(r.start, r.end, r.size) for r in sc.speed_ramps),
            torque_disturbances=torques,
            radii=dict(sc.radii),
            noise={"t": sc.noise.tension, "v": sc.noise.speed},
            seed=sc.seed,
            load_cell_filter=sc.load_cell_filter,
            position_changes=positions,
            eccentric=ecc,
        ))
    return tuple(out)


def find_scenario(name: str, line: Line, raw: Any = None, duration: float | None = None) -> Scenario:
    """A built-in scenario by name, or one of the design file's ``scenarios``."""
    found = scenarios_from(raw, line)
    for sc in found:
        if sc.name == name:
            return sc if duration is None else Scenario(**{**sc.__dict__, "duration": duration})
    if name in {k.value for k in ScenarioKind}:
        return builtin_scenario(name, line, duration)
    known = [k.value for k in ScenarioKind] + [s.name for s in found]
    raise LineError("scenario", f"unknown scenario {name!r}; known: {', '.join(known)}")
