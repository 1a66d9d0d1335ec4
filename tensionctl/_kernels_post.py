"""Compiled post-processing of a closed-loop run's record: the span tensions and the
elastodynamic term, in one pass each instead of numpy's temporaries.

The simulator's loops record one row per signal (:class:`~tensionctl._kernel_types.Record`), the
rows a :class:`~tensionctl.verify.SimulationResult` holds.  These kernels compute what the result
adds from the record, with the same arithmetic as the numpy code they replace, operation for
operation, so that the results are the same to the bit (tested against it in
``tests/verify/test_post.py``):

* :func:`rows_into`: a transpose (the references' table, one row per sample);
* :func:`tensions_into`: :meth:`tensionctl.NonlinearPlant.tensions` through the kernels'
  :func:`~tensionctl._kernels.span_tension` (the law, and on a damped web ``c λ̇/λ``);
* :func:`elastodynamic_into`: :func:`tensionctl.verify.result.elastodynamic_term`, with
  ``numpy.gradient``'s differences (central inside, one-sided at the ends).

They allocate nothing and are compiled without reference counting (:func:`tensionctl._jit.njit`).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from ._kernels import span_tension, tension

__all__ = ["elastodynamic_into", "rows_into", "tensions_into"]


@njit(refcount=False)
def rows_into(A: np.ndarray, last: int, out: np.ndarray) -> None:
    """``out[i, k] = A[k, i]`` for the first ``last`` rows of ``A`` (n, m) into ``out`` (m, >= last)."""
    m = A.shape[1]
    for k in range(last):
        for i in range(m):
            out[i, k] = A[k, i]


@njit(refcount=False)
def tensions_into(X: np.ndarray, last: int, P: tuple, x: np.ndarray, out: np.ndarray) -> None:
    """Span tensions of the first ``last`` recorded states, N, into ``out`` (n_spans, >= last):
    ``out[j, k]`` is span ``j``'s at sample ``k``.

    ``X`` (n_states, n) holds one row per state (:class:`~tensionctl._kernel_types.Record`),
    ``P`` is the plant's :class:`~tensionctl._kernel_types.PlantArrays`, ``x`` (n_states,) scratch
    for one sample's state.
    """
    ns, n = P.length.shape[0], X.shape[0]
    if P.damping == 0.0:  # an elastic web: each tension is the law's at its own stretch, a row at a time
        nr = P.radius.shape[0]
        law, stiffness = P.law, P.stiffness
        for j in range(ns):
            lam = X[nr + j]
            row = out[j]
            for k in range(last):  # branch-free but for the slack test: compiled to vector code
                row[k] = tension(lam[k], law, stiffness)
        return
    for k in range(last):
        for i in range(n):
            x[i] = X[i, k]
        for j in range(ns):
            out[j, k] = span_tension(x, j, P)


@njit(refcount=False)
def elastodynamic_into(lam: np.ndarray, dlam: np.ndarray, last: int, dt: float, coef: float,
                       out: np.ndarray) -> None:
    """The elastodynamic term of every span (:func:`tensionctl.verify.result.elastodynamic_term`), N.

    Parameters
    ----------
    lam : ndarray (n_spans, >= last)
        Stretches, one row per span.
    dlam : ndarray (n_spans, >= last)
        Stretch rates, one row per span, 1/s.
    last : int
        Samples (at least 3; the caller gives zeros below).
    dt : float
        Sample time, s.
    coef : float
        ``-(ρ/12) A (h² + b²)``, kg m (as the numpy function forms it).
    out : ndarray (n_spans, >= last)
        ``coef (¾ λ̇²/λ - ½ λ̈) / λ⁴``, λ̈ by ``numpy.gradient`` of λ̇ at spacing ``dt``.
    """
    ns = lam.shape[0]
    two_dt = 2.0 * dt
    for j in range(ns):
        lr, dr, row = lam[j], dlam[j], out[j]
        row[0] = _elastodynamic(coef, lr[0], dr[0], (dr[1] - dr[0]) / dt)
        for k in range(1, last - 1):  # the inside apart from the ends: compiled to vector code
            row[k] = _elastodynamic(coef, lr[k], dr[k], (dr[k + 1] - dr[k - 1]) / two_dt)
        row[last - 1] = _elastodynamic(coef, lr[last - 1], dr[last - 1], (dr[last - 1] - dr[last - 2]) / dt)


@njit(inline=True)
def _elastodynamic(coef: float, lk: float, ld: float, dd: float) -> float:
    """``coef (¾ λ̇²/λ - ½ λ̈) / λ⁴`` at one sample (``lk`` λ, ``ld`` λ̇, ``dd`` λ̈), as numpy forms it."""
    f = 0.75 * ld * ld / lk - 0.5 * dd
    lam2 = lk * lk
    return coef * f / (lam2 * lam2)
