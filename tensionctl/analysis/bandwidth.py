"""Closed-loop tension bandwidths: per tension zone, the -3 dB frequency of the transfer from
its setpoint ``r_t_<span>`` to its load cell ``t_<span>`` with every loop closed.

It is what a tuner must not give away for margin (``requirements.tension_bandwidth``): a design
can meet any margin by being slow.  The loop is :func:`~.loops.loop_model`'s (exact linear
plant as its sensors read it, the controller's linear form at the line's radii, sampled loops
in discrete time); the setpoint prefilter, where the controller has one, is part of it.
"""

from __future__ import annotations

import math

import numpy as np

from .. import signals as sig
from ..design.base import Controller
from ..line import Line
from ..linear import LinearModel
from ..materials import MaterialKind
from .loop_model import loop_model

__all__ = ["tension_bandwidths", "closed_loop_reference"]


def closed_loop_reference(controller: Controller, line: Line | None = None, material: MaterialKind | str | None = None,
                          *, plant: LinearModel | None = None):
    """``(A, B, C, dt, zones)`` of the closed loop from the tension setpoints to the load cells.

    State ``[x; ξ]`` (plant, controller), input the setpoint deviations ``r_t`` in
    ``controller.reference_names`` order (the line-speed reference ``r_v`` held), output each
    setpoint's load cell in the same order; ``zones`` names the spans.  ``plant``: the plant's
    linear model, already built (:func:`.loop_model.loop_model`).
    """
    lm = loop_model(controller, line, material, disturbances=False, plant=plant)
    line = controller.line if line is None else line
    K = controller.as_statespace(discrete=lm.dt is not None, radii=(line.unwind.radius, line.rewind.radius))
    names = list(K.input_labels)
    kinds = {n: sig.signal(n).kind for n in names}
    refs = [n for n in names if kinds[n] in (sig.SignalKind.TENSION_REFERENCE, sig.SignalKind.POSITION_REFERENCE)]
    meas = [n for n in names if not kinds[n].is_reference]
    spans = [sig.signal(r).element for r in refs]
    Bk_r = np.asarray(K.B, float)[:, [names.index(r) for r in refs]]
    Dk_r = np.asarray(K.D, float)[:, [names.index(r) for r in refs]]
    nk = lm.Ak.shape[0]
    A = np.block([[lm.A + lm.B @ lm.Dk @ lm.Cm, lm.B @ lm.Ck], [lm.Bk @ lm.Cm, lm.Ak]])
    B = np.vstack([lm.B @ Dk_r, Bk_r])
    # each reference's measured signal: its load cell, or the position of the carriage it holds
    out = [sig.tension(s) if kinds[r] is sig.SignalKind.TENSION_REFERENCE else sig.position(s) for r, s in zip(refs, spans)]
    C = np.hstack([lm.Cm[[meas.index(o) for o in out]], np.zeros((len(refs), nk))])
    return A, B, C, lm.dt, tuple(spans)


def _gain(A, B, C, dt, k, s) -> float:
    n = A.shape[0]
    return float(abs((C[k] @ np.linalg.solve(s * np.eye(n) - A, B[:, k]))))


def tension_bandwidths(controller: Controller, line: Line | None = None, material: MaterialKind | str | None = None,
                       points: int = 400, *, plant: LinearModel | None = None) -> dict[str, float]:
    """Per setpoint span, the closed-loop bandwidth from its setpoint to its load cell, rad/s:
    the lowest frequency where the gain falls 3 dB below its DC gain (searched on a log grid
    from 1e-4 rad/s to the Nyquist frequency, or 1e5 rad/s, then bisected).  ``inf`` when it
    never falls that far below; ``nan`` when the DC gain is zero or the loop is unstable.
    ``plant``: the plant's linear model, already built (:func:`.loop_model.loop_model`)."""
    A, B, C, dt, spans = closed_loop_reference(controller, line, material, plant=plant)
    poles = np.linalg.eigvals(A)
    if (np.abs(poles).max() >= 1.0) if dt else (poles.real.max() >= 0.0):
        return {s: math.nan for s in spans}
    top = math.pi / dt if dt else 1e5
    grid = np.logspace(-4, math.log10(top), points)

    def s_of(w: float) -> complex:
        return complex(np.exp(1j * w * dt)) if dt else 1j * w

    out: dict[str, float] = {}
    for k, span in enumerate(spans):
        dc = _gain(A, B, C, dt, k, 1.0 if dt else 0.0)
        if not dc > 0:
            out[span] = math.nan
            continue
        edge = dc / math.sqrt(2.0)
        prev = grid[0]
        found = math.inf
        for w in grid:
            if _gain(A, B, C, dt, k, s_of(w)) < edge:
                lo, hi = prev, w
                for _ in range(40):  # bisection in log frequency
                    mid = math.sqrt(lo * hi)
                    lo, hi = (mid, hi) if _gain(A, B, C, dt, k, s_of(mid)) >= edge else (lo, mid)
                found = math.sqrt(lo * hi)
                break
            prev = w
        out[span] = found
    return out
