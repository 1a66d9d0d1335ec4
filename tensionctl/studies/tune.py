"""Tuning a controller to the design file's requirements over its operating envelope.

Fixed-structure tuning in the way ``systune``/``looptune`` users know it: **hard goals** (every
plant form of ``requirements`` at every point of the ``envelope``: closed-loop stability, gain,
phase and disk margins, the delay margin and the closed-loop tension bandwidth where required,
and the setpoint step's overshoot and settling time on the nonlinear plant at the line as
written), and a **soft goal** optimised once the hard ones hold: the smallest closed-loop
tension bandwidth (so that tuning cannot win margin by being slow).

Tuned parameters, per method (each a multiplier on the recipe's value, searched in log space):

* PI: per zone, the speed loop's kp and ki and the tension loop's kp and ki, applied at every
  schedule radius (the recipe's radius schedule keeps its shape).
* LQR: the Bryson weights ``tension_deviation``, ``speed_deviation``, ``integral_time`` and
  ``input_fraction`` (the static gains follow from the Riccati equation).
* MPC: ``tension_weight``, ``speed_weight``, ``input_rate_weight`` and ``disturbance_gain``.

The search is a deterministic coordinate pattern search on the worst normalised hard goal
(``(value - required) / required``; -1 and below for an unstable loop), the multipliers of the
loops that bind first, with step halving; it runs on an active set of (envelope point, plant
form) pairs (the worst ones), re-checked on every pair after each sweep.  The result says which
goal binds, where, and whether every hard goal is met.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .. import progress as _progress
from .. import signals as sig
from ..analysis.bandwidth import tension_bandwidths
from ..analysis.loop_model import PlantModels
from ..analysis.loops import LoopReport, loop_report
from ..design.base import Controller, DesignError, design_error_in_file, design_from_file
from ..design.gains import design_controller
from ..design.pi import PIController, scale_gains
from ..design.registry import METHODS, method_entry
from ..design.settings import ControllerSettings, Design, Method, PISettings
from ..forms import ModelForm
from ..verify.requirements import Requirements, requirements_from
from ..verify.envelope import EnvelopePoint, envelope_from, envelope_points
from ..verify.scenarios import builtin_scenario
from ..verify.simulate import simulate

__all__ = ["TuneResult", "Goal", "tune_controller", "tune_design_controller", "tuned_settings", "controller_for",
           "DEFAULT_EVALUATIONS"]

DEFAULT_EVALUATIONS = 150
"""Largest number of candidate controllers one tuning run evaluates (``tune_evaluations``)."""

SOFT_GAIN = 0.02
"""Once every hard goal holds, the search stops when a sweep improves the soft goal (the
smallest closed-loop tension bandwidth) by less than this fraction."""

_ACTIVE = 3
"""(Point, form) pairs the search evaluates between full re-checks (the worst ones)."""


@dataclass(frozen=True)
class Goal:
    """One hard goal at one place, normalised: ``value`` >= 0 when met."""

    value: float
    what: str
    """``gain margin``, ``phase margin``, ``disk margin``, ``delay margin``, ``tension
    bandwidth``, ``stability``, ``overshoot``, ``settling time``."""
    detail: str
    """The number against its requirement and where: loop, frequency, envelope point, form."""


@dataclass
class TuneResult:
    """A tuning run.

    Attributes
    ----------
    controller : Controller
        The tuned controller (the recipe's when nothing better was found).
    settings : ControllerSettings
        Settings that reproduce it without tuning (:func:`tuned_settings`).
    recipe : Goal
        The worst hard goal of the recipe design, over every pair.
    worst : Goal
        The worst hard goal of the tuned controller, over every pair (it binds).
    met : bool
        Every hard goal holds at every envelope point and plant form.
    multipliers : dict
        The tuned multipliers (1 = the recipe's value), by parameter.
    soft : float
        The soft goal reached: the smallest closed-loop tension bandwidth at the line as written,
        rad/s (nan when not computed).
    evaluations : int
        Candidate controllers evaluated (each on the active pairs).
    wall_time : float
        s.
    points, forms : int
        Envelope points and plant forms held.
    """

    controller: Controller
    settings: ControllerSettings
    recipe: Goal
    worst: Goal
    met: bool
    multipliers: dict[str, float]
    soft: float
    evaluations: int
    wall_time: float
    points: int
    forms: int
    history: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"controller": self.controller.name, "met": self.met,
                "recipe_worst": {"value": self.recipe.value, "goal": self.recipe.what, "detail": self.recipe.detail},
                "tuned_worst": {"value": self.worst.value, "goal": self.worst.what, "detail": self.worst.detail},
                "multipliers": dict(self.multipliers), "tension_bandwidth_rad_s": self.soft,
                "evaluations": self.evaluations, "wall_time_s": self.wall_time, "envelope_points": self.points,
                "plant_forms": self.forms}


# ---------------------------------------------------------------- goals
def _norm(value: float, required: float, floor: float) -> float:
    return (value - required) / max(required, floor)


def _where(point: EnvelopePoint, form: ModelForm, many: bool) -> str:
    return f"{point.label}, {form.label}" if many else form.label


def _goals(ctrl: Controller, req: Requirements, point: EnvelopePoint, form: ModelForm, many: bool,
           plants: PlantModels | None = None) -> list[Goal]:
    """Normalised hard goals of ``ctrl`` at one (point, form) pair (linear ones); ``plants``: the
    pairs' plant models, built once for every candidate."""
    at = _where(point, form, many)
    plants = PlantModels() if plants is None else plants
    plant_line = form.on(point.line)
    plant = plants.get(plant_line, form.material)
    rep: LoopReport = loop_report(ctrl, plant_line, form.material, plant=plant)
    if not rep.stable:
        excess = rep.spectral - 1.0 if rep.dt else rep.spectral
        return [Goal(-1.0 - min(excess / (1.0 if rep.dt else 10.0), 10.0), "stability",
                     f"closed loop unstable ({at})")]
    out = []
    gm, pm = rep.worst("gain_margin_db"), rep.worst("phase_margin_deg")
    out.append(Goal(_norm(gm.margins.gain_margin_db, req.gain_margin_db, 1.0), "gain margin",
                    f"{gm.margins.gain_margin_db:.2f} dB, required {req.gain_margin_db:g} ({gm.input}, {at})"))
    out.append(Goal(_norm(pm.margins.phase_margin_deg, req.phase_margin_deg, 1.0), "phase margin",
                    f"{pm.margins.phase_margin_deg:.1f} deg, required {req.phase_margin_deg:g} ({pm.input}, {at})"))
    out.append(Goal(_norm(rep.disk_margin, req.disk_margin, 0.01), "disk margin",
                    f"{rep.disk_margin:.3f}, required {req.disk_margin:g} ({at})"))
    if req.delay_margin is not None:
        dm = rep.worst("delay_margin")
        out.append(Goal(_norm(dm.margins.delay_margin, req.delay_margin, 1e-9), "delay margin",
                        f"{dm.margins.delay_margin * 1e3:.3g} ms, required {req.delay_margin * 1e3:g} ({dm.input}, {at})"))
    if req.tension_bandwidth is not None:
        bws = tension_bandwidths(ctrl, plant_line, form.material, plant=plant)
        span, w = min(bws.items(), key=lambda kv: kv[1] if kv[1] == kv[1] else -math.inf)
        w = w if w == w else 0.0
        out.append(Goal(_norm(w, req.tension_bandwidth, 1e-9), "tension bandwidth",
                        f"{w:.3g} rad/s, required {req.tension_bandwidth:g} ({span}, {at})"))
    return out


def _step_goals(ctrl: Controller, req: Requirements, point: EnvelopePoint, form: ModelForm, many: bool) -> list[Goal]:
    """The setpoint step on the nonlinear plant of ``form`` at ``point`` (as ``check`` runs it)."""
    step = req.step
    if step is None or (step.overshoot_pct is None and step.settling_time is None):
        return []
    at = _where(point, form, many)
    plant = form.on(point.line)
    res = simulate(plant, ctrl, builtin_scenario("setpoint-step", plant, duration=step.duration), material=form.material)
    if res.status != "ok":
        return [Goal(-1.0, "step run", f"step run {res.status} ({at})")]
    out = []
    if step.overshoot_pct is not None:
        o = max(m["overshoot_pct"] for m in res.metrics.values())
        out.append(Goal(_norm(step.overshoot_pct, o, 1.0) if o == o else -1.0, "overshoot",
                        f"{o:.1f} %, at most {step.overshoot_pct:g} ({at})"))
    if step.settling_time is not None:
        s = max(m["settling_time"] for m in res.metrics.values())
        out.append(Goal((step.settling_time - s) / step.settling_time if s == s else -1.0, "settling time",
                        f"{s:.2f} s, at most {step.settling_time:g} ({at})"))
    return out


# ---------------------------------------------------------- parameters
def _pi_knobs(ctrl: PIController) -> list[str]:
    names = []
    for z in ctrl.zones:
        names += [f"{z.zone}.kp_speed", f"{z.zone}.ki_speed"]
        if z.tension is not None:
            names += [f"{z.zone}.kp_tension", f"{z.zone}.ki_tension"]
    return names


def _scaled_pi(base: PIController, mult: dict[str, float]) -> PIController:
    """``base`` with its gains multiplied (as ``gain_scale`` would, on top of the base's own)."""
    zones = tuple(scale_gains(z, mult) for z in base.zones)
    return PIController(base.settings, base.line, base.material, zones, base.designs)


def tuned_settings(settings: ControllerSettings, multipliers: dict[str, float]) -> ControllerSettings:
    """The settings that reproduce a tuned controller without tuning: PI ``gain_scale`` (the
    settings' own times the multipliers), LQR and MPC weights (scaled), ``tune`` off."""
    if isinstance(settings, PISettings):
        scale = dict(settings.gain_scale)
        for k, f in multipliers.items():
            scale[k] = scale.get(k, 1.0) * f
        scale = {k: v for k, v in scale.items() if v != 1.0}
        return settings.model_copy(update={"gain_scale": scale, "tune": False})
    upd: dict[str, Any] = {"tune": False}  # the result is reproduced without tuning
    for k, f in multipliers.items():
        v = getattr(settings, k) * f
        upd[k] = min(v, _UPPER[k]) if k in _UPPER else v
    return settings.model_copy(update=upd)


_UPPER = {"tension_deviation": 0.99, "speed_deviation": 0.99, "disturbance_gain": 1.0}


def _builder(settings: ControllerSettings, line) -> tuple[list[str], Callable[[dict[str, float]], Controller], Controller]:
    """The tunable parameters, a function from multipliers to a controller, and the recipe."""
    keys = method_entry(settings).tuning_knobs  # each method names its own (registry)
    if keys is None:  # never tune it as another method
        tunable = [m.value for m, e in METHODS.items() if e.tuning_knobs is not None]
        raise DesignError(f"the tuner has no knobs for the {Method(settings.method).value} method (it tunes "
                          f"{', '.join(tunable)})", "tune", settings.name)
    recipe = design_controller(settings, line)
    if not keys:  # tuned through its designed gains (PI: gain_scale)
        return _pi_knobs(recipe), lambda m: _scaled_pi(recipe, m), recipe

    def build(m: dict[str, float]) -> Controller:
        return design_controller(tuned_settings(settings, m), line)

    return list(keys), build, recipe


# -------------------------------------------------------------- search
def tune_controller(settings: ControllerSettings, line, req: Requirements, points: list[EnvelopePoint],
                    forms: list[ModelForm], *, max_evaluations: int = DEFAULT_EVALUATIONS,
                    progress: bool | Callable[[int, float], None] | None = None) -> TuneResult:
    """Tune ``settings`` on ``line`` to ``req`` over ``points`` × ``forms`` (module docstring).

    ``progress``: ``progress(evaluations, worst goal)`` after each full check of the incumbent,
    or ``True`` for a bar on standard error (:mod:`tensionctl.progress`) counting evaluations
    against ``max_evaluations`` with the worst goal so far."""
    if progress is not None and not callable(progress):
        with _progress.bar(max_evaluations, f"tune {settings.name}", enabled=bool(progress), unit="eval") as bar:
            def advance(n: int, worst: float) -> None:
                bar.update_to(min(n, max_evaluations))
                bar.postfix(f"worst goal {worst:+.3f}")

            return tune_controller(settings, line, req, points, forms, max_evaluations=max_evaluations,
                                   progress=advance if bar.shown else None)
    t0 = time.perf_counter()
    knobs, build, recipe = _builder(settings, line)
    pairs = [(p, f) for p in points for f in forms]
    many = len(points) > 1
    evaluations = 0
    plants = PlantModels()  # every candidate is closed around the pairs' plants: each linearised once

    step_active: set[int] = set()  # pairs whose step bound at the last full check

    def score(ctrl: Controller, which) -> tuple[float, Goal, dict]:
        per = {}
        for k in which:
            gs = _goals(ctrl, req, *pairs[k], many, plants)
            if k in step_active and min(g.value for g in gs) >= 0:
                gs += _step_goals(ctrl, req, *pairs[k], many)
            per[k] = min(gs, key=lambda g: g.value)
        worst = min(per.values(), key=lambda g: g.value)
        return worst.value, worst, per

    def full(ctrl: Controller) -> tuple[float, Goal, dict]:
        h, worst, per = score(ctrl, range(len(pairs)))
        if h >= 0:  # the step at every pair, only for a candidate the linear goals pass
            for k, pair in enumerate(pairs):
                steps = _step_goals(ctrl, req, *pair, many)
                if steps:
                    s = min(steps, key=lambda g: g.value)
                    if s.value < per[k].value:
                        per[k] = s
                        if s.value < 0.05:
                            step_active.add(k)
                    if s.value < h:
                        h, worst = s.value, s
        return h, worst, per

    def soft(ctrl: Controller) -> float:
        try:
            bws = tension_bandwidths(ctrl, line, plant=plants.get(line))
        except (np.linalg.LinAlgError, ValueError):
            return math.nan
        vals = [w for w in bws.values() if w == w]
        return min(vals) if vals else math.nan

    h0, worst0, per0 = full(recipe)
    history = [h0]
    # the search compares candidates on an active set of pairs (the worst ones); every sweep
    # ends with a full check of the incumbent, which adds any pair the active set missed
    nf = len(forms)

    def worst_pairs(per: dict, n: int, exclude=()) -> list[int]:
        """The ``n`` worst pairs at distinct envelope points (the forms at one point tend to
        bind together: at small strain the two laws' margins agree to 0.01 dB)."""
        out, points_seen = [], {j // nf for j in exclude}
        for j in sorted(per, key=lambda j: per[j].value):
            if j in exclude or j // nf in points_seen:
                continue
            out.append(j)
            points_seen.add(j // nf)
            if len(out) == n:
                break
        return out

    active = worst_pairs(per0, _ACTIVE)
    cur_m = {k: 1.0 for k in knobs}
    cur_c = recipe
    cur_h = min(per0[k].value for k in active) if h0 >= 0 else h0
    cur_s = soft(recipe) if h0 >= 0 else math.nan
    best = (recipe, dict(cur_m), h0, worst0, cur_s)  # the best fully checked controller

    def key(h: float, s: float) -> tuple[float, float]:
        return (min(h, 0.0), s if (h >= 0 and s == s) else -math.inf)

    def binding_order(worst: Goal) -> list[str]:
        # the multipliers of the loop named in the binding goal first (PI: its zone)
        first = [k for k in knobs if "." in k and f"{sig.motor_input(_roller_of(recipe, k))}," in worst.detail]
        return first + [k for k in knobs if k not in first]

    step, binding = 2.0, worst0
    last_soft = math.nan  # the soft goal at the previous full check (feasible incumbents only)
    while step > 1.04 and evaluations < max_evaluations:
        improved = False
        for k in binding_order(binding):
            for direction in (step, 1.0 / step):
                if evaluations >= max_evaluations:
                    break
                m = dict(cur_m)
                m[k] = cur_m[k] * direction
                try:
                    cand = build(m)
                except DesignError:
                    continue
                evaluations += 1
                h, worst, _ = score(cand, active)
                if min(h, 0.0) < min(cur_h, 0.0):
                    continue
                s = soft(cand) if h >= 0 else math.nan
                if key(h, s) > key(cur_h, cur_s):
                    cur_m, cur_c, cur_h, cur_s, binding = m, cand, h, s, worst
                    improved = True
                    break
        # full check of the incumbent: every pair and the step
        hf, worstf, perf = full(cur_c)
        sf = cur_s if hf >= 0 else math.nan
        history.append(hf)
        if progress:
            progress(evaluations, hf)
        if key(hf, sf) > key(best[2], best[4]):
            best = (cur_c, dict(cur_m), hf, worstf, sf)
        missed = [j for j in sorted(perf, key=lambda j: perf[j].value) if j not in active][:2]
        if missed and perf[missed[0]].value >= cur_h:
            missed = []
        if hf < cur_h - 1e-12 and missed and perf[missed[0]].value < cur_h:  # the active set missed a binding pair
            active += [j for j in missed if perf[j].value < cur_h]
            cur_h, binding = hf, worstf
            if hf < 0:
                cur_s = math.nan
            continue
        if not improved:
            step = math.sqrt(step)
        elif hf >= 0 and sf == sf:
            # every hard goal holds: stop once a sweep gains less than SOFT_GAIN on the soft goal
            if last_soft == last_soft and sf < last_soft * (1.0 + SOFT_GAIN):
                break
            last_soft = sf
    ctrl, mult, h_best, worst_best, s_best = best
    return TuneResult(ctrl, tuned_settings(settings, mult), worst0, worst_best, h_best >= 0, {k: v for k, v in mult.items() if v != 1.0},
                      s_best if h_best >= 0 else math.nan, evaluations, time.perf_counter() - t0, len(points),
                      len(forms), history)


def _roller_of(ctrl: Controller, knob: str) -> str:
    zone = knob.split(".", 1)[0]
    for z in getattr(ctrl, "zones", ()):
        if z.zone == zone:
            return z.roller
    return zone


def tune_design_controller(design: Design, name: str, *, max_evaluations: int = DEFAULT_EVALUATIONS,
                           progress: bool | Callable[[int, float], None] | None = None,
                           extra_points: list[EnvelopePoint] = ()) -> TuneResult:
    """:func:`tune_controller` for the controller ``name`` of ``design``, on the file's
    requirements (with that controller's overrides), envelope and plant forms; ``extra_points``
    are held too, after the envelope's (a Monte Carlo sweep's worst points:
    :func:`~.montecarlo_folder.worst_envelope_points`)."""
    settings = design.controller(name)
    req = requirements_from(design).for_controller(name)
    points = envelope_points(design.line, envelope_from(design.envelope)) + list(extra_points)
    return tune_controller(settings, design.line, req, points, req.forms(design.line),
                           max_evaluations=max_evaluations, progress=progress)


def controller_for(design: Design, settings: ControllerSettings, index: int, file: str, progress: bool = False
                   ) -> tuple[Controller, TuneResult | None]:
    """The controller ``controllers[index]`` of ``design`` as ``design``, ``check`` and ``report``
    build it: designed, or (``tune: true``) tuned to the file's requirements over its envelope;
    a design that cannot be met is a :class:`~tensionctl.LineFileError` naming the field.
    ``progress``: a bar on standard error while it tunes."""
    if not settings.tune:
        return design_from_file(settings, design.line, file, index), None
    try:
        res = tune_design_controller(design, settings.name, max_evaluations=settings.tune_evaluations,
                                     progress=progress)
    except DesignError as exc:
        raise design_error_in_file(exc.of(settings.name), file, index) from None
    return res.controller, res
