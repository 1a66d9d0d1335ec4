"""The paper's key comparison as a sweep: margins of each controller against operating strain,
designed on the Hookean κ̄* and on the Neo-Hookean κ̄, verified on the Neo-Hookean plant.

The line keeps its forces (setpoints, torques, limits); its Young's modulus is rescaled so that
the largest setpoint sits at each strain of the sweep on the Neo-Hookean law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import progress as _progress
from ..analysis.loop_model import PlantModels
from ..analysis.loops import loop_report
from ..design.base import DesignError
from ..design.gains import design_controller
from ..design.settings import ControllerSettings
from ..errors import LineError
from ..line import Line
from ..materials import MaterialKind
from ..verify.scenarios import builtin_scenario
from ..verify.simulate import SimulationLimitError, simulate

__all__ = ["SweepPoint", "strain_sweep", "line_at_strain", "sweep_figure"]

DEFAULT_STRAINS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0)


def line_at_strain(line: Line, strain: float) -> Line:
    """``line`` with E rescaled so that its largest setpoint is at ``strain`` (Neo-Hookean)."""
    t_max = max(s.tension for s in line.spans if s.tension is not None)
    lam = 1.0 + strain
    E = 3.0 * t_max / (line.web.area * (lam - 1.0 / lam**2))
    return line.replace(web=replace(line.web, youngs_modulus=E))


@dataclass(frozen=True)
class SweepPoint:
    """Margins and step metrics of one controller design at one strain, on the Neo-Hookean
    plant (the step: +5 % on every zone's setpoint, on the nonlinear plant; worst zone)."""

    strain: float
    controller: str
    design_material: str
    stable: bool
    gain_margin_db: float
    phase_margin_deg: float
    disk_margin: float
    overshoot_pct: float = math.nan
    settling_time: float = math.nan
    iae: float = math.nan
    error: str | None = None
    step_peak_pct: float = math.nan
    """The smallest over the zones of the step's peak in per cent of the step: below 98 the
    tension never came within the 2 % band of its new setpoint (its overshoot of 0 means "not
    reached", not "no overshoot")."""

    @property
    def reached(self) -> bool:
        """Every zone's tension came within the settling band of its new setpoint (nan peak: no step run)."""
        return not self.step_peak_pct < 98.0


def strain_sweep(line: Line, settings: Sequence[ControllerSettings], strains: Sequence[float] = DEFAULT_STRAINS,
                 progress: bool | Callable[[int, int], None] | None = None,
                 step_duration: float | None = 3.0) -> list[SweepPoint]:
    """For every strain and controller: design on κ̄* (Hookean) and on κ̄ (Neo-Hookean), verify
    each on the Neo-Hookean plant: margins, and (unless ``step_duration`` is None) a setpoint
    step on the nonlinear plant.  ``progress(done, total)`` is called after each point; ``True``:
    a bar on standard error (:mod:`tensionctl.progress`)."""
    if progress is not None and not callable(progress):
        with _progress.bar(None, "strain sweep", enabled=bool(progress), unit="design") as bar:
            return strain_sweep(line, settings, strains, progress=bar.update_to if bar.shown else None,
                                step_duration=step_duration)

    # the sweep designs on both laws itself: settings that differ only in material are one
    unique, seen = [], set()
    for s in settings:
        key = repr(sorted(s.model_dump(exclude={"name", "material"}, mode="json").items()))
        if key not in seen:
            seen.add(key)
            unique.append(s)
    settings = unique
    total = len(strains) * len(settings) * 2
    done = 0
    out = []
    for strain in strains:
        try:
            ln = line_at_strain(line, strain)
        except LineError as exc:  # the modulus this strain needs is outside the plausible range
            for s in settings:
                for law in (MaterialKind.HOOKEAN, MaterialKind.NEO_HOOKEAN):
                    out.append(SweepPoint(strain, s.name, law.value, False, math.nan, math.nan, math.nan,
                                          error=f"no line at this strain: {exc}"))
                    done += 1
                    if progress:
                        progress(done, total)
            continue
        plants = PlantModels()  # every design at this strain is verified on the one Neo-Hookean plant
        for s in settings:
            for law in (MaterialKind.HOOKEAN, MaterialKind.NEO_HOOKEAN):
                try:
                    c = design_controller(s.model_copy(update={"material": law}), ln)
                    neo = MaterialKind.NEO_HOOKEAN
                    rep = loop_report(c, ln, neo, plant=plants.get(ln, neo))
                    step: dict[str, object] = {}
                    if step_duration and rep.stable:
                        try:
                            res = simulate(ln, c, builtin_scenario("setpoint-step", ln, duration=step_duration),
                                           material=MaterialKind.NEO_HOOKEAN)
                        except SimulationLimitError as exc:  # margins stand; the step is not run
                            step = {"error": f"step not run: {exc}"}
                        else:
                            ms = list(res.metrics.values())
                            step = {"overshoot_pct": max(m["overshoot_pct"] for m in ms),
                                    "settling_time": max(m["settling_time"] for m in ms),
                                    "iae": sum(m["iae"] for m in ms),
                                    "step_peak_pct": min(m["step_peak_pct"] for m in ms)}
                    out.append(SweepPoint(strain, s.name, law.value, rep.stable, rep.gain_margin_db,
                                          rep.phase_margin_deg, rep.disk_margin, **step))
                except DesignError as exc:
                    out.append(SweepPoint(strain, s.name, law.value, False, math.nan, math.nan, math.nan, error=str(exc)))
                done += 1
                if progress:
                    progress(done, total)
    return out


def sweep_figure(points: Sequence[SweepPoint], path: str | Path, title: str = "") -> Path:
    """Phase margin, disk margin and step overshoot against strain, per controller and design
    law (PNG)."""
    from ..analysis.plots import new_figure

    fig, grid = new_figure(1, 3, (17, 4.4))
    axes = grid[0]
    names = sorted({p.controller for p in points})
    flagged = False
    for ci, name in enumerate(names):
        for law, style, fill in (("hookean", "--", "none"), ("neo-hookean", "-", None)):
            pts = sorted((p for p in points if p.controller == name and p.design_material == law), key=lambda p: p.strain)
            x = np.array([p.strain for p in pts])
            pm = np.array([p.phase_margin_deg if p.stable else np.nan for p in pts])
            dm = np.array([p.disk_margin if p.stable else np.nan for p in pts])
            label = f"{name}, designed on {'κ̄* (Hookean)' if law == 'hookean' else 'κ̄ (Neo-Hookean)'}"
            ov = np.array([p.overshoot_pct if p.stable else np.nan for p in pts])
            kw = dict(marker="o", color=f"C{ci}", mfc=fill or f"C{ci}", label=label)
            axes[0].semilogx(x, pm, style, **kw)
            axes[1].semilogx(x, dm, style, **kw)
            axes[2].semilogx(x, ov, style, **kw)
            missed = [p for p in pts if p.stable and not p.reached]  # an overshoot that is no clean step
            if missed:
                axes[2].plot([p.strain for p in missed], [p.overshoot_pct for p in missed], "x", color="red", ms=10,
                             mew=2, label="a zone never came within 2 % of its new setpoint" if not flagged else None)
                flagged = True
    axes[0].set_ylabel("smallest loop-at-a-time phase margin (deg)")
    axes[1].set_ylabel("MIMO disk margin (-)")
    axes[2].set_ylabel("overshoot of a +5 % setpoint step, nonlinear plant (%)")
    for ax in axes:
        ax.set_xlabel("operating strain of the largest setpoint (-)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, handlelength=4)  # long enough to tell dashed (Hookean design) from solid
    if flagged:
        axes[2].legend(*[[h for h, lb in zip(*axes[2].get_legend_handles_labels()) if lb.startswith("a zone")],
                         ["a zone never came within 2 % of its new setpoint"]], fontsize=8, loc="upper left")
    fig.suptitle(title or "Margins on the Neo-Hookean plant against strain (missing points: unstable)")
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path
