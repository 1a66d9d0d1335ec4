"""Benchmarks: tensionctl against the tools a user would pick instead, measured side by side in
one process (ratios, not absolute times, are what transfer between machines).

1. ``nonlinear-closed-loop``: a 5-span line under PI loops and under LQR, tensionctl's
   simulator against the same closed loop as one python-control ``nlsys`` run with
   ``input_output_response``; the two trajectories are compared (agreement is reported with the
   timing); the record's figures are the PI's, the LQR's are in the detail and in ``met``.
2. ``scaling``: cost per simulated second for lines of 5 to 200 spans.
3. ``mpc-step``: MPC steps on three sequences (no constraint binding, torque limits binding, the
   nonwoven design): the condensed QP with DAQP, the sparse one with OSQP and cvxpy side by side.
4. ``design-at-scale``: linearise, design decentralised LQR and compute margins for 100 zones.
5. ``tuning``: tune the recipe PI of the stiff foil line (``designs/foil-5span.yaml`` without its
   ``gain_scale``) over 5 roll radii × both laws on the mass balance, against the time of one
   full ``check_design`` of the recipe on the same envelope (the ratio: how many full checks the
   tuning costs).
6. ``tuning-corpus``: the recipe PI and the tuned PI on 20 seeded generated lines with idlers
   and stiff webs (:mod:`._corpus`): the share of lines where each meets the goals (slow: tens
   of minutes; ``--quick`` runs 2 lines with a tiny budget).
7. ``monte-carlo``: ten-second runs of the 5-span PI line at 1 kHz on lines drawn around it:
   the batched kernel (whole path and kernel alone) against one :func:`simulate` at a time,
   then the same chunks directly and on local Dask clusters of 1 and 2 workers.

Each result: ``name``, ``value``, ``unit``, ``baseline``, ``ratio``, ``goal``, ``met``.  Times
are the best of a few repeats (3 for tensionctl's simulator, 2 for python-control and for the
other jobs); one-off costs (numba's compile or cache load) are timed apart and not counted.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import progress as _progress
from .. import signals as sig
from ..design.settings import LQRSettings, MPCSettings, PISettings
from ..line import Line
from ..linefile import line_from_mapping

__all__ = ["BenchResult", "BENCHMARKS", "generated_line", "run_benchmarks", "foil_recipe_design", "TUNING_REQUIREMENTS"]

BENCHMARKS = ("nonlinear-closed-loop", "scaling", "mpc-step", "design-at-scale", "tuning", "tuning-corpus", "monte-carlo")
"""The benchmarks' names, in the order they run (``tensionctl bench --only NAME``)."""

OPT_IN = ("tuning-corpus",)
"""Benchmarks a full ``tensionctl bench`` leaves out (minutes each): run them with ``--only``."""

TUNING_REQUIREMENTS: dict[str, Any] = {"gain_margin_db": 6.0, "phase_margin_deg": 35.0, "disk_margin": 0.1,
                                       "laws": ["neo-hookean", "hookean"], "transports": ["mass-balance"]}
"""The goals of the tuning benchmarks (issue 14): GM 6 dB, PM 35 deg, disk margin 0.1, on both
laws and the mass-balance span model (no step requirement)."""

_FOIL = Path(__file__).resolve().parents[2] / "designs" / "foil-5span.yaml"  # the repository's designs/


@dataclass(frozen=True)
class BenchResult:
    """One measured figure, its baseline and goal."""

    name: str
    value: float
    unit: str
    baseline: float | None
    ratio: float | None
    goal: str
    met: bool
    detail: str = ""

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("detail")
        return d


def generated_line(n_spans: int, speed: float = 1.0) -> Line:
    """A film line of ``n_spans`` spans: unwind, then idle and driven rollers alternating
    (master the first driven one), rewind; 20 N setpoints."""
    return line_from_mapping(generated_mapping(n_spans, speed))


def generated_mapping(n_spans: int, speed: float = 1.0) -> dict:
    """:func:`generated_line`'s line file, as the mapping a design file's ``line`` section holds
    (under the key ``line``)."""
    rollers = [{"name": "unwind", "kind": "unwind", "core_radius": 0.04, "radius": 0.08, "inertia": 8e-3,
                "friction": 1e-3}]
    for i in range(1, n_spans):
        kind = "driven" if i % 2 == 0 or n_spans < 3 else "idle"
        rollers.append({"name": f"r{i}", "kind": kind, "radius": 0.03, "inertia": 1.2e-3, "friction": 3e-4})
    rollers.append({"name": "rewind", "kind": "rewind", "core_radius": 0.04, "radius": 0.05, "inertia": 8e-3,
                    "friction": 1e-3})
    spans = [{"name": f"s{j}", "length": 0.8} for j in range(n_spans)]
    driven = [i for i, r in enumerate(rollers) if r["kind"] != "idle"]
    for a in driven[:-1]:
        spans[a]["tension"] = 20.0
    web = {"material": "neo-hookean", "youngs_modulus": 2.0e9, "width": 0.3, "thickness": 2.0e-5, "density": 905}
    return {"line": {"name": f"generated-{n_spans}", "web": web, "speed": speed, "rollers": rollers, "spans": spans}}


