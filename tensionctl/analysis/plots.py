"""Bode and step comparison figures (PNG; matplotlib's object API, no pyplot), axes labelled
with units.

* :func:`bode_figure`: per tension zone, the loop transfer at the zone's actuator (others
  closed) in magnitude and phase with its gain crossover and phase margin marked, its
  sensitivity S = 1/(1+L), complementary sensitivity T = L/(1+L) and the closed-loop
  response from a torque disturbance on the zone's roller to its load-cell tension; controllers
  overlaid by colour, plant laws by line style.
* :func:`step_figure`: per tension zone, the load-cell tension of a setpoint step on the linear
  model (dashed) and on the nonlinear plant (solid), controllers overlaid.
* :func:`envelope_figure`: gain, phase and disk margin against the unwind radius over the
  operating envelope (``check``'s rows), recipe against tuned or controllers overlaid.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import signals as sig
from ..design.base import Controller
from ..line import Line
from ..materials import MaterialKind
from .loop_model import loop_model
from .loops import actuator_loop, disturbance_to_tension
from .margins import response

__all__ = ["bode_figure", "step_figure", "envelope_figure", "crossover_phase_margin"]

_STYLES = {MaterialKind.NEO_HOOKEAN: "-", MaterialKind.HOOKEAN: "--"}


def new_figure(rows: int, cols: int, figsize: tuple[float, float], **kw):
    """A figure and its axes grid, without pyplot: no global backend change, so figures made
    here never disturb a user's interactive or inline matplotlib session."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def _tension_zones(line: Line):
    return [z for z in line.zones if z.setpoint_span is not None]


def _grid(controllers: Sequence[Controller]) -> np.ndarray:
    Ts = [c.sample_time for c in controllers if c.sample_time]
    top = math.pi / min(Ts) * 0.999 if Ts else 1e3
    return np.geomspace(1e-2, top, 600)


def _db(h: np.ndarray) -> np.ndarray:
    return 20 * np.log10(np.maximum(np.abs(h), 1e-300))


def crossover_phase_margin(L: np.ndarray, w: np.ndarray) -> tuple[int, float, float] | None:
    """``(index, ω_c, PM)`` of the gain crossover of ``L`` (sampled on ``w``, rad/s) with the
    smallest phase margin, degrees, in :mod:`.margins`' convention (``180° - |∠L|``, the phase
    distance to -1, in [0, 180]), on the grid point where |L| crosses 1 (a figure's mark, not a
    refined margin: :mod:`.margins` refines); None when |L| never crosses 1."""
    mag = np.abs(L)
    cross = np.nonzero((mag[:-1] >= 1.0) != (mag[1:] >= 1.0))[0]
    if not cross.size:
        return None
    pms = 180.0 - np.abs(np.degrees(np.angle(L[cross])))
    j = int(np.argmin(pms))
    return int(cross[j]), float(w[cross[j]]), float(pms[j])


