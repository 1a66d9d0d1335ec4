"""The Monte Carlo sweep's figures (matplotlib, Agg): the yield, the ECDFs of the metrics with
the requirements' limits, and the first metric against the most influential parameter."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..verify.requirements import Requirements

__all__ = ["write_figures"]

_COLOURS = {"meets": "#2a9d8f", "fails": "#e9c46a", "slack": "#f4a261", "diverged": "#e76f51", "invalid": "#8d99ae"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _yield(folder: Path, table: dict[str, np.ndarray], summary: dict[str, Any]) -> None:
    plt = _plt()
    meets = np.asarray(table["meets_requirements"], bool)
    status = np.asarray(table["status"]).astype(str)
    counts = {"meets": int(meets.sum()), "fails": int(np.sum(~meets & (status == "ok"))),
              "slack": int(np.sum(status == "slack")), "diverged": int(np.sum(status == "diverged")),
              "invalid": int(np.sum(status == "invalid"))}
    labels = {"meets": "meets the requirements", "fails": "ran, misses a requirement", "slack": "a span went slack",
              "diverged": "diverged", "invalid": "not a valid line"}
    fig, ax = plt.subplots(figsize=(7.5, 3.2), layout="constrained")
    names = list(counts)
    ax.barh([labels[k] for k in names], [counts[k] for k in names], color=[_COLOURS[k] for k in names])
    n = max(1, summary["samples"])
    for y, k in enumerate(names):
        ax.text(counts[k] + 0.01 * n, y, f"{counts[k]} ({100 * counts[k] / n:.1f} %)", va="center", fontsize=9)
    ax.set_xlim(0, 1.25 * max(counts.values()) + 1)
    ax.invert_yaxis()
    ax.set_xlabel("points of the sample")
    lo, hi = summary["yield_95ci"]
    ax.set_title(f"Yield {100 * summary['yield']:.1f} % (95 % interval {100 * lo:.1f}-{100 * hi:.1f} %), "
                 f"{summary['samples']} points", fontsize=10)
    fig.savefig(folder / "yield.png", dpi=110)
    plt.close(fig)


def _worst_zone(table: dict[str, np.ndarray], scenario: str, zones: list[str], metric: str) -> np.ndarray:
    cols = [np.asarray(table[f"{scenario}.{z}.{metric}"], float) for z in zones if f"{scenario}.{z}.{metric}" in table]
    if not cols:
        return np.full(len(table["sample"]), math.nan)
    with np.errstate(all="ignore"):
        return np.nanmax(np.vstack(cols), axis=0) if np.any(np.isfinite(np.vstack(cols))) else cols[0]


def _ecdf(ax, x: np.ndarray, label: str, limit: float | None, unit: str, limit_label: str) -> None:
    x = np.asarray(x, float)
    finite = np.sort(x[np.isfinite(x)])
    n = len(x)
    if finite.size:
        ax.step(finite, np.arange(1, finite.size + 1) / n, where="post", color="#264653")
        if finite.size < n:
            ax.text(0.02, 0.95, f"{n - finite.size} of {n} points without a value (diverged, not settled, none)",
                    transform=ax.transAxes, fontsize=7, va="top")
    else:
        ax.text(0.5, 0.5, "no values: nothing to measure in this scenario\n(e.g. no setpoint change for an overshoot)",
                transform=ax.transAxes, ha="center", fontsize=7)
        limit = None
    if limit is not None:
        ax.axvline(limit, color="#e76f51", ls="--", lw=1)
        ax.text(limit, 0.04, f" {limit_label} {limit:g}", color="#e76f51", fontsize=7, rotation=90, va="bottom")
    short = label.split(": ", 1)[-1].replace(", worst zone", "").replace(", sum over zones", "")
    ax.set_xlabel(f"{short} ({unit})" if unit else short, fontsize=8)
    ax.set_ylabel("share of points at or below", fontsize=8)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)


def _ecdfs(folder: Path, table: dict[str, np.ndarray], scenarios: list[str], zones: list[str], metrics: list[str],
           req: Requirements) -> None:
    plt = _plt()
    panels: list[tuple[np.ndarray, str, float | None, str, str]] = []
    for s in scenarios:
        panels.append((table[f"{s}.iae_total"], f"{s}: IAE, sum over zones", None, "N s", ""))
        panels.append((_worst_zone(table, s, zones, "peak_deviation_pct"), f"{s}: peak deviation, worst zone", None,
                       "%", ""))
        panels.append((_worst_zone(table, s, zones, "overshoot_pct"), f"{s}: overshoot, worst zone",
                       req.step.overshoot_pct if req.step else None, "%", "limit"))
    for m, label, lim, unit in (("margins.gain_margin_db", "gain margin", req.gain_margin_db, "dB"),
                                ("margins.phase_margin_deg", "phase margin", req.phase_margin_deg, "deg"),
                                ("margins.disk_margin", "disk margin", req.disk_margin, "")):
        if m in metrics:
            panels.append((table[m], label, lim, unit, "required"))
    cols = 3
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 3.0 * rows), layout="constrained", squeeze=False)
    for ax, (x, label, lim, unit, ll) in zip(axes.flat, panels):
        _ecdf(ax, x, label, lim, unit, ll)
        ax.set_title(label, fontsize=9)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle("Empirical CDFs of the metrics over the sample", fontsize=10)
    fig.savefig(folder / "ecdf.png", dpi=110)
    plt.close(fig)


def _influence(folder: Path, table: dict[str, np.ndarray], summary: dict[str, Any], params: list[str],
               metrics: list[str]) -> None:
    plt = _plt()
    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained",
                                     gridspec_kw={"width_ratios": [1.3, 1]})
    first = metrics[0]
    rho = summary["spearman"].get(first, {})
    if not params:
        for ax in (ax_s, ax_r):
            ax.text(0.5, 0.5, "no parameter varies", transform=ax.transAxes, ha="center")
    else:
        top = summary["most_influential"][0]
        x = np.asarray(table[top], float)
        y = np.asarray(table[first], float)
        meets = np.asarray(table["meets_requirements"], bool)
        ok = np.isfinite(y)
        many = len(x) > 2000  # a cloud: small, translucent points (drawn as an image)
        kw = {"s": 2, "alpha": 0.25, "rasterized": True, "linewidths": 0} if many else {"s": 8}
        ax_s.scatter(x[ok & meets], y[ok & meets], color=_COLOURS["meets"], label="meets the requirements", **kw)
        ax_s.scatter(x[ok & ~meets], y[ok & ~meets], color=_COLOURS["diverged"], label="misses one", **kw)
        unit = next((p.get("unit", "") for p in summary["sweep"]["parameters"] if p["name"] == top), "")
        ax_s.set_xlabel(f"{top} ({unit})" if unit else top, fontsize=8)
        ax_s.set_ylabel(f"{first} (N s)", fontsize=8)
        r = rho.get(top, math.nan)
        ax_s.set_title(f"{first} against the most influential parameter (Spearman ρ = {r:.2f})", fontsize=9)
        legend = ax_s.legend(fontsize=7, loc="best", markerscale=4 if many else 1)
        for handle in legend.legend_handles:  # opaque in the legend however faint the cloud
            handle.set_alpha(1.0)
        ax_s.grid(alpha=0.3)
        if (~ok).any():
            ax_s.text(0.01, 0.99, f"{int((~ok).sum())} points without a value not drawn", transform=ax_s.transAxes,
                      fontsize=7, va="top")
        ranked = sorted(params, key=lambda p: abs(np.nan_to_num(rho.get(p, math.nan))))[-12:]
        width = 0.8 / len(metrics)
        pos = np.arange(len(ranked))
        for k, m in enumerate(metrics):
            vals = [np.nan_to_num(summary["spearman"][m].get(p, math.nan)) for p in ranked]
            ax_r.barh(pos + (k - (len(metrics) - 1) / 2) * width, vals, height=width, label=m)
        ax_r.set_yticks(pos, ranked, fontsize=7)
        ax_r.axvline(0, color="k", lw=0.6)
        ax_r.set_xlim(-1, 1)
        ax_r.set_xlabel("Spearman rank correlation", fontsize=8)
        ax_r.set_title("What matters (largest |ρ| with the first metric on top)", fontsize=9)
        ax_r.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)
        ax_r.tick_params(labelsize=7)
    ax_s.tick_params(labelsize=7)
    fig.savefig(folder / "influence.png", dpi=110)
    plt.close(fig)


def write_figures(folder: Path, table: dict[str, np.ndarray], summary: dict[str, Any], scenarios: list[str],
                  zones: list[str], params: list[str], metrics: list[str], req: Requirements) -> list[Path]:
    """Write ``yield.png``, ``ecdf.png`` and ``influence.png`` into ``folder``; returns their paths."""
    _yield(folder, table, summary)
    _ecdfs(folder, table, scenarios, zones, metrics, req)
    _influence(folder, table, summary, params, metrics)
    return [folder / n for n in ("yield.png", "ecdf.png", "influence.png")]