def _timed(fn: Callable[[], object], repeat: int = 1) -> tuple[float, object]:
    """Best wall time of ``repeat`` runs of ``fn`` (the least disturbed by the machine's other
    work), s, and the last run's result."""
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _closed_loop_case(line: Line, ctrl, duration: float) -> dict[str, float]:
    """tensionctl's run of ``ctrl`` on ``line`` (a 1 N step of the first zone's setpoint at 0.5 s,
    ``duration`` s at 1 kHz) against the same closed loop as one python-control ``nlsys``
    (plant + the controller's continuous linear form, RK45 at rtol 1e-7): best wall time of each
    (3 and 2 repeats), the CPU time of tensionctl's run (the calling thread's, best of the same
    repeats: less disturbed than wall time by other work on the machine) and the largest tension
    difference, N; ``fresh`` the wall time of the first full-length run, not counted."""
    import control

    from ..plant import NonlinearPlant
    from ..verify.scenarios import Scenario, Step
    from ..verify.simulate import simulate

    span = line.spans[line.zones[0].setpoint_span].name
    sc = Scenario("step", duration, {span: (Step(0.5, 1.0),)})
    # the first call in a process compiles the loop (or loads it from numba's cache): timed apart
    t_first, _ = _timed(lambda: simulate(line, ctrl, Scenario("warm-up", 0.01), sample_time=1e-3))
    # the first full-length run in a process gets its record's memory fresh from the system (page
    # faults: about 3300 on this run) and leaves it to the allocator for the next runs, as a
    # process running many (check, report, sweep) sees them: timed apart, and reported
    w0 = time.perf_counter()
    simulate(line, ctrl, sc, sample_time=1e-3)
    t_fresh = time.perf_counter() - w0
    cpu = math.inf
    wall = math.inf
    res = None
    for _ in range(3):
        c0, w0 = time.thread_time(), time.perf_counter()
        res = simulate(line, ctrl, sc, sample_time=1e-3)
        cpu, wall = min(cpu, time.thread_time() - c0), min(wall, time.perf_counter() - w0)
    plant = NonlinearPlant(line)
    K = ctrl.as_statespace(discrete=False)
    Ak, Bk, Ck, Dk = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
    y_op = ctrl.measurements_at_operating_point()[:-2]
    r_op = ctrl.references_at_operating_point()
    meas = ctrl.measurement_names[:-2]
    sigs = [sig.signal(m) for m in meas]
    idx = [("t", line.span_index(s.element)) if s.kind is sig.SignalKind.TENSION else ("v", line.roller_index(s.element))
           for s in sigs]
    n = plant.n_states
    k_ref = ctrl.reference_names.index(sig.tension_reference(span))

    def update(t, X, u, params):
        x, xi = X[:n], X[n:]
        tens = plant.tensions(x)
        y = np.array([tens[i] if kind == "t" else x[i] for kind, i in idx])
        r = r_op.copy()
        if t >= 0.5:
            r[k_ref] += 1.0
        w = np.concatenate([y - y_op, r - r_op])
        uu = plant.u0 + Ck @ xi + Dk @ w
        return np.concatenate([plant.rhs(t, x, uu), Ak @ xi + Bk @ w])

    sys = control.nlsys(update, None, states=n + Ak.shape[0], inputs=0, outputs=n + Ak.shape[0], name="closed-loop")
    X0 = np.concatenate([plant.x0, np.zeros(Ak.shape[0])])
    t_pc, resp = _timed(lambda: control.input_output_response(
        sys, res.time, 0.0, X0, solve_ivp_kwargs={"rtol": 1e-7, "atol": 1e-10, "method": "RK45"}), repeat=2)
    t_nl = plant.tensions(resp.states[: plant.n_states].T)[:, line.span_index(span)]
    return {"wall": wall, "cpu": cpu, "python_control": t_pc, "first": t_first, "fresh": t_fresh,
            "agree": float(np.max(np.abs(t_nl - res[sig.tension(span)]))), "engine": res.meta["engine"]}


