"""Compilation of the closed-loop kernels with numba, when it can be imported.

The kernels (:mod:`tensionctl._kernels` and its siblings ``_kernels_*.py``) and the equations
they inline (:mod:`tensionctl.equations`) are plain numerical Python; :func:`njit` compiles them
to machine code, cached on disk so that a process pays the compile once per machine.
Importing this module does not import numba: :func:`available` does, on first use.

numba keys a cached function on its own source file only, so a change in an inlined callee in
another file (an equation) would leave a stale compiled kernel in the cache.  :func:`njit`
therefore points numba's cache at a folder named after a digest of every kernel source file
(:func:`cache_dir`): an edit anywhere in them starts a fresh cache.

The closed loops are compiled without numba's reference counting (``njit(refcount=False)``):
they allocate nothing (their caller passes every array, scratch included), so counting the
references of arrays their caller owns is pure overhead, and it was most of a sample's cost:
every named tuple of arrays handed to an inlined helper counts each array in it, every call;
the loops ran 7-10x slower with it on the 5-span line (issue 16; measured against numba
structrefs and flat arguments in ``benchmarks/bench_kernel_calls.py``).
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

__all__ = ["available", "cache_dir", "kernel_sources", "njit", "refcount_off_supported"]

_PACKAGE = Path(__file__).resolve().parent


@functools.cache
def available() -> bool:
    """Whether numba can be imported (the compiled simulator needs it)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def kernel_sources() -> list[Path]:
    """The source files whose code the compiled kernels contain: ``_kernels*.py``,
    ``equations.py`` and this module."""
    return sorted([*_PACKAGE.glob("_kernels*.py"), _PACKAGE / "equations.py", Path(__file__).resolve()])


@functools.cache
def cache_dir() -> Path:
    """numba's cache folder for the kernels: ``kernels-<digest>`` (the first 16 hex digits of
    the SHA-256 of :func:`kernel_sources`) under ``$NUMBA_CACHE_DIR`` if set, else in the
    package's ``__pycache__`` if writable, else in ``~/.cache/tensionctl``."""
    digest = hashlib.sha256()
    for path in kernel_sources():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    name = f"kernels-{digest.hexdigest()[:16]}"
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / name
    local = _PACKAGE / "__pycache__"
    if os.access(local if local.exists() else _PACKAGE, os.W_OK):
        return local / name
    return Path.home() / ".cache" / "tensionctl" / name


@functools.cache
def refcount_off_supported() -> bool:
    """Whether the installed numba compiles a function without its reference counting (the
    ``_nrt`` target option, there since numba 0.49): :func:`njit` ``refcount=False`` needs it,
    and without it compiles with the counting (the same results, slower)."""
    from numba.core.cpu import CPUTargetOptions

    return hasattr(CPUTargetOptions, "_nrt")


def njit(fn: F | None = None, *, inline: bool = False, refcount: bool = True):
    """Compile ``fn`` in nopython mode with an on-disk cache (numba must be importable).

    ``inline=True`` inlines it into its jitted callers at numba's IR level: for the small
    functions called every sample with tuples of arrays, whose call overhead (reference counts
    of every array passed) would otherwise cost as much as their arithmetic.

    ``refcount=False`` compiles it without numba's runtime (reference counts and allocation):
    for a function that allocates nothing (``np.empty`` in it fails to compile) and keeps no
    array beyond its call, whose arguments the Python caller holds meanwhile.  The helpers it
    inlines are compiled with it; called from Python on their own they keep the counting.
    """
    import numba

    options = dict(cache=True, nogil=True, error_model="numpy", inline="always" if inline else "never")
    if not refcount and refcount_off_supported():
        options["_nrt"] = False

    def wrap(f: F) -> F:
        # numba reads CACHE_DIR when the decorator sets up the function's cache (not later), so
        # it is set only around the decoration and other numba users in the process keep theirs
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(cache_dir())
        try:
            return numba.njit(**options)(f)
        finally:
            numba.config.CACHE_DIR = saved

    return wrap if fn is None else wrap(fn)
