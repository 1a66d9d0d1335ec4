"""A dual active-set solver (Goldfarb and Idnani's method in the multipliers) for the condensed
MPC QP, on its precomputed matrices, hot-started from the last active set.

The QP (:class:`.controller.CondensedQP`) is ``min ½ z' Hc z + f(p)' z`` subject to ``rlo ≤
A z + c(p) ≤ rhi`` with ``Hc`` positive definite.  With signed multipliers ``λ`` (``λ_i > 0``: the
upper bound of row ``i`` active, ``< 0``: the lower one), ``z = z_u(p) - (Hc⁻¹ A')_S λ_S`` and the
rows' values are ``a = a_u(p) - W_:S λ_S``, ``W = A Hc⁻¹ A'`` (precomputed, rows × rows).

:func:`dual_active_set` starts from the active set ``S`` it is given, drops its members whose
multiplier (the KKT solution of ``S`` alone) has the wrong sign (all of them, again until none
has), and then adds the most violated row at a time, as Goldfarb and Idnani do: the step that
brings it to its bound, shortened where an active row's multiplier would change sign (that row
leaves ``S`` and the step goes on).  ``W_SS`` is kept as its Cholesky factor: a row added by one
triangular solve, a row dropped by Givens rotations (refactored only after the start's drops);
the factor of the solution's set is left for the next solve, which starts from that set.  The answer is then verified from scratch as the active-set test of
:class:`.controller.CondensedQP` verifies a region: the multipliers solved again from ``S``'s KKT
system, every row within its bounds (to ``ptol``), the active ones at them (to ``ptol``), every
multiplier of its sign (to ``dtol``); anything else (an ill-conditioned ``W_SS``: a pivot of its
factor below ``_PIVOT`` of the largest, a dependent row, the iteration limit, a row the factor has
no room for) returns a failure, and the caller solves with DAQP.

Plain Python, compiled with numba by :func:`compiled`.
"""

from __future__ import annotations

import math


__all__ = ["dual_active_set", "compiled", "OK", "FAILED"]

OK = 0
"""Return code: ``z`` is a verified KKT point."""
FAILED = 1
"""Return code: no verified answer (the caller solves with DAQP)."""

_PIVOT = 1e-7
"""Smallest Cholesky pivot of ``W_SS`` relative to the largest (as :class:`.controller.CondensedQP`
requires of a kept region): below it the active set is left to DAQP."""


def _factor(W, S, nS, L):  # pragma: no cover (compiled)
    """Cholesky factor of ``W[S, S]`` into ``L[:nS, :nS]`` (lower); False when a pivot is not
    positive or falls below ``_PIVOT`` of the largest."""
    big = 0.0
    for i in range(nS):
        for j in range(i + 1):
            acc = W[S[i], S[j]]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:
                    return False
                L[i, i] = math.sqrt(acc)
                if L[i, i] > big:
                    big = L[i, i]
            else:
                L[i, j] = acc / L[j, j]
    for i in range(nS):
        if L[i, i] < _PIVOT * big:
            return False
    return True


def _solve_factor(L, nS, rhs, out):  # pragma: no cover (compiled)
    """``out = (L L')⁻¹ rhs`` on the first ``nS`` entries."""
    for i in range(nS):
        acc = rhs[i]
        for k in range(i):
            acc -= L[i, k] * out[k]
        out[i] = acc / L[i, i]
    for i in range(nS - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, nS):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


def _kkt(W, au, rlo, rhi, S, side, nS, L, lam, rhs):  # pragma: no cover (compiled)
    """The multipliers of active set ``S`` alone: ``λ_S = W_SS⁻¹ (a_u,S - b_S)``."""
    for i in range(nS):
        b = rhi[S[i]] if side[i] > 0 else rlo[S[i]]
        rhs[i] = au[S[i]] - b
    _solve_factor(L, nS, rhs, lam)


def _values(W, au, S, nS, lam, a):  # pragma: no cover (compiled)
    """``a = a_u - W[:, S] λ_S``."""
    nr = a.shape[0]
    for r in range(nr):
        a[r] = au[r]
    for i in range(nS):
        li = lam[i]
        row = W[S[i]]
        for r in range(nr):
            a[r] -= row[r] * li


def _drop(S, side, lam, nS, i):  # pragma: no cover (compiled)
    """Remove entry ``i`` of the active set (order kept); returns the new size."""
    for k in range(i, nS - 1):
        S[k] = S[k + 1]
        side[k] = side[k + 1]
        lam[k] = lam[k + 1]
    return nS - 1


