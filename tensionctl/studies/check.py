"""The CI check: design every controller of a design file (or load those of a gain file),
compute its closed-loop stability and margins on each plant form at each point of the operating
envelope, compare with the file's ``requirements``, and say what falls short and where.

The ``requirements`` keys are :mod:`tensionctl.verify.requirements`' (margins, delay, bandwidth, the nonlinear
step, the plant forms, per-controller overrides); the points they are held at are the design
file's ``envelope`` (:mod:`tensionctl.verify.envelope`).  A controller with ``tune: true`` is tuned to them first
(:mod:`.tune`).

Each row names the actuator loop with the smallest gain, phase and delay margin and the
frequency where it occurs, so a user can tell where to act; :meth:`CheckRow.as_dict` carries
every actuator's margins.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable

from .. import progress as _progress
from ..analysis.bandwidth import tension_bandwidths
from ..analysis.loop_model import PlantModels
from ..analysis.loops import ActuatorMargins, LoopReport, loop_report
from ..design.base import Controller
from ..design.gains import GainFileError, gain_file_controllers, load_gains
from ..design.settings import ControllerSettings, Design, load_design
from ..errors import LineError, LineFileError, OperatingPointError
from ..forms import ModelForm
from ..line import Line
from ..verify.envelope import EnvelopePoint, envelope_from, envelope_points
from ..verify.requirements import EccentricRollRequirements, Requirements, RollChangeRequirements, StepRequirements, \
    requirements_from
from ..verify.scenarios import RollChange, Scenario, builtin_scenario, scenarios_from
from ..verify.simulate import SimulationLimitError, plan_run, simulate
from .tune import controller_for

__all__ = ["Requirements", "CheckRow", "CheckReport", "CHECK_HEADERS", "requirements_from", "check_design", "check_file",
           "check_table"]

def _where(inp: str, w: float, dt: float | None) -> str:
    """``u_rewind at 3142 rad/s (z = -1)``: an actuator loop and a frequency, for messages."""
    if not math.isfinite(w):
        return inp
    if w == 0:
        return f"{inp} at DC"
    tag = " (z = -1)" if dt and abs(w * dt - math.pi) < 1e-9 else ""
    return f"{inp} at {w:.4g} rad/s{tag}"


@dataclass
class CheckRow:
    """One controller on one plant (law and span model): the worst actuator loop for each margin, and every
    actuator's margins (:attr:`actuators`)."""

    file: str
    controller: str
    method: str
    law: str
    stable: bool
    gain_margin_db: float
    phase_margin_deg: float
    disk_margin: float
    disk_method: str
    delay_margin: float = math.inf
    """s."""
    transport: str = ""
    """Span model of the plant the row was checked on."""
    roll_equation: str = ""
    """Roll equation of the plant the row was checked on."""
    design_form: str = ""
    """Model form the controller was designed on (:attr:`ModelForm.label`)."""
    points: int = 1
    """Envelope points the row's worst values are taken over."""
    tuned: bool = False
    """The controller was tuned to the requirements first (``tune: true``)."""
    gm_point: str = ""
    pm_point: str = ""
    dm_point: str = ""
    disk_point: str = ""
    step_point: str = ""
    unstable_point: str = ""
    """Labels of the envelope points where each worst value occurs (the first unstable one)."""
    envelope: list[dict[str, Any]] = field(default_factory=list)
    """Per envelope point: where it is and the margins there (empty for a one-point envelope)."""
    sample_time: float | None = None
    gm_input: str = ""
    gm_frequency: float = math.nan
    pm_input: str = ""
    pm_frequency: float = math.nan
    dm_input: str = ""
    tension_bandwidth: float = math.nan
    """rad/s, the smallest over the zones and the envelope (nan: not required, not computed)."""
    bw_span: str = ""
    bw_point: str = ""
    overshoot_pct: float = math.nan
    settling_time: float = math.nan
    roll_change_dev_pct: float = math.nan
    """Worst tension deviation of the other zones in the roll change, % (nan: not required)."""
    roll_change_stroke_margin: float = math.nan
    """Smallest distance of the carriage to its end stops in the roll change, m (nan: not required)."""
    ripple_pct: float = math.nan
    """Largest tension ripple at the eccentric roll's rotation frequency, % of the span's steady
    tension, over the spans and the envelope (nan: not required)."""
    ripple_span: str = ""
    ripple_point: str = ""
    actuators: list[ActuatorMargins] = field(default_factory=list)
    """Every actuator's margins at the line as written (the envelope's first point); the row's
    worst values are over the whole envelope (:attr:`envelope`, ``*_point``)."""
    requirements: dict[str, Any] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures

    @property
    def delay_margin_samples(self) -> float:
        """Delay margin in sample periods (sampled controllers), else nan."""
        return self.delay_margin / self.sample_time if self.sample_time else math.nan

    @classmethod
    def from_report(cls, file: str, ctrl: Controller, law: str, rep: LoopReport) -> "CheckRow":
        gm, pm, dm = rep.worst("gain_margin_db"), rep.worst("phase_margin_deg"), rep.worst("delay_margin")
        return cls(file, ctrl.name, ctrl.settings.method.value, law, rep.stable, gm.margins.gain_margin_db,
                   pm.margins.phase_margin_deg, rep.disk_margin, rep.disk_method,
                   delay_margin=dm.margins.delay_margin, sample_time=rep.dt,
                   gm_input=gm.input, gm_frequency=gm.margins.gm_frequency,
                   pm_input=pm.input, pm_frequency=pm.margins.pm_frequency, dm_input=dm.input,
                   actuators=list(rep.actuators))

    def _at_point(self, text: str, point: str) -> str:
        return f"{text}, {point}" if point and self.points > 1 else text

    def gm_at(self) -> str:
        return self._at_point(_where(self.gm_input, self.gm_frequency, self.sample_time), self.gm_point)

    def pm_at(self) -> str:
        return self._at_point(_where(self.pm_input, self.pm_frequency, self.sample_time), self.pm_point)

    @classmethod
    def over_envelope(cls, file: str, ctrl: Controller, law: str, reports: list[tuple[EnvelopePoint, LoopReport]]) -> "CheckRow":
        """The row of the worst envelope point for each margin (the first point's actuators)."""
        row = cls.from_report(file, ctrl, law, reports[0][1])
        row.points = len(reports)
        if len(reports) == 1:
            return row
        unstable = [p for p, r in reports if not r.stable]
        row.stable = not unstable
        row.unstable_point = unstable[0].label if unstable else ""
        gm_p, gm = min(((p, r.worst("gain_margin_db")) for p, r in reports), key=lambda t: t[1].margins.gain_margin_db)
        pm_p, pm = min(((p, r.worst("phase_margin_deg")) for p, r in reports), key=lambda t: t[1].margins.phase_margin_deg)
        dm_p, dm = min(((p, r.worst("delay_margin")) for p, r in reports), key=lambda t: t[1].margins.delay_margin)
        disk_p, disk = min(((p, r) for p, r in reports), key=lambda t: t[1].disk_margin)
        row.gain_margin_db, row.gm_input, row.gm_frequency, row.gm_point = (
            gm.margins.gain_margin_db, gm.input, gm.margins.gm_frequency, gm_p.label)
        row.phase_margin_deg, row.pm_input, row.pm_frequency, row.pm_point = (
            pm.margins.phase_margin_deg, pm.input, pm.margins.pm_frequency, pm_p.label)
        row.delay_margin, row.dm_input, row.dm_point = dm.margins.delay_margin, dm.input, dm_p.label
        row.disk_margin, row.disk_method, row.disk_point = disk.disk_margin, disk.disk_method, disk_p.label
        row.envelope = [dict(p.as_dict(), label=p.label, stable=r.stable, gain_margin_db=float(r.gain_margin_db),
                             phase_margin_deg=float(r.phase_margin_deg), disk_margin=float(r.disk_margin),
                             delay_margin_s=float(r.worst("delay_margin").margins.delay_margin))
                        for p, r in reports]
        return row

    def as_dict(self) -> dict[str, Any]:
        """Plain Python numbers, lists and strings (write with ``tensionctl._json.dumps``: a
        non-finite number becomes null; a margin of null: no crossing, the margin is unbounded;
        a step metric of null: not measured, or never settled)."""
        f = float
        return {"file": self.file, "controller": self.controller, "method": self.method, "law": self.law,
                "transport": self.transport, "roll_equation": self.roll_equation, "design_form": self.design_form,
                "tuned": self.tuned,
                "stable": self.stable, "passed": self.passed, "failures": list(self.failures),
                "gain_margin_db": f(self.gain_margin_db), "gm_input": self.gm_input or None,
                "gm_frequency_rad_s": f(self.gm_frequency),
                "phase_margin_deg": f(self.phase_margin_deg), "pm_input": self.pm_input or None,
                "pm_frequency_rad_s": f(self.pm_frequency),
                "delay_margin_s": f(self.delay_margin), "delay_margin_samples": f(self.delay_margin_samples),
                "dm_input": self.dm_input or None,
                "disk_margin": f(self.disk_margin), "disk_method": self.disk_method,
                "tension_bandwidth_rad_s": f(self.tension_bandwidth), "bw_span": self.bw_span or None,
                "sample_time_s": self.sample_time,
                "overshoot_pct": f(self.overshoot_pct), "settling_time_s": f(self.settling_time),
                **({"roll_change_tension_dev_pct": f(self.roll_change_dev_pct),
                    "roll_change_stroke_margin_m": f(self.roll_change_stroke_margin)}
                   if not math.isnan(self.roll_change_dev_pct) else {}),
                **({"eccentric_ripple_pct": f(self.ripple_pct), "eccentric_ripple_span": self.ripple_span or None}
                   if not math.isnan(self.ripple_pct) else {}),
                "requirements": self.requirements,
                "envelope_points": self.points,
                "worst_points": {"gain_margin": self.gm_point or None, "phase_margin": self.pm_point or None,
                                 "delay_margin": self.dm_point or None, "disk_margin": self.disk_point or None,
                                 "step": self.step_point or None, "first_unstable": self.unstable_point or None,
                                 "tension_bandwidth": self.bw_point or None},
                "envelope": self.envelope,
                "actuators": [a.as_dict() for a in self.actuators]}


