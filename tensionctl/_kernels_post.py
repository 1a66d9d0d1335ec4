"""Compiled post-processing of a closed-loop run's record: one signal per row, the span tensions
and the elastodynamic term, in one pass each instead of numpy's temporaries.

The simulator's loops record one row per sample (:class:`~tensionctl._kernel_types.Record`);
a :class:`~tensionctl.verify.SimulationResult` holds one contiguous array per signal.  These
kernels turn the first into the second and compute what the result adds from the record, with
the same arithmetic as the numpy code they replace, operation for operation, so that the
results are the same to the bit (tested against it in ``tests/verify/test_post.py``):

* :func:`rows_into`: the transpose;
* :func:`tensions_into`: :meth:`tensionctl.NonlinearPlant.tensions` through the kernels'
  :func:`~tensionctl._kernels.span_tension` (the law, and on a damped web ``c λ̇/λ``);
* :func:`elastodynamic_into`: :func:`tensionctl.verify.result.elastodynamic_term`, with
  ``numpy.gradient``'s differences (central inside, one-sided at the ends).

They allocate nothing and are compiled without reference counting (:func:`tensionctl._jit.njit`).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from ._kernels import span_tension

__all__ = ["elastodynamic_into", "rows_into", "tensions_into"]


@njit(refcount=False)
def rows_into(A: np.ndarray, last: int, out: np.ndarray) -> None:
    """``out[i, k] = A[k, i]`` for the first ``last`` rows of ``A`` (n, m) into ``out`` (m, >= last)."""
    m = A.shape[1]
    for k in range(last):
        for i in range(m):
            out[i, k] = A[k, i]


@njit(refcount=False)
def tensions_into(X: np.ndarray, last: int, P: tuple, out: np.ndarray) -> None:
    """Span tensions of the first ``last`` recorded states ``X`` (n, n_states), N, into ``out``
    (n_spans, >= last): ``out[j, k]`` is span ``j``'s at sample ``k`` (``P`` the plant's
    :class:`~tensionctl._kernel_types.PlantArrays`)."""
    ns = P.length.shape[0]
    for k in range(last):
        x = X[k]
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
    dlam : ndarray (n, n_spans)
        Stretch rates as recorded, one row per sample, 1/s.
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
        for k in range(last):
            if k == 0:
                dd = (dlam[1, j] - dlam[0, j]) / dt
            elif k == last - 1:
                dd = (dlam[k, j] - dlam[k - 1, j]) / dt
            else:
                dd = (dlam[k + 1, j] - dlam[k - 1, j]) / two_dt
            ld = dlam[k, j]
            lk = lam[j, k]
            f = 0.75 * ld * ld / lk - 0.5 * dd
            lam2 = lk * lk
            out[j, k] = coef * f / (lam2 * lam2)
