"""BLAS on one thread for the small dense kernels of design and analysis.

The per-zone Riccati equations (matrices of 2 to 6), the zero-order holds of the zone blocks and
the banded loop sweeps (blocks of about 18) are far too small for a second BLAS thread to pay;
OpenBLAS still starts one, and when the machine's other core is busy it spins waiting for it
(measured on 2 cores at 101 zones: the decentralised LQR design took 0.16-0.30 s on one thread
against 0.48-1.44 s on two with the other core idle; the margins 2 s against 36 s with it busy).

:func:`one_blas_thread` limits every BLAS library loaded in the process (numpy's and scipy's
OpenBLAS are two) through one :class:`threadpoolctl.ThreadpoolController`, built on first use:
building one looks up every loaded library, which costs about 10 ms (measured), against about
0.04 ms for a limit on a controller that exists.
"""

from __future__ import annotations

import functools
from contextlib import AbstractContextManager

__all__ = ["one_blas_thread"]


@functools.cache
def _controller():
    import importlib

    from threadpoolctl import ThreadpoolController

    for name in ("numpy", "scipy.linalg"):  # both BLAS libraries loaded before the controller lists them
        importlib.import_module(name)

    return ThreadpoolController()


def one_blas_thread() -> AbstractContextManager:
    """Context manager: every BLAS library of the process on one thread inside it (the previous
    limits restored on leaving; nesting is allowed)."""
    return _controller().limit(limits=1, user_api="blas")