@dataclass
class CheckReport:
    """The check of one design file: a row per controller and plant law, and the controllers
    of the design file that were not checked (``check --gains`` with a gain file that holds only
    some of them), with the reason."""

    file: str
    rows: list[CheckRow]
    skipped: list[tuple[str, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.rows)


def _judge(row: CheckRow, req: Requirements) -> None:
    if not row.stable:
        row.failures.append("closed loop unstable" + (f" ({row.unstable_point})" if row.unstable_point else ""))
        return
    if row.gain_margin_db < req.gain_margin_db:
        row.failures.append(f"gain margin {row.gain_margin_db:.2f} dB < {req.gain_margin_db:g} ({row.gm_at()})")
    if row.phase_margin_deg < req.phase_margin_deg:
        row.failures.append(f"phase margin {row.phase_margin_deg:.1f} deg < {req.phase_margin_deg:g} ({row.pm_at()})")
    if req.delay_margin is not None and row.delay_margin < req.delay_margin:
        samples = f", {row.delay_margin_samples:.2f} samples" if row.sample_time else ""
        row.failures.append(f"delay margin {row.delay_margin * 1e3:.3g} ms < {req.delay_margin * 1e3:g} ms "
                            f"({row._at_point(row.dm_input + samples, row.dm_point)})")
    if req.tension_bandwidth is not None and not row.tension_bandwidth >= req.tension_bandwidth:
        row.failures.append(f"tension bandwidth {row.tension_bandwidth:.3g} rad/s < {req.tension_bandwidth:g} "
                            f"({row._at_point(row.bw_span, row.bw_point)})")
    if row.disk_margin < req.disk_margin:
        row.failures.append(f"disk margin {row.disk_margin:.3f} < {req.disk_margin:g} "
                            f"({row._at_point(row.disk_method, row.disk_point)})")


def _limits(req: Requirements) -> dict[str, Any]:
    out: dict[str, Any] = {"gain_margin_db": req.gain_margin_db, "phase_margin_deg": req.phase_margin_deg,
                           "delay_margin_s": req.delay_margin, "disk_margin": req.disk_margin}
    if req.tension_bandwidth is not None:
        out["tension_bandwidth_rad_s"] = req.tension_bandwidth
    if req.step is not None:
        out["step"] = req.step.model_dump()
    if req.roll_change is not None:
        out["roll_change"] = req.roll_change.model_dump()
    if req.eccentric_roll is not None:
        out["eccentric_roll"] = req.eccentric_roll.model_dump()
    return out


def _plan_step(line: Line, settings: ControllerSettings, req: Requirements, req_all: Requirements) -> None:
    """The step requirement's run sized against the simulator's caps (:func:`plan_run`); a run
    beyond them is an input error at the duration that asked for it."""
    sample_time = settings.sample_time or 1e-3  # continuous controllers run sampled at 1 ms
    try:
        plan_run(line, builtin_scenario("setpoint-step", line, duration=req.step.duration), sample_time,
                 python=settings.method.value == "mpc")
    except SimulationLimitError as exc:
        over = req_all.controllers.get(settings.name)
        path = (f"requirements.controllers.{settings.name}.step.duration"
                if over is not None and over.step is not None else "requirements.step.duration")
        raise LineError(path, f"controller {settings.name!r}: {exc}") from None


def _report(ctrl: Controller, form: ModelForm, point: EnvelopePoint, plants: PlantModels | None = None) -> LoopReport:
    plants = PlantModels() if plants is None else plants
    plant_line = form.on(point.line)
    try:
        return loop_report(ctrl, plant_line, form.material, plant=plants.get(plant_line, form.material))
    except (OperatingPointError, LineError) as exc:
        raise LineError("envelope", f"the line has no operating point at the envelope point {point.label} "
                        f"({form.label}): {exc}") from None


def _bandwidth(row: CheckRow, ctrl: Controller, form: ModelForm, points: list[EnvelopePoint],
               plants: PlantModels | None = None) -> None:
    """The smallest closed-loop tension bandwidth over the zones and the envelope, with where."""
    plants = PlantModels() if plants is None else plants
    row.tension_bandwidth = math.inf
    for p in points:
        plant_line = form.on(p.line)
        bws = tension_bandwidths(ctrl, plant_line, form.material, plant=plants.get(plant_line, form.material))
        for span, w in bws.items():
            if not w >= row.tension_bandwidth:  # nan (no DC gain) is the worst
                row.tension_bandwidth, row.bw_span, row.bw_point = w, span, p.label


def _point_suffix(row: CheckRow, point: str) -> str:
    """`` (R 0.07/0.045 m)``: where a step metric was worst, when the envelope has more than one point."""
    return f" ({point})" if point and row.points > 1 else ""


def _judge_step(row: CheckRow, ctrl: Controller, form: ModelForm, points: list[EnvelopePoint],
                step: StepRequirements) -> None:
    """The setpoint step on the nonlinear plant of ``form`` at every envelope point: the worst
    overshoot and settling time (each with its point) and any run that did not end ``ok``."""
    worst: dict[str, tuple[float, str]] = {"overshoot_pct": (-math.inf, ""), "settling_time": (-math.inf, "")}
    for p in points:
        plant = form.on(p.line)
        res = simulate(plant, ctrl, builtin_scenario("setpoint-step", plant, duration=step.duration),
                       material=form.material)
        if res.status != "ok":
            row.failures.append(f"step run {res.status}" + (f" ({p.label})" if len(points) > 1 else ""))
        for key in worst:
            vals = [m[key] for m in res.metrics.values()]
            v = max(vals) if vals else math.nan
            if not v <= worst[key][0]:  # nan (never settled) is the worst
                worst[key] = (v, p.label)
    row.overshoot_pct, over_at = worst["overshoot_pct"]
    row.settling_time, settle_at = worst["settling_time"]
    row.step_point = over_at if step.overshoot_pct is not None else settle_at
    if step.overshoot_pct is not None and not row.overshoot_pct <= step.overshoot_pct:
        row.failures.append(f"overshoot {row.overshoot_pct:.1f} % > {step.overshoot_pct:g}"
                            + _point_suffix(row, over_at))
    if step.settling_time is not None and not row.settling_time <= step.settling_time:
        row.failures.append(f"settling {row.settling_time:.2f} s > {step.settling_time:g}"
                            + _point_suffix(row, settle_at))


def _requirement_scenario(design: Design, req: Requirements, field: str, builtin: str,
                          runs_it: Callable[[Scenario], bool], what: str) -> Scenario | None:
    """The scenario the requirement ``field`` (``roll_change``, ``eccentric_roll``) runs: the one
    it names, else the design file's first that ``runs_it``, else the built-in ``builtin`` (None
    when no controller requires it).  A named scenario that is missing, or that does not run it
    (it has no ``what``), is a :class:`LineError` naming ``requirements.<field>.scenario``."""
    wanted = [getattr(r, field) for r in [req, *req.controllers.values()] if getattr(r, field) is not None]
    if not wanted:
        return None
    found = scenarios_from(design.scenarios, design.line)
    name = next((w.scenario for w in wanted if w.scenario), None)
    if name is not None:
        for sc in found:
            if sc.name == name:
                if not runs_it(sc):
                    raise LineError(f"requirements.{field}.scenario", f"scenario {name!r} has no {what}")
                return sc
        raise LineError(f"requirements.{field}.scenario", f"no scenario {name!r} in the design file "
                        f"(its scenarios: {', '.join(s.name for s in found) or 'none'})")
    for sc in found:
        if runs_it(sc):
            return sc
    try:
        return builtin_scenario(builtin, design.line)
    except LineError as exc:
        raise LineError(f"requirements.{field}", exc.problem) from None


def _roll_change_scenario(design: Design, req: Requirements) -> Scenario | None:
    """The scenario a ``roll_change`` requirement runs (:func:`_requirement_scenario`)."""
    return _requirement_scenario(
        design, req, "roll_change", "roll-change",
        lambda sc: any(isinstance(f, RollChange) for fs in sc.position_changes.values() for f in fs), "roll_change")


def _eccentric_scenario(design: Design, req: Requirements) -> Scenario | None:
    """The scenario an ``eccentric_roll`` requirement runs (:func:`_requirement_scenario`)."""
    return _requirement_scenario(design, req, "eccentric_roll", "eccentric-roll",
                                 lambda sc: sc.eccentric is not None, "eccentric_roll")


def _judge_eccentric(row: CheckRow, ctrl: Controller, form: ModelForm, points: list[EnvelopePoint],
                     req: EccentricRollRequirements, scenario: Scenario) -> None:
    """The eccentric roll on the nonlinear plant of ``form`` at every envelope point: the largest
    tension ripple of any span at the rotation frequency (:mod:`tensionctl.verify.eccentric_metrics`),
    with its span and point, against the requirement."""
    worst, span, where = -math.inf, "", ""
    for p in points:
        plant = form.on(p.line)
        res = simulate(plant, ctrl, scenario, material=form.material)
        if res.status != "ok":
            row.failures.append(f"eccentric-roll run {res.status}" + (f" ({p.label})" if len(points) > 1 else ""))
        for name, m in res.eccentric.items():
            if not m["ripple_pct"] <= worst:  # nan (not one revolution measured) is the worst
                worst, span, where = m["ripple_pct"], name, p.label
    row.ripple_pct, row.ripple_span, row.ripple_point = worst, span, where
    if req.ripple_pct is not None and not worst <= req.ripple_pct:
        row.failures.append(f"eccentric roll: tension ripple {worst:.3g} % > {req.ripple_pct:g} in {span}"
                            + _point_suffix(row, where))


def _judge_roll_change(row: CheckRow, ctrl: Controller, form: ModelForm, points: list[EnvelopePoint],
                       req: RollChangeRequirements, scenario: Scenario) -> None:
    """The roll change on the nonlinear plant of ``form`` at every envelope point: the other
    zones' worst tension deviation and the carriage's smallest distance to its end stops
    (:mod:`tensionctl.verify.carriage_metrics`), each against the requirement."""
    worst_dev, worst_margin, where_dev, where_margin = -math.inf, math.inf, "", ""
    for p in points:
        plant = form.on(p.line)
        res = simulate(plant, ctrl, scenario, material=form.material)
        if res.status not in ("ok", "end-stop"):
            row.failures.append(f"roll change run {res.status}" + (f" ({p.label})" if len(points) > 1 else ""))
        for m in res.carriages.values():
            dev = m.get("roll_change_tension_dev_pct", math.nan)
            if not dev <= worst_dev:
                worst_dev, where_dev = dev, p.label
            if not m["stroke_margin"] >= worst_margin:
                worst_margin, where_margin = m["stroke_margin"], p.label
    row.roll_change_dev_pct, row.roll_change_stroke_margin = worst_dev, worst_margin
    if req.tension_band_pct is not None and not worst_dev <= req.tension_band_pct:
        row.failures.append(f"roll change: tension off by {worst_dev:.2f} % > {req.tension_band_pct:g}"
                            + _point_suffix(row, where_dev))
    if not worst_margin >= req.stroke_margin:
        row.failures.append(f"roll change: carriage {worst_margin * 1e3:.1f} mm from its end stop, "
                            f"needs {req.stroke_margin * 1e3:g}" + _point_suffix(row, where_margin))


def check_design(design: Design, gains: str | None = None,
                 built: dict[str, tuple[Controller, Any]] | None = None, progress: bool = False) -> CheckReport:
    """Check every controller of ``design``, or, with ``gains``, the controllers that gain file
    holds (each must be a controller of the design file; the others are skipped and listed).
    ``built``: controllers already designed (or tuned), by name, as :func:`.tune.controller_for`
    returns them, used instead of designing them again.  ``progress``: a bar on standard error
    over the (controller, plant form) checks (:mod:`tensionctl.progress`)."""
    req_all = requirements_from(design)
    scenarios_from(design.scenarios, design.line)  # validate the file's scenarios too
    file = design.source or design.line.name
    line = design.line
    chosen = list(design.controllers)
    skipped: list[tuple[str, str]] = []
    if gains:
        held = gain_file_controllers(gains)
        names = [c.name for c in design.controllers]
        for n in held:
            if n not in names:
                raise GainFileError(gains, "controllers", f"controller {n!r} is not in the design file {file} "
                                    f"(its controllers: {', '.join(names)})")
        chosen = [c for c in design.controllers if c.name in held]
        skipped = [(c.name, f"not in the gain file {os.path.basename(gains)}") for c in design.controllers
                   if c.name not in held]
    points = envelope_points(line, envelope_from(design.envelope))
    roll_change = _roll_change_scenario(design, req_all)
    eccentric = _eccentric_scenario(design, req_all)
    plants = PlantModels()  # every controller is closed around the same plants: each linearised once
    rows: list[CheckRow] = []
    total = sum(len(req_all.for_controller(s.name).forms(line)) for s in chosen)
    with _progress.bar(total, f"check {os.path.basename(file)}", enabled=progress, unit="form") as bar:
        for settings in chosen:
            index = design.controllers.index(settings)
            req = req_all.for_controller(settings.name)
            wants_step = req.step is not None and (req.step.overshoot_pct is not None
                                                   or req.step.settling_time is not None)
            if wants_step:  # refuse a step run beyond the simulator's caps before designing anything
                _plan_step(line, settings, req, req_all)
            tuned = None
            if gains:
                ctrl = load_gains(gains, line, settings.name)
            elif built and settings.name in built:
                ctrl, tuned = built[settings.name]
            else:
                ctrl, tuned = controller_for(design, settings, index, file, progress=progress)
            bar.describe(f"check {os.path.basename(file)}: {settings.name}")
            for form in req.forms(line):
                reports = [(p, _report(ctrl, form, p, plants)) for p in points]
                row = CheckRow.over_envelope(file, ctrl, form.material.value, reports)
                row.transport = form.transport.value
                row.roll_equation = form.roll_equation.value
                row.design_form = ctrl.form.label
                row.tuned = tuned is not None
                row.requirements = _limits(req)
                if req.tension_bandwidth is not None and row.stable:
                    _bandwidth(row, ctrl, form, points, plants)
                _judge(row, req)
                if wants_step and row.stable:  # the step on the nonlinear plant of this form, at every point
                    _judge_step(row, ctrl, form, points, req.step)
                if req.roll_change is not None and row.stable:
                    _judge_roll_change(row, ctrl, form, points, req.roll_change, roll_change)
                if req.eccentric_roll is not None and row.stable:
                    _judge_eccentric(row, ctrl, form, points, req.eccentric_roll, eccentric)
                rows.append(row)
                bar.advance()
    return CheckReport(file, rows, skipped)


def check_file(path: str | os.PathLike[str], gains: str | None = None, progress: bool = False) -> CheckReport:
    """:func:`check_design` on a design file; input errors name the file."""
    file = os.fspath(path)
    design = load_design(file)
    if not design.controllers:
        raise LineFileError(file, "controllers", "the design file has no controllers to check")
    try:
        return check_design(design, gains, progress=progress)
    except LineFileError:
        raise
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None


CHECK_HEADERS = ("file", "controller", "method", "plant law", "span model", "roll eq", "stable", "GM dB", "worst GM at", "PM deg",
                 "worst PM at", "delay ms", "disk", "overshoot %", "settle s", "verdict")


def check_table(rows: list[CheckRow]) -> list[list[Any]]:
    """Table rows under :data:`CHECK_HEADERS` (delay in ms, and in samples for sampled loops;
    disk margin with its method)."""
    out = []
    for r in rows:
        delay = f"{r.delay_margin * 1e3:.3g}" if math.isfinite(r.delay_margin) else "inf"
        if r.sample_time and math.isfinite(r.delay_margin):
            delay += f" ({r.delay_margin_samples:.3g} smp)"
        out.append([os.path.basename(r.file), r.controller + (" (tuned)" if r.tuned else ""), r.method, r.law, r.transport, r.roll_equation,
                    "yes" if r.stable else "NO",
                    r.gain_margin_db, r.gm_at() if math.isfinite(r.gain_margin_db) else "-", r.phase_margin_deg,
                    r.pm_at() if math.isfinite(r.phase_margin_deg) else "-", delay,
                    f"{r.disk_margin:.3g} ({r.disk_method})", r.overshoot_pct, r.settling_time,
                    "pass" if r.passed else "FAIL: " + "; ".join(r.failures)])
    return out
