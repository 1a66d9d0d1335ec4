"""Typed settings of each design method, mapped one-to-one from a design file's
``controllers`` list, and :func:`load_design` to read a whole design file.

Every key of a ``controllers`` entry is a field below, with its unit and default; unknown
keys, wrong types and out-of-range values are refused with the file, the field path and the
problem (:class:`~tensionctl.LineFileError`).
"""

from __future__ import annotations

import enum
import math
import os
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from .. import signals as sig
from ..errors import LineError, LineFileError, shorten
from ..line import Line, RollEquation, Transport
from ..linefile import line_from_mapping, read_yaml, schema_error
from ..materials import MaterialKind

__all__ = [
    "Method",
    "Structure",
    "PISettings",
    "LQRSettings",
    "MPCSettings",
    "MPCSolver",
    "StateSpaceSettings",
    "Discretize",
    "AntiWindup",
    "ControllerSettings",
    "DesignModel",
    "Design",
    "load_design",
    "design_from_mapping",
    "controller_settings",
    "SAMPLE_TIME_RANGE",
    "MAX_ITER_LIMIT",
    "MAX_CONTROLLER_STATES",
    "statespace_shape_problem",
    "statespace_signal_problem",
]

Name = Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_-]+$", max_length=64)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
Fraction = Annotated[float, Strict(), Field(gt=0, lt=1)]
Gain = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Flag = Annotated[bool, Strict()]
Bandwidth = Annotated[float, Strict(), Field(ge=1e-6, le=1e6, allow_inf_nan=False)]
"""A loop crossover, rad/s: from 1e-6 (a day per radian) to 1e6 (beyond any drive's current loop)."""
TorqueLimit = Annotated[float, Strict(), Field(gt=0, le=1e9, allow_inf_nan=False)]
"""A motor input limit, input units (N m for a unit torque gain): at most 1e9 (the largest reel
drives deliver about 1e6 N m)."""


SAMPLE_TIME_RANGE = (1e-6, 10.0)
"""Allowed controller sample times, s.  Below 1 µs no drive samples (current loops run at
8-32 kHz), the zero-order-hold model is the identity to within rounding (``A_d - I`` of order
1e-9 and less: the discrete designs lose their digits) and a 1 s run is already a million
controller samples; above 10 s the Nyquist frequency, 0.31 rad/s, is below any tension loop's
useful crossover (span time constants L/v are 0.01-10 s), and the free tension modes grow
by factors beyond double precision over one sample."""


def _sample_time_in_range(Ts: float) -> float:
    lo, hi = SAMPLE_TIME_RANGE
    if lo <= Ts <= hi:
        return Ts
    why = ("faster than any drive samples, and the discrete model would lose its digits" if Ts < lo
           else "its Nyquist frequency would be below any tension loop's crossover")
    raise PydanticCustomError("tensionctl", f"must be from {lo:g} to {hi:g} s: {why}")


SampleTime = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False), AfterValidator(_sample_time_in_range)]

MAX_ITER_LIMIT = 1_000_000
"""Largest OSQP iteration limit per MPC step: a million iterations already last seconds per
controller step on a short line (OSQP itself refuses, with a TypeError, counts beyond 32 bits)."""


class Method(str, enum.Enum):
    """Design methods."""

    PI = "pi"
    LQR = "lqr"
    MPC = "mpc"
    STATESPACE = "statespace"


class MPCSolver(str, enum.Enum):
    """The QP solver of an MPC step."""

    DAQP = "daqp"
    """DAQP, a dual active-set solver, on the condensed QP (states eliminated): the exact
    solution of the QP (an active set and its KKT system), hot-started from the last step's
    active set, with the last active set's region tested first (see
    :class:`~tensionctl.design.mpc.CondensedQP`)."""
    OSQP = "osqp"
    """OSQP (ADMM) on the sparse QP (states kept as variables), warm-started: approximate to its
    tolerance ``eps``."""


