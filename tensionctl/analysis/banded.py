"""Input sensitivity of a long line from the banded structure of its loop (block-tridiagonal
recursions, batched over frequencies).

With the plant inputs ``w`` as extra unknowns, the loop is one sparse matrix

    ``M(z) = [[zI - A_ol, B_ol], [C_ol, I]]``,  ``A_ol = [[A, 0], [Bk Cm, Ak]]``,
    ``B_ol = [B; 0]``,  ``C_ol = [Dk Cm, Ck]``  (``u = C_ol x_ol``: positive feedback),

whose Schur complement on the ``w`` block is the return difference ``I + L = I - C_ol (zI -
A_ol)⁻¹ B_ol``, so that ``S = (I + L)⁻¹`` is the ``w`` block of ``M⁻¹`` (``det M = det(zI -
A_cl)``: ``M`` is regular wherever the closed loop has no pole).  A chain of zones couples only
neighbours; the zero-order hold spreads that over a few states (its entries fall off faster than
exponentially), so that with the entries below ``_DROP`` of their row dropped and the unknowns in
reverse Cuthill-McKee order ``M`` is banded (half-bandwidth 15 of 601 unknowns at 101 zones), and
block tridiagonal in blocks of that size.  Then

* ``S_ii`` (every ``i``) are diagonal entries of ``M⁻¹``: the recursive Green's function
  (forward ``g_k = (M_kk - M_k,k-1 g_k-1 M_k-1,k)⁻¹``, backward ``G_kk = g_k + g_k M_k,k+1
  G_k+1,k+1 M_k+1,k g_k``), O(N b³) for N blocks of b (at 101 zones about 0.8 M complex
  multiply-adds per frequency, against 5 M for the open-loop modal product and the inversion);
* the full ``S`` is ``M⁻¹ E_w`` on the ``w`` rows (block forward and back substitution with the
  ``m`` unit columns, O(N b² m)).

Each is a few batched (F, b, b) LAPACK and BLAS calls per block.  No pivoting between blocks (LU
with partial pivoting within each), so the evaluator checks itself on the
loop matrix with every entry kept at two frequencies (one step of iterative refinement) and is
not used when that finds an error above ``_CHECK_RTOL`` (``usable``).
"""

from __future__ import annotations

import math

import numpy as np

from .loop_model import LoopModel

__all__ = ["BandedSensitivity"]

_DROP = 1e-17
"""Entries of the loop matrix below this fraction of the largest entry of their row (or of 1,
the scale of ``zI``) are dropped: a row-wise relative perturbation below 1e-15."""
_MAX_BLOCK_SHARE = 0.25
"""Largest half-bandwidth, as a share of the unknowns, for which the block recursion pays."""
_CHECK_RTOL = 1e-9
"""Largest error of ``S`` against dense solves at the check frequencies (max-norm relative to
``max(1, |S|)``; and of each ``S_ii`` relative to ``|S_ii|``)."""
_CHUNK = 32
"""Frequencies per batched diagonal sweep (the N × chunk × b × b work arrays stay a few MB)."""
_CHUNK_FULL = 16
"""Frequencies per batched sweep for the full ``S`` (its chains N × chunk × b × m: a few MB)."""


