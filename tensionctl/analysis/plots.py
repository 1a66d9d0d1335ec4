"""The report's figures (PNG; matplotlib's object API, no pyplot), axes labelled with units.
The numbers come from :mod:`.figures` (the HTML report draws the same ones).

* :func:`bode_figure`: every loop at a time (one column per plant input, others closed) in
  magnitude and phase, the gain crossover with its phase margin and the phase crossover with
  its gain margin marked as :func:`.margins.loop_margins` computes them; controllers by colour
  on the line's own plant law; the other law's difference in dB plotted below where it exceeds
  :data:`.figures.COINCIDE_DB`, else written ("coincide within ... dB"); a sampled loop's trace
  ends at its Nyquist frequency, marked.
* :func:`nyquist_figure`: per controller, the loop with the smallest disk margin around -1,
  with the disk that margin keeps it out of and the unit circle.
* :func:`gang_figure`: per tension zone, S, T, torque disturbance -> tension and load-cell noise
  -> input (the gang of four).
* :func:`step_figure`: per tension zone, a setpoint step zoomed to its transient: tension on the
  nonlinear plant and on the linear model, their difference, and the zone's input against its
  limits.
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
from .figures import (bode_notes, coincident_groups, disk, gang_curves, gang_groups, GangCurve, law_difference,
                      loop_curves, LoopCurve, phase_limits, siso_disk_margin, step_traces, step_window,
                      tension_crossover, tension_zones)

__all__ = ["bode_figure", "nyquist_figure", "gang_figure", "step_figure", "envelope_figure", "crossover_phase_margin",
           "worst_disk_loops"]


def new_figure(rows: int, cols: int, figsize: tuple[float, float], **kw):
    """A figure and its axes grid, without pyplot: no global backend change, so figures made
    here never disturb a user's interactive or inline matplotlib session."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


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
                laws: Sequence[MaterialKind | str] = (MaterialKind.NEO_HOOKEAN, MaterialKind.HOOKEAN),
                curves: Sequence[LoopCurve] | None = None) -> Path:
    """Write the Bode figure of ``controllers`` on ``line`` to ``path`` (any format matplotlib writes).

    One column per plant input: the loop broken there (others closed) in magnitude and phase on
    the line's own plant law, its gain crossover (dot) and phase crossover (square) as
    :func:`.margins.loop_margins` finds them, the margins listed in each panel; controllers
    whose loops coincide are drawn once and named together.  Below, where the other law in
    ``laws`` differs by :data:`.figures.COINCIDE_DB` or more, the difference in dB; else the
    largest difference is written.  ``curves``: :func:`.figures.loop_curves` already computed."""
    curves = list(loop_curves(controllers, line, laws) if curves is None else curves)
    own = line.web.material
    others = [MaterialKind(x) for x in laws if MaterialKind(x) is not own]
    inputs = list(dict.fromkeys(c.input for c in curves))
    groups = coincident_groups(curves, own)
    label = {names[0]: " = ".join(names) for names, _ in groups}
    diffs = law_difference(curves) if others else []
    show_diff = any(not d.coincide for d in diffs)
    rows = 3 if show_diff else 2
    fig, axes = new_figure(rows, len(inputs), (5.4 * len(inputs), 2.9 * rows + 2.0), sharex="col")
    w_top = max(float(c.w[-1]) for c in curves)
    drawn = [c for c in curves if c.law is own and c.controller in label]
    for gi, c in enumerate(drawn):
        ci, col = list(label).index(c.controller), inputs.index(c.input)
        colour = f"C{ci}"
        axes[0, col].semilogx(c.w, c.magnitude_db, color=colour, lw=1.2, label=label[c.controller])
        axes[1, col].semilogx(c.w, c.phase_deg, color=colour, lw=1.2)
        pm, gm = c.pm_point(), c.gm_point()
        if pm is not None:
            axes[0, col].plot([pm[0]], [0.0], "o", color=colour, ms=5)
            axes[1, col].plot([pm[0]], [pm[2]], "o", color=colour, ms=5)
        if gm is not None:
            axes[0, col].plot([gm[0]], [gm[1]], "s", color=colour, ms=5, mfc="none", mew=1.3)
            axes[1, col].plot([gm[0]], [gm[2]], "s", color=colour, ms=5, mfc="none", mew=1.3)
        if show_diff:
            for law in others:
                o = next((x for x in curves
                          if x.controller == c.controller and x.input == c.input and x.law is law), None)
                if o is not None:
                    axes[2, col].semilogx(c.w, o.magnitude_db - c.magnitude_db, color=colour, lw=1.0)
    for col, inp in enumerate(inputs):
        mine = [c for c in drawn if c.input == inp]
        axes[0, col].set_title(f"loop broken at {inp} (others closed)", fontsize=9)
        axes[0, col].axhline(0.0, color="k", lw=0.8)
        axes[0, col].set_ylabel("|L| (dB)")
        lo, hi = phase_limits(mine)
        axes[1, col].set_ylim(lo, hi)
        for ref in range(-1260, 541, 360):
            if lo <= ref <= hi:
                axes[1, col].axhline(ref, color="k", lw=0.8, ls=":")
        axes[1, col].set_ylabel("phase of L (deg)")
        gm_text = "\n".join(f"GM {c.margins.gain_margin_db:.1f} dB at {c.margins.gm_frequency:.3g} rad/s"
                            if math.isfinite(c.margins.gain_margin_db) else "GM: no phase crossover" for c in mine)
        pm_text = "\n".join(f"PM {c.margins.phase_margin_deg:.1f}° at {c.margins.pm_frequency:.3g} rad/s"
                            if math.isfinite(c.margins.phase_margin_deg) else "PM: no gain crossover" for c in mine)
        for ax, text in ((axes[0, col], gm_text), (axes[1, col], pm_text)):
            for k, (c, ln) in enumerate(zip(mine, text.split("\n"))):
                ax.text(0.99, 0.97 - 0.085 * k, ln, transform=ax.transAxes, ha="right", va="top", fontsize=7,
                        color=f"C{list(label).index(c.controller)}",
                        bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=0.5))
        if show_diff:
            axes[2, col].set_ylabel(f"|L| {others[0].value}\nminus {own.value} (dB)")
            axes[2, col].axhline(0.0, color="k", lw=0.6)
        for r in range(rows):
            axes[r, col].grid(True, which="both", alpha=0.3)
        axes[rows - 1, col].set_xlabel("frequency (rad/s)")
    notes = ["dots: gain crossover (phase margin); squares: phase crossover (gain margin); both as loop_margins "
             f"computes them, on the {own.value} plant (the line's law)"]
    notes += bode_notes(curves, own)
    for c in drawn:
        if c.dt and math.pi / c.dt < 0.99 * w_top:
            for r in range(rows):
                axes[r, inputs.index(c.input)].axvline(math.pi / c.dt, color=f"C{list(label).index(c.controller)}",
                                                        lw=0.8, ls="--")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=8, loc="outside right upper")
    fig.suptitle(f"{line.name}: loop at a time at each plant input", fontsize=11)
    fig.supxlabel("\n".join(notes), fontsize=7.5)
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def worst_disk_loops(curves: Sequence[LoopCurve], law: MaterialKind) -> list[tuple[LoopCurve, float, int]]:
    """Per controller, the loop (on ``law``) with the smallest balanced SISO disk margin on its
    grid: ``(curve, α, index of the worst frequency)``."""
    out = {}
    for c in curves:
        if c.law is not law:
            continue
        a, k = siso_disk_margin(c.L)
        if c.controller not in out or a < out[c.controller][1]:
            out[c.controller] = (c, a, k)
    return list(out.values())


