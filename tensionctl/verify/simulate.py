"""Closed-loop runs on the full nonlinear plant (or, for comparison, its linear model).

The plant (:class:`~tensionctl.NonlinearPlant`: time-varying roll radius and inertia) is
integrated with classical fixed-step RK4, its step sized to the stiffest mode of the plant's
Jacobian at the start (``h |λ|max <= 0.5``), several steps per controller sample.  The
controller runs sampled-data: at each sample it reads the measurements (with optional seeded
noise), returns saturated inputs, and these are held (zero-order hold) until the next sample.
A plant law and span model different from the design's are allowed; that is the point.

Two engines run the same loop (:class:`Engine`): PI, LQR and state-space designs run compiled
(:mod:`tensionctl._kernels`, :mod:`tensionctl._kernels_ss`: plant, RK4 and controller step in
machine code, about 0.3 µs per 1 ms sample on a 5-span line; the registry's
``compiled`` methods, each with its :class:`~tensionctl.design._kernel_arrays.KernelKind`),
MPC and anything else in numpy with the
controller's own :meth:`~Controller.step`, which is also the reference the compiled engine is
tested against.  Both fill the same raw record, and one post-processing turns it into signals,
events, status and metrics.

Non-physical states are reported, never silent: a span going slack (stretch below 1), a
diverging run (non-finite state, or speeds or tensions far outside any sensible range: the run
stops), saturation and, for MPC, solver failures.

Every run is bounded before it starts (:func:`plan_run`): at most ``max_steps`` RK4 steps
(default :data:`MAX_STEPS` compiled, :data:`MAX_STEPS_PYTHON` in numpy), a tenth of that in
controller samples, and :data:`MAX_RECORD` recorded values; a run beyond them is refused with
:class:`SimulationLimitError`, whose message says what to change (the duration, the sample
time, or the cap).
"""

from __future__ import annotations

import enum
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .. import progress as _progress
from .. import signals as sig
from ..design.base import Controller
from .._kernel_types import Measurements, PlantArrays, Record, RunSettings, Tables, scratch
from ..design.registry import method_entry
from ..line import Line, Transport
from ..linear import linearize
from ..materials import MaterialKind
from ..operating import operating_point
from ..plant import NonlinearPlant
from .carriage_metrics import carriage_metrics
from .eccentric_metrics import ripple_metrics
from .result import Event, SimulationResult, elastodynamic_coefficient, elastodynamic_term, zone_metrics
from .scenarios import Scenario

__all__ = ["Engine", "Event", "SimulationResult", "SimulationLimitError", "MAX_STEPS", "MAX_RECORD", "RunPlan",
           "plan_run", "sample_cap", "MAX_STEPS_PYTHON", "default_max_steps", "runs_compiled",
           "elastodynamic_term", "simulate", "simulate_linear", "zone_metrics", "input_info", "measurement_gains"]

MAX_STEPS = 20_000_000
"""Default cap on the RK4 steps of one run of the compiled engine (:func:`simulate`'s
``max_steps``): at about 2 µs per step on a short line, some 40 s of work.  The controller
samples of a run are capped at a tenth of the RK4 steps (:func:`sample_cap`): each also costs a
controller step and a row of the record."""

MAX_STEPS_PYTHON = 1_000_000
"""Default cap on the RK4 steps of one run of the python engine (MPC, or ``engine="python"``):
at about 90 µs per step and 0.2-1 ms per controller sample, a minute or two of work."""

MAX_RECORD = 100_000_000
"""Most values a run records (samples × recorded signals; 0.8 GB of float64), whatever
``max_steps`` allows: the bound on a long run's memory on a long line."""


class SimulationLimitError(ValueError):
    """A run would exceed its work or memory cap; raised before it starts, with what to change.

    Attributes
    ----------
    samples : int
        Controller samples the run needs.
    steps : int
        RK4 steps it needs (0 for the linear-model run, which has none).
    cap : int
        The cap it exceeds.
    """

    def __init__(self, message: str, samples: int, steps: int, cap: int) -> None:
        super().__init__(message)
        self.samples, self.steps, self.cap = samples, steps, cap


def sample_cap(max_steps: int) -> int:
    """The cap on controller samples that goes with a cap of ``max_steps`` RK4 steps."""
    return max(1, max_steps // 10)


def default_max_steps(python: bool) -> int:
    """The default RK4 step cap of a run on the python engine (``True``) or the compiled one."""
    return MAX_STEPS_PYTHON if python else MAX_STEPS


def runs_compiled(controller: Controller, engine: "Engine | str" = "auto") -> bool:
    """Whether :func:`simulate` runs ``controller`` on the compiled engine."""
    from .._jit import available

    return Engine(engine) is not Engine.PYTHON and method_entry(controller).compiled and available()


def _check_cap(max_steps: int | None, python: bool = False) -> int:
    cap = default_max_steps(python) if max_steps is None else max_steps
    if isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) or cap < 1:
        raise ValueError(f"max_steps must be a whole number of RK4 steps >= 1 (got {max_steps!r})")
    return int(cap)