def bench_nonlinear_closed_loop(duration: float) -> BenchResult:
    from ..design.gains import design_controller

    line = generated_line(5)
    limits = {line.rollers[i].name: 1e6 for i in line.driven}
    pi = _closed_loop_case(line, design_controller(
        PISettings(name="pi", sample_time=None, feedforward=False, schedule_points=1, torque_limits=limits), line),
        duration)
    # the LQR without feed-forward too (python-control runs the controller's linear form, which has
    # none), at its default torque limits: they weigh its inputs, and the 1 N step does not reach them
    lqr = _closed_loop_case(line, design_controller(
        LQRSettings(name="lqr", schedule_points=1, feedforward=False), line), duration)
    met = all(c["python_control"] / c["wall"] >= 150 and duration / c["wall"] >= 4000 for c in (pi, lqr))

    def words(c: dict[str, float]) -> str:
        return (f"{c['wall'] * 1e3:.1f} ms wall ({c['cpu'] * 1e3:.1f} ms CPU), real-time factor "
                f"{duration / c['wall']:.0f}, {c['python_control'] / c['wall']:.0f}x python-control "
                f"({c['python_control']:.2f} s), trajectories agree to {c['agree']:.2e} N, the process's first "
                f"full-length run {c['fresh'] * 1e3:.1f} ms")

    return BenchResult(
        "nonlinear closed loop, 5 spans, PI, 1 kHz", pi["wall"], "s", pi["python_control"],
        pi["python_control"] / pi["wall"],
        ">= 150x faster than python-control and real-time factor >= 4000, PI and LQR",
        bool(met),
        f"{duration:g} s simulated, end to end (kernel and post-processing). PI: {words(pi)}; LQR: {words(lqr)} "
        f"(step 1 N; sampled-data control at 1 kHz against the continuous linear form); {pi['engine']} engine, "
        f"first call in the process (compile or cache load) {pi['first']:.2f} s and {lqr['first']:.2f} s, not counted",
    )


def bench_scaling(duration: float, sizes=(5, 20, 50, 100, 200)) -> BenchResult:
    from ..design.gains import design_controller
    from ..verify.scenarios import Scenario
    from ..verify.simulate import simulate

    cost = {}
    for n in sizes:
        line = generated_line(n)
        ctrl = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
        simulate(line, ctrl, Scenario("warm-up", 0.01))  # compile or cache load, not counted
        t, _ = _timed(lambda: simulate(line, ctrl, Scenario("hold", duration)), repeat=2)
        cost[n] = t / duration
    growth = cost[sizes[-1]] / cost[sizes[0]]
    return BenchResult(
        f"cost per simulated second, {sizes[0]} -> {sizes[-1]} spans", cost[sizes[-1]], "s/s", cost[sizes[0]], growth,
        f"growth <= 50x from {sizes[0]} to {sizes[-1]} spans", bool(growth <= 50),
        "; ".join(f"{n}: {c * 1e3:.1f} ms per simulated s" for n, c in cost.items()),
    )


def _mpc_sequences() -> list[tuple[str, Any, Line, Callable[[int, np.ndarray], np.ndarray]]]:
    """The MPC benchmark's closed-loop sequences: ``(name, settings, line, reference(k, r_op))``.

    * ``inactive``: 4 tension zones and the master, horizon 20, +5 % on the first zone: no
      constraint binds.
    * ``bound-active``: the same line with torque limits 1.3 × each steady input (at least
      0.05 N m) and a ±10 % square wave on two zones (periods 1 s and 0.7 s): the limits bind on
      the plan in most steps, the active set changes with the tensions.
    * ``nonwoven``: the MPC of ``designs/nonwoven-large-strain.yaml`` (horizon 40), +30 % on the
      unwind zone from step 3.
    """
    from ..design.mpc import design_mpc

    line = generated_line(6)  # unwind, 3 driven, rewind: 4 tension zones with the master
    plain = MPCSettings(name="mpc", sample_time=0.01, horizon=20)
    base = design_mpc(plain, line)
    tight = {n[2:]: float(max(1.3 * abs(u), 0.05)) for n, u in zip(base.input_names, base.u0)}

    def step_up(k, r0):
        r = r0.copy()
        r[0] *= 1.05
        return r

    def square(k, r0):
        r = r0.copy()
        r[0] *= 1 + 0.1 * np.sign(np.sin(2 * np.pi * k / 100))
        r[1] *= 1 - 0.1 * np.sign(np.sin(2 * np.pi * k / 70))
        return r

    bound = MPCSettings.model_validate({**plain.model_dump(), "torque_limits": tight})
    out = [("inactive", plain, line, step_up), ("bound-active", bound, line, square)]
    nonwoven = Path(__file__).resolve().parents[2] / "designs" / "nonwoven-large-strain.yaml"
    if nonwoven.is_file():
        from ..design.base import design_line
        from ..design.settings import load_design

        design = load_design(nonwoven)
        settings = design.controller("mpc")

        def unwind_step(k, r0):
            r = r0.copy()
            if k >= 3:
                r[0] *= 1.3
            return r

        out.append(("nonwoven", settings, design_line(settings, design.line), unwind_step))
    return out


