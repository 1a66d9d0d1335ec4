"""Typed settings of each design method, mapped one-to-one from a design file's
``controllers`` list, and :func:`load_design` to read a whole design file.

Every key of a ``controllers`` entry is a field below, with its unit and default; unknown
keys, wrong types and out-of-range values are refused with the file, the field path and the
problem (:class:`~tensionctl.LineFileError`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Union

from pydantic import BaseModel, ValidationError

from ..errors import LineError, LineFileError, shorten
from ..line import Line
from ..linefile import line_from_mapping, read_yaml

from .settings_base import MAX_ITER_LIMIT, SAMPLE_TIME_RANGE, DesignModel, Method, _Settings, plain_schema_error
from .pi.settings import PILoop, PISettings
from .lqr.settings import LQRSettings, Structure
from .mpc.settings import DEFAULT_MPC_SOLVER, MPCSettings, MPCSolver
from .statespace.settings import (MAX_CONTROLLER_STATES, AntiWindup, Discretize, StateSpaceSettings, line_signals,
                                  statespace_shape_problem, statespace_signal_problem)

__all__ = [
    "PILoop",
    "DEFAULT_MPC_SOLVER",
    "line_signals",
    "Method",
    "Structure",
    "PISettings",
    "LQRSettings",
    "MPCSettings",
    "MPCSolver",
    "StateSpaceSettings",
    "Discretize",
    "AntiWindup",
    "ControllerSettings",
    "DesignModel",
    "Design",
    "load_design",
    "design_from_mapping",
    "controller_settings",
    "SAMPLE_TIME_RANGE",
    "MAX_ITER_LIMIT",
    "MAX_CONTROLLER_STATES",
    "statespace_shape_problem",
    "statespace_signal_problem",
]

ControllerSettings = Union[PISettings, LQRSettings, MPCSettings, StateSpaceSettings]
_BY_METHOD: dict[str, type[_Settings]] = {"pi": PISettings, "lqr": LQRSettings, "mpc": MPCSettings,
                                          "statespace": StateSpaceSettings}
_EXPECTED = ", ".join(f"{m!r}" for m in list(_BY_METHOD)[:-1]) + f" or {list(_BY_METHOD)[-1]!r}"


def controller_settings(entry: Any, path: str = "controllers[0]") -> ControllerSettings:
    """Typed settings from one ``controllers`` entry (a mapping with a ``method``)."""
    if not isinstance(entry, dict):
        what = "nothing" if entry is None else type(entry).__name__
        raise LineError(path, f"must be a mapping of keys to values (got {what})")
    method = entry.get("method")
    if method is None:
        raise LineError(f"{path}.method", f"required key is missing; expected {_EXPECTED}")
    cls = _BY_METHOD.get(method if isinstance(method, str) else "")
    if cls is None:
        raise LineError(f"{path}.method", f"got {shorten(method)}; expected {_EXPECTED}")
    if cls is MPCSettings and "sample_time" in entry and entry["sample_time"] is None:
        raise LineError(f"{path}.sample_time", "MPC is discrete: give a positive sample time in s")
    try:
        settings = cls.model_validate(entry)
    except ValidationError as exc:
        raise plain_schema_error(exc, cls, path) from None
    if isinstance(settings, StateSpaceSettings):
        problem = statespace_shape_problem(settings)
        if problem:
            raise LineError(f"{path}.{problem[0]}", problem[1])
    return settings



def section_from(raw: Any, root: type[BaseModel], path: str) -> Any:
    """A design-file section (a mapping; None: the defaults) validated as ``root``, errors at
    ``path`` in the loader's words."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise LineError(path, f"must be a mapping of keys to values (got {type(raw).__name__})")
    try:
        return root.model_validate(raw)
    except ValidationError as exc:
        raise plain_schema_error(exc, root, path) from None


