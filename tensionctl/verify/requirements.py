"""The ``requirements`` section of a design file: margins, delay, bandwidth, the nonlinear step,
the plant forms to hold them on, and per-controller overrides (read by ``check`` and ``tune``)::

    requirements:
      gain_margin_db: 6        # loop-at-a-time, smallest over the actuators, dB (up or down)
      phase_margin_deg: 30     # loop-at-a-time, degrees
      delay_margin: 0.002      # loop-at-a-time, s (default: not required)
      tension_bandwidth: 2.0   # rad/s, the smallest closed-loop -3 dB bandwidth from a zone's
                               # setpoint to its load cell (default: not required)
      disk_margin: 0.1         # balanced MIMO disk margin at the plant inputs (structured
                               # singular value; the row says which method gave it)
      laws: [neo-hookean, hookean]   # plant laws to check on
      transports: [mass-balance, kinematic]   # plant span models to check on (each law on each)
      roll_equations: [momentum]     # plant roll equations (default: the line's), each with the above
      # or, instead of the three lists, the plant forms one by one (omitted keys: the line's):
      # models: [{material: neo-hookean, transport: mass-balance, roll_equation: paper}, ...]
      step:                    # optional: setpoint step on the nonlinear plant of every plant
                               # form above
        overshoot_pct: 60
        settling_time: 5.0     # s, 2 % band
        duration: 6.0          # s simulated
      roll_change:             # optional: a roll change on the nonlinear plant of every plant
                               # form (lines with an accumulator held at a position)
        tension_band_pct: 5    # every other zone's tension within 5 % of its setpoint
        stroke_margin: 0.0     # m the carriage keeps from its end stops (default 0: inside)
        scenario: splice       # a design-file scenario with a roll_change (default: the
                               # file's first one, else the built-in roll-change)
      eccentric_roll:          # optional: an out-of-round roll on the nonlinear plant of every
                               # plant form and envelope point
        ripple_pct: 1.0        # every span's tension ripple at the rotation frequency, % of its
                               # steady tension
        scenario: runout       # a design-file scenario with an eccentric_roll (default: the
                               # file's first one, else the built-in eccentric-roll)
      controllers:             # optional per-controller overrides of the keys above
        mpc: {phase_margin_deg: 10}
"""

from __future__ import annotations

from typing import Annotated, Optional

from pydantic import BaseModel, ConfigDict, Field, Strict

from ..design.settings import Design, section_from
from ..errors import LineError
from ..forms import ModelForm
from ..line import Line, RollEquation, Transport
from ..materials import MaterialKind
from .scenarios import MAX_DURATION

__all__ = ["Requirements", "RollChangeRequirements", "EccentricRollRequirements", "StepRequirements",
           "requirements_from"]

NonNegative = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]


