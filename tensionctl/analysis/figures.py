"""The numbers behind the report's frequency figures, computed once and drawn twice (PNG by
:mod:`.plots`, interactive by the report's HTML): every loop at a time with its margins as
:func:`.margins.loop_margins` computes them, the gang of four of each tension zone, the worst
loop's Nyquist curve with the disk of its disk margin, and how far apart the two plant laws are.

* :func:`loop_curves`: per controller, plant law and actuator, ``L_i`` (others closed) on a
  frequency grid, its :class:`~.margins.Margins` and the crossover points to mark.
* :func:`gang_curves`: per controller and tension zone, ``S``, ``T`` (at the zone's actuator),
  the torque disturbance -> load-cell tension and the load-cell noise -> input transfers.
* :func:`law_difference`: the largest difference in dB between the Neo-Hookean and Hookean
  loops of each controller (the report says "coincide within" it, or plots the difference).
* :func:`disk`: centre and radius of the region of the L-plane a disk margin keeps L out of.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .. import signals as sig
from ..design.base import Controller
from ..line import Line
from ..materials import MaterialKind
from .loop_model import PlantModels, closed_matrices, loop_model
from .loops import actuator_loop, disturbance_to_tension
from .margins import Margins, loop_margins, response

__all__ = ["LoopCurve", "GangCurve", "LawDifference", "StepTrace", "COINCIDE_DB", "step_traces", "step_window",
           "tension_crossover", "coincident_groups", "gang_groups", "phase_limits", "frequency_grid", "loop_curves",
           "gang_curves", "bode_notes",
           "law_difference", "disk", "siso_disk_margin", "tension_zones"]

COINCIDE_DB = 0.1
"""Two loops whose magnitudes differ by less than this everywhere on the grid (dB) are said to
coincide: drawn once, with the largest difference written, instead of two traces on top of each
other."""


@dataclass(frozen=True)
class LoopCurve:
    """One loop at a time: the loop broken at ``input``, every other loop closed.

    Attributes
    ----------
    controller, input : str
        Controller name and plant input (``u_<roller>``) the loop is broken at.
    law : MaterialKind
        Plant law.
    w : ndarray
        Frequencies, rad/s (up to the Nyquist frequency for a sampled loop).
    L : ndarray (complex)
        ``L_i(jω)`` (or at ``e^{jωdt}``).
    margins : Margins
        :func:`loop_margins` of the loop.
    dt : float or None
        Sample time, s.
    """

    controller: str
    input: str
    law: MaterialKind
    w: np.ndarray
    L: np.ndarray
    margins: Margins
    dt: float | None

    @property
    def magnitude_db(self) -> np.ndarray:
        return 20 * np.log10(np.maximum(np.abs(self.L), 1e-300))

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase, degrees, on the branch that starts in (-360°, 0°]."""
        ph = np.degrees(np.unwrap(np.angle(self.L)))
        return ph - 360.0 * math.ceil(ph[0] / 360.0) if ph.size else ph

    def _on_branch(self, w: float, principal: float) -> float:
        near = float(np.interp(math.log(w), np.log(self.w), self.phase_deg))
        return principal + 360.0 * round((near - principal) / 360.0)

    def pm_point(self) -> tuple[float, float, float] | None:
        """``(ω_c, |L| dB, phase deg)`` at the gain crossover of the phase margin (the phase on
        the plotted branch; principal value ``∓(180 - PM)``); None without one."""
        wc = self.margins.pm_frequency
        if not math.isfinite(wc):
            return None
        h = self._at(wc)
        return wc, 20 * math.log10(abs(h)), self._on_branch(wc, math.degrees(np.angle(h)))

    def gm_point(self) -> tuple[float, float, float] | None:
        """``(ω_p, |L| dB, phase deg)`` at the phase crossover of the gain margin; None without one."""
        wp = self.margins.gm_frequency
        if not math.isfinite(wp) or wp <= 0:
            return None
        h = self._at(wp)
        return wp, 20 * math.log10(max(abs(h), 1e-300)), self._on_branch(wp, -180.0)

    system: object = None
    """The loop's state-space system (``control.StateSpace``), evaluated exactly at the marks."""

    def _at(self, w: float) -> complex:
        """``L`` at ``w`` (rad/s): exactly from :attr:`system`, else interpolated on the grid."""
        if self.system is not None:
            return complex(response(self.system, np.array([w]))[0])
        return complex(np.interp(w, self.w, self.L.real) + 1j * np.interp(w, self.w, self.L.imag))


