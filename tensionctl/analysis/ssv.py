"""Structured singular value of a matrix for ``m`` scalar complex blocks (diagonal uncertainty):
the D-scaling upper bound

    ``μ_D(M) = inf over positive diagonal D of σ_max(D M D⁻¹)``,

for one matrix (:func:`mu_bound`) and the largest over a stack of them (:func:`mu_max`, the
frequency sweep of a disk margin).  Always ``max(ρ(M), max_i |M_ii|) ≤ μ(M) ≤ μ_D(M) ≤ σ_max(M)``;
``μ = |M|`` for ``m = 1`` and ``μ = μ_D`` for ``m ≤ 3``.

Algorithm (one matrix).  With ``D = e^X``, ``x = diag(X)``, the function ``log σ_max(e^X M e^-X)``
is convex in ``x`` (Sezginer and Overton 1990): a local minimum is the global one.  It is not
smooth where ``σ_max`` is repeated, which is where the minimum is whenever ``μ < μ_D``.  The same
argument (``z ↦ log ‖e^{zX} B e^{-zX}‖`` is subharmonic and does not depend on ``Im z`` for a
unitarily invariant norm) makes the log of every Schatten norm convex too, and

    ``Φ_p(x) = (1/p) log Σ_j σ_j(e^X M e^-X)^p``,  ``log σ_max ≤ Φ_p ≤ log σ_max + (log m) / p``

is smooth.  Newton's method (exact Hessian from one SVD) minimises ``Φ_p`` from the best of the
Perron scaling of ``|M|``, no scaling and any scaling the caller passes (a neighbouring
frequency's).  The gradient of ``Φ_p`` is ``Σ_j w_j (|u_j|² - |v_j|²)`` (``w_j ∝ σ_j^p``, singular
vectors ``u_j``, ``v_j`` of the scaled matrix); the Hessian is Daleckii–Krein's second-order
formula for a spectral function of the singular values, restricted to the pairs that involve a
singular value of weight above ``1e-15`` (:func:`_model`).  With a simple ``σ_max`` the weights of
the others fall below rounding and this is Newton's method on ``log σ_max`` itself (quadratic
convergence: 3 to 10 iterations).  Where the top singular values stay a cluster, ``p`` is raised
eightfold once the certified gap is down to the smoothing (``16 / p``) or Newton's method has
converged at that ``p``, the next start extrapolated along the path of minimisers
(``x* + c / p``); steps are damped (Levenberg–Marquardt) where the full step overshoots the
softened kink, and where ``Φ_p`` no longer resolves the decrease (rounding) a full step is taken
when it halves the gradient.  A cluster costs 20 to 80 iterations (linear convergence in ``p``).

Stopping rule: the value returned is always an attained upper bound ``σ_max(D M D⁻¹)`` (the best
iterate).  The iteration stops when a lower bound certifies it, ``upper - lower ≤ rtol · upper``
(``converged``); when the upper bound is at or below the caller's ``floor`` (``pruned``: the
sweep over a stack); when two increases of ``p`` moved it by less than ``0.1 rtol`` (the value has
converged, its certificate lags: ``converged`` False), or after ``maxiter`` iterations.  Lower
bounds: ``max_i |M_ii|``; the dual certificate of the scaling problem (for any ``Y ⪰ 0``,
``μ_D² ≥ min_i (M Y Mᴴ)_ii / Y_ii`` over the ``i`` with ``Y_ii > 0``, :func:`_dual_lower`) with
``Y`` from the top singular vectors, weighted as in the gradient or (clusters, whose vectors are
only determined as a subspace) by the ``W`` that balances the cluster (:func:`_cluster_lower`),
and on principal submatrices (a lower bound too) where rows of ``Y`` are at rounding level; and
``ρ(Q M) ≤ μ`` with ``Q`` the diagonal unitary matrix that aligns the phases of the top singular
vectors (:func:`_phase_lower`; tight at a smooth minimum).  Known lag: where the top singular
vectors decay exponentially along the line (components down to 1e-16, the minimum approached as
parts of ``D`` go to 0 or ∞), the certificate stops at 1e-3 to 1e-6 although the value has
converged (measured on the 101-input line: the value equal to or below slycot's ab13md).

Stacks (:func:`mu_max`): best first.  Every matrix starts with an upper bound from the stack as a
whole (the least of the caller's, e.g. ``σ_max``, the Frobenius norm and the Collatz–Wielandt
bound on ``ρ(|M|)`` from a stacked power iteration: ``μ_D(M) ≤ ρ(|M|)``); the matrix with the
largest bound is optimised with ``floor`` the largest value located so far (so that it stops as
soon as it cannot be the maximum), starting from that maximum's scaling, until no bound is above
it.  On a frequency sweep this optimises a handful of the matrices, usually one.  A caller that
can evaluate further matrices (the sensitivity at grid points between the stack's) passes
``refine``: it is asked for the neighbours of the worst entry, those are swept the same way, and
again while the worst entry moves.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["MuBound", "MuMax", "RTOL", "mu_bound", "mu_max", "mu_values", "sigma_max"]

RTOL = 1e-8
"""Default relative gap between the upper bound returned and its certified lower bound."""
_WEIGHT = 1e-15
"""Singular values of Schatten weight below this are left out of the Hessian's pair terms."""
_TOP = 8
"""The first ``p`` makes the weight of the ``_TOP + 1``-th singular value about ``_WEIGHT``."""
_P_GROWTH = 8.0
_GAP_AT_P = 16.0
"""At the minimum of ``Φ_p`` the certified gap is a few times ``1 / p`` (the cluster's spread): ``p``
is raised as soon as the gap is within ``_GAP_AT_P / p``."""
_EPS = 4 * np.finfo(float).eps
_TINY = np.finfo(float).tiny
_MAX_STEP = 4.0
"""Largest change of any ``log d_i`` in one Newton step."""
_POWER_ITERATIONS = 60


