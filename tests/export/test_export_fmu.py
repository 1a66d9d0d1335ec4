"""The line as an FMI 2.0 FMU: checked by fmpy's model-description validation and simulated
under fmpy with the operating point's inputs and a torque step, against tensionctl's own plant:
co-simulation under the same RK4 arithmetic to 1e-10, and co-simulation (RK4 at 0.1 ms) and
model exchange (fmpy's CVode) against a DOP853 integration at rtol 1e-12."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exporting import DESIGNS, c_compiler
from lines import FILM, build, cli_runner, stderr_of, stdout_of
from tensionctl import NonlinearPlant
from tensionctl.cli import cli
from tensionctl.design import load_design
from tensionctl.export.fmu import export_fmu

fmpy = pytest.importorskip("fmpy", reason="fmpy (test extra) validates and simulates the FMU")
from fmpy.validation import validate_fmu  # noqa: E402

STEP_AT = 0.5005  # s, between two communication points: fmpy steps to it


def _damped(line):
    """``line`` on a damped web (c = 300 N s) and the mass-balance span model: the moving-roller
    term then enters the tensions too."""
    return line.replace(web=dataclasses.replace(line.web, damping=300.0), transport="mass-balance")


def _lines():
    return [
        pytest.param(lambda: load_design(DESIGNS / "opp-film-4roll.yaml").line, id="opp"),
        pytest.param(lambda: load_design(DESIGNS / "process-line-6span.yaml").line, id="process-idlers"),
        pytest.param(lambda: load_design(DESIGNS / "winder-3motor.yaml").line.replace(roll_equation="paper"),
                     id="winder-paper-roll"),
        pytest.param(lambda: build(FILM, web={**FILM["web"], "damping": 600.0}, transport="mass-balance"),
                     id="film-damped"),
        pytest.param(lambda: load_design(DESIGNS / "opp-film-dancer.yaml").line, id="dancer-held"),
        pytest.param(lambda: _damped(load_design(DESIGNS / "opp-film-spring-dancer.yaml").line),
                     id="spring-dancer-damped-mass-balance"),
        pytest.param(lambda: load_design(DESIGNS / "festoon-accumulator.yaml").line, id="festoon"),
    ]


def _simulate(path, line, plant, substep=None, fmi_type="CoSimulation"):
    un = [f"u_{line.rollers[i].name}" for i in line.driven]
    dn = [f"d_{r.name}" for r in line.rollers]
    u0 = plant.u0
    u1 = u0.copy()
    u1[0] += 0.02 * abs(u0[0]) + 0.01 * max(abs(u0).max(), 1.0)  # a step of the first drive's input
    d0 = np.zeros(len(dn))
    d1 = d0.copy()
    d1[1] = 0.01  # and of a torque disturbance, N m
    dtype = np.dtype([("time", float)] + [(n, float) for n in un + dn])
    signals = np.array([(0.0, *u0, *d0), (STEP_AT, *u0, *d0), (STEP_AT, *u1, *d1), (1.0, *u1, *d1)], dtype=dtype)
    outs = [f"t_{s.name}" for s in line.spans] + [f"v_{r.name}" for r in line.rollers] + \
        [f"lambda_{s.name}" for s in line.spans] + [f"R_{line.rollers[0].name}", f"R_{line.rollers[-1].name}"] + \
        [f"{k}_{c.name}" for k in ("x", "xdot", "F") for c in line.carriages]
    extra = {"relative_tolerance": 1e-12} if fmi_type == "ModelExchange" else {"step_size": 1e-3}
    res = fmpy.simulate_fmu(str(path), start_time=0.0, stop_time=1.0, output_interval=1e-3,
                            input=signals, output=outs, fmi_type=fmi_type,
                            start_values={} if substep is None else {"rk4_substep": substep}, **extra)
    return res, (u0, d0), (u1, d1)


def _states(res, line) -> np.ndarray:
    names = [f"v_{r.name}" for r in line.rollers] + [f"lambda_{s.name}" for s in line.spans] + \
        [f"R_{line.rollers[0].name}", f"R_{line.rollers[-1].name}"] + \
        [f"x_{c.name}" for c in line.carriages] + [f"xdot_{c.name}" for c in line.carriages]
    return np.stack([res[n] for n in names], axis=1)


def _rk4(plant, x, u, d, h, n):
    for _ in range(n):
        k1 = plant.rhs(0.0, x, u, d)
        k2 = plant.rhs(0.0, x + 0.5 * h * k1, u, d)
        k3 = plant.rhs(0.0, x + 0.5 * h * k2, u, d)
        k4 = plant.rhs(0.0, x + h * k3, u, d)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@pytest.fixture(scope="module")
def compiler():
    if c_compiler() is None:
        pytest.skip("no C compiler (cc, gcc, clang): the FMU has no binary to simulate")


@pytest.mark.parametrize("make", _lines())
def test_fmu_validates_and_matches_the_plant(make, tmp_path, compiler):
    line = make()
    res_fmu = export_fmu(line, tmp_path / "line.fmu")
    assert res_fmu.binary == "linux64"
    assert validate_fmu(str(res_fmu.path)) == []
    md = fmpy.read_model_description(str(res_fmu.path))
    assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == res_fmu.model_identifier
    causality = {v.name: v.causality for v in md.modelVariables}
    assert {f"u_{line.rollers[i].name}" for i in line.driven} | {f"d_{r.name}" for r in line.rollers} == \
        {n for n, c in causality.items() if c == "input"}
    assert {f"t_{s.name}" for s in line.spans} <= {n for n, c in causality.items() if c == "output"}

    plant = NonlinearPlant(line)
    res, (u0, d0), (u1, d1) = _simulate(res_fmu.path, line, plant)
    X = _states(res, line)
    T = res["time"]
    # the same arithmetic: tensionctl's plant under the FMU's RK4 substeps, interval by interval
    x = plant.x0.copy()
    ref = [x]
    for k in range(len(T) - 1):
        h = T[k + 1] - T[k]
        n = max(1, math.ceil(h / res_fmu.substep))
        u, d = (u0, d0) if T[k] < STEP_AT else (u1, d1)
        x = _rk4(plant, x, u, d, h / n, n)
        ref.append(x)
    ref = np.array(ref)
    scale = np.abs(ref).max(axis=0)
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-10 * scale.max())
    tens = plant.tensions(ref)
    for j, s in enumerate(line.spans):
        np.testing.assert_allclose(res[f"t_{s.name}"], tens[:, j], rtol=1e-9, atol=1e-9 * np.abs(tens).max())
    assert np.abs(tens[-1] - tens[0]).max() > 1e-3 * np.abs(tens).max()  # the step moved the tensions
    for c in line.carriages:  # and the carriages, whose load is an output
        assert np.ptp(res[f"x_{c.name}"]) > 1e-6 and np.ptp(res[f"xdot_{c.name}"]) > 0.0
        np.testing.assert_array_equal(res[f"F_{c.name}"], c.preload)


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("make", _lines()[:2] + _lines()[3:])
def test_fmu_within_its_solver_tolerance_of_an_accurate_integration(make, fmi_type, tmp_path, compiler):
    """Co-simulation with RK4 at 0.1 ms, and model exchange under fmpy's CVode at rtol 1e-12
    (its global error about 1e-8 of the signal's scale here)."""
    line = make()
    plant = NonlinearPlant(line)
    path = export_fmu(line, tmp_path / "line.fmu").path
    res, (u0, d0), (u1, d1) = _simulate(path, line, plant, substep=1e-4, fmi_type=fmi_type)
    T = res["time"]
    assert T[-1] == pytest.approx(1.0)
    times = np.unique(T)  # model exchange records the input event's time twice (the state is continuous)
    first, second = times[times <= STEP_AT], times[times >= STEP_AT]
    a = solve_ivp(lambda t, x: plant.rhs(t, x, u0, d0), (0.0, STEP_AT), plant.x0, method="DOP853", rtol=1e-12,
                  atol=1e-14, t_eval=first)
    b = solve_ivp(lambda t, x: plant.rhs(t, x, u1, d1), (STEP_AT, 1.0), a.y[:, -1], method="DOP853", rtol=1e-12,
                  atol=1e-14, t_eval=second)
    ref = np.concatenate([a.y, b.y[:, 1:]], axis=1).T[np.searchsorted(times, T)]
    X = _states(res, line)
    assert X.shape == ref.shape
    # RK4 at 0.1 ms: about 2e-8 of each signal's scale here (1e-6 at the default substep)
    worst = float((np.abs(X - ref) / np.abs(ref).max(axis=0)).max())
    assert worst < 1e-6, worst


def test_export_fmu_from_the_command_line(tmp_path, compiler):
    file = str(DESIGNS / "process-line-6span.yaml")
    res = cli_runner().invoke(cli, ["export", file, "--format", "fmu", "-o", str(tmp_path / "fmu")])
    assert res.exit_code == 0, stderr_of(res)
    path = tmp_path / "fmu" / "process-line-6span.fmu"
    assert stdout_of(res).startswith(f"wrote {path} (FMI 2.0 co-simulation and model exchange, C source and a "
                                     "linux64 binary")
    assert validate_fmu(str(path)) == []


def test_source_only_fmu(tmp_path):
    line = load_design(DESIGNS / "opp-film-4roll.yaml").line
    res = export_fmu(line, tmp_path / "src.fmu", binary=False)
    assert res.binary is None
    import zipfile

    names = zipfile.ZipFile(res.path).namelist()
    assert sorted(names) == ["modelDescription.xml", f"sources/{res.model_identifier}.c"]
    assert validate_fmu(str(res.path)) == []
    md = fmpy.read_model_description(str(res.path))
    assert md.coSimulation is not None and md.modelExchange is not None
    assert len(md.derivatives) == len(line.rollers) + len(line.spans) + 2
