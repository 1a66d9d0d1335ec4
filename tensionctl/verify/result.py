"""What a closed-loop run returns: :class:`SimulationResult` (named signals, status, events,
metrics, counters; saved as CSV and JSON) and the per-zone metrics and elastodynamic term
computed from its signals."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import signals as sig
from .. import _json
from ..design.base import Controller
from ..line import Line
from .metrics import changes, deviation_pct, step_metrics, window_end

__all__ = ["Event", "SimulationResult", "ZoneWindows", "column_units", "elastodynamic_coefficient",
           "elastodynamic_term", "metric_windows", "zone_metrics"]


@dataclass(frozen=True)
class Event:
    """Something noteworthy during a run: ``kind`` is ``slack``, ``slack-end``, ``saturation``,
    ``diverged``, ``end-stop`` (a carriage left its stroke) or ``controller``."""

    time: float
    kind: str
    detail: str


@dataclass
class SimulationResult:
    """Outcome of a closed-loop run.

    Attributes
    ----------
    time : ndarray (n,)
        Sample instants, s.
    signals : dict name -> ndarray (n,)
        ``t_<span>`` (N), ``v_<roller>`` (m/s), ``u_<driven roller>`` (input), ``R_<roll>`` (m),
        ``r_t_<span>`` and ``r_v`` (references), ``e_<span>`` (the paper's elastodynamic tension
        term, Eq. 15, N).
    status : str
        ``ok``, ``slack`` (a span went slack at least once) or ``diverged`` (run stopped).
    events : list of Event
    metrics : dict zone -> dict
        Per tension zone: ``iae`` (N s); ``overshoot_pct``, ``step_peak_pct`` and
        ``settling_time`` (s, 2 % band; inf: not settled) of the last setpoint change on its own
        window (nan without one); ``ramp_deviation_pct`` (under speed changes) and
        ``peak_deviation_pct`` (outside the zone's setpoint changes); ``peak_torque`` of its
        roller; ``elastodynamic_ratio`` (max |e| / t on its spans).  Defined in words in
        :data:`tensionctl.verify.metrics.DEFINITIONS`.
    counters : dict
        ``controller_steps``, ``rhs_evaluations``, ``saturated_steps``, ``failed_steps``,
        ``substeps`` (RK4 steps per sample), ``wall_time`` (s, the run), ``compile_time`` (s: the
        first compiled run in a process compiles the loop or loads it from numba's cache, timed
        apart; 0 otherwise).
    meta : dict
        Line, controller, scenario, plant material and transport, sample time.
    carriages : dict carriage -> dict
        Per carriage (dancer, accumulator): travel against its stroke, peak speed, the web mass
        check and, in a roll change, the other zones' tension deviation and the stopping end's
        lowest speed (:mod:`tensionctl.verify.carriage_metrics`); empty without carriages.
    eccentric : dict span -> dict
        With an eccentric roll (:mod:`tensionctl.eccentric`): per span its tension ripple at the
        rotation frequency, ``ripple_N``, ``ripple_pct``, ``rotation_hz`` and ``revolutions``
        (:mod:`tensionctl.verify.eccentric_metrics`); empty otherwise.
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    status: str
    events: list[Event] = field(default_factory=list)
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    counters: dict[str, float] = field(default_factory=dict)
    meta: dict[str, object] = field(default_factory=dict)
    carriages: dict[str, dict[str, float]] = field(default_factory=dict)
    eccentric: dict[str, dict[str, float]] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def save(self, folder: str | Path, stem: str = "run") -> tuple[Path, Path]:
        """Write ``<stem>.csv`` (``time`` and one column per signal, headed by the signal's name
        alone) and ``<stem>.json`` (metadata, with ``units``: the SI unit of every CSV column,
        :func:`column_units`)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        csv_path, json_path = folder / f"{stem}.csv", folder / f"{stem}.json"
        names = list(self.signals)
        with csv_path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time", *names])
            for k in range(len(self.time)):
                w.writerow([repr(float(self.time[k])), *(repr(float(self.signals[n][k])) for n in names)])
        meta = {
            "status": self.status,
            "events": [vars(e) for e in self.events],
            "metrics": self.metrics,
            "counters": self.counters,
            **({"carriages": self.carriages} if self.carriages else {}),
            **({"eccentric": self.eccentric} if self.eccentric else {}),
            **self.meta,
            "units": column_units(["time", *names]),
        }
        json_path.write_text(_json.dumps(meta, indent=1) + "\n")
        return csv_path, json_path


def column_units(names: list[str]) -> dict[str, str]:
    """The unit of each column of a run's CSV: ``s`` for ``time``, ``N`` for the elastodynamic
    term ``e_<span>``, else the signal kind's (:attr:`tensionctl.signals.SignalKind.unit`: ``N``,
    ``m/s``, ``m``, and ``1`` for a motor input, whose torque is ``torque_gain`` N m per unit)."""
    out = {}
    for name in names:
        if name == "time":
            out[name] = "s"
        elif name.startswith("e_"):
            out[name] = "N"
        else:
            out[name] = sig.signal(name).unit
    return out


def elastodynamic_term(line: Line, lam: np.ndarray, lam_dot: np.ndarray, dt: float) -> np.ndarray:
    """The tension term the paper drops (Eq. 15): ``-(ρ/12) √λ (1/√λ)'' A (h² + b²) / λ³``, N.

    ``(1/√λ)'' = ¾ λ^{-5/2} λ̇² - ½ λ^{-3/2} λ̈``, with λ̇ from the plant and λ̈ by central
    differences of λ̇ over the samples (the last axis: ``lam`` and ``lam_dot`` are (n,) or
    (n_spans, n)).  Written as ``-(ρ/12) A (h² + b²) (¾ λ̇²/λ - ½ λ̈) / λ⁴``.
    """
    lam, lam_dot = np.asarray(lam, float), np.asarray(lam_dot, float)
    if lam.shape[-1] < 3:
        return np.zeros_like(lam)
    lam_ddot = np.gradient(lam_dot, dt, axis=-1)
    lam2 = lam * lam
    f = 0.75 * lam_dot * lam_dot / lam - 0.5 * lam_ddot
    return elastodynamic_coefficient(line) * f / (lam2 * lam2)


def elastodynamic_coefficient(line: Line) -> float:
    """``-(ρ/12) A (h² + b²)`` of the line's web, kg m: the factor of :func:`elastodynamic_term`
    (and of the compiled :func:`tensionctl._kernels_post.elastodynamic_into`)."""
    w = line.web
    return -(w.density / 12.0) * w.area * (w.thickness**2 + w.width**2)


def _disturbance_starts(t: np.ndarray, scenario) -> list[int]:
    """First sample of every torque disturbance's change (a scenario's, when given)."""
    if scenario is None:
        return []
    out = []
    for profiles in scenario.torque_disturbances.values():
        for f in profiles:
            at = getattr(f, "time", getattr(f, "start", None))
            if at is not None:
                out.append(int(np.searchsorted(t, at, side="left" if hasattr(f, "time") else "right")))
    return out


@dataclass(frozen=True)
class ZoneWindows:
    """Where :func:`zone_metrics` measures one tension zone (sample index windows ``[a, b)``).

    Attributes
    ----------
    zone : str
    span : str
        The zone's setpoint span (its tension ``t_<span>`` against ``r_t_<span>``).
    roller : str
        The zone's driven roller (its input's peak).
    own : tuple of (Change, int)
        The zone's setpoint changes, each with the end of its window.
    regulation : tuple of (int, int)
        The windows outside ``own`` (regulation deviation).
    speed : tuple of (int, int)
        The windows the line-speed changes open (ramp deviation; the same for every zone).
    """

    zone: str
    span: str
    roller: str
    own: tuple
    regulation: tuple
    speed: tuple

    @property
    def step(self):
        """``(change, end)`` of the zone's last setpoint change (the step metrics'), or None."""
        return self.own[-1] if self.own else None


def metric_windows(t: np.ndarray, signals: dict[str, np.ndarray], line: Line, scenario=None) -> list[ZoneWindows]:
    """The windows of every tension zone of ``line`` (:class:`ZoneWindows`), cut at every change
    of the reference signals in ``signals`` (``r_t_<span>``, ``r_v``) and, when ``scenario`` is
    given, of a torque disturbance (:mod:`.metrics`); ``t`` the sample times, s (n,)."""
    n = len(t)
    names = [sig.tension_reference(line.spans[z.setpoint_span].name) for z in line.zones if z.setpoint_span is not None]
    refs = {name: changes(signals[name]) for name in (*names, sig.SPEED_REFERENCE) if name in signals}
    bounds = sorted({c.first for cs in refs.values() for c in cs} | set(_disturbance_starts(t, scenario)))
    speed_windows = tuple((c.first, window_end(c.first, bounds, n)) for c in refs.get(sig.SPEED_REFERENCE, []))
    out = []
    for z in line.zones:
        if z.setpoint_span is None:
            continue
        s = line.spans[z.setpoint_span].name
        own = tuple((c, window_end(c.first, bounds, n)) for c in refs.get(sig.tension_reference(s), []))
        regulation, k = [], 0
        for c, end in own:
            regulation.append((k, c.first))
            k = end
        regulation.append((k, n))
        out.append(ZoneWindows(z.name, s, line.rollers[z.roller].name, own, tuple(regulation), speed_windows))
    return out


def _peak_ratio(e: np.ndarray, t: np.ndarray) -> float:
    """``max |e| / max(t, 1e-12)`` over the run (the elastodynamic ratio of one span), with one
    temporary: ``|e/m|`` is ``|e|/m`` to the bit for ``m > 0``."""
    buf = np.maximum(t, 1e-12)
    np.divide(e, buf, out=buf)
    np.abs(buf, out=buf)
    return float(buf.max())


def zone_metrics(res: SimulationResult, line: Line, controller: Controller,
                 scenario=None) -> dict[str, dict[str, float]]:
    """Per tension zone: IAE, the last setpoint change's overshoot, peak and settling time on its
    own window, the deviation under speed changes and outside setpoint changes, the peak input
    of its roller, and the elastodynamic ratio on its spans (:data:`.metrics.DEFINITIONS`).

    The run is cut into windows at every change of a reference signal and, when ``scenario``
    (the :class:`~tensionctl.verify.scenarios.Scenario` run) is given, of a torque disturbance
    (:func:`metric_windows`)."""
    t = res.time
    out = {}
    if len(t) < 2:
        return out
    dt = t[1] - t[0]
    zones = {z.name: z for z in line.zones}
    for w in metric_windows(t, res.signals, line, scenario):
        z = zones[w.zone]
        y, r = res.signals[sig.tension(w.span)], res.signals[sig.tension_reference(w.span)]
        m = {
            "iae": float(np.sum(np.abs(y - r)) * dt),
            "overshoot_pct": math.nan,
            "step_peak_pct": math.nan,
            "settling_time": math.nan,
            "ramp_deviation_pct": deviation_pct(y, r, w.speed),
            "peak_deviation_pct": deviation_pct(y, r, w.regulation),
        }
        if w.step is not None:
            c, end = w.step
            st = step_metrics(t, y, c, end)
            m["overshoot_pct"], m["step_peak_pct"], m["settling_time"] = st.overshoot_pct, st.peak_pct, st.settling_time
        u = res.signals[sig.motor_input(w.roller)]
        m["peak_torque"] = float(np.max(np.abs(u)))
        if all(f"e_{line.spans[j].name}" in res.signals for j in z.spans):
            m["elastodynamic_ratio"] = max(_peak_ratio(res.signals[f"e_{line.spans[j].name}"],
                                                       res.signals[sig.tension(line.spans[j].name)]) for j in z.spans)
        else:  # linear-model runs carry no elastodynamic term
            m["elastodynamic_ratio"] = math.nan
        out[z.name] = m
    return out
