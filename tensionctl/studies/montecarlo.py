"""The Monte Carlo robustness sweep (``tensionctl sweep``): one controller, designed once on the
design file's line, run closed loop on the nonlinear plant of thousands of lines drawn from the
file's ``uncertainty`` section (:mod:`tensionctl.verify.uncertainty`).

Not the strain sweep (:mod:`tensionctl.studies.sweep`, the report's κ̄ study over operating
strain).

How it runs: the sample is drawn once from the seed; its points are cut into chunks of
``chunk`` points (the same cut whatever the workers), and each chunk is a task that builds its
lines (:func:`~tensionctl.verify.uncertainty.apply_point`) and runs them on every scenario through
the batched kernel (:func:`~tensionctl.verify.batch.run_batched`; one run at a time through the
simulator where the kernel does not model the plant or controller), optionally with the linear
margins at each point.  Tasks go to a Dask cluster: a local one on this machine's cores by
default, or an existing one (``scheduler``); ``workers=0`` runs them in this process.  Each
finished chunk is written to ``DIR/chunks/`` at once, so an interrupted sweep started again
with the same arguments and folder runs only the chunks that are missing.

What the folder holds at the end: ``sweep.json`` (what was asked: the file's digest, controller,
scenarios, seed, samples, parameters), ``samples.parquet`` and ``samples.csv`` (one row per
point: its parameters, per scenario its status, events and per-zone metrics, the margins, and
whether it meets the requirements), ``summary.json`` and ``summary.md`` (yield, worst points,
the parameters that matter most) and three figures (:mod:`.montecarlo_summary`).
"""

from __future__ import annotations

import enum
import hashlib
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import _json
from .. import progress as _progress
from ..design.base import Controller
from ..design.settings import Design, load_design
from ..errors import LineError, LineFileError
from ..line import Line
from ..verify.batch import RunSummary, Status, batch_unsupported, run_batched, run_one, with_noise
from ..verify.requirements import Requirements, requirements_from
from ..verify.scenarios import Scenario, find_scenario
from ..verify.uncertainty import (Parameter, SamplingMethod, UncertaintySettings, apply_point, draw_sample, parameters,
                                  uncertainty_from)

__all__ = ["SweepDesign", "SweepSetup", "SweepResult", "Engine", "load_sweep_design", "setup_sweep", "run_sweep",
           "run_chunk", "DEFAULT_CHUNK", "SweepError", "SweepFolderError"]

SCHEDULER_TIMEOUT = "20s"
"""How long to wait for a Dask scheduler before giving up."""

DEFAULT_CHUNK = 128
"""Points per task: enough runs per batched-kernel call to fill its SIMD lanes and amortise the
task's overhead, few enough that a 2-worker machine balances and a resume loses little."""

_STATUS_ORDER = {s.value: k for k, s in enumerate((Status.OK, Status.SLACK, Status.DIVERGED, Status.INVALID))}


class SweepError(ValueError):
    """A sweep that cannot start: its folder holds another sweep, or its Dask scheduler cannot
    be reached (the message says which and what to do)."""


class SweepFolderError(SweepError):
    """The output folder holds another sweep (or something that is not a sweep's chunk)."""


@dataclass(frozen=True)
class SweepDesign:
    """A design file with its ``uncertainty`` section as read (the rest as :class:`Design`)."""

    design: Design
    uncertainty: Any
    digest: str
    """SHA-256 of the file's bytes (a resumed sweep must be of the same file)."""


def load_sweep_design(path: str | os.PathLike[str]) -> SweepDesign:
    """Read a design file with its ``uncertainty`` section (kept as read by
    :func:`~tensionctl.design.settings.load_design`) and the digest of its bytes.

    Raises
    ------
    LineFileError
        Naming the file, the field path and the problem.
    """
    design = load_design(path)
    return SweepDesign(design, design.uncertainty, hashlib.sha256(Path(os.fspath(path)).read_bytes()).hexdigest())


class Engine(str, enum.Enum):
    """How the runs of a chunk are made: ``auto`` (the batched kernel where it models the
    plant and controller, else one run at a time through the simulator), ``batched`` (refuse a
    sweep the kernel does not model), ``one`` (always one run at a time)."""

    AUTO = "auto"
    BATCHED = "batched"
    ONE = "one"


