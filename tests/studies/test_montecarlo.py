"""The Monte Carlo sweep (tensionctl.studies.montecarlo): the table does not depend on the
workers or the chunks (a local cluster of 1 worker, an existing cluster of 2 reached by its
scheduler's address, and this process), an
interrupted sweep resumes from its chunks to the same table, a folder of another sweep is
refused, and the summary's yield, worst points and rank correlations are what the table says
(recounted here from the rows, the correlations from ranks by hand)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from lines import cli_runner, stderr_of, stdout_of
from tensionctl.cli import cli
from tensionctl.studies._table import read_parquet
from tensionctl.studies.montecarlo import SweepFolderError, load_sweep_design, run_sweep
from tensionctl.verify.uncertainty import draw_sample

SHIPPED = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"
UNCERTAINTY = {"web": {"youngs_modulus": {"relative": "±30 %"}}, "speed": {"range": [0.5, 1.5]},
               "friction": {"relative": 0.5}, "rollers": {"unwind": {"radius": {"range": "core-to-full"}}}}
KW = dict(samples=20, seed=3, scenarios=("setpoint-step",), duration=2.0, chunk=8)


@pytest.fixture(scope="module")
def design_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    data = yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))
    data["uncertainty"] = UNCERTAINTY
    data["requirements"]["step"] = {"overshoot_pct": 6.0, "settling_time": 0.9}  # some points miss it
    path = tmp_path_factory.mktemp("mc") / "film-uncertain.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def in_process(design_file: Path, tmp_path_factory: pytest.TempPathFactory):
    """The sweep run in this process (no Dask)."""
    folder = tmp_path_factory.mktemp("mc-in-process")
    return run_sweep(load_sweep_design(design_file), "pi", folder, workers=0, **KW)


def _equal_tables(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for c in a:
        x, y = np.asarray(a[c]), np.asarray(b[c])
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), c
        else:
            assert list(x) == list(y), c


def test_the_table_does_not_depend_on_workers_or_chunks(design_file: Path, in_process, tmp_path: Path):
    import logging

    from dask.distributed import LocalCluster

    sd = load_sweep_design(design_file)
    one = run_sweep(sd, "pi", tmp_path / "one", workers=1, summary=False, **KW)  # a local cluster of its own
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.ERROR) as c:
        two = run_sweep(sd, "pi", tmp_path / "two", scheduler=c.scheduler_address, summary=False, **KW)  # existing
    assert (one.workers, two.workers) == (1, 2)
    _equal_tables(one.table, two.table)
    _equal_tables(one.table, in_process.table)
    other_chunks = run_sweep(sd, "pi", tmp_path / "chunks5", workers=0, summary=False, **{**KW, "chunk": 5})
    _equal_tables(other_chunks.table, in_process.table)
    t = in_process.table
    assert list(t["sample"]) == list(range(20))
    assert set(t["setpoint-step.engine"]) == {"batched"}
    # each row's parameters are the sample's point
    from tensionctl.studies.montecarlo import setup_sweep
    setup, unc = setup_sweep(sd, "pi", ["setpoint-step"], duration=2.0)
    points = draw_sample(setup.params, 20, 3, unc.method)
    for k, p in enumerate(setup.params):
        assert np.array_equal(t[p.name], points[:, k])


def test_an_interrupted_sweep_resumes_from_its_chunks(design_file: Path, in_process, tmp_path: Path):
    folder = tmp_path / "resumed"
    (folder / "chunks").mkdir(parents=True)
    shutil.copy(in_process.folder / "sweep.json", folder / "sweep.json")
    done = sorted((in_process.folder / "chunks").glob("*.parquet"))
    assert len(done) == 3
    shutil.copy(done[1], folder / "chunks" / done[1].name)  # the middle chunk was written before the stop
    res = run_sweep(load_sweep_design(design_file), "pi", folder, workers=0, summary=False, **KW)
    assert (res.chunks_run, res.chunks_reused) == (2, 1)
    _equal_tables(res.table, in_process.table)
    again = run_sweep(load_sweep_design(design_file), "pi", folder, workers=0, summary=False, **KW)
    assert (again.chunks_run, again.chunks_reused) == (0, 3)
    with pytest.raises(SweepFolderError, match=r"holds another sweep \(seed differ\)"):
        run_sweep(load_sweep_design(design_file), "pi", folder, workers=0, **{**KW, "seed": 4})


def test_an_unreachable_scheduler_is_one_error(design_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    import tensionctl.studies.montecarlo as mc

    monkeypatch.setattr(mc, "SCHEDULER_TIMEOUT", "1s")
    with pytest.raises(mc.SweepError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'"):
        run_sweep(load_sweep_design(design_file), "pi", tmp_path / "x", scheduler="tcp://127.0.0.1:1",
                  **{**KW, "samples": 2})


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties given their mean rank."""
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):
        tie = x == v
        r[tie] = r[tie].mean()
    return r


