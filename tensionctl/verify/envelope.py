"""The operating envelope a design is held to: roll radii over a whole roll, line speeds and
parameter uncertainty (the design file's ``envelope`` section).

``envelope`` keys (all optional)::

    envelope:
      radii: 5                 # points over a roll: the unwind from full to empty, the rewind
                               # filling by conserved wound area (1: the file's radii only)
      speeds: [1.0]            # line speeds as fractions of `speed`
      uncertainty:             # +- fractions of the nominal value
        youngs_modulus: 0.2    # web modulus
        friction: 0.5          # every roller's bearing friction
        inertia: 0.2           # every roller's constant inertia (cores, shafts, motors)
        span_length: 0.05      # every span's length
        torque_gain: 0.1       # every drive's torque per unit input
      samples: null            # null: every corner of the uncertainty box; N: a seeded Latin
      seed: 0                  #   hypercube of N points in it

The plant forms (material law, span model, roll equation) are ``requirements``' own
(``laws``/``transports``/``roll_equations`` or ``models``): every envelope point is checked on
every form.  The points are the product radii × speeds × parameter points; the first is the
line as written (current radii, nominal speed and parameters).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Annotated, Any, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict

from ..design.settings import section_from
from ..errors import LineError
from ..line import Line

__all__ = ["EnvelopeSettings", "EnvelopePoint", "envelope_from", "envelope_points", "roll_radii", "MAX_POINTS",
           "UNCERTAIN"]

MAX_POINTS = 2000
"""Most envelope points one check evaluates (each is a closed-loop analysis per plant form)."""

UNCERTAIN = ("youngs_modulus", "friction", "inertia", "span_length", "torque_gain")
"""Parameters an envelope may vary, in the order of a point's factors."""

Spread = Annotated[float, Strict(), Field(ge=0, lt=1)]


class Uncertainty(BaseModel):
    """± fractions of the nominal parameters (0: held at nominal)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    youngs_modulus: Spread = 0.0
    friction: Spread = 0.0
    inertia: Spread = 0.0
    span_length: Spread = 0.0
    torque_gain: Spread = 0.0


class EnvelopeSettings(BaseModel):
    """The ``envelope`` section of a design file."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    radii: Annotated[int, Strict(), Field(ge=1, le=50)] = 5
    """Points over a roll (1: the file's radii only)."""
    speeds: Annotated[tuple[Annotated[float, Strict(), Field(gt=0, le=2)], ...], Field(min_length=1)] = (1.0,)
    """Line speeds as fractions of the line's ``speed`` (up to 2)."""
    uncertainty: Uncertainty = Uncertainty()
    samples: Optional[Annotated[int, Strict(), Field(ge=1, le=MAX_POINTS)]] = None
    """None: every corner of the uncertainty box (2^k for k uncertain parameters); N: a seeded
    Latin-hypercube sample of N points in it."""
    seed: Annotated[int, Strict(), Field(ge=0)] = 0


@dataclass(frozen=True)
class EnvelopePoint:
    """One point of the envelope.

    Attributes
    ----------
    line : Line
        The line at this point (radii, speed and parameters set).
    radii : tuple of float
        (unwind, rewind) roll radii, m.
    speed : float
        Line speed as a fraction of the nominal.
    factors : dict
        Multiplier of each uncertain parameter (only those that vary).
    """

    line: Line
    radii: tuple[float, float]
    speed: float
    factors: dict[str, float]

    @property
    def label(self) -> str:
        """``R 0.07/0.045 m, speed x1, youngs_modulus +20 %``."""
        parts = [f"R {self.radii[0]:.4g}/{self.radii[1]:.4g} m"]
        if self.speed != 1.0:
            parts.append(f"speed x{self.speed:g}")
        parts += [f"{k} {100 * (f - 1):+.3g} %" for k, f in self.factors.items() if f != 1.0]
        return ", ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        return {"radius_unwind_m": self.radii[0], "radius_rewind_m": self.radii[1], "speed_fraction": self.speed,
                "factors": dict(self.factors)}


