"""The ``tensionctl`` command line: parse, load, call the library, print, exit.

Exit codes: 0 success, 2 bad input (invalid file, unphysical line, bad option), with a
one-line message on standard error and never a traceback.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Any, Callable

import click
import yaml

from ._version import __version__
from .analysis.loops import loop_report
from .design import DesignError, design_controller, load_design, load_gains, write_gains
from .analysis.plots import bode_figure, step_figure
from .bench import run_benchmarks
from .report import make_report
from .verify import Engine, ScenarioKind, builtin_scenario, simulate, simulate_linear
from .verify.scenarios import find_scenario, scenarios_from
from .verify.check import requirements_from
from .verify.check import check_file
from .errors import LineError, LineFileError, OperatingPointError, ScalingError
from .linefile import load_line
from .operating import operating_point
from .scaling import scaled_parameters
from . import _json, linear
from .analysis import kappa_figure, kappa_table
from .linear import Form, export
from .line import Transport
from .materials import MaterialKind
from .tables import format_table, params_data, params_text

EXIT_BAD_INPUT = 2


def _bad_input(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn tensionctl's input errors into a message and exit status 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except (LineError, OperatingPointError, ScalingError, DesignError) as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="tensionctl")
def cli() -> None:
    """Web-tension control design for roll-to-roll lines.

    Describe a line in YAML; tensionctl validates it, finds its operating point and gives
    the nonlinear plant and the paper's scaled parameters (Neo-Hookean and Hookean).
    """


FILE = click.argument("file", type=click.Path(dir_okay=False, path_type=str))


@cli.command()
@FILE
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True,
              help="Text tables for people, JSON for machines.")
@click.option("--t-ref", type=click.FloatRange(min=0, min_open=True), default=None, help="Reference tension in N (default: largest setpoint).")
@click.option("--v-ref", type=click.FloatRange(min=0, min_open=True), default=None, help="Reference speed in m/s (default: line speed).")
@_bad_input
def params(file: str, fmt: str, t_ref: float | None, v_ref: float | None) -> None:
    """Print the zones, operating point and scaled parameters of FILE.

    The scaled table shows the Neo-Hookean kappa_bar (paper Eq. 32) and the Hookean
    kappa_bar* (Eq. 33) side by side with their relative difference.  A line with a
    frictionless roller has no scaled form: that is said, and the rest is printed.
    """
    line = load_line(file)
    op = operating_point(line)
    note = None
    try:
        sp = scaled_parameters(line, t_ref=t_ref, v_ref=v_ref)
    except ScalingError as exc:
        sp, note = None, f"no scaled form: {exc}"
    if fmt == "json":
        click.echo(_json.dumps(params_data(line, op, sp, note), indent=2))
    else:
        click.echo(params_text(line, op, sp, note))


@cli.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=str))
@_bad_input
def validate(files: tuple[str, ...]) -> None:
    """Check each line or design file as the other commands read it: the line and its steady
    operating point, every setting of every controller (as design does, short of tuning the
    loops), the requirements (as check does) and the scenarios (as simulate does).  Stops at the
    first invalid file."""
    for file in files:
        spec = load_design(file)
        line = spec.line
        operating_point(line)
        try:
            requirements_from(spec)
            scenarios = scenarios_from(spec.scenarios, line)
        except LineError as exc:
            raise LineFileError(file, exc.path, exc.problem) from None
        parts = [f"{line.n_rollers} rollers, {len(line.zones)} zones"]
        if spec.controllers:
            parts.append(f"{len(spec.controllers)} controller{'s' if len(spec.controllers) != 1 else ''}")
        if spec.requirements is not None:
            parts.append("requirements")
        if scenarios:
            parts.append(f"{len(scenarios)} scenario{'s' if len(scenarios) != 1 else ''}")
        click.echo(f"{file}: ok ({line.name}: {', '.join(parts)})")


def _radii(values: tuple[str, ...]) -> dict[str, float]:
    out = {}
    for item in values:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name] = float(value)
        except ValueError:
            raise click.BadParameter(f"expected ROLL=RADIUS in m, e.g. unwind=0.05 (got {item!r})", param_hint="--radius")
    return out


@cli.command()
@FILE
@click.option("--form", type=click.Choice([f.value for f in Form]), default="exact", show_default=True,
              help="exact: Jacobian of the nonlinear plant; seed: the paper's Eqs. 28-31.")
@click.option("--material", type=click.Choice([m.value for m in MaterialKind]), default=None,
              help="Law whose stiffness the model uses (default: the line's).")
@click.option("--scaled", is_flag=True, help="States in the paper's scaled variables (t/t_ref, v/v_ref).")
@click.option("--radius", "radius", multiple=True, metavar="ROLL=R",
              help="Freeze a roll at radius R in m (repeatable; default: the line's radii).")
@click.option("--format", "fmt", type=click.Choice(["table", "json", "yaml", "mat"]), default="table",
              show_default=True, help="Output format; mat needs -o.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Write to this file instead of standard output.")
@_bad_input
def linearize(file: str, form: str, material: str | None, scaled: bool, radius: tuple[str, ...], fmt: str,
              output: str | None) -> None:
    """Linear model of FILE around its operating point, per zone and assembled.

    JSON, YAML and .mat carry states, inputs, outputs, A, B, C, D of the explicit state
    space and each zone's M, C, B, couplings and signal names.
    """
    line = load_line(file)
    model = linear.linearize(line, form=form, material=material, scaled=scaled, radius=_radii(radius))
    if fmt == "mat" and output is None:
        raise click.UsageError("--format mat writes a binary file: give -o OUT.mat")
    if output is not None and fmt != "table":
        export.write_model(model, output, fmt)
        click.echo(f"wrote {output}")
        return
    if fmt == "table":
        text = export.model_text(model)
    elif fmt == "json":
        text = _json.dumps(export.model_to_dict(model), indent=1)
    else:
        text = yaml.safe_dump(export.model_to_dict(model), sort_keys=False, width=1000)
    if output is None:
        click.echo(text)
    else:
        Path(output).write_text(text + "\n", encoding="utf-8")
        click.echo(f"wrote {output}")


@cli.command()
@FILE
@click.option("--material", type=click.Choice([m.value for m in MaterialKind]), default=None,
              help="Law of both models (default: the line's).")
@click.option("--transport", type=click.Choice([t.value for t in Transport]), default=None,
              help="Span model of the exact form (default: the line's).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@_bad_input
def compare(file: str, material: str | None, transport: str | None, fmt: str) -> None:
    """How far the paper's seed form is from the exact Jacobian of FILE's plant.

    Both scaled, same radii and material: relative matrix norms, the entries that differ,
    eigenvalue shifts and DC gains.
    """
    result = linear.compare_forms(load_line(file), material=material, transport=transport)
    if fmt == "json":
        click.echo(_json.dumps(result.as_dict(), indent=1))
        return
    d = result.as_dict()
    lines = [
        f"seed form vs exact Jacobian of {d['line']} ({d['material']}, exact form {d['transport']}), scaled",
        f"  |A_seed - A_exact| / |A_exact| = {d['A_norm_rel']:.3g}   (Frobenius)",
        f"  |B_seed - B_exact| / |B_exact| = {d['B_norm_rel']:.3g}",
        f"  largest eigenvalue shift      = {d['eig_shift_max']:.3g} 1/s",
        f"  DC gain difference            = {d['dc_rel']:.3g}" if d["dc_rel"] is not None else "  DC gain: A singular",
        "",
        format_table(["row", "column", "seed", "exact"], [[e.row, e.column, e.seed, e.exact] for e in result.entries]),
        "",
        format_table(
            ["eig seed", "eig exact", "shift 1/s"],
            [[f"{a:.6g}", f"{b:.6g}", float(c)] for a, b, c in zip(result.eig_seed, result.eig_exact, result.eig_shift)],
        ),
    ]
    click.echo("\n".join(lines))


@cli.command(short_help="Neo-Hookean kappa_bar against Hookean kappa_bar* over a strain range.")
@click.option("--strain-min", type=click.FloatRange(min=0, min_open=True), default=1e-4, show_default=True)
@click.option("--strain-max", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True)
@click.option("-n", "--points", type=click.IntRange(min=2), default=13, show_default=True)
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Write a PNG figure (a .png name) instead of the table.")
@_bad_input
def kappa(strain_min: float, strain_max: float, points: int, fmt: str, output: str | None) -> None:
    """Neo-Hookean kappa_bar (Eq. 32) against Hookean kappa_bar* (Eq. 33) over strain.

    The paper's comparison is at the same strain; the table also gives the Hookean value at
    the same tension, which is what a Hookean design for a given setpoint uses.
    """
    if strain_min >= strain_max:
        raise click.BadParameter("must be below --strain-max", param_hint="--strain-min")
    table = kappa_table(strain_min, strain_max, points)
    if output is not None:
        if not output.lower().endswith(".png"):
            raise click.BadParameter("the figure is written as PNG: give a .png name", param_hint="-o")
        kappa_figure(table, output)
        click.echo(f"wrote {output}")
    elif fmt == "json":
        click.echo(_json.dumps({"headers": list(table.HEADERS), "rows": table.rows()}, indent=1))
    else:
        click.echo(format_table(list(table.HEADERS), table.rows()))


@cli.command()
@FILE
@click.option("--controller", "names", multiple=True, metavar="NAME",
              help="Design only this controller (repeatable; default: every controller in FILE).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True,
              help="Gain file to write (YAML).")
@_bad_input
def design(file: str, names: tuple[str, ...], output: str) -> None:
    """Design the controllers of FILE and write their gains as a versioned YAML gain file.

    The gain file carries the line's fingerprint; tensionctl.load_gains refuses it for a line
    with other parameters.
    """
    spec = load_design(file)
    if not spec.controllers:
        raise LineFileError(file, "controllers", "the design file has no controllers to design")
    chosen = list(spec.controllers)
    if names:
        known = {c.name: c for c in spec.controllers}
        missing = [n for n in names if n not in known]
        if missing:
            raise click.BadParameter(f"no controller {missing[0]!r} in {file}; controllers: {', '.join(known)}",
                                     param_hint="--controller")
        chosen = [known[n] for n in names]
    built = [design_controller(c, spec.line) for c in chosen]
    write_gains(built, spec.line, output)
    for c in built:
        click.echo(f"{c.name}: {c.settings.method.value}, {c.material.value}, "
                   f"sample time {c.sample_time if c.sample_time else 'continuous'}")
    click.echo(f"wrote {output}")


EXIT_SHORT = 1


def _design_files(paths: tuple[str, ...]) -> list[str]:
    files: list[str] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            found = sorted(str(f) for f in path.glob("*.yaml"))
            if not found:
                raise LineFileError(p, "", "folder holds no *.yaml design file")
            files += found
        else:
            files.append(p)
    return files


@cli.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("--gains", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Check the controllers of this gain file instead of fresh designs.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@_bad_input
def check(paths: tuple[str, ...], gains: str | None, fmt: str) -> None:
    """Design each controller of each design file (a folder: its *.yaml), compute closed-loop
    stability and margins on the plant of each material law, and compare with the file's
    requirements.  Exit status 1 if anything falls short, 2 for bad input."""
    rows = []
    for f in _design_files(paths):
        rows += check_file(f, gains)
    if fmt == "json":
        click.echo(_json.dumps([{**vars(r), "passed": r.passed} for r in rows], indent=1))
    else:
        table = [[Path(r.file).name, r.controller, r.method, r.law, "yes" if r.stable else "NO", r.gain_margin_db,
                  r.phase_margin_deg, r.disk_margin, r.overshoot_pct, r.settling_time,
                  "pass" if r.passed else "FAIL: " + "; ".join(r.failures)] for r in rows]
        click.echo(format_table(["file", "controller", "method", "plant law", "stable", "GM dB", "PM deg", "disk",
                                 "overshoot %", "settle s", "verdict"], table))
    failed = [r for r in rows if not r.passed]
    if failed:
        click.echo(f"{len(failed)} of {len(rows)} checks fall short", err=True)
        sys.exit(EXIT_SHORT)


@cli.command()
@FILE
@click.option("--controller", "names", multiple=True, metavar="NAME", help="Only this controller (repeatable).")
@click.option("--material", type=click.Choice([m.value for m in MaterialKind]), default=None,
              help="Plant law (default: the line's).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@_bad_input
def margins(file: str, names: tuple[str, ...], material: str | None, fmt: str) -> None:
    """Closed-loop poles and loop-at-a-time margins at every actuator (others closed), plus
    the MIMO disk margin, for each controller of FILE."""
    spec = load_design(file)
    chosen = [c for c in spec.controllers if not names or c.name in names]
    if names and len(chosen) != len(set(names)):
        raise click.BadParameter(f"unknown controller among {', '.join(names)}", param_hint="--controller")
    out, rows = [], []
    for settings in chosen:
        ctrl = design_controller(settings, spec.line)
        rep = loop_report(ctrl, spec.line, material)
        for a in rep.actuators:
            m = a.margins
            rows.append([ctrl.name, a.input, "yes" if rep.stable else "NO", m.gain_margin_db, m.phase_margin_deg,
                         m.delay_margin, m.crossover, a.disk_margin])
            out.append({"controller": ctrl.name, "input": a.input, "stable": rep.stable,
                        "gain_margin_db": m.gain_margin_db, "phase_margin_deg": m.phase_margin_deg,
                        "delay_margin_s": m.delay_margin, "crossover_rad_s": m.crossover,
                        "disk_margin": a.disk_margin, "mimo_disk_margin": rep.disk_margin,
                        "disk_method": rep.disk_method})
        rows.append([ctrl.name, "(all inputs)", "yes" if rep.stable else "NO", None, None, None, None, rep.disk_margin])
    if fmt == "json":
        click.echo(_json.dumps(out, indent=1))
    else:
        click.echo(format_table(["controller", "loop broken at", "stable", "GM dB", "PM deg", "delay s", "wc rad/s",
                                 "disk"], rows))


@cli.command("simulate")
@FILE
@click.option("--controller", "name", required=True, help="Controller to run.")
@click.option("--gains", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Run the controller of this gain file instead of a fresh design.")
@click.option("--scenario", default="default", show_default=True,
              help=f"Built-in ({', '.join(k.value for k in ScenarioKind)}) or a name from FILE's scenarios.")
@click.option("--material", type=click.Choice([m.value for m in MaterialKind]), default=None,
              help="Plant law (default: the line's).")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), default=None, help="Simulated time, s.")
@click.option("--engine", type=click.Choice([e.value for e in Engine]), default=Engine.AUTO.value, show_default=True,
              help="compiled (PI, LQR), python (any controller; the reference), or auto.")
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Folder for run.csv and run.json.")
@_bad_input
def simulate_cmd(file: str, name: str, gains: str | None, scenario: str, material: str | None,
                 duration: float | None, engine: str, output: str | None) -> None:
    """Run a controller on the nonlinear plant of FILE through a scenario (default: a setpoint
    step in every tension zone, then a line-speed ramp) and print its metrics."""
    spec = load_design(file)
    try:
        settings = spec.controller(name)
    except KeyError as exc:
        raise click.BadParameter(str(exc.args[0]), param_hint="--controller")
    ctrl = load_gains(gains, spec.line, name) if gains else design_controller(settings, spec.line)
    try:
        run = find_scenario(scenario, spec.line, spec.scenarios, duration)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    try:
        res = simulate(spec.line, ctrl, run, material=material, engine=engine)
    except ValueError as exc:
        if Engine(engine) is not Engine.COMPILED:
            raise
        raise click.BadParameter(str(exc), param_hint="--engine")
    rows = [[z, m["iae"], m["peak_deviation_pct"], m["overshoot_pct"], m["settling_time"], m["peak_torque"],
             m["elastodynamic_ratio"]] for z, m in res.metrics.items()]
    click.echo(f"{spec.line.name} / {ctrl.name} / {res.meta['scenario']} on the {res.meta['plant_material']} plant: "
               f"status {res.status}, {len(res.events)} event(s), {res.counters['wall_time']:.2f} s wall "
               f"({res.meta['engine']} engine)")
    click.echo(format_table(["zone", "IAE N s", "peak dev %", "overshoot %", "settle s", "peak torque",
                             "elastodyn./t"], rows))
    for e in res.events[:20]:
        click.echo(f"  t = {e.time:.3f} s  {e.kind}: {e.detail}")
    if output:
        csv_path, json_path = res.save(output)
        click.echo(f"wrote {csv_path} and {json_path}")


@cli.command()
@FILE
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=str), required=True,
              help="Folder to write the report into (index.md and its files).")
@click.option("--quick", is_flag=True, help="Shorter runs and a 3-point sweep.")
@_bad_input
def report(file: str, output: str, quick: bool) -> None:
    """The main job: parameters, linear model, gains, margins, Bode and step comparisons,
    nonlinear verification and the strain sweep of FILE, tied together by OUTPUT/index.md."""
    bar = {"obj": None}

    def progress(stage: str, done: int, total: int) -> None:
        if bar["obj"] is None:
            bar["obj"] = click.progressbar(length=total, label="strain sweep", file=sys.stderr)
            bar["obj"].__enter__()
        bar["obj"].update(1)
        if done == total:
            bar["obj"].__exit__(None, None, None)

    index = make_report(file, output, quick=quick, progress=progress)
    click.echo(f"wrote {index}")


@cli.command()
@FILE
@click.option("--controller", "names", multiple=True, metavar="NAME", help="Controllers to overlay (default: all).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True, help="PNG file.")
@_bad_input
def bode(file: str, names: tuple[str, ...], output: str) -> None:
    """Bode comparison: per tension zone L, S, T and disturbance -> tension, controllers
    overlaid, Neo-Hookean (solid) and Hookean (dashed) plants."""
    spec = load_design(file)
    chosen = [design_controller(c, spec.line) for c in spec.controllers if not names or c.name in names]
    if not chosen:
        raise click.BadParameter("no such controller in the design file", param_hint="--controller")
    bode_figure(chosen, spec.line, output)
    click.echo(f"wrote {output}")


@cli.command()
@FILE
@click.option("--controller", "names", multiple=True, metavar="NAME", help="Controllers to overlay (default: all).")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), default=5.0, show_default=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True, help="PNG file.")
@_bad_input
def step(file: str, names: tuple[str, ...], duration: float, output: str) -> None:
    """Setpoint step in every tension zone on the linear model and on the nonlinear plant."""
    spec = load_design(file)
    chosen = [design_controller(c, spec.line) for c in spec.controllers if not names or c.name in names]
    if not chosen:
        raise click.BadParameter("no such controller in the design file", param_hint="--controller")
    sc = builtin_scenario("setpoint-step", spec.line, duration=duration)
    runs = {c.name: (simulate(spec.line, c, sc), simulate_linear(spec.line, c, sc)) for c in chosen}
    step_figure(runs, spec.line, output)
    click.echo(f"wrote {output}")


@cli.command()
@click.option("--quick", is_flag=True, help="Short runs and small sizes (a smoke test, not a measurement).")
@click.option("--only", type=click.Choice(["nonlinear-closed-loop", "scaling", "mpc-step", "design-at-scale"]),
              default=None, help="Run one benchmark.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Also write the results as a JSON list (name, value, unit, baseline, ratio, goal, met).")
def bench(quick: bool, only: str | None, json_path: str | None) -> None:
    """Benchmarks against the tools a user would pick instead, side by side in one process:
    the nonlinear closed loop against python-control, scaling with line length, the MPC step
    against cvxpy, and design at scale.  Each figure with its baseline, ratio and goal."""
    results = run_benchmarks(quick=quick, only=only)
    rows = [[r.name, r.value, r.unit, r.baseline, r.ratio, r.goal, "met" if r.met else "NOT met"] for r in results]
    click.echo(format_table(["benchmark", "value", "unit", "baseline", "ratio", "goal", ""], rows))
    for r in results:
        if r.detail:
            click.echo(f"  {r.name}: {r.detail}")
    if json_path:
        Path(json_path).write_text(_json.dumps([r.as_dict() for r in results], indent=1) + "\n")
        click.echo(f"wrote {json_path}")


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="tensionctl")


if __name__ == "__main__":  # pragma: no cover
    main()
