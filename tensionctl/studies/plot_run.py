"""Read a run that ``tensionctl simulate -o DIR`` (or the report's ``runs/``) wrote, and plot it.

A run is two files side by side (:meth:`~tensionctl.verify.SimulationResult.save`):
``<stem>.csv``, a ``time`` column and one column per signal headed by its name (``t_s1``,
``v_lead``, ``u_lead``, ``R_unwind``, ``r_t_s1``, ``r_v``, ``e_s1``), and ``<stem>.json``, its
metadata: line, controller, scenario, plant, metrics, and since issue 18 ``units`` (the unit of
every column), ``inputs`` (per motor input its roller, ``torque_gain`` in N m per unit of input
and ``limit``, the largest ``|u|``) and, when the design file has them, ``requirements`` (the
step's overshoot and settling time).  Runs written before that have none of the three: their
units come from the signal names (:mod:`tensionctl.signals`), their inputs are plotted in units
of input without limits.

:func:`load_run` reads a run into a :class:`RunData` (bad files: :class:`~tensionctl.LineFileError`
naming the file and the row or field), :func:`run_data` makes one from a result in memory, and
:func:`run_figure` draws it: tensions with their setpoints and the settling band and overshoot
limit of the last setpoint change, surface speeds with the line-speed reference, roller torques
with their limits, and roll radii, on one shared time axis.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import signals as sig
from ..errors import LineFileError
from ..verify.result import SimulationResult, column_units

__all__ = ["RunData", "StepChange", "load_run", "run_data", "run_figure", "draw_run", "last_change",
           "SETTLING_BAND_PCT"]

SETTLING_BAND_PCT = 2.0
"""The settling band the run's metrics use: per cent of the step size around the new setpoint."""


@dataclass(frozen=True)
class RunData:
    """One run's signals and metadata.

    Attributes
    ----------
    source : str
        The CSV file it was read from ("" for a run made in memory).
    time : ndarray (n,)
        Sample instants, s.
    signals : dict name -> ndarray (n,)
        Every column but ``time``, by its signal name.
    units : dict name -> str
        Unit of every column (``time`` included).
    meta : dict
        The JSON metadata as written (``line``, ``controller``, ``scenario``, ``inputs``, ...).
    """

    source: str
    time: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str]
    meta: dict[str, Any] = field(default_factory=dict)

    def of_kind(self, kind: sig.SignalKind) -> list[str]:
        """The columns of signal kind ``kind``, in file order (``e_<span>`` has no kind)."""
        out = []
        for name in self.signals:
            try:
                if sig.signal(name).kind is kind:
                    out.append(name)
            except ValueError:
                continue
        return out

    def window(self, start: float | None = None, end: float | None = None) -> "RunData":
        """The samples with ``start <= time <= end`` (s; None: the run's own end).

        Raises
        ------
        ValueError
            When fewer than two samples fall in the window (the message gives the run's span).
        """
        t = self.time
        keep = np.ones(t.shape, bool)
        if start is not None:
            keep &= t >= start
        if end is not None:
            keep &= t <= end
        if keep.sum() < 2:
            raise ValueError(f"the window {start if start is not None else t[0]:g}-{end if end is not None else t[-1]:g}"
                             f" s holds {int(keep.sum())} sample(s) of the run ({t[0]:g}-{t[-1]:g} s); it needs two")
        return RunData(self.source, t[keep], {k: v[keep] for k, v in self.signals.items()}, self.units, self.meta)

    @property
    def title(self) -> str:
        """``line / controller / scenario on the <law> plant (status)`` from the metadata."""
        m = self.meta
        parts = [str(m[k]) for k in ("line", "controller", "scenario") if m.get(k) is not None]
        text = " / ".join(parts) or Path(self.source).stem
        if m.get("plant_material"):
            text += f" on the {m['plant_material']} plant"
        if m.get("status") and m["status"] != "ok":
            text += f" (status: {m['status']})"
        return text


