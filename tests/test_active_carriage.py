"""The actuated carriage (an active dancer: ``F = F0 + η u``, issue 15): its schema errors, the
input column of the plant's Jacobian against finite differences, the small-signal response from
``u`` to ``x`` against the closed form of a mass on its spring and the spans' stiffness, the
linear model's block structure, and both engines' right-hand side."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import tensionctl as tc
from tensionctl.errors import LineError
from tensionctl.linefile import line_from_mapping, read_yaml

ROOT = Path(__file__).resolve().parents[1]
SPRING = ROOT / "designs" / "opp-film-spring-dancer.yaml"  # spring-loaded, under tension control
DANCER = ROOT / "designs" / "opp-film-dancer.yaml"  # weight-loaded, held by the dancer-position loop

ETA, LIMIT = 10.0, 20.0  # N per unit input, N


def _data(path: Path = SPRING, **actuator) -> dict:
    data = copy.deepcopy(read_yaml(path)["line"])
    data["carriages"][0].update(actuator or {"force_gain": ETA, "force_limit": LIMIT})
    return data


def active_line(path: Path = SPRING, **actuator) -> tc.Line:
    """The shipped dancer line with its carriage actuated (``force_gain`` 10 N per unit, 20 N)."""
    return line_from_mapping({"line": _data(path, **actuator)})


# ------------------------------------------------------------------------------ schema
@pytest.mark.parametrize("actuator,path,words", [
    ({"force_gain": 10.0}, "line.carriages[0].force_limit", "needs both force_gain and force_limit"),
    ({"force_limit": 20.0}, "line.carriages[0].force_gain", "needs both"),
    ({"force_gain": 0.0, "force_limit": 20.0}, "line.carriages[0].force_gain", "between 1e-09 and 1e+09"),
    ({"force_gain": -10.0, "force_limit": 20.0}, "line.carriages[0].force_gain", "between"),
    ({"force_gain": float("nan"), "force_limit": 20.0}, "line.carriages[0].force_gain", "finite"),
    ({"force_gain": 10.0, "force_limit": float("inf")}, "line.carriages[0].force_limit", "finite"),
    ({"force_gain": 10.0, "force_limit": 0.0}, "line.carriages[0].force_limit", "between 1e-06 and 1e+08 N"),
    ({"force_gain": 10.0, "force_limit": -5.0}, "line.carriages[0].force_limit", "between"),
    ({"force_gain": True, "force_limit": 20.0}, "line.carriages[0].force_gain", "must be a number"),
])
def test_a_bad_actuator_is_an_error_naming_its_field(actuator, path, words):
    with pytest.raises(LineError) as err:
        active_line(**actuator)
    assert err.value.path == path, str(err.value)
    assert words in str(err.value)


def test_the_cli_names_the_file_and_field_and_exits_2(tmp_path):
    import subprocess
    import sys

    import yaml

    doc = read_yaml(SPRING)
    doc["line"]["carriages"][0]["force_gain"] = 10.0  # no force_limit
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    out = subprocess.run([sys.executable, "-m", "tensionctl.cli", "validate", str(bad)], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert "bad.yaml" in out.stderr and "carriages[0].force_limit" in out.stderr and "Traceback" not in out.stderr


def test_an_actuated_carriage_adds_one_input_after_the_motors_with_zero_steady_value():
    line = active_line()
    assert line.actuated == (0,)
    assert line.input_names == ("u_unwind", "u_lead", "u_rewind", "u_dancer")
    assert line.carriages[0].input_limit == LIMIT / ETA
    p = tc.NonlinearPlant(line)
    passive = tc.NonlinearPlant(tc.load_design(SPRING).line)
    assert p.input_names == line.input_names and p.u0[-1] == 0.0
    np.testing.assert_array_equal(p.u0[:-1], passive.u0)
    np.testing.assert_array_equal(p.x0, passive.x0)  # the operating point is the passive carriage's
    np.testing.assert_array_equal(p.rhs(0.0, p.x0, p.u0), passive.rhs(0.0, passive.x0, passive.u0))
    with pytest.raises(ValueError, match="passive"):
        _ = passive.line.carriages[0].input_limit


def test_the_load_is_the_preload_plus_the_actuator_force():
    line = active_line()
    p = tc.NonlinearPlant(line)
    c = line.carriages[0]
    u = p.u0.copy()
    u[-1] = 0.7
    f0, f1 = p.rhs(0.0, p.x0, p.u0), p.rhs(0.0, p.x0, u)
    i = p.state_index("xdot_dancer")
    # only the carriage's acceleration changes, by η u / m (Newton's law with F = F0 + η u)
    assert f1[i] - f0[i] == pytest.approx(ETA * 0.7 / c.mass, rel=1e-12)
    others = np.arange(p.n_states) != i
    np.testing.assert_array_equal(f1[others], f0[others])
    np.testing.assert_allclose(p.forces(u), [c.preload + ETA * 0.7], rtol=1e-15)


# ----------------------------------------------------------------------------- physics
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("damping", [0.0, 30.0])
@pytest.mark.parametrize("path", [SPRING, DANCER], ids=["spring", "held"])
def test_the_jacobians_equal_finite_differences_off_the_operating_point(path, damping, transport):
    line = active_line(path)
    line = line.replace(web=dataclasses.replace(line.web, damping=damping))
    p = tc.NonlinearPlant(line, transport=transport)
    rng = np.random.default_rng(3)
    x = p.x0 * (1 + 1e-4 * rng.standard_normal(p.n_states))
    x[p.state_index("x_dancer")] += 0.002
    x[p.state_index("xdot_dancer")] = 0.01
    u = p.u0 + 0.3 * rng.standard_normal(p.n_inputs)
    B = p.input_jacobian(0.0, x, u)
    fd = np.empty_like(B)
    for k in range(p.n_inputs):
        h = 1e-6 * max(1.0, abs(u[k]))
        e = np.zeros(p.n_inputs)
        e[k] = h
        fd[:, k] = (p.rhs(0.0, x, u + e) - p.rhs(0.0, x, u - e)) / (2 * h)
    scale = np.abs(fd).max() + 1e-300
    assert np.all(np.abs(B - fd) <= 1e-7 * scale), np.abs(B - fd).max()
    assert B[p.state_index("xdot_dancer"), -1] == ETA / line.carriages[0].mass
    # the state Jacobian at an actuated input too (the force enters ẍ only, so J does not change)
    J = p.jacobian(0.0, x, u)
    fdx = np.empty_like(J)
    for k in range(p.n_states):
        h = 1e-7 * max(1.0, abs(x[k]))
        e = np.zeros(p.n_states)
        e[k] = h
        fdx[:, k] = (p.rhs(0.0, x + e, u) - p.rhs(0.0, x - e, u)) / (2 * h)
    assert np.all(np.abs(J - fdx) <= 1e-6 * (np.abs(fdx).max(axis=1, keepdims=True) + 1e-300))


def _closed_form_stiffness(p: tc.NonlinearPlant, line: tc.Line) -> float:
    """``k + g² Σ λ_j t'(λ_j) / L_j`` (N/m) with t' the Neo-Hookean ``GA(1 + 2/λ³)`` and ``L_j``
    the span's length at the carriage's rest position."""
    c = line.carriages[0]
    GA = line.web.youngs_modulus / 3.0 * line.web.width * line.web.thickness
    x0 = p.x0[p.state_index("x_dancer")]
    k = c.stiffness
    for n in c.spans:
        lam = p.x0[p.state_index(f"lambda_{n}")]
        L = line.spans[line.span_index(n)].length + c.geometry * x0
        k += c.geometry**2 * lam * GA * (1 + 2 / lam**3) / L
    return k


@pytest.mark.parametrize("geometry", [1.0, 0.8])
def test_the_static_gain_from_force_to_position_is_eta_over_the_stiffness_with_the_rollers_held(geometry):
    """Kinematic spans, rollers held (the tension loops open): the carriage is a mass on its
    spring and on the spans' stiffness, ``δx/δu = η / (k + g² Σ λ t'/L)`` at s -> 0, and its
    resonance ``|G(jω)|`` peaks at ``ω_n`` (the natural frequency's closed form)."""
    line = active_line()
    c = dataclasses.replace(line.carriages[0], geometry=geometry)
    line = line.replace(carriages=(c,), transport="kinematic")
    p = tc.NonlinearPlant(line)
    keep = [k for k, n in enumerate(p.state_names) if n.startswith(("lambda_", "x_", "xdot_"))]
    A = p.jacobian(0.0, p.x0, p.u0)[np.ix_(keep, keep)]
    B = p.input_jacobian(0.0, p.x0, p.u0)[keep, -1]
    out = keep.index(p.state_index("x_dancer"))
    k_total = _closed_form_stiffness(p, line)

    def G(s: complex) -> complex:
        return np.linalg.solve(s * np.eye(len(keep)) - A, B)[out]

    w_n = np.sqrt(k_total / c.mass)
    assert G(1e-7j * w_n) == pytest.approx(ETA / k_total, rel=1e-6)
    # the resonance: with damping c the peak of a mass-spring-damper lies at ω_n sqrt(1 - 2ζ²)
    zeta = c.damping / (2 * np.sqrt(k_total * c.mass))
    w = np.linspace(0.5, 1.5, 4001) * w_n
    peak = w[np.argmax([abs(G(1j * wk)) for wk in w])]
    assert peak == pytest.approx(w_n * np.sqrt(1 - 2 * zeta**2), rel=1e-3)


def test_the_linear_model_gives_the_input_to_its_own_zones_carriage_row():
    """The paper's block structure: u_dancer is an input of the unwind zone's block only,
    ``η/m`` on the carriage speed's row (exact form: M = I), ``η`` with M's ``m`` (seed form)."""
    line = active_line()
    m = tc.linearize(line)
    assert m.inputs == line.input_names
    col = m.inputs.index("u_dancer")
    Bu = m.B_u.toarray()
    rows = np.flatnonzero(Bu[:, col])
    assert [m.states[r] for r in rows] == ["xdot_dancer"]
    assert Bu[rows[0], col] == pytest.approx(ETA / line.carriages[0].mass, rel=1e-15)
    for name, block in m.zones.items():
        if name == "unwind":
            assert block.inputs == ("u_unwind", "u_dancer")
            assert block.B.shape == (len(block.states), 2)
            np.testing.assert_array_equal(block.B[:, 1], Bu[[m.states.index(s) for s in block.states], col])
        else:
            assert "u_dancer" not in block.inputs
    seed = tc.linearize(line, "seed")
    ir = seed.states.index("xdot_dancer")
    assert seed.B_u.toarray()[ir, col] / seed.M[ir] == pytest.approx(ETA / line.carriages[0].mass, rel=1e-14)
    # the motor columns are the passive line's (the actuator adds a column, nothing else)
    passive = tc.linearize(tc.load_design(SPRING).line)
    np.testing.assert_array_equal(Bu[:, :col], passive.B_u.toarray())
    np.testing.assert_array_equal(m.C_full.toarray(), passive.C_full.toarray())


# ----------------------------------------------------------------------------- engines
@pytest.mark.parametrize("damping", [0.0, 30.0])
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
def test_the_compiled_right_hand_side_equals_the_numpy_plant_with_a_force_input(transport, damping):
    pytest.importorskip("numba")
    from tensionctl._kernels import rhs_into

    line = active_line()
    line = line.replace(web=dataclasses.replace(line.web, damping=damping))
    p = tc.NonlinearPlant(line, transport=transport)
    P = p.kernel_arrays()
    assert list(P.car_input) == [p.n_inputs - 1] and list(P.car_gain) == [ETA]
    rng = np.random.default_rng(5)
    out, tens = np.empty(p.n_states), np.empty(p.n_spans)
    for _ in range(10):
        x = p.x0 * (1 + 1e-3 * rng.standard_normal(p.n_states))
        x[p.state_index("xdot_dancer")] = 0.01 * rng.standard_normal()
        u = p.u0 + rng.standard_normal(p.n_inputs)
        d = rng.standard_normal(p.n_rollers)
        loads = p.kernel_loads(u, d)
        assert loads.shape == (p.n_rollers + 1,) and loads[-1] == ETA * u[-1]
        rhs_into(x, loads, P, tens, out)
        ref = p.rhs(0.0, x, u, d)
        np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_the_batched_paths_refuse_an_actuated_carriage_and_the_one_run_path_runs_it():
    """The batched kernel has no carriages (verify/batch_setup.py): an actuated one is refused by
    both its checks, never run as a fixed idler or a passive dancer; the one-run path runs it."""
    from tensionctl.verify.batch import BatchUnsupported, Status, batch_unsupported, run_batched, run_one
    from tensionctl.verify.batch_setup import bulk_unsupported
    from tensionctl.verify.scenarios import builtin_scenario

    design = tc.load_design(ROOT / "designs" / "opp-film-active-dancer.yaml")
    line = design.line
    assert line.actuated == (0,)
    pi = tc.design_controller(design.controller("pi"), line)
    assert "carriages" in bulk_unsupported(line)
    assert "carriages" in batch_unsupported(line, pi)
    sc = builtin_scenario("setpoint-step", line, 0.2)
    with pytest.raises(BatchUnsupported, match="carriages"):
        run_batched([line], pi, sc)
    assert run_one(line, pi, sc).status is Status.OK
