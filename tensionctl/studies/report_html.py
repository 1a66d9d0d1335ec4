"""The report's ``index.html``: one page, a summary table first (one row per controller), then
every actuator's margins, then the figures (interactive plotly figures, the static PNGs of the
rest), then what each metric means.  Built from one :class:`string.Template`; every piece of
text is escaped.  ``plotly.min.js`` is written once into the report folder (the page works
offline, with no CDN, and the folder stays small: each figure holds only its data).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any, Sequence

import plotly.io as pio
from plotly.offline import get_plotlyjs

from ..verify.metrics import DEFINITIONS, overshoot_words, words

__all__ = ["SummaryRow", "Figure", "summary_rows", "write_html", "words", "PLOTLY_JS"]

PLOTLY_JS = "plotly.min.js"
"""The plotly bundle's file name in the report folder (the name plotly's ``include_plotlyjs="directory"`` loads)."""

_PAGE = Template("""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>$title</title>
<script src="$plotly_js"></script>
<style>
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1500px; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; vertical-align: top; }
th { background: #f0f0f0; text-align: center; }
td:first-child, th:first-child { text-align: left; }
td.fail { color: #b00; font-weight: bold; } td.pass { color: #070; font-weight: bold; }
figure { margin: 1em 0 2em; } figcaption { font-size: 0.9em; color: #444; max-width: 70em; }
img { max-width: 100%; } dt { font-weight: bold; } dd { margin: 0 0 0.5em 1.5em; }
</style>
</head>
<body>
<h1>$title</h1>
<p>Design file: <code>$design</code>. The same report as Markdown with every table: <a href="index.md">index.md</a>.</p>
<h2 id="summary">Summary</h2>
<p>$summary_note</p>
<table id="summary-table">
$summary
</table>
<h2 id="actuators">Margins at each actuator</h2>
<p>$actuator_note</p>
$actuators
<h2 id="figures">Figures</h2>
$figures
<h2 id="definitions">What the metrics mean</h2>
<dl>
$definitions
</dl>
</body>
</html>
""")


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


@dataclass(frozen=True)
class SummaryRow:
    """One controller in the summary table.

    Attributes
    ----------
    gain_margin_db, phase_margin_deg, disk_margin, delay_margin : float
        Worst over the plant forms and the envelope (dB, degrees, -, s).
    overshoot_pct, step_peak_pct, settling_time, iae : float
        The setpoint step on the line's own plant, worst zone (%, % of the step, s, N s).
    peak_input, limit : float
        The input closest to its limit in that run (input units) and the limit.
    """

    controller: str
    method: str
    design_law: str
    stable: bool
    gain_margin_db: float
    phase_margin_deg: float
    disk_margin: float
    delay_margin: float
    overshoot_pct: float
    step_peak_pct: float
    settling_time: float
    iae: float
    peak_input: float
    limit: float
    peak_input_name: str
    failures: tuple[str, ...]

    @property
    def overshoot_words(self) -> str:
        return overshoot_words(self.overshoot_pct, self.step_peak_pct)

    def cells(self) -> list[str]:
        share = f" ({100 * self.peak_input / self.limit:.0f} %)" if self.limit > 0 else ""
        verdict = "pass" if not self.failures else "FAIL: " + "; ".join(self.failures)
        return [self.controller, self.method, self.design_law, "yes" if self.stable else "NO",
                words(self.gain_margin_db, "margin", 3), words(self.phase_margin_deg, "margin", 3),
                words(self.disk_margin, digits=3),
                words(self.delay_margin * 1e3, "margin", 3),
                self.overshoot_words, words(self.settling_time, "settling", 3), words(self.iae, digits=3),
                f"{self.peak_input:.3g} of {self.limit:.3g} {self.peak_input_name}{share}", verdict]


SUMMARY_HEADERS = ("controller", "method", "design law", "stable", "worst GM dB", "worst PM deg", "worst disk margin",
                   "worst delay margin ms", "step overshoot %", "step settling s", "step IAE N s",
                   "peak input of limit (step)", "verdict")


def summary_rows(controllers: Sequence, check_rows: Sequence, step_runs: dict) -> list[SummaryRow]:
    """Per controller: the worst margins over its check rows (every plant form, the envelope),
    the setpoint step's worst zone on the line's own plant (``step_runs[name]``, a nonlinear
    result), the input nearest its limit, and the verdict (every row passed)."""
    out = []
    for c in controllers:
        rows = [r for r in check_rows if r.controller == c.name]
        res = step_runs[c.name]
        ms = list(res.metrics.values())

        def worst(key: str, pick=max) -> float:
            vals = [m[key] for m in ms if not math.isnan(m[key])]
            return pick(vals) if vals else math.nan

        shares = [(float(abs(res.signals[u]).max()), float(lim), u) for u, lim in zip(c.input_names, c.limits)]
        peak, limit, name = max(shares, key=lambda s: s[0] / s[1] if s[1] > 0 else 0.0)
        failures = tuple(dict.fromkeys(f"{r.law}/{r.transport}: {f}" for r in rows for f in r.failures))
        out.append(SummaryRow(
            c.name, c.settings.method.value, c.material.value, all(r.stable for r in rows),
            min((r.gain_margin_db for r in rows), default=math.nan),
            min((r.phase_margin_deg for r in rows), default=math.nan),
            min((r.disk_margin for r in rows), default=math.nan),
            min((r.delay_margin for r in rows), default=math.nan),
            worst("overshoot_pct"), worst("step_peak_pct", min), worst("settling_time"), sum(m["iae"] for m in ms),
            peak, limit, name, failures))
    return out


@dataclass(frozen=True)
class Figure:
    """A figure of the page: an interactive plotly figure (``plot``) or a PNG in the folder (``png``)."""

    id: str
    title: str
    caption: str
    plot: Any = None
    png: str | None = None


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in headers) + "</tr>"
    body = []
    for row in rows:
        cells = []
        for x in row:
            text = str(x)
            cls = ' class="fail"' if text.startswith(("FAIL", "NO")) else (' class="pass"' if text == "pass" else "")
            cells.append(f"<td{cls}>{_e(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return "\n".join([head, *body])


def _figure(f: Figure) -> str:
    if f.plot is not None:
        inner = pio.to_html(f.plot, full_html=False, include_plotlyjs=False, div_id=f"plot-{f.id}",
                            config={"displaylogo": False, "responsive": True})
    else:
        inner = f'<img src="{_e(f.png)}" alt="{_e(f.title)}">'
    return (f'<figure id="fig-{_e(f.id)}" class="report-figure"><h3>{_e(f.title)}</h3>\n{inner}\n'
            f"<figcaption>{_e(f.caption)}</figcaption></figure>")


def write_html(out: Path, *, title: str, design: str, summary: Sequence[SummaryRow], summary_note: str,
               actuators: Sequence[tuple[str, Sequence[str], Sequence[Sequence[Any]]]], actuator_note: str,
               figures: Sequence[Figure]) -> Path:
    """Write ``out/index.html`` and ``out/plotly.min.js``; returns the page's path.

    ``actuators``: per controller, ``(heading, headers, rows)`` of its per-actuator margins."""
    out = Path(out)
    js = out / PLOTLY_JS
    bundle = get_plotlyjs()
    if not js.exists() or js.stat().st_size != len(bundle.encode()):
        js.write_text(bundle, encoding="utf-8")
    acts = "\n".join(f"<h3>{_e(h)}</h3>\n<table class=\"actuator-table\">\n{_table(hs, rows)}\n</table>"
                     for h, hs, rows in actuators)
    defs = "\n".join(f"<dt>{_e(text.split(':', 1)[0])}</dt><dd>{_e(text.split(':', 1)[1].strip())}</dd>"
                     for text in DEFINITIONS.values())
    page = _PAGE.substitute(
        title=_e(title), design=_e(design), plotly_js=PLOTLY_JS, summary_note=_e(summary_note),
        summary=_table(SUMMARY_HEADERS, [r.cells() for r in summary]), actuator_note=_e(actuator_note),
        actuators=acts, figures="\n".join(_figure(f) for f in figures), definitions=defs)
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path
