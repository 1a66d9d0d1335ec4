"""What every design method's settings share: the field types (with their units and ranges),
the :class:`Method` names, the common fields of a ``controllers`` entry (:class:`_Settings`) and
the plain-language schema errors.  Each method's own settings live in its package
(``design/pi/settings.py``, ...); :mod:`tensionctl.design.settings` gathers them."""

from __future__ import annotations

import enum
import math
from typing import Annotated, Any, Optional

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict, ValidationError
from pydantic_core import PydanticCustomError

from ..errors import LineError
from ..line import RollEquation, Transport
from ..linefile import schema_error
from ..materials import MaterialKind


Name = Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_-]+$", max_length=64)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
Fraction = Annotated[float, Strict(), Field(gt=0, lt=1)]
Gain = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Flag = Annotated[bool, Strict()]
Bandwidth = Annotated[float, Strict(), Field(ge=1e-6, le=1e6, allow_inf_nan=False)]
"""A loop crossover, rad/s: from 1e-6 (a day per radian) to 1e6 (beyond any drive's current loop)."""
TorqueLimit = Annotated[float, Strict(), Field(gt=0, le=1e9, allow_inf_nan=False)]
"""A motor input limit, input units (N m for a unit torque gain): at most 1e9 (the largest reel
drives deliver about 1e6 N m)."""


SAMPLE_TIME_RANGE = (1e-6, 10.0)
"""Allowed controller sample times, s.  Below 1 µs no drive samples (current loops run at
8-32 kHz), the zero-order-hold model is the identity to within rounding (``A_d - I`` of order
1e-9 and less: the discrete designs lose their digits) and a 1 s run is already a million
controller samples; above 10 s the Nyquist frequency, 0.31 rad/s, is below any tension loop's
useful crossover (span time constants L/v are 0.01-10 s), and the free tension modes grow
by factors beyond double precision over one sample."""


def _sample_time_in_range(Ts: float) -> float:
    lo, hi = SAMPLE_TIME_RANGE
    if lo <= Ts <= hi:
        return Ts
    why = ("faster than any drive samples, and the discrete model would lose its digits" if Ts < lo
           else "its Nyquist frequency would be below any tension loop's crossover")
    raise PydanticCustomError("tensionctl", f"must be from {lo:g} to {hi:g} s: {why}")


SampleTime = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False), AfterValidator(_sample_time_in_range)]

MAX_ITER_LIMIT = 1_000_000
"""Largest OSQP iteration limit per MPC step: a million iterations already last seconds per
controller step on a short line (OSQP itself refuses, with a TypeError, counts beyond 32 bits)."""


class Method(str, enum.Enum):
    """Design methods."""

    PI = "pi"
    LQR = "lqr"
    MPC = "mpc"
    STATESPACE = "statespace"


class DesignModel(BaseModel):
    """The span model and roll equation a design is made on (``controllers[].model``), when
    they are not the line's.  The law is the controller's ``material``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    transport: Optional[Transport] = None
    """``mass-balance`` or ``kinematic`` (the paper's Eq. 12); default the line's."""
    roll_equation: Optional[RollEquation] = None
    """``momentum`` or ``paper`` (Eqs. 1 and 4 as printed); default the line's."""


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Name
    """Controller name (used by ``--controller`` and in gain files)."""
    material: Optional[MaterialKind] = None
    """Which κ the design uses: ``neo-hookean`` (κ̄) or ``hookean`` (κ̄*); default the line's."""
    model: Optional[DesignModel] = None
    """Span model and roll equation of the model the design is made on (default: the line's);
    the design still runs on, and is checked on, the plant forms of ``requirements``."""
    sample_time: Optional[SampleTime] = 0.001
    """Controller sample time, s, from 1e-6 to 10 (:data:`SAMPLE_TIME_RANGE`); ``null`` for a
    continuous-time design (PI, LQR and a continuous ``statespace`` system only)."""
    torque_limits: dict[Name, TorqueLimit] = {}
    """Per driven roller, the largest |motor input| around zero, in input units (N m for a
    unit torque gain).  Default for each: 3 × the larger of its steady input and the input that
    accelerates it at 1 m/s²."""
    tune: Flag = False
    """Tune the controller to the file's requirements over its envelope (``tensionctl tune``)
    whenever ``design``, ``check`` or ``report`` builds it (minutes on a long line: to keep the
    result, write what ``tune`` prints into the entry instead)."""
    tune_evaluations: Annotated[int, Strict(), Field(ge=1, le=100_000)] = 150
    """Largest number of candidate controllers a ``tune: true`` run evaluates."""



_BOUNDS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number")


def _plain(error: Any) -> dict[str, Any]:
    """One pydantic error as init details, with pydantic's wording of bounds, integers, booleans,
    pairs, choices and mapping keys replaced by the loader's (``must be positive (got 0)``)."""
    kind, loc, got, ctx = error["type"], tuple(error["loc"]), error.get("input"), error.get("ctx") or {}
    text = None
    if kind in _BOUNDS:
        if isinstance(got, float) and not math.isfinite(got):
            text = "must be finite"
        elif kind == "greater_than":
            text = "must be positive" if ctx["gt"] == 0 else f"must be above {ctx['gt']:g}"
        elif kind == "greater_than_equal":
            text = "must not be negative" if ctx["ge"] == 0 else f"must be at least {ctx['ge']:g}"
        elif kind == "less_than":
            text = f"must be below {ctx['lt']:g}"
        elif kind == "less_than_equal":
            text = f"must be at most {ctx['le']:g}"
        else:
            text = "must be finite"
    elif kind == "tensionctl":  # our own validators' words
        text = error["msg"]
    elif kind in ("int_type", "int_from_float", "int_parsing"):
        text = "must be a whole number"
    elif kind in ("bool_type", "bool_parsing"):
        text = "must be true or false"
    elif kind == "tuple_type":
        text = "must be a list"
    elif kind in ("too_long", "too_short"):
        n = ctx.get("max_length") if kind == "too_long" else ctx.get("min_length")
        text = f"must be a list of {n} values"
    elif kind == "literal_error":
        return {"type": "enum", "loc": loc, "input": got, "ctx": {"expected": ctx["expected"]}}
    elif loc and loc[-1] == "[key]":  # a mapping key (a roller or zone name): report it at the mapping
        if kind == "string_type":
            return {"type": "invalid_key", "loc": loc[:-1], "input": got}
        loc, text = loc[:-2], f"key {loc[-2]!r}: " + (
            "name must be letters, digits, '_' and '-' only" if kind == "string_pattern_mismatch" else error["msg"]
        )
    if text is None:
        details = {"type": kind, "loc": loc, "input": got}
        if "ctx" in error:
            details["ctx"] = error["ctx"]
        return details
    return {"type": PydanticCustomError("tensionctl", text.replace("{", "{{").replace("}", "}}")), "loc": loc,
            "input": got}


def plain_schema_error(exc: ValidationError, root: type[BaseModel], prefix: str = "") -> LineError:
    """:func:`~tensionctl.linefile.schema_error` with the settings' bounds and choices in the
    loader's words (no "Input should be ...")."""
    plain = ValidationError.from_exception_data(exc.title, [_plain(e) for e in exc.errors()])
    return schema_error(plain, root, prefix)
