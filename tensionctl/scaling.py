"""The paper's scaled parameters (Section 3.1) of a line at its operating point.

Scaling (paper Eq. 22): ``v = v_ref ṽ``, ``t = t_ref t̃``, roll radii ``R_0 = r_0 R̃_0`` and
``R_n = r_n R̃_n`` with the core radii.  Parameters (MODEL.md fixes what the paper leaves open):

=========  ==============================================  =================================
symbol     definition                                      where
=========  ==============================================  =================================
τ_i        J_i / b_fi  (rolls: J_c / b_f, core + motor)     every roller, s
α_i        t_ref R_i² / (b_fi v_ref)  (rolls: r_c for R)    every roller
Ω_i        η_i R_i / (b_fi v_ref)  (rolls: r_c for R)       driven rollers (MODEL.md; the
                                                            paper never defines Ω)
γ_i        L_i / v_ref                                      every span, s
κ̄_i        (λ_i + 2/λ_i²) / (λ_ref - 1/λ_ref²)             span, Neo-Hookean (Eq. 32)
κ̄*_i       λ*_i / (λ*_ref - 1)                              span, Hookean (Eq. 33)
ζ_i        c v_ref / (L_i t_ref)                            span, Kelvin-Voigt damping c
                                                            (``web.damping``; 0 elastic)
k          (π/2) ρ_w b_w r_c⁴ / J_c                          rolls (= ρ̄ J̄ for a solid core)
ψ          (k (R̃⁴ - 1) + 1) / R̃                             rolls, at the current radius
ξ          (k (3 R̃⁴ + 1) - 1) / R̃³                          rolls
φ          2π r_c / v_ref                                   rolls, s
β          h_w / r_c                                        rolls
=========  ==============================================  =================================

``λ_ref`` solves ``t_ref = G A (λ_ref - 1/λ_ref²)`` and ``λ*_ref`` solves
``t_ref = E A (λ*_ref - 1)``: both laws are compared at the same reference *tension*, as a
designer holding a tension setpoint would.  A span whose steady tension differs from t_ref
uses its own stretch in the numerator.  The scaling divides by the bearing friction: a
frictionless roller has no scaled form (the physical model still works).

Damping: a damped span's tension ``t = law(λ) + c λ̇/λ`` scales, for the kinematic span of the
seed form (``λ̇/λ = (v_i - v_{i-1})/L_i``), to ``t̃_i = t̃_e,i + ζ_i (ṽ_i - ṽ_{i-1})`` with t̃_e the
elastic (state) tension: ζ is the damping force of a speed difference v_ref across the span, in
units of t_ref (equivalently the relaxation time c/(E A) over the transport time L/v_ref, times
E A/t_ref).
"""

from __future__ import annotations

import math

import numpy as np
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

from . import equations as eq
from .errors import ScalingError
from .line import Line, RollEquation
from .materials import Hookean, NeoHookean
from .operating import operating_point

__all__ = ["CarriageParameters", "RollerParameters", "SpanParameters", "ScaledParameters", "scaled_parameters"]


@dataclass(frozen=True)
class RollerParameters:
    """Scaled parameters of one roller (roll-only fields are None elsewhere).

    Attributes
    ----------
    name, zone : str
        Roller and the zone it belongs to (its own zone if driven).
    tau : float
        τ = J / b_f, s (rolls: core plus motor inertia).
    alpha : float
        α = t_ref R² / (b_f v_ref) (rolls: core radius), dimensionless.
    omega : float or None
        Ω = η R / (b_f v_ref) (rolls: core radius), per unit input; None for idle rollers.
    v_tilde : float
        Steady scaled speed ṽ (1 for kinematic transport).
    R_tilde, k, psi, xi, phi, beta : float or None
        Rolls only: R̃ = R / r_c, k, ψ, ξ (dimensionless; ξ follows the line's roll equation), φ (s),
        β (dimensionless).
    """

    name: str
    zone: str
    tau: float
    alpha: float
    omega: float | None
    v_tilde: float
    R_tilde: float | None = None
    k: float | None = None
    psi: float | None = None
    xi: float | None = None
    phi: float | None = None
    beta: float | None = None