@dataclass(frozen=True)
class MuBound:
    """``μ_D`` of one matrix.

    Attributes
    ----------
    value : float
        Upper bound ``σ_max(D M D⁻¹)`` at ``scaling`` (the infimum itself when the matrix is
        reducible and the infimum is only approached, ``scaling`` None then).
    lower : float
        Certified lower bound on ``μ_D`` (and on ``μ`` when it comes from ``ρ(Q M)``).
    scaling : ndarray or None
        Positive ``d`` (shape (m,)) with ``σ_max(diag(d) M diag(d)⁻¹) = value``.
    converged : bool
        ``value - lower ≤ rtol · value``.
    pruned : bool
        Stopped because ``value`` fell to the caller's ``floor`` (``value`` is an upper bound then).
    iterations : int
        Newton iterations.
    """

    value: float
    lower: float
    scaling: np.ndarray | None
    converged: bool
    pruned: bool = False
    iterations: int = 0


@dataclass(frozen=True)
class MuMax:
    """Largest ``μ_D`` over a stack (and any refinement).

    Attributes
    ----------
    value : float
        ``max_k μ_D(M_k)`` (upper bound, within ``rtol`` of the maximum when ``converged``).
    index : int
        Where: an index into the stack, or ``len(M) + j`` for the ``j``-th refined matrix (refined
        matrices numbered in the order ``refine`` returned them).
    lower : float
        Certified lower bound on the maximum.
    scaling : ndarray or None
        ``D`` at the worst matrix.
    converged : bool
    bounds : ndarray, shape (F,)
        Upper bound on ``μ_D`` of every stack entry (the value itself where the entry was the
        worst, else whatever bound showed it could not be).
    optimised : int
        Matrices whose stacked bound did not settle them: each needed at least a scaled SVD (most
        of those stop there, pruned).
    iterations : int
        Newton iterations over all of them.
    """

    value: float
    index: int
    lower: float
    scaling: np.ndarray | None
    converged: bool
    bounds: np.ndarray
    optimised: int
    iterations: int = 0


def sigma_max(M: np.ndarray) -> np.ndarray:
    """``σ_max`` of each matrix of a stack (shape (..., m, m)), from the largest eigenvalue of the
    Gram matrix (about half the cost of singular values, full relative accuracy for σ_max)."""
    M = np.asarray(M)
    G = np.conj(np.swapaxes(M, -1, -2)) @ M
    return np.sqrt(np.maximum(np.linalg.eigvalsh(G)[..., -1], 0.0))


# -- one matrix -------------------------------------------------------------------------------