def bench_mpc(steps: int) -> BenchResult:
    """MPC steps on three sequences (:func:`_mpc_sequences`): the condensed QP with DAQP (the
    default), the sparse QP with OSQP, and the same QP through cvxpy (OSQP, warm-started) with the
    data of the DAQP controller's steps, side by side; the first moves of DAQP and OSQP against
    Clarabel at tolerance 1e-14 (every 10th step). The figure: the worst median over the
    sequences of the DAQP step."""
    import cvxpy as cp

    from ..design.mpc import cvxpy_problem, design_mpc

    clarabel = {"solver": cp.CLARABEL, "tol_gap_abs": 1e-14, "tol_gap_rel": 1e-14, "tol_feas": 1e-14, "max_iter": 500}
    rows, worst_med, worst_p95, worst_ratio, worst_err = [], 0.0, 0.0, math.inf, 0.0
    for name, settings, line, refs in _mpc_sequences():
        ctrls = {s: design_mpc(MPCSettings.model_validate({**settings.model_dump(), "solver": s}), line)
                 for s in ("daqp", "osqp")}
        ctrl = ctrls["daqp"]
        prob, par, (X, U, eps) = cvxpy_problem(ctrl)
        y_op, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
        times: dict[str, list[float]] = {"daqp": [], "osqp": [], "cvxpy": []}
        errors: dict[str, float] = {"daqp": 0.0, "osqp": 0.0}
        data: dict[str, list] = {"daqp": [], "osqp": []}
        binding, regions = 0, 0
        # each closed loop runs on its own (nothing else between its steps to evict its matrices)
        for s, c in ctrls.items():
            x = np.zeros(ctrl.n)
            for k in range(steps):
                r = refs(k, r0)
                u_last = c._u_prev.copy()
                t, u = _timed(lambda: c.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r))
                times[s].append(t)
                first = None if c.prediction is None else c.prediction.u[0]
                data[s].append((c._x_prev.copy(), c._d.copy(), u_last, c._y_ref(r), first))
                if s == "daqp":
                    regions += c.qp.last_source == "region"
                    binding += bool(np.any(np.abs(np.abs(c.prediction.u) - c.limits) <= 1e-9 * c.limits))
                x = c.Ad @ x + c.Bd @ (u - c.u0)
        # cvxpy on the DAQP loop's data, then Clarabel's reference every 10th step
        for k, (x0, d, u_last, y_ref, _) in enumerate(data["daqp"]):
            par["x0"].value, par["d"].value, par["u_last"].value, par["y_ref"].value = x0, d, u_last, y_ref
            t, _ = _timed(lambda: prob.solve(solver=cp.OSQP, eps_abs=ctrl.settings.eps, eps_rel=ctrl.settings.eps,
                                             warm_start=True, max_iter=ctrl.settings.max_iter))
            times["cvxpy"].append(t)
        for s, c in ctrls.items():
            for k in range(0, steps, 10):
                x0, d, u_last, y_ref, first = data[s][k]
                if first is None:
                    continue
                par["x0"].value, par["d"].value, par["u_last"].value, par["y_ref"].value = x0, d, u_last, y_ref
                prob.solve(**clarabel)
                ref = U.value[0] * c.limits + c.u0
                errors[s] = max(errors[s], float(np.max(np.abs(first - ref)) / c.limits.max()))
        med = {s: float(np.median(v[5:])) for s, v in times.items()}
        p95 = {s: float(np.percentile(v[5:], 95)) for s, v in times.items()}
        failed = {s: c.info.failed_steps for s, c in ctrls.items()}
        worst_med, worst_p95 = max(worst_med, med["daqp"]), max(worst_p95, p95["daqp"])
        worst_ratio = min(worst_ratio, med["cvxpy"] / med["daqp"])
        worst_err = max(worst_err, errors["daqp"])
        qp = ctrl.qp
        rows.append(
            f"\n    {name} ({ctrl.n} states, {ctrl.m} inputs, horizon {ctrl.horizon}: condensed {qp.nz} variables, "
            f"{qp.A_band.shape[0]} rows; limits bind on the plan in {binding}/{steps} steps, active-set test held in "
            f"{regions}): daqp median {med['daqp'] * 1e6:.1f} us, p95 {p95['daqp'] * 1e6:.1f} us; osqp "
            f"{med['osqp'] * 1e6:.0f} / {p95['osqp'] * 1e6:.0f} us; cvxpy {med['cvxpy'] * 1e6:.0f} / "
            f"{p95['cvxpy'] * 1e6:.0f} us; ratios osqp/daqp {med['osqp'] / med['daqp']:.1f}, cvxpy/daqp "
            f"{med['cvxpy'] / med['daqp']:.1f}; first move off Clarabel (1e-14) by {errors['daqp']:.1e} (daqp), "
            f"{errors['osqp']:.1e} (osqp) of the largest limit; failed steps {failed['daqp']} / {failed['osqp']}")
    ok = worst_med <= 60e-6 and worst_p95 <= 150e-6 and worst_ratio >= 50 and worst_err <= 1e-8
    return BenchResult(
        "MPC step, condensed QP with DAQP, worst median over the sequences", worst_med, "s", None, worst_ratio,
        "first move within 1e-8 of the limit of Clarabel, median <= 60 us and p95 <= 150 us on every sequence, "
        ">= 50x faster than cvxpy", bool(ok),
        f"worst p95 {worst_p95 * 1e6:.1f} us; worst cvxpy/daqp ratio {worst_ratio:.1f}; worst first-move error "
        f"{worst_err:.1e}; one process, timed per step" + "".join(rows),
    )


