"""Design layer: PI, LQR and MPC controllers tuned on the linear models, generic linear
state-space controllers given by their matrices, and gain files.

``design_controller(settings, line)`` dispatches on the settings' method through the method
registry (:mod:`.registry`: settings, controller class, design function, compiled step, export); ``write_gains`` and
``load_gains`` write and rebuild versioned YAML gain files (``gain_file_controllers`` lists the
controllers one holds).
"""

from .base import Controller, DesignError, StepInfo
from .gains import GainFileError, design_controller, fingerprint, gain_file_controllers, load_gains, write_gains
from .lqr import LQRController, design_lqr, interconnected_check
from .mpc import MPCController, cvxpy_problem, design_mpc
from .pi import PIController, design_pi
from .registry import METHODS, MethodEntry, method_entry
from .statespace import StateSpaceController, design_statespace
from .settings import (
    Design,
    LQRSettings,
    Method,
    MPCSettings,
    PISettings,
    StateSpaceSettings,
    Structure,
    controller_settings,
    design_from_mapping,
    load_design,
)

__all__ = [
    "Controller",
    "Design",
    "DesignError",
    "GainFileError",
    "LQRController",
    "METHODS",
    "MethodEntry",
    "LQRSettings",
    "MPCController",
    "MPCSettings",
    "Method",
    "PIController",
    "PISettings",
    "StateSpaceController",
    "StateSpaceSettings",
    "StepInfo",
    "Structure",
    "controller_settings",
    "cvxpy_problem",
    "design_controller",
    "design_from_mapping",
    "design_lqr",
    "design_mpc",
    "design_pi",
    "design_statespace",
    "fingerprint",
    "gain_file_controllers",
    "interconnected_check",
    "load_design",
    "load_gains",
    "method_entry",
    "write_gains",
]
