"""What a run did to its carriages (dancers, accumulators): travel against the stroke, speed,
the web stored on them against what flowed in and out, and, during a roll change, the
tensions of the other zones and the speed of the end that stopped.

Keys of each carriage's entry in :attr:`SimulationResult.carriages`:

``x_min``, ``x_max``
    Smallest and largest position, m.
``stroke_margin``
    Smallest distance to an end stop over the run, m (negative: it reached the stop: an
    ``end-stop`` event too).
``peak_speed``
    Largest ``|ẋ|``, m/s.
``mass_residual``
    Change of the unstretched web on its spans, ``Σ (L_j + g x)/λ_j``, minus the integral of
    ``v_in/λ_in - v_out/λ_out`` over the run (trapezoid on the samples), relative to the web it
    stores: the mass balance holds it to the integration's error (the moving-roller term is
    what keeps it there); the kinematic span model does not conserve mass, so it measures that
    model's error.
``roll_change_tension_dev_pct`` (runs with a roll change)
    Largest deviation of every other zone's load-cell tension from its setpoint, from the
    change's start to the end of the run, % of the setpoint.
``roll_change_min_speed`` (runs with a roll change)
    Smallest surface speed of the stopping end (the carriage zone's drive) during the change,
    as a fraction of its steady speed: 0 is the standstill asked for, below 0 it ran backwards.
"""

from __future__ import annotations

import numpy as np

from .. import signals as sig
from ..line import Line
from .scenarios import RollChange, Scenario

__all__ = ["carriage_metrics"]


def carriage_metrics(time: np.ndarray, signals: dict[str, np.ndarray], line: Line, lam_wound: float,
                     scenario: Scenario | None = None) -> dict[str, dict[str, float]]:
    """The module's metrics of every carriage of ``line`` from a run's ``signals`` (``lambda_``
    states are read back from the tensions' stretches through ``signals`` when present).

    Parameters
    ----------
    time : ndarray (n,)
        s.
    signals : dict
        The run's signals, with ``x_<c>``, ``xdot_<c>``, ``v_<roller>`` and ``lambda_<span>``.
    line : Line
    lam_wound : float
        Stretch of the web entering the first span (mass balance).
    scenario : Scenario, optional
        The run's scenario (its roll changes).
    """
    out: dict[str, dict[str, float]] = {}
    if len(time) < 2:
        return out
    for k, c in enumerate(line.carriages):
        x, xd = signals[sig.position(c.name)], signals[sig.carriage_speed(c.name)]
        lo, hi = c.stroke
        js = [line.span_index(n) for n in c.spans]
        lam = np.stack([signals[sig.stretch(line.spans[j].name)] for j in js])
        L = np.array([line.spans[j].length for j in js])[:, None] + c.geometry * x[None, :]
        stored = np.sum(L / lam, axis=0)
        first, last = js[0], js[-1]
        lam_in = signals[sig.stretch(line.spans[first - 1].name)] if first > 0 else np.full_like(x, lam_wound)
        q = signals[sig.speed(line.rollers[first].name)] / lam_in - signals[sig.speed(line.rollers[last + 1].name)] / lam[-1]
        flowed = np.concatenate(([0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(time))))
        m = {
            "x_min": float(x.min()), "x_max": float(x.max()),
            "stroke_margin": float(min(x.min() - lo, hi - x.max())),
            "peak_speed": float(np.abs(xd).max()),
            "mass_residual": float(np.max(np.abs(stored - stored[0] - flowed)) / stored[0]),
        }
        changes = [] if scenario is None else [f for f in scenario.position_changes.get(c.name, ())
                                                 if isinstance(f, RollChange)]
        if changes:
            start = min(f.start for f in changes)
            end = max(f.end for f in changes)
            after = time >= start
            during = after & (time <= end)
            devs = [0.0]
            for z in line.zones:
                if z.setpoint_span is None or z.carriage == k:
                    continue
                s = line.spans[z.setpoint_span].name
                t_s, r_s = signals[sig.tension(s)], signals[sig.tension_reference(s)]
                devs.append(float(np.max(np.abs(t_s[after] - r_s[after]) / r_s[after])) * 100.0)
            zone = next(z for z in line.zones if z.carriage == k)
            v = signals[sig.speed(line.rollers[zone.roller].name)]
            m["roll_change_tension_dev_pct"] = max(devs)
            m["roll_change_min_speed"] = float(v[during].min() / v[0]) if during.any() else float("nan")
        out[c.name] = m
    return out