@dataclass(frozen=True)
class Design:
    """A design file: the line and its controller settings (requirements and scenarios are
    kept as read, for the verification layer)."""

    line: Line
    controllers: tuple[ControllerSettings, ...]
    requirements: Any = None
    scenarios: Any = None
    source: str | None = None
    envelope: Any = None
    uncertainty: Any = None
    """The ``uncertainty`` section as read (``tensionctl sweep``; :mod:`tensionctl.verify.uncertainty`)."""

    def controller(self, name: str) -> ControllerSettings:
        for c in self.controllers:
            if c.name == name:
                return c
        names = ", ".join(c.name for c in self.controllers) or "none"
        raise KeyError(f"no controller {name!r} in the design; controllers: {names}")


def design_from_mapping(data: Any) -> Design:
    """A :class:`Design` from a mapping shaped like a design file."""
    line = line_from_mapping(data)
    raw = data.get("controllers") if isinstance(data, dict) and "line" in data else None
    if raw is None:
        raw = []
    if not isinstance(raw, list):
        raise LineError("controllers", f"must be a list (got {type(raw).__name__})")
    specs = tuple(controller_settings(e, f"controllers[{i}]") for i, e in enumerate(raw))
    seen: dict[str, int] = {}
    for i, c in enumerate(specs):
        if c.name in seen:
            raise LineError(f"controllers[{i}].name", f"duplicate controller name {c.name!r} (controllers[{seen[c.name]}])")
        seen[c.name] = i
        driven = {line.rollers[k].name for k in line.driven}
        for roller in c.torque_limits:
            if roller not in driven:
                raise LineError(
                    f"controllers[{i}].torque_limits.{roller}",
                    f"not a driven roller; driven rollers: {', '.join(sorted(driven))}",
                )
        if isinstance(c, PISettings):
            zones = {z.name for z in line.zones}
            for zone, loop in c.loops.items():
                if zone not in zones:
                    raise LineError(f"controllers[{i}].loops.{zone}", f"no such zone; zones: {', '.join(z.name for z in line.zones)}")
                given = [k for k in ("kp_speed", "ki_speed", "kp_tension", "ki_tension") if getattr(loop, k) is not None]
                pairs = ({"kp_speed", "ki_speed"}, {"kp_tension", "ki_tension"})
                for pair in pairs:
                    if len(pair & set(given)) == 1:
                        raise LineError(f"controllers[{i}].loops.{zone}", f"give both of {' and '.join(sorted(pair))} or neither")
        if isinstance(c, PISettings):
            tension_zones = {z.name for z in line.zones if line.zone_output(z) is not None}  # an outer loop
            for key in c.gain_scale:
                zone, gain = key.split(".")
                if zone not in zones:
                    raise LineError(f"controllers[{i}].gain_scale.{key}",
                                    f"no zone {zone!r}; zones: {', '.join(z.name for z in line.zones)}")
                if gain.endswith("_tension") and zone not in tension_zones:
                    raise LineError(f"controllers[{i}].gain_scale.{key}",
                                    f"zone {zone!r} has no tension loop (it is the master's speed loop)")
        if isinstance(c, StateSpaceSettings):
            problem = statespace_signal_problem(c, line)
            if problem:
                raise LineError(f"controllers[{i}].{problem[0]}", problem[1])
        if isinstance(c, MPCSettings):
            for band in ("tension_band", "speed_band"):
                if getattr(c, band)[0] >= getattr(c, band)[1]:
                    raise LineError(f"controllers[{i}].{band}", "lower fraction must be below the upper one")
    return Design(line, specs, data.get("requirements"), data.get("scenarios"), envelope=data.get("envelope"),
                  uncertainty=data.get("uncertainty"))


def load_design(path: str | os.PathLike[str]) -> Design:
    """Read a design file: the line and its ``controllers`` as typed settings.

    Raises
    ------
    LineFileError
        Naming the file, the field path and the problem.
    """
    file = os.fspath(path)
    data = read_yaml(file)
    try:
        design = design_from_mapping(data)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    return Design(design.line, design.controllers, design.requirements, design.scenarios, file, design.envelope,
                  design.uncertainty)
