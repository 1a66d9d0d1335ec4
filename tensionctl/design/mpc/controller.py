"""Linear MPC of the whole line, offset-free, solved with OSQP in sparse form.

Model: the zero-order-hold discretisation of the exact linear model (design material, current
roll radii), in deviations ``x̃ = x - x_op``, ``ũ = u - u_op``, scaled so that every variable
is O(1) (states by their zone setpoint or the line speed, a carriage's position by its half-stroke,
inputs by their torque limit).
Offset-free tracking uses a constant state-disturbance model: each step estimates
``d̂ ← d̂ + β (x̃_k - A x̃_{k-1} - B ũ_{k-1} - d̂)`` from the measured state and predicts with
``x̃_{k+1} = A x̃_k + B ũ_k + d̂``; any constant model error or load is absorbed by ``d̂`` and
the tracked outputs settle on their references.  The tracked outputs are each zone's regulated
output (:meth:`Line.zone_output`: its load-cell tension, or the position ``x_<c>`` of the carriage
it holds) and the master's speed.  A carriage (a dancer, an accumulator) adds its position and
speed to the model's states (in its zone's place); its stroke (``stroke_band`` of it) is a soft
band like the tensions'.

On a damped web (``web.damping``) the model's tension states are the elastic tensions t_e and a
load cell reads ``t_e + c λ̇/λ``: the step maps the measurements to the state by the model's
measurement map, ``x̃ = C_y⁻¹ (y - y_op)`` (:func:`~tensionctl.design.lqr.measurement_map`),
and the tracking cost weighs the tracked outputs as the model's output rows give them (the
load cells' reading); the bands constrain the states (the elastic tensions, equal to the
reading in steady state).

QP over the horizon N (decision vector ``[x̃_1..x̃_N, ũ_0..ũ_{N-1}, ε]``)::

    min  Σ_k (C_y x̃_k - ỹ_ref)' Q_y (C_y x̃_k - ỹ_ref) + Σ_k Δũ_k' R_Δ Δũ_k + ρ Σ ε + ρ_2 ε'ε
    s.t. x̃_{k+1} = A x̃_k + B ũ_k + d̂,  x̃_0 measured
         |u| ≤ limit                            (hard, every step)
         band_lo - ε ≤ x / scale ≤ band_hi + ε   (soft: every span tension and roller speed,
                                                 every carriage's position (``stroke_band`` of its
                                                 stroke) and speed)
         ε ≥ 0

There are no bounds on the input's rate of change (it is weighed in the cost only).

Two solvers (``solver``), the same QP:

* ``daqp`` (default): the states are eliminated with the prediction matrices
  (``X = F_x x̃_0 + F_d d̂ + H U``, :func:`prediction_matrices`), leaving the inputs and the slacks
  as variables (:class:`CondensedQP`). Each step first tests whether the last step's active set
  is still optimal (its KKT system, affine in the step's data, solved with precomputed matrices:
  every inactive constraint holds and every active one's multiplier has the right sign; without
  an active band or torque limit this is the unconstrained law's region); if not, a compiled
  dual active-set solver (:mod:`._dual`, Goldfarb-Idnani on the precomputed ``W = A H⁻¹ A'``)
  starts from that active set and verifies its answer as the test does; where it gives none
  (an ill-conditioned or dependent active set, no numba), DAQP (a dual active-set solver)
  solves the condensed QP hot-started from its last active set. Either way the answer is a KKT
  point of the QP, exact to rounding.
* ``osqp``: the sparse QP above, solved by OSQP (ADMM) to its tolerance ``eps``. The constraint
  matrix and Hessian are built once; each step writes only the vectors that change into
  preallocated buffers (the equality right-hand side from x̃_0 and d̂, the linear cost from the
  reference and the last input), passes them to OSQP in one update and warm-starts: from the
  previous solution shifted one step along the horizon (primal and dual) when the state moved
  as that plan predicted, else from the previous solution as it is (see
  :meth:`MPCController._warm_start`).
"""

from __future__ import annotations

import functools
import importlib.util
import math
import time
from dataclasses import dataclass

import control
import numpy as np
import osqp
import scipy.sparse as sp

from ... import signals as sig
from ...line import Line
from ...linear import linearize
from ..base import Controller, DesignError, check_material, designs, numerics
from ..lqr import measurement_map
from .settings import MPCSettings, MPCSolver

__all__ = ["MPCController", "design_mpc", "MPCPrediction", "cvxpy_problem", "CondensedQP", "prediction_matrices"]

_CHECK_TERMINATION = 5
"""OSQP evaluates its termination criteria (same ``eps_abs``/``eps_rel``) every this many
iterations. Its default, 25, makes every warm-started solve last at least 25 iterations where 5 to
10 reach the tolerance; a check costs about half an iteration, so checking every iteration is no
faster than every 5th."""

_DENSE_LIMIT = 5e7
"""Most entries of the dense prediction matrix (horizon² × states × inputs, 400 MB) that
:meth:`MPCController.as_statespace` forms for margins and Bode plots; a longer horizon is refused at
design time, with the field to change, instead of exhausting memory later."""

_SHIFT_FACTOR = 0.5
"""The shifted warm start is taken only when it misses the new QP by less than this fraction of
what the unshifted one misses (see :meth:`MPCController._warm_start`)."""


def _shift_index(blocks: int, width: int) -> np.ndarray:
    """Indices that move ``blocks`` consecutive blocks of ``width`` entries one block earlier,
    repeating the last block (the shift of a trajectory along the horizon)."""
    idx = np.arange(blocks * width).reshape(blocks, width)
    return np.concatenate([idx[1:], idx[-1:]]).ravel()


_CONDENSED_LIMIT = 2e7
"""Most entries of the condensed QP's dense constraint matrix (rows × variables, 160 MB) for
``solver: daqp``; a larger problem is refused at design time, naming ``solver`` (``osqp`` keeps
the states and stays sparse) and the horizon that fits."""

_REGION_LIMIT = 2e9
"""Most multiply-adds (rows² × variables) spent forming the matrix ``W = A H⁻¹ A'`` of the
active-set test (:class:`CondensedQP`); above it DAQP solves every step (still exact)."""

_PRIMAL_TOL = 1e-9
"""Largest violation of a constraint that the active-set test and DAQP accept (scaled units:
fractions of a torque limit, of a tension setpoint or of the line speed)."""

_DUAL_TOL = 1e-10
"""Largest multiplier of the wrong sign the active-set test accepts (DAQP's own is 1e-12)."""

_REGIONS = 16
"""Active sets whose KKT matrices :class:`CondensedQP` keeps (the most recently used)."""

_DAQP_STATUS = {1: "solved", 2: "solved", -1: "primal infeasible", -2: "cycling", -3: "unbounded",
                -4: "maximum iterations reached", -5: "non-convex", -6: "overdetermined initial active set"}
"""DAQP's exit flags in OSQP's words (``solved`` is what the simulator counts as success)."""


