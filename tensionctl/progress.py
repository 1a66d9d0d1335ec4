"""Progress on standard error for the jobs that take more than a couple of seconds.

A core-layer module (any layer may import it) built on `tqdm`_.  Everything it prints goes to
standard error, never to standard output, so ``--format json`` output stays parseable; and it
prints only when

* it is enabled: explicitly (``enabled=True``, as a library function passes its own
  ``progress: bool`` argument), or, with ``enabled=None``, by the ambient setting of
  :func:`scope` (off unless a caller, the command line, turns it on), and
* standard error is a terminal, unless the environment variable ``TENSIONCTL_PROGRESS`` is
  ``always`` (for example a CI log that wants to see the stages); ``never`` silences it
  everywhere.

The API:

:func:`progress`
    wrap an iterable: ``for p in progress(points, desc="strain sweep", enabled=flag): ...``
:func:`bar`
    a context manager for work reported through callbacks: ``with bar(total=n, desc=...) as b:
    ... b.advance()`` (``b.describe(text)`` changes the label, ``b.postfix(text)`` the tail)
:func:`note`
    one line, for example a stage that has no count: ``note("writing figures")``
:func:`compile_notice`
    the one line before the first numba compile of a closed-loop kernel in a process, printed
    only when numba's on-disk cache has no entry for that kernel yet
:func:`scope`
    ``with scope(True): ...``: the ambient setting for ``enabled=None`` (the CLI's ``--quiet``)
:func:`active`
    whether a call with that ``enabled`` would print

.. _tqdm: https://tqdm.github.io/
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
from pathlib import Path
from typing import IO, Any, Iterable, Iterator, TypeVar

__all__ = ["ENV", "Bar", "active", "bar", "compile_notice", "note", "progress", "scope"]

T = TypeVar("T")

ENV = "TENSIONCTL_PROGRESS"
"""Environment variable: ``always`` prints progress even when standard error is not a terminal,
``never`` never prints it; anything else (or unset): only on a terminal."""

_AMBIENT: contextvars.ContextVar[bool] = contextvars.ContextVar("tensionctl_progress", default=False)
_NOTIFIED: set[str] = set()  # kernels whose compile notice this process printed


@contextlib.contextmanager
def scope(enabled: bool) -> Iterator[None]:
    """Within the block, calls with ``enabled=None`` (the compile notice, and library code that
    leaves the choice to its caller) print progress if ``enabled`` (the CLI: ``not quiet``)."""
    token = _AMBIENT.set(bool(enabled))
    try:
        yield
    finally:
        _AMBIENT.reset(token)


def _stderr() -> IO[str]:
    """Where progress goes: ``sys.stderr``, looked up at each call."""
    return sys.stderr


def active(enabled: bool | None = None, stream: IO[str] | None = None) -> bool:
    """Whether progress with this ``enabled`` would print to ``stream`` (standard error).

    Parameters
    ----------
    enabled
        ``True``/``False`` explicitly, ``None``: the ambient setting of :func:`scope`.
    stream
        Where it would print (default ``sys.stderr``, looked up at the call).
    """
    if not (_AMBIENT.get() if enabled is None else enabled):
        return False
    mode = os.environ.get(ENV, "").strip().lower()
    if mode == "never":
        return False
    if mode == "always":
        return True
    stream = _stderr() if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a file
        return False


class Bar:
    """A progress bar handed out by :func:`bar`; a silent one when progress is off."""

    def __init__(self, impl: Any | None) -> None:
        self._impl = impl

    @property
    def shown(self) -> bool:
        """Whether this bar prints."""
        return self._impl is not None

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more units done."""
        if self._impl is not None:
            self._impl.update(n)

    def update_to(self, done: int, total: int | None = None) -> None:
        """Set the count to ``done`` (of ``total``, if it changed): for ``(done, total)`` callbacks."""
        if self._impl is not None:
            if total is not None and total != self._impl.total:
                self._impl.total = total
            self._impl.update(done - self._impl.n)

    def describe(self, text: str) -> None:
        """Change the bar's label."""
        if self._impl is not None:
            self._impl.set_description_str(text)

    def postfix(self, text: str) -> None:
        """Show ``text`` after the count (for example the best value so far)."""
        if self._impl is not None:
            self._impl.set_postfix_str(text)