@dataclass(frozen=True)
class SweepSetup:
    """Everything a chunk task needs, built once (and sent once to every worker): the nominal
    line, the controller designed on it, the scenarios, the varied parameters, the sample time
    (s), whether to compute margins, the engine, and the zones and metric names of the table."""

    line: Line
    controller: Controller
    scenarios: tuple[Scenario, ...]
    params: tuple[Parameter, ...]
    sample_time: float
    margins: bool
    engine: Engine
    zones: tuple[str, ...]
    metric_names: tuple[str, ...]

    @property
    def columns(self) -> list[str]:
        """The table's columns, in order."""
        cols = ["sample", *(p.name for p in self.params), "status", "detail"]
        for sc in self.scenarios:
            s = sc.name
            cols += [f"{s}.status", f"{s}.engine", f"{s}.slack_time", f"{s}.saturation_time", f"{s}.diverged_time",
                     f"{s}.saturated_steps"]
            cols += [f"{s}.{z}.{m}" for z in self.zones for m in self.metric_names]
            cols.append(f"{s}.iae_total")
        if self.margins:
            cols += ["margins.stable", "margins.gain_margin_db", "margins.phase_margin_deg", "margins.disk_margin"]
        return cols


def setup_sweep(sd: SweepDesign, controller: str, scenarios: Sequence[str], *, sample_time: float | None = None,
                margins: bool = False, engine: Engine | str = Engine.AUTO, duration: float | None = None,
                progress: bool = False) -> tuple[SweepSetup, UncertaintySettings]:
    """Design the controller on the nominal line, find the scenarios, check the uncertainty
    section, and run the nominal line once (which names the metrics).

    Parameters
    ----------
    sd : SweepDesign
    controller : str
        The controller's name in the file.
    scenarios : names
        Built-in or the file's scenarios.
    sample_time : float, optional
        Controller period, s (default the controller's, 1 ms for a continuous one).
    margins : bool
        Whether the chunks compute the linear margins too.
    engine : Engine
    duration : float, optional
        Every scenario's simulated time, s.
    progress : bool
        A bar while a ``tune: true`` controller is tuned.

    Returns
    -------
    SweepSetup, UncertaintySettings

    Raises
    ------
    LineFileError
        A bad ``uncertainty`` section, an unknown controller or scenario, naming the field.
    """
    from .tune import controller_for

    design, file = sd.design, sd.design.source or "design"
    names = [c.name for c in design.controllers]
    if controller not in names:
        raise LineFileError(file, "controllers", f"no controller {controller!r}; controllers: "
                            f"{', '.join(names) or 'none'}")
    index = names.index(controller)
    try:
        found = tuple(find_scenario(s, design.line, design.scenarios, duration) for s in scenarios)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    if len({s.name for s in found}) != len(found):
        raise LineFileError(file, "scenario", "a scenario is named twice")
    if sd.uncertainty is None:
        raise LineFileError(file, "uncertainty", "the design file has no uncertainty section: nothing to sweep "
                            "(give ranges or distributions of the parameters, see tensionctl sweep --help)")
    try:
        unc = uncertainty_from(sd.uncertainty, design.line, found[0].noise.get("t", 0.0))
        params = parameters(unc, design.line, found[0].noise.get("t", 0.0))
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    if not params:
        raise LineFileError(file, "uncertainty", "varies no parameter: nothing to sweep")
    engine = Engine(engine)
    ctrl, _ = controller_for(design, design.controllers[index], index, file, progress=progress)
    if engine == Engine.BATCHED:
        why = batch_unsupported(design.line, ctrl) or next(
            (w for sc in found if (w := batch_unsupported(design.line, ctrl, sc))), None)
        if why:
            raise LineFileError(file, f"controllers[{index}]", f"the batched kernel cannot run this sweep: {why}")
    Ts = sample_time or ctrl.sample_time or 1e-3
    nominal = run_one(design.line, ctrl, found[0], Ts)
    zones = tuple(nominal.metrics)
    metric_names = tuple(next(iter(nominal.metrics.values()))) if nominal.metrics else ()
    return SweepSetup(design.line, ctrl, found, params, Ts, margins, engine, zones, metric_names), unc


