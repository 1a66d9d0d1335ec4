"""Deprecated: moved to :mod:`tensionctl.studies.bench` (the studies have a package of their own).

This module forwards every name to its new home for one release, with a
:class:`DeprecationWarning`; import from ``tensionctl.studies.bench`` instead.
"""

from __future__ import annotations

import warnings
from typing import Any


def __getattr__(name: str) -> Any:
    if name.startswith("__") and name != "__all__":
        raise AttributeError(name)
    from .studies import bench as new  # the top layer: imports any layer

    warnings.warn(f"tensionctl.bench.{name} has moved: import it from tensionctl.studies.bench",
                  DeprecationWarning, stacklevel=2)
    return getattr(new, name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | {"__all__"})