def _tqdm(total: int | None, desc: str, unit: str, iterable: Iterable | None = None):
    from tqdm import tqdm as _bar  # imported when a bar is shown (plain tqdm: no notebook widgets needed)

    return _bar(iterable, total=total, desc=desc, unit=unit, file=_stderr(), leave=False, dynamic_ncols=True,
                disable=False)


@contextlib.contextmanager
def bar(total: int | None = None, desc: str = "", enabled: bool | None = None, unit: str = "it") -> Iterator[Bar]:
    """A progress bar for work whose steps are reported by callbacks.

    Parameters
    ----------
    total
        Number of units (``None``: unknown, a counter without a bar).
    desc
        Label, for example ``"check"``.
    enabled
        See :func:`active`.
    unit
        Name of one unit (``"run"``, ``"point"``, ``"eval"``).

    Yields
    ------
    Bar
        Call :meth:`Bar.advance` per unit done; it prints nothing when progress is off.
    """
    impl = _tqdm(total, desc, unit) if active(enabled) else None
    try:
        yield Bar(impl)
    finally:
        if impl is not None:
            impl.close()


def progress(iterable: Iterable[T], total: int | None = None, desc: str = "", enabled: bool | None = None,
             unit: str = "it") -> Iterator[T]:
    """Iterate over ``iterable`` with a progress bar on standard error (see :func:`active`).

    ``total`` defaults to ``len(iterable)`` where it has one.  Off, this is plain iteration.
    """
    if not active(enabled):
        yield from iterable
        return
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    impl = _tqdm(total, desc, unit, iterable)
    try:
        yield from impl
    finally:
        impl.close()


def note(message: str, enabled: bool | None = None) -> None:
    """Print ``message`` as one line on standard error (through tqdm, so that it does not break
    a bar being drawn) if progress is on (see :func:`active`)."""
    if active(enabled):
        from tqdm import tqdm as _bar

        _bar.write(message, file=_stderr())


def _cached(kernel: Any) -> bool:
    """Whether numba's on-disk cache holds an index for ``kernel`` (a numba dispatcher of the
    kernels compiled by :func:`tensionctl._jit.njit`): a file ``<module>.<name>-<line>.py*.nbi``
    in the kernels' cache folder.  Cheap (a glob); it cannot tell a signature the index lacks."""
    from ._jit import cache_dir

    func = getattr(kernel, "py_func", None)
    if func is None:
        return False
    module = Path(func.__code__.co_filename).stem  # numba names the index after the source file
    name = func.__qualname__.replace("<", "").replace(">", "")  # as numba does ("<locals>")
    root = Path(cache_dir())
    return root.is_dir() and any(root.rglob(f"{module}.{name}-*.nbi"))


def compile_notice(kernel: Any, what: str = "the closed-loop simulator", seconds: float = 25.0,
                   enabled: bool | None = None) -> bool:
    """Say, once per process and kernel, that ``kernel`` is about to compile.

    Call it right before the first call of a numba kernel in the process (when its
    ``signatures`` are empty).  Prints ``compiling <what> (first run only, about <seconds> s)...``
    if progress is on and numba's cache has no entry for the kernel yet (:func:`_cached`).

    Returns
    -------
    bool
        Whether it printed.
    """
    key = f"{getattr(kernel, '__module__', '')}.{getattr(kernel, '__name__', repr(kernel))}"
    if key in _NOTIFIED or not active(enabled) or _cached(kernel):
        return False
    _NOTIFIED.add(key)
    note(f"compiling {what} (first run only, about {seconds:.0f} s)...", enabled=True)
    return True