def bode_figure(controllers: Sequence[Controller], line: Line, path: str | Path,
                laws: Sequence[MaterialKind | str] = (MaterialKind.NEO_HOOKEAN, MaterialKind.HOOKEAN)) -> Path:
    """Write the Bode comparison of ``controllers`` on ``line`` to ``path`` (PNG).

    Per tension zone: the loop L at the zone's actuator (others closed) in magnitude and phase,
    its gain crossover marked (a dot at 0 dB, and on the phase plot with the phase margin to
    -180° written next to it); S, T and the torque-disturbance response in magnitude.  Sampled
    loops end at their Nyquist frequency."""
    zones = _tension_zones(line)
    w = _grid(controllers)
    fig, axes = new_figure(len(zones), 5, (21, 3.2 * len(zones) + 0.8))
    sampled = False
    for ci, ctrl in enumerate(controllers):
        colour = f"C{ci}"
        for law in laws:
            law = MaterialKind(law)
            lm = loop_model(ctrl, line, law)
            sampled = sampled or bool(lm.dt)
            ww = w[w < math.pi / lm.dt] if lm.dt else w
            for zi, z in enumerate(zones):
                roller = line.rollers[z.roller].name
                span = line.spans[z.setpoint_span].name
                L = response(actuator_loop(lm, lm.inputs.index(sig.motor_input(roller))), ww)
                S, T = 1 / (1 + L), L / (1 + L)
                D = response(disturbance_to_tension(lm, roller, span), ww)
                label = f"{ctrl.name} ({ctrl.material.value} design) on {law.value} plant"
                phase = np.degrees(np.unwrap(np.angle(L)))
                for k, h in ((0, L), (2, S), (3, T), (4, D)):
                    axes[zi, k].semilogx(ww, _db(h), _STYLES[law], color=colour, lw=1.2, label=label)
                axes[zi, 1].semilogx(ww, phase, _STYLES[law], color=colour, lw=1.2)
                found = crossover_phase_margin(L, ww)
                if found is not None:  # the gain crossover with the smallest phase margin
                    k, wc, pm = found
                    axes[zi, 0].plot([wc], [0.0], "o", color=colour, ms=5)
                    axes[zi, 1].plot([wc], [phase[k]], "o", color=colour, ms=5)
                    axes[zi, 1].annotate(f"PM {pm:.0f}°", (wc, phase[k]), textcoords="offset points",
                                         xytext=(4, 4 + 9 * ci), fontsize=7, color=colour)
    titles = ("loop L at the zone's actuator", "phase of L", "sensitivity S = 1/(1+L)", "complementary T = L/(1+L)",
              "torque disturbance -> load-cell tension")
    for zi, z in enumerate(zones):
        span = line.spans[z.setpoint_span].name
        for k in range(5):
            ax = axes[zi, k]
            ax.grid(True, which="both", alpha=0.3)
            ax.set_xlabel("frequency (rad/s)")
            ax.set_ylabel(("magnitude (dB)", "phase (deg)", "magnitude (dB)", "magnitude (dB)",
                           "magnitude (dB re 1 N per N m)")[k])
            ax.set_title(f"zone {z.name} (t_{span}): {titles[k]}", fontsize=9)
        axes[zi, 0].axhline(0.0, color="k", lw=0.8)
        for ref in (-180.0, 180.0, -540.0):
            axes[zi, 1].axhline(ref, color="k", lw=0.8, ls=":")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=7, loc="outside lower center", ncol=2)
    note = "; sampled loops end at their Nyquist frequency" if sampled else ""
    fig.suptitle(f"{line.name}: Bode comparison (solid: Neo-Hookean plant, dashed: Hookean plant; "
                 f"dots: gain crossover{note})")
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def step_figure(runs: dict[str, tuple[object, object]], line: Line, path: str | Path) -> Path:
    """Load-cell tensions of setpoint-step runs: ``runs[name] = (nonlinear, linear)`` results."""
    zones = _tension_zones(line)
    fig, axes = new_figure(len(zones), 1, (9, 2.8 * len(zones) + 0.6))
    for ci, (name, (nl, lin)) in enumerate(runs.items()):
        for zi, z in enumerate(zones):
            span = line.spans[z.setpoint_span].name
            ax = axes[zi, 0]
            ax.plot(nl.time, nl.signals[sig.tension(span)], "-", color=f"C{ci}", lw=1.2, label=f"{name}: nonlinear plant")
            if lin is not None:
                ax.plot(lin.time, lin.signals[sig.tension(span)], "--", color=f"C{ci}", lw=1.0, label=f"{name}: linear model")
            if ci == 0:
                ax.plot(nl.time, nl.signals[sig.tension_reference(span)], ":", color="k", lw=1.0, label="setpoint")
    for zi, z in enumerate(zones):
        ax = axes[zi, 0]
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{sig.tension(line.spans[z.setpoint_span].name)} (N)")
        ax.set_title(f"zone {z.name}", fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{line.name}: setpoint step, linear model against nonlinear plant")
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def envelope_figure(series: dict[str, list[dict]], requirements: dict[str, float], path: str | Path,
                    title: str = "") -> Path:
    """Gain, phase and disk margin against the unwind roll's radius over the envelope.

    ``series``: per label (a controller, or "recipe"/"tuned"), the envelope points of one plant
    form as :attr:`~tensionctl.studies.check.CheckRow.envelope` gives them (``radius_unwind_m``,
    ``gain_margin_db``, ``phase_margin_deg``, ``disk_margin``); points at other speeds or
    parameters are left out.  ``requirements``: the required ``gain_margin_db``,
    ``phase_margin_deg`` and ``disk_margin``, drawn dashed.  Points where the closed loop is
    unstable are crossed in red (their margins mean nothing).
    """
    keys = (("gain_margin_db", "gain margin (dB)"), ("phase_margin_deg", "phase margin (deg)"),
            ("disk_margin", "disk margin"))
    fig, axes = new_figure(1, 3, (12, 3.6))
    for label, pts in series.items():
        pts = sorted((p for p in pts if p.get("speed_fraction", 1.0) == 1.0 and not p.get("factors")),
                     key=lambda p: p["radius_unwind_m"])
        R = [p["radius_unwind_m"] for p in pts]
        for ax, (k, _) in zip(axes[0], keys):
            vals = [p[k] if p[k] is not None else math.nan for p in pts]
            ax.plot(R, vals, "o-", label=label)
            bad = [(r, v) for r, v, p in zip(R, vals, pts) if not p.get("stable", True)]
            if bad:  # an unstable loop's margins mean nothing: marked, not hidden
                ax.plot(*zip(*bad), "x", color="red", ms=11, mew=2.5,
                        label="unstable" if ax is axes[0][0] and label == next(iter(series)) else None)
    for ax, (k, name) in zip(axes[0], keys):
        if k in requirements and requirements[k] is not None:
            ax.axhline(requirements[k], color="k", ls="--", lw=1, label="required")
        ax.set_xlabel("unwind roll radius (m)")
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
