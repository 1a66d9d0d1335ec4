"""Material laws relating web tension to stretch.

Two laws are offered, both as small immutable classes with the same interface:

* :class:`NeoHookean` -- the paper's law ``t = G A (λ - 1/λ²)`` with ``G = E/3``
  (paper Eqs. 13 and 17), valid at small and large strain.
* :class:`Hookean` -- the classical law ``t = E A (λ - 1)`` (paper Eqs. 14 and 18).

Both agree to first order at ``λ = 1``.  A web carries no compression: for ``λ < 1`` the
tension is zero (slack web) and so is the stiffness.

All methods are vectorised over numpy arrays and return floats for scalar input.

Notation
--------
λ
    Stretch of the web in a span, ``L / L⁰`` (dimensionless, paper Eq. 10).
E
    Young's modulus, Pa.  For the Neo-Hookean law ``E = 3 G`` (incompressible solid).
A
    Undeformed cross-section ``width × thickness``, m².
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import equations as eq

__all__ = ["MaterialKind", "MaterialLaw", "NeoHookean", "Hookean", "material_law"]

FloatOrArray = Union[float, NDArray[np.float64]]


class MaterialKind(str, enum.Enum):
    """The material laws a line file may name (``web.material``)."""

    NEO_HOOKEAN = "neo-hookean"
    HOOKEAN = "hookean"


def _out(value: NDArray[np.float64]) -> FloatOrArray:
    """Return a Python float for 0-d results, the array otherwise."""
    return float(value) if value.ndim == 0 else value


def _as_array(x: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(x, dtype=float)


def _check_tension(t: NDArray[np.float64]) -> None:
    if np.any(t < 0) or np.any(~np.isfinite(t)):
        raise ValueError(
            "tension must be finite and >= 0 N: a web carries no compression "
            f"(got min {np.nanmin(t) if t.size else t!r})"
        )


@dataclass(frozen=True)
class MaterialLaw(ABC):
    """Common interface of the material laws.

    Parameters
    ----------
    E : float
        Young's modulus, Pa (> 0).
    A : float
        Undeformed cross-sectional area of the web, m² (> 0).
    """

    E: float
    A: float

    kind = MaterialKind.HOOKEAN  # overridden by subclasses

    def __post_init__(self) -> None:
        for name in ("E", "A"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{type(self).__name__}: {name} must be positive (got {value!r})")

    @property
    def EA(self) -> float:
        """Axial stiffness ``E A``, N."""
        return self.E * self.A

    @abstractmethod
    def tension(self, stretch: ArrayLike) -> FloatOrArray:
        """Tension t(λ), N; zero for a slack web (λ < 1)."""

    @abstractmethod
    def strain(self, tension: ArrayLike) -> FloatOrArray:
        """Strain λ - 1 at a tension t ≥ 0."""

    @abstractmethod
    def stiffness(self, stretch: ArrayLike) -> FloatOrArray:
        """dt/dλ, N; zero for a slack web."""

    @abstractmethod
    def _kappa_numerator(self, stretch: NDArray[np.float64]) -> NDArray[np.float64]:
        """Numerator of κ (Eqs. 26, 27): λ dt/dλ divided by the law's modulus factor."""

    @abstractmethod
    def _kappa_denominator(self, stretch_ref: NDArray[np.float64]) -> NDArray[np.float64]:
        """Denominator of κ: t_ref divided by the same modulus factor."""

    def stretch(self, tension: ArrayLike) -> FloatOrArray:
        """Stretch λ at a tension t ≥ 0, the inverse of :meth:`tension`.

        Raises
        ------
        ValueError
            For a negative or non-finite tension (a web carries no compression).
        """
        return _out(1.0 + _as_array(self.strain(tension)))

    def tension_rate_factor(self, stretch: ArrayLike) -> FloatOrArray:
        """``λ · dt/dλ``, N: the factor in ``ṫ = (λ dt/dλ) λ̇/λ`` (paper Eqs. 19, 21).

        For the Neo-Hookean law this is ``G A (λ + 2/λ²)`` (Eq. 19), for the Hookean law
        ``E A λ = t + E A`` (Eq. 21).  Zero for a slack web.
        """
        lam = _as_array(stretch)
        return _out(lam * _as_array(self.stiffness(lam)))

    def kappa(self, stretch: ArrayLike, stretch_ref: ArrayLike) -> FloatOrArray:
        """Dimensionless stiffness κ of the scaled tension equation (paper Eqs. 26, 27).

        ``γ_i dt̃_i/dt = κ_i (ṽ_i - ṽ_{i-1})`` with ``t̃ = t / t_ref`` and ``t_ref`` the
        tension of this law at ``stretch_ref``.

        Parameters
        ----------
        stretch : array_like
            Current stretch λ of the span.
        stretch_ref : array_like
            Reference stretch λ_ref (> 1), the stretch at the reference tension.
        """
        lam = _as_array(stretch)
        lam_ref = _as_array(stretch_ref)
        if np.any(lam_ref <= 1.0):
            raise ValueError("stretch_ref must be > 1: the reference tension must be positive")
        num = np.where(lam >= 1.0, self._kappa_numerator(lam), 0.0)
        return _out(num / self._kappa_denominator(lam_ref))

    def kappa_bar(self, stretch_ref: ArrayLike) -> FloatOrArray:
        """Linearised dimensionless stiffness κ̄ at the reference (paper Eqs. 32, 33)."""
        return self.kappa(stretch_ref, stretch_ref)


