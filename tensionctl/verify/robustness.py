"""Deprecated: moved to :mod:`tensionctl.studies.robustness` (the studies sit above verify and analysis).

This module forwards every name to its new home for one release, with a
:class:`DeprecationWarning`; import from ``tensionctl.studies.robustness`` instead.

The import of the new module sits inside :func:`__getattr__`: ``verify`` lies below ``studies``
and does not import it at load time (``tests/test_layering.py`` exempts exactly these
forwarding imports).
"""

from __future__ import annotations

import warnings
from typing import Any


def __getattr__(name: str) -> Any:
    if name.startswith("__") and name != "__all__":
        raise AttributeError(name)
    from ..studies import robustness as new  # the layering exemption: a shim forwards upward

    warnings.warn(f"tensionctl.verify.robustness.{name} has moved: import it from tensionctl.studies.robustness",
                  DeprecationWarning, stacklevel=2)
    return getattr(new, name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | {"__all__"})
