"""Many closed-loop runs of one controller on lines that differ in their parameters: the Monte
Carlo sweep's runner (:mod:`tensionctl.studies.montecarlo`).

Two ways to run a set of lines, with the same result per run (:class:`RunSummary`):

* :func:`run_one`: one :func:`~tensionctl.verify.simulate.simulate` per line (any controller,
  any plant the simulator takes), summarised from its
  :class:`~tensionctl.verify.result.SimulationResult`;
* :func:`run_batched`: the batched compiled kernel (:mod:`tensionctl._kernels_batch`), every
  line's plant packed on a last axis of runs and advanced together, for the cascaded PI on an
  elastic web with rollers, spans and rolls only (:func:`batch_unsupported` says why not
  otherwise: a caller must not get a wrong answer from a plant the kernel does not model).
  Runs that diverge are run again through :func:`run_one`, whose metrics cover the samples
  before the run stopped.

The metrics are :func:`~tensionctl.verify.result.zone_metrics`' per tension zone, without the
elastodynamic ratio (the paper's dropped term, which no requirement reads and the batched kernel
does not compute): the one-run path computes them from the run's record; the batched kernel
accumulates them as it runs, on the windows :func:`~tensionctl.verify.result.metric_windows`
cuts (one home for what a metric measures), and :func:`_batch_metrics` finishes them with the
same formulas.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import progress as _progress
from .. import signals as sig
from .._batch_types import BatchMetrics, BatchOutput, BatchPIMemory, BatchPlant, BatchRun, BatchTables
from ..design.base import Controller
from ..design.registry import method_entry
from ..line import Line
from ..plant import NonlinearPlant
from .metrics import SETTLING_BAND, changes
from .result import ZoneWindows, metric_windows
from .scenarios import Scenario
from .simulate import MAX_STEPS, _measurement_index, measurement_gains, plan_run, simulate

__all__ = ["DROPPED", "Status", "RunSummary", "batch_unsupported", "BatchUnsupported", "run_one", "run_batched",
           "summary_of", "with_noise"]

DROPPED = ("elastodynamic_ratio",)
""":func:`~tensionctl.verify.result.zone_metrics`' metrics a run's summary leaves out (the
batched kernel does not record the stretch rates the elastodynamic term needs)."""


METRICS = ("iae", "overshoot_pct", "step_peak_pct", "settling_time", "ramp_deviation_pct", "peak_deviation_pct",
           "peak_torque")
"""The per-zone metrics of a run's summary, in :func:`~tensionctl.verify.result.zone_metrics`' order
(its metrics but :data:`DROPPED`)."""


class Status(str, enum.Enum):
    """How a run ended: as :attr:`SimulationResult.status`, and ``invalid`` for a sample whose
    line is not a valid line (the run was not made)."""

    OK = "ok"
    SLACK = "slack"
    DIVERGED = "diverged"
    INVALID = "invalid"


@dataclass(frozen=True)
class RunSummary:
    """What a sweep keeps of one run.

    Attributes
    ----------
    status : Status
    metrics : dict zone -> dict metric -> float
        :func:`~tensionctl.verify.result.zone_metrics`' per tension zone but :data:`DROPPED`.
    slack_time, saturation_time, diverged_time : float
        First time a span went slack, an input hit its limit, the run stopped; s (nan: never).
    saturated_steps : int
        Controller samples with an input at its limit.
    engine : str
        ``batched`` or the simulator's engine (``compiled``, ``python``).
    detail : str
        Why a sample is invalid ("" otherwise).
    """

    status: Status
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    slack_time: float = math.nan
    saturation_time: float = math.nan
    diverged_time: float = math.nan
    saturated_steps: int = 0
    engine: str = ""
    detail: str = ""


class BatchUnsupported(ValueError):
    """The batched kernel does not model this controller or plant (the message says what)."""


def summary_of(res) -> RunSummary:
    """A :class:`RunSummary` of a :class:`~tensionctl.verify.result.SimulationResult`."""
    def first(kind: str) -> float:
        return next((e.time for e in res.events if e.kind == kind), math.nan)

    return RunSummary(Status(res.status), _kept(res.metrics), first("slack"), first("saturation"), first("diverged"),
                      int(res.counters.get("saturated_steps", 0)), str(res.meta.get("engine", "")))


def run_one(line: Line, controller: Controller, scenario: Scenario, sample_time: float | None = None) -> RunSummary:
    """One run through :func:`~tensionctl.verify.simulate.simulate`, summarised."""
    return summary_of(simulate(line, controller, scenario, sample_time=sample_time))


def batch_unsupported(line: Line, controller: Controller, scenario: Scenario | None = None) -> str | None:
    """Why the batched kernel cannot run ``controller`` on ``line`` (through ``scenario``, when
    given) (None: it can)."""
    if scenario is not None and scenario.eccentric is not None:
        return (f"scenario {scenario.name!r} has an eccentric roll ({scenario.eccentric.roller}): the batched kernel "
                "models round rolls only")
    try:
        method = method_entry(controller).method.value
    except KeyError:
        method = type(controller).__name__
    if method != "pi":
        return f"controller {controller.name!r} is {method}: the batched kernel runs the cascaded PI only"
    if getattr(controller, "trims_reach_other_drives", False):
        return (f"controller {controller.name!r} sends its speed trims to other drives (trim: "
                f"{controller.settings.trim.value}), which the batched kernel does not run yet")
    from .batch_setup import unmodelled

    field = unmodelled(line)
    if field:
        return f"the line sets {field}, which the batched kernel does not model"
    if line.web.damping != 0.0:
        return "the web is damped (web.damping > 0): the batched kernel models elastic webs only"
    if getattr(line, "carriages", ()):
        return "the line has carriages (moving rollers): the batched kernel does not model them"
    kinds = {s.kind for s in line.layout.signals}
    known = {sig.SignalKind.SPEED, sig.SignalKind.STRETCH, sig.SignalKind.RADIUS}
    if not kinds <= known:
        other = ", ".join(sorted(k.name.lower() for k in kinds - known))
        return f"the plant has states the batched kernel does not model ({other})"
    nr = line.n_rollers
    lay = line.layout
    if any(lay.speed(r.name) != i for i, r in enumerate(line.rollers)) or \
            any(lay.stretch(s.name) != nr + j for j, s in enumerate(line.spans)):
        return "the plant's state layout is not speeds then stretches (the batched kernel's)"
    return None


def _law_code(plant) -> float:
    from ..materials import MaterialKind

    codes = {MaterialKind.NEO_HOOKEAN: 0.0, MaterialKind.HOOKEAN: 1.0}
    if plant.law.kind not in codes:
        raise BatchUnsupported(f"the batched kernel has no {plant.law.kind.value} law")
    return codes[plant.law.kind]


def run_batched(lines: list[Line], controller: Controller, scenario: Scenario,
                sample_time: float | None = None, noise: list[float | None] | None = None,
                timings: dict[str, float] | None = None) -> list[RunSummary]:
    """Run ``controller`` on every line of ``lines`` through ``scenario`` with the batched
    kernel; one summary per line, each equal to :func:`run_one`'s (the metrics to rounding).

    ``noise``: per line, the load cells' noise sd (N) instead of the scenario's (None: the
    scenario's).  The lines are set up all at once (:mod:`.batch_setup`) where its equations
    allow, else one :func:`plan_run` a line.  Lines whose RK4 step count per sample differs, or
    whose speed-change windows start at other samples, run in separate kernel calls.
    ``timings``: where to add the seconds spent in the kernel (``kernel``), for the benchmark.

    Raises
    ------
    BatchUnsupported
        When a line or the controller has something the kernel does not model.
    """
    if not lines:
        return []
    why = batch_unsupported(lines[0], controller, scenario)
    if why:
        raise BatchUnsupported(why)
    from .batch_setup import has_unmodelled_fields

    names = lines[0].layout.names
    fields = any(has_unmodelled_fields(ln) for ln in lines)  # by class: False unless the model gained a field
    for ln in lines[1:]:  # the others as the first: what batch_unsupported reads of a line
        why = batch_unsupported(ln, controller) if fields or ln.web.damping != 0.0 or getattr(ln, "carriages", ()) \
            or ln.layout.names != names else None
        if why:
            raise BatchUnsupported(why)
    noise = list(noise) if noise is not None else [None] * len(lines)
    Ts = sample_time or controller.sample_time or 1e-3
    plants = _plants(lines, scenario, Ts)
    out: list[RunSummary | None] = [None] * len(lines)
    groups: dict[int, list[int]] = {}
    for i, k in enumerate(plants.substeps):
        groups.setdefault(int(k), []).append(i)
    for substeps, idx in groups.items():
        for i, summary in zip(idx, _run_group([lines[i] for i in idx], plants.take(idx), controller, scenario, Ts,
                                              substeps, [noise[i] for i in idx], timings)):
            out[i] = summary
    for i, s in enumerate(out):
        if s is None:  # diverged (or too short to judge): the one-run path's metrics up to the stop
            sc = scenario if noise[i] is None else with_noise(scenario, noise[i])
            out[i] = run_one(lines[i], controller, sc, Ts)
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class _Plants:
    """The plants of a batch's lines as the kernel takes them: ``plant`` (a
    :class:`~tensionctl._batch_types.BatchPlant`), the operating points ``x0`` (n_states, B),
    the stretch beyond which a run has diverged (B,), RK4 steps per sample (B,), samples, and the
    first line's :class:`~tensionctl.plant.NonlinearPlant` (the structure's: its layout)."""

    plant: BatchPlant
    x0: np.ndarray
    stretch_limit: np.ndarray
    substeps: np.ndarray
    samples: int
    first: NonlinearPlant

    def take(self, idx: list[int]) -> "_Plants":
        """The lines ``idx`` only."""
        take = _runs(idx, self.x0.shape[1])
        return _Plants(take(self.plant), take(self.x0), take(self.stretch_limit), take(self.substeps), self.samples,
                       self.first)


def _plants(lines: list[Line], scenario: Scenario, Ts: float) -> _Plants:
    """The plants of ``lines`` (one structure): all at once by :func:`~.batch_setup.bulk_plans`
    where its equations allow, else (and for the lines it leaves) one :func:`plan_run` a line.

    Raises
    ------
    BatchUnsupported
        When the lines differ in their plant form (law, span model, roll equation, rolls).
    """
    from .batch_setup import bulk_plans, bulk_unsupported

    line0 = lines[0]
    first = plan_run(line0, scenario, Ts)  # the run's size and caps (the same for every line)
    a0 = first.plant.kernel_arrays()
    cores = [r.core_radius for r in line0.rollers]
    for ln in lines[1:]:  # what the kernel and the set-up share between the runs of a call
        if ln.web.material != line0.web.material or ln.transport != line0.transport \
                or ln.roll_equation != line0.roll_equation:
            raise BatchUnsupported("the lines of one batch differ in their plant form (law, span model, roll "
                                   "equation or rolls)")
        if ln.master != line0.master or [r.core_radius for r in ln.rollers] != cores:
            raise BatchUnsupported("the lines of one batch differ in their master roller or their rolls' cores")
    B = len(lines)
    top = 100 * max([s.tension for s in line0.spans if s.tension is not None], default=1.0)
    if bulk_unsupported(line0, scenario) is None:
        bp = bulk_plans(lines, scenario, Ts, first.samples, MAX_STEPS)
        cols = {f: np.array(getattr(bp, f)) for f in ("radius", "inertia", "friction", "gain", "length", "c_h",
                                                      "k_rho", "stiffness", "lam_wound", "x0", "stretch_limit",
                                                      "substeps")}
        one = np.flatnonzero(bp.fallback)
    else:
        cols = {f: np.zeros(np.shape(getattr(a0, f)) + (B,)) for f in ("radius", "inertia", "friction", "gain",
                                                                       "length", "c_h", "k_rho", "stiffness",
                                                                       "lam_wound")}
        cols.update(x0=np.zeros((len(first.plant.x0), B)), stretch_limit=np.zeros(B), substeps=np.zeros(B, np.int64))
        one = np.arange(B)
    for b in one:  # the one-line path (which raises what it raises for a line it cannot run)
        p = first if b == 0 else plan_run(lines[b], scenario, Ts)
        a = p.plant.kernel_arrays()
        if not np.array_equal(a.roll_sign, a0.roll_sign) or not np.array_equal(a.roll_state, a0.roll_state):
            raise BatchUnsupported("the lines of one batch differ in their plant form (law, span model, roll "
                                   "equation or rolls)")
        for f in ("radius", "inertia", "friction", "gain", "length", "c_h", "k_rho", "stiffness", "lam_wound"):
            cols[f][..., b] = getattr(a, f)
        cols["x0"][:, b] = p.plant.x0
        cols["stretch_limit"][b] = float(p.plant.law.stretch(top))
        cols["substeps"][b] = p.substeps
    c = {f: np.ascontiguousarray(v) for f, v in cols.items()}
    plant = BatchPlant(radius=c["radius"], inertia=c["inertia"], friction=c["friction"], gain=c["gain"],
                       roll_sign=a0.roll_sign, core=a0.core, length=c["length"], c_h=c["c_h"], k_rho=c["k_rho"],
                       stiffness=c["stiffness"], lam_wound=c["lam_wound"], law=_law_code(first.plant),
                       transport=a0.transport, jdot=a0.jdot, roll_state=a0.roll_state)
    return _Plants(plant, c["x0"], c["stretch_limit"], c["substeps"], first.samples, first.plant)


def with_noise(scenario: Scenario, sd: float) -> Scenario:
    """``scenario`` with the load cells' noise sd ``sd`` (N) instead of its own."""
    return Scenario(**{**scenario.__dict__, "noise": {**dict(scenario.noise), "t": float(sd)}})


