"""Model-form robustness: one controller setting designed on each model form and run on each
plant form (material law × span model × roll equation): closed-loop stability, margins and the
nonlinear setpoint step's IAE, as the report's design-form × plant-form table.

A design made on the paper's kinematic span (Eq. 12) and run on the mass-balance plant, or made
on the Hookean κ̄* and run on the Neo-Hookean plant, shows here what the mismatch costs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from ..analysis.loop_model import PlantModels
from ..analysis.loops import loop_report
from ..design.base import Controller, DesignError
from ..design.gains import design_controller
from ..design.settings import ControllerSettings, DesignModel
from ..forms import ModelForm
from ..line import Line
from ..verify.requirements import Requirements
from ..verify.scenarios import builtin_scenario
from ..verify.simulate import simulate

__all__ = ["FormCell", "default_forms", "form_matrix"]


@dataclass(frozen=True)
class FormCell:
    """One controller designed on :attr:`design` and closed around the plant :attr:`plant`.

    Attributes
    ----------
    controller, method : str
    design, plant : ModelForm
    stable : bool
        Closed loop of the linearised plant (False also when the design failed).
    gain_margin_db, phase_margin_deg, disk_margin : float
        Smallest over the actuators (loop at a time, others closed), dB and degrees; MIMO disk
        margin.  nan when the design failed.
    iae : float
        Setpoint step on the nonlinear plant: integral of |tension error| summed over the
        zones, N s (nan when not run: unstable or no design).
    status : str
        ``ok``, the run's status (``slack``, ``diverged``, ...), ``unstable`` or
        ``design failed: <reason>``.
    """

    controller: str
    method: str
    design: ModelForm
    plant: ModelForm
    stable: bool
    gain_margin_db: float
    phase_margin_deg: float
    disk_margin: float
    iae: float
    status: str

    def as_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "method": self.method, "design": self.design.as_dict(),
                "plant": self.plant.as_dict(), "stable": self.stable, "gain_margin_db": self.gain_margin_db,
                "phase_margin_deg": self.phase_margin_deg, "disk_margin": self.disk_margin,
                "step_iae_N_s": self.iae, "status": self.status}


def default_forms(line: Line) -> list[ModelForm]:
    """Both laws × both span models, with the line's roll equation (the line's own form first):
    the plant forms ``check`` holds by default (:meth:`Requirements.forms`)."""
    return Requirements().forms(line)


def _what(settings: ControllerSettings) -> dict[str, Any]:
    """What a design depends on besides its model form: the settings but for name, law and model."""
    return settings.model_dump(exclude={"name", "material", "model"}, mode="json")


def _already(designed: Sequence[Controller], settings: ControllerSettings, form: ModelForm,
             line: Line) -> Controller | None:
    """The controller of ``designed`` that is ``settings`` designed on ``form`` of ``line``, if any."""
    what = _what(settings)
    for c in designed:
        tuned = getattr(c.settings, "tune", False)
        if not tuned and c.form == form and c.line == form.on(line) and _what(c.settings) == what:
            return c
    return None


def form_matrix(settings: ControllerSettings, line: Line, design_forms: Sequence[ModelForm] | None = None,
                plant_forms: Sequence[ModelForm] | None = None, *, duration: float = 6.0,
                designed: Sequence[Controller] = (), plants: PlantModels | None = None) -> list[FormCell]:
    """The controller ``settings`` designed on each of ``design_forms`` and closed around each of
    ``plant_forms`` (both default :func:`default_forms`), in design-major order.

    The setting's own ``material`` and ``model`` are replaced by each design form; a design that
    cannot be made on a form gives cells with ``status = "design failed: ..."`` instead of an
    error (the point of the table is to show where a form does not work).

    ``designed``: controllers already designed on ``line`` (``design_controller``, not tuned); one
    whose settings are these but for name and model form, designed on one of ``design_forms``,
    is used for that form instead of designing it again (a tuned one never is: its gains are not
    its settings' design).  ``plants``: the plant forms' linear models, if already built.
    """
    design_forms = default_forms(line) if design_forms is None else list(design_forms)
    plant_forms = default_forms(line) if plant_forms is None else list(plant_forms)
    plants = PlantModels() if plants is None else plants
    cells: list[FormCell] = []
    for df in design_forms:
        s = settings.model_copy(update={"material": df.material,
                                        "model": DesignModel(transport=df.transport, roll_equation=df.roll_equation)})
        try:
            ctrl = _already(designed, s, df, line) or design_controller(s, line)
        except DesignError as exc:
            nan = math.nan
            cells += [FormCell(settings.name, settings.method.value, df, pf, False, nan, nan, nan, nan,
                               f"design failed: {exc.problem}") for pf in plant_forms]
            continue
        for pf in plant_forms:
            plant = pf.on(line)
            rep = loop_report(ctrl, plant, pf.material, plant=plants.get(plant, pf.material))
            gm = rep.worst("gain_margin_db").margins.gain_margin_db
            pm = rep.worst("phase_margin_deg").margins.phase_margin_deg
            iae, status = math.nan, "unstable"
            if rep.stable:
                res = simulate(plant, ctrl, builtin_scenario("setpoint-step", plant, duration=duration),
                               material=pf.material)
                iae = float(sum(m["iae"] for m in res.metrics.values()))
                status = res.status
            cells.append(FormCell(settings.name, settings.method.value, df, pf, rep.stable, gm, pm,
                                  rep.disk_margin, iae, status))
    return cells