def _row_runs(setup: SweepSetup, row: dict[str, Any], sc: Scenario, summary: RunSummary) -> None:
    s = sc.name
    row[f"{s}.status"] = summary.status.value
    row[f"{s}.engine"] = summary.engine
    row[f"{s}.slack_time"] = summary.slack_time
    row[f"{s}.saturation_time"] = summary.saturation_time
    row[f"{s}.diverged_time"] = summary.diverged_time
    row[f"{s}.saturated_steps"] = summary.saturated_steps
    total = 0.0
    for z in setup.zones:
        m = summary.metrics.get(z, {})
        for name in setup.metric_names:
            row[f"{s}.{z}.{name}"] = float(m.get(name, math.nan))
        total += float(m.get("iae", math.nan))
    row[f"{s}.iae_total"] = total if summary.metrics else math.nan


def run_chunk(setup: SweepSetup, first: int, values: np.ndarray) -> list[dict[str, Any]]:
    """The rows of the points ``first, first + 1, ...`` (``values``: their parameters, one row
    each): every point's line on every scenario, and its margins if asked."""
    rows: list[dict[str, Any]] = []
    lines: list[Line | None] = []
    noise: list[float | None] = []
    for k, v in enumerate(values):
        row: dict[str, Any] = {"sample": first + k, **{p.name: float(x) for p, x in zip(setup.params, v)},
                               "status": Status.OK.value, "detail": ""}
        try:
            ln, sd = apply_point(setup.line, setup.params, v)
        except LineError as exc:
            ln, sd = None, None
            row["status"], row["detail"] = Status.INVALID.value, f"{exc.path}: {exc.problem}"
        rows.append(row)
        lines.append(ln)
        noise.append(sd)
    valid = [k for k, ln in enumerate(lines) if ln is not None]
    for sc in setup.scenarios:
        good = [lines[k] for k in valid]
        batched = setup.engine != Engine.ONE and not batch_unsupported(setup.line, setup.controller, sc)
        if batched:
            sums = run_batched(good, setup.controller, sc, setup.sample_time, [noise[k] for k in valid])
        else:
            sums = [run_one(ln, setup.controller, sc if noise[k] is None else with_noise(sc, noise[k]), setup.sample_time)
                    for k, ln in zip(valid, good)]
        for k, s in zip(valid, sums):
            _row_runs(setup, rows[k], sc, s)
    for k, row in enumerate(rows):
        for sc in setup.scenarios:
            if f"{sc.name}.status" not in row:
                row[f"{sc.name}.status"] = Status.INVALID.value
        statuses = [row[f"{sc.name}.status"] for sc in setup.scenarios]
        row["status"] = max(statuses, key=lambda s: _STATUS_ORDER[s])
        if setup.margins:
            row.update(_margins(setup, lines[k]))
    cols = setup.columns
    return [{c: row.get(c, math.nan) for c in cols} for row in rows]


def _margins(setup: SweepSetup, line: Line | None) -> dict[str, Any]:
    from ..analysis.loops import loop_report

    out = {"margins.stable": math.nan, "margins.gain_margin_db": math.nan, "margins.phase_margin_deg": math.nan,
           "margins.disk_margin": math.nan}
    if line is None:
        return out
    try:
        rep = loop_report(setup.controller, line)
    except (ValueError, np.linalg.LinAlgError):
        return out
    out["margins.stable"] = float(rep.stable)
    if rep.stable:
        out.update({"margins.gain_margin_db": rep.gain_margin_db, "margins.phase_margin_deg": rep.phase_margin_deg,
                    "margins.disk_margin": rep.disk_margin})
    return out