@dataclass(frozen=True)
class GangCurve:
    """The gang of four of one tension zone (every loop closed; S and T of the loop at the
    zone's actuator, others closed).

    Attributes
    ----------
    w : ndarray
        rad/s.
    S, T : ndarray (complex)
        ``1/(1+L_i)``, ``L_i/(1+L_i)``.
    PS : ndarray (complex)
        Torque disturbance on the zone's roller (N m) -> load-cell tension (N).
    CS : ndarray (complex)
        Load-cell measurement noise (N) -> the zone's input (input units).
    """

    controller: str
    zone: str
    span: str
    input: str
    w: np.ndarray
    S: np.ndarray
    T: np.ndarray
    PS: np.ndarray
    CS: np.ndarray


@dataclass(frozen=True)
class LawDifference:
    """Largest |20 log10 |L_hookean| - 20 log10 |L_neo-hookean|| over a controller's loops."""

    controller: str
    max_db: float
    input: str
    frequency: float

    @property
    def coincide(self) -> bool:
        return self.max_db < COINCIDE_DB


def tension_zones(line: Line):
    """The zones with a load-cell setpoint span."""
    return [z for z in line.zones if z.setpoint_span is not None]


def phase_limits(curves: Sequence[LoopCurve]) -> tuple[float, float]:
    """Phase axis limits: the phases where |L| > 0.05 (-26 dB) and at the margins' points, padded."""
    vals = [c.phase_deg[np.abs(c.L) > 0.05] for c in curves]
    vals += [np.array([p[2]]) for c in curves for p in (c.pm_point(), c.gm_point()) if p is not None]
    vals = np.concatenate([v for v in vals if v.size] or [np.array([-180.0, 0.0])])
    return float(min(vals.min(), -180.0) - 20), float(max(vals.max(), -180.0) + 20)


def frequency_grid(controllers: Sequence[Controller], points: int = 600) -> np.ndarray:
    """A log grid from 1e-2 rad/s to the fastest controller's Nyquist frequency (1e3 rad/s when
    all are continuous)."""
    Ts = [c.sample_time for c in controllers if c.sample_time]
    top = math.pi / min(Ts) * 0.999 if Ts else 1e3
    return np.geomspace(1e-2, top, points)


def _grid_for(w: np.ndarray, dt: float | None) -> np.ndarray:
    return w[w < math.pi / dt] if dt else w


def loop_curves(controllers: Sequence[Controller], line: Line,
                laws: Sequence[MaterialKind | str] = (MaterialKind.NEO_HOOKEAN, MaterialKind.HOOKEAN),
                w: np.ndarray | None = None, plants: PlantModels | None = None) -> list[LoopCurve]:
    """Every controller's loop at a time at every plant input, on each plant law."""
    w = frequency_grid(controllers) if w is None else w
    plants = PlantModels() if plants is None else plants
    out = []
    for ctrl in controllers:
        for law in laws:
            law = MaterialKind(law)
            lm = loop_model(ctrl, line, law, disturbances=False, plant=plants.get(line, law))
            ww = _grid_for(w, lm.dt)
            for i, name in enumerate(lm.inputs):
                Li = actuator_loop(lm, i)
                out.append(LoopCurve(ctrl.name, name, law, ww, response(Li, ww), loop_margins(Li), lm.dt, Li))
    return out