def _installed(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


DEFAULT_MPC_SOLVER = MPCSolver.DAQP if _installed("daqp") else MPCSolver.OSQP
"""``daqp`` when it is installed (a dependency of tensionctl), else ``osqp``."""


class Structure(str, enum.Enum):
    """LQR structure: one design per zone (couplings ignored) or one for the whole line."""

    DECENTRALISED = "decentralised"
    CENTRALISED = "centralised"


class DesignModel(BaseModel):
    """The span model and roll equation a design is made on (``controllers[].model``), when
    they are not the line's.  The law is the controller's ``material``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    transport: Optional[Transport] = None
    """``mass-balance`` or ``kinematic`` (the paper's Eq. 12); default the line's."""
    roll_equation: Optional[RollEquation] = None
    """``momentum`` or ``paper`` (Eqs. 1 and 4 as printed); default the line's."""


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Name
    """Controller name (used by ``--controller`` and in gain files)."""
    material: Optional[MaterialKind] = None
    """Which κ the design uses: ``neo-hookean`` (κ̄) or ``hookean`` (κ̄*); default the line's."""
    model: Optional[DesignModel] = None
    """Span model and roll equation of the model the design is made on (default: the line's);
    the design still runs on, and is checked on, the plant forms of ``requirements``."""
    sample_time: Optional[SampleTime] = 0.001
    """Controller sample time, s, from 1e-6 to 10 (:data:`SAMPLE_TIME_RANGE`); ``null`` for a
    continuous-time design (PI, LQR and a continuous ``statespace`` system only)."""
    torque_limits: dict[Name, TorqueLimit] = {}
    """Per driven roller, the largest |motor input| around zero, in input units (N m for a
    unit torque gain).  Default for each: 3 × the larger of its steady input and the input that
    accelerates it at 1 m/s²."""
    tune: Flag = False
    """Tune the controller to the file's requirements over its envelope (``tensionctl tune``)
    whenever ``design``, ``check`` or ``report`` builds it (minutes on a long line: to keep the
    result, write what ``tune`` prints into the entry instead)."""
    tune_evaluations: Annotated[int, Strict(), Field(ge=1, le=100_000)] = 150
    """Largest number of candidate controllers a ``tune: true`` run evaluates."""


class PILoop(BaseModel):
    """Per-zone overrides of a PI design (any omitted key takes the controller's value)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    speed_bandwidth: Optional[Bandwidth] = None
    """Crossover of the zone's inner speed loop, rad/s."""
    tension_bandwidth: Optional[Bandwidth] = None
    """Crossover of the zone's outer tension loop, rad/s."""
    phase_margin: Optional[Annotated[float, Strict(), Field(gt=0, lt=90)]] = None
    """Phase margin of both loops, degrees."""
    kp_speed: Optional[Gain] = None
    """Hand-entered speed-loop proportional gain, input units per m/s (with ki_speed)."""
    ki_speed: Optional[Gain] = None
    """Hand-entered speed-loop integral gain, input units per m (input per (m/s)·s)."""
    kp_tension: Optional[Gain] = None
    """Hand-entered tension-loop proportional gain, (m/s) per N."""
    ki_tension: Optional[Gain] = None
    """Hand-entered tension-loop integral gain, (m/s) per N s."""


class PISettings(_Settings):
    """Cascaded PI: per zone an outer tension PI feeding the speed reference of an inner
    speed PI on the owning roller; a speed PI on the master.  Tuned for a crossover and a
    phase margin on the zone's linear model, with steady-state and inertia feed-forward and
    anti-windup (conditional integration) against the torque limits."""

    method: Literal[Method.PI] = Method.PI
    speed_bandwidth: Bandwidth = 40.0
    """Crossover of the inner speed loops (and the master's), rad/s."""
    tension_bandwidth: Optional[Bandwidth] = None
    """Crossover of the outer tension loops, rad/s.  Default per zone: a fifth of the zone's
    lowest web-roller resonance (with its speed loop closed), at most a fifth of the speed
    crossover."""
    phase_margin: Annotated[float, Strict(), Field(gt=0, lt=90)] = 60.0
    """Phase margin of every loop, degrees."""
    loops: dict[Name, PILoop] = {}
    """Per-zone overrides, by zone (driven roller) name."""
    load_cell_filter: Optional[Positive] = 5.0
    """Cut-off of a first-order low-pass filter on each load cell, as a multiple of the zone's
    tension crossover (null: no filter).  It keeps the lightly damped web-roller resonance
    (typically 100-300 rad/s on stiff films) out of the tension loop; the loops are tuned with
    the filter in the plant."""
    reference_filter: Optional[Positive] = 1.0
    """Cut-off of a first-order prefilter on each tension setpoint, as a multiple of the zone's
    tension crossover (null: none).  Setpoint changes then reach the loop, and the steady-state
    feed-forward, at the loop's own pace instead of as a step; margins and disturbance
    rejection are unchanged."""
    schedule_points: Annotated[int, Strict(), Field(ge=1, le=50)] = 5
    """Radii from core to full roll at which the unwind and rewind zones are designed (1: no schedule)."""
    feedforward: Flag = True
    """Steady-state and inertia (acceleration) torque feed-forward."""
    gain_scale: dict[Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_-]+\.(kp|ki)_(speed|tension)$")],
                     Annotated[float, Strict(), Field(gt=0, le=1e6, allow_inf_nan=False)]] = {}
    """Multipliers on the tuned gains of a zone at every schedule radius, ``<zone>.kp_speed``,
    ``.ki_speed``, ``.kp_tension``, ``.ki_tension`` (absent: 1): what ``tensionctl tune`` finds,
    written back into the design file so that the tuned design is reproduced without tuning."""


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
    """Allowed speed deviation, as a fraction of the line speed."""
    integral_time: Positive = 0.5
    """Allowed integral of the tracking error is (allowed deviation) × this time, s."""
    input_fraction: Positive = 0.5
    """Allowed input deviation, as a fraction of the torque limit."""
    schedule_points: Annotated[int, Strict(), Field(ge=1, le=50)] = 5
    """Radii from core to full roll for the unwind and rewind zones (decentralised only)."""
    feedforward: Flag = True
    """Steady-state and inertia torque feed-forward."""


class MPCSettings(_Settings):
    """Linear MPC on the zero-order-hold model of the whole line, velocity form (offset-free):
    the QP is built once, each step updates vectors and warm- or hot-starts the solver."""

    method: Literal[Method.MPC] = Method.MPC
    sample_time: SampleTime = 0.01
    """Sample time, s, from 1e-6 to 10 (required: MPC is discrete)."""
    horizon: Annotated[int, Strict(), Field(ge=1, le=500)] = 20
    """Prediction horizon, steps."""
    tension_weight: Positive = 1.0
    """Weight on (tension error / setpoint)²."""
    speed_weight: Positive = 1.0
    """Weight on (speed error / line speed)²."""
    input_rate_weight: Positive = 1e-2
    """Weight on (input change per step / torque limit)²."""
    tension_band: Annotated[tuple[Fraction, Positive], Field()] = (0.2, 3.0)
    """Allowed tension as fractions of each zone's setpoint (lower > 0: the web never goes slack)."""
    speed_band: Annotated[tuple[NonNegative, Positive], Field()] = (0.0, 1.5)
    """Allowed roller speed as fractions of the line speed."""
    soft_penalty: Positive = 100.0
    """Exact-penalty weight of violations of the tension and speed bands (inputs are hard);
    larger values enforce the bands harder but slow OSQP down (conditioning)."""
    disturbance_gain: Annotated[float, Strict(), Field(gt=0, le=1)] = 0.5
    """Gain β of the constant-disturbance estimator (1: dead-beat, smaller: filters noise)."""
    solver: MPCSolver = DEFAULT_MPC_SOLVER
    """``daqp`` (default when installed): the exact solution of the condensed QP by a dual
    active-set method; ``osqp``: the sparse QP by ADMM to the tolerance ``eps``."""
    eps: Positive = 1e-4
    """OSQP absolute and relative tolerance (``solver: osqp``; DAQP solves exactly)."""
    max_iter: Annotated[int, Strict(), Field(ge=10, le=MAX_ITER_LIMIT)] = 4000
    """Solver iteration limit per step (OSQP's ADMM iterations, DAQP's active-set changes), at
    most :data:`MAX_ITER_LIMIT` (1e6)."""
    relinearise: Optional[Annotated[float, Strict(), Field(gt=0, le=1)]] = 0.05
    """Re-linearise the model at the measured roll radii (and rebuild the QP) when a roll's
    radius has moved by more than this fraction of its core-to-full range since the model was
    built: the MPC's counterpart of the PI and LQR gain schedules (roll inertia and the
    torque-to-tension gain change several-fold over a roll).  ``null``: never, the model at
    the design radii throughout."""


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
    ``t_<span>`` and ``v_<roller>``; ``r_t_<span>`` of every tension zone and ``r_v``; ``u_<roller>``
    of every driven roller (:class:`~tensionctl.design.base.Controller`)."""
    meas = tuple(sig.tension(sp.name) for sp in line.spans) + tuple(sig.speed(r.name) for r in line.rollers)
    refs = tuple(sig.tension_reference(line.spans[z.setpoint_span].name) for z in line.zones if z.setpoint_span is not None)
    return meas, refs + (sig.SPEED_REFERENCE,), tuple(sig.motor_input(line.rollers[i].name) for i in line.driven)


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
            return f"outputs[{j}]", f"{name!r} is not the input of a driven roller; outputs: {', '.join(outs)}"
    missing = [u for u in outs if u not in s.outputs]
    if missing:
        return "outputs", (f"missing {', '.join(missing)}: the controller drives every driven roller "
                           "(give zero rows of C and D for one it leaves alone)")
    return None


ControllerSettings = Union[PISettings, LQRSettings, MPCSettings, StateSpaceSettings]
_BY_METHOD: dict[str, type[_Settings]] = {"pi": PISettings, "lqr": LQRSettings, "mpc": MPCSettings,
                                          "statespace": StateSpaceSettings}
_EXPECTED = ", ".join(f"{m!r}" for m in list(_BY_METHOD)[:-1]) + f" or {list(_BY_METHOD)[-1]!r}"


def controller_settings(entry: Any, path: str = "controllers[0]") -> ControllerSettings:
    """Typed settings from one ``controllers`` entry (a mapping with a ``method``)."""
    if not isinstance(entry, dict):
        what = "nothing" if entry is None else type(entry).__name__
        raise LineError(path, f"must be a mapping of keys to values (got {what})")
    method = entry.get("method")
    if method is None:
        raise LineError(f"{path}.method", f"required key is missing; expected {_EXPECTED}")
    cls = _BY_METHOD.get(method if isinstance(method, str) else "")
    if cls is None:
        raise LineError(f"{path}.method", f"got {shorten(method)}; expected {_EXPECTED}")
    if cls is MPCSettings and "sample_time" in entry and entry["sample_time"] is None:
        raise LineError(f"{path}.sample_time", "MPC is discrete: give a positive sample time in s")
    try:
        settings = cls.model_validate(entry)
    except ValidationError as exc:
        raise plain_schema_error(exc, cls, path) from None
    if isinstance(settings, StateSpaceSettings):
        problem = statespace_shape_problem(settings)
        if problem:
            raise LineError(f"{path}.{problem[0]}", problem[1])
    return settings


_BOUNDS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number")


def _plain(error: Any) -> dict[str, Any]:
    """One pydantic error as init details, with pydantic's wording of bounds, integers, booleans,
    pairs, choices and mapping keys replaced by the loader's (``must be positive (got 0)``)."""
    kind, loc, got, ctx = error["type"], tuple(error["loc"]), error.get("input"), error.get("ctx") or {}
    text = None
    if kind in _BOUNDS:
        if isinstance(got, float) and not math.isfinite(got):
            text = "must be finite"
        elif kind == "greater_than":
            text = "must be positive" if ctx["gt"] == 0 else f"must be above {ctx['gt']:g}"
        elif kind == "greater_than_equal":
            text = "must not be negative" if ctx["ge"] == 0 else f"must be at least {ctx['ge']:g}"
        elif kind == "less_than":
            text = f"must be below {ctx['lt']:g}"
        elif kind == "less_than_equal":
            text = f"must be at most {ctx['le']:g}"
        else:
            text = "must be finite"
    elif kind == "tensionctl":  # our own validators' words
        text = error["msg"]
    elif kind in ("int_type", "int_from_float", "int_parsing"):
        text = "must be a whole number"
    elif kind in ("bool_type", "bool_parsing"):
        text = "must be true or false"
    elif kind == "tuple_type":
        text = "must be a list"
    elif kind in ("too_long", "too_short"):
        n = ctx.get("max_length") if kind == "too_long" else ctx.get("min_length")
        text = f"must be a list of {n} values"
    elif kind == "literal_error":
        return {"type": "enum", "loc": loc, "input": got, "ctx": {"expected": ctx["expected"]}}
    elif loc and loc[-1] == "[key]":  # a mapping key (a roller or zone name): report it at the mapping
        if kind == "string_type":
            return {"type": "invalid_key", "loc": loc[:-1], "input": got}
        loc, text = loc[:-2], f"key {loc[-2]!r}: " + (
            "name must be letters, digits, '_' and '-' only" if kind == "string_pattern_mismatch" else error["msg"]
        )
    if text is None:
        details = {"type": kind, "loc": loc, "input": got}
        if "ctx" in error:
            details["ctx"] = error["ctx"]
        return details
    return {"type": PydanticCustomError("tensionctl", text.replace("{", "{{").replace("}", "}}")), "loc": loc,
            "input": got}


def plain_schema_error(exc: ValidationError, root: type[BaseModel], prefix: str = "") -> LineError:
    """:func:`~tensionctl.linefile.schema_error` with the settings' bounds and choices in the
    loader's words (no "Input should be ...")."""
    plain = ValidationError.from_exception_data(exc.title, [_plain(e) for e in exc.errors()])
    return schema_error(plain, root, prefix)


def section_from(raw: Any, root: type[BaseModel], path: str) -> Any:
    """A design-file section (a mapping; None: the defaults) validated as ``root``, errors at
    ``path`` in the loader's words."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise LineError(path, f"must be a mapping of keys to values (got {type(raw).__name__})")
    try:
        return root.model_validate(raw)
    except ValidationError as exc:
        raise plain_schema_error(exc, root, path) from None


@dataclass(frozen=True)
class Design:
    """A design file: the line and its controller settings (requirements and scenarios are
    kept as read, for the verification layer)."""

    line: Line
    controllers: tuple[ControllerSettings, ...]
    requirements: Any = None
    scenarios: Any = None
    source: str | None = None
    envelope: Any = None

    def controller(self, name: str) -> ControllerSettings:
        for c in self.controllers:
            if c.name == name:
                return c
        names = ", ".join(c.name for c in self.controllers) or "none"
        raise KeyError(f"no controller {name!r} in the design; controllers: {names}")


def design_from_mapping(data: Any) -> Design:
    """A :class:`Design` from a mapping shaped like a design file."""
    line = line_from_mapping(data)
    raw = data.get("controllers") if isinstance(data, dict) and "line" in data else None
    if raw is None:
        raw = []
    if not isinstance(raw, list):
        raise LineError("controllers", f"must be a list (got {type(raw).__name__})")
    specs = tuple(controller_settings(e, f"controllers[{i}]") for i, e in enumerate(raw))
    seen: dict[str, int] = {}
    for i, c in enumerate(specs):
        if c.name in seen:
            raise LineError(f"controllers[{i}].name", f"duplicate controller name {c.name!r} (controllers[{seen[c.name]}])")
        seen[c.name] = i
        driven = {line.rollers[k].name for k in line.driven}
        for roller in c.torque_limits:
            if roller not in driven:
                raise LineError(
                    f"controllers[{i}].torque_limits.{roller}",
                    f"not a driven roller; driven rollers: {', '.join(sorted(driven))}",
                )
        if isinstance(c, PISettings):
            zones = {z.name for z in line.zones}
            for zone, loop in c.loops.items():
                if zone not in zones:
                    raise LineError(f"controllers[{i}].loops.{zone}", f"no such zone; zones: {', '.join(z.name for z in line.zones)}")
                given = [k for k in ("kp_speed", "ki_speed", "kp_tension", "ki_tension") if getattr(loop, k) is not None]
                pairs = ({"kp_speed", "ki_speed"}, {"kp_tension", "ki_tension"})
                for pair in pairs:
                    if len(pair & set(given)) == 1:
                        raise LineError(f"controllers[{i}].loops.{zone}", f"give both of {' and '.join(sorted(pair))} or neither")
        if isinstance(c, PISettings):
            tension_zones = {z.name for z in line.zones if z.setpoint_span is not None}
            for key in c.gain_scale:
                zone, gain = key.split(".")
                if zone not in zones:
                    raise LineError(f"controllers[{i}].gain_scale.{key}",
                                    f"no zone {zone!r}; zones: {', '.join(z.name for z in line.zones)}")
                if gain.endswith("_tension") and zone not in tension_zones:
                    raise LineError(f"controllers[{i}].gain_scale.{key}",
                                    f"zone {zone!r} has no tension loop (it is the master's speed loop)")
        if isinstance(c, StateSpaceSettings):
            problem = statespace_signal_problem(c, line)
            if problem:
                raise LineError(f"controllers[{i}].{problem[0]}", problem[1])
        if isinstance(c, MPCSettings):
            for band in ("tension_band", "speed_band"):
                if getattr(c, band)[0] >= getattr(c, band)[1]:
                    raise LineError(f"controllers[{i}].{band}", "lower fraction must be below the upper one")
    return Design(line, specs, data.get("requirements"), data.get("scenarios"), envelope=data.get("envelope"))


def load_design(path: str | os.PathLike[str]) -> Design:
    """Read a design file: the line and its ``controllers`` as typed settings.

    Raises
    ------
    LineFileError
        Naming the file, the field path and the problem.
    """
    file = os.fspath(path)
    data = read_yaml(file)
    try:
        design = design_from_mapping(data)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    return Design(design.line, design.controllers, design.requirements, design.scenarios, file, design.envelope)
