"""What a Monte Carlo sweep (:mod:`.montecarlo`) concludes: the table written whole, the yield
against the design file's requirements, the worst points, the parameters that matter most
(Spearman rank correlation), and three figures.

A point *meets the requirements* when every scenario ran to its end with no slack span and
no divergence, each zone's overshoot and settling time of the scenario's last setpoint change
are within ``requirements.step`` (where the file has one and the scenario has a setpoint
change), and, with margins, the loop is stable with the gain, phase and disk margins of
``requirements`` (the controller's overrides applied).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .. import _json
from .. import progress as _progress
from ..verify.requirements import Requirements
from ._table import write_csv, write_parquet

__all__ = ["judge", "spearman_table", "worst_order", "write_summary", "wilson_interval", "WORST"]

WORST = 5
"""Worst points listed in the summary."""


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a share ``k / n`` (0..1)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def judge(table: dict[str, np.ndarray], scenarios: list[str], zones: list[str], req: Requirements,
          margins: bool) -> tuple[np.ndarray, list[str]]:
    """Whether each point meets ``req`` (see the module's docstring) and, where not, why (the
    first failed criterion; "" where it meets them)."""
    n = len(table["sample"])
    why = [""] * n
    for k in range(n):
        status = str(table["status"][k])
        if status != "ok":
            why[k] = status
            continue
        if req.step is not None:
            for s in scenarios:
                for z in zones:
                    over = table.get(f"{s}.{z}.overshoot_pct")
                    settle = table.get(f"{s}.{z}.settling_time")
                    if req.step.overshoot_pct is not None and over is not None and math.isfinite(over[k]) \
                            and over[k] > req.step.overshoot_pct:
                        why[k] = why[k] or f"{s}: {z} overshoot {over[k]:.3g} % > {req.step.overshoot_pct:g} %"
                    if req.step.settling_time is not None and settle is not None and not math.isnan(settle[k]) \
                            and settle[k] > req.step.settling_time:
                        why[k] = why[k] or (f"{s}: {z} not settled" if math.isinf(settle[k]) else
                                            f"{s}: {z} settling {settle[k]:.3g} s > {req.step.settling_time:g} s")
        if margins and not why[k]:
            if not table["margins.stable"][k] == 1.0:
                why[k] = "unstable (linear)"
            elif table["margins.gain_margin_db"][k] < req.gain_margin_db:
                why[k] = f"gain margin {table['margins.gain_margin_db'][k]:.3g} dB < {req.gain_margin_db:g} dB"
            elif table["margins.phase_margin_deg"][k] < req.phase_margin_deg:
                why[k] = f"phase margin {table['margins.phase_margin_deg'][k]:.3g} deg < {req.phase_margin_deg:g} deg"
            elif table["margins.disk_margin"][k] < req.disk_margin:
                why[k] = f"disk margin {table['margins.disk_margin'][k]:.3g} < {req.disk_margin:g}"
    return np.array([w == "" for w in why]), why


def spearman_table(table: dict[str, np.ndarray], params: list[str], metrics: list[str]) -> dict[str, dict[str, float]]:
    """Spearman's rank correlation of each metric with each parameter over the points where the
    metric is finite (nan where fewer than 3 such points or a constant column)."""
    from scipy.stats import spearmanr

    out: dict[str, dict[str, float]] = {}
    for m in metrics:
        y = np.asarray(table[m], float)
        ok = np.isfinite(y)
        row = {}
        for p in params:
            x = np.asarray(table[p], float)[ok]
            if ok.sum() < 3 or np.ptp(x) == 0 or np.ptp(y[ok]) == 0:
                row[p] = math.nan
            else:
                row[p] = float(spearmanr(x, y[ok]).statistic)
        out[m] = row
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "-" if math.isnan(v) else ("inf" if math.isinf(v) else f"{v:.4g}")
    return str(v)


def worst_order(table: dict[str, np.ndarray], metric: str) -> list[int]:
    """The rows of a sweep's table (with its ``meets_requirements`` column), worst first: by
    status (invalid, diverged, slack, ok), then those that miss a requirement, then the largest
    ``metric`` (nan counted as the largest)."""
    rank = {"invalid": 3, "diverged": 2, "slack": 1}
    status = np.array([-rank.get(str(s), 0) for s in table["status"]])
    meets = np.asarray(table["meets_requirements"], bool)
    value = -np.nan_to_num(np.asarray(table[metric], float), nan=np.inf)
    return np.lexsort((value, meets, status)).tolist()  # stable: ties keep the rows' order


def write_summary(result, setup, manifest: dict[str, Any], req: Requirements, progress: bool = False) -> dict[str, Any]:
    """Write ``samples.parquet``, ``samples.csv``, ``summary.json``, ``summary.md`` and the
    figures into the sweep's folder; returns the summary."""
    folder: Path = result.folder
    table = dict(result.table)
    scenarios = [s.name for s in setup.scenarios]
    zones = list(setup.zones)
    params = [p.name for p in setup.params]
    meets, why = judge(table, scenarios, zones, req, setup.margins)
    table["meets_requirements"] = meets
    table["failure"] = np.array(why, dtype=object)
    _progress.note("writing the sweep's table, summary and figures", enabled=progress)
    write_parquet(folder / "samples.parquet", table)
    write_csv(folder / "samples.csv", table)
    n = len(meets)
    k = int(meets.sum())
    lo, hi = wilson_interval(k, n)
    counts = {s: int(np.sum(table["status"] == s)) for s in ("ok", "slack", "diverged", "invalid")}
    metrics = [f"{s}.iae_total" for s in scenarios]
    if setup.margins:
        metrics += ["margins.gain_margin_db", "margins.phase_margin_deg", "margins.disk_margin"]
    rho = spearman_table(table, params, metrics) if params else {}
    first = metrics[0]
    order = worst_order(table, first)
    worst = [{"sample": int(table["sample"][i]), "status": str(table["status"][i]), first: float(table[first][i]),
              "failure": why[i], "parameters": {p: float(table[p][i]) for p in params}} for i in order[:WORST]]
    ranked = sorted(params, key=lambda p: -abs(np.nan_to_num(rho.get(first, {}).get(p, math.nan))))
    summary = {
        "samples": n, "meets_requirements": k, "yield": k / n if n else math.nan, "yield_95ci": [lo, hi],
        "status": counts, "failures": _failure_counts(why),
        "requirements": {"step": req.step.model_dump() if req.step else None,
                         **({"gain_margin_db": req.gain_margin_db, "phase_margin_deg": req.phase_margin_deg,
                             "disk_margin": req.disk_margin} if setup.margins else {})},
        "worst": worst, "spearman": rho, "most_influential": ranked[:3],
        "metrics": {m: _quantiles(table[m]) for m in metrics},
        "wall_time_s": result.wall_time, "workers": result.workers, "chunks_run": result.chunks_run,
        "chunks_reused": result.chunks_reused, "sweep": manifest,
    }
    (folder / "summary.json").write_text(_json.dumps(summary, indent=1) + "\n")
    (folder / "summary.md").write_text(_markdown(summary, params, metrics))
    from .montecarlo_figures import write_figures

    write_figures(folder, table, summary, scenarios, zones, params, metrics, req)
    return summary


