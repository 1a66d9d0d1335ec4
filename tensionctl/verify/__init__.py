"""Verification layer: closed loop on the nonlinear plant, scenarios, results, and the
``requirements`` and ``envelope`` a check holds a controller to.

The studies built on it (the CI check, tuning, the form table, the strain sweep, the report) are
:mod:`tensionctl.studies`, above this layer and :mod:`tensionctl.analysis`; their old paths here
(``tensionctl.verify.check`` and so on) forward to it for one release."""

from .scenarios import Ramp, Scenario, ScenarioKind, Step, builtin_scenario
from .result import Event, SimulationResult
from .simulate import Engine, simulate, simulate_linear

__all__ = ["Engine", "Event", "Ramp", "Scenario", "ScenarioKind", "SimulationResult", "Step", "builtin_scenario",
           "simulate", "simulate_linear"]
