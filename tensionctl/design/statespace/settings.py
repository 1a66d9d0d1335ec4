"""The state-space controller's settings (``method: statespace``), mapped one-to-one from a design file."""

from __future__ import annotations

import enum
import math
from typing import Annotated, Any, Literal, Optional

from pydantic import Field, Strict, model_validator

from ... import signals as sig
from ...line import Line

from ..settings_base import Flag, SampleTime, Method, _Settings


class Discretize(str, enum.Enum):
    """How a continuous ``statespace`` system is discretised at the controller's sample time."""

    ZOH = "zoh"
    """Zero-order hold (exact for the held, sampled input; integrators ``1/s`` become forward
    Euler ``T/(z - 1)``, as the PI and LQR steps integrate)."""
    TUSTIN = "tustin"
    """Bilinear transform ``s = (2/T)(z - 1)/(z + 1)`` (the frequency response is kept up to
    the warp of the Nyquist band)."""


class AntiWindup(str, enum.Enum):
    """Anti-windup of a ``statespace`` controller at the torque limits."""

    CONDITIONAL = "conditional"
    """Conditional integration, the PI's and LQR's: in a step in which an output is clipped, a
    state whose update would push a clipped output further past its limit is held."""
    NONE = "none"
    """The states evolve as the linear system says, clipped outputs or not."""


MAX_CONTROLLER_STATES = 1000
"""Most states of a ``statespace`` controller (a 1000 × 1000 A is 8 MB and a millisecond of
arithmetic per step)."""

Entry = Annotated[float, Strict(), Field(ge=-1e15, le=1e15, allow_inf_nan=False)]
"""A matrix entry of a ``statespace`` controller: finite, at most 1e15 in magnitude."""
Signal = Annotated[str, Strict(), Field(pattern=r"^\S+$", max_length=80)]
"""A signal name (checked against the line's signals when the line is known)."""
StateName = Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_.\[\]-]+$", max_length=80)]


class StateSpaceSettings(_Settings):
    """A linear controller given by its matrices (an H∞ or LQG design, or a user's own).

    ``x[k+1] = A x[k] + B w[k]``, ``u[k] = u_ff[k] + C x[k] + D w[k]`` with ``w`` the
    deviations of the controller's ``inputs`` (measurements ``t_<span>`` N, ``v_<roller>``
    m/s, and the references ``r_t_<span>`` N, ``r_v`` m/s) from the design's operating point,
    ``u`` the inputs ``u_<roller>`` of the driven rollers (the ``outputs``), ``u_ff`` the
    feed-forward; continuous systems (``dt: null``) have ``x' = A x + B w`` and are discretised
    at the sample time (``discretize``).  Outputs are clipped at the torque limits with
    conditional anti-windup (``anti_windup``).
    """

    method: Literal[Method.STATESPACE] = Method.STATESPACE
    A: list[list[Entry]] = []
    """State matrix, n × n (n states; ``[]`` for a static gain ``u = u_ff + D w``)."""
    B: list[list[Entry]] = []
    """Input matrix, n × len(inputs)."""
    C: list[list[Entry]] = []
    """Output matrix, len(outputs) × n."""
    D: list[list[Entry]]
    """Feed-through matrix, len(outputs) × len(inputs)."""
    inputs: list[Signal]
    """The signals the columns of B and D read, in their order: measurements ``t_<span>``,
    ``v_<roller>`` of this line (any of them) and every reference ``r_t_<span>`` of a tension
    zone and ``r_v`` (each once; a reference the controller ignores has zero columns)."""
    outputs: list[Signal]
    """The rows of C and D: ``u_<roller>`` of every driven roller, each once, in any order."""
    states: Optional[list[StateName]] = None
    """State names (default ``x0``, ``x1``, ...), for the gain file and ``windup_states``."""
    dt: Optional[SampleTime]
    """Time base of the matrices, s: the sample time of a discrete system (``sample_time``
    then defaults to it and must equal it), or ``null`` for a continuous one.  Required."""
    discretize: Optional[Discretize] = None
    """How a continuous system is discretised at the sample time: ``zoh`` (default) or
    ``tustin``; only for ``dt: null``."""
    feedforward: Flag = True
    """Steady-state and inertia torque feed-forward added to the system's output."""
    anti_windup: AntiWindup = AntiWindup.CONDITIONAL
    """``conditional`` (hold a state whose update would push a clipped output further) or ``none``."""
    windup_states: Optional[list[StateName]] = None
    """The states conditional anti-windup may hold (default: every state); for a controller
    whose filters must keep running while its integrators are held."""

    @model_validator(mode="before")
    @classmethod
    def _sample_time_from_dt(cls, data: Any) -> Any:
        """A discrete system's ``sample_time`` defaults to its ``dt``."""
        if isinstance(data, dict) and "sample_time" not in data:
            dt = data.get("dt")
            if isinstance(dt, (int, float)) and not isinstance(dt, bool):
                return {**data, "sample_time": dt}
        return data

    @property
    def n_states(self) -> int:
        return len(self.A)

    def state_names(self) -> tuple[str, ...]:
        return tuple(self.states) if self.states is not None else tuple(f"x{i}" for i in range(len(self.A)))


