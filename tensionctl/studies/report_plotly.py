"""The report's interactive figures (plotly), drawn from the same numbers as its PNGs
(:mod:`tensionctl.analysis.figures`): Bode of every loop at a time with its margins marked,
Nyquist of each controller's worst disk-margin loop with its disk, the gang of four, and the
setpoint step zoomed to its transient with the nonlinear - linear difference and the inputs
against their limits.  Each function returns a ``plotly.graph_objects.Figure``."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from ..analysis.figures import (GangCurve, LoopCurve, StepTrace, coincident_groups, disk, gang_groups,
                                law_difference, phase_limits, siso_disk_margin)
from ..materials import MaterialKind

__all__ = ["bode_plotly", "nyquist_plotly", "gang_plotly", "step_plotly"]

_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _db(h: np.ndarray) -> np.ndarray:
    return 20 * np.log10(np.maximum(np.abs(h), 1e-300))


def _f32(x: np.ndarray) -> np.ndarray:
    """Plotted samples in single precision (7 digits): half the page's bytes."""
    return np.asarray(x, dtype=np.float32)


def _layout(fig: go.Figure, title: str, height: int) -> go.Figure:
    """Title above the panels' titles, the legend to the right of the panels (never over data)."""
    fig.update_layout(title=dict(text=title, x=0.01, xanchor="left", y=0.99, yanchor="top", font=dict(size=13)),
                      height=height, margin=dict(l=70, r=20, t=90, b=60), template="plotly_white",
                      legend=dict(x=1.02, xanchor="left", y=1.0, yanchor="top", font=dict(size=11)))
    return fig


def bode_plotly(curves: Sequence[LoopCurve], own: MaterialKind) -> go.Figure:
    """Magnitude and phase of every loop at a time (columns: plant inputs) on the law ``own``;
    the other law's magnitude difference in a third row where the laws differ."""
    inputs = list(dict.fromkeys(c.input for c in curves))
    groups = coincident_groups(curves, own)
    label = {names[0]: " = ".join(names) for names, _ in groups}
    diffs = law_difference(curves)
    show_diff = any(not d.coincide for d in diffs)
    rows = 3 if show_diff else 2
    fig = make_subplots(rows=rows, cols=len(inputs), shared_xaxes=True, vertical_spacing=0.06,
                        subplot_titles=[f"loop broken at {i} (others closed)" for i in inputs])
    for c in curves:
        if c.law is not own or c.controller not in label:
            continue
        col, colour = inputs.index(c.input) + 1, _COLOURS[list(label).index(c.controller) % len(_COLOURS)]
        name = label[c.controller]
        show = col == 1
        fig.add_trace(go.Scatter(x=_f32(c.w), y=_f32(c.magnitude_db), name=name, legendgroup=name, showlegend=show,
                                 line=dict(color=colour), hovertemplate="%{x:.4g} rad/s: %{y:.2f} dB"), 1, col)
        fig.add_trace(go.Scatter(x=_f32(c.w), y=_f32(c.phase_deg), name=name, legendgroup=name, showlegend=False,
                                 line=dict(color=colour), hovertemplate="%{x:.4g} rad/s: %{y:.1f}°"), 2, col)
        pm, gm = c.pm_point(), c.gm_point()
        if pm is not None:
            text = f"{name}: PM {c.margins.phase_margin_deg:.1f}° at {pm[0]:.4g} rad/s"
            fig.add_trace(go.Scatter(x=[pm[0]], y=[0.0], mode="markers", marker=dict(color=colour, size=8),
                                     name=text, legendgroup=name, showlegend=False, hovertext=text,
                                     hoverinfo="text"), 1, col)
            fig.add_trace(go.Scatter(x=[pm[0]], y=[pm[2]], mode="markers", marker=dict(color=colour, size=8),
                                     name=text, legendgroup=name, showlegend=False, hovertext=text,
                                     hoverinfo="text"), 2, col)
        if gm is not None:
            text = f"{name}: GM {c.margins.gain_margin_db:.2f} dB at {gm[0]:.4g} rad/s"
            sq = dict(color=colour, size=9, symbol="square-open", line=dict(width=2))
            fig.add_trace(go.Scatter(x=[gm[0]], y=[gm[1]], mode="markers", marker=sq, name=text, legendgroup=name,
                                     showlegend=False, hovertext=text, hoverinfo="text"), 1, col)
            fig.add_trace(go.Scatter(x=[gm[0]], y=[gm[2]], mode="markers", marker=sq, name=text, legendgroup=name,
                                     showlegend=False, hovertext=text, hoverinfo="text"), 2, col)
        if c.dt and c.w[-1] < 0.99 * max(x.w[-1] for x in curves):
            fig.add_vline(x=math.pi / c.dt, line=dict(color=colour, dash="dash", width=1), row=1, col=col)
        if show_diff:
            o = next((x for x in curves
                      if x.controller == c.controller and x.input == c.input and x.law is not own), None)
            if o is not None:
                fig.add_trace(go.Scatter(x=_f32(c.w), y=_f32(o.magnitude_db - c.magnitude_db), name=name,
                                         legendgroup=name,
                                         showlegend=False, line=dict(color=colour, width=1),
                                         hovertemplate="%{x:.4g} rad/s: %{y:.3f} dB"), 3, col)
    for col in range(1, len(inputs) + 1):
        for r in range(1, rows + 1):
            fig.update_xaxes(type="log", row=r, col=col, showgrid=True)
        fig.update_xaxes(title_text="frequency (rad/s)", row=rows, col=col)
        fig.add_hline(y=0, line=dict(color="black", width=1), row=1, col=col)
        fig.add_hline(y=-180, line=dict(color="black", width=1, dash="dot"), row=2, col=col)
        mine = [c for c in curves if c.input == inputs[col - 1] and c.law is own and c.controller in label]
        fig.update_yaxes(range=list(phase_limits(mine)), row=2, col=col)
        for k, c in enumerate(mine):  # the margins in words in each panel's corner, as the PNG has them
            colour = _COLOURS[list(label).index(c.controller) % len(_COLOURS)]
            m = c.margins
            gm = (f"GM {m.gain_margin_db:.1f} dB at {m.gm_frequency:.3g} rad/s" if math.isfinite(m.gain_margin_db)
                  else "GM: no phase crossover")
            pm = (f"PM {m.phase_margin_deg:.1f}° at {m.pm_frequency:.3g} rad/s" if math.isfinite(m.phase_margin_deg)
                  else "PM: no gain crossover")
            for r, text in ((1, gm), (2, pm)):
                n = (r - 1) * len(inputs) + col
                axis = str(n) if n > 1 else ""
                fig.add_annotation(text=text, xref=f"x{axis} domain", yref=f"y{axis} domain",
                                   x=1, y=1 - 0.09 * k, xanchor="right", yanchor="top", showarrow=False,
                                   font=dict(size=10, color=colour), bgcolor="rgba(255,255,255,0.8)")
    fig.update_yaxes(title_text="|L| (dB)", row=1, col=1)
    fig.update_yaxes(title_text="phase of L (deg)", row=2, col=1)
    if show_diff:
        fig.update_yaxes(title_text="|L| other law − own (dB)", row=3, col=1)
    return _layout(fig, "Loop at a time at each plant input (dots: gain crossover / PM; squares: phase crossover / GM)",
                   300 * rows + 120)