@dataclass(frozen=True)
class SpanParameters:
    """Scaled parameters of one span.

    Attributes
    ----------
    name, zone : str
    gamma : float
        γ = L / v_ref, s (L at the operating point: on a carriage L + g x).
    t_tilde : float
        Steady scaled tension t / t_ref.
    kappa_bar : float
        Neo-Hookean κ̄ (Eq. 32, own stretch in the numerator).
    kappa_bar_star : float
        Hookean κ̄* (Eq. 33, own stretch in the numerator).
    zeta : float
        ζ = c v_ref / (L t_ref), dimensionless: the damping tension of a speed difference
        v_ref across the span, in units of t_ref (0 for an elastic web).
    """

    name: str
    zone: str
    gamma: float
    t_tilde: float
    kappa_bar: float
    kappa_bar_star: float
    zeta: float = 0.0

    @property
    def relative_difference(self) -> float:
        """(κ̄* - κ̄) / κ̄: how far the Hookean linear stiffness is from the Neo-Hookean one."""
        return (self.kappa_bar_star - self.kappa_bar) / self.kappa_bar


@dataclass(frozen=True)
class CarriageParameters:
    """Scaled parameters of one carriage (a dancer, an accumulator; the paper has none).

    Attributes
    ----------
    name, zone : str
    omega_n : float
        Natural frequency of the carriage on its spans and spring with the rollers held,
        ``sqrt((k + g² Σ_j λ_j (dt/dλ)_j / L_j) / m)``, rad/s (a mass on the spans' stiffness:
        a stretch change ``δλ_j = λ_j g δx / L_j`` per unit travel, Eq. 12).
    zeta : float
        Damping ratio ``c / (2 m ω_n)`` of the carriage's own damping.
    transport_ratio : float
        ``ω_n L̄ / v_ref`` (L̄ the mean length of its spans): the carriage's frequency over the
        spans' transport bandwidth ``v/L``; a dancer well above 1 rings against its spans, one
        below 1 follows the web.
    sigma : float
        ``g t_ref / (m v_ref)``, 1/s: the gain of the scaled tensions in the scaled carriage
        equation ``x̃dot' = σ (F̃ - Σ t̃_j) - (c/m) x̃dot - (k/m) x̃`` (``x̃ = x/(v_ref · 1 s)``).
    """

    name: str
    zone: str
    omega_n: float
    zeta: float
    transport_ratio: float
    sigma: float


@dataclass(frozen=True)
class ScaledParameters:
    """The paper's scaled parameters of a line.

    Attributes
    ----------
    t_ref : float
        Reference tension, N.
    v_ref : float
        Reference speed, m/s.
    lambda_ref, lambda_ref_star : float
        Neo-Hookean and Hookean reference stretches at t_ref.
    rollers : mapping name -> RollerParameters
    spans : mapping name -> SpanParameters
    zones : mapping zone name -> tuple of element names
        The spans and rollers of each zone (for tables per zone).
    carriages : mapping name -> CarriageParameters
        Empty for a line without carriages.
    """

    t_ref: float
    v_ref: float
    lambda_ref: float
    lambda_ref_star: float
    rollers: Mapping[str, RollerParameters]
    spans: Mapping[str, SpanParameters]
    zones: Mapping[str, tuple[str, ...]]
    carriages: Mapping[str, CarriageParameters] = field(default_factory=lambda: MappingProxyType({}))