# ------------------------------------------------------------------------------ the run
@dataclass(frozen=True)
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    folder : Path
    table : dict column -> ndarray
        The rows of every point (``samples.parquet``), sorted by point.
    chunks_run, chunks_reused : int
        Chunks computed by this call and found already written (a resumed sweep).
    wall_time : float
        s, this call's sample runs (the set-up and the summary apart).
    workers : int
        Dask workers (0: this process).
    """

    folder: Path
    table: dict[str, np.ndarray]
    chunks_run: int
    chunks_reused: int
    wall_time: float
    workers: int


def _manifest(sd: SweepDesign, setup: SweepSetup, unc: UncertaintySettings, samples: int, seed: int,
              chunk: int) -> dict[str, Any]:
    from .._version import __version__

    return {"kind": "tensionctl Monte Carlo sweep", "design": sd.design.source, "design_sha256": sd.digest,
            "controller": setup.controller.name, "scenarios": [s.name for s in setup.scenarios],
            "samples": samples, "seed": seed, "method": SamplingMethod(unc.method).value, "chunk": chunk,
            "margins": setup.margins, "sample_time": setup.sample_time,
            "parameters": [{"name": p.name, "nominal": p.nominal, "distribution": p.distribution.value,
                            "low": p.low, "high": p.high, "sd": p.sd, "unit": p.unit} for p in setup.params],
            "columns": setup.columns,  # a resume must write the same table (the metrics can change between versions)
            "tensionctl": __version__}


def _check_folder(folder: Path, manifest: dict[str, Any]) -> None:
    path = folder / "sweep.json"
    if not path.exists():
        if (folder / "chunks").exists() and any((folder / "chunks").iterdir()):
            raise SweepFolderError(f"{folder}: has chunks but no sweep.json: not a sweep's folder (use another -o)")
        return
    import json

    try:
        old = json.loads(path.read_text())
    except ValueError:
        raise SweepFolderError(f"{path}: not a sweep's manifest (use another -o)") from None
    keys = [k for k in manifest if k not in ("tensionctl", "design")]  # the file by its digest, not its path
    differ = [k for k in keys if old.get(k) != json.loads(_json.dumps(manifest[k]))]
    if differ:
        raise SweepFolderError(f"{folder} holds another sweep ({', '.join(differ)} differ): use another -o, or "
                               "remove the folder to start again")


def _chunk_path(folder: Path, first: int, end: int) -> Path:
    return folder / "chunks" / f"{first:09d}-{end:09d}.parquet"


def _write_rows(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    from ._table import write_parquet

    tmp = path.with_suffix(".tmp")
    write_parquet(tmp, {c: [r[c] for r in rows] for c in columns})
    os.replace(tmp, path)  # a chunk file is whole or absent: an interruption cannot leave half of one


def run_sweep(sd: SweepDesign, controller: str, folder: str | os.PathLike[str], *, samples: int, seed: int = 0,
              scenarios: Sequence[str] = ("default",), workers: int | None = None, scheduler: str | None = None,
              margins: bool = False, chunk: int = DEFAULT_CHUNK, sample_time: float | None = None,
              engine: Engine | str = Engine.AUTO, duration: float | None = None, progress: bool = False,
              summary: bool = True) -> SweepResult:
    """Run (or resume) a Monte Carlo sweep into ``folder``.

    Parameters
    ----------
    sd : SweepDesign
        The design file (:func:`load_sweep_design`).
    controller : str
        The controller's name in the file.
    folder : path
        Output folder; an existing sweep of the same arguments there is resumed.
    samples, seed : int
        Points of the sample and the seed that draws them.
    scenarios : names
        Built-in or the file's scenarios; each point runs every one.
    workers : int, optional
        Dask workers of the local cluster (default: the machine's cores; 0: no Dask, this process).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) instead of a local cluster.
    margins : bool
        Also the linear margins at every point (loop-at-a-time GM/PM and the disk margin).
    chunk : int
        Points per task.
    engine : Engine
        ``auto``, ``batched`` or ``one`` (:class:`Engine`).
    duration : float, optional
        Every scenario's simulated time instead of its own, s.
    progress : bool
        A bar on standard error.
    summary : bool
        Write the summary and figures (:mod:`.montecarlo_summary`).

    Raises
    ------
    LineFileError
        A bad design file or option, naming the field.
    SweepFolderError
        ``folder`` holds another sweep.
    SweepError
        The scheduler cannot be reached.
    """
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be a whole number of points >= 1 (got {chunk!r})")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be a whole number >= 0 (got {workers!r})")
    if workers is not None and scheduler is not None:
        raise ValueError("give workers (a local cluster) or scheduler (an existing one), not both")
    setup, unc = setup_sweep(sd, controller, scenarios, sample_time=sample_time, margins=margins, engine=engine,
                             duration=duration, progress=progress)
    values = draw_sample(setup.params, samples, seed, unc.method)
    folder = Path(folder)
    manifest = _manifest(sd, setup, unc, samples, seed, chunk)
    _check_folder(folder, manifest)
    (folder / "chunks").mkdir(parents=True, exist_ok=True)
    (folder / "sweep.json").write_text(_json.dumps(manifest, indent=1) + "\n")
    cuts = [(a, min(a + chunk, samples)) for a in range(0, samples, chunk)]
    todo = [(a, b) for a, b in cuts if not _chunk_path(folder, a, b).exists()]
    columns = setup.columns
    t0 = time.perf_counter()
    n_workers = _execute(setup, values, todo, folder, columns, workers, scheduler, progress, samples, len(cuts))
    wall = time.perf_counter() - t0
    from ._table import concat_parquet

    table = concat_parquet([_chunk_path(folder, a, b) for a, b in cuts], columns)
    result = SweepResult(folder, table, len(todo), len(cuts) - len(todo), wall, n_workers)
    if summary:
        from .montecarlo_summary import write_summary

        write_summary(result, setup, manifest, requirements_for(sd.design, controller), progress=progress)
    return result


def requirements_for(design: Design, controller: str) -> Requirements:
    """The file's requirements for ``controller`` (its overrides applied)."""
    try:
        return requirements_from(design).for_controller(controller)
    except LineError as exc:
        raise LineFileError(design.source or "design", exc.path, exc.problem) from None


def _warm_up(setup: SweepSetup) -> None:
    """Compile (or load from numba's cache) the batched kernel in this process before workers
    start, so that they load it from the disk cache instead of each compiling it."""
    if setup.engine == Engine.ONE or batch_unsupported(setup.line, setup.controller):
        return
    sc = Scenario("warm-up", 0.01)
    run_batched([setup.line], setup.controller, sc, setup.sample_time)


def _execute(setup: SweepSetup, values: np.ndarray, todo: list[tuple[int, int]], folder: Path, columns: list[str],
             workers: int | None, scheduler: str | None, progress: bool, samples: int, n_chunks: int) -> int:
    """Run the chunks ``todo`` (in this process, on a local Dask cluster or on ``scheduler``),
    writing each as it finishes; returns the workers used (0: this process)."""
    done = samples - sum(b - a for a, b in todo)
    with _progress.bar(total=samples, desc="Monte Carlo sweep", enabled=progress, unit="run") as bar:
        bar.advance(done)
        if not todo:
            return 0 if workers == 0 else (workers or 0)
        _warm_up(setup)
        if workers == 0:
            for a, b in todo:
                _write_rows(_chunk_path(folder, a, b), run_chunk(setup, a, values[a:b]), columns)
                bar.advance(b - a)
            return 0
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:
            import logging
            import signal

            # the worker processes start with Ctrl-C ignored (an ignored signal stays ignored in a
            # child): an interrupt stops this process, which closes the cluster, instead of every
            # worker printing its own traceback
            main = threading.current_thread() is threading.main_thread()
            saved = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
            try:
                cluster = LocalCluster(n_workers=workers or (os.cpu_count() or 1), threads_per_worker=1,
                                       processes=True, dashboard_address=None, silence_logs=logging.ERROR)
            finally:
                if main:
                    signal.signal(signal.SIGINT, saved)
        try:
            try:
                client = Client(cluster if cluster is not None else scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); start one "
                                 "(dask scheduler) or leave out --scheduler for a local cluster") from None
            with client:
                n = len(client.scheduler_info().get("workers", {}))
                shared = client.scatter(setup, broadcast=True)
                futures = {client.submit(run_chunk, shared, a, values[a:b], key=f"montecarlo-{a}-{b}-{id(setup)}",
                                         pure=False): (a, b) for a, b in todo}
                for fut in as_completed(futures):
                    a, b = futures[fut]
                    _write_rows(_chunk_path(folder, a, b), fut.result(), columns)
                    bar.advance(b - a)
                return n
        finally:
            if cluster is not None:
                cluster.close()
