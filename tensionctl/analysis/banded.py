"""Input sensitivity of a long line from the banded structure of its loop (block-tridiagonal
recursions, batched over frequencies).

With the plant inputs ``w`` as extra unknowns, the loop is one sparse matrix

    ``M(z) = [[zI - A_ol, B_ol], [C_ol, I]]``,  ``A_ol = [[A, 0], [Bk Cm, Ak]]``,
    ``B_ol = [B; 0]``,  ``C_ol = [Dk Cm, Ck]``  (``u = C_ol x_ol``: positive feedback),

whose Schur complement on the ``w`` block is the return difference ``I + L = I - C_ol (zI -
A_ol)⁻¹ B_ol``, so that ``S = (I + L)⁻¹`` is the ``w`` block of ``M⁻¹`` (``det M = det(zI -
A_cl)``: ``M`` is regular wherever the closed loop has no pole).  A chain of zones couples only
neighbours; the zero-order hold spreads that over a few states (its entries fall off faster than
exponentially), so that with the entries below ``_DROP`` of their row dropped ``M`` is block
tridiagonal in the order of :func:`_blocked_order`, each block coupled to its neighbours only
(blocks of up to 18 of 605 unknowns for the decentralised LQR at 101 zones, of 27 of 361 for the
PI at 40 zones).  The couplings ``M_k,k+1`` and ``M_k+1,k`` are of low numerical rank (4 of 18 on
the sampled lines, 1-2 continuous): each is factored once, ``M_k,k+1 = Uu_k Vu_kᵀ``, ``M_k+1,k =
Ul_k Vl_kᵀ`` (:func:`_low_rank`: the dropped singular values put at most ``_ROW_PERTURBATION`` on
a row, as the dropped entries do), so that the sweeps need each block's Green's function only on
a few rows and columns: the plant inputs ``W_k`` and the interfaces.  With ``g_k = D_k⁻¹`` the
forward Green's function and ``G = M⁻¹``:

* forward: ``D_k = M_kk - Ul_k-1 Φ_k-1 Vu_k-1ᵀ``, ``Φ_k = Vl_kᵀ g_k Uu_k`` (r × r); per block
  one solve ``D_k X = C_k`` for the columns ``C_k = [W_k, Ul_k-1, Uu_k]`` and its rows ``R_k =
  [W_k, Vu_k-1, Vl_k]``: the interface Green's function ``P_k = R_kᵀ g_k C_k`` (``mw + 2r``
  square, ``mw`` the most inputs in a block);
* ``S_ii`` (every ``i``): ``G_kk = g_k + g_k Uu_k Ψ_k+1 Vl_kᵀ g_k`` on the rows and columns
  ``W_k``, ``Ψ_k = Vu_k-1ᵀ G_kk Ul_k-1 = P_k[a, c] + P_k[a, d] Ψ_k+1 P_k[b, c]`` (r × r; rows
  ``a``, ``b`` of ``Vu_k-1``, ``Vl_k``, columns ``c``, ``d`` of ``Ul_k-1``, ``Uu_k``);
* the full ``S``: the blocks off the diagonal ``G_kl = -g_k Uu_k Vu_kᵀ G_k+1,l`` (k < l) and
  ``G_kl = -G_k,l+1 Ul_l Vl_lᵀ g_l`` (k > l) carried along the chain through the interfaces only
  (:meth:`BandedSensitivity._full`).

O(Σ b_k³ / 3 + b_k² (mw + 2r)) per frequency (the solves), against about 5 Σ b_k³ for the
recursions on whole blocks (explicit inverses and products of b × b).  Each is a few batched
(F, b, b) LAPACK and BLAS calls per block.  No pivoting between blocks (LU with partial pivoting
within each): every solve is with a Schur complement of a leading block of ``M``.  Such a
leading part is near singular at low frequency when it cuts a controller's loop: an integrator
whose output row (``w``) or measured states lie in a later block is an open integrator there,
with a pivot of order ``|z - 1|`` (two in series, PI: ``|z - 1|²``, 1e-12 at 1e-3 rad/s), and the
recursions on whole blocks lost that many digits (1.1e-8 on the 30-zone PI; these sweeps 6e-11
there, as in the order below).  :func:`_blocked_order` keeps every
controller's states, the plant inputs it drives and the states it measures in one block, so that
each leading part holds whole loops.  The evaluator checks itself on the loop matrix with every
entry kept at two frequencies (one step of iterative refinement) and is not used when that finds
an error above ``_CHECK_RTOL`` (``usable``).
"""

