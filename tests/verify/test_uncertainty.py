"""The ``uncertainty`` section (tensionctl.verify.uncertainty): every malformed section is one
error naming the file and the field, the sample is a true Latin hypercube (or a Sobol net)
of each parameter's distribution, checked against closed forms, and a point's line holds
exactly the point's values."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lines import cli_runner, stderr_of, stdout_of
from tensionctl.cli import cli
from tensionctl.errors import LineError
from tensionctl.linefile import line_from_mapping
from tensionctl.verify.uncertainty import (NORMAL_TRUNCATION, Distribution, SamplingMethod, apply_point, draw_sample,
                                           parameters, uncertainty_from)

CORPUS = Path(__file__).resolve().parents[1] / "data" / "malformed_uncertainty"
FILES = sorted(CORPUS.glob("*.yaml"))

LINE = line_from_mapping({"line": {
    "name": "film", "speed": 1.0, "wound_tension": 0.0,
    "web": {"material": "neo-hookean", "youngs_modulus": 4.0e9, "width": 0.3, "thickness": 5.0e-5, "density": 1390},
    "rollers": [
        {"name": "unwind", "kind": "unwind", "core_radius": 0.04, "radius": 0.065, "inertia": 8.5e-3, "friction": 1e-3},
        {"name": "idler1", "kind": "idle", "radius": 0.025, "inertia": 1.1e-3, "friction": 2.0e-4},
        {"name": "lead", "kind": "driven", "radius": 0.025, "inertia": 1.1e-3, "friction": 5.0e-4, "torque_gain": 2.0},
        {"name": "rewind", "kind": "rewind", "core_radius": 0.02, "radius": 0.026, "inertia": 1.1e-3, "friction": 1e-3}],
    "spans": [{"name": "s1", "length": 0.75, "tension": 14.0}, {"name": "s2", "length": 1.2},
              {"name": "s3", "length": 1.25, "tension": 14.0}]}})


def test_corpus_is_there():
    assert len(FILES) >= 20


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_malformed_section_is_one_line_naming_file_and_field(path: Path, tmp_path: Path):
    expect = path.read_text(encoding="utf-8").splitlines()[0].removeprefix("# expect: ")
    out = tmp_path / "sweep"
    result = cli_runner().invoke(cli, ["sweep", str(path), "--controller", "pi", "-o", str(out), "--quiet"])
    assert result.exit_code == 2, (result.exit_code, stderr_of(result), result.exception)
    lines = [ln for ln in stderr_of(result).splitlines() if ln]
    assert lines == [f"error: {path}: {expect}"], stderr_of(result)
    assert stdout_of(result) == "" and not out.exists()


def _params(raw: dict):
    return parameters(uncertainty_from(raw, LINE), LINE)


def _truncnorm_cdf(x: np.ndarray, mu: float, sd: float) -> np.ndarray:
    """CDF of the normal truncated at ±3 sd, from the error function (not scipy)."""
    phi = np.vectorize(lambda z: 0.5 * (1 + math.erf(z / math.sqrt(2))))
    a = NORMAL_TRUNCATION
    return (phi((x - mu) / sd) - phi(-a)) / (phi(a) - phi(-a))


def test_latin_hypercube_puts_one_point_in_every_stratum_of_every_parameter():
    params = _params({"web": {"youngs_modulus": {"relative": "±20 %"}, "thickness": {"relative": 0.05,
                                                                                    "distribution": "normal"}},
                      "speed": {"range": [0.5, 3.0]}, "friction": {"absolute": 1e-4},
                      "rollers": {"unwind": {"radius": {"range": "core-to-full"}}}})
    n = 64
    values = draw_sample(params, n, seed=7)
    assert values.shape == (n, len(params))
    for k, p in enumerate(params):
        x = values[:, k]
        assert np.all(x >= p.low) and np.all(x <= p.high), p.name
        u = (x - p.low) / (p.high - p.low) if p.distribution is Distribution.UNIFORM else \
            _truncnorm_cdf(x, p.nominal, p.sd)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n)), p.name  # one point per 1/n of probability
    E = next(p for p in params if p.name == "web.youngs_modulus")
    assert (E.low, E.high) == pytest.approx((0.8 * 4.0e9, 1.2 * 4.0e9), rel=1e-15)
    R = next(p for p in params if p.name == "rollers.unwind.radius")
    assert (R.low, R.high) == (0.04, 0.065)  # core to full (full: the current radius, the line's default)


def test_sobol_is_a_net_in_every_parameter():
    params = _params({"speed": {"range": [1.0, 2.0]}, "span_length": {"relative": 0.1}})
    n = 32
    values = draw_sample(params, n, seed=3, method=SamplingMethod.SOBOL)
    for k, p in enumerate(params):
        u = (values[:, k] - p.low) / (p.high - p.low)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n)), p.name


def test_the_sample_is_the_seeds_alone():
    params = _params({"speed": {"relative": 0.3}, "inertia": {"relative": 0.2}})
    a = draw_sample(params, 50, seed=11)
    assert np.array_equal(a, draw_sample(params, 50, seed=11))
    assert not np.array_equal(a, draw_sample(params, 50, seed=12))


def test_every_roller_spreads_skip_rollers_without_a_motor_and_own_spreads_replace_them():
    names = [p.name for p in _params({"torque_gain": {"relative": 0.1}, "friction": {"relative": 0.5},
                                      "rollers": {"lead": {"friction": {"absolute": 1e-4}}}})]
    assert [n for n in names if n.endswith("torque_gain")] == ["rollers.unwind.torque_gain", "rollers.lead.torque_gain",
                                                               "rollers.rewind.torque_gain"]
    lead = [p for p in _params({"friction": {"relative": 0.5}, "rollers": {"lead": {"friction": {"absolute": 1e-4}}}})
            if p.name == "rollers.lead.friction"]
    assert len(lead) == 1 and (lead[0].low, lead[0].high) == pytest.approx((4e-4, 6e-4), rel=1e-12)
    gain = next(p for p in _params({"torque_gain": {"relative": 0.1}}) if p.name == "rollers.unwind.torque_gain")
    assert gain.nominal == 1.0  # a roll without a torque_gain has the default 1


def test_every_cell_spread_covers_the_load_cells_and_a_spans_own_any_span():
    """``load_cell_gain`` varies each zone's load cell (its setpoint span: s1, s3) on its own,
    unit 1, around the file's gain; a span's own spread replaces it, and any span may have one
    (an LQR measures every tension)."""
    line = LINE.replace(spans=tuple(replace(s, load_cell_gain=1.04) if s.name == "s3" else s for s in LINE.spans))
    ps = parameters(uncertainty_from({"load_cell_gain": {"relative": 0.02}}, line), line)
    assert [p.name for p in ps] == ["spans.s1.load_cell_gain", "spans.s3.load_cell_gain"]
    assert [p.unit for p in ps] == ["1", "1"]
    assert [(p.nominal, p.low, p.high) for p in ps] == [pytest.approx((1.0, 0.98, 1.02), rel=1e-15),
                                                       pytest.approx((1.04, 1.04 * 0.98, 1.04 * 1.02), rel=1e-15)]
    own = _params({"load_cell_gain": {"relative": 0.02}, "span_length": {"relative": 0.01},
                   "spans": {"s2": {"load_cell_gain": {"range": [0.9, 1.1]}},
                             "s3": {"load_cell_gain": {"absolute": 0.05}}}})
    names = [p.name for p in own]
    assert names == ["spans.s1.length", "spans.s1.load_cell_gain", "spans.s2.length", "spans.s2.load_cell_gain",
                     "spans.s3.length", "spans.s3.load_cell_gain"]
    s3 = own[names.index("spans.s3.load_cell_gain")]
    assert (s3.low, s3.high) == pytest.approx((0.95, 1.05), rel=1e-15)
    v = draw_sample(own, 4, seed=1)[2]
    at, _ = apply_point(LINE, own, v)
    assert [s.load_cell_gain for s in at.spans] == [float(v[1]), float(v[3]), float(v[5])]


def test_a_point_is_exactly_its_values_on_the_line():
    params = _params({"web": {"youngs_modulus": {"relative": 0.2}, "density": {"range": [900, 1500]}},
                      "speed": {"range": [0.5, 2.0]}, "wound_tension": {"range": [0.0, 5.0]},
                      "load_cell_noise": {"range": [0.0, 0.3]}, "rollers": {"lead": {"torque_gain": {"relative": 0.1}},
                                                                            "rewind": {"radius": {"range": "core-to-full"}}},
                      "spans": {"s2": {"length": {"absolute": 0.1}}}})
    v = draw_sample(params, 5, seed=0)[3]
    line, noise = apply_point(LINE, params, v)
    got = {"web.youngs_modulus": line.web.youngs_modulus, "web.density": line.web.density, "speed": line.speed,
           "wound_tension": line.wound_tension, "load_cell_noise": noise,
           "rollers.lead.torque_gain": line.rollers[2].torque_gain, "rollers.rewind.radius": line.rollers[3].radius,
           "spans.s2.length": line.spans[1].length}
    assert got == {p.name: float(x) for p, x in zip(params, v)}
    # everything else as it was
    assert line.web.width == LINE.web.width and line.rollers[0] == LINE.rollers[0] and line.spans[0] == LINE.spans[0]
    assert apply_point(LINE, (), np.zeros(0)) == (LINE, None)


def test_a_point_outside_the_lines_ranges_is_a_line_error():
    params = _params({"rollers": {"lead": {"inertia": {"range": [1e-3, 1e9]}}}})
    with pytest.raises(LineError, match="inertia"):
        apply_point(LINE, params, np.array([1e9]))