def _run_files(path: Path) -> tuple[Path, Path]:
    """The CSV and JSON of the run at ``path``: a folder holding one run (``run.csv``, or a single
    ``<stem>.csv`` with its ``<stem>.json``), or either file of a run."""
    given = str(path)
    if not path.exists():
        raise LineFileError(given, "", "no such file or folder")
    if path.is_file():
        if path.suffix not in (".csv", ".json"):
            raise LineFileError(given, "", "not a run: give the folder `tensionctl simulate -o DIR` wrote, or its "
                                "<name>.csv or <name>.json")
        csv_path, json_path = path.with_suffix(".csv"), path.with_suffix(".json")
    else:
        if (path / "run.csv").exists():
            csv_path, json_path = path / "run.csv", path / "run.json"
        else:
            stems = sorted(p.stem for p in path.glob("*.csv") if p.with_suffix(".json").exists())
            if not stems:
                raise LineFileError(given, "", "not a run folder: it holds no run.csv and run.json (write one with "
                                    "`tensionctl simulate FILE --controller NAME -o DIR`)")
            if len(stems) > 1:
                shown = ", ".join(f"{s}.csv" for s in stems[:6]) + (", ..." if len(stems) > 6 else "")
                raise LineFileError(given, "", f"holds {len(stems)} runs ({shown}): give one of their files")
            csv_path, json_path = path / f"{stems[0]}.csv", path / f"{stems[0]}.json"
    for p in (csv_path, json_path):
        if not p.is_file():
            raise LineFileError(str(p), "", f"missing: a run is {csv_path.name} and {json_path.name} side by side")
    return csv_path, json_path


def _read_csv(csv_path: Path) -> tuple[list[str], np.ndarray]:
    where = str(csv_path)
    try:
        with csv_path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise LineFileError(where, "", "not a text CSV file") from None
    if not rows or not rows[0]:
        raise LineFileError(where, "", "empty: a run's CSV starts with a header row time,<signal>,...")
    header = [h.strip() for h in rows[0]]
    if header[0] != "time":
        raise LineFileError(where, "row 1", f"the first column must be 'time' (got {header[0][:40]!r})")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise LineFileError(where, "row 1", f"column {dup!r} appears twice")
    for name in header[1:]:
        if name.startswith("e_") and len(name) > 2:
            continue
        try:
            sig.signal(name)
        except ValueError:
            raise LineFileError(where, "row 1", f"column {name[:40]!r} is not a signal name (t_<span>, v_<roller>, "
                                "u_<roller>, R_<roll>, r_t_<span>, r_v, e_<span>)") from None
    data = np.empty((len(rows) - 1, len(header)))
    for k, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise LineFileError(where, f"row {k + 2}", f"{len(row)} values where the header has {len(header)} columns")
        try:
            data[k] = [float(v) for v in row]
        except ValueError:
            bad = next(v for v in row if not _is_float(v))
            raise LineFileError(where, f"row {k + 2}", f"{bad[:40]!r} is not a number") from None
    if len(data) < 2:
        raise LineFileError(where, "", f"{len(data)} sample(s): a run to plot needs two at least")
    t = data[:, 0]
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise LineFileError(where, "time", "the time column must be finite and increasing")
    return header, data


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


def load_run(path: str | Path) -> RunData:
    """Read the run at ``path`` (see :func:`_run_files` for what ``path`` may be).

    Raises
    ------
    LineFileError
        ``path`` is missing or holds no run; the CSV is malformed (the row and what is wrong);
        the JSON is not a JSON object.
    """
    csv_path, json_path = _run_files(Path(path))
    header, data = _read_csv(csv_path)
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LineFileError(str(json_path), "", f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise LineFileError(str(json_path), "", "a run's metadata is a JSON object")
    units = column_units(header)  # a run written before issue 18 has no units: from the names
    given = meta.get("units")
    if isinstance(given, dict):
        units.update({k: str(v) for k, v in given.items() if k in units})
    return RunData(str(csv_path), data[:, 0].copy(), {h: data[:, j].copy() for j, h in enumerate(header) if j},
                   units, meta)


def run_data(res: SimulationResult) -> RunData:
    """The :class:`RunData` of a result in memory: what :func:`load_run` reads back after
    ``res.save`` (the same signals, units and metadata)."""
    names = list(res.signals)
    meta = {"status": res.status, "metrics": res.metrics, "counters": res.counters, **res.meta}
    return RunData("", np.asarray(res.time, float), {n: np.asarray(res.signals[n], float) for n in names},
                   column_units(["time", *names]), meta)


@dataclass(frozen=True)
class StepChange:
    """The last change of a setpoint: it starts at ``time`` (s) from ``before`` to ``after`` (N)."""

    time: float
    before: float
    after: float

    @property
    def size(self) -> float:
        return self.after - self.before


def last_change(t: np.ndarray, r: np.ndarray) -> StepChange | None:
    """The last change of the reference ``r`` (a step, or a ramp: a run of consecutive changed
    samples, taken from its first), or None when it never changes."""
    jumps = np.nonzero(np.abs(np.diff(r)) > 1e-9 * np.maximum(np.abs(r[:-1]), 1e-300))[0]
    if not jumps.size:
        return None
    start = int(jumps[-1])
    while start - 1 >= 0 and start - 1 in set(jumps.tolist()):
        start -= 1
    return StepChange(float(t[start + 1]), float(r[start]), float(r[-1]))


def _requirements(meta: dict[str, Any]) -> tuple[float | None, float | None]:
    req = meta.get("requirements")
    if not isinstance(req, dict):
        return None, None
    os_, st = req.get("overshoot_pct"), req.get("settling_time")
    ok = lambda v: v if isinstance(v, (int, float)) and math.isfinite(v) else None  # noqa: E731
    return ok(os_), ok(st)


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)


