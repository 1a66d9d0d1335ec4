"""The ``tensionctl`` command line: parse, load, call the library, print, exit.

Exit codes: 0 success, 2 bad input (invalid file, unphysical line, bad option), with a
one-line message on standard error and never a traceback.  Every option is checked before any
work starts: numbers are finite and in range (:class:`FiniteFloat`), output files go to an
existing, writable folder, figures have a format matplotlib writes (:class:`OutputFile`),
output folders can be created (:class:`OutputDir`), controller names exist in the file.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import sys
from pathlib import Path
from typing import Any, Callable

import click
import yaml

from ._version import __version__
from .analysis.loops import loop_report
from .design import DesignError, load_design, load_gains, write_gains
from .design.base import design_error_in_file
from .design.settings import Design
from .analysis.plots import bode_figure, step_figure
from .studies.bench import BENCHMARKS, run_benchmarks
from .studies.plot_run import SETTLING_BAND_PCT, load_run, run_data, run_figure
from .studies.report import make_report
from .studies.show import design_summary, summary_text
from .verify import Engine, ScenarioKind, builtin_scenario, simulate, simulate_linear
from .verify.scenarios import MAX_DURATION, find_scenario, scenarios_from
from .verify.simulate import MAX_STEPS, MAX_STEPS_PYTHON, SimulationLimitError, plan_run
from .verify.requirements import requirements_from
from .verify.envelope import envelope_from, envelope_points
from .verify.metrics import words
from .studies.montecarlo import DEFAULT_CHUNK, Engine as SweepEngine, SweepError, load_sweep_design, run_sweep
from .verify.uncertainty import MAX_SAMPLES as MAX_SWEEP_SAMPLES, uncertainty_from
from .studies.tune import DEFAULT_EVALUATIONS, controller_for, tune_design_controller
from .studies.check import CHECK_HEADERS, check_file, check_table
from .errors import LineError, LineFileError, OperatingPointError, ScalingError
from .linefile import load_line
from .operating import operating_point
from .scaling import scaled_parameters
from . import _json, linear
from . import progress as _progress
from .analysis import kappa_figure, kappa_table
from .linear import Form, export
from .line import Transport
from .materials import MaterialKind
from .tables import format_table, params_data, params_text

EXIT_BAD_INPUT = 2


def _design_error(exc: DesignError, file: str | None) -> str:
    """A design error raised inside a command on ``file`` (the report's designs, for one) as
    ``FILE: controllers[k].FIELD: problem``: the controller is found in the file by its name."""
    if file is None:
        return str(exc)
    if exc.controller:
        try:
            names = [c.name for c in load_design(file).controllers]
        except (LineError, OSError):
            names = []
        if exc.controller in names:
            return str(design_error_in_file(exc, file, names.index(exc.controller)))
    return f"{file}: {exc}"


def _bad_input(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn tensionctl's input errors into one line on standard error and exit status 2:
    file errors (the file and field path), design errors (the file and the controller's field),
    runs refused by the simulator's caps, and files that cannot be written."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        file = kwargs.get("file")
        try:
            return func(*args, **kwargs)
        except DesignError as exc:
            message = _design_error(exc, file)
        except SimulationLimitError as exc:
            message = f"{file}: {exc}" if file else str(exc)
        except LineError as exc:
            message = str(exc)
        except (OperatingPointError, ScalingError) as exc:  # about the file's line: name the file
            message = str(exc) if file is None or str(exc).startswith(f"{file}:") else f"{file}: {exc}"
        except OSError as exc:  # a file that could not be written (or read) after all: disk full, permissions
            where = exc.filename if exc.filename is not None else (file or "output")
            message = f"{where}: {exc.strerror or exc}"
        click.echo(f"error: {message}", err=True)
        sys.exit(EXIT_BAD_INPUT)

    return wrapper


def _quiet_option(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--quiet`` to a command that takes more than a couple of seconds: without it the
    command runs with progress on (:func:`tensionctl.progress.scope`), which shows on standard
    error when that is a terminal (or ``TENSIONCTL_PROGRESS=always``), never on standard output."""

    @functools.wraps(func)
    def wrapper(*args: Any, quiet: bool = False, **kwargs: Any) -> Any:
        with _progress.scope(not quiet):
            return func(*args, **kwargs)

    return click.option("--quiet", is_flag=True,
                        help="No progress on standard error (shown only on a terminal anyway).")(wrapper)


# ------------------------------------------------------------------ option types


class FiniteFloat(click.FloatRange):
    """A float option that must be finite (click's FloatRange lets ``nan`` and ``inf`` through)
    and, optionally, in a range; a bad value is a usage error (exit 2)."""

    name = "number"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        x = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(x):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(x, param, ctx)


def _figure_formats() -> dict[str, str]:
    """File extensions matplotlib writes here (pgf only where its TeX program is installed)."""
    from matplotlib import rcParams
    from matplotlib.backend_bases import FigureCanvasBase

    formats = dict(FigureCanvasBase.get_supported_filetypes())
    if "pgf" in formats and shutil.which(rcParams["pgf.texsystem"]) is None:
        del formats["pgf"]
    return formats


def _writable_folder(folder: Path, what: str) -> str | None:
    """Why ``folder`` cannot take a new file, or None."""
    if not folder.exists():
        return f"{what} folder {str(folder)!r} does not exist"
    if not folder.is_dir():
        return f"{what} folder {str(folder)!r} is a file, not a folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"{what} folder {str(folder)!r} is not writable"
    return None


class OutputFile(click.Path):
    """A file to write: its folder exists and is writable, it is not a folder itself, and, for
    a figure (``figure=True``), its extension is a format matplotlib writes."""

    def __init__(self, figure: bool = False) -> None:
        super().__init__(dir_okay=False, path_type=str)
        self.figure = figure

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        text = super().convert(value, param, ctx)
        path = Path(text)
        if text == "" or text.endswith(("/", os.sep)) or path.is_dir():
            self.fail(f"{text!r} is a folder; give a file name", param, ctx)
        why = _writable_folder(path.parent, "its")
        if why is None and path.exists() and not os.access(path, os.W_OK):
            why = "the file exists and is not writable"
        if why:
            self.fail(f"cannot write {text!r}: {why}", param, ctx)
        if self.figure:
            formats = _figure_formats()
            ext = path.suffix[1:].lower()
            if ext not in formats:
                got = f"'.{ext}'" if ext else "no extension"
                self.fail(f"{text!r}: the figure format comes from the file's extension, and {got} is not one "
                          f"matplotlib writes here; use one of {', '.join('.' + f for f in sorted(formats))}",
                          param, ctx)
        return text


class OutputDir(click.Path):
    """A folder to write into, created if missing (with its parents): it is a folder if it exists,
    and else its nearest existing parent is a writable folder."""

    def __init__(self) -> None:
        super().__init__(file_okay=False, path_type=str)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        text = super().convert(value, param, ctx)
        path = Path(text)
        if path.exists():
            why = _writable_folder(path, "the")
        else:
            parent = path.parent
            while not parent.exists() and parent != parent.parent:
                parent = parent.parent
            why = _writable_folder(parent, "its parent")
        if why:
            self.fail(f"cannot write into {text!r}: {why}", param, ctx)
        return text


MAX_POINTS = 10_000
"""Most points of a kappa table."""

STRAIN_RANGE = (1e-8, 10.0)
"""Strains the kappa table covers: from 1e-8 (below it λ - 1/λ² loses its digits) to 1000 %."""

T_REF_RANGE = (1e-6, 1e9)
"""Reference tensions ``params --t-ref`` takes, N (the scaled values stay far from overflow)."""

V_REF_RANGE = (1e-6, 1e4)
"""Reference speeds ``params --v-ref`` takes, m/s."""


def _duration_option(default: float | None, help: str) -> Callable[..., Any]:
    return click.option("--duration", type=FiniteFloat(min=0, min_open=True, max=MAX_DURATION), default=default,
                        show_default=default is not None, help=help + f" (at most {MAX_DURATION:g} s)")


MAX_STEPS_OPTION = click.option(
    "--max-steps", type=click.IntRange(min=1, max=10**12), default=None,
    help=f"Cap on a run's RK4 steps (a tenth of it on controller samples; default {MAX_STEPS:.0e} compiled, "
         f"{MAX_STEPS_PYTHON:.0e} on the python engine and for MPC); a longer run is refused before it starts.")


def _python_engine(settings: Any, engine: str) -> bool:
    """Whether a controller with these settings runs on the python engine (its default cap)."""
    from ._jit import available

    return Engine(engine) is Engine.PYTHON or settings.method.value == "mpc" or not available()


def _chosen(spec: Design, names: tuple[str, ...], file: str) -> list[tuple[int, Any]]:
    """``(index in the file, settings)`` of the controllers ``names`` (every one for none), in the
    order given; any unknown name is a usage error naming it and listing the known ones."""
    known = [c.name for c in spec.controllers]
    if not known:
        raise LineFileError(file, "controllers", "the design file has no controllers")
    missing = list(dict.fromkeys(n for n in names if n not in known))
    if missing:
        which = f"controller {missing[0]!r}" if len(missing) == 1 else \
            "controllers " + ", ".join(repr(n) for n in missing)
        raise click.BadParameter(f"no {which} in {file}; controllers: {', '.join(known)}", param_hint="--controller")
    order = list(dict.fromkeys(names)) if names else known
    return [(known.index(n), spec.controllers[known.index(n)]) for n in order]


def _design_all(spec: Design, chosen: list[tuple[int, Any]], file: str) -> list[Any]:
    """Design (or, ``tune: true``, tune) the chosen controllers; a design that cannot be met
    names the file and the field."""
    return [controller_for(spec, settings, k, file)[0] for k, settings in chosen]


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
@click.option("--t-ref", type=FiniteFloat(*T_REF_RANGE), default=None,
              help=f"Reference tension in N, {T_REF_RANGE[0]:g} to {T_REF_RANGE[1]:g} (default: largest setpoint).")
@click.option("--v-ref", type=FiniteFloat(*V_REF_RANGE), default=None,
              help=f"Reference speed in m/s, {V_REF_RANGE[0]:g} to {V_REF_RANGE[1]:g} (default: line speed).")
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
    except ValueError as exc:  # a reference tension too small for this web to stretch in double precision
        if t_ref is None or isinstance(exc, LineError):
            raise
        raise click.BadParameter(f"{t_ref:g} N is too small a reference tension for this web: its stretch is "
                                 f"1 to double precision ({exc})", param_hint="--t-ref") from None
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
            envelope_points(line, envelope_from(spec.envelope))
            scenarios = scenarios_from(spec.scenarios, line)
            if spec.uncertainty is not None:
                uncertainty_from(spec.uncertainty, line)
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


def _radii(ctx: click.Context, param: click.Parameter, values: tuple[str, ...]) -> dict[str, float]:
    """``--radius ROLL=R`` options as a mapping: R a positive finite number of metres, each roll once
    (whether R lies between the roll's core and full radius is checked against the line)."""
    out: dict[str, float] = {}
    for item in values:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            R = float(value)
        except ValueError:
            raise click.BadParameter(f"expected ROLL=RADIUS in m, e.g. unwind=0.05 (got {item!r})") from None
        if not (math.isfinite(R) and R > 0):
            raise click.BadParameter(f"the radius of {name!r} must be a positive finite number of m (got {value!r})")
        if name in out:
            raise click.BadParameter(f"roll {name!r} is given twice")
        out[name] = R
    return out


@cli.command()
@FILE
@click.option("--form", type=click.Choice([f.value for f in Form]), default="exact", show_default=True,
              help="exact: Jacobian of the nonlinear plant; seed: the paper's Eqs. 28-31.")
@click.option("--material", type=click.Choice([m.value for m in MaterialKind]), default=None,
              help="Law whose stiffness the model uses (default: the line's).")
@click.option("--scaled", is_flag=True, help="States in the paper's scaled variables (t/t_ref, v/v_ref).")
@click.option("--radius", "radius", multiple=True, metavar="ROLL=R", callback=_radii,
              help="Freeze a roll at radius R in m (repeatable; default: the line's radii).")
@click.option("--format", "fmt", type=click.Choice(["table", "json", "yaml", "mat"]), default="table",
              show_default=True, help="Output format; mat needs -o.")
@click.option("-o", "--output", type=OutputFile(), default=None,
              help="Write to this file instead of standard output.")
@_bad_input
def linearize(file: str, form: str, material: str | None, scaled: bool, radius: dict[str, float], fmt: str,
              output: str | None) -> None:
    """Linear model of FILE around its operating point, per zone and assembled.

    JSON, YAML and .mat carry states, inputs, outputs, A, B, C, D of the explicit state
    space and each zone's M, C, B, couplings and signal names.
    """
    if fmt == "mat" and output is None:
        raise click.UsageError("--format mat writes a binary file: give -o OUT.mat")
    line = load_line(file)
    try:
        model = linear.linearize(line, form=form, material=material, scaled=scaled, radius=radius)
    except LineError as exc:
        if exc.path == "radius" or exc.path.startswith("radius."):
            raise click.BadParameter(exc.problem, param_hint="--radius") from None
        raise LineFileError(file, exc.path, exc.problem) from None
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
@click.option("--strain-min", type=FiniteFloat(*STRAIN_RANGE), default=1e-4, show_default=True,
              help=f"Smallest strain ({STRAIN_RANGE[0]:g} to {STRAIN_RANGE[1]:g}).")
@click.option("--strain-max", type=FiniteFloat(*STRAIN_RANGE), default=1.0, show_default=True,
              help=f"Largest strain ({STRAIN_RANGE[0]:g} to {STRAIN_RANGE[1]:g}).")
@click.option("-n", "--points", type=click.IntRange(min=2, max=MAX_POINTS), default=13, show_default=True)
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@click.option("-o", "--output", type=OutputFile(figure=True), default=None,
              help="Write the figure instead of the table (format from the extension: .png, .pdf, .svg, ...).")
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
@click.option("-o", "--output", type=OutputFile(), required=True, help="Gain file to write (YAML).")
@_bad_input
def design(file: str, names: tuple[str, ...], output: str) -> None:
    """Design the controllers of FILE and write their gains as a versioned YAML gain file.

    The gain file carries the line's fingerprint; tensionctl.load_gains refuses it for a line
    with other parameters.
    """
    spec = load_design(file)
    if not spec.controllers:
        raise LineFileError(file, "controllers", "the design file has no controllers to design")
    built, tuning = [], {}
    for k, settings in _chosen(spec, names, file):
        c, res = controller_for(spec, settings, k, file)
        built.append(c)
        if res is not None:
            tuning[c.name] = res.as_dict()
    write_gains(built, spec.line, output, tuning)
    for c in built:
        click.echo(f"{c.name}: {c.settings.method.value}, {c.material.value}, "
                   f"sample time {c.sample_time if c.sample_time else 'continuous'}")
        for w in c.warnings:
            click.echo(f"{file}: controller {c.name!r}: warning: {w}", err=True)
    click.echo(f"wrote {output}")


EXIT_SHORT = 1


@cli.command()
@FILE
@click.option("--controller", "name", required=True, help="Controller to tune.")
@click.option("-o", "--output", type=OutputFile(), default=None, help="Gain file to write (YAML) with the tuned gains.")
@click.option("--max-evaluations", type=click.IntRange(min=1, max=100_000), default=DEFAULT_EVALUATIONS,
              show_default=True, help="Largest number of candidate controllers evaluated.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@click.option("--sweep", "sweep_dir", type=click.Path(file_okay=False), default=None,
              help="A Monte Carlo sweep's folder of FILE (tensionctl sweep -o DIR): its worst points are held as "
                   "envelope points too.")
@click.option("--worst", type=click.IntRange(min=1, max=1000), default=5, show_default=True,
              help="How many of the sweep's worst points (with --sweep).")
@_quiet_option
@_bad_input
def tune(file: str, name: str, output: str | None, max_evaluations: int, fmt: str, sweep_dir: str | None,
         worst: int) -> None:
    """Tune a controller of FILE to the file's requirements over its envelope and plant forms.

    Hard goals: stability, gain, phase, disk and delay margins, closed-loop tension bandwidth and
    the nonlinear setpoint step, at every envelope point and plant form; soft goal: the smallest
    closed-loop tension bandwidth.  Prints the recipe's and the tuned worst goal, which goal
    binds and where, and the controller entry that reproduces the tuned design (paste it into
    FILE).  With --sweep DIR the sweep's worst points (by status, then those missing a requirement,
    then IAE) are envelope points too.  Exit 0 when every hard goal is met, 1 when not (the best
    gains are still written).
    """
    import yaml

    spec = load_design(file)
    _chosen(spec, (name,), file)
    extra = []
    if sweep_dir is not None:
        from .studies.montecarlo import load_sweep_design
        from .studies.montecarlo_folder import read_sweep_folder, worst_envelope_points

        sd = load_sweep_design(file)
        extra = worst_envelope_points(read_sweep_folder(sweep_dir, sd), sd, worst)
    res = tune_design_controller(spec, name, max_evaluations=max_evaluations, progress=_progress.active(),
                                 extra_points=extra)
    entry = res.settings.model_dump(mode="json", exclude_defaults=True)
    entry = {"name": res.settings.name, "method": res.settings.method.value, **entry}
    if output:
        write_gains([res.controller], spec.line, output, {res.controller.name: res.as_dict()})
    if fmt == "json":
        click.echo(_json.dumps(dict(res.as_dict(), settings=entry, gain_file=output), indent=1))
    else:
        click.echo(f"{spec.line.name} / {name}: {'every hard goal met' if res.met else 'NOT every hard goal met'} "
                   f"over {res.points} envelope point(s) x {res.forms} plant form(s), {res.evaluations} evaluations, "
                   f"{res.wall_time:.1f} s")
        if extra:
            click.echo(f"  {len(extra)} of the envelope points are the sweep's worst ({sweep_dir}): "
                       + "; ".join(p.label for p in extra))
        click.echo(f"  recipe: worst goal {res.recipe.value:+.3f}, {res.recipe.what}: {res.recipe.detail}")
        click.echo(f"  tuned:  worst goal {res.worst.value:+.3f}, {res.worst.what}: {res.worst.detail}")
        if res.soft == res.soft:
            click.echo(f"  smallest closed-loop tension bandwidth: {res.soft:.3g} rad/s")
        click.echo("  the tuned controller entry:")
        click.echo("    - " + yaml.safe_dump(entry, default_flow_style=True, width=10_000).strip())
        if output:
            click.echo(f"wrote {output}")
    if not res.met:
        raise SystemExit(EXIT_SHORT)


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
@_quiet_option
@_bad_input
def check(paths: tuple[str, ...], gains: str | None, fmt: str) -> None:
    """Design each controller of each design file (a folder: its *.yaml), compute closed-loop
    stability and margins on the plant of each material law, and compare with the file's
    requirements.  Exit status 1 if anything falls short, 2 for bad input."""
    reports = [check_file(f, gains, progress=_progress.active()) for f in _design_files(paths)]
    rows = [r for rep in reports for r in rep.rows]
    skipped = [(rep.file, name, why) for rep in reports for name, why in rep.skipped]
    if fmt == "json":
        click.echo(_json.dumps({"passed": all(r.passed for r in rows), "checks": [r.as_dict() for r in rows],
                               "skipped": [{"file": f, "controller": n, "reason": why} for f, n, why in skipped]},
                               indent=1))
    else:
        click.echo(format_table(list(CHECK_HEADERS), check_table(rows)))
        for f, n, why in skipped:
            click.echo(f"skipped {Path(f).name} {n}: {why}")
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
    out, rows = [], []
    for k, settings in _chosen(spec, names, file):
        ctrl = controller_for(spec, settings, k, file)[0]
        rep = loop_report(ctrl, spec.line, material)
        for a in rep.actuators:
            m = a.margins
            rows.append([ctrl.name, a.input, "yes" if rep.stable else "NO", m.gain_margin_db, m.gm_frequency,
                         m.phase_margin_deg, m.pm_frequency, m.delay_margin,
                         m.delay_margin_samples if rep.dt else None, a.disk_margin])
            out.append({"controller": ctrl.name, "stable": rep.stable, **a.as_dict(),
                        "mimo_disk_margin": rep.disk_margin, "disk_method": rep.disk_method,
                        "sample_time_s": rep.dt})
        rows.append([ctrl.name, f"(all inputs, {rep.disk_method})", "yes" if rep.stable else "NO", None, None, None,
                     None, None, None, rep.disk_margin])
    if fmt == "json":
        click.echo(_json.dumps(out, indent=1))
    else:
        click.echo(format_table(["controller", "loop broken at", "stable", "GM dB", "at rad/s", "PM deg", "at rad/s",
                                 "delay s", "delay samples", "disk"], rows))


@cli.command("simulate")
@FILE
@click.option("--controller", "name", required=True, help="Controller to run.")
@click.option("--gains", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Run the controller of this gain file instead of a fresh design.")
@click.option("--scenario", default="default", show_default=True,
              help=f"Built-in ({', '.join(k.value for k in ScenarioKind)}) or a name from FILE's scenarios.")
@click.option("--material", type=click.Choice([m.value for m in MaterialKind]), default=None,
              help="Plant law (default: the line's).")
@_duration_option(None, "Simulated time, s (default: the scenario's).")
@click.option("--engine", type=click.Choice([e.value for e in Engine]), default=Engine.AUTO.value, show_default=True,
              help="compiled (PI, LQR), python (any controller; the reference), or auto.")
@MAX_STEPS_OPTION
@click.option("-o", "--output", type=OutputDir(), default=None,
              help="Folder for run.csv and run.json (created if missing); `tensionctl plot DIR` draws it.")
@click.option("--plot", "plot_path", is_flag=False, flag_value="", default=None, metavar="[PATH]",
              help="Also draw the run (as `tensionctl plot` does) into PATH (format from the extension); "
                   "without PATH: DIR/run.png with -o, else simulate-<controller>-<scenario>.png here.")
@_quiet_option
@_bad_input
def simulate_cmd(file: str, name: str, gains: str | None, scenario: str, material: str | None,
                 duration: float | None, engine: str, max_steps: int | None, output: str | None,
                 plot_path: str | None) -> None:
    """Run a controller on the nonlinear plant of FILE through a scenario (default: a setpoint
    step in every tension zone, then a line-speed ramp) and print its metrics."""
    spec = load_design(file)
    [(k, settings)] = _chosen(spec, (name,), file)
    try:
        step_req = requirements_from(spec).for_controller(name).step
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    try:
        run = find_scenario(scenario, spec.line, spec.scenarios, duration)
    except LineError as exc:
        if exc.path == "scenario":  # not a scenario of the file nor a built-in one
            raise click.BadParameter(exc.problem, param_hint="--scenario") from None
        raise LineFileError(file, exc.path, exc.problem) from None
    if plot_path is not None:  # checked as -o's figure files are, before any work
        if plot_path == "" and output:
            plot_path = str(Path(output) / "run.png")  # the folder -o creates (OutputDir checked it)
        else:
            plot_path = plot_path or f"simulate-{name}-{run.name}.png"
            plot_param = next(p for p in click.get_current_context().command.params if p.name == "plot_path")
            plot_path = OutputFile(figure=True).convert(plot_path, plot_param, click.get_current_context())
    if Engine(engine) is Engine.COMPILED and settings.method.value == "mpc":
        raise click.BadParameter(f"controller {name!r} is an MPC, which has no compiled step; use --engine python "
                                 "or auto", param_hint="--engine")
    try:  # the run's size is known from the settings: refuse a run beyond the caps before designing
        plan_run(spec.line, run, settings.sample_time or 1e-3, material=material, max_steps=max_steps,
                 python=_python_engine(settings, engine))
    except SimulationLimitError as exc:
        raise LineFileError(file, _scenario_path(spec, run.name), str(exc)) from None
    ctrl = load_gains(gains, spec.line, name) if gains else controller_for(spec, settings, k, file)[0]
    try:
        res = simulate(spec.line, ctrl, run, material=material, engine=engine, max_steps=max_steps)
    except ValueError as exc:
        if Engine(engine) is not Engine.COMPILED or isinstance(exc, LineError):
            raise
        raise click.BadParameter(str(exc), param_hint="--engine")
    rows = [[z, m["iae"], words(m["overshoot_pct"]), words(m["settling_time"], "settling"),
             words(m["ramp_deviation_pct"]), words(m["peak_deviation_pct"]), m["peak_torque"],
             m["elastodynamic_ratio"]] for z, m in res.metrics.items()]
    click.echo(f"{spec.line.name} / {ctrl.name} / {res.meta['scenario']} on the {res.meta['plant_material']} plant: "
               f"status {res.status}, {len(res.events)} event(s), {res.counters['wall_time']:.2f} s wall "
               f"({res.meta['engine']} engine)")
    click.echo(format_table(["zone", "IAE N s", "overshoot %", "settle s", "ramp dev %", "regulation dev %", "peak input",
                             "elastodyn./t"], rows))
    if res.eccentric:  # an eccentric roll: each span's tension ripple at its rotation frequency
        ecc = run.eccentric
        m0 = next(iter(res.eccentric.values()))
        click.echo(f"eccentric {ecc.roller}: e = {ecc.eccentricity * 1e3:g} mm, {m0['rotation_hz']:.4g} Hz, ripple "
                   f"fitted over {m0['revolutions']:g} whole revolutions of the run's second half")
        click.echo(format_table(["span", "ripple N", "ripple %"],
                                [[s, m["ripple_N"], m["ripple_pct"]] for s, m in res.eccentric.items()]))
    for e in res.events[:20]:
        click.echo(f"  t = {e.time:.3f} s  {e.kind}: {e.detail}")
    if step_req is not None:  # what the plot draws as the step's limits
        res.meta["requirements"] = {"overshoot_pct": step_req.overshoot_pct, "settling_time": step_req.settling_time,
                                    "settling_band_pct": SETTLING_BAND_PCT}
    if output:
        csv_path, json_path = res.save(output)
        click.echo(f"wrote {csv_path} and {json_path}")
    if plot_path is not None:
        click.echo(f"wrote {run_figure(run_data(res), plot_path)}")


def _scenario_path(spec: Design, name: str) -> str:
    """Field path of the design file's scenario ``name`` (``scenarios[i]``), "" for a built-in one."""
    raw = spec.scenarios if isinstance(spec.scenarios, list) else []
    for i, entry in enumerate(raw):
        if isinstance(entry, dict) and entry.get("name") == name:
            return f"scenarios[{i}]"
    return ""


@cli.command()
@click.argument("run_dir", metavar="RUN", type=click.Path(path_type=str))
@click.option("-o", "--output", type=OutputFile(figure=True), default=None,
              help="Figure file (format from the extension: .png, .pdf, .svg, ...; default: the run's CSV as .png).")
@click.option("--start", type=FiniteFloat(min=0), default=None, help="Draw from this time on, s (default: the start).")
@click.option("--end", type=FiniteFloat(min=0), default=None, help="Draw up to this time, s (default: the end).")
@_bad_input
def plot(run_dir: str, output: str | None, start: float | None, end: float | None) -> None:
    """Plot a run: RUN is the folder `tensionctl simulate -o DIR` wrote (run.csv, run.json), or
    one run's .csv or .json (a report's runs/<scenario>-<controller>.csv).

    On one time axis: span tensions with their setpoints, the settling band and the overshoot
    limit of the last setpoint change (from the design file's step requirements); roller surface
    speeds with the line speed; motor torques with their limits; roll radii.
    """
    if start is not None and end is not None and not start < end:
        raise click.BadParameter("must be below --end", param_hint="--start")
    run = load_run(run_dir)
    try:
        run.window(start, end)  # a window with no samples is a bad option, found before drawing
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--start/--end") from None
    path = output if output is not None else str(Path(run.source).with_suffix(".png"))
    click.echo(f"wrote {run_figure(run, path, start=start, end=end)}")


@cli.command()
@FILE
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True,
              help="Text tables for people, JSON for machines.")
@_bad_input
def show(file: str, fmt: str) -> None:
    """List what the design (or line) file FILE holds: its zones, controllers (method and the
    settings the file gives), requirements in force and scenarios.  Nothing is designed."""
    summary = design_summary(load_design(file), file)
    if fmt == "json":
        click.echo(_json.dumps(summary, indent=1))
    else:
        click.echo(summary_text(summary))


@cli.command()
@FILE
@click.option("-o", "--output", type=OutputDir(), required=True,
              help="Folder to write the report into (index.md and its files; created if missing).")
@click.option("--quick", is_flag=True, help="Shorter runs and a 3-point sweep.")
@click.option("--sweep", "sweep_dir", type=click.Path(file_okay=False), default=None,
              help="A Monte Carlo sweep's folder of FILE (tensionctl sweep -o DIR) to report on too: yield, worst "
                   "points, the parameters that matter, its figures.")
@_quiet_option
@_bad_input
def report(file: str, output: str, quick: bool, sweep_dir: str | None) -> None:
    """The main job: parameters, linear model, gains, margins, Bode and step comparisons,
    nonlinear verification and the strain sweep of FILE, tied together by OUTPUT/index.md;
    with --sweep DIR a section on that Monte Carlo sweep of FILE."""
    index = make_report(file, output, quick=quick, progress=_progress.active(), sweep=sweep_dir)
    click.echo(f"wrote {index}")


@cli.command()
@FILE
@click.option("--controller", "names", multiple=True, metavar="NAME", help="Controllers to overlay (default: all).")
@click.option("-o", "--output", type=OutputFile(figure=True), required=True,
              help="Figure file (format from the extension: .png, .pdf, .svg, ...).")
@_bad_input
def bode(file: str, names: tuple[str, ...], output: str) -> None:
    """Bode of every loop at a time (each plant input, others closed): magnitude and phase with
    the gain and phase crossovers and their margins marked, controllers overlaid on the line's own
    plant law; the other law's difference plotted where it exceeds 0.1 dB, else written."""
    spec = load_design(file)
    chosen = _design_all(spec, _chosen(spec, names, file), file)
    bode_figure(chosen, spec.line, output)
    click.echo(f"wrote {output}")


@cli.command()
@FILE
@click.option("--controller", "names", multiple=True, metavar="NAME", help="Controllers to overlay (default: all).")
@_duration_option(5.0, "Simulated time, s")
@MAX_STEPS_OPTION
@click.option("-o", "--output", type=OutputFile(figure=True), required=True,
              help="Figure file (format from the extension: .png, .pdf, .svg, ...).")
@_quiet_option
@_bad_input
def step(file: str, names: tuple[str, ...], duration: float, max_steps: int | None, output: str) -> None:
    """Setpoint step in every tension zone on the linear model and on the nonlinear plant."""
    spec = load_design(file)
    selected = _chosen(spec, names, file)
    sc = builtin_scenario("setpoint-step", spec.line, duration=duration)
    for _, settings in selected:  # each run's size, before designing anything
        Ts = settings.sample_time or 1e-3
        plan_run(spec.line, sc, Ts, max_steps=max_steps, python=_python_engine(settings, Engine.AUTO.value))
        plan_run(spec.line, sc, Ts, max_steps=max_steps, python=True, substeps=1)  # the linear-model run
    chosen = _design_all(spec, selected, file)
    runs = {c.name: (simulate(spec.line, c, sc, max_steps=max_steps),
                     simulate_linear(spec.line, c, sc, max_steps=max_steps)) for c in chosen}
    step_figure(runs, spec.line, output, controllers=chosen)  # limits drawn, window from the loops' crossover
    click.echo(f"wrote {output}")


@cli.command()
@click.option("--quick", is_flag=True, help="Short runs and small sizes (a smoke test, not a measurement).")
@click.option("--only", type=click.Choice(list(BENCHMARKS)), default=None, help="Run one benchmark.")
@click.option("--json", "json_path", type=OutputFile(), default=None,
              help="Also write the results as a JSON list (name, value, unit, baseline, ratio, goal, met).")
@_quiet_option
def bench(quick: bool, only: str | None, json_path: str | None) -> None:
    """Benchmarks against the tools a user would pick instead, side by side in one process:
    the nonlinear closed loop against python-control, scaling with line length, the MPC step
    against cvxpy, design at scale, tuning a PI on a stiff foil line against one full check, and
    the recipe and tuned PI on a corpus of generated lines (about 15 minutes: run only with
    --only tuning-corpus, or in a --quick smoke run).  Each figure with its baseline, ratio and goal."""
    results = run_benchmarks(quick=quick, only=only, progress=_progress.active())
    rows = [[r.name, r.value, r.unit, r.baseline, r.ratio, r.goal, "met" if r.met else "NOT met"] for r in results]
    click.echo(format_table(["benchmark", "value", "unit", "baseline", "ratio", "goal", ""], rows))
    for r in results:
        if r.detail:
            click.echo(f"  {r.name}: {r.detail}")
    if json_path:
        Path(json_path).write_text(_json.dumps([r.as_dict() for r in results], indent=1) + "\n")
        click.echo(f"wrote {json_path}")


def _prefix_option(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """``export --prefix``: an identifier in C and in IEC 61131-3."""
    from .export import check_prefix

    why = None if value is None else check_prefix(value)
    if why:
        raise click.BadParameter(why)
    return value


# ------------------------------------------------------------------ sweep (Monte Carlo)


def _scheduler(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """A Dask scheduler's address: ``tcp://host:port`` (or ``host:port``)."""
    if value is None:
        return None
    text = value if "://" in value else f"tcp://{value}"
    scheme, _, rest = text.partition("://")
    host, _, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls", "ws", "wss", "inproc") or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise click.BadParameter(f"{value!r} is not a scheduler address; expected tcp://HOST:PORT (e.g. "
                                 "tcp://127.0.0.1:8786)")
    return text


@cli.command("sweep", short_help="Monte Carlo robustness sweep over the file's uncertainty section.")
@FILE
@click.option("--controller", "name", required=True, help="Controller to sweep (designed once on the nominal line).")
@click.option("--samples", type=click.IntRange(min=1, max=MAX_SWEEP_SAMPLES), default=100, show_default=True,
              help="Points of the sample (Latin hypercube, or Sobol with uncertainty.method: sobol).")
@click.option("--seed", type=click.IntRange(min=0, max=2**63 - 1), default=0, show_default=True,
              help="Seed of the sample (the same seed and file give the same points).")
@click.option("--scenario", "scenarios", multiple=True, metavar="NAME",
              help=f"Scenario every point runs (repeat for several; default: default). Built-in "
                   f"({', '.join(k.value for k in ScenarioKind)}) or a name from FILE's scenarios.")
@_duration_option(None, "Every scenario's simulated time, s (default: each scenario's own).")
@click.option("--workers", type=click.IntRange(min=0, max=1024), default=None,
              help="Workers of the local Dask cluster (default: this machine's cores; 0: no Dask, this process).")
@click.option("--scheduler", callback=_scheduler, default=None, metavar="ADDRESS",
              help="An existing Dask cluster's scheduler (tcp://host:8786) instead of a local cluster; its "
                   "workers need tensionctl installed.")
@click.option("--margins", is_flag=True, help="Also the linear margins (GM, PM, disk) at every point.")
@click.option("--chunk", type=click.IntRange(min=1, max=100_000), default=DEFAULT_CHUNK, show_default=True,
              help="Points per task (the results do not depend on it, but a resume needs the same).")
@click.option("--engine", "sweep_engine", type=click.Choice([e.value for e in SweepEngine]),
              default=SweepEngine.AUTO.value, show_default=True,
              help="batched: the batched kernel (PI on elastic webs; refused otherwise); one: one simulator run "
                   "at a time; auto: batched where it can.")
@click.option("-o", "--output", type=OutputDir(), required=True,
              help="Folder for the sweep (created if missing); a sweep interrupted there is resumed.")
@_quiet_option
@_bad_input
def sweep_cmd(file: str, name: str, samples: int, seed: int, scenarios: tuple[str, ...], duration: float | None,
              workers: int | None, scheduler: str | None, margins: bool, chunk: int, sweep_engine: str,
              output: str) -> None:
    """Monte Carlo robustness sweep: the controller NAME, designed once on FILE's line, run on
    the nonlinear plant of lines drawn from FILE's `uncertainty` section (not the strain sweep
    of the report).

    \b
    uncertainty:                      # per parameter exactly one of relative/absolute/range
      web: {youngs_modulus: {relative: "±20 %"}, thickness: {relative: 0.05, distribution: normal}}
      speed: {range: [1.0, 3.0]}      # line speed, m/s
      friction: {relative: 0.5}       # every roller's, each drawn on its own
      rollers: {unwind: {radius: {range: core-to-full}}}
      spans: {s1: {length: {absolute: 0.02}}, s3: {load_cell_gain: {range: [0.97, 1.03]}}}
      load_cell_gain: {relative: 0.02}   # every zone's load cell (reads g t), each on its own

    Also: inertia, torque_gain, span_length, density, width, wound_tension, load_cell_noise.
    The design does not know a load cell's gain; every point's runs and margins see it.
    Each point runs every --scenario; DIR gets samples.parquet and samples.csv (a row per point:
    parameters, status, events, per-zone metrics, margins, whether it meets FILE's
    requirements), summary.json and summary.md (yield, worst points, Spearman rank correlations)
    and yield.png, ecdf.png, influence.png.  `tensionctl report FILE --sweep DIR` reports on it,
    `tensionctl tune FILE --sweep DIR` holds its worst points as envelope points.
    """
    if workers is not None and scheduler is not None:
        raise click.UsageError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    sd = load_sweep_design(file)
    try:
        res = run_sweep(sd, name, output, samples=samples, seed=seed, scenarios=scenarios or ("default",),
                        workers=workers, scheduler=scheduler, margins=margins, chunk=chunk, engine=sweep_engine,
                        duration=duration, progress=_progress.active(None))
    except SweepError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        done = len(list((Path(output) / "chunks").glob("*.parquet"))) if (Path(output) / "chunks").is_dir() else 0
        click.echo(f"interrupted: {done} chunk(s) written to {output}/chunks; run the same command again to resume",
                   err=True)
        sys.exit(130)
    summary = json.loads((Path(output) / "summary.json").read_text())
    lo, hi = summary["yield_95ci"]
    click.echo(f"{summary['samples']} points: yield {100 * summary['yield']:.1f} % (95 % interval {100 * lo:.1f}-"
               f"{100 * hi:.1f} %); " + ", ".join(f"{k} {v}" for k, v in summary["status"].items()))
    click.echo(f"{res.chunks_run} chunks run, {res.chunks_reused} reused, {res.wall_time:.1f} s on "
               f"{res.workers or 'no'} Dask workers; most influential: {', '.join(summary['most_influential'])}")
    click.echo(f"wrote {output}/samples.parquet, samples.csv, summary.json, summary.md, yield.png, ecdf.png, "
               "influence.png")


@cli.command("export")
@FILE
@click.option("--controller", "name", default=None,
              help="Controller to export (PI, LQR, state-space or MPC); required for --format c and st.")
@click.option("--format", "fmt", type=click.Choice(["c", "st", "fmu"]), required=True,
              help="c: C99 header and source (<prefix>.h, <prefix>.c); st: IEC 61131-3 Structured Text, "
                   "one FUNCTION_BLOCK (<prefix>.st); fmu: the line's nonlinear plant as an FMI 2.0 FMU, "
                   "co-simulation and model exchange (<line>.fmu).")
@click.option("--gains", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Export the controller of this gain file instead of a fresh design.")
@click.option("--prefix", default=None, callback=_prefix_option,
              help="Prefix of the C identifiers and the file names, or the function block's name "
                   "(default tc_<controller>).")
@click.option("--real-type", type=click.Choice(["LREAL", "REAL"]), default=None,
              help="Structured Text only: floating-point type (default LREAL, the C code's double).")
@click.option("--qp-iterations", type=click.IntRange(min=1, max=1_000_000), default=None,
              help="MPC only: the QP solver's cap of active-set changes per step (default four times the "
                   "QP's variables, at most the design's max_iter); at the cap the step holds the last input.")
@click.option("-o", "--output", type=OutputDir(), required=True,
              help="Folder for the code and its drive parameter list <prefix>_params.yaml, or for the FMU "
                   "(created if missing).")
@_bad_input
def export_cmd(file: str, name: str | None, fmt: str, gains: str | None, prefix: str | None,
               real_type: str | None, qp_iterations: int | None, output: str) -> None:
    """Write a controller of FILE as code for the drive (C99 or Structured Text) with the same
    arithmetic as its step, and its parameters in drive units (Kp, Tn, the feed-forward's
    torques) next to it; or FILE's line as an FMU.  PI, LQR, state-space and MPC controllers
    export; the MPC's step solves its condensed QP exactly (a dual active-set method, at most
    --qp-iterations active-set changes per step)."""
    from .export import export_controller, refusal

    if real_type is not None and fmt != "st":
        raise click.BadParameter("applies to --format st only", param_hint="--real-type")
    if qp_iterations is not None and fmt == "fmu":
        raise click.BadParameter("applies to --format c and st only (an MPC's code)", param_hint="--qp-iterations")
    if fmt == "fmu":
        for given, option in ((name, "--controller"), (gains, "--gains"), (prefix, "--prefix")):
            if given is not None:
                raise click.BadParameter("applies to --format c and st only (an FMU holds the line, not a "
                                         "controller)", param_hint=option)
        from .export.fmu import export_fmu

        line = load_line(file)
        Path(output).mkdir(parents=True, exist_ok=True)
        res = export_fmu(line, Path(output) / f"{line.name}.fmu")
        how = f"C source and a {res.binary} binary" if res.binary else "C source only (no C compiler found)"
        click.echo(f"wrote {res.path} (FMI 2.0 co-simulation and model exchange, {how}, co-simulation RK4 substep "
                   f"{res.substep:.3g} s)")
        return
    if name is None:
        raise click.UsageError("Missing option '--controller' (required for --format c and st).")
    spec = load_design(file)
    [(k, settings)] = _chosen(spec, (name,), file)
    why = refusal(settings.method.value, settings.sample_time, name)
    if why is not None:  # known from the settings: refused before anything is designed
        raise why
    is_mpc = settings.method.value == "mpc"
    if qp_iterations is not None and not is_mpc:
        raise click.BadParameter(f"applies to an MPC only (controller {name!r} is {settings.method.value})",
                                 param_hint="--qp-iterations")
    if is_mpc and real_type == "REAL":
        raise click.BadParameter("an MPC exports in LREAL only (its QP solver's tolerances are far below REAL's "
                                 "precision)", param_hint="--real-type")
    ctrl = load_gains(gains, spec.line, name) if gains else controller_for(spec, settings, k, file)[0]
    res = export_controller(ctrl, fmt, output, prefix=prefix, real_type=real_type or "LREAL",
                            qp_iterations=qp_iterations)
    for path in res.files:
        click.echo(f"wrote {path}")


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="tensionctl")


if __name__ == "__main__":  # pragma: no cover
    main()