class StepRequirements(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    overshoot_pct: Optional[NonNegative] = None
    settling_time: Optional[Positive] = None
    duration: Annotated[float, Strict(), Field(gt=0, le=MAX_DURATION, allow_inf_nan=False)] = 6.0
    """s simulated (at most :data:`scenarios.MAX_DURATION`; the simulator's step caps apply too)."""


class RollChangeRequirements(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    tension_band_pct: Optional[Positive] = None
    """Largest deviation of every other zone's tension from its setpoint during and after the
    change, % (None: not required)."""
    stroke_margin: Annotated[float, Strict(), Field(allow_inf_nan=False)] = 0.0
    """m the carriage keeps from its end stops (0: it stays inside its stroke)."""
    scenario: Optional[Annotated[str, Strict()]] = None
    """A design-file scenario with a ``roll_change``; None: the file's first one, else the
    built-in ``roll-change``."""


class EccentricRollRequirements(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    ripple_pct: Optional[Positive] = None
    """Largest tension ripple of any span at the eccentric roll's rotation frequency, % of the
    span's steady tension (:mod:`tensionctl.verify.eccentric_metrics`; None: not required)."""
    scenario: Optional[Annotated[str, Strict()]] = None
    """A design-file scenario with an ``eccentric_roll``; None: the file's first one, else the
    built-in ``eccentric-roll``."""


class _Limits(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    gain_margin_db: Optional[NonNegative] = None
    phase_margin_deg: Optional[NonNegative] = None
    delay_margin: Optional[Positive] = None
    tension_bandwidth: Optional[Positive] = None
    disk_margin: Optional[NonNegative] = None
    step: Optional[StepRequirements] = None
    roll_change: Optional[RollChangeRequirements] = None
    eccentric_roll: Optional[EccentricRollRequirements] = None


class _Form(BaseModel):
    """One plant form of ``requirements.models`` (omitted keys: the line's)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    material: Optional[MaterialKind] = None
    transport: Optional[Transport] = None
    roll_equation: Optional[RollEquation] = None

    def on(self, own: ModelForm) -> ModelForm:
        """This form, the keys it omits taken from ``own``."""
        return ModelForm(own.material if self.material is None else self.material,
                         own.transport if self.transport is None else self.transport,
                         own.roll_equation if self.roll_equation is None else self.roll_equation)


class Requirements(BaseModel):
    """The ``requirements`` section of a design file."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    gain_margin_db: NonNegative = 6.0
    phase_margin_deg: NonNegative = 30.0
    delay_margin: Optional[Positive] = None
    """s; None: not required."""
    tension_bandwidth: Optional[Positive] = None
    """rad/s: the smallest closed-loop bandwidth from a zone's setpoint to its load cell
    (:func:`~tensionctl.analysis.bandwidth.tension_bandwidths`); None: not required."""
    disk_margin: NonNegative = 0.1
    laws: Annotated[tuple[MaterialKind, ...], Field(min_length=1)] = (MaterialKind.NEO_HOOKEAN, MaterialKind.HOOKEAN)
    """Plant laws to check on: at least one (an empty list would check nothing and pass)."""
    transports: Annotated[tuple[Transport, ...], Field(min_length=1)] = (Transport.MASS_BALANCE, Transport.KINEMATIC)
    """Plant span models to check on, each with every law: a design made on one span model is
    held to the requirements on the other too (model-form robustness)."""
    roll_equations: Optional[Annotated[tuple[RollEquation, ...], Field(min_length=1)]] = None
    """Plant roll equations to check on, each with every law and span model; None: the line's."""
    models: Optional[Annotated[tuple[_Form, ...], Field(min_length=1)]] = None
    """The plant forms one by one, instead of the product of ``laws``, ``transports`` and
    ``roll_equations``."""
    step: Optional[StepRequirements] = None
    roll_change: Optional[RollChangeRequirements] = None
    eccentric_roll: Optional[EccentricRollRequirements] = None
    controllers: dict[str, _Limits] = {}

    def forms(self, line: Line) -> list[ModelForm]:
        """The plant forms to check on, in order (the line's own form first where it is one)."""
        own = ModelForm.of(line)
        if self.models is not None:
            out = [m.on(own) for m in self.models]
        else:
            rolls = self.roll_equations or (line.roll_equation,)
            out = [ModelForm(law, tr, re) for re in rolls for tr in self.transports for law in self.laws]
        return sorted(out, key=lambda f: f != own)

    def for_controller(self, name: str) -> "Requirements":
        """These requirements with the controller's overrides applied."""
        over = self.controllers.get(name)
        if over is None:
            return self
        changes = {k: v for k, v in over.model_dump(exclude_none=True).items()}
        if over.step is not None:
            changes["step"] = over.step
        if over.roll_change is not None:
            changes["roll_change"] = over.roll_change
        if over.eccentric_roll is not None:
            changes["eccentric_roll"] = over.eccentric_roll
        return self.model_copy(update=changes)


def requirements_from(design: Design) -> Requirements:
    """Typed requirements of a design (defaults when the file has none)."""
    raw = design.requirements or {}
    req = section_from(raw, Requirements, "requirements")
    if len(set(req.laws)) != len(req.laws):
        raise LineError("requirements.laws", "a law is listed twice")
    if len(set(req.transports)) != len(req.transports):
        raise LineError("requirements.transports", "a span model is listed twice")
    if req.roll_equations is not None and len(set(req.roll_equations)) != len(req.roll_equations):
        raise LineError("requirements.roll_equations", "a roll equation is listed twice")
    if req.models is not None:
        given = [k for k in ("laws", "transports", "roll_equations") if k in raw]
        if given:
            raise LineError("requirements.models", f"give the plant forms either as models or as "
                            f"{', '.join(given)}, not both")
        forms = [m.on(ModelForm.of(design.line)) for m in req.models]
        for i, f in enumerate(forms):
            if f in forms[:i]:
                raise LineError(f"requirements.models[{i}]", f"the plant form {f.label} is listed twice "
                                f"(requirements.models[{forms.index(f)}])")
    names = {c.name for c in design.controllers}
    for name in req.controllers:
        if name not in names:
            raise LineError(f"requirements.controllers.{name}", f"no such controller; controllers: {', '.join(sorted(names))}")
    return req