def gang_curves(controllers: Sequence[Controller], line: Line, w: np.ndarray | None = None,
                plants: PlantModels | None = None) -> list[GangCurve]:
    """The gang of four of every tension zone for every controller, on the line's own law."""
    w = frequency_grid(controllers) if w is None else w
    plants = PlantModels() if plants is None else plants
    out = []
    for ctrl in controllers:
        lm = loop_model(ctrl, line, None, plant=plants.get(line))
        ww = _grid_for(w, lm.dt)
        meas = [n for n in ctrl.as_statespace().input_labels
                if not sig.signal(n).kind.is_reference]
        A, _, Cz, _ = closed_matrices(lm, np.zeros(len(lm.inputs), bool))
        for z in tension_zones(line):
            roller, span = line.rollers[z.roller].name, line.spans[z.setpoint_span].name
            u = sig.motor_input(roller)
            i = lm.inputs.index(u)
            L = response(actuator_loop(lm, i), ww)
            PS = response(disturbance_to_tension(lm, roller, span), ww)
            j = meas.index(sig.tension(span))
            # load-cell noise n enters y: x' = ... + B Dk e_j n, xi' = ... + Bk e_j n; u_i = Cz_i [x; xi] + Dk_ij n
            B = np.concatenate([lm.B @ lm.Dk[:, j], lm.Bk[:, j]])[:, None]
            CS = response(_ss(A, B, Cz[[i], :], np.array([[lm.Dk[i, j]]]), lm.dt), ww)
            out.append(GangCurve(ctrl.name, z.name, span, u, ww, 1 / (1 + L), L / (1 + L), PS, CS))
    return out


def _ss(A, B, C, D, dt):
    import control

    return control.ss(A, B, C, D, dt) if dt else control.ss(A, B, C, D)


def law_difference(curves: Sequence[LoopCurve]) -> list[LawDifference]:
    """Per controller, the largest magnitude difference between its loops on the two laws."""
    out = []
    names = list(dict.fromkeys(c.controller for c in curves))
    for name in names:
        by = {(c.input, c.law): c for c in curves if c.controller == name}
        best = LawDifference(name, 0.0, "", math.nan)
        for (inp, law), neo in by.items():
            hk = by.get((inp, MaterialKind.HOOKEAN))
            if law is not MaterialKind.NEO_HOOKEAN or hk is None:
                continue
            d = np.abs(hk.magnitude_db - neo.magnitude_db)
            k = int(np.argmax(d))
            if d[k] > best.max_db:
                best = LawDifference(name, float(d[k]), inp, float(neo.w[k]))
        out.append(best)
    return out


def siso_disk_margin(L: np.ndarray) -> tuple[float, int]:
    """Balanced SISO disk margin ``α = 1 / max |S - 1/2|`` on the sampled ``L`` and the index of
    the worst frequency."""
    d = np.abs(1 / (1 + L) - 0.5)
    k = int(np.argmax(d))
    return float(1 / d[k]), k


def disk(alpha: float) -> tuple[float, float]:
    """Centre (on the real axis) and radius of the disk of the L-plane that a balanced disk
    margin ``alpha`` (< 2) keeps the loop out of: the points where ``|L - 1| / |L + 1| > 2/α``
    (``|S - 1/2| > 1/α``), a disk around -1 that meets the real axis at
    ``-(1 + α/2)/(1 - α/2)`` and ``-(1 - α/2)/(1 + α/2)``.  The loop touches it at the
    frequency of its disk margin."""
    a = (1 + alpha / 2) / (1 - alpha / 2)
    return -(a + 1 / a) / 2, (a - 1 / a) / 2


