"""The MPC's settings (``method: mpc``), mapped one-to-one from a design file."""

from __future__ import annotations

import enum
from typing import Annotated, Literal, Optional

from pydantic import Field, Strict


from ..settings_base import Positive, NonNegative, Fraction, Flag, SampleTime, MAX_ITER_LIMIT, Method, _Settings


class MPCSolver(str, enum.Enum):
    """The QP solver of an MPC step."""

    DAQP = "daqp"
    """DAQP, a dual active-set solver, on the condensed QP (states eliminated): the exact
    solution of the QP (an active set and its KKT system), hot-started from the last step's
    active set, with the last active set's region tested first (see
    :class:`~tensionctl.design.mpc.CondensedQP`)."""
    OSQP = "osqp"
    """OSQP (ADMM) on the sparse QP (states kept as variables), warm-started: approximate to its
    tolerance ``eps``."""


def _installed(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


DEFAULT_MPC_SOLVER = MPCSolver.DAQP if _installed("daqp") else MPCSolver.OSQP
"""``daqp`` when it is installed (a dependency of tensionctl), else ``osqp``."""



TUNING_KNOBS: tuple[str, ...] = ("tension_weight", "speed_weight", "input_rate_weight", "disturbance_gain")
"""The settings ``tensionctl tune`` scales for an MPC (its weights and estimator gain)."""


class MPCSettings(_Settings):
    """Linear MPC on the zero-order-hold model of the whole line, velocity form (offset-free):
    the QP is built once, each step updates vectors and warm- or hot-starts the solver."""

    method: Literal[Method.MPC] = Method.MPC
    sample_time: SampleTime = 0.01
    """Sample time, s, from 1e-6 to 10 (required: MPC is discrete)."""
    horizon: Annotated[int, Strict(), Field(ge=1, le=500)] = 20
    """Prediction horizon, steps."""
    tension_weight: Positive = 1.0
    """Weight on (tension error / setpoint)²."""
    speed_weight: Positive = 1.0
    """Weight on (speed error / line speed)²."""
    position_weight: Positive = 1.0
    """Weight on (carriage position error / its half-stroke)² in a zone that holds its carriage
    (a dancer under position control; lines with carriages only)."""
    input_rate_weight: Positive = 1e-2
    """Weight on (input change per step / torque limit)²."""
    tension_band: Annotated[tuple[Fraction, Positive], Field()] = (0.2, 3.0)
    """Allowed tension as fractions of each zone's setpoint (lower > 0: the web never goes slack)."""
    speed_band: Annotated[tuple[NonNegative, Positive], Field()] = (0.0, 1.5)
    """Allowed roller speed as fractions of the line speed."""
    stroke_band: Annotated[float, Strict(), Field(gt=0, le=1)] = 0.9
    """Allowed carriage travel, as a fraction of its half-stroke either side of the stroke's
    middle (1: up to the end stops; the default keeps a tenth of each half clear of them)."""
    soft_penalty: Positive = 100.0
    """Exact-penalty weight of violations of the tension and speed bands and of a carriage's
    stroke (inputs are hard);
    larger values enforce the bands harder but slow OSQP down (conditioning)."""
    guard_margins: Flag = True
    """Raise ``input_rate_weight`` (×4 at a time, at most 8 times) until the unconstrained law
    keeps 6 dB and 30° at every actuator of the whole line's linear loop
    (:mod:`tensionctl.design.mpc.guard`); the weight used is the controller's setting.  False: the
    weights as given."""
    disturbance_gain: Annotated[float, Strict(), Field(gt=0, le=1)] = 0.5
    """Gain β of the constant-disturbance estimator (1: dead-beat, smaller: filters noise)."""
    solver: MPCSolver = DEFAULT_MPC_SOLVER
    """``daqp`` (default when installed): the exact solution of the condensed QP by a dual
    active-set method; ``osqp``: the sparse QP by ADMM to the tolerance ``eps``."""
    eps: Positive = 1e-4
    """OSQP absolute and relative tolerance (``solver: osqp``; DAQP solves exactly)."""
    max_iter: Annotated[int, Strict(), Field(ge=10, le=MAX_ITER_LIMIT)] = 4000
    """Solver iteration limit per step (OSQP's ADMM iterations, DAQP's active-set changes), at
    most :data:`MAX_ITER_LIMIT` (1e6)."""
    relinearise: Optional[Annotated[float, Strict(), Field(gt=0, le=1)]] = 0.05
    """Re-linearise the model at the measured roll radii (and rebuild the QP) when a roll's
    radius has moved by more than this fraction of its core-to-full range since the model was
    built: the MPC's counterpart of the PI and LQR gain schedules (roll inertia and the
    torque-to-tension gain change several-fold over a roll).  ``null``: never, the model at
    the design radii throughout."""