class _BusyCore:
    """A busy loop in a subprocess, for timing with the other core taken (context manager)."""

    def __enter__(self):
        import subprocess
        import sys

        self._proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.3)  # let it start spinning
        return self

    def __exit__(self, *exc):
        self._proc.kill()
        self._proc.wait()


def bench_design(zones: int, repeat: int = 2) -> BenchResult:
    """Linearise, design decentralised LQR and compute every margin, on the banded path
    (:class:`..analysis.banded.BandedSensitivity`) against the previous open-loop modal path
    (``loop_report(..., banded=False)``) as the baseline, each with the machine's other core idle
    and with a busy loop on it; the margins of the two paths are compared first."""
    import os

    from ..analysis.loops import loop_report
    from ..design.gains import design_controller
    from ..linear import linearize

    line = generated_line(2 * zones - 1 if zones > 1 else 1)

    def job(banded: bool):
        linearize(line)
        ctrl = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
        return loop_report(ctrl, banded=banded)

    job(True)  # imports and first-call costs, not counted
    t_new, rep = _timed(lambda: job(True), repeat=repeat)
    t_old, ref = _timed(lambda: job(False), repeat=repeat)
    with _BusyCore():
        t_new_busy, _ = _timed(lambda: job(True), repeat=repeat)
        t_old_busy, _ = _timed(lambda: job(False), repeat=repeat)
    worst = 0.0
    for a, b in zip(rep.actuators, ref.actuators):
        pairs = [(getattr(a.margins, f), getattr(b.margins, f))
                 for f in ("gain_margin_db", "phase_margin_deg", "delay_margin", "crossover")]
        pairs.append((a.disk_margin, b.disk_margin))
        for x, y in pairs:
            if math.isfinite(x) or math.isfinite(y):
                worst = max(worst, abs(x - y) / abs(y) if y else abs(x))
    worst = max(worst, abs(rep.disk_margin - ref.disk_margin) / ref.disk_margin)
    nz = len(line.zones)
    slow = t_new_busy / t_new
    return BenchResult(
        f"linearise + decentralised LQR + margins, {nz} zones", t_new, "s", t_old, t_old / t_new,
        "<= 1.0 s, and <= 1.5x slower with the other core busy", bool(t_new <= 1.0 and slow <= 1.5),
        f"closed loop stable: {rep.stable}; banded path {t_new:.2f} s idle, {t_new_busy:.2f} s with the other "
        f"core busy ({slow:.2f}x); baseline (open-loop modal path) {t_old:.2f} s idle, {t_old_busy:.2f} s busy "
        f"({t_old_busy / t_old:.2f}x); margins of the two paths agree to {worst:.1e} relative; "
        f"load average before {os.getloadavg()[0]:.2f} (other work on the machine shows in these times)",
    )


def foil_recipe_design(radii: int = 5):
    """The stiff foil line of ``designs/foil-5span.yaml`` with its recipe PI (the file's entry
    without ``gain_scale``), :data:`TUNING_REQUIREMENTS` and an envelope of ``radii`` roll radii.

    Parameters
    ----------
    radii : int
        Envelope points over the roll.

    Returns
    -------
    Design
    """
    from ..design.settings import design_from_mapping
    from ..linefile import read_yaml

    if not _FOIL.is_file():
        raise FileNotFoundError(f"the tuning benchmark reads the foil line from {_FOIL} (a source checkout)")
    data = read_yaml(str(_FOIL))
    data["controllers"] = [{k: v for k, v in c.items() if k != "gain_scale"}
                           for c in data["controllers"] if c["name"] == "pi"]
    data["requirements"] = dict(TUNING_REQUIREMENTS)
    data["envelope"] = {"radii": radii}
    data.pop("scenarios", None)
    return design_from_mapping(data)


def _tuning_problem(design) -> tuple[Any, Any, list, list]:
    """Settings, requirements, envelope points and plant forms of a one-controller design."""
    from ..verify.envelope import envelope_from, envelope_points
    from ..verify.requirements import requirements_from

    req = requirements_from(design)
    points = envelope_points(design.line, envelope_from(design.envelope))
    return design.controllers[0], req, points, req.forms(design.line)