def run_figure(run: RunData, path: str | Path, dpi: int = 110, start: float | None = None,
               end: float | None = None) -> Path:
    """Draw ``run`` (:func:`draw_run`) into the figure file ``path`` (format from its extension)
    and return ``path``."""
    path = Path(path)
    draw_run(run, start, end).savefig(path, dpi=dpi)
    return path


def draw_run(run: RunData, start: float | None = None, end: float | None = None):
    """The figure of ``run`` (a matplotlib ``Figure``, no pyplot), from ``start`` to ``end`` (s;
    default the whole run: :meth:`RunData.window`).  The setpoint changes are found on the whole
    run, so a window that starts after a step still shows its band.

    Panels on one time axis: span tensions (N) with their setpoints, the ±2 % settling band
    and the overshoot limit (from the run's requirements) after each zone's last setpoint
    change and the time it must settle by; surface speeds (m/s) with the line-speed reference;
    roller torques (N m: ``torque_gain`` × input, with ``±limit``) or, for a run without
    ``inputs`` metadata, the inputs in units of input; roll radii (mm), when the line has rolls.
    """
    from matplotlib.figure import Figure

    changes = {name: last_change(run.time, run.signals[name]) for name in run.of_kind(sig.SignalKind.TENSION_REFERENCE)}
    title = run.title
    if start is not None or end is not None:
        run = run.window(start, end)
        title += f", {run.time[0]:g}-{run.time[-1]:g} s"
    t = run.time
    tensions = run.of_kind(sig.SignalKind.TENSION)
    speeds = run.of_kind(sig.SignalKind.SPEED)
    inputs = run.of_kind(sig.SignalKind.INPUT)
    radii = run.of_kind(sig.SignalKind.RADIUS)
    panels = [p for p, cols in (("tension", tensions), ("speed", speeds), ("torque", inputs), ("radius", radii)) if cols]
    if not panels:
        raise LineFileError(run.source or "run", "", "the run has no tension, speed, input or radius column to plot")
    heights = {"tension": 3.0, "speed": 2.0, "torque": 2.2, "radius": 1.5}
    fig = Figure(figsize=(10.5, 1.2 + sum(heights[p] for p in panels)), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False,
                        gridspec_kw={"height_ratios": [heights[p] for p in panels]})[:, 0]
    ax_of = dict(zip(panels, axes))
    overshoot, settle = _requirements(run.meta)
    # one colour per roller in the speed, torque and radius panels (by its place along the line)
    rollers = [sig.signal(n).element for n in speeds]
    for n in (*inputs, *radii):
        if sig.signal(n).element not in rollers:
            rollers.append(sig.signal(n).element)
    roller_colour = {r: f"C{k % 10}" for k, r in enumerate(rollers)}

    if "tension" in ax_of:
        ax = ax_of["tension"]
        for k, name in enumerate(tensions):
            span = sig.signal(name).element
            colour = f"C{k % 10}"
            ref = sig.tension_reference(span)
            tracked = ref in run.signals
            ax.plot(t, run.signals[name], color=colour, lw=1.4 if tracked else 0.9, alpha=1.0 if tracked else 0.7,
                    label=f"{name} ({'tracked' if tracked else 'not tracked'})")
            if not tracked:
                continue
            r = run.signals[ref]
            ax.plot(t, r, color=colour, lw=1.0, ls="--", label=f"{ref} setpoint")
            change = changes.get(ref)
            if change is None or change.size == 0 or change.time > t[-1]:
                continue
            after = t >= change.time
            band = abs(change.size) * SETTLING_BAND_PCT / 100
            ax.fill_between(t[after], r[after] - band, r[after] + band, color=colour, alpha=0.15, lw=0,
                            label=f"{span}: ±{SETTLING_BAND_PCT:g} % of the step ({band:.3g} N)")
            if overshoot is not None:
                limit = change.before + change.size * (1 + overshoot / 100)
                ax.hlines(limit, max(change.time, t[0]), t[-1], colors=colour, linestyles=":", lw=1.0,
                          label=f"{span}: overshoot limit {overshoot:g} %")
            if settle is not None and t[0] <= change.time + settle < t[-1]:
                ax.axvline(change.time + settle, color=colour, ls="-.", lw=0.8,
                           label=f"{span}: settle by {change.time + settle:.3g} s")
        ax.set_ylabel(f"tension ({run.units.get(tensions[0], 'N')})")
        ax.set_title("span tensions (load cells) and setpoints", fontsize=9, loc="left")

    if "speed" in ax_of:
        ax = ax_of["speed"]
        for name in speeds:
            ax.plot(t, run.signals[name], color=roller_colour[sig.signal(name).element], lw=1.1, label=name)
        if sig.SPEED_REFERENCE in run.signals:
            ax.plot(t, run.signals[sig.SPEED_REFERENCE], color="k", lw=1.0, ls="--", label="r_v line speed")
        ax.set_ylabel(f"surface speed ({run.units.get(speeds[0], 'm/s')})")
        ax.set_title("roller surface speeds", fontsize=9, loc="left")

    if "torque" in ax_of:
        ax = ax_of["torque"]
        info = run.meta.get("inputs") if isinstance(run.meta.get("inputs"), dict) else {}
        as_torque = all(isinstance(info.get(n), dict) and "torque_gain" in info[n] for n in inputs)
        gains = {n: float(info[n]["torque_gain"]) if as_torque else 1.0 for n in inputs}
        # the axis spans 3x the peak torque: a limit beyond it is named in the legend, not drawn
        peak = max((float(np.nanmax(np.abs(gains[n] * run.signals[n]))) for n in inputs), default=0.0)
        top = 3 * peak if peak > 0 else math.inf
        for name in inputs:
            colour = roller_colour[sig.signal(name).element]
            gain = gains[name]
            roller = sig.signal(name).element
            ax.plot(t, gain * run.signals[name], color=colour, lw=1.1, label=f"{roller}" if as_torque else name)
            lim = info.get(name, {}).get("limit") if isinstance(info.get(name), dict) else None
            if isinstance(lim, (int, float)) and math.isfinite(lim):
                if gain * lim <= top:
                    for sgn in (1, -1):
                        ax.axhline(sgn * gain * lim, color=colour, ls=":", lw=1.0,
                                   label=f"{roller} limit ±{gain * lim:.3g}" if sgn > 0 else None)
                else:
                    ax.plot([], [], color=colour, ls=":", lw=1.0,
                            label=f"{roller} limit ±{gain * lim:.3g} (off the axis: {gain * lim / peak:.1f}x the peak)")
        if as_torque:
            ax.set_ylabel("roller torque (N m)")
            ax.set_title("motor torques (torque_gain × input) and their limits (dotted)", fontsize=9, loc="left")
        else:
            ax.set_ylabel("motor input (1)")
            ax.set_title("motor inputs (the run's metadata has no torque gains or limits)", fontsize=9, loc="left")
        if peak > 0:  # keep the traces readable when the limits are far away
            lo, hi = ax.get_ylim()
            ax.set_ylim(max(lo, -top), min(hi, top))

    if "radius" in ax_of:
        ax = ax_of["radius"]
        for name in radii:
            R = 1e3 * run.signals[name]
            ax.plot(t, R, color=roller_colour[sig.signal(name).element], lw=1.1,
                    label=f"{name}: {R[0]:.4g} -> {R[-1]:.4g} mm")
        ax.set_ylabel("roll radius (mm)")
        ax.set_title("roll radii", fontsize=9, loc="left")
        ax.ticklabel_format(axis="y", useOffset=False)

    for ax in axes:
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel(f"time ({run.units.get('time', 's')})")
    axes[-1].set_xlim(t[0], t[-1])
    fig.suptitle(title, fontsize=11)
    return fig