def _run_group(lines: list[Line], plants: _Plants, controller: Controller, scenario: Scenario, Ts: float,
               substeps: int, noise: list[float | None], timings: dict[str, float] | None = None
               ) -> list[RunSummary | None]:
    from .._kernels_batch import run_pi_batch
    from ..design._kernel_arrays import compiled_step

    B = len(lines)
    line0 = lines[0]
    n = plants.samples
    P = plants.plant
    tracked = [line0.spans[z.setpoint_span].name for z in line0.zones if z.setpoint_span is not None]
    base_t = {s: line0.spans[line0.span_index(s)].tension for s in tracked}
    for ln in lines[1:]:
        if any(ln.spans[ln.span_index(s)].tension != base_t[s] for s in tracked):
            raise BatchUnsupported("the lines of one batch differ in their tension setpoints")
    rollers = tuple(r.name for r in line0.rollers)
    times = np.arange(n) * Ts
    r_t, dv, d = scenario.tables(times, tuple(tracked), base_t, 0.0, rollers)
    names = controller.measurement_names
    kind, index = _measurement_index(plants.first, names)
    kinds = [sig.signal(m).kind for m in names]
    sd = np.zeros((len(names), B))
    for b in range(B):
        for m, k in enumerate(kinds):
            if k is sig.SignalKind.TENSION:
                sd[m, b] = scenario.noise.get("t", 0.0) if noise[b] is None else noise[b]
            elif k is sig.SignalKind.SPEED:
                sd[m, b] = scenario.noise.get("v", 0.0)
    gains = np.ascontiguousarray(np.column_stack([measurement_gains(ln, names) for ln in lines]))  # (n_meas, B)
    z = np.random.default_rng(scenario.seed).standard_normal((n, len(names))) if np.any(sd) \
        else np.zeros((0, len(names)))
    tables = BatchTables(r_t=np.ascontiguousarray(r_t), dv=np.ascontiguousarray(dv),
                         speed=np.array([ln.speed for ln in lines]), d=np.ascontiguousarray(d), z=z,
                         noise_sd=sd, meas_kind=kind, meas_index=index, meas_gain=gains,
                         is_tension=np.array([k is sig.SignalKind.TENSION for k in kinds]))
    run = BatchRun(h=Ts / substeps, substeps=np.int64(substeps), Ts=Ts,
                   speed_limit=10 * tables.speed + 10, stretch_limit=plants.stretch_limit,
                   lc_pole=math.exp(-Ts / scenario.load_cell_filter) if scenario.load_cell_filter else 0.0,
                   driven=np.asarray(line0.driven, np.int64))
    controller.reset()
    cs = compiled_step(controller, Ts)
    C, S0 = cs.params, cs.state
    cut_t = np.array([_fixed_cut(C.tcut[q], C.npts[C.tz[q]]) for q in range(len(C.tz))])
    cut_r = np.array([_fixed_cut(C.rcut[q], C.npts[C.tz[q]]) for q in range(len(C.tz))])

    def tile(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.repeat(a[:, None], B, axis=1))

    S = BatchPIMemory(It=tile(S0.It), Iv=tile(S0.Iv), tf=tile(S0.tf), rf=tile(S0.rf),
                      last_v=np.full(B, S0.mem[0]), first=np.array([S0.mem[1]]), cut_t=cut_t, cut_r=cut_r)
    zones = [z for z in line0.zones if z.setpoint_span is not None]
    nz, nd = len(zones), len(controller.input_names)
    spans = np.array([z.setpoint_span for z in zones], np.int64)
    x = plants.x0.copy()  # advanced in place
    if not run_pi_batch.signatures:  # first call in the process: one line if numba has no cache of it yet
        _progress.compile_notice(run_pi_batch, "the batched closed-loop kernel", 60.0)
    refs = {sig.tension_reference(s): r_t[:, q] for q, s in enumerate(tracked)}
    # the runs' windows differ only where their speed references' changes start at other samples
    # (a change is relative to the speed): one kernel call per set of windows
    keys = [_speed_changes(tables.speed[b] + dv) for b in range(B)] if np.any(dv) else [()] * B
    out: list[RunSummary | None] = [None] * B
    for key in dict.fromkeys(keys):
        idx = [b for b in range(B) if keys[b] == key]
        windows = metric_windows(times, {**refs, sig.SPEED_REFERENCE: tables.speed[idx[0]] + dv}, line0, scenario)
        M = _metric_masks(windows, spans, n)
        rec = BatchOutput(last=np.zeros(len(idx), np.int64), iae_sum=np.zeros((nz, len(idx))),
                          iae_comp=np.zeros((nz, len(idx))), ramp_max=np.full((nz, len(idx)), -np.inf),
                          reg_max=np.full((nz, len(idx)), -np.inf), step_peak=np.full((nz, len(idx)), -np.inf),
                          step_out=np.full((nz, len(idx)), -1, np.int64), peak_u=np.zeros((nd, len(idx))),
                          sat_steps=np.zeros(len(idx), np.int64), sat_first=np.full((nd, len(idx)), -1, np.int64),
                          slack_first=np.full(len(idx), -1, np.int64))
        sub = _runs(idx, B)
        t0 = time.perf_counter()
        memory = sub(S)._replace(first=S.first.copy())  # the kernel clears its first-step flag
        run_pi_batch(sub(x), sub(P), sub(run), sub(tables), C, memory, cs.feedforward, M, rec)
        if timings is not None:
            timings["kernel"] = timings.get("kernel", 0.0) + time.perf_counter() - t0
        metrics = _batch_metrics(rec, windows, times, controller.input_names)
        for k, b in enumerate(idx):
            if rec.last[k] < n:  # diverged: the one-run path says what happened before the stop
                continue
            hits = rec.sat_first[:, k]
            out[b] = RunSummary(Status.SLACK if rec.slack_first[k] >= 0 else Status.OK, metrics[k],
                                rec.slack_first[k] * Ts if rec.slack_first[k] >= 0 else math.nan,
                                float(hits[hits >= 0].min() * Ts) if np.any(hits >= 0) else math.nan, math.nan,
                                int(rec.sat_steps[k]), "batched")
    return out