class _FirstMet:
    """A tuner ``progress`` callback: when (evaluations, s) a full check first met every goal."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.evaluations: int | None = None
        self.time = math.nan

    def __call__(self, evaluations: int, worst: float) -> None:
        if self.evaluations is None and worst >= 0:
            self.evaluations, self.time = evaluations, time.perf_counter() - self.t0

    def text(self) -> str:
        if self.evaluations is None:
            return "(never in a full check)"
        return f"(first in a full check after {self.evaluations} evaluations, {self.time:.1f} s)"


def bench_tuning(budget: int | None = None) -> BenchResult:
    from .check import check_design
    from .tune import DEFAULT_EVALUATIONS, tune_controller

    budget = DEFAULT_EVALUATIONS if budget is None else budget
    design = foil_recipe_design(5)
    settings, req, points, forms = _tuning_problem(design)
    check_design(design)  # warm-up (imports, caches), not counted
    t_check, rep = _timed(lambda: check_design(design), repeat=2)
    first = _FirstMet()
    res = tune_controller(settings, design.line, req, points, forms, max_evaluations=budget, progress=first)
    if res.recipe.value >= 0:
        first.evaluations, first.time = 0, 0.0
    # the tuned controller re-checked by check on its own (it must agree with the tuner)
    again = check_design(design, built={settings.name: (res.controller, res)})
    zones = sum(z.setpoint_span is not None for z in design.line.zones)
    return BenchResult(
        f"tune PI, {zones} tension zones + master, {len(points)} radii x {len(forms)} laws", res.wall_time, "s",
        t_check, res.wall_time / t_check, "<= 60 s on 2 cores and every goal met",
        bool(res.wall_time <= 60.0 and res.met),
        f"{res.evaluations} candidate evaluations (budget {budget}); every goal met: {res.met} "
        f"{first.text()} "
        f"(check re-verifies: {again.passed}); recipe worst goal {res.recipe.value:+.3f} {res.recipe.what} "
        f"({res.recipe.detail}, check: {'pass' if rep.passed else 'FAIL'}); tuned worst goal {res.worst.value:+.3f} "
        f"{res.worst.what} ({res.worst.detail}); baseline: one full check_design of the recipe on the same "
        f"envelope; {settings.schedule_points} schedule points",
    )


@dataclass(frozen=True)
class CorpusOutcome:
    """The recipe PI and the tuned PI on one corpus line (``tuning-corpus``)."""

    line: str
    zones: int
    idlers: int
    recipe_met: bool
    """``check_design`` passes the recipe."""
    tuned_met: bool
    """The tuner reports every goal met."""
    verified: bool
    """``check_design`` passes the tuned controller."""
    evaluations: int
    tune_time: float
    check_time: float
    recipe_goal: str
    tuned_goal: str
    """The tuner's worst goal (the binding one), with its value and where."""
    first_met: int | None
    """Evaluations when a full check first found every goal met (None: never)."""


def bench_tuning_corpus(n_lines: int, budget: int, seed: int = 0, radii: int = 3) -> BenchResult:
    from ._corpus import corpus_lines
    from ..design.base import DesignError
    from ..design.settings import Design, PISettings
    from .check import check_design
    from .tune import tune_controller

    t0 = time.perf_counter()
    outcomes: list[CorpusOutcome] = []
    for line in corpus_lines(n_lines, seed):
        design = Design(line, (PISettings(name="pi"),), dict(TUNING_REQUIREMENTS), None, line.name, {"radii": radii})
        settings, req, points, forms = _tuning_problem(design)
        zones = sum(z.setpoint_span is not None for z in line.zones)
        idlers = sum(not r.is_driven for r in line.rollers)
        try:
            t_check, rep = _timed(lambda: check_design(design))
            first = _FirstMet()
            res = tune_controller(settings, line, req, points, forms, max_evaluations=budget, progress=first)
        except DesignError as exc:  # the recipe cannot be designed: neither meets the goals
            outcomes.append(CorpusOutcome(line.name, zones, idlers, False, False, False, 0, 0.0, 0.0,
                                          f"design error: {exc}", f"design error: {exc}", None))
            continue
        if res.recipe.value >= 0:
            first.evaluations = 0
        again = check_design(design, built={settings.name: (res.controller, res)})
        outcomes.append(CorpusOutcome(
            line.name, zones, idlers, rep.passed, res.met, again.passed, res.evaluations, res.wall_time, t_check,
            f"{res.recipe.value:+.3f} {res.recipe.what}: {res.recipe.detail}",
            f"{res.worst.value:+.3f} {res.worst.what}: {res.worst.detail}", first.evaluations))
    total = time.perf_counter() - t0
    n = len(outcomes)
    recipe = sum(o.recipe_met for o in outcomes) / n
    tuned = sum(o.tuned_met for o in outcomes) / n
    agree = all(o.tuned_met == o.verified for o in outcomes)
    per_line = "".join(
        f"\n    {o.line} ({o.zones} tension zones, {o.idlers} idlers): recipe {'met' if o.recipe_met else 'not met'} "
        f"[{o.recipe_goal}], tuned {'met' if o.tuned_met else 'NOT met'}"
        f"{'' if o.verified == o.tuned_met else ' (check disagrees)'} in {o.evaluations} evaluations"
        f"{'' if o.first_met is None else f' (first met after {o.first_met})'}, "
        f"{o.tune_time:.1f} s [{o.tuned_goal}]" for o in outcomes)
    return BenchResult(
        f"tuning corpus: {n} generated lines (seed {seed}), share meeting the goals", tuned, "share of lines",
        recipe, None, "tuned share >= recipe share, and check agrees with the tuner on every line",
        bool(tuned >= recipe and agree),
        f"recipe meets the goals on {sum(o.recipe_met for o in outcomes)}/{n}, tuned on "
        f"{sum(o.tuned_met for o in outcomes)}/{n} (budget {budget} evaluations; {radii} radii x 2 laws, "
        f"mass balance); total {total:.0f} s, tuning {sum(o.tune_time for o in outcomes):.0f} s, "
        f"recipe checks {sum(o.check_time for o in outcomes):.0f} s{per_line}",
    )


