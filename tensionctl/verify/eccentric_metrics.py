"""The tension ripple of a run with an eccentric roll (:mod:`tensionctl.eccentric`): per span, the
amplitude of its tension's harmonic at the roll's rotation frequency.

The harmonic is fitted, by linear least squares, on the roll's own angle ``θ(t)`` (the plant's
state ``theta_<roll>``, recorded): ``t(t) ≈ a0 + a1 (t - t_m) + b cos θ + c sin θ`` over the whole
revolutions that fit in the run's second half (counted back from its end, so the start-up
transient is left out); the ripple is ``sqrt(b² + c²)``.  Fitting on ``θ(t)`` rather than on
``ω t`` follows the rotation where it drifts (the roll's speed rises as it empties), and over
whole revolutions the harmonic is orthogonal to the mean and the trend, so a slow drift of the
tension does not leak into it.  At constant speed it is the Fourier coefficient at the measured
rotation frequency ``(θ_end - θ_start)/(2π Δt)``.

Keys per span (:attr:`~tensionctl.verify.result.SimulationResult.eccentric`):

``ripple_N``
    The amplitude, N (half the peak-to-peak of a pure harmonic).
``ripple_pct``
    Of the span's steady tension at the line's operating point (its zone's setpoint on a load-cell
    span), %.
``rotation_hz``, ``revolutions``
    The measured rotation frequency over the window (Hz) and the revolutions fitted (nan and 0
    when the second half of the run holds less than one).
"""

from __future__ import annotations

import math

import numpy as np

from .. import signals as sig
from ..line import Line
from .scenarios import Scenario

__all__ = ["ripple_metrics", "harmonic_amplitude", "revolution_window"]


def revolution_window(time: np.ndarray, theta: np.ndarray) -> tuple[int, int, int]:
    """``(start, stop, revolutions)``: the samples ``[start, stop)`` of the whole revolutions of
    ``theta`` (rad, increasing) that fit after the middle of ``time``, ending at the last sample;
    ``revolutions`` 0 (and an empty window) when not one fits."""
    n = len(time)
    if n < 4:
        return 0, 0, 0
    mid = int(np.searchsorted(time, 0.5 * (time[0] + time[-1])))
    turns = int(math.floor((theta[-1] - theta[mid]) / (2.0 * math.pi)))
    if turns < 1:
        return 0, 0, 0
    target = theta[-1] - 2.0 * math.pi * turns
    start = int(np.searchsorted(theta, target))
    return start, n, turns


def harmonic_amplitude(time: np.ndarray, signal: np.ndarray, theta: np.ndarray) -> float:
    """Amplitude of ``signal``'s harmonic on ``cos θ``, ``sin θ`` fitted with a mean and a linear
    trend (least squares), in the signal's unit."""
    tm = time - 0.5 * (time[0] + time[-1])
    basis = np.column_stack([np.ones_like(time), tm, np.cos(theta), np.sin(theta)])
    coef, *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return float(math.hypot(coef[2], coef[3]))


def ripple_metrics(time: np.ndarray, signals: dict[str, np.ndarray], line: Line, scenario: Scenario,
                   steady: dict[str, float]) -> dict[str, dict[str, float]]:
    """Per span, its tension ripple at the eccentric roll's rotation frequency (module doc);
    empty for a scenario without an eccentric roll.

    Parameters
    ----------
    time : ndarray (n,)
        s.
    signals : mapping
        The run's signals: ``t_<span>`` (N) and ``theta_<roll>`` (rad).
    line : Line
    scenario : Scenario
    steady : mapping span -> float
        Each span's steady tension, N (the percentages' base).
    """
    ecc = scenario.eccentric
    if ecc is None:
        return {}
    theta = np.asarray(signals[sig.Signal(sig.SignalKind.ANGLE, ecc.roller).name], float)
    time = np.asarray(time, float)
    start, stop, turns = revolution_window(time, theta)
    out: dict[str, dict[str, float]] = {}
    for s in line.spans:
        if turns < 1:
            amp, hz = math.nan, math.nan
        else:
            t, th = time[start:stop], theta[start:stop]
            amp = harmonic_amplitude(t, np.asarray(signals[sig.tension(s.name)], float)[start:stop], th)
            hz = float((th[-1] - th[0]) / (2.0 * math.pi * (t[-1] - t[0])))
        out[s.name] = {"ripple_N": amp, "ripple_pct": 100.0 * amp / steady[s.name], "rotation_hz": hz,
                       "revolutions": float(turns)}
    return out
