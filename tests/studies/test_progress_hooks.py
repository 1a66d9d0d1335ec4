"""The studies' progress (tensionctl.progress): bars on stderr with ``progress=True`` (forced on
here: the test's stderr is no terminal), callbacks as before, and machine-readable stdout never
touched."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from lines import FILM, build, cli_runner, stderr_of, stdout_of
from tensionctl import progress as pg
from tensionctl.cli import cli
from tensionctl.design import PISettings

SHIPPED = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture
def forced(monkeypatch):
    """Progress on even though the CLI runner's stderr is not a terminal."""
    monkeypatch.setenv(pg.ENV, "always")


def test_progress_goes_to_stderr_and_json_stays_parseable(forced, tmp_path):
    design = tmp_path / "film-pi.yaml"
    raw = yaml.safe_load(SHIPPED.read_text())
    raw["controllers"] = [c for c in raw["controllers"] if c["name"] == "pi"]
    raw["requirements"].pop("step", None)
    raw["requirements"]["controllers"] = {}
    design.write_text(yaml.safe_dump(raw))
    res = cli_runner().invoke(cli, ["check", str(design), "--format", "json"])
    assert res.exit_code in (0, 1), stderr_of(res)
    doc = json.loads(stdout_of(res))  # nothing but the JSON on stdout
    assert doc["checks"] and "check film-pi.yaml" in stderr_of(res)
    quiet = cli_runner().invoke(cli, ["check", str(design), "--format", "json", "--quiet"])
    assert json.loads(stdout_of(quiet)) == doc
    assert "check film-pi.yaml" not in stderr_of(quiet)


def test_strain_sweep_bar_and_callback(forced, capsys):
    """progress=True draws a bar on stderr (forced on here); a callback still gets (done, total)."""
    from tensionctl.studies.sweep import strain_sweep

    line = build(FILM)
    settings = [PISettings(name="pi", schedule_points=1)]
    seen = []
    pts = strain_sweep(line, settings, (0.01,), progress=lambda d, t: seen.append((d, t)), step_duration=None)
    assert seen == [(1, 2), (2, 2)]
    assert "strain sweep" not in capsys.readouterr().err
    again = strain_sweep(line, settings, (0.01,), progress=True, step_duration=None)
    assert [(p.gain_margin_db, p.phase_margin_deg) for p in again] == [(p.gain_margin_db, p.phase_margin_deg)
                                                                        for p in pts]
    captured = capsys.readouterr()
    assert "strain sweep" in captured.err and "2/2" in captured.err and captured.out == ""


def test_tune_bar_counts_evaluations(forced, capsys, tmp_path):
    from tensionctl.design import load_design
    from tensionctl.studies.tune import tune_design_controller

    raw = yaml.safe_load(SHIPPED.read_text())
    raw["controllers"] = [c for c in raw["controllers"] if c["name"] == "pi"]
    raw["requirements"] = {"laws": ["neo-hookean"], "transports": ["mass-balance"]}  # one plant form, no step
    path = tmp_path / "film-pi.yaml"
    path.write_text(yaml.safe_dump(raw))
    res = tune_design_controller(load_design(path), "pi", max_evaluations=2, progress=True)
    err = capsys.readouterr().err
    assert "tune pi" in err and f"{min(res.evaluations, 2)}/2" in err and "worst goal" in err, err


def test_bench_bar_names_the_benchmark_running(forced, capsys, monkeypatch):
    import tensionctl.studies.bench as bench

    for attr in ("bench_nonlinear_closed_loop", "bench_scaling", "bench_mpc", "bench_design", "bench_tuning",
                 "bench_tuning_corpus", "bench_monte_carlo"):
        monkeypatch.setattr(bench, attr, lambda *a, _n=attr, **k: _n)
    assert bench.run_benchmarks(only="tuning", progress=True) == ["bench_tuning"]
    err = capsys.readouterr().err
    assert "bench tuning" in err and "0/1" in err, err
    assert bench.run_benchmarks(quick=True, progress=False) == [f"bench_{n}" for n in (
        "nonlinear_closed_loop", "scaling", "mpc", "design", "tuning", "tuning_corpus", "monte_carlo")]
    assert capsys.readouterr().err == ""