from __future__ import annotations

import math

import numpy as np

from .loop_model import LoopModel

__all__ = ["BandedSensitivity"]

_DROP = 1e-17
"""Entries of the loop matrix below this fraction of the largest entry of their row (or of 1,
the scale of ``zI``) are dropped: a row-wise relative perturbation below 1e-15."""
_ROW_PERTURBATION = 1e-15
"""The row-wise perturbation of the loop matrix the sweeps accept (1-norm, relative to the row's
scale): what the dropped entries can put on a row of up to 100 entries, and the bound on the
part of each coupling block its low-rank factors leave out (:func:`_low_rank`)."""
_MAX_BLOCK_SHARE = 0.25
"""Largest block, as a share of the unknowns, for which the block recursion pays."""
_CHECK_RTOL = 1e-9
"""Largest error of ``S`` at the check frequencies: max-norm relative to ``max(1, |S|)``, and
each ``S_ii`` relative to ``max(|S_ii|, _S_FLOOR)``."""
_S_FLOOR = 1e-5
"""Below it an ``S_ii`` is held to an absolute error (``_CHECK_RTOL`` times it: 1e-14) instead of a
relative one.  Integral action drives ``S_ii`` towards 0 at low frequency (like ω², 2e-8 at 1e-3
rad/s, for the cascaded PI loops), where no solve in double precision keeps it to 1e-9 of itself:
against a reference refined with its residual in extended precision, dense solves of the loop
matrix and of the closed loop miss ``S_ii`` by 0.7-2.2e-15 there (at 1e-3 rad/s 1e-7 and 4e-8 of
itself), these sweeps by 4-6e-16 (measured on the 30-zone PI line at 1e-3 and 1e-4 rad/s; the
40-zone test of ``tests/analysis/test_margins_banded.py`` holds both to this measure)."""
_CHUNK = 32
"""Frequencies per batched diagonal sweep (the N × chunk × p × p interface Green's functions, p =
mw + 2r: 2 MB at 101 zones; the chunk size made no measurable difference between 16 and 64)."""
_CHUNK_FULL = 16
"""Frequencies per batched sweep for the full ``S`` (its chunk × (N mw)² blocks: 3 MB at 101 zones)."""
_FIRST_BLOCKS = 24
"""Sizes of the first block (in groups of :func:`_blocked_order`) tried for the partition."""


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
        Banded enough to pay (largest block at most ``_MAX_BLOCK_SHARE`` of the unknowns) and its
        error estimated below ``_CHECK_RTOL`` at the check frequencies (:meth:`_check`).  When
        False no evaluation may be made.
    block : int
        Largest block size, 0 when not banded.
    blocks : tuple of int
        Every block's size (empty when not banded).
    error : float
        Largest error found at the check frequencies (inf if not checked).
    """

    def __init__(self, lm: LoopModel, poles: np.ndarray | None = None, check: bool = True):
        self.dt, self.m = lm.dt, len(lm.inputs)
        self.usable, self.block, self.blocks, self.error = False, 0, (), math.inf
        n, nk, m = lm.A.shape[0], lm.Ak.shape[0], self.m
        self._lm, self._poles = lm, poles
        self._n_plant = n
        self._groups = len(np.unique(np.round(np.linalg.eigvals(lm.Ak), 12))) if nk else 0
        A_ol = np.block([[lm.A, np.zeros((n, nk))], [lm.Bk @ lm.Cm, lm.Ak]])
        B_ol = np.vstack([lm.B, np.zeros((nk, m))])
        C_ol = np.hstack([lm.Dk @ lm.Cm, lm.Ck])
        # M(z) = z E - K:  K = [[A_ol, -B_ol], [-C_ol, -I]]
        K_all = np.block([[A_ol, -B_ol], [-C_ol, -np.eye(m)]])
        na = K_all.shape[0]
        E = np.r_[np.ones(n + nk), np.zeros(m)]
        scale = np.maximum(np.abs(K_all).max(axis=1), E)
        K = np.where(np.abs(K_all) > _DROP * scale[:, None], K_all, 0.0)
        perm, starts = _blocked_order(K != 0, n)
        sizes = np.diff(starts)
        if sizes.max() > _MAX_BLOCK_SHARE * na:
            return
        N = len(sizes)
        Kp = K[np.ix_(perm, perm)]
        K_full = K_all[np.ix_(perm, perm)]
        Ep = E[perm]
        sl = [slice(int(starts[k]), int(starts[k + 1])) for k in range(N)]
        self._Kd = [np.ascontiguousarray(Kp[s, s]) for s in sl]
        self._Mu = [np.ascontiguousarray(-Kp[sl[k], sl[k + 1]]) for k in range(N - 1)]  # M_k,k+1
        self._Ml = [np.ascontiguousarray(-Kp[sl[k + 1], sl[k]]) for k in range(N - 1)]  # M_k+1,k
        self._sl, self._Ep = sl, Ep
        self._wpos = np.argsort(perm)[n + nk:]  # position of plant input i in the blocked order
        self._Ew = np.zeros((na, m))
        self._Ew[self._wpos, np.arange(m)] = 1.0
        blk = np.searchsorted(starts, self._wpos, side="right") - 1
        loc = self._wpos - starts[blk]
        mw = int(np.bincount(blk, minlength=N).max(initial=0))
        self._wloc = np.zeros((N, mw), int)  # local rows of each block's plant inputs (padded with 0)
        slot = np.empty(m, int)
        for k in range(N):
            at = np.nonzero(blk == k)[0]
            slot[at] = np.arange(at.size)
            self._wloc[k, :at.size] = loc[at]
        self._wslot = blk * mw + slot  # plant input i in the (N mw) stack of the blocks' input rows
        self._N, self.block, self.blocks = N, int(sizes.max()), tuple(int(s) for s in sizes)
        self._factor_couplings(scale[perm], mw)
        if not check:
            self.usable = True
            return
        self.error = self._check(K_full)
        self.usable = self.error <= _CHECK_RTOL

    def _factor_couplings(self, scale: np.ndarray, mw: int) -> None:
        """Each block's rows and columns of its interface Green's function (``_C``, ``_Rt``) from
        the couplings' low-rank factors (:func:`_low_rank`; ``scale``: every row's scale in the
        blocked order), padded with zero columns to the largest rank ``_rank``."""
        N, sl = self._N, self._sl
        up = [_low_rank(self._Mu[k], scale[sl[k]]) for k in range(N - 1)]  # M_k,k+1 = Uu Vuᵀ
        lo = [_low_rank(self._Ml[k], scale[sl[k + 1]]) for k in range(N - 1)]  # M_k+1,k = Ul Vlᵀ
        r = self._rank = max((u.shape[1] for u, _ in up + lo), default=0)

        def pad(X: np.ndarray) -> np.ndarray:
            return np.hstack([X, np.zeros((X.shape[0], r - X.shape[1]))])

        self._E, self._C, self._Rt, self._Ul, self._VuT = [], [], [], [], []
        for k in range(N):
            b = sl[k].stop - sl[k].start
            none = np.zeros((b, r))
            W = np.zeros((b, mw))
            W[self._wloc[k], np.arange(mw)] = 1.0
            Ul, Vu = (pad(lo[k - 1][0]), pad(up[k - 1][1])) if k else (none, none)
            Uu, Vl = (pad(up[k][0]), pad(lo[k][1])) if k < N - 1 else (none, none)
            self._E.append(np.diag(self._Ep[sl[k]]))
            self._C.append(np.hstack([W, Ul, Uu]))
            self._Rt.append(np.ascontiguousarray(np.hstack([W, Vu, Vl]).T))
            self._Ul.append(Ul)
            self._VuT.append(np.ascontiguousarray(Vu.T))

    # -- the recursions ------------------------------------------------------------------------------

    def _z(self, w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, float)
        return np.exp(1j * w * self.dt) if self.dt else 1j * w

    def _forward(self, z: np.ndarray, rhs: np.ndarray | None = None
                 ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """The forward sweep at the points ``z`` (F,): each block's interface Green's function
        ``P_k = R_kᵀ g_k C_k``, stacked (N, F, p, p), ``g_k = D_k⁻¹``, ``D_k = M_kk - Ul_k-1
        Φ_k-1 Vu_k-1ᵀ`` and ``Φ_k = Vl_kᵀ g_k Uu_k`` (rows ``R_k = [W_k, Vu_k-1, Vl_k]``,
        columns ``C_k = [W_k, Ul_k-1, Uu_k]``: module docstring).  With ``rhs`` (F, n_a, s) also
        the forward substitution ``y_k = g_k (rhs_k - Ul_k-1 Vl_k-1ᵀ y_k-1)`` and ``g_k Uu_k``
        (lists of N of (F, b_k, s) and (F, b_k, r)).  A point where a pivot block is singular
        gets nan (``S`` there: nan)."""
        N, F, mw, r = self._N, len(z), self._wloc.shape[1], self._rank
        q, d = mw + 2 * r, slice(mw + r, mw + 2 * r)
        P = np.empty((N, F, q, q), complex)
        y: list[np.ndarray] = []
        gU: list[np.ndarray] = []
        for k in range(N):
            D = np.multiply.outer(z, self._E[k])
            D -= self._Kd[k]
            if k:
                D -= (self._Ul[k] @ P[k - 1, :, d, d]) @ self._VuT[k]
            C = self._C[k]
            if rhs is not None:
                t = rhs[:, self._sl[k]]
                if k:
                    t = t - _real_times(self._Ul[k], _real_times(self._Rt[k - 1][d], y[k - 1]))
                C = np.concatenate([np.broadcast_to(C, (F,) + C.shape), t], axis=2)
            X = _solve_stack(D, C)
            if rhs is not None:
                y.append(X[:, :, q:])
                gU.append(X[:, :, d])
                X = X[:, :, :q]
            np.matmul(self._Rt[k], np.ascontiguousarray(X).view(float), out=P[k].view(float))
        return P, y, gU

    def _diagonal(self, z: np.ndarray) -> np.ndarray:
        """``S_ii`` at the points ``z`` (F,), shape (F, m): the ``W_k`` rows and columns of ``G_kk
        = g_k + g_k Uu_k Ψ_k+1 Vl_kᵀ g_k``, ``Ψ_k+1 = Vu_kᵀ G_k+1,k+1 Ul_k`` (r × r) from the
        interface Green's functions (``Ψ_k = P_k[a, c] + P_k[a, d] Ψ_k+1 P_k[b, c]``, rows ``a``,
        ``b`` of ``Vu_k-1``, ``Vl_k`` and columns ``c``, ``d`` of ``Ul_k-1``, ``Uu_k``)."""
        N, F, mw, r = self._N, len(z), self._wloc.shape[1], self._rank
        a, b = slice(mw, mw + r), slice(mw + r, mw + 2 * r)
        with np.errstate(invalid="ignore", over="ignore"):
            P = self._forward(z)[0]
            psi = np.empty((N, F, r, r), complex)  # psi[k] = Ψ_k+1
            psi[N - 1] = 0.0
            for k in range(N - 1, 0, -1):
                psi[k - 1] = P[k, :, a, a] + (P[k, :, a, b] @ psi[k]) @ P[k, :, b, a]
            left = P[:, :, :mw, b] @ psi  # (N, F, mw, r)
            dg = (np.diagonal(P[:, :, :mw, :mw], axis1=2, axis2=3)
                  + np.einsum("nfir,nfri->nfi", left, P[:, :, b, :mw]))
        return dg.transpose(1, 0, 2).reshape(F, N * mw)[:, self._wslot]

    def _solve(self, z: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``M(z)⁻¹ rhs`` at the points ``z`` (F,) by block forward and back substitution on the
        factored couplings (``x_k = y_k - g_k Uu_k Vu_kᵀ x_k+1``); ``rhs`` shape (n_a, s) (the
        same at every point) or (F, n_a, s); returns (F, n_a, s) in the blocked order."""
        N, F, sl = self._N, len(z), self._sl
        rhs = np.broadcast_to(rhs, (F,) + rhs.shape[-2:])
        out = np.empty(rhs.shape, complex)
        with np.errstate(invalid="ignore", over="ignore"):
            _, x, gU = self._forward(z, rhs)
            for k in range(N - 2, -1, -1):
                x[k] = x[k] - gU[k] @ _real_times(self._VuT[k + 1], x[k + 1])
            for k in range(N):
                out[:, sl[k]] = x[k]
        return out

    def _full(self, z: np.ndarray) -> np.ndarray:
        """``S`` at the points ``z`` (F,), shape (F, m, m): the ``w`` rows and columns of ``M⁻¹``.

        The backward sweep of :meth:`_diagonal`, on each block's ``H_k`` (``G_kk`` on the rows
        ``[W_k, Vu_k-1]`` and columns ``[W_k, Ul_k-1]``); the blocks off the diagonal follow from
        ``G_kl = -g_k Uu_k Vu_kᵀ G_k+1,l`` (k < l) and ``G_kl = -G_k,l+1 Ul_l Vl_lᵀ g_l`` (k > l),
        carried along the chain through the interfaces only: ``T_k = [Vu_k-1ᵀ G_kl W_l]_(l >= k)``,
        shape (r, mw (N - k)), and ``L_l = [W_kᵀ G_kl Ul_l-1]_(k >= l)``, shape (mw (N - l), r)
        (``W_k``: the unit columns of block ``k``'s inputs, ``mw`` at most)."""
        N, F, mw, r = self._N, len(z), self._wloc.shape[1], self._rank
        wa, a, b = slice(0, mw + r), slice(mw, mw + r), slice(mw + r, mw + 2 * r)
        out = np.empty((F, N, mw, N, mw), complex)
        T = np.empty((F, r, N * mw), complex)
        L = np.empty((F, N * mw, r), complex)
        with np.errstate(invalid="ignore", over="ignore"):
            P = self._forward(z)[0]
            cols, rows = -P[:, :, wa, b], -P[:, :, b, wa]  # -g_k Uu_k, -Vl_kᵀ g_k on the interfaces
            H = P[N - 1, :, wa, wa]
            for k in range(N - 1, -1, -1):
                if k < N - 1:
                    rest = slice((k + 1) * mw, None)
                    H = P[k, :, wa, wa] + (cols[k] @ H[:, a, a]) @ rows[k]
                    up = cols[k] @ T[:, :, rest]  # (F, mw + r, mw (N - k - 1))
                    lo = L[:, rest] @ rows[k]  # (F, mw (N - k - 1), mw + r)
                    out[:, k, :, k + 1:, :] = up[:, :mw].reshape(F, mw, N - k - 1, mw)
                    out[:, k + 1:, :, k, :] = lo[:, :, :mw].reshape(F, N - k - 1, mw, mw)
                    T[:, :, rest] = up[:, mw:]
                    L[:, rest] = lo[:, :, mw:]
                out[:, k, :, k, :] = H[:, :mw, :mw]
                T[:, :, k * mw:(k + 1) * mw] = H[:, a, :mw]
                L[:, k * mw:(k + 1) * mw] = H[:, :mw, a]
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
        ``X``; also the diagonal sweep against the columns' ``S_ii`` (each ``S_ii`` relative to
        ``max(|S_ii|, _S_FLOOR)``) and the full sweep against the columns.  The substitution
        (:meth:`_solve`) works on the factored couplings, as the sweeps do: what their factors
        leave out shows in the residual."""
        p = self._poles
        if p is not None and p.size:
            w_pole = abs(np.angle(p[np.argmax(np.abs(p))])) / self.dt if self.dt else abs(p[np.argmax(p.real)].imag)
        else:
            w_pole = (math.pi / self.dt) * 0.37 if self.dt else 37.0
        z = self._z(np.array([1e-3, max(w_pole, 1e-2)]))
        X = self._solve(z, self._Ew)
        d, full = self._diagonal(z), self._full(z)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(d)) and np.all(np.isfinite(full))):
            return math.inf
        R = (z[:, None, None] * self._Ep[None, :, None]) * X - _real_times(K_full, X) - self._Ew
        dX = self._solve(z, R)[:, self._wpos, :]
        S = X[:, self._wpos, :]
        Sd = np.diagonal(S, axis1=1, axis2=2)
        ref_d = Sd - np.diagonal(dX, axis1=1, axis2=2)
        scale_d = np.maximum(np.abs(ref_d), _S_FLOOR)
        err = max(float(np.abs(dX).max()) / max(1.0, float(np.abs(S).max())),
                  float(np.max(np.abs(dX[:, np.arange(self.m), np.arange(self.m)]) / scale_d)),
                  float(np.max(np.abs(d - Sd) / scale_d)),
                  float(np.abs(full - S).max()) / max(1.0, float(np.abs(S).max())))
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


def _blocked_order(nz: np.ndarray, n: int, grouped: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """An order of the loop matrix's unknowns and its partition into blocks such that every
    nonzero couples a block to itself or to a neighbour.

    The unknowns are grouped first: each controller row and each plant-input row (rows ``n`` on:
    ``Ak``, ``Bk Cm``, ``C_ol``) joins the unknowns it couples, so that a group holds a
    controller's states, the plant inputs it drives and the plant states it measures (one zone of
    a decentralised controller).  The groups are ordered by reverse Cuthill-McKee on the graph of
    their couplings and cut into blocks of whole groups, each block the groups that the one before
    reaches beyond itself (a level structure); the first block's size is chosen among
    ``_FIRST_BLOCKS`` for the least ``Σ b_k³`` (the sweeps' cost).

    Parameters
    ----------
    nz : ndarray of bool, shape (n_a, n_a)
        The loop matrix's nonzeros (entries dropped already).
    n : int
        Plant states (the first ``n`` unknowns).
    grouped : bool
        Group the unknowns as above (False: every unknown its own group, reverse Cuthill-McKee on
        the unknowns themselves, the order before the groups: only for the tests, which show the
        digits the recursions on whole blocks lost in it and these sweeps keep).

    Returns
    -------
    perm : ndarray of int, shape (n_a,)
        Unknown at each position.
    starts : ndarray of int, shape (N + 1,)
        Positions where the blocks start, and ``n_a``.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee

    na = nz.shape[0]
    eye = np.eye(na, dtype=bool)
    ctl = eye.copy()
    if grouped:
        ctl[n:] |= nz[n:]
    ng, lab = connected_components(csr_matrix(ctl), directed=False)
    pattern = csr_matrix(nz | eye)
    member = csr_matrix((np.ones(na), (np.arange(na), lab)), shape=(na, ng))
    coupled = (member.T @ (pattern + pattern.T) @ member).tocsr()
    order = np.asarray(reverse_cuthill_mckee(coupled, symmetric_mode=True))
    rank = np.empty(ng, int)
    rank[order] = np.arange(ng)
    perm = np.lexsort((np.arange(na), rank[lab]))
    size = np.bincount(rank[lab], minlength=ng)
    pairs = coupled.tocoo()
    reach = np.arange(ng)
    np.maximum.at(reach, rank[pairs.row], rank[pairs.col])
    reach = np.maximum.accumulate(reach)  # furthest group coupled to any group up to this one
    ends = np.r_[0, np.cumsum(size)]
    best, best_cuts = math.inf, np.array([0, ng])
    for first in range(1, min(ng, _FIRST_BLOCKS) + 1):
        cuts = [0, first]
        while cuts[-1] < ng:
            cuts.append(min(ng, max(int(reach[cuts[-1] - 1]) + 1, cuts[-1] + 1)))
        cost = float((np.diff(ends[cuts]).astype(float) ** 3).sum())
        if cost < best:
            best, best_cuts = cost, np.asarray(cuts)
    return perm, ends[best_cuts]


def _low_rank(M: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Factors ``U`` (p, r), ``V`` (q, r) with ``M ≈ U Vᵀ`` (``M``: a real coupling block, p × q),
    from the SVD of its nonzero rows and columns, the rank the least for which the dropped
    singular values put at most ``_ROW_PERTURBATION`` of its scale (``scale``, shape (p,): the
    rows' scales of the loop matrix) on any row: a row of the dropped part has 2-norm at most
    ``sqrt(Σ_dropped σ²)``, so 1-norm at most ``sqrt(q_nz)`` times that."""
    rows, cols = np.nonzero(np.any(M != 0, axis=1))[0], np.nonzero(np.any(M != 0, axis=0))[0]
    if not rows.size:
        return np.zeros((M.shape[0], 0)), np.zeros((M.shape[1], 0))
    u, s, vt = np.linalg.svd(M[np.ix_(rows, cols)], full_matrices=False)
    tail = np.sqrt(np.cumsum((s**2)[::-1])[::-1])  # tail[j]: the dropped part's norm at rank j
    bound = _ROW_PERTURBATION * float(scale[rows].min()) / math.sqrt(cols.size)
    r = int(np.count_nonzero(tail > bound))
    U, V = np.zeros((M.shape[0], r)), np.zeros((M.shape[1], r))
    U[rows], V[cols] = u[:, :r] * s[:r], vt[:r].T
    return U, V


def _solve_stack(D: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``D⁻¹ C`` for the stack ``D`` (F, b, b) and ``C`` (b, q) or (F, b, q); nan for a singular
    ``D`` (the others kept)."""
    try:
        return np.linalg.solve(D, C)
    except np.linalg.LinAlgError:
        C = np.broadcast_to(C, D.shape[:2] + C.shape[-1:])
        out = np.full(C.shape, np.nan, complex)
        for f in range(D.shape[0]):
            try:
                out[f] = np.linalg.solve(D[f], C[f])
            except np.linalg.LinAlgError:
                pass
        return out