def _monte_carlo_problem(n: int, duration: float = 10.0):
    """The 5-span PI line of the closed-loop benchmark, ``n`` lines drawn around it (modulus ±20 %,
    every friction ±50 %, inertias ±20 %, span lengths ±5 %) and a 1 N setpoint step at 0.5 s."""
    from ..design.gains import design_controller
    from ..verify.scenarios import Scenario, Step
    from ..verify.uncertainty import apply_point, draw_sample, parameters, uncertainty_from

    line = generated_line(5)
    settings = PISettings(name="pi", sample_time=None, feedforward=False, schedule_points=1,
                          torque_limits={line.rollers[i].name: 1e6 for i in line.driven})
    ctrl = design_controller(settings, line)
    span = line.spans[line.zones[0].setpoint_span].name
    sc = Scenario("step", duration, {span: (Step(0.5, 1.0),)})
    unc = uncertainty_from({"web": {"youngs_modulus": {"relative": 0.2}}, "friction": {"relative": 0.5},
                            "inertia": {"relative": 0.2}, "span_length": {"relative": 0.05}}, line)
    params = parameters(unc, line)
    values = draw_sample(params, n, seed=0)
    return line, ctrl, sc, params, values, [apply_point(line, params, v)[0] for v in values]


def bench_monte_carlo(batch: int, single: int, dask_samples: int, chunk: int, duration: float = 10.0) -> BenchResult:
    """Ten-second closed-loop runs of the 5-span PI line at 1 kHz on lines drawn around it:
    the batched kernel (whole path: plant set-up, kernel, metrics; and the kernel alone) against
    the present one-run-at-a-time API (:func:`simulate` per line), both on one core; then the same
    chunks run directly in this process and as tasks on local Dask clusters of 1 and 2 workers
    (cluster start-up timed apart)."""
    import logging
    import os

    from ..verify.batch import run_batched
    from ..verify.simulate import simulate
    from .montecarlo import Engine, SweepSetup, run_chunk

    line, ctrl, sc, params, values, lines = _monte_carlo_problem(max(batch, dask_samples), duration)
    run_batched(lines[:2], ctrl, sc.__class__("warm-up", 0.01))  # compile or load from the cache, apart
    simulate(line, ctrl, sc.__class__("warm-up", 0.01), sample_time=1e-3)
    t_one, _ = _timed(lambda: [simulate(ln, ctrl, sc, sample_time=1e-3) for ln in lines[:single]])
    one_rate = single / t_one
    timings: dict[str, float] = {}
    cpu0 = time.process_time()
    t_batch, out = _timed(lambda: run_batched(lines[:batch], ctrl, sc, 1e-3, timings=timings))
    cpu_batch = time.process_time() - cpu0  # this process's CPU seconds: the per-core rate on a shared machine
    kernel_time = timings["kernel"]
    if not all(o.engine == "batched" for o in out):
        raise RuntimeError("the benchmark's lines should all run on the batched kernel")
    batch_rate, kernel_rate = batch / t_batch, batch / kernel_time
    res = simulate(lines[0], ctrl, sc, sample_time=1e-3)
    iae_gap = max(abs(out[0].metrics[z]["iae"] - m["iae"]) / abs(m["iae"]) for z, m in res.metrics.items())
    # the same chunks directly, and as Dask tasks on 1 and 2 local workers
    summary = next(iter(out))
    setup = SweepSetup(line, ctrl, (sc,), params, 1e-3, False, Engine.AUTO, tuple(summary.metrics),
                       tuple(next(iter(summary.metrics.values()))))
    cuts = [(a, min(a + chunk, dask_samples)) for a in range(0, dask_samples, chunk)]
    cpu0 = time.process_time()
    t_direct, _ = _timed(lambda: [run_chunk(setup, a, values[a:b]) for a, b in cuts], repeat=2)
    cpu_direct = (time.process_time() - cpu0) / 2
    dask_rates, dask_cpu, startup = {}, {}, {}
    from dask.distributed import Client, LocalCluster

    for workers in (1, 2):
        t0 = time.perf_counter()
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
            shared = client.scatter(setup, broadcast=True)
            for addr in client.scheduler_info()["workers"]:  # every worker loads the kernels before the clock
                client.submit(run_chunk, shared, 0, values[:1], pure=False, workers=[addr],
                              allow_other_workers=False).result()
            startup[workers] = time.perf_counter() - t0

            def job():
                futs = [client.submit(run_chunk, shared, a, values[a:b], pure=False) for a, b in cuts]
                return client.gather(futs)

            def worker_cpu() -> float:  # the workers' CPU seconds so far
                return sum(client.run(time.process_time).values())

            c0 = worker_cpu()
            t, _ = _timed(job, repeat=2)  # best of two: the least disturbed by the machine's other work
            dask_cpu[workers] = 2 * dask_samples / (worker_cpu() - c0)
            dask_rates[workers] = dask_samples / t
    direct_rate = dask_samples / t_direct
    load = os.getloadavg()[0]
    goal_met = batch_rate >= 1000
    return BenchResult(
        f"Monte Carlo: {duration:g} s runs of the 5-span PI line at 1 kHz, batched kernel (whole path, one core)",
        batch_rate,
        "runs/s", one_rate, batch_rate / one_rate, ">= 1000 runs/s per core in the batched kernel", bool(goal_met),
        f"one core: batched {batch_rate:.0f} runs/s, {batch / cpu_batch:.0f} per CPU second of this process "
        f"(kernel alone {kernel_rate:.0f} runs/s, {batch} runs), one "
        f"simulate() at a time {one_rate:.0f} runs/s ({single} runs): {batch_rate / one_rate:.1f}x; IAE of run 0 "
        f"equal to the single run to {iae_gap:.1e}. {dask_samples} runs in chunks of {chunk}: directly "
        f"{direct_rate:.0f} runs/s ({dask_samples / cpu_direct:.0f} per CPU second), Dask 1 worker "
        f"{dask_rates[1]:.0f} runs/s (overhead {100 * (direct_rate / dask_rates[1] - 1):+.0f} %; "
        f"{dask_cpu[1]:.0f} per worker CPU second), 2 workers {dask_rates[2]:.0f} runs/s "
        f"({dask_rates[2] / dask_rates[1]:.2f}x 1 worker; {dask_cpu[2]:.0f} per worker CPU second); cluster start-up "
        f"{startup[1]:.1f} s / {startup[2]:.1f} s, "
        f"not counted; load average {load:.2f} on {os.cpu_count()} cores",
    )