def _speed_changes(r_v: np.ndarray) -> tuple[int, ...]:
    """Where the speed reference ``r_v``'s changes start (all its windows depend on)."""
    return tuple(c.first for c in changes(r_v))


_PER_RUN = {"BatchPlant": ("radius", "inertia", "friction", "gain", "length", "c_h", "k_rho", "stiffness", "lam_wound"),
            "BatchRun": ("speed_limit", "stretch_limit"), "BatchTables": ("speed", "noise_sd", "meas_gain"),
            "BatchPIMemory": ("It", "Iv", "tf", "rf", "last_v")}
"""The fields of the kernel's arguments that hold one value per run (on their last axis)."""


def _runs(idx: list[int], B: int):
    """A function taking the runs ``idx`` of a batch of ``B``: of the state array, or of the
    per-run fields (:data:`_PER_RUN`) of a kernel argument; the same object for the whole batch."""
    cols = np.asarray(idx, np.int64)

    def take(a):
        if len(idx) == B:
            return a
        if isinstance(a, np.ndarray):
            return np.ascontiguousarray(a[..., cols])
        return a._replace(**{f: np.ascontiguousarray(getattr(a, f)[..., cols]) for f in _PER_RUN[type(a).__name__]})

    return take


def _metric_masks(windows: list[ZoneWindows], spans: np.ndarray, n: int) -> BatchMetrics:
    """The windows of :func:`~tensionctl.verify.result.metric_windows` as the kernel's masks."""
    nz = len(windows)
    reg = np.zeros((n, nz), np.bool_)
    ramp = np.zeros(n, np.bool_)
    first, end = np.full(nz, -1, np.int64), np.full(nz, -1, np.int64)
    before, size = np.zeros(nz), np.ones(nz)
    for q, w in enumerate(windows):
        for a, b in w.regulation:
            reg[a:b, q] = True
        if w.step is not None:
            c, e = w.step
            first[q], end[q], before[q], size[q] = c.first, e, c.before, c.size
    for a, b in (windows[0].speed if windows else ()):
        ramp[a:b] = True
    return BatchMetrics(span=spans, regulation=reg, ramp=ramp, step_first=first, step_end=end, step_before=before,
                        step_size=size, band=SETTLING_BAND)