def envelope_from(raw: Any) -> EnvelopeSettings:
    """Typed envelope settings from a design file's ``envelope`` section (None: defaults)."""
    env = section_from(raw, EnvelopeSettings, "envelope")
    if len(set(env.speeds)) != len(env.speeds):
        raise LineError("envelope.speeds", "a speed is listed twice")
    varied = [k for k in UNCERTAIN if getattr(env.uncertainty, k) > 0]
    if env.samples is not None and not varied:
        raise LineError("envelope.samples", "there is no uncertainty to sample: give envelope.uncertainty")
    n = env.radii * len(env.speeds) * (env.samples or 2 ** len(varied))
    if n > MAX_POINTS:
        raise LineError("envelope", f"{n} envelope points (radii x speeds x parameter points) is more than "
                        f"{MAX_POINTS}: use fewer radii or speeds, or `samples` instead of the corners")
    return env


def roll_radii(line: Line, points: int) -> list[tuple[float, float]]:
    """``points`` (unwind, rewind) radius pairs over a roll: the unwind from as full to as empty
    as the web on both rolls allows, the rewind holding the rest (conserved wound area,
    ``R_u² - r_u² + R_r² - r_r²`` constant); the file's radii alone if ``points`` is 1."""
    u, r = line.unwind, line.rewind
    if points <= 1:
        return [(u.radius, r.radius)]
    area = u.radius**2 - u.core_radius**2 + r.radius**2 - r.core_radius**2  # / pi
    top = min(u.full_radius**2 - u.core_radius**2, area)  # unwind wound area when fullest
    bottom = max(0.0, area - (r.full_radius**2 - r.core_radius**2))  # ... when emptiest
    out = []
    for a in np.linspace(top, bottom, points):
        Ru = math.sqrt(u.core_radius**2 + a)
        Rr = math.sqrt(r.core_radius**2 + area - a)
        out.append((min(max(Ru, u.core_radius), u.full_radius), min(max(Rr, r.core_radius), r.full_radius)))
    return out


def _parameter_points(env: EnvelopeSettings) -> list[dict[str, float]]:
    varied = [k for k in UNCERTAIN if getattr(env.uncertainty, k) > 0]
    if not varied:
        return [{}]
    spread = np.array([getattr(env.uncertainty, k) for k in varied])
    if env.samples is None:
        unit = np.array(list(itertools.product((-1.0, 1.0), repeat=len(varied))))
    else:  # Latin hypercube on [-1, 1]^k: one sample per stratum of each parameter
        rng = np.random.default_rng(env.seed)
        n = env.samples
        strata = np.stack([rng.permutation(n) for _ in varied], axis=1)
        unit = 2.0 * (strata + rng.random((n, len(varied)))) / n - 1.0
    return [dict(zip(varied, map(float, 1.0 + u * spread))) for u in unit]


def _perturbed(line: Line, factors: dict[str, float]) -> Line:
    if not factors:
        return line
    f = {k: factors.get(k, 1.0) for k in UNCERTAIN}
    web = replace(line.web, youngs_modulus=line.web.youngs_modulus * f["youngs_modulus"])
    rollers = tuple(replace(r, friction=r.friction * f["friction"], inertia=r.inertia * f["inertia"],
                            torque_gain=None if r.torque_gain is None or not r.is_driven else r.torque_gain * f["torque_gain"])
                    for r in line.rollers)
    spans = tuple(replace(s, length=s.length * f["span_length"]) for s in line.spans)
    return line.replace(web=web, rollers=rollers, spans=spans)


def envelope_points(line: Line, env: EnvelopeSettings) -> list[EnvelopePoint]:
    """Every point of the envelope (radii × speeds × parameter points), the line as written first."""
    nominal_radii = (line.unwind.radius, line.rewind.radius)
    radii = roll_radii(line, env.radii)
    if env.radii > 1:
        radii = [nominal_radii] + [p for p in radii if not np.allclose(p, nominal_radii, rtol=1e-12, atol=0)]
    params = _parameter_points(env)
    if env.samples is None and params != [{}]:
        params = [{}] + params  # the nominal parameters too, not only the corners
    speeds = sorted(env.speeds, key=lambda s: s != 1.0)
    out = []
    names = (line.unwind.name, line.rewind.name)
    for (Ru, Rr), s, factors in itertools.product(radii, speeds, params):
        ln = line.with_radii({names[0]: Ru, names[1]: Rr}) if (Ru, Rr) != nominal_radii else line
        ln = _perturbed(ln, factors)
        if s != 1.0:
            ln = ln.replace(speed=line.speed * s)
        out.append(EnvelopePoint(ln, (Ru, Rr), s, factors))
    return out