def run_benchmarks(quick: bool = False, only: str | None = None, progress: bool = False) -> list[BenchResult]:
    """Run the benchmarks (``quick``: shorter runs and smaller sizes, for a smoke test);
    ``progress``: a bar on standard error naming the benchmark that runs (:mod:`tensionctl.progress`)."""
    jobs = {
        "nonlinear-closed-loop": lambda: bench_nonlinear_closed_loop(2.0 if quick else 60.0),
        "scaling": lambda: bench_scaling(0.2 if quick else 5.0, (5, 20) if quick else (5, 20, 50, 100, 200)),
        "mpc-step": lambda: bench_mpc(30 if quick else 400),
        "design-at-scale": lambda: bench_design(5 if quick else 100),
        "tuning": lambda: bench_tuning(3 if quick else None),  # None: the tuner's default budget
        "tuning-corpus": lambda: bench_tuning_corpus(2 if quick else 20, 2 if quick else 80),
        "monte-carlo": lambda: bench_monte_carlo(16 if quick else 256, 4 if quick else 32, 16 if quick else 2048,
                                                 8 if quick else 128, 1.0 if quick else 10.0),
    }
    # a full run leaves the 15-minute corpus out (``--only tuning-corpus``); a quick one smokes all
    names = [only] if only is not None else [n for n in jobs if quick or n not in OPT_IN]
    out = []
    with _progress.bar(len(names), "bench", enabled=progress, unit="benchmark") as bar:
        for name in names:
            bar.describe(f"bench {name}")
            out.append(jobs[name]())
            bar.advance()
    return out