def _drop_factor(L, nS, i):  # pragma: no cover (compiled)
    """The Cholesky factor of ``W[S, S]`` with entry ``i`` of ``S`` removed, from its factor
    ``L[:nS, :nS]`` (in place): row ``i`` deleted, then Givens rotations of neighbouring columns
    restore the triangle (``L L'`` unchanged by them; O(nS²))."""
    for r in range(i, nS - 1):
        for c in range(r + 2):
            L[r, c] = L[r + 1, c]
    for r in range(i, nS - 1):
        x, y = L[r, r], L[r, r + 1]
        h = math.hypot(x, y)
        cs, sn = x / h, y / h
        for q in range(r, nS - 1):
            x, y = L[q, r], L[q, r + 1]
            L[q, r] = cs * x + sn * y
            L[q, r + 1] = cs * y - sn * x
        L[r, r + 1] = 0.0


def dual_active_set(W, MaT, ma, HAT, ZuT, zu, rlo, rhi, p, S, side, n_in, have_factor, ptol, dtol, max_iter,
                    L, lam, d, y, rhs, au, a, inS, z):  # pragma: no cover (compiled)
    """Solve the condensed QP for data ``p`` from the active set ``S[:n_in]`` (rows) with
    ``side[:n_in]`` (+1 upper, -1 lower).

    Parameters
    ----------
    W : ndarray (nr, nr)
        ``A Hc⁻¹ A'`` (symmetric).
    MaT, ma : ndarray (n_p, nr), (nr,)
        ``a_u(p) = MaT' p + ma``: the rows' values at the unconstrained minimiser.
    HAT : ndarray (nr, nz)
        ``A Hc⁻¹``: row ``i`` is the solution's response to multiplier ``i``.
    ZuT, zu : ndarray (n_p, nz), (nz,)
        ``z_u(p) = ZuT' p + zu``.
    rlo, rhi : ndarray (nr,)
        Bounds of the rows (``±inf`` where there is none).
    S, side : ndarray (cap,) int64, float
        In: the starting active set; out: the solution's (its size the second return value).
    n_in : int
        Size of the starting active set.
    have_factor : bool
        ``L`` holds the Cholesky factor of ``W[S, S]`` of the starting set (the last solve's,
        left in ``L`` on success): the first factorisation is skipped.
    ptol, dtol : float
        Primal and dual tolerances of the verification.
    max_iter : int
        Most rows added or dropped.
    L, lam, d, y, rhs, au, a, inS, z :
        Work arrays: ``L`` (cap, cap), on success the factor of the solution's ``W[S, S]``;
        ``lam``, ``d``, ``y``, ``rhs`` (cap,); ``au``, ``a`` (nr,); ``inS`` (nr,) int64; ``z``
        (nz,) the solution.

    Returns
    -------
    code : int
        :data:`OK` or :data:`FAILED`.
    n_active : int
        Size of the solution's active set (in ``S[:n_active]``, signed multipliers in ``lam``).
    iterations : int
        Rows added and dropped.
    """
    n_p, nr = MaT.shape
    cap = S.shape[0]
    nz = z.shape[0]
    for r in range(nr):
        au[r] = ma[r]
        inS[r] = 0
    for j in range(n_p):  # a sum of contiguous rows (vectorised, the order of each sum kept)
        pj = p[j]
        row = MaT[j]
        for r in range(nr):
            au[r] += row[r] * pj
    nS = n_in
    it = 0
    factored = have_factor  # L holds the factor of W[S, S] (the last solve's, same S)
    # a dual-feasible start: S's own KKT point, its wrong-signed members dropped (all at once,
    # then again on what is left: a set that moved along the horizon loses most of its rows)
    while True:
        if nS and not factored and not _factor(W, S, nS, L):
            return FAILED, 0, it
        factored = True
        _kkt(W, au, rlo, rhi, S, side, nS, L, lam, rhs)
        kept = 0
        for i in range(nS):
            if side[i] * lam[i] >= -dtol:  # (nan is dropped)
                S[kept], side[kept], lam[kept] = S[i], side[i], lam[i]
                kept += 1
        if kept == nS:
            break
        it += nS - kept
        nS = kept
        factored = False
        if it > max_iter:
            return FAILED, 0, it
    for i in range(nS):
        inS[S[i]] = 1
    _values(W, au, S, nS, lam, a)
    it_start = it
    # Goldfarb-Idnani: add the most violated row until none is
    while True:
        j, viol = -1, ptol
        for r in range(nr):
            if inS[r]:
                continue
            v = a[r] - rhi[r]
            u = rlo[r] - a[r]
            if u > v:
                v = u
            if v > viol:
                j, viol = r, v
        if j < 0:
            break
        s = 1.0 if a[j] > rhi[j] else -1.0
        bound = rhi[j] if s > 0 else rlo[j]
        lam_j = 0.0  # j's multiplier while it is being added
        while True:
            it += 1
            if it > max_iter:
                return FAILED, 0, it
            # d_S = -s W_SS⁻¹ W_Sj: the active multipliers' change per unit step; kappa = the
            # Schur complement of W_SS in W (how fast a_j moves)
            for i in range(nS):
                rhs[i] = W[S[i], j]
            for i in range(nS):  # y = L⁻¹ W_Sj
                acc = rhs[i]
                for k in range(i):
                    acc -= L[i, k] * y[k]
                y[i] = acc / L[i, i]
            kappa = W[j, j]
            for i in range(nS):
                kappa -= y[i] * y[i]
            _solve_factor(L, nS, rhs, d)
            for i in range(nS):
                d[i] = -s * d[i]
            remaining = s * (a[j] - bound)
            t_full = remaining / kappa if kappa > _PIVOT * _PIVOT * W[j, j] and remaining > 0 else math.inf
            t_part, block = math.inf, -1
            for i in range(nS):
                if side[i] * d[i] < 0.0:
                    t = -lam[i] / d[i]
                    if t < t_part:
                        t_part, block = t, i
            t = t_full if t_full <= t_part else t_part
            if not t < math.inf:
                return FAILED, 0, it  # infeasible, or dependent: DAQP decides
            for i in range(nS):
                lam[i] += t * d[i]
            lam_j += s * t
            for i in range(nS):
                di = t * d[i]
                row = W[S[i]]
                for r in range(nr):
                    a[r] -= row[r] * di
            row = W[j]
            st = s * t
            for r in range(nr):
                a[r] -= row[r] * st
            if t_full <= t_part:  # j reaches its bound: it joins S
                if nS >= cap:
                    return FAILED, 0, it
                for i in range(nS):
                    L[nS, i] = y[i]
                if not kappa > 0.0:
                    return FAILED, 0, it
                L[nS, nS] = math.sqrt(kappa)
                S[nS], side[nS], lam[nS] = j, s, lam_j
                nS += 1
                inS[j] = 1
                break
            # an active row's multiplier reaches zero: it leaves S, and the step goes on
            inS[S[block]] = 0
            _drop_factor(L, nS, block)
            nS = _drop(S, side, lam, nS, block)
    # verify from scratch: S's KKT point (not the accumulated one), on its factor (rows appended
    # by the update, which is the factorisation's own arithmetic); its pivots as _factor's (the
    # start's KKT point as it is when no row was added or dropped after it)
    big, small = 0.0, math.inf
    for i in range(nS):
        big = max(big, L[i, i])
        small = min(small, L[i, i])
    if nS and not small >= _PIVOT * big:
        return FAILED, 0, it
    if it > it_start:  # else lam and a are the start's, from scratch already
        _kkt(W, au, rlo, rhi, S, side, nS, L, lam, rhs)
        _values(W, au, S, nS, lam, a)
    for i in range(nS):
        if not side[i] * lam[i] >= -dtol:
            return FAILED, 0, it
    for r in range(nr):
        if not (a[r] >= rlo[r] - ptol and a[r] <= rhi[r] + ptol):
            return FAILED, 0, it
    for i in range(nS):
        b = rhi[S[i]] if side[i] > 0 else rlo[S[i]]
        if not abs(a[S[i]] - b) <= ptol:
            return FAILED, 0, it
    for c in range(nz):
        z[c] = zu[c]
    for j in range(n_p):
        pj = p[j]
        row = ZuT[j]
        for c in range(nz):
            z[c] += row[c] * pj
    for i in range(nS):
        li = lam[i]
        row = HAT[S[i]]
        for c in range(nz):
            z[c] -= row[c] * li
    return OK, nS, it


_HELPERS = ("_factor", "_solve_factor", "_kkt", "_values", "_drop", "_drop_factor")


def compiled(njit):
    """:func:`dual_active_set` compiled by ``njit`` (:func:`tensionctl._jit.njit`), its helpers
    inlined (this module's helper names then refer to their compiled forms, which Python calls
    alike).  Call once (:func:`.controller._dual_kernel` caches it)."""
    space = globals()
    for name in _HELPERS:
        space[name] = njit(space[name], inline=True)
    return njit(dual_active_set)