def scaled_parameters(line: Line, t_ref: float | None = None, v_ref: float | None = None) -> ScaledParameters:
    """Scaled parameters of ``line`` at its operating point and current roll radii.

    Parameters
    ----------
    line : Line
    t_ref : float, optional
        Reference tension, N; default the largest tension setpoint.
    v_ref : float, optional
        Reference speed, m/s; default the line speed.

    Raises
    ------
    ScalingError
        If a roller has zero bearing friction (the scaling divides by it), or a reference
        is not positive.
    """
    frictionless = [r.name for r in line.rollers if r.friction == 0.0]
    if frictionless:
        raise ScalingError(
            f"line {line.name!r}: roller(s) {', '.join(frictionless)} have zero bearing friction; the paper's "
            "scaling divides by b_f, so this line has no scaled form (the physical model, NonlinearPlant, still works)"
        )
    t_ref = line.reference_tension if t_ref is None else float(t_ref)
    v_ref = line.speed if v_ref is None else float(v_ref)
    for name, value in (("t_ref", t_ref), ("v_ref", v_ref)):
        if not (math.isfinite(value) and value > 0):
            raise ScalingError(f"{name} must be positive (got {value!r})")

    op = operating_point(line)
    E, A = line.web.youngs_modulus, line.web.area
    jdot = 1.0 if line.roll_equation is RollEquation.PAPER else 0.0
    nh, hk = NeoHookean(E, A), Hookean(E, A)
    lam_ref, lam_ref_star = float(nh.stretch(t_ref)), float(hk.stretch(t_ref))

    zone_of: dict[str, str] = {}
    members: dict[str, list[str]] = {}
    for z in line.zones:
        names = [line.rollers[z.roller].name]
        names += [line.rollers[i].name for i in z.idlers]
        names += [line.spans[j].name for j in z.spans]
        members[z.name] = names
        for n in names:
            zone_of[n] = z.name

    spans = {}
    on = line.carriage_of_span
    for j, s in enumerate(line.spans):
        t = op.tension[s.name]
        # a span on a carriage is as long as the carriage's steady position makes it
        length = s.length if j not in on else s.length + line.carriages[on[j]].geometry * op.position[
            line.carriages[on[j]].name]
        spans[s.name] = SpanParameters(
            name=s.name,
            zone=zone_of[s.name],
            gamma=length / v_ref,
            t_tilde=t / t_ref,
            kappa_bar=float(nh.kappa(nh.stretch(t), lam_ref)),
            kappa_bar_star=float(hk.kappa(hk.stretch(t), lam_ref_star)),
            zeta=line.web.damping * v_ref / (length * t_ref),
        )

    web = line.web
    rollers = {}
    for i, r in enumerate(line.rollers):
        R = r.core_radius if r.is_roll else r.radius
        common = dict(
            name=r.name,
            zone=zone_of[r.name],
            tau=r.inertia / r.friction,
            alpha=t_ref * R**2 / (r.friction * v_ref),
            omega=r.torque_gain * R / (r.friction * v_ref) if r.is_driven else None,
            v_tilde=op.speed[r.name] / v_ref,
        )
        if r.is_roll:
            k = 0.5 * math.pi * web.density * web.width * r.core_radius**4 / r.inertia
            Rt = r.radius / r.core_radius
            # J(R)/J_c = k(R̃⁴ - 1) + 1: the roll inertia with J_c = 1, r_c = 1 and k_rho r_c⁴/J_c = 4k
            J_tilde = eq.roll_inertia(1.0, 4.0 * k, Rt, 1.0)
            rollers[r.name] = RollerParameters(
                **common,
                R_tilde=Rt,
                k=k,
                psi=J_tilde / Rt,
                # the wound-roll term J/R² - j 2πρb R² of the roll equation as -(J_c/r_c²) ξ R̃:
                # paper (j = 1) ξ = (k(3R̃⁴ + 1) - 1)/R̃³; momentum (j = 0) ξ = -(k(R̃⁴ - 1) + 1)/R̃³
                xi=-eq.winding_factor(J_tilde, Rt, 4.0 * k, jdot) / Rt,
                phi=2.0 * math.pi * r.core_radius / v_ref,
                beta=web.thickness / r.core_radius,
            )
        else:
            rollers[r.name] = RollerParameters(**common)

    law = line.web.law()
    carriages = {}
    for c in line.carriages:
        js = [line.span_index(n) for n in c.spans]
        lam = np.array([op.stretch[line.spans[j].name] for j in js])
        L = np.array([line.spans[j].length + c.geometry * op.position[c.name] for j in js])
        k_spans = c.geometry**2 * float(np.sum(lam * np.asarray(law.stiffness(lam), float) / L))
        w = math.sqrt((c.stiffness + k_spans) / c.mass)
        carriages[c.name] = CarriageParameters(
            name=c.name, zone=zone_of[line.spans[js[0]].name], omega_n=w, zeta=c.damping / (2.0 * c.mass * w),
            transport_ratio=w * float(np.mean(L)) / v_ref, sigma=c.geometry * t_ref / (c.mass * v_ref))

    return ScaledParameters(
        t_ref=t_ref,
        v_ref=v_ref,
        lambda_ref=lam_ref,
        lambda_ref_star=lam_ref_star,
        rollers=MappingProxyType(rollers),
        spans=MappingProxyType(spans),
        zones=MappingProxyType({k: tuple(v) for k, v in members.items()}),
        carriages=MappingProxyType(carriages),
    )