@dataclass(frozen=True)
class StepTrace:
    """One zone's setpoint-step run on the nonlinear plant and on the linear model.

    Attributes
    ----------
    time : ndarray
        s.
    nonlinear, linear, setpoint : ndarray
        Load-cell tension (N) on each and the setpoint; ``linear`` None without a linear run.
    residual : ndarray or None
        ``nonlinear - linear`` (N), the linear run interpolated onto the nonlinear run's times.
    input : ndarray
        The zone's driven roller's input (input units).
    limit : float or None
        The controller's limit on that input (symmetric), None when the controller is not given.
    """

    controller: str
    zone: str
    input_name: str
    time: np.ndarray
    nonlinear: np.ndarray
    linear: np.ndarray | None
    setpoint: np.ndarray
    input: np.ndarray
    limit: float | None

    @property
    def residual(self) -> np.ndarray | None:
        return None if self.linear is None else self.nonlinear - self.linear

    @property
    def max_residual(self) -> float:
        """Largest |nonlinear - linear| over the run, N (nan without a linear run)."""
        r = self.residual
        return math.nan if r is None else float(np.max(np.abs(r)))


def step_traces(runs: dict, line: Line, controllers: Sequence[Controller] | None = None) -> list[StepTrace]:
    """:class:`StepTrace` of every run (``runs[name] = (nonlinear, linear or None)``, results with
    ``time`` and ``signals``) and tension zone; ``controllers`` give the input limits."""
    by_name = {c.name: c for c in controllers or ()}
    out = []
    for name, (nl, lin) in runs.items():
        for z in tension_zones(line):
            span, roller = line.spans[z.setpoint_span].name, line.rollers[z.roller].name
            u = sig.motor_input(roller)
            y_lin = None
            if lin is not None:
                y_lin = np.interp(nl.time, lin.time, lin.signals[sig.tension(span)])
            limit = None
            c = by_name.get(name)
            if c is not None and u in c.input_names:
                limit = float(c.limits[c.input_names.index(u)])
            out.append(StepTrace(name, z.name, u, nl.time, nl.signals[sig.tension(span)], y_lin,
                                 nl.signals[sig.tension_reference(span)], nl.signals[u], limit))
    return out


def tension_crossover(curves: Sequence[LoopCurve], line: Line) -> float:
    """The slowest gain crossover of the tension zones' loops on the line's law, rad/s (nan if none)."""
    inputs = {sig.motor_input(line.rollers[z.roller].name) for z in tension_zones(line)}
    found = [c.margins.crossover for c in curves
             if c.input in inputs and c.law is line.web.material and math.isfinite(c.margins.crossover)]
    return min(found) if found else math.nan


def step_window(runs: dict, crossover: float | None = None) -> tuple[float, float]:
    """Times (s) that show a setpoint step's transient: from a tenth of the window before the
    first setpoint change to ``max(10/ω_c, 1.5 × the slowest finite settling time)`` after it,
    clipped to the runs; the whole run when no setpoint changes."""
    t = next(iter(runs.values()))[0].time
    starts = []
    for nl, _ in runs.values():
        for name, v in nl.signals.items():
            if name.startswith(sig.SignalKind.TENSION_REFERENCE.value + "_"):
                jumps = np.nonzero(np.abs(np.diff(v)) > 1e-9 * np.abs(v[:-1]))[0]
                if jumps.size:
                    starts.append(float(nl.time[jumps[0] + 1]))
    if not starts:
        return float(t[0]), float(t[-1])
    ts = min(starts)
    settle = [m.get("settling_time", math.nan) for nl, _ in runs.values() for m in nl.metrics.values()]
    settle = [s for s in settle if math.isfinite(s)]
    span = 10.0 / crossover if crossover and math.isfinite(crossover) else 0.0
    span = max(span, 1.5 * max(settle, default=0.0))
    if span <= 0:
        return float(t[0]), float(t[-1])
    return max(float(t[0]), ts - 0.1 * span), min(float(t[-1]), ts + span)