def test_summary_is_what_the_table_says(in_process):
    folder = in_process.folder
    summary = json.loads((folder / "summary.json").read_text())
    t = read_parquet(folder / "samples.parquet")
    zones = ["unwind", "rewind"]
    # the requirements recounted from the rows: ran to the end, overshoot <= 6 %, settled within 0.9 s
    meets = []
    for k in range(len(t["sample"])):
        ok = t["status"][k] == "ok"
        for z in zones:
            over, settle = t[f"setpoint-step.{z}.overshoot_pct"][k], t[f"setpoint-step.{z}.settling_time"][k]
            ok = ok and not (over > 6.0) and not (settle > 0.9)
        meets.append(ok)
    assert list(t["meets_requirements"]) == meets
    assert 0 < sum(meets) < len(meets)  # the case has both
    assert summary["meets_requirements"] == sum(meets) and summary["yield"] == sum(meets) / len(meets)
    lo, hi = summary["yield_95ci"]
    assert lo < summary["yield"] < hi
    # Spearman from ranks by hand
    y = t["setpoint-step.iae_total"]
    for p, rho in summary["spearman"]["setpoint-step.iae_total"].items():
        assert rho == pytest.approx(np.corrcoef(_ranks(t[p]), _ranks(y))[0, 1], abs=1e-12), p
    top = summary["most_influential"][0]
    assert abs(summary["spearman"]["setpoint-step.iae_total"][top]) == max(
        abs(v) for v in summary["spearman"]["setpoint-step.iae_total"].values())
    # the worst points: those that miss first, then the largest IAE
    worst = [w["sample"] for w in summary["worst"]]
    misses = [k for k in range(len(meets)) if not meets[k]]
    expect = sorted(misses, key=lambda k: -y[k]) + sorted(set(range(len(meets))) - set(misses), key=lambda k: -y[k])
    assert worst == expect[:5]
    csv = (folder / "samples.csv").read_text().splitlines()
    assert len(csv) == 21 and csv[0].split(",")[0] == "sample"
    for name in ("yield.png", "ecdf.png", "influence.png"):
        assert (folder / name).stat().st_size > 10_000
    assert "Yield:" in (folder / "summary.md").read_text()
    assert not math.isnan(summary["metrics"]["setpoint-step.iae_total"]["median"])


def test_a_load_cells_gain_alone_is_the_parameter_that_matters(tmp_path: Path):
    """Only the rewind zone's load cell varies (its gain from 1 to 1.3): its column is in the
    table as drawn, the runs are batched, and the rank correlation names it, strongly (the true
    tension settles at setpoint / g, so the IAE grows with g)."""
    data = yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))
    data["uncertainty"] = {"spans": {"s3": {"load_cell_gain": {"range": [1.0, 1.3]}}}}
    path = tmp_path / "gain.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    res = run_sweep(load_sweep_design(path), "pi", tmp_path / "out", workers=0, **{**KW, "samples": 16})
    t = res.table
    col = t["spans.s3.load_cell_gain"]
    assert sorted(np.floor((col - 1.0) / 0.3 * 16).astype(int)) == list(range(16))  # one point per stratum
    assert set(t["setpoint-step.engine"]) == {"batched"}
    summary = json.loads((res.folder / "summary.json").read_text())
    rho = summary["spearman"]["setpoint-step.iae_total"]
    assert list(rho) == ["spans.s3.load_cell_gain"] and rho["spans.s3.load_cell_gain"] > 0.9
    assert summary["most_influential"][0] == "spans.s3.load_cell_gain"
    other = run_sweep(load_sweep_design(path), "pi", tmp_path / "chunks5", workers=0, summary=False,
                      **{**KW, "samples": 16, "chunk": 5})
    _equal_tables(other.table, t)  # another cut into chunks, the same rows (1 or 2 workers: the test above)


def test_the_command_line(design_file: Path, tmp_path: Path):
    out = tmp_path / "cli"
    args = ["sweep", str(design_file), "--controller", "pi", "--samples", "6", "--seed", "1", "--scenario",
            "setpoint-step", "--duration", "1.5", "--workers", "0", "--chunk", "4", "--margins", "-o", str(out),
            "--quiet"]
    result = cli_runner().invoke(cli, args)
    assert result.exit_code == 0, (stderr_of(result), result.exception)
    assert "6 points: yield" in stdout_of(result) and "2 chunks run, 0 reused" in stdout_of(result)
    t = read_parquet(out / "samples.parquet")
    assert np.all(np.isfinite(t["margins.phase_margin_deg"])) and set(t["margins.stable"]) == {1.0}
    other = cli_runner().invoke(cli, [*args[:-3], "--seed", "2", "-o", str(out)])
    assert other.exit_code == 2 and "holds another sweep (seed differ)" in stderr_of(other)


def test_one_run_at_a_time_gives_the_batched_table(design_file: Path, in_process, tmp_path: Path):
    one = run_sweep(load_sweep_design(design_file), "pi", tmp_path / "one-at-a-time", workers=0, engine="one",
                    summary=False, **KW)
    assert set(one.table["setpoint-step.engine"]) == {"compiled"}
    for c, x in in_process.table.items():
        if c == "setpoint-step.engine" or c not in one.table:
            continue
        y = one.table[c]
        if np.asarray(x).dtype.kind == "f":
            np.testing.assert_allclose(y, x, rtol=1e-12, atol=0, equal_nan=True, err_msg=c)
        else:
            assert list(x) == list(y), c


def test_an_interrupted_command_says_how_to_resume(design_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    import tensionctl.cli as cli_module

    out = tmp_path / "stopped"
    (out / "chunks").mkdir(parents=True)
    (out / "chunks" / "000000000-000000008.parquet").write_bytes(b"")

    def stopped(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_module, "run_sweep", stopped)
    result = cli_runner().invoke(cli, ["sweep", str(design_file), "--controller", "pi", "-o", str(out), "--quiet"])
    assert result.exit_code == 130
    assert stderr_of(result).strip() == (f"interrupted: 1 chunk(s) written to {out}/chunks; run the same command "
                                         "again to resume")


def test_the_benchmark_design_file_is_the_benchmarks_line():
    from tensionctl.studies.bench import generated_line

    sd = load_sweep_design(Path(__file__).resolve().parents[2] / "benchmarks" / "montecarlo-5span.yaml")
    assert sd.design.line == generated_line(5)
    assert sd.uncertainty == {"web": {"youngs_modulus": {"relative": 0.2}}, "friction": {"relative": 0.5},
                              "inertia": {"relative": 0.2}, "span_length": {"relative": 0.05}}