def statespace_shape_problem(s: StateSpaceSettings) -> tuple[str, str] | None:
    """The first inconsistency of a ``statespace`` entry that needs no line, as ``(field path
    inside the entry, problem)``, or None: matrix shapes against each other and the signal
    lists, repeated names, the time base against the sample time, ``tune`` (nothing to tune)."""
    n, m, p = len(s.A), len(s.inputs), len(s.outputs)
    if s.tune:
        return "tune", "a statespace controller has nothing to tune: its matrices are the design"
    if n > MAX_CONTROLLER_STATES:
        return "A", f"has {n} rows: at most {MAX_CONTROLLER_STATES} states"
    for key, names in (("inputs", s.inputs), ("outputs", s.outputs), ("states", s.states or []),
                       ("windup_states", s.windup_states or [])):
        for j, name in enumerate(names):
            if names.index(name) != j:
                return f"{key}[{j}]", f"{name!r} is given twice ({key}[{names.index(name)}])"
    if m == 0:
        return "inputs", "must name at least the references (r_t_<span> of every tension zone, r_v)"
    if p == 0:
        return "outputs", "must name the input u_<roller> of every driven roller"
    rows = {"A": (n, n, "one row per state, one column per state"),
            "B": (n, m, "one row per state, one column per input"),
            "C": (p, n, "one row per output, one column per state"),
            "D": (p, m, "one row per output, one column per input")}
    for key, (r, c, what) in rows.items():
        mat = getattr(s, key)
        if key == "C" and n == 0 and mat == []:
            continue  # a static gain: C may be empty
        if len(mat) != r:
            return key, f"expected {r} × {c} ({what}: {n} states, {m} inputs, {p} outputs), got {len(mat)} rows"
        for i, row in enumerate(mat):
            if len(row) != c:
                return f"{key}[{i}]", f"expected {c} values ({key} is {r} × {c}: {what}), got {len(row)}"
    if s.states is not None and len(s.states) != n:
        return "states", f"expected {n} names (one per row of A), got {len(s.states)}"
    if s.windup_states is not None:
        if s.anti_windup is AntiWindup.NONE:
            return "windup_states", "only with anti_windup: conditional"
        known = s.state_names()
        for j, name in enumerate(s.windup_states):
            if name not in known:
                return f"windup_states[{j}]", (f"no state {name!r}; states: {', '.join(known) or 'none'}"
                                               + ("" if s.states is not None else " (name them with states)"))
    if s.dt is not None:
        if s.discretize is not None:
            return "discretize", "only for a continuous system (dt: null): this one is discrete"
        if s.sample_time is None or not math.isclose(s.dt, s.sample_time, rel_tol=1e-9, abs_tol=0.0):
            Ts = "null" if s.sample_time is None else f"{s.sample_time!r} s"
            return "dt", (f"is {s.dt!r} s but sample_time is {Ts}: a discrete system runs at the time base it was "
                          "made for (omit sample_time, or give the same)")
    return None


def line_signals(line: Line) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """``(measurements, references, inputs)`` of ``line`` in the controllers' convention: every
    ``t_<span>`` and ``v_<roller>`` (and ``x_<carriage>``, ``xdot_<carriage>`` of every carriage);
    ``r_t_<span>`` of every tension zone, ``r_x_<carriage>`` of every zone holding its carriage,
    and ``r_v``; ``u_<roller>`` of every driven roller, then ``u_<carriage>`` of every actuated
    carriage (:attr:`Line.input_names`, :class:`~tensionctl.design.base.Controller`)."""
    meas = tuple(sig.tension(sp.name) for sp in line.spans) + tuple(sig.speed(r.name) for r in line.rollers)
    meas += tuple(n for c in line.carriages for n in (sig.position(c.name), sig.carriage_speed(c.name)))
    refs = tuple(line.zone_reference(z).name for z in line.zones if line.zone_reference(z) is not None)
    return meas, refs + (sig.SPEED_REFERENCE,), line.input_names


def _kind(name: str) -> sig.SignalKind | None:
    """The kind of a signal name, None for a name outside the convention (a user's typo)."""
    try:
        return sig.signal(name).kind
    except ValueError:
        return None


def statespace_signal_problem(s: StateSpaceSettings, line: Line) -> tuple[str, str] | None:
    """The first signal name of a ``statespace`` entry that does not fit ``line``, as
    ``(field path, problem)``, or None: an input that is not a measurement or reference of the
    line, a reference missing, an output that is not a driven roller's input, one missing."""
    meas, refs, outs = line_signals(line)
    for j, name in enumerate(s.inputs):
        if name not in meas and name not in refs:
            hint = " (the roll radii feed the feed-forward only)" if _kind(name) is sig.SignalKind.RADIUS else ""
            return f"inputs[{j}]", (f"no signal {name!r} on this line{hint}; inputs are measurements t_<span> "
                                    f"({', '.join(m for m in meas if _kind(m) is sig.SignalKind.TENSION)}), v_<roller> "
                                    f"({', '.join(m for m in meas if _kind(m) is sig.SignalKind.SPEED)}) and the references "
                                    f"{', '.join(refs)}")
    missing = [r for r in refs if r not in s.inputs]
    if missing:
        return "inputs", (f"missing reference(s) {', '.join(missing)}: the controller reads every reference "
                          "(give zero columns of B and D for one it ignores)")
    for j, name in enumerate(s.outputs):
        if name not in outs:
            return f"outputs[{j}]", (f"{name!r} is not the input of a driven roller or an actuated carriage; "
                                     f"outputs: {', '.join(outs)}")
    missing = [u for u in outs if u not in s.outputs]
    if missing:
        return "outputs", (f"missing {', '.join(missing)}: the controller drives every driven roller and actuated "
                           "carriage (give zero rows of C and D for one it leaves alone)")
    return None
