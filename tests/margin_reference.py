"""Loop-at-a-time gain and phase margins from closed-loop eigenvalues only (no frequency response).

An independent reference for :func:`tensionctl.analysis.loops.loop_report` and
:func:`tensionctl.analysis.margins.loop_margins`: it shares nothing with their crossing search
(no grid in frequency, no ``L(jω)``, no special treatment of ``ω = 0`` or of the Nyquist point
``z = -1``), so a crossing that the frequency search leaves out cannot be left out here.

A multiplier ``c`` is inserted at plant input ``i`` only, with every other loop closed: with
``G = diag(1, .., c, .., 1)`` (``c`` at ``i``) the closed loop of

    plant       x⁺ (or ẋ) = A x + B u,   y = Cm x
    controller  ξ⁺ (or ξ̇) = Ak ξ + Bk y,  u = Ck ξ + Dk y

with ``u`` replaced by ``G u`` in the feedback path has the state matrix

    M(c) = [[A + B G Dk Cm, B G Ck], [Bk Cm, Ak]]

written out here from the :class:`LoopModel` matrices (tensionctl's ``closed_matrices`` is not
used).  ``M`` is affine in ``c``: ``M(c) = M(0) + c (M(1) - M(0))``, both ends from the formula
above.  The loop is stable when every eigenvalue of ``M(c)`` has a negative real part
(continuous) or lies inside the unit circle (sampled).

* Gain margin: ``c = k`` real, scanned up from 1 by ``K_MAX_DB`` (80 dB) and down by as much on a
  geometric grid (:func:`gain_grid`); the first unstable point is refined by bisection in
  ``log k`` to ``DB_TOL``; ``GM = min(20 log10 k_up, -20 log10 k_down)`` (inf when the loop
  stays stable over the whole range).
* Phase margin: ``c = e^{-jφ}`` (and ``e^{+jφ}``), ``φ`` from 0 to 180° in ``PHASE_STEP``
  steps, the first unstable point refined by bisection to ``DEG_TOL``; ``PM`` the smaller over
  the signs scanned (inf when never unstable).  ``M(e^{+jφ})`` is the complex conjugate of
  ``M(e^{-jφ})`` (``M(0)``, ``M(1)`` are real), so the two spectra are conjugate and both scans
  stop at the same ``φ`` (a lag at ``+ω`` is a lead at ``-ω``: one sign already covers
  crossovers of either phase).  :func:`eigen_margins` scans ``e^{-jφ}`` only by default (the
  complex eigenvalue problems are the bulk of the cost) and checks the other sign at the
  bracket it ends on: stable just below ``PM``, unstable at it; ``signs=(-1, 1)`` scans both.

Narrow unstable windows: a window of gain (or phase) narrower than the scan step could be
stepped over.  Such a window needs two crossings of the stability boundary close together (two
phase crossovers whose ``|L|`` differ by less than the step, or two gain crossovers whose
phases do), and only a window before the first instability found matters.  The gain step is
0.05 dB within 20 dB of ``k = 1``, where the margins that designs are held to lie (2-20 dB);
beyond, it is 0.25 dB (a missed window would have to be narrower than that and more than 20 dB
away, where a margin is no design limit; the fine step all the way out would double the cost).
The phase step is 0.25°.  Besides, every sampled local minimum of the stability distance
(``-max Re λ``, or ``1 - max |z|``) that comes within ``WINDOW_PROBE`` of the boundary,
relative to the distance at ``c = 1``, is searched (golden section) between its neighbours for
a dip across the boundary.  A window missed anyway makes the reference margin *larger* than
the true one, never smaller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

K_MAX_DB = 80.0
"""Gain scan range, dB either way (k from 1e-4 to 1e4)."""
FINE_DB = 20.0
"""Within this many dB of k = 1 the gain grid steps by ``FINE_STEP_DB``."""
FINE_STEP_DB = 0.05
COARSE_STEP_DB = 0.25
"""Gain grid step beyond ``FINE_DB`` (out to ``K_MAX_DB``)."""
PHASE_STEP = 0.25
"""Phase grid step, degrees."""
DB_TOL = 1e-3
DEG_TOL = 1e-3
WINDOW_PROBE = 0.05
"""Local minima of the stability distance below this fraction of its value at c = 1 are probed."""
_CHUNK = 40
"""Grid points per batched eigenvalue call (the scan stops at the first unstable chunk)."""


def closed_matrix(lm, g: np.ndarray) -> np.ndarray:
    """``[[A + B G Dk Cm, B G Ck], [Bk Cm, Ak]]`` with ``G = diag(g)`` (``g`` real or complex,
    one multiplier per plant input)."""
    BG = lm.B * np.asarray(g)[None, :]
    top = np.hstack([lm.A + BG @ lm.Dk @ lm.Cm, BG @ lm.Ck])
    bottom = np.hstack([lm.Bk @ lm.Cm, lm.Ak])
    return np.vstack([top, bottom])


class EigenLoop:
    """The closed loop with a multiplier ``c`` at plant input ``i`` (every other loop closed)."""

    def __init__(self, lm, i: int):
        m = len(lm.inputs)
        g = np.ones(m)
        g[i] = 0.0
        self.M0 = closed_matrix(lm, g)
        g[i] = 1.0
        self.M1 = closed_matrix(lm, g)
        self.D = self.M1 - self.M0
        self.discrete = bool(lm.dt)
        self.name = lm.inputs[i]

    def matrices(self, c: np.ndarray) -> np.ndarray:
        c = np.asarray(c)
        return self.M0[None] + c[:, None, None] * self.D[None]

    def distance(self, c: np.ndarray) -> np.ndarray:
        """Stability distance at each multiplier ``c`` (shape (K,)): ``-max Re λ`` (continuous)
        or ``1 - max |z|`` (sampled); > 0 is stable."""
        ev = np.linalg.eigvals(self.matrices(c))
        if self.discrete:
            return 1.0 - np.abs(ev).max(axis=1)
        return -ev.real.max(axis=1)

    def nominal_distance(self) -> float:
        ev = np.linalg.eigvals(self.M1)
        return float(1.0 - np.abs(ev).max()) if self.discrete else float(-ev.real.max())

    @property
    def stable(self) -> bool:
        return self.nominal_distance() > 0.0


def gain_grid() -> np.ndarray:
    """Gain changes scanned away from k = 1, dB (> 0, increasing): ``FINE_STEP_DB`` steps to
    ``FINE_DB``, then ``COARSE_STEP_DB`` steps to ``K_MAX_DB``."""
    fine = np.arange(1, int(round(FINE_DB / FINE_STEP_DB)) + 1) * FINE_STEP_DB
    coarse = FINE_DB + np.arange(1, int(round((K_MAX_DB - FINE_DB) / COARSE_STEP_DB)) + 1) * COARSE_STEP_DB
    return np.concatenate([fine, coarse])


def _bisect(stable_at, good: float, bad: float, tol: float) -> float:
    """Boundary between a stable parameter ``good`` and an unstable ``bad``, to ``tol``: the
    first unstable value (upper end of the final bracket)."""
    while abs(bad - good) > tol:
        mid = 0.5 * (good + bad)
        if stable_at(mid):
            good = mid
        else:
            bad = mid
    return bad


def _golden_min(f, a: float, b: float, iters: int = 30) -> tuple[float, float]:
    """Smallest value of ``f`` found by golden-section search on [a, b] and where."""
    r = (math.sqrt(5) - 1) / 2
    x1, x2 = b - r * (b - a), a + r * (b - a)
    f1, f2 = f(x1), f(x2)
    for _ in range(iters):
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - r * (b - a)
            f1 = f(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + r * (b - a)
            f2 = f(x2)
    return (f1, x1) if f1 <= f2 else (f2, x2)


def _first_unstable(distance_of, params: np.ndarray, d0: float, tol: float) -> float:
    """First parameter of the increasing ``params`` (scanned from a stable start ``p = 0`` with
    distance ``d0``) at which the loop is unstable, refined to ``tol``; inf if none.

    ``distance_of(p)`` takes an array of parameters and returns the stability distances."""
    prev_p, prev_d = 0.0, np.array([d0])
    grid = np.concatenate([[0.0], params])
    dist = np.empty(0)
    for start in range(0, len(params), _CHUNK):
        chunk = params[start:start + _CHUNK]
        d = distance_of(chunk)
        dist = np.concatenate([dist, d])
        bad = np.nonzero(d <= 0.0)[0]
        if bad.size:
            j = start + int(bad[0]) + 1  # index in grid
            # a window hidden between earlier samples would come first: probe those too
            hidden = _probe_windows(distance_of, grid[:j + 1], np.concatenate([[d0], dist[:j]]), d0)
            if hidden is not None:
                lo, hi = hidden
            else:
                lo, hi = grid[j - 1], grid[j]
            return _bisect(lambda p: distance_of(np.array([p]))[0] > 0.0, lo, hi, tol)
    hidden = _probe_windows(distance_of, grid, np.concatenate([[d0], dist]), d0)
    if hidden is not None:
        return _bisect(lambda p: distance_of(np.array([p]))[0] > 0.0, hidden[0], hidden[1], tol)
    return math.inf


def _probe_windows(distance_of, grid: np.ndarray, dist: np.ndarray, d0: float) -> tuple[float, float] | None:
    """The first unstable window hidden between samples near a sampled local minimum of the
    stability distance, as a (stable, unstable) parameter bracket; None if none found."""
    if len(grid) < 3:
        return None
    inner = np.arange(1, len(grid) - 1)
    local = inner[(dist[inner] <= dist[inner - 1]) & (dist[inner] <= dist[inner + 1])
                  & (dist[inner] > 0.0) & (dist[inner] < WINDOW_PROBE * abs(d0))]
    for j in local:
        f = lambda p: float(distance_of(np.array([p]))[0])  # noqa: E731
        for a, b in ((grid[j - 1], grid[j]), (grid[j], grid[j + 1])):
            val, at = _golden_min(f, a, b)
            if val <= 0.0:
                return a, at
    return None


@dataclass(frozen=True)
class EigenMargins:
    gain_margin_db: float
    gain_margin_up_db: float
    gain_margin_down_db: float
    phase_margin_deg: float
    phase_margin_by_sign: tuple[float, ...]
    stable: bool


def gain_margins(loop: EigenLoop) -> tuple[float, float]:
    """(up, down) gain margins in dB (inf beyond ``K_MAX_DB``)."""
    d0 = loop.nominal_distance()
    grid = gain_grid()
    up = _first_unstable(lambda db: loop.distance(10.0 ** (db / 20.0)), grid, d0, DB_TOL)
    down = _first_unstable(lambda db: loop.distance(10.0 ** (-db / 20.0)), grid, d0, DB_TOL)
    return up, down


def phase_margin_sign(loop: EigenLoop, sign: int) -> float:
    """First φ (degrees, up to 180) at which ``c = e^{sign j φ}`` destabilises; inf if none."""
    d0 = loop.nominal_distance()
    grid = np.arange(1, int(round(180.0 / PHASE_STEP)) + 1) * PHASE_STEP
    return _first_unstable(lambda deg: loop.distance(np.exp(sign * 1j * np.radians(deg))), grid, d0, DEG_TOL)


def _rotation_stable(loop: EigenLoop, deg: float, sign: int) -> bool:
    return bool(loop.distance(np.array([np.exp(sign * 1j * math.radians(deg))]))[0] > 0.0)


def eigen_margins(lm, i: int, signs: tuple[int, ...] = (-1,)) -> EigenMargins:
    """Gain and phase margins at plant input ``i`` of the loop model ``lm`` (every other loop
    closed), from closed-loop eigenvalues.  Margins are computed only when the nominal loop is
    stable (else nan).

    ``signs``: the rotations ``e^{sign jφ}`` scanned for the phase margin; with one sign the
    other is checked at the final bracket (see the module docstring)."""
    loop = EigenLoop(lm, i)
    if not loop.stable:
        return EigenMargins(math.nan, math.nan, math.nan, math.nan, (), False)
    up, down = gain_margins(loop)
    pms = tuple(phase_margin_sign(loop, s) for s in signs)
    pm = min(pms)
    if len(set(signs)) == 1 and math.isfinite(pm):
        other = -signs[0]
        if not (_rotation_stable(loop, pm - 2 * DEG_TOL, other) and not _rotation_stable(loop, pm, other)):
            raise AssertionError(f"{loop.name}: e^(+-j phi) disagree at phi = {pm:.4f} deg "
                                 "(conjugate spectra expected)")
    return EigenMargins(min(up, down), up, down, pm, pms, True)
