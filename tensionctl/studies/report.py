"""The main job: one design file in, a folder of tables, figures, gains and runs out, tied
together by ``index.md``.

Contents: parameters and zones; the linear model (seed form against exact Jacobian); κ̄ against
κ̄*; every controller's gains (``gains.yaml``); closed-loop stability and margins on both plant
laws against the file's requirements; Bode (every loop at a time, margins marked), Nyquist of
the worst loop with its disk, the gang of four and the setpoint step (nonlinear against linear,
inputs against limits); nonlinear verification runs (CSV and JSON per controller) with their
metrics and events; the strain sweep; what each metric means.

``index.html`` (:mod:`.report_html`) holds the same as a page: a summary table (one row per
controller), the margins at each actuator, and the figures, the frequency and step figures
interactive (plotly, :mod:`.report_plotly`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Callable

from .. import _json
from .. import progress as _pg
from ..analysis.kappa import kappa_figure, kappa_table
from ..analysis.loop_model import PlantModels
from ..analysis.figures import bode_notes, gang_curves, loop_curves, step_traces, step_window, tension_crossover
from ..analysis.plots import bode_figure, envelope_figure, gang_figure, nyquist_figure, step_figure
from ..design.gains import design_controller, write_gains
from ..design.settings import load_design
from ..errors import LineError, LineFileError, ScalingError
from ..linear import compare_forms, linearize
from ..linear.export import write_model
from ..operating import operating_point
from ..scaling import scaled_parameters
from ..tables import params_text
from .check import CHECK_HEADERS, check_design, check_table, requirements_from
from ..verify.scenarios import builtin_scenario, scenarios_from
from ..verify.envelope import envelope_from, envelope_points
from .robustness import default_forms, form_matrix
from ..verify.simulate import simulate, simulate_linear
from .sweep import DEFAULT_STRAINS, strain_sweep, sweep_figure
from .tune import controller_for
from ..verify.metrics import DEFINITIONS, overshoot_words
from .report_html import Figure, summary_rows, words, write_html
from .report_plotly import bode_plotly, gang_plotly, nyquist_plotly, step_plotly

__all__ = ["make_report"]


def _fmt(x: float) -> str:
    return words(x) if isinstance(x, float) else str(x)


def _settle(x: float) -> str:
    return words(x, "settling")


def _overshoot(m: dict) -> str:
    """The overshoot cell: "not reached" when the response never came within the settling band."""
    return overshoot_words(m["overshoot_pct"], m.get("step_peak_pct", math.nan))


def _md_table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _own_rows(rows, line) -> dict:
    """Each controller's check row on the line's own plant form."""
    return {r.controller: r for r in rows
            if r.law == line.web.material.value and r.transport == line.transport.value
            and r.roll_equation == line.roll_equation.value}


def _recipe_settings(settings):
    """The recipe a tuned controller started from: ``tune`` off and, for a PI, no ``gain_scale``;
    None when the controller is not tuned."""
    pi_scaled = getattr(settings, "gain_scale", None)
    if not settings.tune and not pi_scaled:
        return None
    upd = {"tune": False}
    if pi_scaled:
        upd["gain_scale"] = {}
    return settings.model_copy(update=upd)


def _envelope_section(design, rows, built, out: Path, *, duration: float) -> list[str]:
    """Margins against roll radius over the envelope; recipe against tuned for tuned controllers."""
    line = design.line
    own = _own_rows(rows, line)
    if not own or max(r.points for r in own.values()) <= 1:
        return []
    req = next(iter(own.values())).requirements
    envelope_figure({n: r.envelope for n, r in own.items()}, req, out / "envelope.png",
                    f"{line.name}: margins over the roll ({line.web.material.value} / {line.transport.value})")
    md = ["## Margins over the operating envelope", "",
          "Each controller's smallest gain, phase and disk margin at each envelope point on the line's own plant "
          "form, against the unwind radius (the rewind fills as it empties); dashed: required.", "",
          "![envelope](envelope.png)", ""]
    for c, res in built:
        recipe_s = _recipe_settings(c.settings)
        if recipe_s is None:
            continue
        recipe = design_controller(recipe_s, line)
        rec_design = replace(design, controllers=(recipe_s,))
        rec_rows = _own_rows(check_design(rec_design, built={recipe_s.name: (recipe, None)}).rows, line)
        tuned_row, rec_row = own.get(c.name), rec_rows.get(recipe_s.name)
        if tuned_row is None or rec_row is None:
            continue
        stem = f"tuning-{c.name}"
        envelope_figure({"recipe": rec_row.envelope, "tuned": tuned_row.envelope}, req, out / f"{stem}.png",
                        f"{c.name}: recipe against tuned")
        recipe.name = f"{c.name}-recipe"
        bode_figure([recipe, c], line, out / f"{stem}-bode.png")
        step = builtin_scenario("setpoint-step", line, duration=duration)
        step_figure({k.name: (simulate(line, k, step), simulate_linear(line, k, step)) for k in (recipe, c)}, line,
                    out / f"{stem}-step.png", controllers=(recipe, c))
        how = "tuned by `tune: true`" if c.settings.tune else "its `gain_scale` from `tensionctl tune`"
        md += [f"### {c.name}: recipe against tuned ({how})", "",
               _md_table(["", "stable", "GM dB", "PM deg", "disk", "verdict"],
                         [[label, "yes" if r.stable else "NO", r.gain_margin_db, r.phase_margin_deg, r.disk_margin,
                           "pass" if r.passed else "FAIL: " + "; ".join(r.failures)]
                          for label, r in (("recipe", rec_row), ("tuned", tuned_row))]), "",
               f"![{stem}]({stem}.png)", "", f"![{stem}-bode]({stem}-bode.png)", "",
               f"![{stem}-step]({stem}-step.png)", ""]
        if res is not None:
            md += [f"Tuning: {res.evaluations} evaluations, {res.wall_time:.1f} s, worst goal {res.worst.value:+.3f} "
                   f"({res.worst.what}: {res.worst.detail}).", ""]
    return md


def _cell(c) -> str:
    if c.status.startswith("design failed"):
        return "design failed"
    if not c.stable:
        return "**UNSTABLE**"
    text = f"{_fmt(c.gain_margin_db)} dB / {_fmt(c.phase_margin_deg)}° / {_fmt(c.iae)}"
    return text if c.status == "ok" else f"{text} ({c.status})"


def _form_section(design, built, out: Path, *, duration: float) -> list[str]:
    """Design form × plant form for the first controller of each method (``forms.json``: every cell);
    ``built``: the report's controllers, ``(controller, tune result)`` in the file's order: a cell
    whose design one of them is uses it (a tuned one is not used: the table shows the settings'
    design on every form)."""
    line = design.line
    forms = default_forms(line)
    short = {f: f"{f.material.value} / {f.transport.value}" for f in forms}
    md = ["## Model-form robustness: designed on each form, run on each", "",
          f"Each method's first controller, its settings designed on each model form (law / span model; roll "
          f"equation `{line.roll_equation.value}`, the line's) and closed around each plant form. A cell: smallest "
          f"gain margin / phase margin over the actuators / IAE of the nonlinear {duration:g} s setpoint step "
          "(N s, summed over the zones). The line's own form is the first row and column.", ""]
    firsts = {}
    for s in design.controllers:
        firsts.setdefault(s.method, s)
    designed = [c for c, res in built if res is None]
    cells = []
    plants = PlantModels()  # the four plant forms, linearised once for every method
    for s in firsts.values():
        got = form_matrix(s, line, forms, forms, duration=duration, designed=designed, plants=plants)
        cells += got
        md += [f"**{s.name}** ({s.method.value}):", ""]
        rows = [[f"designed on {short[df]}"] + [_cell(c) for c in got if c.design == df] for df in forms]
        md += [_md_table(["", *[f"plant {short[pf]}" for pf in forms]], rows), ""]
        failed = {c.design: c.status for c in got if c.status.startswith("design failed")}
        md += [f"- designed on {short[f]}: {why}" for f, why in failed.items()]
    (out / "forms.json").write_text(_json.dumps([c.as_dict() for c in cells], indent=1))
    md += ["Every cell as JSON: [forms.json](forms.json)", ""]
    return md


def make_report(path: str | Path, out: str | Path, *, quick: bool = False,
                progress: bool | Callable[[str, int, int], None] | None = None,
                sweep: str | Path | None = None) -> Path:
    """Write the report of the design file ``path`` into the folder ``out``; returns index.md.

    ``quick`` shortens the runs and the sweep (for tests).  ``progress(stage, done, total)`` is
    called as the sweep advances; ``True``: bars and a line per stage on standard error instead
    (:mod:`tensionctl.progress`).  ``sweep``: a Monte Carlo sweep's folder of this file
    (``tensionctl sweep -o DIR``), reported in a section of its own
    (:func:`~.montecarlo_folder.sweep_section`).
    """
    mc = None
    if sweep is not None:  # a folder that is not this file's sweep is an input error: before any work
        from .montecarlo import load_sweep_design
        from .montecarlo_folder import read_sweep_folder

        mc = read_sweep_folder(sweep, load_sweep_design(path))
    design = load_design(path)
    if not design.controllers:
        raise LineFileError(str(path), "controllers", "the design file has no controllers to report on")
    line = design.line
    try:
        scenarios_from(design.scenarios, line)  # bad scenarios are input errors: before any work
        requirements_from(design)
        envelope_points(line, envelope_from(design.envelope))
    except LineError as exc:
        raise LineFileError(str(path), exc.path, exc.problem) from None
    # every controller designed before anything is written: a design that cannot be met leaves
    # no half-written report behind
    show = bool(progress) and not callable(progress)  # bars and stage notes of tensionctl.progress
    built = [controller_for(design, s, k, str(path), progress=show) for k, s in enumerate(design.controllers)]
    controllers = [c for c, _ in built]
    tuning = {c.name: res.as_dict() for c, res in built if res is not None}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# tensionctl report: {line.name}", "", f"Design file: `{path}`", ""]

    # 1. parameters
    op = operating_point(line)
    try:
        sp, note = scaled_parameters(line), None
    except ScalingError as exc:
        sp, note = None, f"no scaled form: {exc}"
    (out / "params.txt").write_text(params_text(line, op, sp, note) + "\n")
    md += ["## Line, zones, operating point, scaled parameters", "", "[params.txt](params.txt)", ""]
    md += [_md_table(["zone", "kind", "spans", "setpoint"],
                     [[z.name, z.kind.value, ", ".join(line.spans[j].name for j in z.spans) or "-",
                       line.spans[z.setpoint_span].name if z.setpoint_span is not None
                       else (f"x_{line.carriages[z.carriage].name} = {line.carriages[z.carriage].position:g} m "
                             "(carriage position)" if z.carriage is not None else "(speed)")]
                      for z in line.zones]), ""]

    # 2. linear model
    md += ["## Linear model", ""]
    write_model(linearize(line, "exact"), out / "linear_exact.json")
    if sp is not None:
        cmp = compare_forms(line)
        md += [f"Seed form (paper Eqs. 28-31) against the exact Jacobian ({cmp.transport.value} transport), scaled: "
               f"relative difference of A {cmp.A_norm_rel:.3g}, largest eigenvalue shift "
               f"{cmp.eig_shift.max():.3g} 1/s, DC gains {_fmt(cmp.dc_rel if cmp.dc_rel is not None else math.nan)}. "
               "Entries that differ:", ""]
        md += [_md_table(["row", "column", "seed", "exact"], [[e.row, e.column, e.seed, e.exact] for e in cmp.entries]), ""]
    md += ["Exact linear model (states, inputs, outputs, A, B, C, D, zone blocks): [linear_exact.json](linear_exact.json)", ""]
    kappa_figure(kappa_table(), out / "kappa.png")
    md += ["Neo-Hookean κ̄ against Hookean κ̄* over strain:", "", "![kappa](kappa.png)", ""]

    # 3. controllers and gains
    write_gains(controllers, line, out / "gains.yaml", tuning)
    md += ["## Controllers", "", "Gains with units, per loop and schedule radius: [gains.yaml](gains.yaml)", ""]
    md += [_md_table(["controller", "method", "design material", "sample time s"],
                     [[c.name, c.settings.method.value, c.material.value, c.sample_time or "continuous"] for c in controllers]), ""]

    # 4. margins against requirements
    rows = check_design(design, built={c.name: (c, res) for c, res in built}, progress=show).rows
    _pg.note("report: margins over the envelope and the plant forms", enabled=show)
    md += ["## Stability and margins (loop at a time at each actuator, others closed; MIMO disk margin)", ""]
    settle_col = list(CHECK_HEADERS[1:]).index("settle s")
    md += [_md_table(list(CHECK_HEADERS[1:]), [[_settle(x) if k == settle_col else x for k, x in enumerate(r[1:])]
                                               for r in check_table(rows)]), "",
           "Each margin is the worst over the envelope's points, with the loop, frequency and point where it occurs. "
           "\"unbounded\": no crossing (the margin is unbounded); \"not measured\": no step requirement.", ""]
    (out / "margins.json").write_text(_json.dumps([r.as_dict() for r in rows], indent=1))
    md += _envelope_section(design, rows, built, out, duration=3.0 if quick else 6.0)

    # 4b. model-form robustness
    md += _form_section(design, built, out, duration=3.0 if quick else 6.0)

    # 5. frequency figures and the setpoint step
    _pg.note("report: frequency responses and setpoint steps", enabled=show)
    curves = loop_curves(controllers, line)
    gang = gang_curves(controllers, line)
    bode_figure(controllers, line, out / "bode.png", curves=curves)
    nyquist_figure(controllers, line, out / "nyquist.png", curves=curves)
    gang_figure(controllers, line, out / "gang.png", gang=gang)
    duration = 3.0 if quick else 6.0
    step = builtin_scenario("setpoint-step", line, duration=duration)
    runs = {c.name: (simulate(line, c, step), simulate_linear(line, c, step)) for c in controllers}
    crossover = tension_crossover(curves, line)
    step_figure(runs, line, out / "step.png", controllers, crossover)
    md += ["## Loops at each actuator: Bode, Nyquist, gang of four", "",
           "Each loop broken at one plant input, the others closed, on the line's own plant law; the margins marked "
           "are `tensionctl.analysis.loop_margins`' (the check's, at the line as written).", "", "![bode](bode.png)", "",
           "![nyquist](nyquist.png)", "", "![gang](gang.png)", "",
           "## Setpoint step: linear model against nonlinear plant", "", "![step](step.png)", ""]

    # 6. nonlinear verification
    scenarios = [builtin_scenario("default", line, duration=6.0 if quick else None)]
    scenarios += list(scenarios_from(design.scenarios, line))
    md += ["## Nonlinear verification", "", "Scenarios: " + ", ".join(f"`{s.name}` ({s.duration:g} s)" for s in scenarios), ""]
    table = []
    _pg.note(f"report: {len(scenarios) * len(controllers)} runs on the nonlinear plant", enabled=show)
    for sc in scenarios:
        for c in controllers:
            res = simulate(line, c, sc)
            res.save(out / "runs", f"{sc.name}-{c.name}")
            for zone, m in res.metrics.items():
                table.append([sc.name, c.name, zone, res.status, m["iae"], _overshoot(m), _settle(m["settling_time"]),
                              m["ramp_deviation_pct"], m["peak_deviation_pct"], m["peak_torque"],
                              m["elastodynamic_ratio"]])
            for e in res.events[:10]:
                md.append(f"- {sc.name} / {c.name}: t = {e.time:.3f} s, {e.kind}: {e.detail}")
    md += ["", _md_table(["scenario", "controller", "zone", "status", "IAE N s", "step overshoot %", "step settle s",
                          "ramp dev %", "regulation dev %", "peak input", "elastodynamic / t"], table), "",
           "Runs as CSV (one column per signal) and JSON metadata: `runs/<scenario>-<controller>.csv|json`. "
           "\"not measured\": the scenario has no such event (no setpoint change, no speed change). "
           "The metrics are defined under *What the metrics mean* below.", ""]

    # 7. strain sweep
    strains = (0.001, 0.03, 1.0) if quick else DEFAULT_STRAINS
    pts = strain_sweep(line, design.controllers, strains,
                       progress=(lambda d, t: progress("sweep", d, t)) if callable(progress) else show,
                       step_duration=1.5 if quick else 3.0)
    sweep_figure(pts, out / "sweep.png", f"{line.name}: margins on the Neo-Hookean plant against strain")
    md += ["## Strain sweep: designed on κ̄* and on κ̄, verified on the Neo-Hookean plant", "", "![sweep](sweep.png)", "",
           _md_table(["strain", "controller", "designed on", "stable", "GM dB", "PM deg", "disk", "overshoot %",
                      "settle s", "IAE N s"],
                     [[p.strain, p.controller, p.design_material, "yes" if p.stable else "NO", p.gain_margin_db,
                       p.phase_margin_deg, p.disk_margin,
                       _overshoot({"overshoot_pct": p.overshoot_pct, "step_peak_pct": p.step_peak_pct}),
                       _settle(p.settling_time), p.iae] for p in pts]), ""]
    if mc is not None:
        from .montecarlo_folder import sweep_section

        md += sweep_section(mc, out)
    md += ["## What the metrics mean", ""] + [f"- {text}" for text in DEFINITIONS.values()] + [""]
    index = out / "index.md"
    index.write_text("\n".join(md) + "\n")
    _write_page(out, path, design, controllers, rows, runs, curves, gang, crossover)
    return index


def _write_page(out: Path, path, design, controllers, rows, runs, curves, gang, crossover) -> Path:
    """``index.html``: the summary, each actuator's margins (the line's own form), the figures."""
    line = design.line
    own = _own_rows(rows, line)
    summary = summary_rows(controllers, rows, {n: nl for n, (nl, _) in runs.items()})
    actuators = []
    for c in controllers:
        r = own.get(c.name)
        if r is None:
            continue
        actuators.append((f"{c.name} on the {r.law} / {r.transport} plant (the line's own form, the line as written)",
                          ["input", "GM dB", "GM at rad/s", "PM deg", "PM at rad/s", "delay margin ms", "disk margin"],
                          [[a.input, words(a.margins.gain_margin_db, "margin", 3), words(a.margins.gm_frequency, digits=4),
                            words(a.margins.phase_margin_deg, "margin", 3), words(a.margins.pm_frequency, digits=4),
                            words(a.margins.delay_margin * 1e3, "margin", 3), words(a.disk_margin, digits=3)]
                           for a in r.actuators]))
    traces = step_traces(runs, line, controllers)
    window = step_window(runs, crossover)
    law = line.web.material
    figures = [
        Figure("bode", "Bode: every loop at a time", "Magnitude and phase of the loop broken at each plant input (others "
               "closed) on the line's own law; hover a dot or square for the phase or gain margin. "
               + "; ".join(bode_notes(curves, law)) + ".", plot=bode_plotly(curves, law)),
        Figure("nyquist", "Nyquist of the worst loop", "Each controller's loop with the smallest disk margin; it stays "
               "outside the shaded disk, which its disk margin defines; x: the -1 point.", plot=nyquist_plotly(curves, law)),
        Figure("gang", "Gang of four", "S, T, torque disturbance to load-cell tension, load-cell noise to input, at each "
               "tension zone.", plot=gang_plotly(gang)),
        Figure("step", "Setpoint step", "+5 % on every tension setpoint; nonlinear plant (solid) against the linear model "
               "(dashed), their difference, and the inputs with their limits.", plot=step_plotly(traces, window)),
    ]
    from .montecarlo_folder import SWEEP_FIGURES

    for name, title in (("envelope", "Margins over the operating envelope"), ("kappa", "κ̄ against κ̄*"),
                        ("sweep", "Strain sweep"), *((f"montecarlo-{n}", t) for n, t in SWEEP_FIGURES)):
        if (out / f"{name}.png").exists():
            figures.append(Figure(name, title, f"Static figure ({name}.png); see index.md for its table.", png=f"{name}.png"))
    note = ("Worst margins over every plant form (law and span model) and the envelope's points; the step columns are "
            "the +5 % setpoint step on the line's own plant, worst zone (IAE summed over the zones); the verdict holds "
            "the controller to the design file's requirements on every plant form.")
    return write_html(out, title=f"tensionctl report: {line.name}", design=str(path), summary=summary,
                      summary_note=note, actuators=actuators,
                      actuator_note="Loop at a time at each plant input, the other loops closed; SISO disk margin.",
                      figures=figures)

