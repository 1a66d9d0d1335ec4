"""The ``uncertainty`` section of a design file: what a Monte Carlo sweep (``tensionctl sweep``,
:mod:`tensionctl.studies.montecarlo`) varies, and the seeded sample of lines it runs.

Not the strain sweep (:mod:`tensionctl.studies.sweep`, the report's κ̄ study), and not the
``envelope`` section (the corners or a small Latin hypercube that ``check`` holds every
requirement on): this section describes distributions, for thousands of closed-loop runs.

Each parameter takes a *spread*, exactly one of::

    relative: 0.2          # ± 20 % of the nominal (or the string "±20 %"; uniform), or the
                           # standard deviation as a fraction of it (distribution: normal)
    absolute: 1.0e8        # ± this, in the parameter's unit (uniform), or the sd (normal)
    range: [0.5, 3.0]      # uniform between these values, in the parameter's unit
    range: core-to-full    # a roll's radius: anywhere between its core and its full radius
    distribution: normal   # optional: uniform (default) or normal (truncated at ±3 sd)

Keys (all optional; SI units)::

    uncertainty:
      method: latin-hypercube  # or sobol (scrambled); both seeded by --seed
      web: {youngs_modulus: {relative: 0.2}, width: ..., thickness: ..., density: ...}
      speed: {range: [0.5, 3.0]}           # line speed, m/s (the speed reference follows it)
      wound_tension: {range: [0, 20]}      # N, the tension the unwind's web was wound at
      load_cell_noise: {range: [0, 0.5]}   # N, sd of the load cells' noise (added to the scenario's)
      friction: {relative: 0.5}            # every roller's bearing friction, each drawn on its own
      inertia: {relative: 0.2}             # every roller's constant inertia, each on its own
      torque_gain: {relative: 0.1}         # every drive's torque gain, each on its own
      span_length: {relative: 0.05}        # every span's length, each on its own
      load_cell_gain: {relative: 0.02}     # every load cell's gain (a zone's setpoint span), each on its own
      rollers:                             # one roller's own (replaces the every-roller spread)
        unwind: {radius: {range: core-to-full}, friction: {relative: 1.0}}
      spans:
        s1: {length: {absolute: 0.02}}
        s3: {load_cell_gain: {range: [0.97, 1.03]}}   # any span's cell (an LQR measures every span)

A load cell's gain (:attr:`tensionctl.line.Span.load_cell_gain`, unit 1: the cell reads
``g t``) is a calibration error: the controller is designed on the file's line as it is (its
designer does not know the error), and each point's simulator and linear margins see the
point's gain.  Its spread must stay inside the gain's plausible range [0.5, 2].

Left out on purpose: the core radius (a roll's geometry, not a parameter that drifts).

The sample is drawn in one piece for all its points from the seed (:func:`draw_sample`), so a
point's parameters depend on the seed, the section and its index only: never on how a sweep
splits its points into chunks or workers.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass, replace
from typing import Annotated, Any, Optional, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict

from ..design.settings import section_from
from ..errors import LineError
from ..line import RANGES, Line

__all__ = ["Distribution", "SamplingMethod", "Parameter", "UncertaintySettings", "uncertainty_from",
           "parameters", "draw_sample", "apply_point", "NORMAL_TRUNCATION", "MAX_SAMPLES"]

NORMAL_TRUNCATION = 3.0
"""A normal spread is truncated at this many standard deviations (a sample stays physical)."""

MAX_SAMPLES = 10_000_000
"""Most points one sweep may draw."""

_PERCENT = re.compile(r"^\s*(?:±|\+-|\+/-)?\s*([0-9]+(?:\.[0-9]*)?)\s*%\s*$")


class Distribution(str, enum.Enum):
    """How a spread is distributed between its bounds."""

    UNIFORM = "uniform"
    NORMAL = "normal"


class SamplingMethod(str, enum.Enum):
    """How the points are placed in the unit cube."""

    LATIN_HYPERCUBE = "latin-hypercube"
    SOBOL = "sobol"


_Pos = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
_Num = Annotated[float, Strict(), Field(allow_inf_nan=False)]


class Spread(BaseModel):
    """One parameter's spread: exactly one of ``relative``, ``absolute``, ``range``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    relative: Optional[Union[_Pos, str]] = None
    """± fraction of the nominal (uniform), or sd over the nominal (normal); ``"±20 %"`` too."""
    absolute: Optional[_Pos] = None
    """± in the parameter's unit (uniform), or the sd (normal)."""
    range: Optional[Union[tuple[_Num, _Num], str]] = None
    """``[low, high]`` in the parameter's unit, or ``core-to-full`` for a roll's radius."""
    distribution: Distribution = Distribution.UNIFORM


