"""The generic linear state-space method: its settings and controller (any python-control
system in the project's signal convention)."""

from .controller import StateSpaceController, design_statespace, discretize, settings_from_system
from .settings import AntiWindup, Discretize, StateSpaceSettings

__all__ = ["AntiWindup", "Discretize", "StateSpaceController", "StateSpaceSettings", "design_statespace", "discretize", "settings_from_system"]
