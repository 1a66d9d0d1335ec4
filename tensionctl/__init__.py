"""tensionctl: control-design workbench for web-tension loops in roll-to-roll lines.

The pipeline, each stage usable alone::

    load_line(path) -> Line -> operating_point(line) -> OperatingPoint
                            -> NonlinearPlant(line)   (full nonlinear model, physical units)
                            -> scaled_parameters(line) (the paper's Section 3.1 parameters)
                            -> linearize(line)         (per-zone blocks, StateSpace, export)
    load_design(path) -> settings -> design_controller(settings, line) -> Controller
                                  -> write_gains / load_gains (YAML gain files)
    simulate(line, controller, scenario) -> SimulationResult (nonlinear closed loop)
    check_file(design_path) -> CheckReport (margins against the requirements, the CI check)
    make_report(design_path, out_dir)    (the main job)
"""

from ._version import __version__
from .design import design_controller, load_design, load_gains, write_gains
from .errors import LineError, LineFileError, OperatingPointError, ScalingError
from .line import Line, Roller, RollerKind, Span, Transport, Web, Zone, ZoneKind
from .linear import LinearModel, compare_forms, linearize
from .linefile import line_from_mapping, load_line
from .materials import Hookean, MaterialKind, NeoHookean, material_law
from .operating import OperatingPoint, operating_point
from .plant import NonlinearPlant
from .scaling import ScaledParameters, scaled_parameters
from .studies import CheckReport, check_file, make_report
from .verify import Scenario, SimulationResult, builtin_scenario, simulate, simulate_linear

__all__ = [
    "__version__",
    "Hookean",
    "Line",
    "LinearModel",
    "LineError",
    "LineFileError",
    "MaterialKind",
    "NeoHookean",
    "NonlinearPlant",
    "OperatingPoint",
    "OperatingPointError",
    "Roller",
    "RollerKind",
    "ScaledParameters",
    "ScalingError",
    "Span",
    "Transport",
    "Web",
    "Zone",
    "ZoneKind",
    "CheckReport",
    "Scenario",
    "SimulationResult",
    "builtin_scenario",
    "check_file",
    "compare_forms",
    "make_report",
    "simulate",
    "simulate_linear",
    "design_controller",
    "load_design",
    "load_gains",
    "write_gains",
    "line_from_mapping",
    "linearize",
    "load_line",
    "material_law",
    "operating_point",
    "scaled_parameters",
]
