"""A load cell with a gain (``Span.load_cell_gain``: the cell reads ``g t``), against references
that do not share the code under test: the steady state of an integrating loop (the true tension
settles at ``setpoint / g``, the controller's reading at the setpoint), the numpy loop against the
compiled one, each batched run against its own single run, the margins against those of the same
loop with the controller's tension-loop gains scaled by ``g``, and the schema's refusals."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tensionctl.design import load_design
from tensionctl.design._kernel_arrays import compiled_step
from tensionctl.design.gains import design_controller
from tensionctl.errors import LineError, LineFileError
from tensionctl.line import Span
from tensionctl.verify import Scenario, Step, simulate, simulate_linear
from tensionctl.verify.batch import run_batched, run_one

pytest.importorskip("numba")

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture(scope="module")
def film():
    d = load_design(DESIGN)
    return d, d.line, design_controller(d.controller("pi"), d.line)


def _with_gains(line, gains: dict[str, float]):
    return line.replace(spans=tuple(dataclasses.replace(s, load_cell_gain=gains[s.name]) if s.name in gains else s
                                    for s in line.spans))


# ------------------------------------------------------------------ the closed form at rest
def test_an_integrating_loop_settles_at_the_setpoint_over_the_gain(film):
    """PI with integral action: at rest its tension error is zero, so the cell reads the
    setpoint and the true tension is ``setpoint / g``; the other cell (g = 1) stays at its own
    setpoint.  Tolerances scale with how far the run is still moving over its last second."""
    _, line, ctrl = film
    g = 1.05
    run = simulate(_with_gains(line, {"s3": g}), ctrl, Scenario("hold", 8.0), engine="compiled")
    assert run.status == "ok"
    tf = compiled_step(ctrl).state.tf  # the controller's last reading of each of its load cells (no filter)
    last = run.time >= run.time[-1] - 1.0
    assert ctrl.measurement_names[:2] == ("t_s1", "t_s3")  # the tension loops' order
    for span, gain, q in (("s3", g, 1), ("s1", 1.0, 0)):
        t = run[f"t_{span}"]
        residue = float(np.abs(t[last] - t[-1]).max())  # still settling by at most this
        setpoint = line.spans[line.span_index(span)].tension
        tol = 10.0 * residue + 1e-9 * setpoint
        assert residue < 1e-4 * setpoint  # settled well enough for the test to mean something
        assert abs(t[-1] - setpoint / gain) <= tol, (span, t[-1], setpoint / gain, tol)
        assert abs(tf[q] - setpoint) <= gain * tol, (span, tf[q], setpoint)  # the reading
        assert abs(setpoint / 1.05 - setpoint) > 100 * tol  # a gain missed or misplaced would fail by far
    lin = simulate_linear(_with_gains(line, {"s3": g}), ctrl, Scenario("hold", 8.0))  # the linear model's loop too
    t, setpoint = lin["t_s3"], line.spans[line.span_index("s3")].tension
    residue = float(np.abs(t[last] - t[-1]).max())
    assert residue < 1e-4 * setpoint
    assert abs(t[-1] - setpoint / g) <= 10.0 * residue + 1e-9 * setpoint, (t[-1], setpoint / g)


def test_a_gain_of_one_is_the_run_without_it_to_the_bit(film):
    _, line, ctrl = film
    sc = Scenario("step", 1.0, {"s1": (Step(0.2, 1.0),)}, noise={"t": 0.05}, seed=2, load_cell_filter=0.003)
    a = simulate(line, ctrl, sc, engine="compiled")
    b = simulate(_with_gains(line, {"s1": 1.0, "s2": 1.0, "s3": 1.0}), ctrl, sc, engine="compiled")
    for name in a.signals:
        assert np.array_equal(a[name], b[name]), name


# ------------------------------------------------------------ the engines, equal to each other
def _same_run(a, b) -> None:
    assert (a.meta["engine"], b.meta["engine"]) == ("python", "compiled")
    assert a.status == b.status and [e.kind for e in a.events] == [e.kind for e in b.events]
    for name in a.signals:
        scale = np.abs(a[name]).max()
        tol = 1e-6 if name.startswith("e_") else 1e-9  # test_compiled's tolerances
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)


@pytest.mark.parametrize("method", ["pi", "lqr"])
@pytest.mark.parametrize("relaxation", [0.0, 5e-4], ids=["elastic", "damped"])
def test_both_engines_read_the_gains_alike(film, method, relaxation):
    """Gains off 1 on every span (the LQR measures every tension), with noise and a load-cell
    filter, on an elastic and a damped web (there the cell reads ``g (t_e + c λ̇/λ)``): the
    numpy loop and the compiled one give the same run, and it is not the run at gain 1."""
    d, line, _ = film
    if relaxation:
        EA = line.web.youngs_modulus * line.web.width * line.web.thickness
        line = line.replace(web=dataclasses.replace(line.web, damping=relaxation * EA))
    ctrl = design_controller(d.controller(method), line)
    sc = Scenario("noisy", 1.5, {"s1": (Step(0.3, 1.0),)}, noise={"t": 0.02, "v": 1e-4}, seed=5,
                  load_cell_filter=0.004)
    off = _with_gains(line, {"s1": 1.07, "s2": 0.9, "s3": 0.93})
    a = simulate(off, ctrl, sc, engine="python")
    b = simulate(off, ctrl, sc, engine="compiled")
    _same_run(a, b)
    nominal = simulate(line, ctrl, sc, engine="compiled")
    assert np.abs(b["t_s3"][-100:] - nominal["t_s3"][-100:]).min() > 0.1  # the gain acts (14/0.93 - 14 = 1 N)


# --------------------------------------------------------------- the batched kernel, run by run
def test_each_batched_run_reads_its_own_gains(film):
    """Lines far apart (modulus, speed, friction, roll radii) with gains far apart per run and
    per cell, with noise: each batched run equals its own single run, in two orders of the
    batch (a run given its neighbour's gains would match the neighbour's run instead)."""
    _, line, ctrl = film
    gains = [(0.7, 1.4), (1.45, 0.75), (1.0, 1.2), (0.85, 1.0), (1.3, 1.3), (0.75, 0.8)]
    lines = []
    for k, (g1, g3) in enumerate(gains):
        lo = k % 2 == 0
        web = dataclasses.replace(line.web, youngs_modulus=line.web.youngs_modulus * (0.6 if lo else 1.8))
        rollers = tuple(dataclasses.replace(r, friction=r.friction * (0.3 if lo else 2.5),
                                            **({"radius": r.core_radius + (0.1 if lo else 0.8)
                                                * (r.full_radius - r.core_radius)} if r.is_roll else {}))
                        for r in line.rollers)
        ln = line.replace(web=web, rollers=rollers, speed=line.speed * (0.6 if lo else 1.5))
        lines.append(_with_gains(ln, {"s1": g1, "s3": g3}))
    sc = Scenario("step", 1.5, {"s1": (Step(0.4, 1.0),)}, noise={"t": 0.02}, seed=8)
    singles = [run_one(ln, ctrl, sc) for ln in lines]
    iae = [s.metrics["rewind"]["iae"] for s in singles]
    assert max(iae) > 3 * min(iae)  # the runs differ: a swap would show
    for order in (list(range(6)), [4, 1, 5, 0, 3, 2]):
        out = run_batched([lines[i] for i in order], ctrl, sc)
        assert {o.engine for o in out} == {"batched"}
        for o, i in zip(out, order):
            ref = singles[i]
            assert o.status is ref.status
            for zone, m in ref.metrics.items():
                for key, v in m.items():
                    got = o.metrics[zone][key]
                    if math.isnan(v) or math.isinf(v):
                        assert got == v or (math.isnan(got) and math.isnan(v)), (i, zone, key)
                    else:
                        assert got == pytest.approx(v, rel=1e-12, abs=1e-300), (i, zone, key, got, v)


# ------------------------------------------------------------------------ the linear margins
def test_margins_see_the_gain_as_the_tension_loops_scaled_by_it(film):
    """The loop broken at an input with a cell of gain g is the loop with that cell's PI
    (kp and ki of its tension loop) scaled by g and a perfect cell: the same closed-loop poles
    and margins, and not those of the loop at g = 1."""
    from tensionctl.analysis.loops import loop_report
    from tensionctl.design.pi.settings import PISettings

    d, line, ctrl = film
    g = 1.6
    at_g = loop_report(ctrl, _with_gains(line, {"s3": g}))
    settings = d.controller("pi")
    assert isinstance(settings, PISettings) and not settings.gain_scale
    scaled = design_controller(settings.model_copy(
        update={"gain_scale": {"rewind.kp_tension": g, "rewind.ki_tension": g}}), line)
    ref = loop_report(scaled, line)
    nominal = loop_report(ctrl, line)
    assert at_g.stable == ref.stable
    assert at_g.spectral == pytest.approx(ref.spectral, rel=1e-9)
    for a, b in zip(at_g.actuators, ref.actuators):
        assert a.input == b.input
        assert a.disk_margin == pytest.approx(b.disk_margin, rel=1e-7), a.input
        for key in ("gain_margin_db", "phase_margin_deg", "crossover"):
            assert getattr(a.margins, key) == pytest.approx(getattr(b.margins, key), rel=1e-7), (a.input, key)
    assert at_g.disk_margin == pytest.approx(ref.disk_margin, rel=1e-7)
    rew = next(a for a in at_g.actuators if a.input == "u_rewind")
    rew_n = next(a for a in nominal.actuators if a.input == "u_rewind")
    assert abs(rew.margins.phase_margin_deg - rew_n.margins.phase_margin_deg) > 1.0  # degrees: the gain shows


# ------------------------------------------------------------------------------- the schema
@pytest.mark.parametrize("value, problem", [(0, "must be positive"), (-1.05, "must be positive"),
                                            ("1.05", "must be a number"), (True, "must be a number"),
                                            (2.5, "must be between 0.5 and 2 (got"), (0.3, "between 0.5 and 2")])
def test_a_gain_out_of_range_is_a_line_error_naming_the_field(tmp_path: Path, value, problem):
    data = yaml.safe_load(DESIGN.read_text(encoding="utf-8"))
    data["line"]["spans"][2]["load_cell_gain"] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    with pytest.raises(LineFileError) as info:
        load_design(path)
    assert "line.spans[2].load_cell_gain" in str(info.value) and problem in str(info.value), str(info.value)
    with pytest.raises(LineError, match="load_cell_gain"):
        Span("s", 1.0, load_cell_gain=value)


def test_the_file_carries_the_gain(tmp_path: Path):
    data = yaml.safe_load(DESIGN.read_text(encoding="utf-8"))
    data["line"]["spans"][2]["load_cell_gain"] = 1.03
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    line = load_design(path).line
    assert [s.load_cell_gain for s in line.spans] == [1.0, 1.0, 1.03]