@dataclass(frozen=True)
class NeoHookean(MaterialLaw):
    """Neo-Hookean web, ``t = G A (λ - 1/λ²)``, ``G = E/3`` (paper Eqs. 13, 17).

    Parameters
    ----------
    E : float
        Young's modulus, Pa; the shear modulus is ``G = E/3``.
    A : float
        Undeformed cross-section, m².
    """

    kind = MaterialKind.NEO_HOOKEAN

    @property
    def GA(self) -> float:
        """Shear stiffness ``G A = E A / 3``, N."""
        return self.E * self.A / 3.0

    def tension(self, stretch: ArrayLike) -> FloatOrArray:
        """Tension ``G A (λ - 1/λ²)`` for ``λ ≥ 1``, 0 for a slack web, N (Eq. 17)."""
        lam = _as_array(stretch)  # λ > 0 always: a web has positive length
        return _out(np.where(lam >= 1.0, eq.neo_hookean_tension(lam, self.GA), 0.0))

    def stiffness(self, stretch: ArrayLike) -> FloatOrArray:
        """``dt/dλ = G A (1 + 2/λ³)`` for ``λ ≥ 1``, 0 for a slack web, N."""
        lam = _as_array(stretch)
        return _out(np.where(lam >= 1.0, eq.neo_hookean_stiffness(lam, self.GA), 0.0))

    def strain(self, tension: ArrayLike) -> FloatOrArray:
        """Strain ``λ - 1`` at a given tension, to full relative precision.

        The stretch is the real root of ``λ³ - 3sλ² - 1 = 0`` with ``s = t/(EA)``
        (MODEL.md; the paper's Eq. 20 is garbled).  Cardano gives
        ``λ = s + c + s²/c`` with ``c = ∛(1/2 + s³ + √(1/4 + s³))``; the second cube root
        of the textbook form equals ``s²/c`` exactly and is written so to avoid its
        catastrophic cancellation at small strain.  ``c - 1`` is formed without
        cancellation too, so the strain keeps full relative precision down to
        strains of 1e-300.
        """
        t = _as_array(tension)
        _check_tension(t)
        s = t / self.EA
        s3 = s**3
        root = np.sqrt(0.25 + s3)
        c3_minus_1 = s3 + s3 / (root + 0.5)  # = 1/2 + s³ + √(1/4 + s³) - 1
        c = np.cbrt(1.0 + c3_minus_1)
        c_minus_1 = c3_minus_1 / (c * c + c + 1.0)
        strain = s + c_minus_1 + s * s / c
        return _out(strain)

    def _kappa_numerator(self, stretch: NDArray[np.float64]) -> NDArray[np.float64]:
        return stretch + 2.0 / stretch**2  # Eq. 26 numerator

    def _kappa_denominator(self, stretch_ref: NDArray[np.float64]) -> NDArray[np.float64]:
        return stretch_ref - 1.0 / stretch_ref**2  # Eq. 26 denominator


@dataclass(frozen=True)
class Hookean(MaterialLaw):
    """Hookean web, ``t = E A (λ - 1)`` (paper Eqs. 14, 18).

    Parameters
    ----------
    E : float
        Young's modulus, Pa.
    A : float
        Undeformed cross-section, m².
    """

    kind = MaterialKind.HOOKEAN

    def tension(self, stretch: ArrayLike) -> FloatOrArray:
        """Tension ``E A (λ - 1)`` for ``λ ≥ 1``, 0 for a slack web, N (Eq. 18)."""
        lam = _as_array(stretch)
        return _out(np.where(lam >= 1.0, eq.hookean_tension(lam, self.EA), 0.0))

    def stiffness(self, stretch: ArrayLike) -> FloatOrArray:
        """``dt/dλ = E A`` for ``λ ≥ 1``, 0 for a slack web, N."""
        lam = _as_array(stretch)
        return _out(np.where(lam >= 1.0, self.EA, 0.0))

    def strain(self, tension: ArrayLike) -> FloatOrArray:
        """Strain ``t / (E A)``."""
        t = _as_array(tension)
        _check_tension(t)
        return _out(t / self.EA)

    def _kappa_numerator(self, stretch: NDArray[np.float64]) -> NDArray[np.float64]:
        return stretch  # Eq. 27 numerator

    def _kappa_denominator(self, stretch_ref: NDArray[np.float64]) -> NDArray[np.float64]:
        return stretch_ref - 1.0  # Eq. 27 denominator


_LAWS: dict[MaterialKind, type[MaterialLaw]] = {
    MaterialKind.NEO_HOOKEAN: NeoHookean,
    MaterialKind.HOOKEAN: Hookean,
}


def material_law(kind: MaterialKind | str, E: float, A: float) -> MaterialLaw:
    """Build the law named by ``kind`` (``"neo-hookean"`` or ``"hookean"``)."""
    try:
        kind = MaterialKind(kind)
    except ValueError:
        allowed = ", ".join(k.value for k in MaterialKind)
        raise ValueError(f"unknown material {kind!r}; expected one of: {allowed}") from None
    return _LAWS[kind](E, A)
