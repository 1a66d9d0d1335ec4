"""A controller closed around the whole line's exact linear model, couplings between zones included.

The design layer's own view of the full loop, for designs that check or correct what the
zone-at-a-time (paper) decomposition ignores: the LQR's interconnected check, and the PI's
sequential loop closing (:mod:`tensionctl.design.pi.controller`).  The analysis layer's
:func:`tensionctl.analysis.loop_model.loop_model` builds the same loop for margins and Bode plots;
this module sits below it (the design layer may not import the analysis layer), and the two are
held equal by ``tests/test_examples.py::test_interconnect_equals_the_loop_model`` and
``tests/design/test_pi_sequential.py`` (the closed loop's poles; the loop broken at a measurement
against python-control's ``interconnect``), and ``tests/design/test_design_warnings.py`` holds
:func:`unstable_points` to ``loop_report``'s verdict per roll point.

Plant: the exact linear model of the line (the given law, current radii) in physical units,
``ẋ = A x + B u`` (zero-order hold at the controller's sample time when it is sampled), measured as
its sensors read it (:meth:`LinearModel.measurement_matrix`).  Controller: its linear form
(:meth:`Controller.as_statespace`), references held at zero (deviations).
"""

from __future__ import annotations

import cmath
import math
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

__all__ = ["LinePlant", "ClosedLoop", "close", "GUARD_GAINS", "stable_under", "fragile_inputs", "Fragility",
           "ladder", "RUNGS", "WANTED", "roll_points", "radius_override", "unstable_points", "instability_warnings"]

GUARD_GAINS: tuple[complex, ...] = (2.0, 0.5, cmath.exp(1j * math.pi / 6), cmath.exp(-1j * math.pi / 6))
"""Gains at an actuator under which a loop should stay stable: 2 and 1/2 (a gain margin of 6 dB
up and down) and ``e^{±j30°}`` (a phase margin of 30°).  By the Nyquist criterion with a constant
complex gain ``k``, the loop broken at that actuator (``L``, every other loop closed) keeps its
stability for ``k`` on the path from 1 unless ``1 + k L`` vanishes on the way, that is unless the
Nyquist plot of ``L`` passes through ``-1/k``: stable at ``k = 2, 1/2`` and at ``e^{±j30°}`` means
no crossing of the real axis between -2 and -1/2 and no unit-circle crossover within 30° of -1
that changes the encirclements.  Eigenvalues only, no frequency grid; the analysis layer's
margins (a frequency search) are the second method that tests hold these to."""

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

    @classmethod
    def at_roll_point(cls, line: Line, material: MaterialKind | str | None, dt: float | None, R0: float,
                      Rn: float) -> "LinePlant":
        """:meth:`of` with the unwind at ``R0`` and the rewind at ``Rn`` (m; a :func:`roll_points`
        point): the exact model linearised there (the line's own model at its own radii)."""
        radius = radius_override(line, R0, Rn)
        model = linearize(line, "exact", material=material, scaled=False, radius=radius) if radius else None
        return cls.of(line, material, dt, model=model)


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


def close(plant: LinePlant, K: control.StateSpace, input_gain: complex | np.ndarray = 1.0) -> ClosedLoop:
    """Close ``K`` (a controller's :meth:`~tensionctl.design.base.Controller.as_statespace`, on
    the plant's time base; references held at zero) around ``plant``; ``input_gain`` (a number,
    or one per controller output) multiplies the plant inputs (a gain change at the actuators,
    possibly complex, as :data:`GUARD_GAINS`; 1: none)."""
    if (K.dt if K.isdtime(strict=True) else None) != plant.dt:
        raise ValueError(f"controller sample time {K.dt} is not the plant's {plant.dt}")
    model = plant.model
    meas = tuple(n for n in K.input_labels if not sig.signal(n).kind.is_reference)
    ny = len(meas)
    Cm = model.measurement_matrix(meas)
    order = [model.inputs.index(u) for u in K.output_labels]
    B = plant.B[:, order] * np.broadcast_to(np.asarray(input_gain), (len(order),))[None, :]
    Ak, Bk = np.asarray(K.A, float), np.asarray(K.B, float)[:, :ny]
    Ck, Dk = np.asarray(K.C, float), np.asarray(K.D, float)[:, :ny]
    A = np.block([[plant.A + B @ Dk @ Cm, B @ Ck], [Bk @ Cm, Ak]])
    inject = np.vstack([B @ Dk, Bk])
    if not np.all(np.isfinite(A)):
        raise FloatingPointError("the closed loop has non-finite entries")
    return ClosedLoop(A, plant.A.shape[0], plant.dt, meas, Cm, inject)



def stable_under(A: np.ndarray, B: np.ndarray, K: np.ndarray, discrete: bool, gains: np.ndarray) -> bool:
    """Whether the state feedback ``u = -K x`` on ``x⁺ = A x + B u`` (or ``ẋ``) is stable with the
    inputs multiplied by ``gains`` (one per input, possibly complex): eigenvalues of
    ``A - B diag(gains) K``."""
    ev = np.linalg.eigvals(A - (B * gains[None, :]) @ K)
    return bool(np.abs(ev).max() < 1.0) if discrete else bool(ev.real.max() < 0.0)


def fragile_inputs(A: np.ndarray, B: np.ndarray, K: np.ndarray, discrete: bool,
                   gains: tuple[complex, ...] = GUARD_GAINS) -> tuple[int, ...]:
    """The inputs of the state feedback ``u = -K x`` whose loop (every other input nominal) does
    not stay stable under each of ``gains`` (:data:`GUARD_GAINS`); with several inputs, all of
    them when the inputs changed together fail (an empty tuple: the loop passes)."""
    m = B.shape[1]
    bad = []
    for j in range(m):
        for k in gains:
            g = np.ones(m, complex)
            g[j] = k
            if not stable_under(A, B, K, discrete, g):
                bad.append(j)
                break
    if not bad and m > 1 and not all(stable_under(A, B, K, discrete, np.full(m, k, complex)) for k in gains):
        bad = list(range(m))
    return tuple(bad)


