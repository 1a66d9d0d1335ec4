"""Lines built in code (so tests do not depend on designs/) and test helpers."""

from __future__ import annotations

import copy
import inspect
from typing import Any

import numpy as np
from click.testing import CliRunner
from tensionctl import Line, line_from_mapping

FILM: dict[str, Any] = {
    "name": "film-4roll",
    "web": {"material": "neo-hookean", "youngs_modulus": 4.0e9, "width": 0.3, "thickness": 5.0e-5, "density": 1390},
    "speed": 1.0,
    "transport": "kinematic",  # the paper's model (the default is mass-balance)
    "master": "lead",
    "rollers": [
        {"name": "unwind", "kind": "unwind", "core_radius": 0.04, "radius": 0.065, "inertia": 8.5e-3, "friction": 1.0e-3},
        {"name": "idler1", "kind": "idle", "radius": 0.025, "inertia": 1.1e-3, "friction": 2.0e-4},
        {"name": "lead", "kind": "driven", "radius": 0.025, "inertia": 1.1e-3, "friction": 5.0e-4},
        {"name": "rewind", "kind": "rewind", "core_radius": 0.02, "radius": 0.026, "inertia": 1.1e-3, "friction": 1.0e-3},
    ],
    "spans": [
        {"name": "s1", "length": 0.75, "tension": 14.0},
        {"name": "s2", "length": 1.2},
        {"name": "s3", "length": 1.25, "tension": 14.0},
    ],
}

# All rollers driven (the seed's z0 = [t1, v0], z1 = [v1], zi = [ti, vi], zn = [tn, vn]),
# soft web at large strain.
NONWOVEN: dict[str, Any] = {
    "name": "nonwoven-5roll",
    "web": {"material": "neo-hookean", "youngs_modulus": 1.5e6, "width": 0.5, "thickness": 4.0e-4, "density": 150},
    "speed": 0.8,
    "transport": "kinematic",  # the paper's model (the default is mass-balance)
    "rollers": [
        {"name": "unwind", "kind": "unwind", "core_radius": 0.05, "radius": 0.2, "inertia": 2.0e-2, "friction": 2.0e-3,
         "torque_gain": 1.5},
        {"name": "master", "kind": "driven", "radius": 0.05, "inertia": 3.0e-3, "friction": 1.0e-3},
        {"name": "pull1", "kind": "driven", "radius": 0.05, "inertia": 3.0e-3, "friction": 1.0e-3, "torque_gain": 2.0},
        {"name": "pull2", "kind": "driven", "radius": 0.06, "inertia": 4.0e-3, "friction": 1.2e-3},
        {"name": "rewind", "kind": "rewind", "core_radius": 0.05, "radius": 0.08, "inertia": 1.5e-2, "friction": 2.0e-3},
    ],
    "spans": [
        {"name": "a", "length": 1.0, "tension": 40.0},
        {"name": "b", "length": 1.5, "tension": 90.0},
        {"name": "c", "length": 0.8, "tension": 120.0},
        {"name": "d", "length": 1.2, "tension": 60.0},
    ],
}


# A stiff aluminium foil (EA = 8.3e5 N) at 3 m/s, five spans with the master second and two
# process rollers: numbers chosen for a line unlike the shipped ones, where the couplings through
# the web are strong (the recipe designs keep 9-24 deg at their worst actuator).
FOIL: dict[str, Any] = {
    "name": "alu-foil-5span",
    "web": {"material": "neo-hookean", "youngs_modulus": 69e9, "width": 0.6, "thickness": 20e-6, "density": 2700},
    "speed": 3.0,
    "master": "pull",
    "transport": "mass-balance",
    "rollers": [
        {"name": "unwind", "kind": "unwind", "core_radius": 0.0762, "radius": 0.3, "inertia": 0.05, "friction": 5e-3},
        {"name": "pull", "kind": "driven", "radius": 0.08, "inertia": 0.02, "friction": 2e-3},
        {"name": "idler", "kind": "idle", "radius": 0.05, "inertia": 2e-3, "friction": 2e-4},
        {"name": "proc1", "kind": "driven", "radius": 0.08, "inertia": 0.02, "friction": 2e-3},
        {"name": "proc2", "kind": "driven", "radius": 0.08, "inertia": 0.02, "friction": 2e-3},
        {"name": "rewind", "kind": "rewind", "core_radius": 0.0762, "radius": 0.1, "inertia": 0.05, "friction": 5e-3},
    ],
    "spans": [
        {"name": "s1", "length": 1.5, "tension": 120.0},
        {"name": "s2", "length": 1.0},
        {"name": "s3", "length": 1.2, "tension": 150.0},
        {"name": "s4", "length": 1.0, "tension": 150.0},
        {"name": "s5", "length": 2.0, "tension": 100.0},
    ],
}


def build(base: dict[str, Any], **changes: Any) -> Line:
    """A line from ``base`` with top-level keys changed."""
    data = copy.deepcopy(base)
    data.update(changes)
    return line_from_mapping({"line": data})


def numeric_jacobian(f, x: np.ndarray, rel: float = 1e-6) -> np.ndarray:
    """Central finite differences of ``f`` at ``x`` (step relative to each coordinate)."""
    x = np.asarray(x, float)
    cols = []
    for j in range(x.size):
        h = rel * max(abs(x[j]), 1e-2)
        e = np.zeros_like(x)
        e[j] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def cli_runner() -> CliRunner:
    """A CLI runner that keeps stderr apart (click < 8.2 needs mix_stderr=False; 8.2+ always does)."""
    if "mix_stderr" in inspect.signature(CliRunner.__init__).parameters:
        return CliRunner(mix_stderr=False)
    return CliRunner()


def stderr_of(result) -> str:
    """The standard error of a CLI result (click < 8.2 mixes it into the output)."""
    try:
        return result.stderr
    except ValueError:
        return result.output


def stdout_of(result) -> str:
    """The standard output of a CLI result."""
    return result.stdout if hasattr(result, "stdout") else result.output