def nyquist_plotly(curves: Sequence[LoopCurve], own: MaterialKind) -> go.Figure:
    """Per controller, its loop with the smallest disk margin around -1, with the disk."""
    worst = {}
    for c in curves:
        if c.law is own:
            a, k = siso_disk_margin(c.L)
            if c.controller not in worst or a < worst[c.controller][1]:
                worst[c.controller] = (c, a, k)
    items = list(worst.values())
    fig = make_subplots(rows=1, cols=len(items), subplot_titles=[
        f"{c.controller}: loop at {c.input}<br>disk margin {a:.3g} at {c.w[k]:.3g} rad/s" for c, a, k in items])
    th = np.linspace(0, 2 * math.pi, 181)
    for col, (c, a, k) in enumerate(items, start=1):
        colour = _COLOURS[(col - 1) % len(_COLOURS)]
        fig.add_trace(go.Scatter(x=np.cos(th), y=np.sin(th), mode="lines", line=dict(color="grey", dash="dot", width=1),
                                 name="unit circle", showlegend=col == 1, hoverinfo="skip"), 1, col)
        if a < 2:
            cx, r = disk(a)
            fig.add_trace(go.Scatter(x=cx + r * np.cos(th), y=r * np.sin(th), fill="toself", mode="lines",
                                     line=dict(color="rgba(214,39,40,0.4)", width=1), fillcolor="rgba(214,39,40,0.15)",
                                     name="disk kept out by the disk margin", showlegend=col == 1, hoverinfo="skip"),
                          1, col)
        fig.add_trace(go.Scatter(x=_f32(c.L.real), y=_f32(c.L.imag), mode="lines", line=dict(color=colour),
                                 name=c.controller, customdata=_f32(c.w),
                                 hovertemplate="%{customdata:.4g} rad/s: %{x:.3f} %{y:+.3f}j"), 1, col)
        fig.add_trace(go.Scatter(x=[-1], y=[0], mode="markers", marker=dict(symbol="x", size=11, color="black"),
                                 name="-1", showlegend=col == 1), 1, col)
        fig.update_xaxes(range=[-3, 1.5], title_text="Re L", row=1, col=col)
        fig.update_yaxes(range=[-2.25, 2.25], title_text="Im L" if col == 1 else None, row=1, col=col,
                         scaleanchor=f"x{'' if col == 1 else col}", scaleratio=1)
    return _layout(fig, "Nyquist of each controller's loop with the smallest disk margin", 470)