def _relative(v: float | str, path: str) -> float:
    """A relative spread as a fraction (``"±20 %"`` -> 0.2)."""
    if isinstance(v, str):
        m = _PERCENT.match(v)
        if not m:
            raise LineError(path, f"a relative spread is a fraction (0.2) or a percentage ('±20 %'), got {v!r}")
        v = float(m.group(1)) / 100.0
        if not v > 0:
            raise LineError(path, "a relative spread must be above 0 %")
    return float(v)


def _bounds(v: tuple[float, float] | str, path: str) -> tuple[float, float] | str:
    if isinstance(v, str):
        if v != "core-to-full":
            raise LineError(path, f"a range is [low, high] or core-to-full (a roll's radius), got {v!r}")
        return v
    if not v[0] < v[1]:
        raise LineError(path, f"the low end must be below the high end (got [{v[0]:g}, {v[1]:g}])")
    return v


class _WebSpreads(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    youngs_modulus: Optional[Spread] = None
    width: Optional[Spread] = None
    thickness: Optional[Spread] = None
    density: Optional[Spread] = None


class _RollerSpreads(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    friction: Optional[Spread] = None
    inertia: Optional[Spread] = None
    torque_gain: Optional[Spread] = None
    radius: Optional[Spread] = None


class _SpanSpreads(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    length: Optional[Spread] = None
    load_cell_gain: Optional[Spread] = None


class UncertaintySettings(BaseModel):
    """The ``uncertainty`` section of a design file (see the module's docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    method: SamplingMethod = SamplingMethod.LATIN_HYPERCUBE
    web: _WebSpreads = _WebSpreads()
    speed: Optional[Spread] = None
    wound_tension: Optional[Spread] = None
    load_cell_noise: Optional[Spread] = None
    friction: Optional[Spread] = None
    inertia: Optional[Spread] = None
    torque_gain: Optional[Spread] = None
    span_length: Optional[Spread] = None
    load_cell_gain: Optional[Spread] = None
    rollers: dict[str, _RollerSpreads] = {}
    spans: dict[str, _SpanSpreads] = {}


@dataclass(frozen=True)
class Parameter:
    """One varied parameter of the sweep.

    Attributes
    ----------
    name : str
        Its column in the results: ``web.youngs_modulus``, ``speed``, ``wound_tension``,
        ``load_cell_noise``, ``rollers.<name>.<field>``, ``spans.<name>.length``,
        ``spans.<name>.load_cell_gain``.
    nominal : float
        The design file's value, in the parameter's unit.
    distribution : Distribution
    low, high : float
        Bounds (uniform: its range; normal: ``mean ± 3 sd``, where it is truncated).
    sd : float
        Standard deviation of a normal spread (nan for uniform).
    unit : str
    """

    name: str
    nominal: float
    distribution: Distribution
    low: float
    high: float
    sd: float
    unit: str

    def quantile(self, u: np.ndarray) -> np.ndarray:
        """The parameter's values at the unit-interval points ``u`` (inverse CDF)."""
        u = np.asarray(u, float)
        if self.distribution is Distribution.UNIFORM:
            return self.low + u * (self.high - self.low)
        from scipy.stats import truncnorm

        a = NORMAL_TRUNCATION
        return truncnorm.ppf(u, -a, a, loc=self.nominal, scale=self.sd)


_UNITS = {"youngs_modulus": "Pa", "width": "m", "thickness": "m", "density": "kg/m3", "speed": "m/s",
          "wound_tension": "N", "load_cell_noise": "N", "friction": "N m s", "inertia": "kg m2", "torque_gain": "N m",
          "radius": "m", "length": "m", "load_cell_gain": "1"}

_POSITIVE = {"youngs_modulus", "width", "thickness", "density", "speed", "inertia", "torque_gain", "radius", "length",
             "load_cell_gain"}


def _parameter(name: str, key: str, nominal: float, spread: Spread, path: str,
               bounds: tuple[float, float] | None = None) -> Parameter:
    given = [k for k in ("relative", "absolute", "range") if getattr(spread, k) is not None]
    if len(given) != 1:
        raise LineError(path, "give exactly one of relative, absolute or range"
                        + (f" (got {', '.join(given)})" if given else ""))
    normal = spread.distribution is Distribution.NORMAL
    if spread.range is not None:
        rng = _bounds(spread.range, f"{path}.range")
        if normal:
            raise LineError(f"{path}.distribution", "a range is uniform: give relative or absolute for a normal spread")
        if rng == "core-to-full":
            if bounds is None:
                raise LineError(f"{path}.range", "core-to-full is a roll's radius only")
            low, high = bounds
        else:
            low, high = rng
        sd = math.nan
    else:
        if spread.relative is not None:
            if nominal == 0:
                raise LineError(f"{path}.relative", "the nominal value is 0: give absolute or range instead")
            half = abs(nominal) * _relative(spread.relative, f"{path}.relative")
        else:
            half = float(spread.absolute)
        sd = half if normal else math.nan
        reach = NORMAL_TRUNCATION * half if normal else half
        low, high = nominal - reach, nominal + reach
    strict = key in _POSITIVE  # else a quantity that may be 0 (friction, wound tension, noise) but not below
    if (low <= 0.0) if strict else (low < 0.0):
        what = "above 0" if strict else "at least 0"
        unit = _UNITS.get(key, "")
        raise LineError(path, f"reaches {low:.6g} {'' if unit == '1' else unit}".rstrip() + f"; {key} must stay {what}"
                        + (" (a normal spread is truncated at ±3 sd)" if normal else ""))
    if key == "load_cell_gain" and not (RANGES[key].low <= low and high <= RANGES[key].high):
        raise LineError(path, f"[{low:.6g}, {high:.6g}] leaves a load cell's plausible gain [{RANGES[key].low:g}, "
                        f"{RANGES[key].high:g}]" + (" (a normal spread is truncated at ±3 sd)" if normal else ""))
    if bounds is not None and (low < bounds[0] * (1 - 1e-12) or high > bounds[1] * (1 + 1e-12)):
        raise LineError(path, f"[{low:.6g}, {high:.6g}] m leaves the roll's [core {bounds[0]:.6g}, full "
                        f"{bounds[1]:.6g}] m")
    return Parameter(name, float(nominal), spread.distribution, float(low), float(high), float(sd),
                     _UNITS.get(key, ""))


def uncertainty_from(raw: Any, line: Line, nominal_noise: float = 0.0) -> UncertaintySettings:
    """Typed ``uncertainty`` settings, checked against ``line`` (every parameter it names
    exists, every spread stays physical).

    Raises
    ------
    LineError
        With the field path (``uncertainty....``) and the problem.
    """
    settings = section_from(raw, UncertaintySettings, "uncertainty")
    parameters(settings, line, nominal_noise)  # every check is in building the parameters
    return settings


def parameters(settings: UncertaintySettings, line: Line, nominal_noise: float = 0.0) -> tuple[Parameter, ...]:
    """The varied parameters, in a fixed order (web, speed, wound tension, noise, rollers in
    line order, spans in line order, each span's length then its load cell's gain): the columns
    of the sample.

    ``nominal_noise`` is the scenario's load-cell noise sd (N), the nominal of ``load_cell_noise``.
    """
    out: list[Parameter] = []
    for key in ("youngs_modulus", "width", "thickness", "density"):
        sp = getattr(settings.web, key)
        if sp is not None:
            out.append(_parameter(f"web.{key}", key, getattr(line.web, key), sp, f"uncertainty.web.{key}"))
    for key, nominal in (("speed", line.speed), ("wound_tension", line.wound_tension),
                         ("load_cell_noise", nominal_noise)):
        sp = getattr(settings, key)
        if sp is not None:
            out.append(_parameter(key, key, nominal, sp, f"uncertainty.{key}"))
    names = [r.name for r in line.rollers]
    for name in settings.rollers:
        if name not in names:
            raise LineError(f"uncertainty.rollers.{name}", f"no such roller; rollers: {', '.join(names)}")
    for r in line.rollers:
        own = settings.rollers.get(r.name, _RollerSpreads())
        for key in ("friction", "inertia", "torque_gain", "radius"):
            sp = getattr(own, key)
            path = f"uncertainty.rollers.{r.name}.{key}"
            if sp is None and key != "radius":
                sp, path = getattr(settings, key), f"uncertainty.{key}"
                if sp is not None and key == "torque_gain" and not r.is_driven:
                    continue  # the every-roller spread skips rollers without a motor
            if sp is None:
                continue
            if key == "torque_gain" and not r.is_driven:
                raise LineError(path, f"{r.name!r} is {r.kind.value}: it has no motor and no torque gain")
            if key == "radius" and not r.is_roll:
                raise LineError(path, f"{r.name!r} is {r.kind.value}: only the unwind and rewind rolls' radii vary")
            nominal = 1.0 if key == "torque_gain" and r.torque_gain is None else getattr(r, key)
            bounds = (r.core_radius, r.full_radius) if key == "radius" else None
            out.append(_parameter(f"rollers.{r.name}.{key}", key, nominal, sp, path, bounds))
    spans = [s.name for s in line.spans]
    for name in settings.spans:
        if name not in spans:
            raise LineError(f"uncertainty.spans.{name}", f"no such span; spans: {', '.join(spans)}")
    cells = {z.setpoint_span for z in line.zones if z.setpoint_span is not None}
    for j, s in enumerate(line.spans):
        own = settings.spans.get(s.name, _SpanSpreads())
        sp, path = (own.length, f"uncertainty.spans.{s.name}.length") if own.length is not None else \
            (settings.span_length, "uncertainty.span_length")
        if sp is not None:
            out.append(_parameter(f"spans.{s.name}.length", "length", s.length, sp, path))
        # the every-cell spread: the spans that carry a zone's load cell; a span's own, any span
        sp, path = (own.load_cell_gain, f"uncertainty.spans.{s.name}.load_cell_gain") \
            if own.load_cell_gain is not None else \
            ((settings.load_cell_gain, "uncertainty.load_cell_gain") if j in cells else (None, ""))
        if sp is not None:
            out.append(_parameter(f"spans.{s.name}.load_cell_gain", "load_cell_gain", s.load_cell_gain, sp, path))
    return tuple(out)


def draw_sample(params: tuple[Parameter, ...], n: int, seed: int,
                method: SamplingMethod = SamplingMethod.LATIN_HYPERCUBE) -> np.ndarray:
    """``n`` points (rows) of the parameters (columns), seeded: a Latin hypercube (each
    parameter's range cut into ``n`` strata, one point in each) or a scrambled Sobol sequence,
    mapped through each parameter's inverse CDF.

    The whole sample comes from ``seed`` at once, so point ``i`` is the same whatever part of the
    sample a worker runs.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_SAMPLES:
        raise ValueError(f"samples must be a whole number from 1 to {MAX_SAMPLES} (got {n!r})")
    if not params:
        return np.zeros((n, 0))
    from scipy.stats import qmc

    d = len(params)
    if SamplingMethod(method) is SamplingMethod.SOBOL:
        unit = qmc.Sobol(d, scramble=True, seed=seed).random(n)
    else:
        unit = qmc.LatinHypercube(d, seed=seed).random(n)
    return np.column_stack([p.quantile(unit[:, k]) for k, p in enumerate(params)])


def apply_point(line: Line, params: tuple[Parameter, ...], values: np.ndarray) -> tuple[Line, float | None]:
    """The line at one point of the sample (frozen dataclasses replaced, the line re-validated),
    and the point's load-cell noise sd (N; None when the sweep does not vary it).

    Raises
    ------
    LineError
        When the line at this point is not a valid line (for example a plausibility range of
        :data:`tensionctl.line.RANGES`).
    """
    web, top, noise = {}, {}, None
    rollers = {r.name: {} for r in line.rollers}
    spans = {s.name: {} for s in line.spans}
    for p, v in zip(params, values):
        v = float(v)
        parts = p.name.split(".")
        if parts[0] == "web":
            web[parts[1]] = v
        elif parts[0] == "rollers":
            rollers[parts[1]][parts[2]] = v
        elif parts[0] == "spans":
            spans[parts[1]][parts[2]] = v
        elif parts[0] == "load_cell_noise":
            noise = v
        else:
            top[parts[0]] = v
    new_web = replace(line.web, **web) if web else line.web
    new_rollers = tuple(replace(r, **rollers[r.name]) if rollers[r.name] else r for r in line.rollers)
    new_spans = tuple(replace(s, **spans[s.name]) if spans[s.name] else s for s in line.spans)
    return line.replace(web=new_web, rollers=new_rollers, spans=new_spans, **top), noise