def nyquist_figure(controllers: Sequence[Controller], line: Line, path: str | Path,
                   curves: Sequence[LoopCurve] | None = None) -> Path:
    """Per controller, the Nyquist curve of its loop with the smallest disk margin (the line's
    law), around -1: the disk that margin keeps L out of, the unit circle, the -1 point."""
    curves = list(loop_curves(controllers, line, (line.web.material,)) if curves is None else curves)
    worst = worst_disk_loops(curves, line.web.material)
    fig, axes = new_figure(1, len(worst), (4.2 * len(worst), 5.4))
    th = np.linspace(0, 2 * math.pi, 361)
    for k, (c, alpha, j) in enumerate(worst):
        ax = axes[0, k]
        ax.plot(np.cos(th), np.sin(th), ":", color="0.5", lw=0.8)
        if alpha < 2:
            cx, r = disk(alpha)
            ax.fill(cx + r * np.cos(th), r * np.sin(th), color="red", alpha=0.15, lw=0)
        ax.plot(c.L.real, c.L.imag, color=f"C{k}", lw=1.3, label="ω > 0")
        ax.plot(c.L.real, -c.L.imag, color=f"C{k}", lw=0.8, ls="--", alpha=0.6, label="ω < 0")
        ax.plot([c.L[j].real], [c.L[j].imag], "o", color="red", ms=5)
        ax.plot([-1], [0], "x", color="k", ms=9, mew=2)
        ax.set_xlim(-3.0, 1.5)
        ax.set_ylim(-2.25, 2.25)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("Re L")
        ax.set_ylabel("Im L")
        lo, hi = (1 - alpha / 2) / (1 + alpha / 2), (1 + alpha / 2) / (1 - alpha / 2) if alpha < 2 else math.inf
        ax.set_title(f"{c.controller}: loop at {c.input}\ndisk margin {alpha:.3g} at {c.w[j]:.3g} rad/s", fontsize=9)
        ax.text(0.02, 0.02, f"gain {lo:.2f}-{hi:.2f} x, phase ±{math.degrees(2 * math.atan(alpha / 2)):.0f}°",
                transform=ax.transAxes, fontsize=7.5)
    from matplotlib.lines import Line2D

    fig.legend([Line2D([], [], color="k", lw=1.3), Line2D([], [], color="k", lw=0.8, ls="--")],
               ["ω > 0", "ω < 0 (the mirror image)"], fontsize=8, loc="outside lower center", ncol=2)
    fig.suptitle(f"{line.name}: Nyquist of each controller's loop with the smallest disk margin "
                 "(shaded: the disk it keeps L out of; x: -1)", fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def gang_figure(controllers: Sequence[Controller], line: Line, path: str | Path,
                gang: Sequence[GangCurve] | None = None) -> Path:
    """Per tension zone: S and T of the loop at the zone's actuator, torque disturbance ->
    load-cell tension and load-cell noise -> the zone's input, controllers by colour."""
    gang = list(gang_curves(controllers, line) if gang is None else gang)
    zones = list(dict.fromkeys(g.zone for g in gang))
    groups = gang_groups(gang)
    label = {names[0]: " = ".join(names) for names, _ in groups}
    names = list(label)
    gang = [g for g in gang if g.controller in label]
    fig, axes = new_figure(len(zones), 4, (18, 3.1 * len(zones) + 1.4))
    titles = ("S = 1/(1+L)", "T = L/(1+L)", "torque disturbance -> tension (PS)", "load-cell noise -> input (CS)")
    units = ("dB", "dB", "dB re 1 N per N m", "dB re 1 input unit per N")
    for g in gang:
        zi, colour = zones.index(g.zone), f"C{names.index(g.controller)}"
        for k, h in enumerate((g.S, g.T, g.PS, g.CS)):
            axes[zi, k].semilogx(g.w, _db(h), color=colour, lw=1.2, label=label[g.controller])
    for zi, z in enumerate(zones):
        g = next(x for x in gang if x.zone == z)
        for k in range(4):
            ax = axes[zi, k]
            ax.set_title(f"zone {z} (t_{g.span}, {g.input}): {titles[k]}", fontsize=8.5)
            ax.set_ylabel(f"magnitude ({units[k]})")
            ax.set_xlabel("frequency (rad/s)")
            ax.grid(True, which="both", alpha=0.3)
        axes[zi, 0].axhline(0.0, color="k", lw=0.6)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=8, loc="outside lower center", ncol=len(names))
    fig.suptitle(f"{line.name}: gang of four at each tension zone ({line.web.material.value} plant)", fontsize=11)
    notes = [f"{' and '.join(n)} coincide within {w:.2g} dB: drawn once" for n, w in groups if len(n) > 1]
    top = max(float(g.w[-1]) for g in gang)
    notes += [f"{g.controller}'s traces end at its Nyquist frequency {g.w[-1]:.3g} rad/s" for g in gang
              if g.w[-1] < 0.99 * top and g.zone == zones[0]]
    if notes:
        fig.supxlabel("; ".join(notes), fontsize=8)
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