def gang_plotly(gang: Sequence[GangCurve]) -> go.Figure:
    """S, T, PS and CS of every tension zone, controllers by colour."""
    zones = list(dict.fromkeys(g.zone for g in gang))
    label = {n[0]: " = ".join(n) for n, _ in gang_groups(gang)}
    names = list(label)
    gang = [g for g in gang if g.controller in label]
    heads = ("S = 1/(1+L)", "T = L/(1+L)", "torque disturbance → tension (PS)", "load-cell noise → input (CS)")
    fig = make_subplots(rows=len(zones), cols=4, subplot_titles=[f"zone {z}: {h}" for z in zones for h in heads])
    for g in gang:
        r, colour = zones.index(g.zone) + 1, _COLOURS[names.index(g.controller) % len(_COLOURS)]
        for k, h in enumerate((g.S, g.T, g.PS, g.CS), start=1):
            fig.add_trace(go.Scatter(x=_f32(g.w), y=_f32(_db(h)), name=label[g.controller], legendgroup=g.controller,
                                     showlegend=r == 1 and k == 1, line=dict(color=colour),
                                     hovertemplate="%{x:.4g} rad/s: %{y:.2f} dB"), r, k)
    fig.update_xaxes(type="log", title_text="frequency (rad/s)")
    for r in range(1, len(zones) + 1):
        fig.update_yaxes(title_text="magnitude (dB)", row=r, col=1)
    return _layout(fig, "Gang of four at each tension zone", 330 * len(zones) + 120)


def step_plotly(traces: Sequence[StepTrace], window: tuple[float, float]) -> go.Figure:
    """Per tension zone (columns): tension nonlinear and linear with the setpoint, their
    difference, and the input with its limits, on ``window`` (s)."""
    zones = list(dict.fromkeys(t.zone for t in traces))
    names = list(dict.fromkeys(t.controller for t in traces))
    def residuals(z: str) -> str:  # the residual's size in words, as the PNG's legend has it
        worst = ", ".join(f"{t.controller} {t.max_residual:.2g}" for t in traces
                          if t.zone == z and t.linear is not None)
        return f"nonlinear − linear; largest (N): {worst}" if worst else "nonlinear − linear"

    titles = [f"zone {z}: tension" for z in zones] + [residuals(z) for z in zones] + \
        [f"input {next(t.input_name for t in traces if t.zone == z)}" for z in zones]
    fig = make_subplots(rows=3, cols=len(zones), shared_xaxes=True, vertical_spacing=0.07, subplot_titles=titles)
    for a in fig.layout.annotations:
        if a.text.startswith("nonlinear"):
            a.font = dict(size=11)
    t0, t1 = window
    for tr in traces:
        col, colour = zones.index(tr.zone) + 1, _COLOURS[names.index(tr.controller) % len(_COLOURS)]
        keep = (tr.time >= t0) & (tr.time <= t1)
        tt = _f32(tr.time[keep])
        first = col == 1
        fig.add_trace(go.Scatter(x=tt, y=_f32(tr.nonlinear[keep]), name=f"{tr.controller}", legendgroup=tr.controller,
                                 showlegend=first, line=dict(color=colour)), 1, col)
        if tr.linear is not None:
            fig.add_trace(go.Scatter(x=tt, y=_f32(tr.linear[keep]), name=f"{tr.controller} linear model",
                                     legendgroup=tr.controller, showlegend=first,
                                     line=dict(color=colour, dash="dash", width=1)), 1, col)
            fig.add_trace(go.Scatter(x=tt, y=_f32(tr.residual[keep]),
                                     name=f"{tr.controller}: max {tr.max_residual:.2g} N",
                                     legendgroup=tr.controller, showlegend=False, line=dict(color=colour, width=1)),
                          2, col)
        fig.add_trace(go.Scatter(x=tt, y=_f32(tr.input[keep]), name=tr.controller, legendgroup=tr.controller,
                                 showlegend=False, line=dict(color=colour, width=1)), 3, col)
        if tr.limit is not None and abs(tr.limit) < 3 * max(float(np.abs(tr.input[keep]).max()), 1e-12):
            for sgn in (1, -1):
                fig.add_hline(y=sgn * tr.limit, line=dict(color=colour, dash="dot", width=1), row=3, col=col)
    for z in zones:
        col = zones.index(z) + 1
        tr = next(t for t in traces if t.zone == z)
        keep = (tr.time >= t0) & (tr.time <= t1)
        fig.add_trace(go.Scatter(x=_f32(tr.time[keep]), y=_f32(tr.setpoint[keep]), name="setpoint",
                                 legendgroup="setpoint",
                                 showlegend=col == 1, line=dict(color="black", dash="dot", width=1)), 1, col)
        fig.update_xaxes(title_text="time (s)", row=3, col=col)
    fig.update_yaxes(title_text="tension (N)", row=1, col=1)
    fig.update_yaxes(title_text="difference (N)", row=2, col=1)
    fig.update_yaxes(title_text="input (N m per unit gain)", row=3, col=1)
    return _layout(fig, f"Setpoint step, nonlinear plant against linear model ({t0:.2f}–{t1:.2f} s; "
                        "dotted: input limits)", 900)
