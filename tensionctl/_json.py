"""Strict JSON for everything tensionctl writes as JSON.

JSON has no NaN or infinity.  Python's ``json`` writes them as the bare words ``NaN`` and
``Infinity``, which strict parsers (JavaScript's ``JSON.parse``, jq, Go, serde, ...) refuse.
:func:`dumps` writes every non-finite float as ``null`` instead: an infinite margin (no
crossover), an infinite settling time (never settled) and a NaN (not measured) all read
``null``.  Numpy scalars and arrays become plain numbers and lists on the way.  Nothing else is
converted: anything ``json`` cannot write still raises, and the result is encoded with
``allow_nan=False`` so that a non-finite number this module missed raises instead of being
written.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["clean", "dumps"]


def clean(obj: Any) -> Any:
    """``obj`` with every non-finite float (also inside numpy scalars and arrays, mappings,
    lists and tuples) replaced by ``None``, numpy scalars as Python scalars and arrays as lists."""
    if isinstance(obj, dict):
        return {_key(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if isinstance(obj, np.generic):
        return clean(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def _key(key: Any) -> Any:
    return key.item() if isinstance(key, np.generic) else key


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`clean` ``(obj)`` with ``allow_nan=False``: strict JSON, ``null``
    for a non-finite number.  Other keyword arguments go to ``json.dumps``."""
    if "allow_nan" in kwargs:
        raise TypeError("tensionctl._json.dumps always writes strict JSON (allow_nan=False)")
    return json.dumps(clean(obj), allow_nan=False, **kwargs)