_KINDS = ("slack", "diverged", "invalid", "overshoot", "not settled", "settling", "unstable", "gain margin",
          "phase margin", "disk margin")


def _failure_counts(why: list[str]) -> dict[str, int]:
    """How many points fail by each kind of criterion."""
    out: dict[str, int] = {}
    for w in why:
        if w:
            key = next((kind for kind in _KINDS if kind in w), w)
            out[key] = out.get(key, 0) + 1
    return out


def _quantiles(col: np.ndarray) -> dict[str, float]:
    x = np.asarray(col, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"finite": 0}
    q = np.quantile(x, [0.0, 0.05, 0.5, 0.95, 1.0])
    return {"finite": int(x.size), "min": float(q[0]), "p05": float(q[1]), "median": float(q[2]), "p95": float(q[3]),
            "max": float(q[4])}


def _judged(req: dict[str, Any]) -> str:
    """What a point was held to, in words."""
    parts = ["every scenario ran to its end without a slack span or divergence"]
    step = req.get("step")
    if step:
        if step.get("overshoot_pct") is not None:
            parts.append(f"overshoot <= {step['overshoot_pct']:g} %")
        if step.get("settling_time") is not None:
            parts.append(f"settling <= {step['settling_time']:g} s (of each scenario's last setpoint change)")
    if "gain_margin_db" in req:
        parts.append(f"stable with GM >= {req['gain_margin_db']:g} dB, PM >= {req['phase_margin_deg']:g} deg, "
                     f"disk margin >= {req['disk_margin']:g}")
    else:
        parts.append("no margins (run with --margins to hold the points to the margin requirements)")
    return "; ".join(parts) + "."


