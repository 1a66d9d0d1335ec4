"""The benchmark harness, runnable from the test tree (pytest -m bench); not in the default run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from tensionctl.studies import _corpus
from tensionctl.studies._corpus import corpus_line, corpus_lines, corpus_mapping
from tensionctl.studies.bench import BENCHMARKS, TUNING_REQUIREMENTS, foil_recipe_design
from tensionctl.cli import cli
from tensionctl.line import Transport
from tensionctl.operating import operating_point

pytestmark = pytest.mark.bench


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One ``bench --quick`` run of every benchmark: its JSON records by name and its output."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    res = CliRunner().invoke(cli, ["bench", "--quick", "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    return data, res.output


def _record(data: list[dict], prefix: str) -> dict:
    (rec,) = [d for d in data if d["name"].startswith(prefix)]
    return rec


def test_bench_quick_writes_the_json_record(quick):
    data, _ = quick
    assert [set(d) for d in data] == [{"name", "value", "unit", "baseline", "ratio", "goal", "met"}] * len(BENCHMARKS)
    assert all(isinstance(d["met"], bool) for d in data)


def test_quick_tuning_times_the_tuner_against_one_full_check(quick):
    data, output = quick
    rec = _record(data, "tune PI, 4 tension zones + master, 5 radii x 2 laws")
    assert rec["unit"] == "s"
    assert math.isfinite(rec["value"]) and rec["value"] > 0
    assert math.isfinite(rec["baseline"]) and rec["baseline"] > 0
    assert rec["ratio"] == pytest.approx(rec["value"] / rec["baseline"])
    # the quick budget is honoured and the binding goal is reported (the recipe is unstable near the core)
    assert "3 candidate evaluations (budget 3)" in output
    assert "recipe worst goal -1." in output and "stability" in output


def test_quick_tuning_corpus_reports_shares_of_two_lines(quick):
    data, output = quick
    rec = _record(data, "tuning corpus: 2 generated lines (seed 0)")
    assert 0.0 <= rec["value"] <= 1.0 and 0.0 <= rec["baseline"] <= 1.0
    assert rec["value"] * 2 == int(rec["value"] * 2)  # a share of 2 lines
    assert rec["met"] is True  # the tuner starts from the recipe: never worse, and check agrees with it
    assert "corpus-0-0 (" in output and "corpus-0-1 (" in output and "corpus-0-2" not in output
    assert "check disagrees" not in output


def test_foil_recipe_design_is_the_file_without_its_gain_scale():
    design = foil_recipe_design(5)
    (pi,) = design.controllers
    assert pi.name == "pi" and pi.gain_scale == {} and pi.schedule_points == 5
    assert design.requirements == TUNING_REQUIREMENTS and design.envelope == {"radii": 5}
    assert sum(z.setpoint_span is not None for z in design.line.zones) == 4


def test_corpus_is_reproducible_and_independent_of_its_length():
    a, b = corpus_lines(6, seed=0), corpus_lines(6, seed=0)
    assert a == b
    assert corpus_lines(3, seed=0) == a[:3]
    assert corpus_line(0, 4) == a[4]
    other = corpus_lines(6, seed=1)
    assert all(x != y for x, y in zip(a, other))
    assert len({ln.name for ln in a}) == 6


def test_corpus_lines_are_valid_and_in_the_drawn_ranges():
    lines = corpus_lines(20, seed=0)
    driven, idlers = set(), set()
    for ln in lines:
        kinds = [r.kind.value for r in ln.rollers]
        assert kinds[0] == "unwind" and kinds[-1] == "rewind"
        n_driven = sum(r.is_driven for r in ln.rollers)
        n_idle = len(ln.rollers) - n_driven
        assert 3 <= n_driven <= 5 and 0 <= n_idle <= 2
        driven.add(n_driven)
        idlers.add(n_idle)
        assert ln.rollers[ln.roller_index(ln.master)].is_driven and ln.transport == Transport.MASS_BALANCE
        w = ln.web
        assert 4e9 <= w.youngs_modulus <= 7e10 and 12e-6 <= w.thickness <= 50e-6 and 0.3 <= w.width <= 1.5
        assert 1.0 <= ln.speed <= 5.0
        EA = w.youngs_modulus * w.width * w.thickness
        setpoints = [s.tension for s in ln.spans if s.tension is not None]
        assert len(setpoints) == len(ln.zones) - 1  # one per tension zone (the master has none)
        assert all(1e-4 <= t / EA <= 1e-3 for t in setpoints)
        tensions = np.array(list(operating_point(ln).tension.values()))
        assert np.all(np.isfinite(tensions)) and np.all(tensions > 0)
    # the corpus covers the topologies it is drawn from
    assert driven == {3, 4, 5} and idlers == {0, 1, 2}
    assert min(ln.web.youngs_modulus for ln in lines) < 1e10 < 4e10 < max(ln.web.youngs_modulus for ln in lines)


def test_a_refused_draw_is_drawn_again_deterministically(monkeypatch):
    real = corpus_mapping
    calls = []

    def first_refused(rng, name):
        data = real(rng, name)
        calls.append(data["line"]["speed"])
        if len(calls) == 1:
            data["line"]["speed"] = 1e9  # beyond the plausible 200 m/s: the loader refuses it
        return data

    monkeypatch.setattr(_corpus, "corpus_mapping", first_refused)
    line = corpus_line(0, 3)
    assert len(calls) == 2
    expected = _corpus.line_from_mapping(real(np.random.default_rng([0, 3, 1]), "corpus-0-3"))
    assert line == expected
    assert line != _corpus.line_from_mapping(real(np.random.default_rng([0, 3, 0]), "corpus-0-3"))


def test_a_full_run_leaves_the_corpus_to_only(monkeypatch):
    """``tensionctl bench`` without --only runs every benchmark but the 15-minute corpus."""
    import tensionctl.studies.bench as bench

    ran = []
    for name, attr in (("nonlinear-closed-loop", "bench_nonlinear_closed_loop"), ("scaling", "bench_scaling"),
                       ("mpc-step", "bench_mpc"), ("design-at-scale", "bench_design"), ("tuning", "bench_tuning"),
                       ("tuning-corpus", "bench_tuning_corpus"), ("monte-carlo", "bench_monte_carlo")):
        monkeypatch.setattr(bench, attr, lambda *a, _n=name, **k: ran.append(_n) or _n)
    assert bench.run_benchmarks() == [n for n in bench.BENCHMARKS if n not in bench.OPT_IN]
    assert bench.run_benchmarks(only="tuning-corpus") == ["tuning-corpus"]
    assert bench.run_benchmarks(quick=True) == list(bench.BENCHMARKS)


def test_quick_monte_carlo_reports_batched_against_one_run_and_dask(quick):
    data, output = quick
    rec = _record(data, "Monte Carlo: 1 s runs of the 5-span PI line at 1 kHz")
    assert rec["unit"] == "runs/s" and rec["value"] > 0 and rec["baseline"] > 0
    assert rec["ratio"] == pytest.approx(rec["value"] / rec["baseline"])
    assert "kernel alone" in output and "Dask 1 worker" in output and "2 workers" in output
    import re

    gap = re.search(r"IAE of run 0 equal to the single run to ([0-9.]+e[+-][0-9]+)", output)
    assert gap and float(gap.group(1)) <= 1e-12, output