def _check_timing(duration: float, Ts: float) -> None:
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"the scenario's duration must be a positive finite time in s (got {duration!r})")
    if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"the sample time must be a positive finite time in s (got {Ts!r})")


def _samples(scenario: Scenario, Ts: float, cap: int, what: str) -> int:
    """Controller samples of a run (the sample at t = 0 included), refused above the sample cap."""
    _check_timing(scenario.duration, Ts)
    ratio = scenario.duration / Ts
    limit = sample_cap(cap)
    if ratio + 1 > limit:
        raise SimulationLimitError(
            f"{what} {scenario.name!r} needs {ratio + 1:.4g} controller samples ({scenario.duration:g} s at "
            f"{Ts:g} s), above the cap of {limit:.4g} (a tenth of max_steps {cap:.4g}): shorten the duration, "
            "lengthen the sample time or raise max_steps (--max-steps)", int(min(ratio + 1, 2**62)), 0, limit)
    return int(round(ratio)) + 1


def _check_record(n: int, width: int, scenario: Scenario) -> None:
    if n * width > MAX_RECORD:
        raise SimulationLimitError(
            f"run {scenario.name!r} would record {n} samples × {width} signals = {n * width:.4g} values "
            f"({8 * n * width / 1e9:.3g} GB), above {MAX_RECORD:.0e}: shorten the duration or lengthen the "
            "sample time", n, 0, MAX_RECORD)


class Engine(str, enum.Enum):
    """How :func:`simulate` runs the loop.

    ``compiled``: plant, integrator and controller step compiled with numba (PI, LQR and
    state-space controllers);
    ``python``: the reference loop in numpy, the controller's own :meth:`~Controller.step`
    (any controller, MPC included); ``auto``: compiled when the controller has a compiled step
    and numba is importable, else python.
    """

    AUTO = "auto"
    COMPILED = "compiled"
    PYTHON = "python"


@dataclass
class _Run:
    """Everything a loop needs, set up once; and the raw record a loop fills."""

    line: Line
    plant: NonlinearPlant
    Ts: float
    substeps: int
    n: int
    tracked: list[str]  # the controller's zone references, r_t_<span> or r_x_<carriage>
    meas_kind: np.ndarray  # 0 span tension, 1 roller speed, 2 roll radius
    meas_index: np.ndarray  # the span (tensions), else the state in the plant's layout
    is_t: np.ndarray
    lc_pole: float
    r: np.ndarray  # (n, n_refs): tension setpoints of the tracked zones, then the line speed
    d: np.ndarray  # (n, n_rollers) torque disturbances
    noise: np.ndarray  # (n, n_meas) noise samples, or (0, n_meas) for none
    speed_limit: float
    stretch_limit: float  # the stretch at the tension limit: the divergence check compares stretches
    block: np.ndarray = field(init=False)  # (rows, n): every float row below, one allocation
    X: np.ndarray = field(init=False)
    U: np.ndarray = field(init=False)
    HIT: np.ndarray = field(init=False)
    DLAM: np.ndarray = field(init=False)
    T: np.ndarray = field(init=False)  # (n_spans, n) span tensions, filled after the loop
    E: np.ndarray = field(init=False)  # (n_spans, n) elastodynamic term, filled after the loop
    R: np.ndarray = field(init=False)  # (n_refs, n) the references, a row each, filled after the loop
    last: int = 0
    rhs_calls: int = 0
    compile_time: float = 0.0  # first compiled run in the process: numba's compile or cache load, s
    kernel_plant: PlantArrays | None = None  # set by a compiled run: its post-processing runs compiled too
    controller_events: list[tuple[int, str]] = field(default_factory=list)
    meas_gain: np.ndarray | None = None  # (n_meas,) each sensor's reading per unit of the true value (load cells')

    def __post_init__(self) -> None:
        # one row per signal, all the float rows in one block: the allocator keeps one freed
        # block for the next run where it returned seven arrays to the system, so repeated runs
        # fault no fresh pages (60 s at 1 kHz on the 5-span line: about 5000 page faults and
        # 9-11 ms a run before, 0 from the fourth run); columns past ``last`` are never read
        p, m, ns = self.plant, self.plant.n_inputs, self.plant.n_spans
        rows = np.cumsum([0, p.n_states, m, ns, ns, ns, self.r.shape[1]])
        self.block = np.empty((int(rows[-1]), self.n))
        self.X, self.U, self.DLAM, self.T, self.E, self.R = (self.block[a:b] for a, b in zip(rows[:-1], rows[1:]))
        self.HIT = np.zeros((m, self.n), bool)


def _rk4(f, x, h, n):
    """``n`` classical RK4 steps of ``h``; returns the new state and ``f`` at the initial one."""
    k1_first = None
    for _ in range(n):
        k1 = f(x)
        k1_first = k1 if k1_first is None else k1_first
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x, k1_first


