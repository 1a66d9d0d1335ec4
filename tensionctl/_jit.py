"""Compilation of the closed-loop kernels with numba, when it can be imported.

The kernels (:mod:`tensionctl._kernels`) are plain numerical Python; :func:`njit` compiles them
to machine code (cached on disk next to the source, so a process pays the compile once per
machine).  Importing this module does not import numba: :func:`available` does, on first use.
"""

from __future__ import annotations

import functools
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

__all__ = ["available", "njit"]


@functools.cache
def available() -> bool:
    """Whether numba can be imported (the compiled simulator needs it)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def njit(fn: F | None = None, *, inline: bool = False):
    """Compile ``fn`` in nopython mode with an on-disk cache (numba must be importable).

    ``inline=True`` inlines it into its jitted callers at numba's IR level: for the small
    functions called every sample with tuples of arrays, whose call overhead (reference counts
    of every array passed) would otherwise cost as much as their arithmetic.
    """
    import numba

    def wrap(f: F) -> F:
        return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always" if inline else "never")(f)

    return wrap if fn is None else wrap(fn)
