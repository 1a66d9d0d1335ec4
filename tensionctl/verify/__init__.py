"""Verification layer: closed loop on the nonlinear plant, scenarios, results."""

from .scenarios import Ramp, Scenario, ScenarioKind, Step, builtin_scenario
from .result import Event, SimulationResult
from .simulate import Engine, simulate, simulate_linear

__all__ = ["Engine", "Event", "Ramp", "Scenario", "ScenarioKind", "SimulationResult", "Step", "builtin_scenario",
           "simulate", "simulate_linear"]