def prediction_matrices(A: np.ndarray, B: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stacked predictions of ``x_{k+1} = A x_k + B u_k + d`` over ``horizon`` steps.

    Returns ``(Fx, Fd, H)`` with ``[x_1; ..; x_N] = Fx x_0 + Fd d + H [u_0; ..; u_{N-1}]``:
    block ``k`` of ``Fx`` is ``A^{k+1}``, of ``Fd`` is ``Σ_{j≤k} A^j``, and block ``(k, j)`` of
    ``H`` is ``A^{k-j} B`` for ``j ≤ k`` (zero above the diagonal).
    """
    n, m = B.shape
    N = horizon
    Fx, Fd = np.empty((N * n, n)), np.empty((N * n, n))
    col = np.empty((N * n, m))  # A^k B, k = 0..N-1
    power, total, AkB = np.eye(n), np.zeros((n, n)), B
    for k in range(N):
        total = total + power
        col[k * n : (k + 1) * n] = AkB
        power = A @ power
        Fx[k * n : (k + 1) * n] = power
        Fd[k * n : (k + 1) * n] = total
        AkB = A @ AkB
    H = np.zeros((N * n, N * m))
    for j in range(N):
        H[j * n :, j * m : (j + 1) * m] = col[: (N - j) * n]
    return Fx, Fd, H


def _region_test(MaT, ma, p, rows, bound, side, L, W, rlo, rhi, ZuT, zu, AH, ptol, dtol, a, r, lam, z):  # pragma: no cover
    """Whether the active set of a :class:`_Region` is optimal for data ``p``; the solution in
    ``z`` if so (``a``, ``r``, ``lam`` are work arrays). The matrices come transposed (``MaT`` is
    ``Ma'``; the rows of the symmetric ``W`` and of ``AH`` are the columns needed), so that every
    product is a sum of contiguous rows (vectorised without reordering any sum); the multipliers
    by the two triangular solves of ``W_SS``'s Cholesky factor ``L``. Plain Python, compiled with
    numba by :func:`_region_kernel`; the same arithmetic as :meth:`CondensedQP._test_numpy`."""
    n_p, nr = MaT.shape
    a[:] = ma
    for j in range(n_p):
        pj = p[j]
        for i in range(nr):
            a[i] += MaT[j, i] * pj
    nS = rows.shape[0]
    for k in range(nS):
        r[k] = a[rows[k]] - bound[k]
    for k in range(nS):  # L y = r
        acc = r[k]
        for j in range(k):
            acc -= L[k, j] * lam[j]
        lam[k] = acc / L[k, k]
    for k in range(nS - 1, -1, -1):  # L' λ = y
        acc = lam[k]
        for j in range(k + 1, nS):
            acc -= L[j, k] * lam[j]
        lam[k] = acc / L[k, k]
    for k in range(nS):
        if side[k] * lam[k] < -dtol:
            return False
    for k in range(nS):
        lk = lam[k]
        row = W[rows[k]]
        for i in range(nr):
            a[i] -= row[i] * lk
    for i in range(nr):
        if not (a[i] >= rlo[i] - ptol and a[i] <= rhi[i] + ptol):
            return False
    for k in range(nS):  # the active constraints hold with equality (not so on an ill-conditioned set)
        if not abs(a[rows[k]] - bound[k]) <= ptol:
            return False
    nz = z.shape[0]
    z[:] = zu
    for j in range(n_p):
        pj = p[j]
        for i in range(nz):
            z[i] += ZuT[j, i] * pj
    for k in range(nS):
        lk = lam[k]
        row = AH[rows[k]]
        for i in range(nz):
            z[i] -= row[i] * lk
    return True


@functools.cache
def _region_kernel():
    """:func:`_region_test` compiled (numba, cached on disk), or None without numba."""
    from ... import _jit

    return _jit.njit(_region_test) if _jit.available() else None


@functools.cache
def _dual_kernel():
    """:func:`._dual.dual_active_set` compiled (numba, cached on disk), or None without numba."""
    from ... import _jit
    from . import _dual

    return _dual.compiled(_jit.njit) if _jit.available() else None


@dataclass(frozen=True)
class _Region:
    """An active set's KKT system in the step's data ``p`` (see :class:`CondensedQP`)."""

    rows: np.ndarray  # active constraints (indices into the rows of A_all)
    bound: np.ndarray  # the bound each holds at (constant: rlo or rhi)
    side: np.ndarray  # +1 upper bound active (multiplier ≥ 0), -1 lower (≤ 0)
    L: np.ndarray  # Cholesky factor of W_SS (lower); W[S, :] and (A_all H⁻¹)[S, :] are read from the QP's


class CondensedQP:
    """The MPC's QP with the states eliminated, solved exactly (``solver: daqp``).

    Variables ``z = [ũ_0..ũ_{N-1}, ε]`` (scaled); the step's data ``p = [x̃_0, d̂, ũ_{-1}, ỹ_ref]``.
    The predicted states are ``X = C p + H U`` (:func:`prediction_matrices`; ``C = [Fx Fd 0 0]``),
    so the QP of :class:`MPCController` becomes::

        min ½ z' Hc z + (G p + g)' z
        s.t. z_lo ≤ z ≤ z_hi                       (torque limits; ε ≥ 0)
             band_lo ≤ C p + H U + E ε              (for every state and step; E stacks identities)
                       C p + H U - E ε ≤ band_hi

    with ``Hc = blockdiag(H' P_X H + P_U, P_ε)`` and ``G p + g`` the linear cost with the
    prediction substituted: the same minimiser as the sparse QP (the cost differs by a constant).
    All constraints together are ``rlo ≤ A_all z + C_all p ≤ rhi`` (``A_all = [I; H E; H -E]``).

    Each step first tests the last active set ``S`` (at start, ``ε ≥ 0`` alone: the unconstrained
    law): its KKT system gives ``λ = W_SS⁻¹ (a_S(p) - b_S)`` and ``z = z_u(p) - (H⁻¹ A')_S λ``
    with ``W = A_all Hc⁻¹ A_all'`` and ``a(p) = A_all z_u(p) + C_all p`` (``z_u`` the
    unconstrained minimiser), all precomputed; when every constraint holds (to
    :data:`_PRIMAL_TOL`), the active ones with equality (to the same: an ill-conditioned ``W_SS``
    can miss them, as a carriage held at its stroke band at every stage does, cond 1e9), and
    every multiplier has its sign (to :data:`_DUAL_TOL`), ``z`` is the QP's solution (the KKT
    conditions of a strictly convex QP). Otherwise the compiled dual active-set solver
    (:func:`._dual.dual_active_set`) solves it from ``S`` (its answer verified the same way),
    and where that gives no answer DAQP solves the QP hot-started from its last working set;
    the active set found becomes the next one tested (its KKT matrices kept for the
    :data:`_REGIONS` most recent sets) and the next dual solve's start.
    """

    def __init__(self, ctrl: "MPCController") -> None:
        import daqp

        n, m, N = ctrl.n, ctrl.m, ctrl.horizon
        nX, nU, nE = ctrl._sizes
        ny = len(ctrl.tracked)
        self.n, self.m, self.N, self.nz = n, m, N, nU + nE
        Fx, Fd, H = prediction_matrices(ctrl.As, ctrl.Bs, N)
        self.H = H
        n_p = 2 * n + m + ny
        self.C = np.zeros((nX, n_p))  # predicted states' dependence on p
        self.C[:, :n], self.C[:, n : 2 * n] = Fx, Fd
        # cost of the sparse QP: ½ X' PX X + ½ U' PU U + ½ ε' Pε ε + qX' X + qU' U + ρ Σ ε
        Px = ctrl.Cy_s.T @ ctrl.Qy @ ctrl.Cy_s  # one stage's block of P_X is 2 Px
        PXH = np.einsum("ij,kjl->kil", 2.0 * Px, H.reshape(N, n, nU)).reshape(nX, nU)
        PU = ctrl.P_qp[nX : nX + nU, nX : nX + nU].toarray()
        PE = ctrl.P_qp[nX + nU :, nX + nU :].toarray()
        Huu = H.T @ PXH + PU
        Hc = np.zeros((self.nz, self.nz))
        Hc[:nU, :nU] = 0.5 * (Huu + Huu.T)
        Hc[nU:, nU:] = PE
        self.Hc = Hc
        QX = np.zeros((nX, n_p))  # q_X = tile(ref_gain @ y_ref)
        QX[:, 2 * n + m :] = np.tile(ctrl._ref_gain, (N, 1))
        QU = np.zeros((nU, n_p))  # q of ũ_0 = rate_gain @ ũ_{-1}
        QU[:m, 2 * n : 2 * n + m] = ctrl._rate_gain
        PX_C = np.einsum("ij,kjl->kil", 2.0 * Px, self.C.reshape(N, n, n_p)).reshape(nX, n_p)
        self.G = np.zeros((self.nz, n_p))
        self.G[:nU] = H.T @ (PX_C + QX) + QU
        self.g = np.concatenate([np.zeros(nU), ctrl._q_eps])
        # constraints
        E = np.tile(np.eye(n), (N, 1))
        self.A_band = np.vstack([np.hstack([H, E]), np.hstack([H, -E])])
        lo, hi = ctrl.band
        off = ctrl.x_op / ctrl.scale
        self.z_lo = np.concatenate([ctrl._l_fixed[nX : nX + nU], np.zeros(nE)])
        self.z_hi = np.concatenate([ctrl._u_fixed[nX : nX + nU], np.full(nE, np.inf)])
        self.band_lo, self.band_hi = np.tile(lo - off, N), np.tile(hi - off, N)
        self.rlo = np.concatenate([self.z_lo, self.band_lo, np.full(nX, -np.inf)])
        self.rhi = np.concatenate([self.z_hi, np.full(nX, np.inf), self.band_hi])
        # DAQP's vectors (preallocated): f = G p + g; the bands' bounds move with C p
        self._f = self.g.copy()
        self._bl, self._bu = self.rlo.copy(), self.rhi.copy()
        self.model = daqp.Model()
        self.model.settings = {"primal_tol": _PRIMAL_TOL, "iter_limit": int(ctrl.settings.max_iter)}
        self._fill(np.zeros(n_p))
        flag, _ = self.model.setup(Hc, self._f, self.A_band, self._bu, self._bl)
        if flag < 0:
            raise DesignError(f"MPC: DAQP refused the condensed QP (exit flag {flag}); the line's model or the "
                              "weights are too ill-conditioned", "solver")
        # the active-set test's matrices
        L = np.linalg.cholesky(Hc)
        Linv = np.linalg.solve(L, np.eye(self.nz))
        self.Hinv = Linv.T @ Linv
        self.Zu = -self.Hinv @ self.G  # z_u(p) = Zu p + zu
        self.zu = -self.Hinv @ self.g
        nr = self.nz + 2 * nX
        self.regions_enabled = float(nr) ** 2 * self.nz <= _REGION_LIMIT
        self._regions: dict[bytes, _Region] = {}
        self._region: _Region | None = None
        if self.regions_enabled:
            A_all = np.vstack([np.eye(self.nz), self.A_band])
            self.AH = A_all @ self.Hinv  # (H⁻¹ A_all')'
            self.W = self.AH @ A_all.T
            C_all = np.vstack([np.zeros((self.nz, n_p)), self.C, self.C])
            self.Ma = A_all @ self.Zu + C_all  # a(p) = Ma p + ma
            self.ma = A_all @ self.zu
            self.MaT, self.ZuT = np.ascontiguousarray(self.Ma.T), np.ascontiguousarray(self.Zu.T)
            # the unconstrained law: ε ≥ 0 active, nothing else
            rows = np.arange(nU, self.nz)
            self._region = self._make_region(rows, -np.ones(nE))
            self._regions[self._key(rows, -np.ones(nE))] = self._region
        self._last_key = b""  # the active set of DAQP's last solve
        self._kernel = _region_kernel()
        # the compiled dual active-set solver (_dual.py), hot-started from the last active set
        self._dual = _dual_kernel() if self.regions_enabled else None
        if self._dual is not None:
            cap = min(nr, self.nz)
            self._as_rows, self._as_side = np.zeros(cap, np.int64), np.zeros(cap)
            self._as_n = nE
            self._as_rows[:nE], self._as_side[:nE] = np.arange(nU, self.nz), -1.0
            self._dual_work = (np.zeros((cap, cap)), np.zeros(cap), np.zeros(cap), np.zeros(cap), np.zeros(cap),
                               np.zeros(nr), np.zeros(nr), np.zeros(nr, np.int64))
            self._as_factored = False  # the work array L holds the factor of the kept set's W_SS
        self._kept_region: _Region | None = None  # the region whose active set the dual solve starts from
        self._a = np.empty(nr)
        self._r, self._lam = np.empty(nr), np.empty(nr)
        self.last_source = ""  # "region", "dual" or "daqp": how the last solve was found
        self.iterations = 0  # the dual solve's or DAQP's iterations in the last solve (0: the active-set test held)

    def _fill(self, p: np.ndarray) -> None:
        """DAQP's linear cost and bounds for data ``p``."""
        np.dot(self.G, p, out=self._f)
        self._f += self.g
        c = self.C @ p
        nz, nX = self.nz, len(c)
        np.subtract(self.band_lo, c, out=self._bl[nz : nz + nX])
        np.subtract(self.band_hi, c, out=self._bu[nz + nX :])

    def _make_region(self, rows: np.ndarray, side: np.ndarray) -> _Region | None:
        """The KKT matrices of active set ``rows`` (None when its constraints are dependent)."""
        rows = np.asarray(rows, dtype=np.intp)
        Wss = self.W[np.ix_(rows, rows)]
        try:
            L = np.linalg.cholesky(Wss)
        except np.linalg.LinAlgError:
            return None
        d = np.diag(L)
        if len(d) and d.min() < 1e-7 * d.max():  # nearly dependent: leave it to DAQP
            return None
        bound = np.where(side > 0, self.rhi[rows], self.rlo[rows])
        return _Region(rows, bound, side, L)

    def _test(self, region: _Region, p: np.ndarray) -> np.ndarray | None:
        """The solution if ``region``'s active set is optimal for data ``p``, else None."""
        if self._kernel is None:
            return self._test_numpy(region, p)
        z = np.empty(self.nz)
        ok = self._kernel(self.MaT, self.ma, p, region.rows, region.bound, region.side, region.L, self.W,
                          self.rlo, self.rhi, self.ZuT, self.zu, self.AH, _PRIMAL_TOL, _DUAL_TOL, self._a, self._r,
                          self._lam, z)
        return z if ok else None

    def _test_numpy(self, region: _Region, p: np.ndarray) -> np.ndarray | None:
        """:meth:`_test` in numpy (without numba)."""
        from scipy.linalg import cho_solve

        a = self.Ma @ p
        a += self.ma
        lam = cho_solve((region.L, True), a[region.rows] - region.bound)
        if not np.all(region.side * lam >= -_DUAL_TOL):  # (NaN fails)
            return None
        a -= lam @ self.W[region.rows]
        if not np.all((a >= self.rlo - _PRIMAL_TOL) & (a <= self.rhi + _PRIMAL_TOL)):
            return None
        if not np.all(np.abs(a[region.rows] - region.bound) <= _PRIMAL_TOL):  # ill-conditioned: λ inexact
            return None
        z = self.Zu @ p
        z += self.zu
        z -= lam @ self.AH[region.rows]
        return z

    def solve(self, p: np.ndarray, hot: bool = True) -> tuple[np.ndarray | None, str]:
        """The QP's solution ``z`` for data ``p`` (None if the solve failed) and the status.

        ``hot=False``: a cold start (no active-set test; DAQP from an empty working set).
        """
        self.iterations = 0
        if hot and self._region is not None:
            z = self._test(self._region, p)  # fails on non-finite data
            if z is not None:
                self.last_source = "region"
                if self._dual is not None and self._region is not self._kept_region:
                    self._keep_region_set(self._region)
                return z, "solved"
        if not np.all(np.isfinite(p)):
            self.last_source = ""
            return None, "non-finite data"
        if hot and self._dual is not None:
            z = self._solve_dual(p)
            if z is not None:
                return z, "solved"
        self._fill(p)
        if hot:
            self.model.update(f=self._f, bupper=self._bu, blower=self._bl)
        else:
            self.model.update(f=self._f, bupper=self._bu, blower=self._bl, sense=np.zeros(len(self._bu), np.int32))
        x, _, flag, info = self.model.solve()
        self.last_source = "daqp"
        self.iterations = int(info["iterations"])
        if flag < 1 or not np.all(np.isfinite(x)):
            return None, _DAQP_STATUS.get(flag, f"daqp exit flag {flag}")
        if self.regions_enabled:
            lam = info["lam"]
            self._next_region(lam, p, x)
            if self._dual is not None:
                self._keep_active_set(np.flatnonzero(lam), lam)
        return np.array(x), "solved"

    def _keep_region_set(self, region: _Region) -> None:
        """Start the next dual solve from ``region``'s active set, with its factor of ``W_SS``."""
        k = len(region.rows)
        self._kept_region = region
        if k <= len(self._as_rows):
            if not (k == self._as_n and np.array_equal(self._as_rows[:k], region.rows)
                    and np.array_equal(self._as_side[:k], region.side)):
                self._dual_work[0][:k, :k] = region.L  # the same rows in the same order
                self._as_factored = True
            self._as_n = k
            self._as_rows[:k], self._as_side[:k] = region.rows, region.side

    def _keep_active_set(self, rows: np.ndarray, lam: np.ndarray) -> None:
        """Start the next dual solve from active set ``rows`` (signed multipliers ``lam`` on
        all rows); a set larger than the solver's room is not kept (the last one stays)."""
        self._kept_region = None
        if len(rows) <= len(self._as_rows):
            self._as_factored = False
            self._as_n = len(rows)
            self._as_rows[: len(rows)] = rows
            self._as_side[: len(rows)] = np.where(lam[rows] > 0, 1.0, -1.0)

    def _solve_dual(self, p: np.ndarray) -> np.ndarray | None:
        """The compiled dual active-set solve (:mod:`._dual`) from the last active set; None
        when it gives no verified KKT point (DAQP then solves)."""
        from . import _dual

        L, lam, d, y, rhs, au, a, inS = self._dual_work
        S, side = self._as_rows.copy(), self._as_side.copy()
        z = np.empty(self.nz)
        code, n_act, its = self._dual(self.W, self.MaT, self.ma, self.AH, self.ZuT, self.zu, self.rlo,
                                      self.rhi, p, S, side, self._as_n, self._as_factored, _PRIMAL_TOL, _DUAL_TOL,
                                      4 * len(self.rlo), L, lam, d, y, rhs, au, a, inS, z)
        self._as_factored = code == _dual.OK  # else L is spoilt (the kept set stays)
        if code != _dual.OK:
            return None
        self._kept_region = None
        self.last_source, self.iterations = "dual", int(its)
        full = np.zeros(len(self.rlo))
        full[S[:n_act]] = lam[:n_act]
        self._as_n = int(n_act)
        self._as_rows[:], self._as_side[:] = S, side
        self._next_region(full, p, z)
        return z

    @staticmethod
    def _key(rows: np.ndarray, side: np.ndarray) -> bytes:
        return np.asarray(rows, np.intp).tobytes() + np.signbit(side).tobytes()

    def _next_region(self, lam: np.ndarray, p: np.ndarray, x: np.ndarray) -> None:
        """The region the next step tests: that of DAQP's active set (multipliers ``lam``) if
        its KKT matrices are kept, or built now when DAQP found the same set twice running (a
        set that changes every step, as the bounds' stage moves along the horizon in a
        transient, would cost a factorisation per step and never be tested again); else none."""
        rows = np.flatnonzero(lam)
        side = np.where(lam[rows] > 0, 1.0, -1.0)
        key = self._key(rows, side)
        region = self._regions.pop(key, None)
        if region is None and key == self._last_key:
            region = self._make_region(rows, side)
            # kept only if it reproduces DAQP's solution here (well-conditioned)
            if region is not None:
                z = self._test(region, p)
                if z is None or np.abs(z - x).max() > 1e3 * _PRIMAL_TOL:
                    region = None
        self._last_key = key
        self._region = region
        if region is not None:
            self._regions[key] = region  # the most recently used last
            while len(self._regions) > _REGIONS:
                self._regions.pop(next(iter(self._regions)))

    def states(self, p: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Predicted states ``X = C p + H U`` (scaled deviations, stacked) of solution ``z``."""
        return self.C @ p + self.H @ z[: self.H.shape[1]]


@dataclass(frozen=True)
class MPCPrediction:
    """The last solve's predicted trajectory (physical units, absolute).

    Attributes
    ----------
    x : ndarray (N, n_states)
        Predicted states x_1..x_N.
    u : ndarray (N, n_inputs)
        Planned inputs u_0..u_{N-1}.
    slack : ndarray (n_states,)
        Largest band violation of each state over the horizon (scaled units; 0 if none).
    status : str
        The solver's status (``solved`` on success, OSQP's words for the others).
    """

    x: np.ndarray
    u: np.ndarray
    slack: np.ndarray
    status: str


@dataclass(slots=True)
class _Solution:
    """The last successful QP solve (scaled): its initial state ``x0``, primal ``z``, dual ``y``
    (OSQP's; None for the condensed QP, whose ``z`` holds the inputs and slacks only and ``p`` its
    data, see :class:`CondensedQP`)."""

    x0: np.ndarray
    z: np.ndarray
    y: np.ndarray | None
    status: str
    p: np.ndarray | None = None


class MPCController(Controller):
    """Offset-free linear MPC (see the module docstring); build it with :func:`design_mpc`."""

    def __init__(self, settings: MPCSettings, line: Line, material) -> None:
        super().__init__(settings, line, material)
        self.horizon = settings.horizon
        Ts = settings.sample_time
        with numerics("MPC: zero-order-hold model of the line"):
            model = linearize(line, "exact", material=material)
            self.model = model
            dm = model.discretize(Ts)
        n, m = model.n_states, len(model.inputs)
        if not (np.all(np.isfinite(dm.Ad)) and np.all(np.isfinite(dm.Bd))):
            raise DesignError(f"MPC: the zero-order-hold model at sample time {Ts:g} s is not finite (a mode of "
                              "the line grows too fast over one sample)", "sample_time")
        dense = float(self.horizon) ** 2 * n * m
        if dense > _DENSE_LIMIT:
            raise DesignError(
                f"MPC: horizon {self.horizon} on a line of {n} states and {m} inputs makes the unconstrained "
                f"law's dense prediction matrix (horizon² × states × inputs = {dense:.3g} entries, which margins "
                f"and Bode plots need) larger than {_DENSE_LIMIT:.0e}; shorten the horizon to at most "
                f"{int(math.sqrt(_DENSE_LIMIT / (n * m)))}", "horizon")
        self.Ad, self.Bd = dm.Ad, dm.Bd[:, :m]
        self._built_radii = (line.unwind.radius, line.rewind.radius)
        self.n, self.m = n, m
        self.x_op = np.array([model.x_op[s] for s in model.states])
        self._layout = model.states
        self._measurement_names = self._layout + (sig.radius(line.unwind.name), sig.radius(line.rewind.name))
        tol = settings.relinearise  # how far each roll's radius may move before the model is rebuilt
        self._radius_tol = None if tol is None else tuple(
            tol * (roll.full_radius - roll.core_radius) for roll in (line.unwind, line.rewind))
        # tracked outputs: each zone's load cell (or the position of the carriage it holds), the
        # master's speed
        tracked = [line.zone_output(z).name for z in line.zones if line.zone_output(z) is not None]
        tracked.append(sig.speed(line.master))
        self.tracked = tuple(tracked)
        self.Cy = model.measurement_matrix(tracked)  # a selection of states on an elastic web
        self._y_op_tracked = np.array([self.x_op[model.states.index(name)] for name in tracked])
        mapped = measurement_map(line, material, model.states)
        self._meas_map = None if mapped is None else mapped[0]
        self.scale, self.band = _scales_and_bands(line, self.op, settings, model.states,
                                                  self.ff.speed_ratio)  # band in units of scale
        weight = {sig.SignalKind.TENSION: settings.tension_weight, sig.SignalKind.SPEED: settings.speed_weight,
                  sig.SignalKind.POSITION: settings.position_weight}
        self.Qy = np.diag([weight[sig.signal(t).kind] / self.scale[model.states.index(t)] ** 2 for t in tracked])
        self.Rd = np.diag(settings.input_rate_weight / self.limits**2)
        self.solver_kind = MPCSolver(settings.solver)
        if self.solver_kind is MPCSolver.DAQP:
            _check_condensed(settings, n, m)
        try:
            with numerics("MPC: QP set-up"):
                self._build()
        except (osqp.OSQPException, osqp.SolverError) as exc:
            raise DesignError(f"MPC: OSQP refused the QP ({exc or type(exc).__name__}); the line's model or the "
                              "weights are too ill-conditioned") from None
        self._reset_state()

    # ---------------------------------------------------------------- QP
    def _build(self) -> None:
        """Set up the QP in scaled variables: states / scale, inputs / torque limit (O(1))."""
        n, m, N = self.n, self.m, self.horizon
        Dx, Du = self.scale, self.limits
        self.As = self.Ad / Dx[:, None] * Dx[None, :]
        self.Bs = self.Bd / Dx[:, None] * Du[None, :]
        As, Bs = sp.csc_matrix(self.As), sp.csc_matrix(self.Bs)
        nX, nU, nE = N * n, N * m, n
        self._sizes = (nX, nU, nE)
        # equality: x̃_{k+1} - A x̃_k - B ũ_k = d̂ (k = 0: right-hand side A x̃_0 + d̂)
        Aeq = sp.hstack([
            sp.eye(nX) - sp.kron(sp.eye(N, k=-1), As),
            -sp.kron(sp.eye(N), Bs),
            sp.csc_matrix((nX, nE)),
        ])
        Ain_u = sp.hstack([sp.csc_matrix((nU, nX)), sp.eye(nU), sp.csc_matrix((nU, nE))])
        E = sp.kron(np.ones((N, 1)), sp.eye(n))
        Ain_lo = sp.hstack([sp.eye(nX), sp.csc_matrix((nX, nU)), E])
        Ain_hi = sp.hstack([sp.eye(nX), sp.csc_matrix((nX, nU)), -E])
        Aeps = sp.hstack([sp.csc_matrix((nE, nX + nU)), sp.eye(nE)])
        self.A_qp = sp.vstack([Aeq, Ain_u, Ain_lo, Ain_hi, Aeps], format="csc")
        lo, hi = self.band
        off = self.x_op / self.scale
        self._l_fixed = np.concatenate([
            np.zeros(nX), np.tile((-self.limits - self.u0) / Du, N), np.tile(lo - off, N),
            np.full(nX, -np.inf), np.zeros(nE),
        ])
        self._u_fixed = np.concatenate([
            np.zeros(nX), np.tile((self.limits - self.u0) / Du, N), np.full(nX, np.inf),
            np.tile(hi - off, N), np.full(nE, np.inf),
        ])
        # cost: tracking on x̃_k, rate Δũ_k = ũ_k - ũ_{k-1} (ũ_{-1} the last applied input)
        self.Cy_s = self.Cy * Dx[None, :]
        Px = self.Cy_s.T @ self.Qy @ self.Cy_s
        self.Rd_s = self.Rd * np.outer(Du, Du)
        D = sp.eye(N) - sp.eye(N, k=-1)  # first differences over the horizon
        Pu = sp.kron(D.T @ D, sp.csc_matrix(self.Rd_s))
        rho = self.settings.soft_penalty
        self.P_qp = sp.block_diag([sp.kron(sp.eye(N), 2.0 * sp.csc_matrix(Px)), 2.0 * Pu, 2e-2 * rho * sp.eye(nE)],
                                  format="csc")
        self._q_eps = np.full(nE, rho)
        # per-step vectors: preallocated; each step overwrites only the entries that change
        self._q = np.concatenate([np.zeros(nX + nU), self._q_eps])
        self._l, self._u = self._l_fixed.copy(), self._u_fixed.copy()
        self._ref_gain = -2.0 * self.Cy_s.T @ self.Qy  # q of every x̃_k = ref_gain @ ỹ_ref
        self._rate_gain = -2.0 * self.Rd_s  # q of ũ_0 = rate_gain @ ũ_{-1}
        self._y_op = self._y_op_tracked  # the tracked outputs at the operating point
        self._master_ratio = float(self.ff.speed_ratio[self.line.master_index])
        # shifted warm start: the last solution one step further along the horizon
        nC = self.A_qp.shape[0]
        self._shift_x = np.concatenate([_shift_index(N, n), nX + _shift_index(N, m), np.arange(nX + nU, nX + nU + nE)])
        self._shift_y = np.concatenate([
            _shift_index(N, n), nX + _shift_index(N, m), nX + nU + _shift_index(N, n),
            2 * nX + nU + _shift_index(N, n), np.arange(3 * nX + nU, nC),
        ])
        # cold start: x = 0 and the duals every solve has while no band binds (ε = 0 and its
        # bound's multiplier balancing the penalty ρ); the all-zero default leaves OSQP to find them
        self._cold_y = np.zeros(nC)
        self._cold_y[3 * nX + nU :] = -self._q_eps
        if not all(np.all(np.isfinite(a.data)) for a in (self.P_qp, self.A_qp)):
            raise DesignError("MPC: the QP's matrices are not finite (the line's model or the weights are too "
                              "ill-conditioned)")
        self._qp: CondensedQP | None = None  # built on the first step (designs that only analyse skip it)
        self._p = np.zeros(2 * n + m + len(self.tracked))  # the condensed QP's data, preallocated
        if self.solver_kind is not MPCSolver.OSQP:
            self.solver = None
            return
        self.solver = osqp.OSQP()
        self.solver.setup(
            self.P_qp, self._q.copy(), self.A_qp, self._l_fixed.copy(), self._u_fixed.copy(),
            eps_abs=self.settings.eps, eps_rel=self.settings.eps, max_iter=self.settings.max_iter,
            check_termination=_CHECK_TERMINATION, warm_starting=True, polishing=False, verbose=False,
        )

    def _fill_vectors(self, x0: np.ndarray, d: np.ndarray, u_last: np.ndarray, y_ref: np.ndarray) -> None:
        """Write the per-step entries of ``q``, ``l``, ``u`` into the preallocated buffers (the
        fixed entries were set once by :meth:`_build`); arguments as :meth:`qp_vectors`."""
        nX, n, m = self._sizes[0], self.n, self.m
        self._q[:nX].reshape(self.horizon, n)[:] = self._ref_gain @ y_ref
        self._q[nX : nX + m] = self._rate_gain @ u_last
        rhs = self._l[:nX].reshape(self.horizon, n)
        rhs[:] = d
        rhs[0] += self.As @ x0
        self._u[:nX] = self._l[:nX]

    def qp_vectors(
        self, x0: np.ndarray, d: np.ndarray, u_last: np.ndarray, y_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The QP's per-step vectors, as :meth:`step` passes them to OSQP.

        Parameters
        ----------
        x0 : ndarray (n_states,)
            Measured state deviation x̃_0, scaled (state / its scale).
        d : ndarray (n_states,)
            Disturbance estimate d̂, scaled like ``x0``.
        u_last : ndarray (n_inputs,)
            Last applied input deviation ũ_{-1}, scaled (torque / its limit).
        y_ref : ndarray (n_tracked,)
            Tracked-output reference deviation ỹ_ref, physical units (N, m/s).

        Returns
        -------
        q, l, u : ndarray
            Linear cost and constraint bounds (fresh copies).
        """
        self._fill_vectors(x0, d, u_last, y_ref)
        return self._q.copy(), self._l.copy(), self._u.copy()

    # ------------------------------------------------------------ control
    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self._measurement_names

    def _reset_state(self) -> None:
        self._x_prev: np.ndarray | None = None  # last measured x̃, scaled
        self._u_prev = np.zeros(self.m)  # last applied ũ, scaled
        self._d = np.zeros(self.n)  # disturbance estimate, scaled
        self._solution: _Solution | None = None  # last successful solve
        self._prediction: MPCPrediction | None = None

    @property
    def prediction(self) -> MPCPrediction | None:
        """The last successful solve's prediction (None before one); built on first access."""
        if self._prediction is None and self._solution is not None:
            z, status = self._solution.z, self._solution.status
            nX, nU, _ = self._sizes
            if self._solution.p is not None:  # the condensed QP: z = [U, ε], states predicted
                z = np.concatenate([self.qp.states(self._solution.p, z), z])
            self._prediction = MPCPrediction(
                x=z[:nX].reshape(self.horizon, self.n) * self.scale + self.x_op,
                u=z[nX : nX + nU].reshape(self.horizon, self.m) * self.limits + self.u0,
                slack=z[nX + nU :].copy(),
                status=status,
            )
        return self._prediction

    @property
    def qp(self) -> CondensedQP:
        """The condensed QP (``solver: daqp``), set up on first use."""
        if self._qp is None:
            if self.solver_kind is not MPCSolver.DAQP:
                raise AttributeError(f"controller {self.name!r} solves the sparse QP with {self.solver_kind.value}")
            with numerics("MPC: condensed QP set-up"):
                self._qp = CondensedQP(self)
        return self._qp

    def _y_ref(self, r: np.ndarray) -> np.ndarray:
        """Tracked-output reference deviation ỹ_ref (N, m/s) from a reference vector ``r``."""
        y = np.empty(len(r))
        y[:-1] = r[:-1]
        y[-1] = self._master_ratio * r[-1]
        y -= self._y_op
        return y

    def estimate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled ``(x̃_0, d̂)`` from a measured state ``x`` (absolute); updates the estimate."""
        xs = (x - self.x_op) / self.scale
        if self._x_prev is not None:
            innovation = xs - self.As @ self._x_prev - self.Bs @ self._u_prev - self._d
            self._d = self._d + self.settings.disturbance_gain * innovation
        self._x_prev = xs
        return xs, self._d

    # ------------------------------------------------------ re-linearising
    def _radii_moved(self, R0: float, Rn: float) -> bool:
        """Whether a roll radius moved by more than ``relinearise`` of its core-to-full range
        since the model was built."""
        tol = self._radius_tol
        if tol is None:
            return False
        return abs(R0 - self._built_radii[0]) > tol[0] or abs(Rn - self._built_radii[1]) > tol[1]

    def _at_radii(self, R0: float, Rn: float) -> "MPCController":
        """A fresh MPC of the same settings with its model at roll radii ``(R0, Rn)`` (clamped to
        [core, full]); its ``line`` is that line."""
        u, r = self.line.unwind, self.line.rewind
        R0 = min(max(float(R0), u.core_radius), u.full_radius)
        Rn = min(max(float(Rn), r.core_radius), r.full_radius)
        return MPCController(self.settings, self.line.with_radii({u.name: R0, r.name: Rn}), self.material)

    def _relinearise(self, R0: float, Rn: float) -> None:
        """Rebuild the model and the QP at radii ``(R0, Rn)``, keeping the controller's memory:
        the last measured state and the disturbance estimate (deviations of tensions and speeds,
        whose operating point does not depend on the radii) and the last applied input (its
        deviation re-expressed around the new steady input; before any step, the steady input
        there)."""
        fresh = self._at_radii(R0, Rn)
        u_last = self.u0 + self._u_prev * self.limits
        for key in ("Ad", "Bd", "As", "Bs", "model", "u0", "op", "ff", "A_qp", "P_qp", "_l_fixed", "_u_fixed", "_l",
                    "_u", "_q", "solver", "_qp", "_cold_y", "_built_radii"):
            setattr(self, key, getattr(fresh, key))
        # no step since the last reset: no input applied yet, start from the steady one here
        self._u_prev = np.zeros(self.m) if self._x_prev is None else (u_last - self.u0) / self.limits
        self._solution, self._prediction = None, None  # the new QP starts cold
        self.info.relinearised += 1

    def _values(self, values, names: tuple[str, ...]) -> np.ndarray:
        """:meth:`_vector`, without its checks for a float array of the right length (the fast
        path of a closed loop)."""
        if type(values) is np.ndarray and values.dtype == np.float64 and values.shape == (len(names),):
            return values
        return self._vector(values, names)

    def step(self, measurements, references, dt: float | None = None) -> np.ndarray:
        if dt is not None:
            self._dt(dt)
        y = self._values(measurements, self.measurement_names)
        r = self._values(references, self.reference_names)
        if self._radii_moved(y[-2], y[-1]):
            self._relinearise(y[-2], y[-1])
        x = y[:-2]
        if self._meas_map is not None:  # a damped web: the state from the load cells' t_e + c λ̇/λ
            x = self.x_op + self._meas_map @ (x - self.x_op)
        xs, d = self.estimate(x)
        if self.solver is None:
            return self._step_condensed(xs, d, r)
        self._fill_vectors(xs, d, self._u_prev, self._y_ref(r))
        solver = self.solver
        solver.update(q=self._q, l=self._l, u=self._u)
        self._warm_start(xs)
        t0 = time.perf_counter()
        res = solver.solve(raise_error=False)
        self.info.solve_time = time.perf_counter() - t0
        status = str(res.info.status)
        self.info.status = status
        z = res.x
        if status in ("solved", "solved inaccurate") and z is not None and np.all(np.isfinite(z)):
            nX = self._sizes[0]
            u0s = z[nX : nX + self.m].copy()
            self._solution = _Solution(x0=xs, z=z.copy(), y=res.y.copy(), status=status)
            self._prediction = None
        else:
            self.info.failed_steps += 1
            u0s = self._u_prev  # hold the last input
            self._solution = None  # the next solve starts cold
        u_sat, _ = self._saturate(self.u0 + u0s * self.limits)
        self._u_prev = (u_sat - self.u0) / self.limits
        return u_sat

    def _step_condensed(self, xs: np.ndarray, d: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The rest of :meth:`step` with the condensed QP (``solver: daqp``)."""
        n, m = self.n, self.m
        p = self._p
        p[:n], p[n : 2 * n], p[2 * n : 2 * n + m] = xs, d, self._u_prev
        p[2 * n + m :] = self._y_ref(r)
        qp = self.qp
        t0 = time.perf_counter()
        z, status = qp.solve(p)
        self.info.solve_time = time.perf_counter() - t0
        self.info.status = status
        if z is not None:
            u0s = z[:m]
            self._solution = _Solution(x0=xs, z=z, y=None, status=status, p=p.copy())
            self._prediction = None
        else:
            self.info.failed_steps += 1
            u0s = self._u_prev  # hold the last input
            self._solution = None
        u = self.u0 + u0s * self.limits
        u_sat = np.minimum(np.maximum(u, -self.limits), self.limits)
        info = self.info
        info.steps += 1
        if np.array_equal(u_sat, u):
            info.saturated = ()
        else:
            hit = u_sat != u
            info.saturated = tuple(n for n, h in zip(self.input_names, hit) if h)
            info.saturated_steps += 1
        self._u_prev = (u_sat - self.u0) / self.limits
        return u_sat

    def _warm_start(self, x0: np.ndarray) -> None:
        """Warm-start OSQP for the QP from state ``x0`` (scaled) with the better of two guesses.

        The last solution shifted one step along the horizon (primal and dual, the last stage
        repeated) is the right guess when the state moved as that plan predicted and the plan
        ends at rest; the last solution as it is (OSQP's own warm start, kept by not calling
        ``warm_start``) is the right one when the state barely moved. The shifted guess is taken
        when it misses the new constraints clearly less: the largest of ``|x̃_1 - x̃_0|`` and
        ``|x̃_N - x̃_{N-1}|`` (old plan) below ``_SHIFT_FACTOR`` times ``|x̃_0 - x̃_0^old|`` (scaled
        units). A finite horizon without terminal cost can keep planning a move it never makes;
        shifting such a plan every step costs ten times the iterations. Near steady state the
        unshifted guess lets the iterate keep converging from step to step (shifting there would
        leave each step's answer only just inside the tolerance, a small tracking offset).
        Without a previous solution: x = 0 and the duals of the unbound bands (``_cold_y``).
        """
        last = self._solution
        if last is None:
            self.solver.warm_start(x=np.zeros(self.A_qp.shape[1]), y=self._cold_y)
            return
        X = last.z[: self._sizes[0]].reshape(self.horizon, self.n)
        shifted_miss = max(np.abs(X[0] - x0).max(), np.abs(X[-1] - X[-2]).max()) if self.horizon > 1 else np.inf
        if shifted_miss < _SHIFT_FACTOR * np.abs(last.x0 - x0).max():
            self.solver.warm_start(x=last.z[self._shift_x], y=last.y[self._shift_y])

    def as_statespace(self, discrete: bool | None = None,
                      radii: tuple[float, float] | None = None) -> control.StateSpace:
        """The unconstrained MPC law (no active bounds) as a discrete linear system, deviations.

        Then the first move is linear: ``ũ_0 = -K_x x̃_0 - K_d d̂ + K_u ũ_{-1} + K_r ỹ_ref``.
        Controller states: the estimate d̂, the last measured x̃ and the last input ũ (scaled
        internally; inputs and outputs in physical units).  With ``radii``, the law of the MPC
        re-linearised there (``relinearise``): the model the controller would hold at those
        radii; without ``relinearise`` (null) the model stays at the design radii.
        """
        if discrete is False:
            raise ValueError("MPC is a discrete-time controller")
        if radii is not None and self.settings.relinearise is not None and not np.allclose(
                radii, self._built_radii, rtol=1e-12, atol=0.0):
            return self._at_radii(*radii).as_statespace()
        n, m, N = self.n, self.m, self.horizon
        nX, nU, nE = self._sizes
        # eliminate the dynamics: X = Fx x0 + Fd d + H U
        Fx, Fd, H = prediction_matrices(self.As, self.Bs, N)
        PX = self.P_qp[:nX, :nX].toarray()
        PU = self.P_qp[nX : nX + nU, nX : nX + nU].toarray()
        Hess = H.T @ PX @ H + PU
        # linear terms: q_X = Qr y_ref (stacked), q_U = Uq u_last (first block)
        Qr = np.tile(self._ref_gain, (N, 1))
        Uq = np.zeros((nU, m))
        Uq[:m] = self._rate_gain
        first = np.linalg.solve(Hess, np.hstack([H.T @ PX @ Fx, H.T @ PX @ Fd, Uq, H.T @ Qr]))[:m]
        Kx, Kd, Ku, Kr = (-first[:, :n], -first[:, n : 2 * n], -first[:, 2 * n : 2 * n + m], -first[:, 2 * n + m :])
        # ũ0 = Kx xs + Kd d + Ku u_prev + Kr yr  (scaled), with yr = R_sel δr / (C_y scale)
        beta = self.settings.disturbance_gain
        # controller state c = [d, x_prev, u_prev] (scaled); measurement xs = δx / scale
        Sx = np.diag(1.0 / self.scale)
        if self._meas_map is not None:  # measurements to the state: δx = C_y⁻¹ δy
            Sx = Sx @ self._meas_map
        nr = len(self.reference_names)
        Rsel = np.zeros((len(self.tracked), nr))
        Rsel[: nr - 1, : nr - 1] = np.eye(nr - 1)
        Rsel[-1, -1] = self.ff.speed_ratio[self.line.master_index]
        # d_new = (1-β) d + β (xs - As x_prev - Bs u_prev)
        Dd = np.hstack([(1 - beta) * np.eye(n), -beta * self.As, -beta * self.Bs])
        Ddx = beta * Sx
        # u (scaled) = Kx xs + Kd d_new + Ku u_prev + Kr yr
        Cu = Kd @ Dd + np.hstack([np.zeros((m, 2 * n)), Ku])
        Du_x = Kx @ Sx + Kd @ Ddx
        Du_r = Kr @ Rsel
        L = np.diag(self.limits)
        A = np.vstack([Dd, np.zeros((n, 2 * n + m)), Cu])
        B = np.vstack([np.hstack([Ddx, np.zeros((n, nr))]), np.hstack([Sx, np.zeros((n, nr))]), np.hstack([Du_x, Du_r])])
        C = L @ Cu
        D = L @ np.hstack([Du_x, Du_r])
        return control.ss(
            A, B, C, D, self.sample_time,
            states=[f"d_{s}" for s in self._layout] + [f"xprev_{s}" for s in self._layout]
            + [f"uprev_{u}" for u in self.input_names],
            inputs=list(self._layout) + list(self.reference_names),
            outputs=list(self.input_names),
            name=self.name,
        )


def _scales_and_bands(line: Line, op, settings: MPCSettings, states: tuple[str, ...],
                      speed_ratio: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Each state's scale and its soft band (``lo ≤ x / scale ≤ hi``, absolute).

    Tensions scale by their zone's setpoint (a zone that holds its carriage has none: the span's
    steady tension), band ``tension_band``; roller speeds by the line speed, band ``speed_band``
    times the roller's speed ratio; a carriage's position by its half-stroke ``h``, band
    ``stroke_band`` of it either side of the stroke's middle (``stroke_band`` 1: the end stops
    ``[x_min, x_max]``); a carriage's speed by the line speed, band
    ``±speed_band[1]`` of it (a loose bound, as the rollers' upper one).
    """
    scale_of_span = {}
    for z in line.zones:
        for j in z.spans:
            name = line.spans[j].name
            scale_of_span[name] = line.spans[z.setpoint_span].tension if z.setpoint_span is not None else op.tension[name]
    carriage = {c.name: c for c in line.carriages}
    n = len(states)
    scale, lo, hi = np.empty(n), np.empty(n), np.empty(n)
    for i, name in enumerate(states):
        s = sig.signal(name)
        if s.kind is sig.SignalKind.TENSION:
            scale[i] = scale_of_span[s.element]
            lo[i], hi[i] = settings.tension_band
        elif s.kind is sig.SignalKind.SPEED:
            ratio = speed_ratio[line.roller_index(s.element)]
            scale[i] = line.speed
            lo[i], hi[i] = settings.speed_band[0] * ratio, settings.speed_band[1] * ratio
        elif s.kind is sig.SignalKind.POSITION:
            x_min, x_max = carriage[s.element].stroke
            half, middle = 0.5 * (x_max - x_min), 0.5 * (x_max + x_min)
            scale[i] = half
            lo[i], hi[i] = (middle - settings.stroke_band * half) / half, (middle + settings.stroke_band * half) / half
        else:  # a carriage's speed
            scale[i] = line.speed
            lo[i], hi[i] = -settings.speed_band[1], settings.speed_band[1]
    return scale, (lo, hi)


def _check_condensed(settings: MPCSettings, n: int, m: int) -> None:
    """Refuse ``solver: daqp`` when DAQP is not installed or the condensed QP is too large."""
    if importlib.util.find_spec("daqp") is None:
        raise DesignError("MPC: solver 'daqp' is not installed (pip install daqp); or choose solver: osqp", "solver")
    N = settings.horizon
    entries = 2.0 * N * n * (N * m + n)
    if entries > _CONDENSED_LIMIT:
        fits = int(math.sqrt(_CONDENSED_LIMIT / (2.0 * n * m)))
        raise DesignError(
            f"MPC: horizon {N} on a line of {n} states and {m} inputs makes the condensed QP's constraint matrix "
            f"{entries:.3g} entries (more than {_CONDENSED_LIMIT:.0e}); choose solver: osqp (sparse) or a horizon "
            f"of at most about {fits}", "solver")


@designs
def design_mpc(settings: MPCSettings, line: Line) -> MPCController:
    """Build the MPC (its QP is set up once here), with ``guard_margins`` raising its input-change
    weight until its unconstrained law keeps 6 dB and 30° at every actuator (:mod:`.guard`)."""
    from .guard import guarded

    material = check_material(line, settings.material)
    return guarded(settings, line, material, lambda s: MPCController(s, line, material))


def cvxpy_problem(controller: MPCController):
    """The same QP written with cvxpy, with DPP parameters for the vectors that change per
    step, for cross-checks and benchmarks (same scaled variables as the OSQP problem).

    Returns ``(problem, params, variables)``: ``params`` a dict of cvxpy Parameters ``x0``,
    ``d``, ``u_last``, ``y_ref`` (scaled, as :meth:`MPCController.qp_vectors` takes them) and
    ``variables`` the tuple ``(X, U, eps)`` with X of shape (N, n), U of shape (N, m).
    """
    import cvxpy as cp

    c = controller
    N, n, m = c.horizon, c.n, c.m
    X, U, eps = cp.Variable((N, n)), cp.Variable((N, m)), cp.Variable(n)
    par = {"x0": cp.Parameter(n), "d": cp.Parameter(n), "u_last": cp.Parameter(m), "y_ref": cp.Parameter(len(c.tracked))}
    lo, hi = c.band
    off = c.x_op / c.scale
    Lq = np.linalg.cholesky(c.Qy)
    Lr = np.linalg.cholesky(c.Rd_s)
    cons, cost = [eps >= 0], 0
    for k in range(N):
        prev = par["x0"] if k == 0 else X[k - 1]
        cons.append(X[k] == c.As @ prev + c.Bs @ U[k] + par["d"])
        cons += [U[k] >= (-c.limits - c.u0) / c.limits, U[k] <= (c.limits - c.u0) / c.limits]
        cons += [X[k] + eps >= lo - off, X[k] - eps <= hi - off]
        du = U[k] - (par["u_last"] if k == 0 else U[k - 1])
        cost += cp.sum_squares(Lq.T @ (c.Cy_s @ X[k] - par["y_ref"])) + cp.sum_squares(Lr.T @ du)
    rho = c.settings.soft_penalty
    cost += rho * cp.sum(eps) + 1e-2 * rho * cp.sum_squares(eps)
    return cp.Problem(cp.Minimize(cost), cons), par, (X, U, eps)