def _stiffest_rate(plant: NonlinearPlant) -> float:
    """Largest |eigenvalue| of the plant's Jacobian at its operating point, 1/s: dense for short
    lines, by ARPACK on the sparse (block-tridiagonal) Jacobian for long ones, whose dense
    eigendecomposition would cost more than the run."""
    jac = plant.jacobian(0.0, plant.x0, plant.u0)
    if jac.shape[0] > 80:
        from scipy.sparse import csr_matrix
        from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigs

        try:
            # the modes of a long line cluster near the largest: a wide Krylov space converges
            # in a few restarts (1e-6 relative is ample for sizing a step)
            vals = eigs(csr_matrix(jac), k=1, which="LM", tol=1e-6, ncv=40, return_eigenvectors=False,
                        v0=np.ones(jac.shape[0]))
            return float(np.abs(vals).max())
        except (ArpackNoConvergence, ArpackError):
            pass
    return float(np.abs(np.linalg.eigvals(jac)).max())


def _zone_references(line: Line, names: tuple[str, ...], tracked: list[str], r_t: np.ndarray,
                     scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """The controller's zone references (``names`` without ``r_v``) from the tension setpoints of
    the ``tracked`` spans (columns of ``r_t``): a zone holding its carriage gets the carriage's
    position setpoint with the scenario's changes (a roll change), shape (n_times, len(names))."""
    col = {sig.tension_reference(s): k for k, s in enumerate(tracked)}
    held = {c.name: c.position for c in line.carriages if c.position is not None}
    x_r = scenario.positions(times, held)
    out = np.empty((r_t.shape[0], len(names)))
    for k, name in enumerate(names):
        s = sig.signal(name)
        out[:, k] = r_t[:, col[name]] if s.kind is sig.SignalKind.TENSION_REFERENCE else x_r[s.element]
    return out


def _setup(line: Line, controller: Controller, scenario: Scenario):
    if scenario.radii:
        line = line.with_radii(dict(scenario.radii))
    tracked = [line.spans[z.setpoint_span].name for z in line.zones if z.setpoint_span is not None]
    base_t = {s: line.spans[line.span_index(s)].tension for s in tracked}
    return line, tracked, base_t


@dataclass(frozen=True)
class RunPlan:
    """The size of a run, known before it starts (:func:`plan_run`)."""

    line: Line
    """The line at the scenario's initial radii."""
    plant: NonlinearPlant
    samples: int
    """Controller samples, the one at t = 0 included."""
    substeps: int
    """RK4 steps per sample."""

    @property
    def steps(self) -> int:
        """RK4 steps of the whole run."""
        return (self.samples - 1) * self.substeps


def plan_run(line: Line, scenario: Scenario, sample_time: float, *, material: MaterialKind | str | None = None,
             transport: Transport | str | None = None, substeps: int | None = None,
             max_steps: int | None = None, python: bool = False) -> RunPlan:
    """Samples and RK4 steps of a run of ``scenario`` on ``line`` at ``sample_time``, checked
    against the caps before anything is computed: no controller is needed, so a command can
    refuse a run before it designs one.

    ``python`` picks the default cap: the python engine's (:data:`MAX_STEPS_PYTHON`) or the
    compiled one's (:data:`MAX_STEPS`).

    Raises
    ------
    SimulationLimitError
        More than ``max_steps`` RK4 steps, more than a tenth of it in samples, or more than
        :data:`MAX_RECORD` recorded values.
    ValueError
        A duration, sample time, substep count or cap that is not a positive finite number.
    """
    cap = _check_cap(max_steps, python)
    Ts = sample_time
    n = _samples(scenario, Ts, cap, "scenario")
    if scenario.radii:
        line = line.with_radii(dict(scenario.radii))
    plant = NonlinearPlant(line, material=material, transport=transport, eccentric=scenario.eccentric)
    # recorded per sample: states, inputs (and their saturation), span rates, references,
    # disturbances and noise; the result holds about as much again as named signals
    n_refs = sum(z.setpoint_span is not None for z in line.zones) + 1
    width = 2 * (plant.n_states + 2 * plant.n_inputs + plant.n_spans + n_refs + plant.n_rollers) \
        + (plant.n_states + 2 if any(scenario.noise.values()) else 0)
    _check_record(n, width, scenario)
    if substeps is None:
        rate = _stiffest_rate(plant)
        if not math.isfinite(rate):
            raise ValueError(f"line {line.name!r}: the plant's Jacobian at the operating point is not finite")
        per_sample = Ts * rate / 0.5
        per_sample = float(math.ceil(per_sample)) if per_sample < 1e15 else per_sample  # no ceil() of a huge one
        if (n - 1) * per_sample > cap:
            raise SimulationLimitError(
                f"scenario {scenario.name!r} needs {(n - 1) * per_sample:.4g} RK4 steps ({n - 1} samples of "
                f"{Ts:g} s, {per_sample:.4g} steps each for the plant's fastest mode, {rate:.4g} 1/s), "
                f"above the cap of max_steps {cap:.4g}: shorten the duration or raise max_steps (--max-steps)"
                + ("; a mode this fast comes from a near-zero roller inertia or a very short, stiff span: check "
                   "the line" if per_sample > 1e3 else ""),
                n, int(min((n - 1) * per_sample, 2**62)), cap)
        substeps = max(1, int(per_sample))
    elif isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be a whole number >= 1 (got {substeps!r})")
    elif (n - 1) * substeps > cap:
        raise SimulationLimitError(
            f"scenario {scenario.name!r} needs {(n - 1) * substeps:.4g} RK4 steps ({n - 1} samples × {substeps} "
            f"substeps), above the cap of max_steps {cap:.4g}: shorten the duration, use fewer substeps or raise "
            "max_steps (--max-steps)", n, (n - 1) * substeps, cap)
    return RunPlan(line, plant, n, int(substeps))


def simulate(
    line: Line,
    controller: Controller,
    scenario: Scenario,
    *,
    material: MaterialKind | str | None = None,
    transport: Transport | str | None = None,
    sample_time: float | None = None,
    substeps: int | None = None,
    engine: Engine | str = Engine.AUTO,
    max_steps: int | None = None,
) -> SimulationResult:
    """Run ``controller`` on the nonlinear plant of ``line`` through ``scenario``.

    Parameters
    ----------
    line : Line
        The plant's line (the controller may have been designed for another material).
    controller : Controller
    scenario : Scenario
    material, transport : optional
        Plant law and span model (default the line's).
    sample_time : float, optional
        Controller period, s (default the controller's; 1 ms for continuous designs).
    substeps : int, optional
        RK4 steps per sample (default sized to the stiffest plant mode).
    engine : Engine or str
        ``auto`` (default), ``compiled`` or ``python`` (see :class:`Engine`); both engines give
        the same run to rounding.

    The controller measures what its sensors read: a span's load cell ``load_cell_gain``
    times the tension (:attr:`~tensionctl.line.Span.load_cell_gain`; on a damped web times
    ``t_e + c λ̇/λ``), plus the scenario's noise, through its load-cell filter; the result's
    ``t_<span>`` signals and metrics are the true tensions.
    max_steps : int, optional
        Cap on the run's RK4 steps (samples × substeps; default :data:`MAX_STEPS` on the
        compiled engine, :data:`MAX_STEPS_PYTHON` on the python one); the controller samples are
        capped at a tenth of it.

    Raises
    ------
    SimulationLimitError
        Before the run starts, if it would exceed ``max_steps`` RK4 steps, a tenth of that in
        samples, or :data:`MAX_RECORD` recorded values.
    """
    engine = Engine(engine)
    Ts = sample_time or controller.sample_time or 1e-3
    plan = plan_run(line, scenario, Ts, material=material, transport=transport, substeps=substeps,
                    max_steps=max_steps, python=not runs_compiled(controller, engine))
    line, plant, n, substeps = plan.line, plan.plant, plan.samples, plan.substeps
    _, tracked, base_t = _setup(line, controller, scenario)  # line: at the initial radii already
    rollers = tuple(r.name for r in line.rollers)
    meas_names = controller.measurement_names
    kind, index = _measurement_index(plant, meas_names)
    noise_std = np.array([scenario.noise.get(k.value, 0.0) if k in (sig.SignalKind.TENSION, sig.SignalKind.SPEED)
                          else 0.0 for k in (sig.signal(m).kind for m in meas_names)])
    times = np.arange(n) * Ts
    r_t, r_v, d = scenario.tables(times, tuple(tracked), base_t, line.speed, rollers)
    r_t = _zone_references(line, controller.reference_names[:-1], tracked, r_t, scenario, times)
    noise = (noise_std * np.random.default_rng(scenario.seed).standard_normal((n, len(meas_names)))
             if np.any(noise_std) else np.zeros((0, len(meas_names))))
    run = _Run(line, plant, Ts, int(substeps), n, list(controller.reference_names[:-1]), kind, index,
               np.array([sig.signal(m).kind is sig.SignalKind.TENSION for m in meas_names]),
               math.exp(-Ts / scenario.load_cell_filter) if scenario.load_cell_filter else 0.0,
               np.column_stack([r_t, r_v]), d, noise, 10 * line.speed + 10,
               float(plant.law.stretch(100 * (max(base_t.values()) if base_t else 1.0))),
               meas_gain=measurement_gains(line, meas_names))
    controller.reset()
    t0_wall = _time.perf_counter()
    used = _run_compiled(run, controller, engine) if engine is not Engine.PYTHON else None
    if used is None:
        _run_python(run, controller)
        used = Engine.PYTHON
    return _result(run, controller, scenario, rollers, used, _time.perf_counter() - t0_wall - run.compile_time)


def _run_compiled(run: _Run, controller: Controller, engine: Engine) -> Engine | None:
    """Run the loop compiled if the controller and machine allow; None if not (auto)."""
    from .._jit import available
    from ..design._kernel_arrays import compiled_step

    cs = compiled_step(controller, run.Ts) if available() else None
    if cs is None:
        if engine is Engine.COMPILED:
            why = "numba is not importable" if not available() else \
                f"controller {controller.name!r} ({controller.settings.method.value}) has no compiled step"
            raise ValueError(f"engine 'compiled' is not available: {why}; use engine 'python' or 'auto'")
        return None
    from ..design._kernel_arrays import finish_compiled_step

    # the kind names its closed-loop kernel (an eccentric roll's loop compiled apart)
    kernel = cs.kind.loop(eccentric=True) if run.plant.eccentric is not None else cs.kind.loop()
    P = run.plant.kernel_arrays()
    settings = RunSettings(h=run.Ts / run.substeps, substeps=np.int64(run.substeps), Ts=run.Ts,
                           speed_limit=run.speed_limit, stretch_limit=run.stretch_limit, lc_pole=run.lc_pole,
                           driven=np.asarray(run.line.driven, np.int64))
    meas = Measurements(kind=run.meas_kind, index=run.meas_index, is_tension=run.is_t, gain=run.meas_gain)
    tables = Tables(r=run.r, d=run.d, noise=run.noise)
    rec = Record(X=run.X, U=run.U, HIT=run.HIT, DLAM=run.DLAM)
    plant = run.plant
    W = scratch(len(run.meas_kind), run.U.shape[0], plant.n_rollers, plant.n_states, plant.n_spans,
                len(run.line.carriages))
    if not kernel.signatures:  # first use in this process: compile, or load numba's cache, apart
        _progress.compile_notice(kernel)  # one line on stderr (CLI, not --quiet) when there is no cache yet
        t0 = _time.perf_counter()
        kernel(run.plant.x0.copy(), P, settings, meas, Tables(*(a[:1] for a in tables)),
               Record(*(a[:, :1].copy() for a in rec)), cs.params, type(cs.state)(*(a.copy() for a in cs.state)),
               cs.feedforward, W)
        run.compile_time = _time.perf_counter() - t0
    x = run.plant.x0.copy()
    last, calls = kernel(x, P, settings, meas, tables, rec, cs.params, cs.state, cs.feedforward, W)
    run.last, run.rhs_calls, run.kernel_plant = int(last), int(calls), P
    hit = run.HIT[:, : run.last]
    finish_compiled_step(controller, cs, run.last, int(hit.any(axis=0).sum()),
                         hit[:, -1].copy() if run.last else np.zeros(run.U.shape[0], bool))
    return Engine.COMPILED


def _run_python(run: _Run, controller: Controller) -> None:
    """The reference loop: numpy plant, RK4 in numpy, the controller's own step."""
    plant, Ts, h = run.plant, run.Ts, run.Ts / run.substeps
    x = plant.x0.copy()
    y_filt: np.ndarray | None = None
    nr, ns = plant.n_rollers, plant.n_spans
    run.last = run.n
    for k in range(run.n):
        t = k * Ts
        tens = plant.tensions(x)
        if not (np.all(np.isfinite(x)) and np.all(np.abs(x[:nr]) < run.speed_limit)
                and np.all(x[nr:nr + ns] < run.stretch_limit)):
            run.last = k
            break
        run.X[:, k] = x
        y = np.where(run.meas_kind == 0, tens[np.minimum(run.meas_index, ns - 1)], x[run.meas_index])
        y = run.meas_gain * y  # what the sensors read: a load cell's calibration times the tension
        if len(run.noise):
            y = y + run.noise[k]
        if run.lc_pole:  # first-order load-cell filter on the measured tensions
            p = run.lc_pole
            y_filt = y.copy() if y_filt is None else np.where(run.is_t, p * y_filt + (1 - p) * y, y)
            y = y_filt
        u = controller.step(y, run.r[k], dt=Ts)
        run.U[:, k] = u
        run.HIT[:, k] = [nm in controller.info.saturated for nm in controller.input_names]
        if controller.info.status not in ("ok", "solved", "solved inaccurate"):
            run.controller_events.append((k, f"{controller.name}: {controller.info.status}"))
        if k == run.n - 1:
            run.DLAM[:, k] = plant.rhs(t, x, u, run.d[k])[plant.layout.block(sig.SignalKind.STRETCH)]
            run.rhs_calls += 1
            break
        x, k1 = _rk4(lambda z: plant.rhs(t, z, u, run.d[k]), x, h, run.substeps)
        run.DLAM[:, k] = k1[plant.layout.block(sig.SignalKind.STRETCH)]
        run.rhs_calls += 4 * run.substeps


def _events(run: _Run, controller: Controller, X: np.ndarray) -> tuple[list[Event], str]:
    """Events and status from the record (``X`` its states, one row each), in the order a
    step-by-step loop meets them."""
    line, Ts, last = run.line, run.Ts, run.last
    slack = (X[run.plant.layout.block(sig.SignalKind.STRETCH)] < 1.0).T  # (last, n_spans)
    found: list[tuple[int, int, int, Event]] = []
    any_slack = bool(slack.any())
    if any_slack:
        prev = np.vstack([np.zeros((1, line.n_spans), bool), slack[:-1]])
        for k, j in zip(*np.nonzero(slack & ~prev)):
            found.append((k, 0, j, Event(k * Ts, "slack", f"span {line.spans[j].name} went slack")))
        for k, j in zip(*np.nonzero(~slack & prev)):
            found.append((k, 1, j, Event(k * Ts, "slack-end", f"span {line.spans[j].name} taut again")))
    hit = run.HIT[:, :last]
    for a in np.nonzero(hit.any(axis=1))[0]:
        k = int(np.argmax(hit[a]))
        found.append((k, 2, int(a), Event(k * Ts, "saturation", f"{controller.input_names[a]} at its limit")))
    for i, (k, detail) in enumerate(run.controller_events):
        found.append((k, 3, i, Event(k * Ts, "controller", detail)))
    stopped = False
    for c in line.carriages:  # the plant has no end stops: leaving the stroke is reported, never clipped
        x = X[run.plant.layout.position(c.name)]
        out = (x < c.stroke[0]) | (x > c.stroke[1])
        ks = np.nonzero(out)[0]
        if ks.size:
            stopped = True
            side = "x_min" if x[ks[0]] < c.stroke[0] else "x_max"
            found.append((ks[0], 3, -1, Event(ks[0] * Ts, "end-stop", f"carriage {c.name} reached its end stop "
                                              f"({side}); the run past it is not physical")))
    if last < run.n:
        found.append((last, 4, 0, Event(last * Ts, "diverged", "state left the physical range; run stopped")))
    found.sort(key=lambda e: e[:3])
    events = [e[3] for e in found]
    status = "diverged" if last < run.n else ("slack" if any_slack else ("end-stop" if stopped else "ok"))
    return events, status


def input_info(line: Line, controller: Controller) -> dict[str, dict[str, object]]:
    """Per motor input ``u_<roller>`` of ``controller``: its ``roller``, ``torque_gain`` (N m of
    roller torque per unit of input, so that the torque is ``torque_gain * u``) and ``limit``
    (largest ``|u|`` the controller commands, in units of input); per force input
    ``u_<carriage>`` of an actuated carriage its ``carriage``, ``force_gain`` (N per unit) and
    ``limit``.  A run's JSON metadata carries
    it (``inputs``) so that a plot of the run can draw torques with their limits."""
    gains = {r.name: r.torque_gain for r in line.rollers}
    forces = {c.name: c.force_gain for c in line.carriages if c.actuated}
    out = {}
    for name, lim in zip(controller.input_names, controller.limits):
        element = sig.signal(name).element
        if element in forces:  # an actuated carriage's input: force = force_gain * u, N
            out[name] = {"carriage": element, "force_gain": float(forces[element]), "limit": float(lim)}
        else:
            out[name] = {"roller": element, "torque_gain": float(gains[element]), "limit": float(lim)}
    return out


def _result(run: _Run, controller: Controller, scenario: Scenario, rollers: tuple[str, ...], engine: Engine,
            wall: float) -> SimulationResult:
    line, plant, last = run.line, run.plant, run.last
    X, tens, ed, U, r = _rows(run)  # one row per signal: every signal below is a contiguous row
    lam = X[plant.layout.block(sig.SignalKind.STRETCH)]
    out: dict[str, np.ndarray] = {sig.tension(s.name): tens[j] for j, s in enumerate(line.spans)}
    out.update({sig.speed(name): X[i] for i, name in enumerate(rollers)})
    out.update({nm: U[a] for a, nm in enumerate(controller.input_names)})
    out.update({sig.radius(r.name): X[plant.layout.radius(r.name)] for r in line.rolls})
    for c in line.carriages:  # x_, xdot_ and the load F_ = F0 + η u_<carriage> (F0 on a passive one)
        out[sig.position(c.name)] = X[plant.layout.position(c.name)]
        out[sig.carriage_speed(c.name)] = X[plant.layout.carriage_speed(c.name)]
        F = np.full(last, float(c.preload))
        if c.actuated:
            F = F + c.force_gain * U[controller.input_names.index(sig.force_input(c.name))]
        out[sig.carriage_force(c.name)] = F
    out.update({name: r[k] for k, name in enumerate(run.tracked)})  # r_t_<span>, r_x_<carriage>
    out[sig.SPEED_REFERENCE] = r[-1]
    out.update({f"e_{s.name}": ed[j] for j, s in enumerate(line.spans)})
    events, status = _events(run, controller, X)
    res = SimulationResult(
        time=np.arange(last) * run.Ts,
        signals=out,
        status=status,
        events=events,
        counters={
            "controller_steps": controller.info.steps,
            "rhs_evaluations": run.rhs_calls,
            "saturated_steps": controller.info.saturated_steps,
            "failed_steps": controller.info.failed_steps,
            "relinearised": controller.info.relinearised,
            "substeps": run.substeps,
            "wall_time": wall,
            "compile_time": run.compile_time,
        },
        meta={
            "line": line.name,
            "controller": controller.name,
            "method": controller.settings.method.value,
            "design_material": controller.material.value,
            "plant_material": plant.law.kind.value,
            "transport": plant.transport.value,
            "scenario": scenario.name,
            "sample_time": run.Ts,
            "engine": engine.value,
            "inputs": input_info(line, controller),
        },
    )
    if scenario.eccentric is not None:  # the eccentric roll's angle, and each span's ripple at its rotation
        angle = scenario.eccentric.angle_signal()
        out[angle.name] = X[plant.layout.index(angle)]
        res.eccentric = ripple_metrics(res.time, out, line, scenario, plant.operating_point.tension)
    res.metrics = zone_metrics(res, line, controller, scenario)
    if line.carriages:  # the mass check reads the stretches
        stretches = {sig.stretch(sp.name): lam[j] for j, sp in enumerate(line.spans)}
        res.carriages = carriage_metrics(res.time, {**out, **stretches}, line,
                                         float(plant.law.stretch(line.wound_tension)), scenario)
    return res


def _rows(run: _Run) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The record one row per signal: the states (n_states, last), the span tensions
    (n_spans, last), N (what acts on the rollers and what the load cells read: on a damped web
    ``law(λ) + c λ̇/λ``), the elastodynamic term (n_spans, last), N, the inputs (n_inputs, last)
    and the references (n_refs, last).

    After a compiled run compiled too (:mod:`tensionctl._kernels_post`: one pass each, no
    temporaries), else in numpy; the two are the same to the bit (``tests/verify/test_post.py``).
    """
    last, plant = run.last, run.plant
    X, U = run.X[:, :last], run.U[:, :last]  # the record's own rows
    lam = X[plant.layout.block(sig.SignalKind.STRETCH)]
    T, E, R = run.T[:, :last], run.E[:, :last], run.R[:, :last]  # the rows the record's block holds for them
    if run.kernel_plant is None or last < 3:
        T[:] = np.asarray(plant.tensions(X.T), float).T.reshape(lam.shape)
        E[:] = elastodynamic_term(run.line, lam, run.DLAM[:, :last], run.Ts)
        R[:] = run.r[:last].T
        return X, T, E, U, R
    from .._kernels_post import elastodynamic_into, rows_into, tensions_into

    rows_into(run.r, last, run.R)
    tensions_into(run.X, last, run.kernel_plant, np.empty(plant.n_states), run.T)
    elastodynamic_into(lam, run.DLAM, last, run.Ts, elastodynamic_coefficient(run.line), run.E)
    return X, T, E, U, R


def _measurement_index(plant: NonlinearPlant, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(kind, index)`` of each measurement: kind 0 span tension (index the span), 1 roller speed,
    2 a state read as it is, a roll radius or a carriage's position or speed (index the state in
    the plant's layout)."""
    kind, index = [], []
    for nm in names:
        s = sig.signal(nm)
        if s.kind is sig.SignalKind.TENSION:
            kind.append(0)
            index.append(plant.line.span_index(s.element))
        elif s.kind is sig.SignalKind.SPEED:
            kind.append(1)
            index.append(plant.layout.speed(s.element))
        elif s.kind in (sig.SignalKind.RADIUS, sig.SignalKind.POSITION, sig.SignalKind.CARRIAGE_SPEED):
            kind.append(2)  # a state read as it is: a roll radius, a carriage's position or speed
            index.append(plant.layout.index(s))
        else:
            raise ValueError(f"{nm!r} is not a measurement (t_<span>, v_<roller>, R_<roll>, x_<carriage>, "
                             "xdot_<carriage>)")
    return np.array(kind, np.int64), np.array(index, np.int64)


def measurement_gains(line: Line, names: tuple[str, ...]) -> np.ndarray:
    """What each sensor of the measurements ``names`` reads per unit of the true value, shape
    (len(names),): a span tension's load cell its :attr:`~tensionctl.line.Span.load_cell_gain`,
    every other measurement 1."""
    out = np.ones(len(names))
    for k, nm in enumerate(names):
        s = sig.signal(nm)
        if s.kind is sig.SignalKind.TENSION:
            out[k] = line.spans[line.span_index(s.element)].load_cell_gain
    return out


def simulate_linear(line: Line, controller: Controller, scenario: Scenario, *, material=None,
                    max_steps: int | None = None) -> SimulationResult:
    """The same closed loop on the exact linear model (ZOH at the controller period, radius
    frozen at the scenario's start), with the scenario's noise and load-cell filter: for
    checking the nonlinear run at small amplitude.  Signals, metrics and events as
    :func:`simulate` (a span whose tension falls to zero or below is reported as slack), without
    the elastodynamic term.  Its samples are capped as :func:`simulate`'s on the python engine (a
    tenth of ``max_steps``, default :data:`MAX_STEPS_PYTHON`), before the run starts
    (:class:`SimulationLimitError`)."""
    if scenario.eccentric is not None:
        raise ValueError(f"scenario {scenario.name!r} has an eccentric roll, which the linear model (radius and "
                         "angle frozen) does not hold: run it on the nonlinear plant (simulate)")
    cap = _check_cap(max_steps, python=True)
    Ts = controller.sample_time or 1e-3
    n = _samples(scenario, Ts, cap, "scenario")
    line, tracked, base_t = _setup(line, controller, scenario)
    _check_record(n, 2 * (line.n_spans + 2 * line.n_rollers + len(controller.input_names) + len(tracked) + 3),
                  scenario)
    model = linearize(line, "exact", material=material)
    dm = model.discretize(Ts)
    m = len(model.inputs)
    x_op = np.array([model.x_op[s] for s in model.states])
    op = operating_point(line, material)
    u_op = np.array([op.torque[line.rollers[i].name] for i in line.driven] + [0.0] * len(line.actuated))
    rollers = tuple(r.name for r in line.rollers)
    names = controller.measurement_names
    col = {s: k for k, s in enumerate(model.states)}
    R = np.array([line.unwind.radius, line.rewind.radius])
    meas = [sig.signal(nm) for nm in names]
    in_model = [s.kind in (sig.SignalKind.TENSION, sig.SignalKind.SPEED, sig.SignalKind.POSITION,
                           sig.SignalKind.CARRIAGE_SPEED) for s in meas]
    pick = [col[nm] if m else None for nm, m in zip(names, in_model)]
    rolls = [r.name for r in line.rolls]
    radius_of = [rolls.index(s.element) if s.kind is sig.SignalKind.RADIUS else 0 for s in meas]
    rng = np.random.default_rng(scenario.seed)
    noise = np.array([scenario.noise.get(s.kind.value, 0.0) if m and s.kind is not sig.SignalKind.POSITION else 0.0
                      for s, m in zip(meas, in_model)])
    is_t = np.array([s.kind is sig.SignalKind.TENSION for s in meas])
    gain = measurement_gains(line, names)  # the load cells' calibration, as the nonlinear run's
    lc_pole = math.exp(-Ts / scenario.load_cell_filter) if scenario.load_cell_filter else 0.0
    y_filt = None
    x = np.zeros(model.n_states)
    out = {sig.tension(s.name): np.zeros(n) for s in line.spans}
    out.update({sig.speed(r): np.zeros(n) for r in rollers})
    out.update({nm: np.zeros(n) for nm in controller.input_names})
    out.update({sig.radius(r.name): np.full(n, R[k]) for k, r in enumerate(line.rolls)})
    refs = controller.reference_names[:-1]
    out.update({name: np.zeros(n) for name in refs})
    out[sig.SPEED_REFERENCE] = np.zeros(n)
    events: list[Event] = []
    slack_now = np.zeros(line.n_spans, bool)
    controller.reset()
    t0_wall = _time.perf_counter()
    for k in range(n):
        t = k * Ts
        xa = x_op + x
        y = gain * np.array([xa[p] if p is not None else R[radius_of[i]] for i, p in enumerate(pick)])
        y = y + noise * rng.standard_normal(len(y))
        if lc_pole:
            y_filt = y.copy() if y_filt is None else np.where(is_t, lc_pole * y_filt + (1 - lc_pole) * y, y)
            y = y_filt
        ref_t, ref_v = scenario.references(t, base_t, line.speed)
        r = np.append(_zone_references(line, refs, tracked, np.array([[ref_t[s] for s in tracked]]), scenario,
                                       np.array([t]))[0], ref_v)
        u = controller.step(y, r, dt=Ts)
        d = scenario.disturbance(t, rollers)
        tens = np.array([xa[col[sig.tension(s.name)]] for s in line.spans])
        slack = tens <= 0
        for j in np.nonzero(slack & ~slack_now)[0]:
            events.append(Event(t, "slack", f"span {line.spans[j].name}: linear-model tension <= 0"))
        slack_now = slack
        for s in line.spans:
            out[sig.tension(s.name)][k] = xa[col[sig.tension(s.name)]]
        for rname in rollers:
            out[sig.speed(rname)][k] = xa[col[sig.speed(rname)]]
        for j, nm in enumerate(controller.input_names):
            out[nm][k] = u[j]
        for q, name in enumerate(refs):
            out[name][k] = r[q]
        out[sig.SPEED_REFERENCE][k] = ref_v
        x = dm.Ad @ x + dm.Bd[:, :m] @ (u - u_op) + dm.Bd[:, m:] @ d
    res = SimulationResult(
        np.arange(n) * Ts, out, "slack" if events else "ok", events,
        counters={"controller_steps": controller.info.steps, "saturated_steps": controller.info.saturated_steps,
                  "failed_steps": controller.info.failed_steps, "wall_time": _time.perf_counter() - t0_wall},
        meta={"model": "linear", "line": line.name, "controller": controller.name,
              "method": controller.settings.method.value, "design_material": controller.material.value,
              "plant_material": (line.web.material if material is None else MaterialKind(material)).value,
              "scenario": scenario.name, "sample_time": Ts},
    )
    res.metrics = zone_metrics(res, line, controller, scenario)
    return res