def _markdown(s: dict[str, Any], params: list[str], metrics: list[str]) -> str:
    sw = s["sweep"]
    lines = [f"# Monte Carlo sweep: {sw['controller']} on {Path(str(sw['design'])).name}", "",
             f"{s['samples']} points ({sw['method']}, seed {sw['seed']}), scenarios {', '.join(sw['scenarios'])}; "
             f"{s['wall_time_s']:.1f} s on {s['workers'] or 'no'} Dask workers "
             f"({s['chunks_run']} chunks run, {s['chunks_reused']} reused).", "",
             f"**Yield: {100 * s['yield']:.1f} %** meet the requirements ({s['meets_requirements']} of {s['samples']}; "
             f"95 % interval {100 * s['yield_95ci'][0]:.1f}-{100 * s['yield_95ci'][1]:.1f} %).", "",
             "Judged: " + _judged(s["requirements"]), "",
             "| outcome | points |", "| --- | ---: |"]
    lines += [f"| {k} | {v} |" for k, v in s["status"].items()]
    if s["failures"]:
        lines += ["", "Why points fail (first failed criterion): " +
                  ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items(), key=lambda kv: -kv[1])) + "."]
    lines += ["", "## Metrics", "", "| metric | min | 5 % | median | 95 % | max |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for m, q in s["metrics"].items():
        lines.append(f"| {m} | " + " | ".join(_fmt(q.get(k, math.nan)) for k in ("min", "p05", "median", "p95", "max"))
                     + " |")
    if params:
        lines += ["", "## What matters (Spearman rank correlation)", "",
                  "| parameter | " + " | ".join(metrics) + " |", "| --- |" + " ---: |" * len(metrics)]
        for p in sorted(params, key=lambda p: -abs(np.nan_to_num(s["spearman"][metrics[0]].get(p, math.nan)))):
            lines.append(f"| {p} | " + " | ".join(_fmt(s["spearman"][m][p]) for m in metrics) + " |")
    lines += ["", f"## Worst {len(s['worst'])} points (by status, then those that miss a requirement, then "
              f"{metrics[0]})", "",
              "| sample | status | " + metrics[0] + " | failure | " + " | ".join(params) + " |",
              "| ---: | --- | ---: | --- |" + " ---: |" * len(params)]
    for w in s["worst"]:
        lines.append(f"| {w['sample']} | {w['status']} | {_fmt(w[metrics[0]])} | {w['failure'] or '-'} | "
                     + " | ".join(_fmt(w["parameters"][p]) for p in params) + " |")
    lines += ["", "Figures: yield.png, ecdf.png, influence.png. Table: samples.parquet, samples.csv.", ""]
    return "\n".join(lines)
