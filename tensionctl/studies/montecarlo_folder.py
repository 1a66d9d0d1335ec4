"""A finished Monte Carlo sweep's folder read back (``tensionctl sweep -o DIR``): what other
commands take from it, ``tune --sweep DIR`` (the worst points as envelope points) and
``report --sweep DIR`` (a section with the yield, worst points, what matters and the figures).

The folder must hold the sweep of the design file it is used with: its manifest's digest of the
file's bytes is compared with the file's (a sweep of another file, or of the file before an edit,
describes other lines), and its parameters with the file's ``uncertainty`` section.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LineError, LineFileError
from ..verify.envelope import EnvelopePoint
from ..verify.uncertainty import apply_point, parameters, uncertainty_from
from .montecarlo import SweepDesign

__all__ = ["SweepFolder", "read_sweep_folder", "worst_envelope_points", "sweep_section", "SWEEP_FIGURES"]


@dataclass(frozen=True)
class SweepFolder:
    """A sweep's folder: its manifest (``sweep.json``), summary (``summary.json``) and table
    (``samples.parquet``: column -> array, one row per point)."""

    folder: Path
    manifest: dict[str, Any]
    summary: dict[str, Any]
    table: dict[str, np.ndarray]


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise LineFileError(str(path), "", "missing: not a finished sweep's folder (run tensionctl sweep -o DIR to "
                            "the end; an interrupted one resumes with the same command)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise LineFileError(str(path), "", f"not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise LineFileError(str(path), "", "not a sweep's JSON object")
    return data


def read_sweep_folder(folder: str | os.PathLike[str], sd: SweepDesign) -> SweepFolder:
    """The sweep in ``folder``, checked to be of the design file ``sd``.

    Raises
    ------
    LineFileError
        Naming the folder's file and field: a missing or unreadable manifest, summary or table,
        a sweep of another file (or of this one before an edit), parameters that are not the
        file's ``uncertainty`` section's.
    """
    from ._table import read_parquet

    folder = Path(folder)
    manifest = _read_json(folder / "sweep.json")
    summary = _read_json(folder / "summary.json")
    if manifest.get("kind") != "tensionctl Monte Carlo sweep":
        raise LineFileError(str(folder / "sweep.json"), "kind", "not a tensionctl Monte Carlo sweep's manifest")
    if manifest.get("design_sha256") != sd.digest:
        raise LineFileError(str(folder / "sweep.json"), "design_sha256",
                            f"the sweep is of another design file (or of {sd.design.source} before an edit): sweep "
                            f"this file again (tensionctl sweep {sd.design.source} ... -o DIR)")
    table_path = folder / "samples.parquet"
    if not table_path.is_file():
        raise LineFileError(str(table_path), "", "missing: not a finished sweep's folder")
    try:
        table = read_parquet(table_path)
    except (OSError, ValueError) as exc:
        raise LineFileError(str(table_path), "", f"cannot be read ({exc})") from None
    names = [p.get("name") for p in manifest.get("parameters", [])]
    missing = [c for c in ["sample", "status", "meets_requirements", *names] if c not in table]
    if missing:
        raise LineFileError(str(table_path), missing[0], "no such column: not this sweep's table")
    return SweepFolder(folder, manifest, summary, table)


def worst_envelope_points(sweep: SweepFolder, sd: SweepDesign, k: int) -> list[EnvelopePoint]:
    """The sweep's ``k`` worst points that are lines (a point whose line is invalid is skipped) as
    envelope points of the design file's line: worst by status, then those that miss a
    requirement, then the first scenario's total IAE (:func:`~.montecarlo_summary.worst_order`).
    An envelope point's factors are each parameter over its nominal (its label says how far).

    Raises
    ------
    LineFileError
        The file's ``uncertainty`` section no longer gives the sweep's parameters.
    """
    from .montecarlo_summary import worst_order

    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"the number of worst points must be a whole number >= 1 (got {k!r})")
    line, file = sd.design.line, sd.design.source or "design"
    try:
        params = parameters(uncertainty_from(sd.uncertainty, line), line)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    names = [p["name"] for p in sweep.manifest.get("parameters", [])]
    if [p.name for p in params] != names:
        raise LineFileError(str(sweep.folder / "sweep.json"), "parameters",
                            f"the sweep varies {', '.join(names) or 'nothing'}, the file's uncertainty section "
                            f"{', '.join(p.name for p in params) or 'nothing'}: sweep the file again")
    metric = f"{sweep.manifest['scenarios'][0]}.iae_total"
    out: list[EnvelopePoint] = []
    for i in worst_order(sweep.table, metric):
        if len(out) == k:
            break
        if str(sweep.table["status"][i]) == "invalid":
            continue
        values = np.array([float(sweep.table[n][i]) for n in names])
        ln, _ = apply_point(line, params, values)
        factors = {p.name: float(v) / p.nominal for p, v in zip(params, values)
                   if p.name != "load_cell_noise" and p.nominal != 0}
        out.append(EnvelopePoint(ln, (ln.unwind.radius, ln.rewind.radius), ln.speed / line.speed, factors))
    return out


SWEEP_FIGURES = (("yield", "Monte Carlo sweep: yield"), ("ecdf", "Monte Carlo sweep: metrics' ECDFs"),
                 ("influence", "Monte Carlo sweep: metric against the most influential parameter"))
"""The sweep's figures (``DIR/<name>.png``) and their titles, as the report copies them
(``montecarlo-<name>.png``)."""


def _num(x: Any, digits: int = 4) -> str:
    from ..verify.metrics import words

    return words(float(x), digits=digits) if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)


def sweep_section(sweep: SweepFolder, out: Path) -> list[str]:
    """The report's section on the sweep (markdown lines): what was swept, the yield with its 95 %
    interval and the outcomes, the worst points with their parameters, the parameters that matter
    most (Spearman rank correlation with the first metric and the others), and the sweep's figures,
    copied into ``out`` as ``montecarlo-<name>.png``."""
    import shutil

    s, m = sweep.summary, sweep.manifest
    params = [p["name"] for p in m.get("parameters", [])]
    rho = s.get("spearman", {})
    metrics = list(rho) or [f"{m['scenarios'][0]}.iae_total"]
    lo, hi = s.get("yield_95ci", [math.nan, math.nan])
    md = [f"## Monte Carlo sweep: {m['controller']} on {s.get('samples', '?')} points", "",
          f"Folder `{sweep.folder}`: {m['method']} sample, seed {m['seed']}, scenarios "
          f"{', '.join(m['scenarios'])}, parameters {', '.join(params)}.", "",
          f"**Yield {100 * s['yield']:.1f} %** of the points meet the design file's requirements "
          f"({s['meets_requirements']} of {s['samples']}; 95 % interval {100 * lo:.1f}-{100 * hi:.1f} %); outcomes: "
          + ", ".join(f"{k} {v}" for k, v in s.get("status", {}).items()) + ".", ""]
    if s.get("failures"):
        md += ["Why points fail (first failed criterion): "
               + ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items(), key=lambda kv: -kv[1])) + ".", ""]
    first = metrics[0]
    md += [f"### Worst points (by status, then those that miss a requirement, then {first})", "",
           "| sample | status | " + first + " | failure | " + " | ".join(params) + " |",
           "| ---: | --- | ---: | --- |" + " ---: |" * len(params)]
    for w in s.get("worst", []):
        md.append(f"| {w['sample']} | {w['status']} | {_num(w.get(first, math.nan))} | {w.get('failure') or '-'} | "
                  + " | ".join(_num(w["parameters"].get(p, math.nan)) for p in params) + " |")
    if rho:
        md += ["", "### What matters: Spearman rank correlation of each metric with each parameter", "",
               "| parameter | " + " | ".join(metrics) + " |", "| --- |" + " ---: |" * len(metrics)]
        ranked = sorted(params, key=lambda p: -abs(np.nan_to_num(float(rho[first].get(p, math.nan)))))
        for p in ranked:
            md.append(f"| {p} | " + " | ".join(_num(rho[k].get(p, math.nan), 3) for k in metrics) + " |")
        md += ["", "Most influential: " + ", ".join(s.get("most_influential", ranked[:3])) + "."]
    md.append("")
    for name, title in SWEEP_FIGURES:
        src = sweep.folder / f"{name}.png"
        if src.is_file():
            shutil.copyfile(src, out / f"montecarlo-{name}.png")
            md += [f"![{title}](montecarlo-{name}.png)", ""]
    return md
