"""Metrics of a closed-loop run, each measured on the part of the run it is about.

A run is cut into *windows* at the start of every change of a reference (a zone's tension
setpoint or the line speed) or of a torque disturbance.  A zone's setpoint step is measured on
its own window only (from its first changed sample to the next change of anything else, or
the end of the run), so a later speed ramp does not count as "not settled"; a speed change's
tension deviation is measured on the speed change's windows.  :data:`DEFINITIONS` says in words
what each metric of :func:`tensionctl.verify.result.zone_metrics` is; the report prints it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

__all__ = ["Change", "StepMetrics", "DEFINITIONS", "SETTLING_BAND", "changes", "window_end", "step_metrics",
           "deviation_pct", "words", "overshoot_words"]

SETTLING_BAND = 0.02
"""Settling band: a fraction of the step size (2 %)."""

DEFINITIONS: dict[str, str] = {
    "iae": "IAE (N s): the integral of |tension - setpoint| over the whole run, at the zone's load cell.",
    "overshoot_pct": "overshoot (%): on the window of the zone's last setpoint change (from its first changed "
                     "sample to the next change of any reference or disturbance, or the end of the run), how far "
                     "the tension goes past the new setpoint, in per cent of the step size; 0 when it approaches "
                     "from one side. A response that never came within 2 % of the new setpoint is reported as "
                     "'not reached', with its peak in per cent of the step.",
    "step_peak_pct": "step peak (%): the largest tension change on that window in per cent of the step size "
                     "(100 %: reached the setpoint exactly; above: overshoot).",
    "settling_time": "settling time (s): on the same window, from the step's first changed sample to the first "
                     "sample after which the tension stays within 2 % of the step size of the new setpoint; "
                     "'not settled' when it is still outside that band at the end of the window.",
    "ramp_deviation_pct": "ramp deviation (%): the largest |tension - setpoint| in per cent of the setpoint on the "
                          "windows that a change of the line speed opens (the speed ramps).",
    "peak_deviation_pct": "regulation deviation (%): the largest |tension - setpoint| in per cent of the setpoint "
                          "outside the zone's own setpoint-change windows (speed changes, disturbances, other "
                          "zones' steps, steady running): the step itself is not counted.",
    "peak_torque": "peak input: the largest |input| of the zone's driven roller over the run, in input units "
                   "(N m for a unit torque gain), against the controller's limit.",
    "elastodynamic_ratio": "elastodynamic / t: the largest ratio of the paper's dropped elastodynamic term (Eq. 15) "
                           "to the tension on the zone's spans.",
}
"""What each per-zone metric means, in words (the report's definitions list)."""


@dataclass(frozen=True)
class Change:
    """A change of one sampled signal: a step (one changed sample) or a ramp (a run of them).

    Attributes
    ----------
    first : int
        Index of the first sample that differs from the value before.
    last : int
        Index of the first sample at the final value (``first`` for a step).
    before, after : float
        Value before the change and after it, in the signal's unit.
    """

    first: int
    last: int
    before: float
    after: float

    @property
    def size(self) -> float:
        return self.after - self.before


@dataclass(frozen=True)
class StepMetrics:
    """A step response measured on its window.

    Attributes
    ----------
    overshoot_pct : float
        ``max(0, peak - 100)``, per cent of the step size.
    peak_pct : float
        Largest response on the window, per cent of the step size.
    settling_time : float
        s from the step's first sample; inf when not settled by the window's end.
    reached : bool
        The response came within the settling band of the new value at least once.
    """

    overshoot_pct: float
    peak_pct: float
    settling_time: float
    reached: bool


def changes(r: np.ndarray, rel_tol: float = 1e-9) -> list[Change]:
    """The changes of the sampled signal ``r``: runs of consecutive changed samples are one
    change (a ramp).  A difference below ``rel_tol`` × |r| is no change."""
    r = np.asarray(r, float)
    if r.size < 2:
        return []
    d = np.diff(r)
    # only a sample that differs can change by more than rel_tol x |r| (at least rel_tol x 1e-300):
    # the test on those alone finds the same jumps without four passes over a long constant signal
    moved = np.flatnonzero(d)
    jumps = moved[np.abs(d[moved]) > rel_tol * np.maximum(np.abs(r[moved]), 1e-300)]
    out: list[Change] = []
    k = 0
    while k < jumps.size:
        j0 = j1 = int(jumps[k])
        while k + 1 < jumps.size and jumps[k + 1] == j1 + 1:
            k += 1
            j1 = int(jumps[k])
        out.append(Change(j0 + 1, j1 + 1, float(r[j0]), float(r[j1 + 1])))
        k += 1
    return out


def window_end(start: int, boundaries: Iterable[int], n: int) -> int:
    """End (exclusive index) of the window opened at sample ``start``: the first of
    ``boundaries`` after it, else ``n``."""
    later = [b for b in boundaries if b > start]
    return min(later) if later else n


def step_metrics(t: np.ndarray, y: np.ndarray, change: Change, end: int, band: float = SETTLING_BAND) -> StepMetrics:
    """Overshoot, peak and settling time of the response ``y`` to ``change`` on ``[change.first, end)``.

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    y : ndarray
        Response, in the unit of the reference that changed.
    change : Change
        The reference's change (:func:`changes`).
    end : int
        Exclusive end index of the window.
    band : float
        Settling band, fraction of the step size.
    """
    seg = (np.asarray(y[change.first:end], float) - change.before) / change.size
    if seg.size == 0:
        return StepMetrics(math.nan, math.nan, math.inf, False)
    peak = float(seg.max())
    inside = np.abs(seg - 1.0) <= band
    outside = np.nonzero(~inside)[0]
    if not outside.size:
        settle = 0.0
    elif outside[-1] == seg.size - 1:
        settle = math.inf
    else:
        settle = float(t[change.first + outside[-1] + 1] - t[change.first])
    return StepMetrics(max(0.0, 100.0 * (peak - 1.0)), 100.0 * peak, settle, bool(inside.any()))


def deviation_pct(y: np.ndarray, r: np.ndarray, windows: Sequence[tuple[int, int]]) -> float:
    """Largest ``|y - r| / |r|`` in per cent over the index windows ``[a, b)``; nan when they
    hold no sample."""
    best = -math.inf
    for a, b in windows:
        if b > a:
            best = max(best, float(np.max(np.abs(y[a:b] - r[a:b]) / np.abs(r[a:b]))))
    return 100.0 * best if best > -math.inf else math.nan


def words(x: float, kind: str = "number", digits: int = 4) -> str:
    """A number as the report writes it: inf and nan in words that say what they mean.

    ``kind``: ``margin`` (inf: no crossing, the margin is unbounded), ``settling`` (inf: not
    settled), anything else (inf: unbounded); nan is "not measured" for every kind."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        if math.isnan(x):
            return "not measured"
        if math.isinf(x):
            return {"margin": "unbounded (no crossing)", "settling": "not settled"}.get(kind, "unbounded")
        return f"{x:.{digits}g}"
    return str(x)


def overshoot_words(overshoot_pct: float, peak_pct: float, band: float = SETTLING_BAND) -> str:
    """The overshoot as the report writes it: with "not reached" when the step's peak (``peak_pct``,
    per cent of the step; over several zones the smallest) never came within the settling band of
    the new setpoint, so that an overshoot of 0 is not read as a clean step."""
    if math.isnan(overshoot_pct):
        return "not measured"
    if math.isfinite(peak_pct) and peak_pct < 100 * (1 - band):
        if overshoot_pct > 0:
            return f"{overshoot_pct:.3g}; a zone not reached (peak {peak_pct:.3g} % of the step)"
        return f"not reached (peak {peak_pct:.3g} % of the step)"
    return words(overshoot_pct, digits=3)