class BandedSensitivity:
    """Input sensitivity ``S(ω) = (I + L(ω))⁻¹`` at the plant inputs, every loop closed, from the
    block-tridiagonal loop matrix (module docstring).  Same interface as
    :class:`.sensitivity.PlantModalSensitivity`.

    Parameters
    ----------
    lm : LoopModel
        Plant and controller (``A``, ``B``: the sampled plant for sampled loops).
    poles : ndarray, optional
        Closed-loop poles (for the check frequency nearest the stability boundary; without them
        a fixed frequency in the band is checked instead).
    check : bool
        Check against dense solves (False: only for tests that compare it themselves).

    Attributes
    ----------
    usable : bool
        Banded enough to pay (half-bandwidth at most ``_MAX_BLOCK_SHARE`` of the unknowns) and
        its error estimated below ``_CHECK_RTOL`` at the check frequencies (:meth:`_check`).  When False no
        evaluation may be made.
    block : int
        Block size (the half-bandwidth), 0 when not banded.
    error : float
        Largest error found at the check frequencies (inf if not checked).
    """

    def __init__(self, lm: LoopModel, poles: np.ndarray | None = None, check: bool = True):
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        self.dt, self.m = lm.dt, len(lm.inputs)
        self.usable, self.block, self.error = False, 0, math.inf
        n, nk, m = lm.A.shape[0], lm.Ak.shape[0], self.m
        self._lm, self._poles = lm, poles
        self._n_plant = n
        self._groups = len(np.unique(np.round(np.linalg.eigvals(lm.Ak), 12))) if nk else 0
        A_ol = np.block([[lm.A, np.zeros((n, nk))], [lm.Bk @ lm.Cm, lm.Ak]])
        B_ol = np.vstack([lm.B, np.zeros((nk, m))])
        C_ol = np.hstack([lm.Dk @ lm.Cm, lm.Ck])
        # M(z) = z E - K:  K = [[A_ol, -B_ol], [-C_ol, -I]]
        K_all = np.block([[A_ol, -B_ol], [-C_ol, -np.eye(m)]])
        K = K_all
        na = K.shape[0]
        E = np.r_[np.ones(n + nk), np.zeros(m)]
        scale = np.maximum(np.abs(K).max(axis=1), E)
        K = np.where(np.abs(K) > _DROP * scale[:, None], K, 0.0)
        pattern = csr_matrix((K != 0) | np.eye(na, dtype=bool))
        perm = np.asarray(reverse_cuthill_mckee(csr_matrix(pattern + pattern.T), symmetric_mode=True))
        r, c = np.nonzero(K[np.ix_(perm, perm)])
        b = max(1, int(np.abs(r - c).max(initial=0)))
        if b > _MAX_BLOCK_SHARE * na:
            return
        N = -(-na // b)
        size = N * b
        Kp = np.zeros((size, size))
        Kp[:na, :na] = K[np.ix_(perm, perm)]
        K_full = np.zeros((size, size))
        K_full[:na, :na] = K_all[np.ix_(perm, perm)]
        Ep = np.r_[E[perm], np.ones(size - na)]  # padding: M = z there, decoupled
        blocks = np.arange(N) * b
        self._Kd = np.stack([Kp[s:s + b, s:s + b] for s in blocks])
        self._Mu = -np.stack([Kp[s:s + b, s + b:s + 2 * b] for s in blocks[:-1]])  # M_k,k+1
        self._Ml = -np.stack([Kp[s + b:s + 2 * b, s:s + b] for s in blocks[:-1]])  # M_k+1,k
        self._Ed = np.stack([np.diag(Ep[s:s + b]) for s in blocks])
        self._Ep = Ep
        self._wpos = np.argsort(perm)[n + nk:]  # position of plant input i in the blocked order
        self._Ew = np.zeros((size, m))
        self._Ew[self._wpos, np.arange(m)] = 1.0
        blk, loc = np.divmod(self._wpos, b)
        mw = int(np.bincount(blk, minlength=N).max(initial=0))
        self._wloc = np.zeros((N, mw), int)  # local rows of each block's plant inputs (padded with 0)
        slot = np.empty(m, int)
        for k in range(N):
            at = np.nonzero(blk == k)[0]
            slot[at] = np.arange(at.size)
            self._wloc[k, :at.size] = loc[at]
        self._wslot = blk * mw + slot  # plant input i in the (N mw) stack of the blocks' input rows
        self._N, self.block = N, b
        if not check:
            self.usable = True
            return
        self.error = self._check(K_full)
        self.usable = self.error <= _CHECK_RTOL

    # -- the recursions ------------------------------------------------------------------------------

    def _z(self, w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, float)
        return np.exp(1j * w * self.dt) if self.dt else 1j * w

    def _forward(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g_k`` (N, F, b, b) and ``M_k+1,k g_k`` (N - 1, F, b, b) at the points ``z``; a point
        where a pivot block is singular gets nan (``S`` there: nan)."""
        N, b, F = self._N, self.block, len(z)
        g = np.empty((N, F, b, b), complex)
        Y = np.empty((max(N - 1, 0), F, b, b), complex)
        for k in range(N):
            D = z[:, None, None] * self._Ed[k] - self._Kd[k]
            if k:
                D -= Y[k - 1] @ self._Mu[k - 1]
            g[k] = _inv(D)
            if k < N - 1:
                np.matmul(self._Ml[k], g[k], out=Y[k])
        return g, Y

    def _diagonal(self, z: np.ndarray) -> np.ndarray:
        """``S_ii`` at the points ``z`` (F,), shape (F, m)."""
        N, b, F = self._N, self.block, len(z)
        out = np.empty((F, N, b), complex)
        with np.errstate(invalid="ignore", over="ignore"):
            g, Y = self._forward(z)
            G = g[N - 1]
            out[:, N - 1] = np.diagonal(G, axis1=1, axis2=2)
            for k in range(N - 2, -1, -1):
                G = g[k] + (g[k] @ self._Mu[k]) @ (G @ Y[k])
                out[:, k] = np.diagonal(G, axis1=1, axis2=2)
        return out.reshape(F, N * b)[:, self._wpos]

    def _solve(self, z: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``M(z)⁻¹ rhs`` at the points ``z`` (F,) by block forward and back substitution; ``rhs``
        shape (N b, r) (the same at every point) or (F, N b, r); returns (F, N b, r) in the blocked
        order.  The real coupling blocks multiply the complex vectors as real arrays (half the
        flops)."""
        N, b, F = self._N, self.block, len(z)
        rhs = np.broadcast_to(rhs, (F,) + rhs.shape[-2:]).reshape(F, N, b, -1)
        r = rhs.shape[-1]
        with np.errstate(invalid="ignore", over="ignore"):
            g, _ = self._forward(z)
            x = np.empty((N, F, b, r), complex)
            x[0] = g[0] @ rhs[:, 0]
            for k in range(1, N):
                t = rhs[:, k] - _real_times(self._Ml[k - 1], x[k - 1])
                np.matmul(g[k], t, out=x[k])
            for k in range(N - 2, -1, -1):  # x_k = y_k - g_k M_k,k+1 x_k+1
                x[k] -= g[k] @ _real_times(self._Mu[k], x[k + 1])
        return np.moveaxis(x, 1, 0).reshape(F, N * b, r)

    def _full(self, z: np.ndarray) -> np.ndarray:
        """``S`` at the points ``z`` (F,), shape (F, m, m): the ``w`` rows and columns of ``M⁻¹``.

        The backward sweep of :meth:`_diagonal` gives each ``G_kk`` (``G = M⁻¹``); the blocks off
        the diagonal follow from ``G_kl = -g_k M_k,k+1 G_k+1,l`` (k < l) and ``G_kl = -G_k,l+1
        M_l+1,l g_l`` (k > l), carried along the chain only on the columns (rows) of the plant
        inputs: ``U_k = [G_kl W_l]_(l >= k)``, shape (b, mw (N - k)), and ``L_l = [W_kᵀ G_kl]_(k >=
        l)``, shape (mw (N - l), b) (``W_k``: the unit columns of block ``k``'s inputs, ``mw`` at
        most).  About N² b² mw / 2 multiply-adds for each chain, against N b² m twice for block
        substitution with the ``m`` unit columns (:meth:`_solve`)."""
        N, F = self._N, len(z)
        mw = self._wloc.shape[1]
        out = np.empty((F, N, mw, N, mw), complex)
        with np.errstate(invalid="ignore", over="ignore"):
            g, Y = self._forward(z)  # Y_k = M_k+1,k g_k
            G = g[N - 1]
            up = G[:, :, self._wloc[N - 1]]  # (F, b, mw): G_kk W_k, then [G_kl W_l]_(l >= k)
            lo = G[:, self._wloc[N - 1], :]  # (F, mw, b)
            out[:, N - 1, :, N - 1, :] = up[:, self._wloc[N - 1], :]
            for k in range(N - 2, -1, -1):
                gM = g[k] @ self._Mu[k]
                G = g[k] + gM @ (G @ Y[k])
                wk = self._wloc[k]
                up = np.concatenate([G[:, :, wk], -(gM @ up)], axis=2)
                lo = np.concatenate([G[:, wk, :], -(lo @ Y[k])], axis=1)
                out[:, k, :, k:, :] = up[:, wk, :].reshape(F, mw, N - k, mw)
                out[:, k + 1:, :, k, :] = lo[:, mw:, wk].reshape(F, N - k - 1, mw, mw)
        flat = out.reshape(F, N * mw, N * mw)
        return flat[:, self._wslot][:, :, self._wslot]

    def _chunked(self, fn, w: np.ndarray, shape: tuple[int, ...], chunk: int = _CHUNK) -> np.ndarray:
        z = self._z(w)
        out = np.empty((len(z),) + shape, complex)
        for s in range(0, len(z), chunk):
            out[s:s + chunk] = fn(z[s:s + chunk])
        return out

    def _check(self, K_full: np.ndarray) -> float:
        """Largest error of ``S`` at 1e-3 rad/s and at the frequency of the pole nearest the
        stability boundary (given the poles), estimated by one step of iterative refinement on the
        loop matrix with every entry kept (``K_full``, blocked order): the residual
        ``R = M_full X - E_w`` of the computed ``X = M⁻¹ E_w``, solved again, is the error of
        ``X``; also the diagonal sweep against the columns' ``S_ii``."""
        p = self._poles
        if p is not None and p.size:
            w_pole = abs(np.angle(p[np.argmax(np.abs(p))])) / self.dt if self.dt else abs(p[np.argmax(p.real)].imag)
        else:
            w_pole = (math.pi / self.dt) * 0.37 if self.dt else 37.0
        z = self._z(np.array([1e-3, max(w_pole, 1e-2)]))
        X = self._solve(z, self._Ew)
        d = self._diagonal(z)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(d))):
            return math.inf
        R = (z[:, None, None] * self._Ep[None, :, None]) * X - _real_times(K_full, X) - self._Ew
        dX = self._solve(z, R)[:, self._wpos, :]
        S = X[:, self._wpos, :]
        tiny = np.finfo(float).tiny
        Sd = np.diagonal(S, axis1=1, axis2=2)
        ref_d = Sd - np.diagonal(dX, axis1=1, axis2=2)
        err = max(float(np.abs(dX).max()) / max(1.0, float(np.abs(S).max())),
                  float(np.max(np.abs(dX[:, np.arange(self.m), np.arange(self.m)]) / np.maximum(np.abs(ref_d), tiny))),
                  float(np.max(np.abs(d - Sd) / np.maximum(np.abs(ref_d), tiny))))
        return err if np.isfinite(err) else math.inf

    # -- the evaluator interface ----------------------------------------------------------------------

    def sensitivity(self, w: np.ndarray) -> np.ndarray:
        """``S(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m, m)."""
        return self._chunked(self._full, w, (self.m, self.m), _CHUNK_FULL)

    def sensitivity_diagonal(self, w: np.ndarray) -> np.ndarray:
        """``S_ii(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m)."""
        return self._chunked(self._diagonal, w, (self.m,))

    def loops(self, w: np.ndarray) -> np.ndarray:
        """Loop-at-a-time transfers ``L_i(ω) = 1 / S_ii - 1`` at ``w`` (rad/s, shape (F,)), shape (F, m)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / self.sensitivity_diagonal(w) - 1.0

    def loop(self, w: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """``L_i(ω)`` for ``i = inputs[k]`` at ``ω = w[k]`` (rad/s; both shape (K,)), shape (K,);
        each distinct frequency evaluated once."""
        idx = np.asarray(inputs, int)
        if not idx.size:
            return np.zeros(0, complex)
        u, at = np.unique(np.asarray(w, float), return_inverse=True)
        d = self.sensitivity_diagonal(u)[at.ravel(), idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / d - 1.0

    def flops_per_frequency(self, diagonal: bool = False) -> float:
        """The cost model of the open-loop modal evaluation this one replaces
        (:meth:`.sensitivity.PlantModalSensitivity.flops_per_frequency`): the budgets of
        :mod:`.loops` then choose the same grids whichever evaluator passes its checks, so that
        the margins at scale do not depend on it (the banded sweeps cost about a fifth of it)."""
        m, n = self.m, self._n_plant
        return float(m * m * n + self._groups * m * n + m**3 + (0 if diagonal else 10 * m**3))


def _real_times(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``M @ X`` for a real ``M`` (p, q) and a complex stack ``X`` (..., q, r): one real product
    on the interleaved real and imaginary parts."""
    X = np.ascontiguousarray(X)
    return (M @ X.view(float)).view(complex)


def _inv(D: np.ndarray) -> np.ndarray:
    """Inverses of the stack ``D`` (F, b, b); nan for a singular one (the others kept)."""
    try:
        return np.linalg.inv(D)
    except np.linalg.LinAlgError:
        out = np.full(D.shape, np.nan, complex)
        for f in range(D.shape[0]):
            try:
                out[f] = np.linalg.inv(D[f])
            except np.linalg.LinAlgError:
                pass
        return out
