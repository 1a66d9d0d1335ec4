"""The report's index.html (tensionctl.studies.report_html, report_plotly): a summary table first,
one row per controller, whose numbers are the check's and the step run's; each actuator's
margins; the figures, the interactive ones drawn from the same numbers as the PNGs (the marked
margins are loop_margins'); every metric defined; text escaped; plotly.min.js local, once."""

from __future__ import annotations

import json
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import tensionctl as tc
from tensionctl.analysis.figures import loop_curves
from tensionctl.design.gains import design_controller
from tensionctl.studies.report_html import PLOTLY_JS, SUMMARY_HEADERS, Figure, SummaryRow, words, write_html
from tensionctl.studies.report_plotly import bode_plotly
from tensionctl.verify.metrics import DEFINITIONS

OPP = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


class _Tables(HTMLParser):
    """Rows of every table by id (cells' text), and the ids of every element."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.ids: list[str] = []
        self._table: list[list[str]] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "table":
            self._table = self.tables.setdefault(a.get("id", f"t{len(self.tables)}"), [])
        elif tag == "tr" and self._table is not None:
            self._table.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._table is not None:
            self._table[-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _parse(path: Path) -> _Tables:
    p = _Tables()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_page_summary_first_then_actuators_then_figures(quick_report) -> None:
    page = (quick_report / "index.html").read_text(encoding="utf-8")
    order = [page.index(f'id="{k}"') for k in ("summary", "actuators", "figures", "definitions")]
    assert order == sorted(order)
    # plotly from the folder, written once; no network
    assert (quick_report / PLOTLY_JS).stat().st_size > 1_000_000
    assert page.count(f'<script src="{PLOTLY_JS}"></script>') == 1 and "cdn.plot.ly" not in page
    assert not re.search(r'src="https?:', page)
    parsed = _parse(quick_report / "index.html")
    for fig in ("bode", "nyquist", "gang", "step", "envelope", "kappa", "sweep"):
        assert f"fig-{fig}" in parsed.ids
    for plot in ("bode", "nyquist", "gang", "step"):
        assert f"plot-{plot}" in parsed.ids
    # the page's size: the data of four figures, not a copy of plotly per figure
    assert (quick_report / "index.html").stat().st_size < 1_500_000


def test_summary_rows_are_the_checks_and_the_step_runs(quick_report) -> None:
    rows = _parse(quick_report / "index.html").tables["summary-table"]
    assert rows[0] == list(SUMMARY_HEADERS)
    design = tc.load_design(OPP)
    assert [r[0] for r in rows[1:]] == [s.name for s in design.controllers]
    checked = json.loads((quick_report / "margins.json").read_text())
    for r in rows[1:]:
        mine = [c for c in checked if c["controller"] == r[0]]
        gm = min(c["gain_margin_db"] for c in mine)
        pm = min(c["phase_margin_deg"] for c in mine)
        disk = min(c["disk_margin"] for c in mine)
        assert r[SUMMARY_HEADERS.index("worst GM dB")] == f"{gm:.3g}"
        assert r[SUMMARY_HEADERS.index("worst PM deg")] == f"{pm:.3g}"
        assert r[SUMMARY_HEADERS.index("worst disk margin")] == f"{disk:.3g}"
        assert r[SUMMARY_HEADERS.index("verdict")] == ("pass" if all(c["passed"] for c in mine) else r[-1])
        law = next(s.material for s in design.controllers if s.name == r[0]) or design.line.web.material
        assert r[SUMMARY_HEADERS.index("design law")] == law.value
        peak = r[SUMMARY_HEADERS.index("peak input of limit (step)")]
        assert re.fullmatch(r"[\d.e+-]+ of [\d.e+-]+ u_\w+ \(\d+ %\)", peak)
    acts = [k for k in _parse(quick_report / "index.html").tables if k not in ("summary-table",)]
    assert len(acts) == len(design.controllers)


def test_every_metric_defined_in_both_reports(quick_report) -> None:
    page = (quick_report / "index.html").read_text(encoding="utf-8")
    md = (quick_report / "index.md").read_text()
    for text in DEFINITIONS.values():
        term = text.split(":", 1)[0]
        assert f"<dt>{term}</dt>" in page.replace("&#x27;", "'") and f"- {text}" in md
    # no bare inf or - left in the verification table; the step is judged on its own window
    table = md[md.index("## Nonlinear verification"):md.index("## Strain sweep")]
    assert " inf " not in table and "| - |" not in table
    default = [ln.split(" | ") for ln in table.splitlines() if ln.startswith("| default |")]
    assert default and all(c[6] == "not settled" or float(c[6]) < 4.0 for c in default)  # the ramps start at 5 s


def test_words_and_overshoot_not_reached() -> None:
    assert words(math.inf, "margin") == "unbounded (no crossing)" and words(math.inf, "settling") == "not settled"
    assert words(math.nan) == "not measured" and words(1.23456) == "1.235"
    base = dict(controller="c", method="pi", design_law="hookean", stable=True, gain_margin_db=6.0,
                phase_margin_deg=40.0, disk_margin=0.5, delay_margin=0.01, overshoot_pct=0.0, settling_time=math.inf,
                iae=1.0, peak_input=1.0, limit=2.0, peak_input_name="u_a", failures=())
    low = SummaryRow(step_peak_pct=73.0, **base)
    assert low.overshoot_words == "not reached (peak 73 % of the step)"
    assert "not settled" in low.cells() and "1 of 2 u_a (50 %)" in low.cells()
    assert SummaryRow(step_peak_pct=101.0, **{**base, "overshoot_pct": 1.0}).overshoot_words == "1"


def test_text_is_escaped(tmp_path) -> None:
    row = SummaryRow("<b>x</b>", "pi", "neo-hookean", True, 6.0, 40.0, 0.5, 0.01, 1.0, 101.0, 0.5, 1.0, 1.0, 2.0,
                     "u_a", ("gain margin < 6 & more",))
    page = write_html(tmp_path, title="line <script>alert(1)</script>", design="a&b.yaml", summary=[row],
                      summary_note="n", actuators=[("h<i>", ["input"], [["u_<a>"]])], actuator_note="a",
                      figures=[Figure("f", "t<", "c>", png="x.png")]).read_text()
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&lt;b&gt;x&lt;/b&gt;" in page and "a&amp;b.yaml" in page and "u_&lt;a&gt;" in page
    assert "FAIL: gain margin &lt; 6 &amp; more" in page


def test_plotly_bode_marks_are_loop_margins() -> None:
    design = tc.load_design(OPP)
    controllers = [design_controller(s, design.line) for s in design.controllers if s.name in ("lqr", "mpc")]
    curves = loop_curves(controllers, design.line)
    fig = bode_plotly(curves, design.line.web.material)
    marks = [t for t in fig.data if t.mode == "markers" and "PM" in t.name]
    assert len(marks) == 2 * 2 * 3  # magnitude and phase, two controllers, three inputs
    for c in curves:
        if c.law is not design.line.web.material:
            continue
        text = f"{c.controller}: PM {c.margins.phase_margin_deg:.1f}° at {c.margins.pm_frequency:.4g} rad/s"
        on_phase = [t for t in marks if t.name == text and t.y[0] != 0.0]
        assert len(on_phase) == 1
        assert on_phase[0].x[0] == c.margins.pm_frequency
        assert on_phase[0].y[0] % 360 == pytest.approx((-180 + c.margins.phase_margin_deg) % 360, abs=1e-6)
    # the phase traces are the loops' phases (single precision)
    lines = [t for t in fig.data if t.mode != "markers" and t.yaxis in ("y4", "y5", "y6")]
    assert lines and all(np.all(np.isfinite(np.asarray(t.y, float))) for t in lines)