def _scaled(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    e = np.exp(x - 0.5 * (x.max() + x.min()))
    return (e[:, None] * M) / e[None, :]


def _svd(A: np.ndarray):
    U, s, Vh = np.linalg.svd(A)
    return U, s, np.conj(Vh.T)


def _log_weights(s: np.ndarray, p: float) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return p * np.log(s / s[0])


def _phi(s: np.ndarray, p: float) -> float:
    if not s[0] > 0:
        return -math.inf
    return math.log(s[0]) + math.log(float(np.exp(_log_weights(s, p)).sum())) / p


def _model(A, U, s, V, p):
    """``Φ_p``, its gradient and Hessian in ``x`` (shape (m,), (m, m)), the normalised weights and
    the indices ``T`` of the singular values that carry weight."""
    m = len(s)
    w = np.exp(_log_weights(s, p))
    total = w.sum()
    phi = math.log(s[0]) + math.log(total) / p
    w /= total
    T = np.nonzero(w >= _WEIGHT)[0]
    wT, sT = w[T], s[T]
    aU, aV = np.abs(U[:, T]) ** 2, np.abs(V[:, T]) ** 2
    Gj = aU - aV  # gradient of log σ_j, one column per j in T
    g = Gj @ wT
    # the j = k terms of the second-order formula and the -∇Φ∇Φᵀ of the log, combined:
    # p Cov_w(∇ log σ_j) - E_w[∇ log σ_j ∇ log σ_jᵀ]
    Gc = Gj - g[:, None]
    H = p * (Gc * wT) @ Gc.T - (Gj * wT) @ Gj.T
    # second derivative of the scaled matrix, A'' = D²A - 2DAD + AD² along diag(d)
    H += np.diag((aU + aV) @ wT)
    C = A * ((np.conj(U[:, T]) * (wT / sT)) @ V[:, T].T)
    H -= np.real(C + C.T)
    # pairs (j, k), j ≠ k, at least one of them weighted: divided differences of σ^(p-1)
    weighted = np.zeros(m, bool)
    weighted[T] = True
    count = np.where(weighted, 1.0, 2.0)  # (k, j) with k unweighted is not visited from k
    for j, wj, sj in zip(T, wT, sT):
        big = np.maximum(sj, s)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.log(np.minimum(sj, s) / big)  # ≤ 0
            q = np.where(d < 0, np.expm1((p - 1.0) * d) / np.expm1(d), p - 1.0)
            wb = np.where(sj >= s, wj, w)
            dm = np.where(big > 0, wb / big**2 * q, 0.0)
            dp = np.where(s > 0, (wj / sj + w / np.where(s > 0, s, 1.0)) / (sj + s), 0.0)
        cm = dm * (sj + s) ** 2 / 4 * count
        cp = dp * (sj - s) ** 2 / 4 * count
        cm[j] = cp[j] = 0.0
        uj, vj = np.conj(U[:, [j]]), np.conj(V[:, [j]])
        Gm = uj * U - vj * V
        Gp = uj * U + vj * V
        H += np.real((Gm * cm) @ np.conj(Gm.T)) + np.real((Gp * cp) @ np.conj(Gp.T))
    return phi, g, H, w, T


def _dual_lower(A: np.ndarray, VW: np.ndarray) -> float:
    """Lower bound on ``μ_D`` from ``Y = VW VWᴴ ⪰ 0`` (``VW``: shape (m, r)):
    ``μ_D² ≥ min_i (A Y Aᴴ)_ii / Y_ii`` over the ``i`` with ``Y_ii > 0`` (``A`` any diagonal
    scaling of ``M``: the ratio does not depend on it).  Also tried on the principal submatrices
    that leave out the rows where ``Y_ii`` is tiny (``μ_D`` of a principal submatrix is a lower
    bound too): their ratios are rounding-level noise otherwise."""
    Yd = (np.abs(VW) ** 2).sum(axis=1)
    top = Yd.max(initial=0.0)
    if not top > 0:
        return 0.0
    best = 0.0
    for tau in (0.0, 1e-12, 1e-8, 1e-4):
        J = Yd > tau * top
        if tau == 0.0:
            num = (np.abs(A @ VW) ** 2).sum(axis=1)[J]
        else:
            num = (np.abs(A[np.ix_(J, J)] @ VW[J]) ** 2).sum(axis=1)
        best = max(best, float(np.min(num / Yd[J])))
    return math.sqrt(best)


def _cluster_lower(A: np.ndarray, U: np.ndarray, s: np.ndarray, V: np.ndarray, nested: bool = True) -> float:
    """Dual lower bound (:func:`_dual_lower`) from the clusters of the top singular values.

    Inside a cluster the singular vectors are only determined to ``ε / spread`` (their subspace
    is well determined), so weights on individual vectors (as the gradient's) cannot certify
    beyond that; instead, for each cluster ``C`` (the singular values within ``10⁻ᵏ`` of
    ``σ_max``, ``k = 1 … 10``, and the top one alone), the Hermitian ``W`` (``tr W = 1``) that
    makes ``diag(U_C W U_Cᴴ) = diag(V_C W V_Cᴴ)`` in the least-squares sense (at a minimum of the
    scaling problem a positive semidefinite one does, exactly: the subgradient condition),
    clipped to ``W ⪰ 0``, gives ``Y = V_C W V_Cᴴ``.

    Where ``Y`` has rows at rounding level (the minimum is approached as some of ``D`` goes to 0
    or ∞: a nearly reducible matrix), their ratios are noise and the bound of the principal
    submatrix of the other rows (``μ_D`` of a principal submatrix is a lower bound) is taken
    too, from that submatrix's own singular vectors (``nested``)."""
    best, seen, rows = 0.0, set(), []
    for k in range(0, 11):
        C = 1 if k == 0 else int(np.count_nonzero(s >= s[0] * (1 - 10.0**-k)))
        if (k > 0 and C < 2) or C in seen or C > 12:
            continue
        seen.add(C)
        W = np.ones((1, 1)) if C == 1 else _balanced_weights(U[:, :C], V[:, :C])
        if W is None:
            continue
        VW = V[:, :C] @ _sqrtm(W)
        lb = _dual_lower(A, VW)
        if lb > best:
            best, rows = lb, (np.abs(VW) ** 2).sum(axis=1)
    if nested and len(rows):
        tried = set()
        for tau in (1e-10, 1e-7, 1e-4):
            J = np.nonzero(rows >= tau * rows.max())[0]
            if len(J) < 2 or len(J) == len(rows) or len(J) in tried:
                continue
            tried.add(len(J))
            AJ = A[np.ix_(J, J)]
            best = max(best, _cluster_lower(AJ, *_svd(AJ), nested=False))
    return best


def _balanced_weights(U: np.ndarray, V: np.ndarray) -> np.ndarray | None:
    """``W ⪰ 0``, ``tr W = 1`` (shape (r, r)) with ``diag(U W Uᴴ) ≈ diag(V W Vᴴ)``: least squares
    with the trace constraint over Hermitian ``W``, then its eigenvalues clipped at 0."""
    r = U.shape[1]
    basis = []
    for a in range(r):
        E = np.zeros((r, r), complex)
        E[a, a] = 1.0
        basis.append(E)
    for a in range(r):
        for b in range(a + 1, r):
            E = np.zeros((r, r), complex)
            E[a, b] = E[b, a] = 1.0
            basis.append(E)
            E = np.zeros((r, r), complex)
            E[a, b], E[b, a] = 1j, -1j
            basis.append(E)
    G = np.stack([np.einsum("ia,ab,ib->i", U, E, np.conj(U)).real - np.einsum("ia,ab,ib->i", V, E, np.conj(V)).real
                  for E in basis], axis=1)  # (m, r²)
    n = G.shape[1]
    t = np.zeros(n)
    t[:r] = 1.0
    K = np.zeros((n + 1, n + 1))
    K[:n, :n] = G.T @ G
    K[:n, n] = K[n, :n] = t
    rhs = np.zeros(n + 1)
    rhs[n] = 1.0
    c = np.linalg.lstsq(K, rhs, rcond=None)[0][:n]
    W = sum(ck * E for ck, E in zip(c, basis))
    lam, Q = np.linalg.eigh(0.5 * (W + np.conj(W.T)))
    lam = np.maximum(lam, 0.0)
    if not lam.sum() > 0:
        return None
    return (Q * (lam / lam.sum())) @ np.conj(Q.T)


def _phase_lower(M: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
    """``ρ(Q M) ≤ μ(M)`` for the diagonal unitary ``Q`` with ``Q_ii = phase(v_i / u_i)``, which makes
    ``v`` an eigenvector of ``Q D M D⁻¹`` (eigenvalue ``σ_max``) wherever ``|u_i| = |v_i|``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        q = v * np.conj(u)
        q = np.where(np.abs(q) > 0, q / np.abs(q), 1.0)
    return float(np.abs(np.linalg.eigvals(q[:, None] * M)).max())


def _perron(B: np.ndarray, iterations: int = _POWER_ITERATIONS) -> tuple[float, np.ndarray]:
    """For ``B = |M|``: the Collatz–Wielandt upper bound ``max_i (B r)_i / r_i ≥ ρ(B) ≥ μ_D(M)``
    and the Perron scaling ``log d = ½ log(l / r)`` (left and right power-iteration vectors, ``B``
    lifted by ``1e-14 max B`` so that they stay positive), with which ``σ_max(D M D⁻¹) ≤ ρ(B)``."""
    m = B.shape[0]
    Bp = B + max(1e-14 * B.max(initial=0.0), _TINY)
    r = np.ones(m)
    l = np.ones(m)
    for _ in range(iterations):
        r = Bp @ r
        r /= r.max()
        l = l @ Bp
        l /= l.max()
    with np.errstate(divide="ignore", invalid="ignore"):
        cw = float(np.max((Bp @ r) / r))
        x = 0.5 * np.log(l / r)
    if not np.all(np.isfinite(x)):
        x = np.zeros(m)
    return cw, x


def _components(M: np.ndarray) -> list[np.ndarray] | None:
    """The strongly connected components of the graph of ``M``'s non-zero entries when there is
    more than one (``μ_D`` is then the largest over the diagonal blocks: the off-diagonal blocks of
    a block-triangular matrix scale away), else None."""
    if np.all(M != 0):
        return None
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    n, labels = connected_components(csr_matrix(M != 0), directed=True, connection="strong")
    if n == 1:
        return None
    return [np.nonzero(labels == c)[0] for c in range(n)]


def mu_bound(M: np.ndarray, *, rtol: float = RTOL, start: np.ndarray | None = None,
             floor: float = -math.inf, maxiter: int = 200) -> MuBound:
    """``μ_D(M) = inf_D σ_max(D M D⁻¹)`` for one complex square matrix ``M`` (shape (m, m)).

    Parameters
    ----------
    rtol : float
        Relative gap between the value and its certified lower bound at which to stop.
    start : ndarray, optional
        Starting scaling ``d > 0`` (shape (m,)), e.g. the one of a neighbouring frequency; the
        Perron scaling of ``|M|`` or no scaling where either is better.
    floor : float
        Stop as soon as the upper bound is at or below it (``pruned``).
    maxiter : int
        Newton iterations at most.
    """
    M = np.asarray(M, complex)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"mu_bound needs a square matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError("mu_bound: matrix has non-finite entries")
    m = M.shape[0]
    if m == 0:
        return MuBound(0.0, 0.0, np.ones(0), True)
    if m == 1:
        a = float(abs(M[0, 0]))
        return MuBound(a, a, np.ones(1), True)
    parts = _components(M)
    if parts is not None:
        return _by_components(M, parts, rtol, floor, maxiter)
    _, x = _perron(np.abs(M))
    return _descend(M, x, [None if start is None else np.log(np.asarray(start, float))], rtol, floor, maxiter)


def _by_components(M, parts, rtol, floor, maxiter) -> MuBound:
    best, lower, conv, its = 0.0, 0.0, True, 0
    for idx in sorted(parts, key=len, reverse=True):
        if len(idx) == 1:
            r = MuBound(float(abs(M[idx[0], idx[0]])), float(abs(M[idx[0], idx[0]])), None, True)
        else:
            r = mu_bound(M[np.ix_(idx, idx)], rtol=rtol, floor=max(floor, best), maxiter=maxiter)
        its += r.iterations
        lower = max(lower, r.lower)
        if r.value > best:
            best, conv = r.value, r.converged
    pruned = best <= floor
    return MuBound(best, lower, None, bool(conv and not pruned), pruned, its)


def _descend(M, x, starts, rtol, floor, maxiter) -> MuBound:
    """Newton's method on ``Φ_p`` from the best of the Perron scaling ``x``, no scaling and the
    scalings ``starts`` (log-scalings, or None)."""
    m = M.shape[0]
    lower = float(np.abs(np.diagonal(M)).max())
    candidates = [x, np.zeros(m)] + [xs for xs in starts if xs is not None]
    x = min(candidates, key=lambda xc: float(sigma_max(_scaled(M, xc))))
    A = _scaled(M, x)
    U, s, V = _svd(A)
    best_ub, best_x = float(s[0]), x
    k = min(m, _TOP + 1) - 1
    ratio = s[0] / s[k] if s[k] > 0 else math.inf
    p_cap = 100.0 / rtol
    p = min(max(4.0, -math.log(_WEIGHT) / math.log(ratio)), p_cap) if ratio > 1 else p_cap
    converged = pruned = False
    it = 0
    lam, hint, first_lam = 0.0, 0.0, None
    stages: list[tuple[float, float, np.ndarray]] = []  # (p, upper bound, x) when p was raised
    model = _model(A, U, s, V, p)
    while True:
        phi, g, H, w, T = model
        if s[0] < best_ub:
            best_ub, best_x = float(s[0]), x
        lower = max(lower, _dual_lower(A, V[:, T] * np.sqrt(w[T])))
        gap = (best_ub - lower) / best_ub
        if gap <= rtol:
            converged = True
            break
        if best_ub <= floor:
            pruned = True
            break
        if it >= maxiter:
            break
        # a simple σ_max, well apart from the next: Newton's method on log σ_max itself
        smooth = len(T) == 1 and s[1] < (1 - 1e-3) * s[0]
        advance = not smooth and gap <= _GAP_AT_P / p and p < p_cap  # the smoothing is what is left
        if not advance:
            step = _newton_step(M, x, model, p, lam, hint, smooth, rtol)
            if step is not None:
                it += 1
                x, A, U, s, V, model, (used, rho) = step
                if first_lam is None:
                    first_lam = used
                # trust the full step again after a step the model predicted well; else keep damping
                if used > 0.0:
                    hint = used
                lam = 0.0 if rho > 0.75 else (used if rho > 0.25 else 2 * used)
                continue
            # converged at this p, or no descent left at rounding level: certify, else raise p
            if smooth or p >= p_cap:
                lower = max(lower, _phase_lower(A, U[:, 0], V[:, 0]))
                if not smooth:
                    lower = max(lower, _cluster_lower(A, U, s, V))
                converged = best_ub - lower <= rtol * best_ub
                break
            lower = max(lower, _cluster_lower(A, U, s, V))
            if best_ub - lower <= rtol * best_ub:
                converged = True
                break
            if len(stages) >= 2 and stages[-2][1] - best_ub <= 0.1 * rtol * best_ub:
                break  # the value no longer moves (its certificate is what lags: see _cluster_lower)
        stages.append((p, best_ub, x))
        p = min(p * _P_GROWTH, p_cap)
        lam, first_lam = _P_GROWTH * (first_lam or 0.0), None  # the damping scales with p
        hint = lam
        model = _model(A, U, s, V, p)
        if len(stages) >= 2:
            # the minimisers of Φ_p approach the minimum as x* + c / p: extrapolate to the new p
            (p1, _, x1), (p2, _, x2) = stages[-2], stages[-1]
            xp = x2 + (x2 - x1) * (1 / p - 1 / p2) / (1 / p2 - 1 / p1)
            Ap = _scaled(M, xp)
            Up, sp, Vp = _svd(Ap)
            if _phi(sp, p) < model[0]:
                x, A, U, s, V = xp, Ap, Up, sp, Vp
                model = _model(A, U, s, V, p)
    d = np.exp(best_x - 0.5 * (best_x.max() + best_x.min()))
    return MuBound(best_ub, min(lower, best_ub), d, converged, pruned, it)


def _newton_step(M, x, model, p, lam, hint, smooth, rtol):
    """One damped Newton step on ``Φ_p`` from ``x``: (x, A, U, s, V, model, (damping used, ratio of
    the decrease to the one predicted)), or None
    when there is none to take (converged at this ``p``, or no decrease of ``Φ_p`` or of its
    gradient left to find).

    1 is in the null space of the Hessian (a common factor of ``D`` changes nothing) and is fixed
    by a rank-one term.  Steps are damped (Levenberg-Marquardt, ``lam``) when the full Newton step
    does not decrease ``Φ_p`` (from ``lam``, or from ``hint / 4`` when ``lam`` is 0: the damping
    that last worked): across a cluster ``Φ_p`` is a softened max, nearly flat on one side of the
    kink.  Where the decrease the full step predicts is below what ``Φ_p`` resolves
    (rounding), the full step is taken if it halves the gradient (Newton's method for
    ``∇Φ_p = 0``: the certificates need the gradient small, not ``Φ_p``)."""
    m = len(x)
    phi, g, H, w, T = model
    trace = float(np.trace(H))
    Hr = H + (trace / m**2) * np.ones((m, m)) + (1e-14 * trace / m) * np.eye(m)
    resolution = _EPS * (1.0 + abs(phi))

    def direction(lam):
        try:
            dx = -np.linalg.solve(Hr + lam * np.eye(m), g)
        except np.linalg.LinAlgError:
            dx = -g
        big = float(np.abs(dx).max())
        if big > _MAX_STEP:
            dx *= _MAX_STEP / big
        return dx, float(-g @ dx), big

    def trial(dx):
        xn = x + dx
        An = _scaled(M, xn)
        Un, sn, Vn = _svd(An)
        return xn, An, Un, sn, Vn

    dx, dec, big = direction(0.0)
    if not dec > 0 or (smooth and big <= _MAX_STEP and dec <= 0.02 * rtol):
        return None
    if dec <= 100 * resolution:
        xn, An, Un, sn, Vn = trial(dx)
        if _phi(sn, p) <= phi + 100 * resolution:
            new = _model(An, Un, sn, Vn, p)
            if np.linalg.norm(new[1]) <= 0.5 * np.linalg.norm(g):
                return xn, An, Un, sn, Vn, new, (0.0, 1.0)
        return None
    for _ in range(16):
        if lam > 0.0:
            dx, dec, big = direction(lam)
            if not dec > resolution:
                return None
        xn, An, Un, sn, Vn = trial(dx)
        actual = phi - _phi(sn, p)
        if actual > max(1e-4 * dec, resolution):
            predicted = dec - 0.5 * float(dx @ H @ dx)
            rho = actual / predicted if predicted > 0 else 0.0
            return xn, An, Un, sn, Vn, _model(An, Un, sn, Vn, p), (lam, rho)
        lam = 8 * lam if lam > 0.0 else (hint / 4 if hint > 0.0 else 1e-4 * trace / m)
    return None


def _sqrtm(W: np.ndarray) -> np.ndarray:
    lam, Q = np.linalg.eigh(W)
    return (Q * np.sqrt(np.maximum(lam, 0.0))) @ np.conj(Q.T)


def mu_values(M: np.ndarray, *, rtol: float = RTOL) -> np.ndarray:
    """``μ_D`` of every matrix of a stack (shape (F, m, m)), shape (F,): no pruning."""
    M = np.asarray(M, complex)
    return np.array([mu_bound(Mk, rtol=rtol).value for Mk in M])


# -- stacks -------------------------------------------------------------------------------------


def mu_max(M: np.ndarray, *, upper: np.ndarray | None = None, rtol: float = RTOL,
           start: np.ndarray | None = None,
           refine: Callable[[int], np.ndarray | None] | None = None, max_refinements: int = 4) -> MuMax:
    """``max_k μ_D(M_k)`` over a stack ``M`` (shape (F, m, m)), pruned (see the module notes).

    Parameters
    ----------
    upper : ndarray, optional
        Upper bounds on ``μ_D(M_k)`` (shape (F,)) the caller already has, e.g. ``σ_max(M_k)``.
    rtol : float
        Relative accuracy of the maximum (of its certificate at the worst entry).
    start : ndarray, optional
        A scaling ``d > 0`` (shape (m,)) to try on every optimised entry, besides the Perron
        scaling of its own ``|M|`` and the scaling of the worst entry found so far.
    refine : callable, optional
        ``refine(k)`` returns the matrices to add around entry ``k`` (an index as
        ``MuMax.index``), shape (F', m, m), or None / an empty array when there are none: for
        a caller that can evaluate ``M`` between the points of the stack.  Called with the worst
        entry, and again while the worst entry moves to a refined one (at most
        ``max_refinements`` times).

    Raises
    ------
    ValueError
        Non-finite entries (in the stack or in refined matrices).
    """
    M = np.asarray(M, complex)
    if M.ndim != 3 or M.shape[1] != M.shape[2]:
        raise ValueError(f"mu_max needs a stack of square matrices, got shape {M.shape}")
    F = M.shape[0]
    sweep = _Sweep(M.shape[1], rtol, None if start is None else np.log(np.asarray(start, float)))
    sweep.add(M, upper)
    sweep.run()
    for _ in range(max_refinements if refine is not None and F else 0):
        before = sweep.worst
        extra = refine(before)
        if extra is None or len(extra) == 0:
            break
        sweep.add(np.asarray(extra, complex), None)
        sweep.run()
        if sweep.worst == before:
            break
    r = sweep.result
    if r is None:  # empty stack
        return MuMax(0.0, -1, 0.0, None, True, np.zeros(0), 0)
    return MuMax(r.value, sweep.worst, max(r.lower, sweep.diag), r.scaling, r.converged,
                 sweep.upper[:F].copy(), sweep.optimised, sweep.iterations)


def _collatz_wielandt(B: np.ndarray, iterations: int = 40) -> np.ndarray:
    """``max_i (B r)_i / r_i ≥ ρ(B)`` for a stack of non-negative matrices (shape (F, m, m)) from
    ``iterations`` steps of the power iteration (any positive ``r`` gives an upper bound; ``B``
    lifted by ``1e-14 max B`` keeps ``r`` positive), shape (F,)."""
    Bp = B + np.maximum(1e-14 * B.max(axis=(1, 2), initial=0.0), _TINY)[:, None, None]
    r = np.ones(B.shape[:2] + (1,))
    for _ in range(iterations):
        r = Bp @ r
        r /= r.max(axis=1, keepdims=True)
    return ((Bp @ r) / r).max(axis=(1, 2))


class _Sweep:
    """Best-first bounding over a growing list of matrices (see :func:`mu_max`): ``upper[k]`` an
    upper bound on ``μ_D(M_k)``, first the smallest of the caller's, the Frobenius norm and the
    Collatz-Wielandt bound on ``ρ(|M_k|)`` (all stacked), then Newton's (to convergence, or until
    it is at or below the best value located so far)."""

    def __init__(self, m: int, rtol: float, start: np.ndarray | None):
        self.m, self.rtol, self.start = m, rtol, start
        self.mats: list[np.ndarray] = []
        self.upper = np.zeros(0)
        self.done: list[bool] = []
        self.heap: list[tuple[float, int]] = []
        self.result: MuBound | None = None
        self.worst = -1
        self.diag = 0.0
        self.optimised = 0
        self.iterations = 0

    def add(self, M: np.ndarray, upper: np.ndarray | None) -> None:
        if not np.all(np.isfinite(M)):
            raise ValueError("mu_max: matrices have non-finite entries")
        k0 = len(self.mats)
        B = np.abs(M)
        bound = np.minimum(np.sqrt((B**2).sum(axis=(1, 2))), _collatz_wielandt(B))
        if upper is not None:
            upper = np.asarray(upper, float)
            if upper.shape != (len(M),):
                raise ValueError(f"mu_max: upper has shape {upper.shape}, expected ({len(M)},)")
            bound = np.minimum(bound, upper)
        self.diag = max(self.diag, float(np.abs(np.diagonal(M, axis1=1, axis2=2)).max(initial=0.0)))
        self.mats.extend(M)
        self.upper = np.concatenate([self.upper, bound])
        self.done.extend([False] * len(M))
        for j in range(len(M)):
            heapq.heappush(self.heap, (-float(bound[j]), k0 + j))

    @property
    def best(self) -> float:
        return -math.inf if self.result is None else self.result.value

    def run(self) -> None:
        while self.heap and -self.heap[0][0] > self.best:  # else nothing left can beat the worst located
            _, k = heapq.heappop(self.heap)
            self.done[k] = True
            self.optimised += 1
            r = self._solve(self.mats[k])
            self.iterations += r.iterations
            self.upper[k] = r.value
            if not r.pruned and r.value > self.best:
                self.result, self.worst = r, k

    def _solve(self, Mk: np.ndarray) -> MuBound:
        floor = self.best
        if self.m == 1:
            a = float(abs(Mk[0, 0]))
            return MuBound(a, a, np.ones(1), True, a <= floor)
        parts = _components(Mk)
        if parts is not None:
            return _by_components(Mk, parts, self.rtol, floor, 200)
        _, x = _perron(np.abs(Mk))
        starts = [self.start]
        if self.result is not None and self.result.scaling is not None:
            starts.append(np.log(self.result.scaling))
        return _descend(Mk, x, starts, self.rtol, floor, 200)
