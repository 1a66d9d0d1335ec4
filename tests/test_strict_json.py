"""Every JSON output is strict JSON: no ``NaN``, ``Infinity`` or ``-Infinity`` (which Python's
json writes by default and strict parsers refuse); a non-finite number is written as ``null``.

The case has infinite margins: continuous PI and LQR designs on the film line have no phase
crossover at any actuator, so their gain margins are infinite; and a speed-ramp run has no
setpoint step, so its overshoot and settling time are not measured (NaN).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import tensionctl.cli
from lines import FILM, cli_runner, stderr_of, stdout_of
from tensionctl import _json
from tensionctl.studies.bench import BenchResult
from tensionctl.cli import cli


def strict(text: str):
    """``json.loads`` that refuses the non-standard constants NaN, Infinity and -Infinity."""
    def refuse(name: str):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def _values(obj):
    """Every leaf value of a parsed JSON document."""
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _values(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _values(v)
    else:
        yield obj


@pytest.fixture(scope="module")
def continuous(tmp_path_factory) -> Path:
    """The film line with a continuous PI and a continuous LQR (infinite gain margins)."""
    path = tmp_path_factory.mktemp("json") / "continuous.yaml"
    path.write_text(yaml.safe_dump({
        "line": FILM,
        "controllers": [{"name": "pi", "method": "pi", "sample_time": None},
                        {"name": "lqr", "method": "lqr", "sample_time": None}],
        "requirements": {"gain_margin_db": 6, "phase_margin_deg": 30, "disk_margin": 0.1, "laws": ["neo-hookean"]},
    }, sort_keys=False), encoding="utf-8")
    return path


def _run(args, code=0):
    res = cli_runner().invoke(cli, [str(a) for a in args])
    assert res.exit_code == code, (res.exit_code, stdout_of(res), stderr_of(res), res.exception)
    return stdout_of(res)


def test_strict_parser_refuses_what_python_writes_by_default():
    with pytest.raises(ValueError, match="Infinity"):
        strict(json.dumps({"gm": math.inf}))
    with pytest.raises(ValueError, match="NaN"):
        strict(json.dumps([math.nan]))


def test_margins_json_writes_infinite_margins_as_null(continuous):
    rows = strict(_run(["margins", continuous, "--format", "json"]))
    assert rows and all(r["stable"] for r in rows)
    assert any(r["gain_margin_db"] is None for r in rows)  # the case: infinite gain margins
    assert all(r["phase_margin_deg"] is None or math.isfinite(r["phase_margin_deg"]) for r in rows)


def test_check_json_is_strict(continuous):
    res = cli_runner().invoke(cli, ["check", str(continuous), "--format", "json"])
    assert res.exit_code in (0, 1), (res.exit_code, stdout_of(res), stderr_of(res), res.exception)
    text = stdout_of(res)
    doc = strict(text)
    assert None in list(_values(doc))  # infinite margins or unmeasured step metrics, as null


def test_simulate_run_json_is_strict(continuous, tmp_path):
    out = tmp_path / "run"
    _run(["simulate", continuous, "--controller", "pi", "--scenario", "speed-ramp", "--duration", "0.5", "-o", out])
    meta = strict((out / "run.json").read_text())
    metrics = next(iter(meta["metrics"].values()))
    assert metrics["overshoot_pct"] is None and metrics["settling_time"] is None  # not measured: no setpoint step
    assert math.isfinite(metrics["iae"])


@pytest.mark.parametrize("args", [
    ["params", "{file}", "--format", "json"],
    ["linearize", "{file}", "--format", "json"],
    ["linearize", "{file}", "--form", "seed", "--scaled", "--format", "json"],
    ["compare", "{file}", "--format", "json"],
    ["kappa", "--format", "json"],
], ids=["params", "linearize", "linearize-seed", "compare", "kappa"])
def test_stdout_json_is_strict(continuous, args):
    strict(_run([a.replace("{file}", str(continuous)) for a in args]))


def test_json_files_are_strict(continuous, tmp_path):
    _run(["linearize", continuous, "--format", "json", "-o", tmp_path / "model.json"])
    strict((tmp_path / "model.json").read_text())


def test_bench_json_is_strict(monkeypatch, tmp_path):
    """The benchmark list with a figure that has no baseline ratio (NaN) and an unbounded one."""
    results = [BenchResult("a", 0.05, "s", 2.9, 58.0, ">= 20x", True),
               BenchResult("b", math.inf, "s", None, math.nan, "<= 2 s", False)]
    monkeypatch.setattr(tensionctl.cli, "run_benchmarks", lambda quick, only, progress=False: results)
    _run(["bench", "--quick", "--json", tmp_path / "bench.json"])
    rows = strict((tmp_path / "bench.json").read_text())
    assert rows[1]["value"] is None and rows[1]["ratio"] is None and rows[1]["baseline"] is None
    assert rows[0]["ratio"] == 58.0


# ------------------------------------------------------------------ the helper


def test_dumps_maps_every_non_finite_number_to_null():
    obj = {
        "inf": math.inf, "-inf": -math.inf, "nan": math.nan, "x": 1.5, "n": 3, "b": True, "none": None, "s": "NaN",
        "np": [np.float64(np.inf), np.float32(np.nan), np.int64(7), np.bool_(False), np.float64(2.5)],
        "array": np.array([[1.0, np.inf], [np.nan, -np.inf]]),
        "tuple": (math.nan, (math.inf, 1.0)),
        np.str_("key"): {"deep": [np.array([np.nan])]},
    }
    back = strict(_json.dumps(obj, indent=1))
    assert back == {
        "inf": None, "-inf": None, "nan": None, "x": 1.5, "n": 3, "b": True, "none": None, "s": "NaN",
        "np": [None, None, 7, False, 2.5],
        "array": [[1.0, None], [None, None]],
        "tuple": [None, [None, 1.0]],
        "key": {"deep": [[None]]},
    }
    assert type(back["np"][2]) is int and type(back["np"][3]) is bool


def test_dumps_converts_nothing_else():
    """What json cannot write still raises (no silent str()); allow_nan cannot be turned back on."""
    class Opaque:
        pass
    with pytest.raises(TypeError):
        _json.dumps({"x": Opaque()})
    with pytest.raises(TypeError):
        _json.dumps([np.complex128(1 + 2j)])
    with pytest.raises(TypeError, match="allow_nan"):
        _json.dumps([1.0], allow_nan=True)
    # a `default` that produces a non-finite number raises rather than write NaN
    with pytest.raises(ValueError):
        _json.dumps([Opaque()], default=lambda o: math.nan)
