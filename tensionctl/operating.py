"""Steady operating point of a line: speeds, tensions, stretches and input torques.

Kinematic transport (paper Eq. 12): in steady state every roller runs at the line speed.
Mass-balance transport: the unstretched web flow ``q = v_i / λ_i`` is the same in every span
(and equals ``v_0 / λ_w`` on the unwind, ``λ_w`` the stretch of the wound-in tension), so a
roller runs at ``v_i = q λ`` of the span arriving on it; ``q`` is fixed by the master's speed.
In both cases the tension of each zone is its setpoint, carried across idle rollers by the
steady roller equation ``t_k = t_{k-1} + b_fk v_k / R_k²``, and the driven-roller torques
are those that hold every roller speed steady.

The operating point is computed once per (line, law, span model) and shared: a design, the linear
models it builds and the plants around them all ask for the same few points (a PI design over 11
schedule radii asked 25 times for 11 distinct points).  :func:`operating_point` keeps the last
:data:`CACHE_SIZE` in a bounded cache keyed on the line (frozen, hashed and compared by value) and
the resolved law and span model; what it hands out is immutable (a frozen dataclass of read-only
mappings of floats), so a caller cannot change the point another caller receives.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np
from scipy.optimize import brentq

from ._physics import LineArrays
from .errors import OperatingPointError
from .line import Line, Transport, carriage_positions, steady_tensions
from .materials import MaterialKind

__all__ = ["OperatingPoint", "operating_point", "CACHE_SIZE"]

CACHE_SIZE = 512
"""Operating points :func:`operating_point` keeps, the least recently used dropped first: a design
over its schedule radii and a check over a few dozen envelope points and plant forms fit (the
4-controller film line's check asks for 40 distinct points); a larger envelope recomputes some."""


@dataclass(frozen=True)
class OperatingPoint:
    """Steady state of a line (roll radii frozen at their current values).

    Attributes
    ----------
    line : Line
    material : MaterialKind
        Law used to relate tension and stretch.
    transport : Transport
        Span model used for the steady speeds.
    speed : mapping roller name -> float
        Steady surface speeds, m/s.
    tension : mapping span name -> float
        Steady span tensions, N.
    stretch : mapping span name -> float
        Steady stretches λ (dimensionless).
    torque : mapping driven-roller name -> float
        Steady motor inputs u (torque = torque_gain × u; N m for a unit gain).  Negative on
        the unwind: it brakes.
    radius : mapping roll name -> float
        Roll radii of this operating point, m.
    inertia : mapping roller name -> float
        Inertia at those radii, kg m².
    flow : float or None
        Unstretched web flow ``v / λ``, m/s, the same in every span (mass-balance transport);
        None for kinematic transport, which does not conserve web mass span to span.
    position : mapping carriage name -> float
        Steady carriage positions, m (empty without carriages): the position setpoint, or the
        rest position of a spring-loaded carriage (:func:`~tensionctl.line.carriage_positions`).
    """

    line: Line
    material: MaterialKind
    transport: Transport
    speed: Mapping[str, float]
    tension: Mapping[str, float]
    stretch: Mapping[str, float]
    torque: Mapping[str, float]
    radius: Mapping[str, float]
    inertia: Mapping[str, float]
    flow: float | None
    position: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def strain(self) -> Mapping[str, float]:
        """Steady strains λ - 1 per span."""
        return MappingProxyType({k: v - 1.0 for k, v in self.stretch.items()})

    def as_dict(self) -> dict[str, object]:
        """Plain-data form (for JSON)."""
        return {
            "material": self.material.value,
            "transport": self.transport.value,
            "speed": dict(self.speed),
            "tension": dict(self.tension),
            "stretch": dict(self.stretch),
            "torque": dict(self.torque),
            "radius": dict(self.radius),
            "inertia": dict(self.inertia),
            "flow": self.flow,
            **({"position": dict(self.position)} if self.position else {}),
        }


def _frozen(names: list[str], values: np.ndarray) -> Mapping[str, float]:
    return MappingProxyType({n: float(v) for n, v in zip(names, values)})


def operating_point(
    line: Line,
    material: MaterialKind | str | None = None,
    transport: Transport | str | None = None,
) -> OperatingPoint:
    """Find the steady operating point of ``line``.

    Parameters
    ----------
    line : Line
    material : MaterialKind or str, optional
        Tension-stretch law; default the line's (``line.web.material``).
    transport : Transport or str, optional
        Span model; default the line's (``line.transport``).

    Returns
    -------
    OperatingPoint

    Raises
    ------
    OperatingPointError
        If some span would be slack or the flow iteration does not settle.
    """
    law = line.web.law(material)
    transport = line.transport if transport is None else Transport(transport)
    return _cached(line, law.kind, transport)


@functools.lru_cache(maxsize=CACHE_SIZE)
def _cached(line: Line, material: MaterialKind, transport: Transport) -> OperatingPoint:
    """:func:`_compute`, once per (line, law, span model); an :class:`OperatingPointError` is not
    kept (it is raised again on the next call)."""
    return _compute(line, material, transport)


def _compute(line: Line, material: MaterialKind, transport: Transport) -> OperatingPoint:
    """The operating point of ``line`` on the law ``material`` with the span model ``transport``
    (both resolved), computed (:func:`operating_point` without its cache)."""
    law = line.web.law(material)
    n = line.n_rollers
    m = line.master_index

    flow: float | None = None
    if transport is Transport.KINEMATIC:
        t = steady_tensions(line, lambda k, t_up: line.speed)
    else:
        lam_w = float(law.stretch(line.wound_tension))

        def tensions_at(q: float) -> np.ndarray:
            return steady_tensions(line, lambda k, t_up: q * law.stretch(max(t_up, 0.0)))

        def lam_master(q: float) -> float:  # stretch of the web arriving on the master at flow q
            t_q = tensions_at(q)
            if not np.all(t_q > 0):
                j = int(np.argmax(~(t_q > 0)))
                raise OperatingPointError(
                    f"line {line.name!r}: no mass-balance operating point: span {line.spans[j].name!r} "
                    "would go slack (idler drag too large for the setpoints)"
                )
            return lam_w if m == 0 else float(law.stretch(t_q[m - 1]))

        # fixed point q <- v_ref / λ_master(q): contracts by ~ b_f/(R² EA), a few steps
        q = line.speed / lam_w
        for _ in range(30):
            q_new = line.speed / lam_master(q)
            settled = abs(q_new - q) <= 4e-16 * q_new
            q = q_new
            if settled:
                break
        else:  # extreme idler drag: fall back to a bracketed root (q λ_m - v_ref grows with q)
            q = brentq(lambda f: f * lam_master(f) - line.speed, 1e-9 * line.speed, line.speed, xtol=1e-16 * line.speed)
        t = tensions_at(q)
        flow = float(q)
    if not np.all(t > 0):
        j = int(np.argmax(~(t > 0)))
        raise OperatingPointError(
            f"line {line.name!r}: steady tension in span {line.spans[j].name!r} would be {t[j]:.4g} N <= 0 (slack web)"
        )
    lam = np.asarray(law.stretch(t), float)
    if flow is None:
        v = np.full(n, line.speed)
    else:
        v = flow * np.concatenate(([lam_w], lam))

    arr = LineArrays.from_line(line)
    R = arr.radius
    J = arr.inertias(R)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(arr.gain > 0, -arr.load(v, t, R, J) / (R * arr.gain), 0.0)
    names = [r.name for r in line.rollers]
    driven = list(line.driven)
    return OperatingPoint(
        line=line,
        material=law.kind,
        transport=transport,
        speed=_frozen(names, v),
        tension=_frozen([s.name for s in line.spans], t),
        stretch=_frozen([s.name for s in line.spans], lam),
        torque=_frozen([names[i] for i in driven], u[driven]),
        radius=_frozen([names[0], names[-1]], R[[0, -1]]),
        inertia=_frozen(names, J),
        flow=flow,
        position=_frozen([c.name for c in line.carriages], carriage_positions(line, t)),
    )
