"""A controller closed around the whole line's exact linear model, couplings between zones included.

The design layer's own view of the full loop, for designs that check or correct what the
zone-at-a-time (paper) decomposition ignores: the LQR's interconnected check, and the PI's
sequential loop closing (:mod:`tensionctl.design.pi.controller`).  The analysis layer's
:func:`tensionctl.analysis.loop_model.loop_model` builds the same loop for margins and Bode plots;
this module sits below it (the design layer may not import the analysis layer), and the two are
held equal by ``tests/design/test_interconnect.py``.

Plant: the exact linear model of the line (the given law, current radii) in physical units,
``ẋ = A x + B u`` (zero-order hold at the controller's sample time when it is sampled), measured as
its sensors read it (:meth:`LinearModel.measurement_matrix`).  Controller: its linear form
(:meth:`Controller.as_statespace`), references held at zero (deviations).
"""

from __future__ import annotations

import cmath
from dataclasses import dataclass

import control
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import signals as sig
from ..line import Line
from ..linear import LinearModel, linearize
from ..linear.model import zoh
from ..materials import MaterialKind

__all__ = ["LinePlant", "ClosedLoop", "close"]

_SPARSE_FROM = 300
"""Closed loops of at least this many states are solved as sparse matrices (a line's loop is
numerically banded: a zone's controller reads its own zone and its drive's neighbours)."""


@dataclass(frozen=True, eq=False)
class LinePlant:
    """The whole line's exact linear model as a loop sees it.

    Attributes
    ----------
    model : LinearModel
        The exact linear model (physical units).
    A : ndarray (n, n)
        State matrix: continuous (1/s), or its zero-order hold when ``dt`` is set.
    B : ndarray (n, m)
        Input matrix in ``model.inputs`` order (the drives' motor inputs), same time base.
    dt : float or None
        Sample time, s (None: continuous).
    """

    model: LinearModel
    A: np.ndarray
    B: np.ndarray
    dt: float | None

    @classmethod
    def of(cls, line: Line, material: MaterialKind | str | None = None, dt: float | None = None,
           model: LinearModel | None = None) -> "LinePlant":
        """The exact linear model of ``line`` on ``material`` (default the line's law), held by a
        zero-order hold at ``dt`` (s; None: continuous); ``model``: that model, already built."""
        model = linearize(line, "exact", material=material) if model is None else model
        A = model.A.toarray()
        B = model.B_u.toarray() / model.M[:, None]
        if dt:
            A, B = zoh(A, B, dt)
        return cls(model, A, B, dt)


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The closed loop ``[x; ξ]⁺ = A_cl [x; ξ]`` (or its derivative) of a plant and a controller.

    Attributes
    ----------
    A : ndarray (n + n_k, n + n_k)
        Closed-loop state matrix: plant states first, then the controller's.
    n_plant : int
        Number of plant states n.
    dt : float or None
        Sample time, s (None: continuous).
    measurements : tuple of str
        The controller's measured signals, in its input order.
    Cm : ndarray (n_y, n)
        Each measurement in the plant states.
    inject : ndarray (n + n_k, n_y)
        Where a signal added to measurement ``j`` enters the loop (column ``j``):
        ``[B D_k; B_k]`` of that input.
    """

    A: np.ndarray
    n_plant: int
    dt: float | None
    measurements: tuple[str, ...]
    Cm: np.ndarray
    inject: np.ndarray

    @property
    def abscissa(self) -> float:
        """Largest real part of the closed-loop poles, 1/s (sampled: ``max ln|z| / dt``);
        negative when the loop is stable."""
        ev = np.linalg.eigvals(self.A)
        if self.dt:
            return float(np.log(np.abs(ev).max()) / self.dt)
        return float(ev.real.max())

    @property
    def stable(self) -> bool:
        return self.abscissa < 0.0

    def broken_at(self, measurement: str, w: float) -> complex:
        """Loop gain at ``w`` (rad/s) of the loop broken at ``measurement``: every other loop
        closed, the signal ``measurement`` cut between the plant and the controller;
        ``L = -(measured / injected)`` (negative feedback), so the loop through that measurement
        alone would be stable with margins read off ``1 + L``."""
        j = self.measurements.index(measurement)
        n = self.A.shape[0]
        c = np.zeros(n)
        c[: self.n_plant] = self.Cm[j]
        b = self.inject[:, j]
        s = cmath.exp(1j * w * self.dt) if self.dt else 1j * w
        if n >= _SPARSE_FROM:
            M = sp.csc_matrix(s * sp.identity(n) - sp.csc_matrix(self.A) + sp.csc_matrix(np.outer(b, c)))
            x = spla.spsolve(M, b.astype(complex))
        else:
            x = np.linalg.solve(s * np.eye(n) - self.A + np.outer(b, c), b)
        return complex(-(c @ x))


def close(plant: LinePlant, K: control.StateSpace, input_gain: float = 1.0) -> ClosedLoop:
    """Close ``K`` (a controller's :meth:`~tensionctl.design.base.Controller.as_statespace`, on
    the plant's time base; references held at zero) around ``plant``; ``input_gain`` multiplies
    every plant input at once (a simultaneous gain change at the actuators, 1: none)."""
    if (K.dt if K.isdtime(strict=True) else None) != plant.dt:
        raise ValueError(f"controller sample time {K.dt} is not the plant's {plant.dt}")
    model = plant.model
    meas = tuple(n for n in K.input_labels if not sig.signal(n).kind.is_reference)
    ny = len(meas)
    Cm = model.measurement_matrix(meas)
    order = [model.inputs.index(u) for u in K.output_labels]
    B = input_gain * plant.B[:, order]
    Ak, Bk = np.asarray(K.A, float), np.asarray(K.B, float)[:, :ny]
    Ck, Dk = np.asarray(K.C, float), np.asarray(K.D, float)[:, :ny]
    A = np.block([[plant.A + B @ Dk @ Cm, B @ Ck], [Bk @ Cm, Ak]])
    inject = np.vstack([B @ Dk, Bk])
    if not np.all(np.isfinite(A)):
        raise FloatingPointError("the closed loop has non-finite entries")
    return ClosedLoop(A, plant.A.shape[0], plant.dt, meas, Cm, inject)