RUNGS = 6
"""Rungs of the guard ladder: rung ``r`` is a gain ``2^(r/4)`` up and down and a phase ``±7.5° r``
(rung 4: 6 dB and 30°, :data:`GUARD_GAINS`; rung 6: 9 dB and 45°)."""

WANTED = 4
"""The rung every actuator should reach (6 dB and 30°)."""


def _rung_gains(r: int) -> tuple[complex, ...]:
    k, th = 2.0 ** (r / 4.0), math.radians(7.5 * r)
    return (k, 1.0 / k, cmath.exp(1j * th), cmath.exp(-1j * th))


@dataclass(frozen=True)
class Fragility:
    """How a whole-line loop fares under gain and phase changes at its actuators (the guard
    ladder, :data:`RUNGS`).

    Attributes
    ----------
    stable : bool
        The nominal loop is stable.
    levels : dict str -> int
        Per actuator, the highest rung (0 to :data:`RUNGS`) at which every gain of that rung at
        that actuator alone (every other loop nominal) keeps the loop stable: by the Nyquist
        criterion with a constant complex gain, rung ``r`` means loop-at-a-time margins of at
        least ``20 log10 2^(r/4)`` dB up and down and ``7.5 r`` degrees (to the ladder's
        resolution).  Empty when the nominal loop is unstable.
    together : int
        The same rung with the gain at every actuator at once (-1: unstable).
    """

    stable: bool
    levels: dict
    together: int

    @property
    def worst(self) -> int:
        """The lowest rung over the actuators (-1: the nominal loop is unstable)."""
        return min(self.levels.values()) if self.stable and self.levels else -1

    @property
    def score(self) -> tuple[int, int]:
        """Larger is better: the worst actuator's rung, then the rung all at once."""
        return (self.worst, self.together)

    @property
    def robust(self) -> bool:
        """Every actuator reaches rung :data:`WANTED` (6 dB and 30°)."""
        return self.worst >= WANTED


def ladder(plant: LinePlant, K: control.StateSpace) -> Fragility:
    """:class:`Fragility` of ``K`` closed around ``plant``: eigenvalues of the loop with each
    rung's gains at one actuator (a bisection over the rungs per actuator), then at all."""
    if not close(plant, K).stable:
        return Fragility(False, {}, -1)
    m = len(K.output_labels)

    def holds(j: int | None, r: int) -> bool:
        for k in _rung_gains(r):
            if j is None:
                g = np.full(m, k, complex)
            else:
                g = np.ones(m, complex)
                g[j] = k
            if not close(plant, K, g).stable:
                return False
        return True

    def highest(j: int | None) -> int:
        lo, hi = 0, RUNGS  # rung 0 (nominal) holds; the highest rung that holds
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if holds(j, mid):
                lo = mid
            else:
                hi = mid - 1
        return lo

    return Fragility(True, {name: highest(j) for j, name in enumerate(K.output_labels)}, highest(None))


def roll_points(line: Line) -> tuple[tuple[float, float], ...]:
    """The roll radii ``(R_unwind, R_rewind)``, m, at which a design is judged on the whole line:
    the line's own, then the ends of a roll (unwind full with the rewind at its core, and the
    reverse), where the rolls' inertia and radius are furthest apart."""
    un, re = line.unwind, line.rewind
    pts = [(un.radius, re.radius), (un.full_radius, re.core_radius), (un.core_radius, re.full_radius)]
    return tuple(dict.fromkeys(pts))


def radius_override(line: Line, R0: float, Rn: float) -> dict[str, float]:
    """The rolls whose radius (m) at the roll point ``(R0, Rn)`` (:func:`roll_points`) differs
    from the line's own, by name: the ``radius`` a linear model takes (empty at the line's own)."""
    un, re = line.unwind, line.rewind
    return {k: v for k, v, now in ((un.name, R0, un.radius), (re.name, Rn, re.radius)) if v != now}


def unstable_points(controller, material: MaterialKind | str | None = None) -> tuple[tuple[float, float], ...]:
    """The :func:`roll_points` of the controller's line at which its linear form (gains scheduled
    there: ``as_statespace(radii=...)``), closed around the whole line's exact linear model on
    ``material`` (default the controller's) at those radii, is unstable."""
    line = controller.line
    law = controller.material if material is None else material
    out = []
    for R0, Rn in roll_points(line):
        plant = LinePlant.at_roll_point(line, law, controller.sample_time, R0, Rn)
        if not close(plant, controller.as_statespace(radii=(R0, Rn))).stable:
            out.append((R0, Rn))
    return tuple(out)


def instability_warnings(line: Line, points: tuple[tuple[float, float], ...]) -> tuple[str, ...]:
    """:attr:`Controller.warnings <tensionctl.design.base.Controller.warnings>`'s sentence for a
    loop unstable at ``points`` (:func:`unstable_points`); empty when there are none."""
    if not points:
        return ()
    where = "; ".join(f"{line.unwind.name} at R = {R0:.4g} m and {line.rewind.name} at R = {Rn:.4g} m"
                      for R0, Rn in points)
    return (f"the whole line's linear loop (every zone closed, the exact model) is unstable with {where}: do not "
            "run these gains; `tensionctl check` shows the margins, and a slower design (a lower bandwidth, "
            "larger input weights) or `tensionctl tune` may help",)