def step_figure(runs: dict[str, tuple[object, object]], line: Line, path: str | Path,
                controllers: Sequence[Controller] | None = None, crossover: float | None = None) -> Path:
    """Setpoint-step runs, ``runs[name] = (nonlinear, linear)`` results, zoomed to the transient.

    Per tension zone (columns): the load-cell tension on the nonlinear plant (solid) and the
    linear model (dashed) with the setpoint; their difference; the zone's input with the
    controller's limits (``controllers``, by name).  The window (:func:`.figures.step_window`)
    runs from just before the step to ``max(10/ω_c, 1.5 × the slowest settling time)`` after it,
    ``ω_c`` (``crossover``, rad/s) the slowest tension loop's crossover."""
    zones = tension_zones(line)
    data = step_traces(runs, line, controllers)
    if crossover is None and controllers:
        crossover = tension_crossover(loop_curves(controllers, line, (line.web.material,)), line)
    t0, t1 = step_window(runs, crossover)
    fig, axes = new_figure(3, len(zones), (6.2 * len(zones), 8.4), sharex=True)
    names = list(runs)
    for tr in data:
        zi, colour = [z.name for z in zones].index(tr.zone), f"C{names.index(tr.controller)}"
        keep = (tr.time >= t0) & (tr.time <= t1)
        tt = tr.time[keep]
        axes[0, zi].plot(tt, tr.nonlinear[keep], "-", color=colour, lw=1.3, label=f"{tr.controller}: nonlinear")
        if tr.linear is not None:
            axes[0, zi].plot(tt, tr.linear[keep], "--", color=colour, lw=1.0, label=f"{tr.controller}: linear")
            axes[1, zi].plot(tt, tr.residual[keep], color=colour, lw=1.1,
                             label=f"{tr.controller}: max {tr.max_residual:.2g} N")
        axes[2, zi].plot(tt, tr.input[keep], color=colour, lw=1.1, label=tr.controller)
        if tr.limit is not None:
            for sgn in (1, -1):
                if abs(tr.limit) < 3 * max(np.abs(tr.input[keep]).max(), 1e-12):
                    axes[2, zi].axhline(sgn * tr.limit, color=colour, lw=0.9, ls=":")
    for zi, z in enumerate(zones):
        span = line.spans[z.setpoint_span].name
        first = next(tr for tr in data if tr.zone == z.name)
        keep = (first.time >= t0) & (first.time <= t1)
        axes[0, zi].plot(first.time[keep], first.setpoint[keep], ":", color="k", lw=1.0, label="setpoint")
        axes[0, zi].set_title(f"zone {z.name}: {sig.tension(span)}", fontsize=9)
        axes[0, zi].set_ylabel("tension (N)")
        worst = ", ".join(f"{tr.controller} {tr.max_residual:.2g}" for tr in data if tr.zone == z.name
                          and tr.linear is not None)
        axes[1, zi].set_title(f"nonlinear - linear; largest (N): {worst}" if worst else "nonlinear - linear",
                              fontsize=8.5)
        axes[1, zi].set_ylabel("tension difference (N)")
        axes[2, zi].set_title(f"input {first.input_name} (dotted: limit, where within 3x of the peak)", fontsize=9)
        axes[2, zi].set_ylabel("input (N m per unit gain)")
        axes[2, zi].set_xlabel("time (s)")
        for r in range(3):
            axes[r, zi].grid(True, alpha=0.3)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=8, loc="outside lower center",
               ncol=min(4, 2 * len(names) + 1))
    fig.suptitle(f"{line.name}: setpoint step, nonlinear plant against linear model ({t0:.2f}-{t1:.2f} s)", fontsize=11)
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