def _batch_metrics(rec: BatchOutput, windows: list[ZoneWindows], times: np.ndarray,
                   input_names: tuple[str, ...]) -> list[dict[str, dict[str, float]]]:
    """Every run's :func:`~tensionctl.verify.result.zone_metrics` (but :data:`DROPPED`) from the
    kernel's accumulators: the same formulas on the same windows, column by column."""
    B = rec.last.shape[0]
    if len(times) < 2:
        return [{} for _ in range(B)]
    dt = times[1] - times[0]
    n = len(times)
    cols: dict[str, list[np.ndarray]] = {}
    for q, w in enumerate(windows):
        m = {"iae": (rec.iae_sum[q] + rec.iae_comp[q]) * dt,
             "overshoot_pct": np.full(B, math.nan), "step_peak_pct": np.full(B, math.nan),
             "settling_time": np.full(B, math.nan)}
        if w.step is not None:
            c, end = w.step
            if end > c.first:
                peak = rec.step_peak[q]
                m["overshoot_pct"] = np.maximum(0.0, 100.0 * (peak - 1.0))
                m["step_peak_pct"] = 100.0 * peak
                last = rec.step_out[q]
                after = times[np.minimum(last + 1, n - 1)] - times[c.first]
                m["settling_time"] = np.where(last < 0, 0.0, np.where(last == end - 1, math.inf, after))
            else:
                m["settling_time"] = np.full(B, math.inf)
        for key, acc, wins in (("ramp_deviation_pct", rec.ramp_max[q], w.speed),
                               ("peak_deviation_pct", rec.reg_max[q], w.regulation)):
            m[key] = 100.0 * acc if any(b > a for a, b in wins) else np.full(B, math.nan)
        m["peak_torque"] = rec.peak_u[input_names.index(sig.motor_input(w.roller))]
        cols[w.zone] = [m[k] for k in METRICS]
    return [{z: dict(zip(METRICS, (float(v[b]) for v in vals))) for z, vals in cols.items()} for b in range(B)]


def _kept(metrics: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """The metrics a sweep keeps: all of zone_metrics' but the elastodynamic ratio."""
    return {z: {k: float(v) for k, v in m.items() if k not in DROPPED} for z, m in metrics.items()}


def _fixed_cut(row: np.ndarray, npts: int) -> float:
    """The cut-off of a loop whose filter is not scheduled (the same at every schedule point, or
    none: inf), else nan."""
    if math.isinf(row[0]):
        return math.inf
    vals = row[:npts]
    return float(vals[0]) if np.all(vals == vals[0]) else math.nan