def coincident_groups(curves: Sequence[LoopCurve], law: MaterialKind) -> list[tuple[list[str], float]]:
    """Controllers whose loops on ``law`` coincide (every input, the same grid, magnitudes within
    :data:`COINCIDE_DB` and phases within 1°): ``([names], largest difference in dB)``, in
    order, a group of one for a controller like no other."""
    by = {}
    for c in curves:
        if c.law is law:
            by.setdefault(c.controller, {})[c.input] = c
    groups: list[tuple[list[str], float]] = []
    for name, loops in by.items():
        for names, worst in groups:
            ref = by[names[0]]
            if ref.keys() != loops.keys() or any(ref[i].w.shape != loops[i].w.shape for i in ref):
                continue
            dm = max(float(np.max(np.abs(ref[i].magnitude_db - loops[i].magnitude_db))) for i in ref)
            dp = max(float(np.max(np.abs(ref[i].phase_deg - loops[i].phase_deg))) for i in ref)
            if dm < COINCIDE_DB and dp < 1.0:
                names.append(name)
                groups[groups.index((names, worst))] = (names, max(worst, dm))
                break
        else:
            groups.append(([name], 0.0))
    return groups


def gang_groups(gang: Sequence[GangCurve]) -> list[tuple[list[str], float]]:
    """Controllers whose gangs of four coincide (every zone, the same grid, all four magnitudes
    within :data:`COINCIDE_DB`): ``([names], largest difference in dB)``, in order."""
    by: dict[str, dict[str, GangCurve]] = {}
    for g in gang:
        by.setdefault(g.controller, {})[g.zone] = g

    def gap(a: GangCurve, b: GangCurve) -> float:
        return max(float(np.max(np.abs(20 * np.log10(np.abs(x) / np.abs(y))))) for x, y in
                   ((a.S, b.S), (a.T, b.T), (a.PS, b.PS), (a.CS, b.CS)))

    groups: list[tuple[list[str], float]] = []
    for name, zones in by.items():
        for k, (names, worst) in enumerate(groups):
            ref = by[names[0]]
            if ref.keys() != zones.keys() or any(ref[z].w.shape != zones[z].w.shape for z in ref):
                continue
            d = max(gap(ref[z], zones[z]) for z in ref)
            if d < COINCIDE_DB:
                groups[k] = (names + [name], max(worst, d))
                break
        else:
            groups.append(([name], 0.0))
    return groups


def bode_notes(curves: Sequence[LoopCurve], own: MaterialKind) -> list[str]:
    """What a Bode figure of ``curves`` on the law ``own`` must say in words: the controllers drawn
    once because their loops coincide, how far the other law's loops are (coincide within
    :data:`COINCIDE_DB`, or plotted), and the traces that end at their Nyquist frequency."""
    notes = [f"{' and '.join(names)}: loops coincide within {worst:.2g} dB, drawn once"
             for names, worst in coincident_groups(curves, own) if len(names) > 1]
    diffs = law_difference(curves)
    other = next((c.law for c in curves if c.law is not own), None)
    if diffs and other is not None:
        parts = ", ".join(f"{d.controller} {d.max_db:.2g} dB" + (f" ({d.input} at {d.frequency:.3g} rad/s)"
                                                                  if d.input else "") for d in diffs)
        if any(not d.coincide for d in diffs):
            notes.append(f"largest |L| difference on the {other.value} plant: {parts} (plotted in the bottom row)")
        else:
            notes.append(f"the {other.value} plant's loops coincide with these within {COINCIDE_DB:g} dB: {parts}")
    top = max((float(c.w[-1]) for c in curves), default=0.0)
    ends = {c.controller: math.pi / c.dt for c in curves if c.law is own and c.dt and math.pi / c.dt < 0.99 * top}
    notes += [f"{n}'s trace ends at its Nyquist frequency {w:.3g} rad/s (sampled at {math.pi / w * 1e3:.3g} ms; "
              "dashed vertical line)" for n, w in ends.items()]
    return notes
