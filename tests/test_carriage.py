"""Carriages (dancers, accumulators): schema errors, the equations against independent
references (finite differences, the closed-form natural frequency, the festoon's steady
carriage speed, the conserved web in a carriage's spans) and both engines on a shipped design."""

from __future__ import annotations

import copy
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

import tensionctl as tc
from tensionctl.errors import LineError
from tensionctl.linefile import line_from_mapping, read_yaml

ROOT = Path(__file__).resolve().parents[1]
SPRING = ROOT / "designs" / "opp-film-spring-dancer.yaml"  # spring-loaded, under tension control
DANCER = ROOT / "designs" / "opp-film-dancer.yaml"  # weight-loaded, held by the dancer-position loop


def _base() -> dict:
    return read_yaml(SPRING)["line"]


def _line(edit) -> tc.Line:
    data = copy.deepcopy(_base())
    edit(data)
    return line_from_mapping({"line": data})


def _held(data):
    """The dancer held at x = 0 (the load sets the unwind zone's tension)."""
    data["spans"][0].pop("tension")
    data["carriages"][0].update(position=0.0, stiffness=0.0)


def festoon(strands: int = 8, transport: str = "mass-balance", damping: float = 0.0) -> tc.Line:
    """An accumulator: unwind, entry drive, a festoon of ``strands`` strands (idlers alternately
    on the carriage and on the frame), exit drive (master), rewind."""
    rollers = [{"name": "unwind", "kind": "unwind", "core_radius": 0.04, "radius": 0.2, "inertia": 0.05,
                "friction": 1e-3},
               {"name": "entry", "kind": "driven", "radius": 0.05, "inertia": 2e-3, "friction": 1e-3}]
    rollers += [{"name": f"f{k}", "kind": "idle", "radius": 0.04, "inertia": 5e-4, "friction": 2e-4}
                for k in range(strands - 1)]
    rollers += [{"name": "exit", "kind": "driven", "radius": 0.05, "inertia": 2e-3, "friction": 1e-3},
                {"name": "rewind", "kind": "rewind", "core_radius": 0.04, "radius": 0.06, "inertia": 0.05,
                 "friction": 1e-3}]
    spans = [{"name": "in", "length": 1.0, "tension": 50.0}]
    spans += [{"name": f"st{k}", "length": 2.0} for k in range(strands)]
    spans += [{"name": "out", "length": 1.0, "tension": 50.0}]
    data = {"name": "festoon", "web": {"material": "neo-hookean", "youngs_modulus": 2e9, "width": 0.5,
                                       "thickness": 5e-5, "density": 1200, "damping": damping},
            "speed": 2.0, "transport": transport, "master": "exit", "rollers": rollers, "spans": spans,
            "carriages": [{"name": "acc", "spans": [f"st{k}" for k in range(strands)], "mass": 40.0, "damping": 200.0,
                           "preload": 50.0 * strands + 5.0, "stroke": [-1.0, 1.0], "position": 0.0}]}
    # the entry zone (the strands) is held by the carriage: no setpoint on its spans
    return line_from_mapping({"line": data})


# ------------------------------------------------------------------------------ schema
@pytest.mark.parametrize("edit,path,words", [
    (lambda d: d["carriages"][0].update(spans=["s1", "s3"]), "line.carriages[0].spans", "consecutive"),
    (lambda d: d["carriages"][0].update(spans=["s1", "nope"]), "line.carriages[0].spans[1]", "unknown span"),
    (lambda d: d["carriages"][0].update(stroke=[0.01, 0.05]), "line.carriages[0].stroke", "hold x = 0"),
    (lambda d: d["carriages"][0].update(preload=100.0), "line.carriages[0].preload", "between"),
    (lambda d: d["carriages"][0].update(stiffness=0.0), "line.carriages[0]", "no stiffness and no position"),
    (lambda d: d["carriages"][0].update(position=0.0), "line.spans[0].tension", "remove the tension setpoint"),
    (lambda d: (_held(d), d["carriages"][0].update(preload=0.1)), "line.carriages[0].preload", "cannot carry"),
    (lambda d: d["carriages"].append(dict(d["carriages"][0], name="other")), "line.carriages[1].spans",
     "already on carriage"),
    (lambda d: d["carriages"][0].update(spans=["s2", "s3"]), "line.carriages[0].spans", "beyond tension zone"),
    (lambda d: d["carriages"][0].update(mass=-1.0), "line.carriages[0].mass", "between 0.0001 and 1e+06 kg"),
    (lambda d: d["carriages"][0].update(mass=1e-300), "line.carriages[0].mass", "between"),
    (lambda d: d["carriages"][0].update(geometry=1.5), "line.carriages[0].geometry", "between 0.001 and 1"),
    (lambda d: d["carriages"][0].update(damping=True), "line.carriages[0].damping", ""),
    (lambda d: d["carriages"][0].update(stroke=[-2.0, 0.05]), "line.carriages[0].stroke", "longer than 0"),
    (lambda d: d["carriages"][0].update(spring=3.0), "line.carriages[0]", "spring"),
])
def test_a_bad_carriage_is_an_error_naming_its_field(edit, path, words):
    with pytest.raises(LineError) as info:
        _line(edit)
    assert info.value.path.startswith(path), info.value
    assert words in str(info.value)


def test_the_preload_error_says_what_preload_would_balance_the_zone():
    with pytest.raises(LineError, match=r"between 8.16\d* and 48.16\d* N"):
        _line(lambda d: d["carriages"][0].update(preload=100.0))


def test_the_cli_names_the_file_and_field_and_exits_2(tmp_path):
    doc = read_yaml(SPRING)
    doc["line"]["carriages"][0]["stroke"] = [0.01, 0.05]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    out = subprocess.run([sys.executable, "-m", "tensionctl.cli", "validate", str(bad)], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert "bad.yaml" in out.stderr and "carriages[0].stroke" in out.stderr and "Traceback" not in out.stderr


# ----------------------------------------------------------------------------- physics
def _lines():
    spring = tc.load_design(SPRING).line
    return {"spring": spring, "held": _line(_held), "festoon": festoon(4)}


@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("damping", [0.0, 30.0])
@pytest.mark.parametrize("which", ["spring", "held", "festoon"])
def test_the_jacobian_equals_finite_differences_off_the_operating_point(which, damping, transport):
    line = _lines()[which]
    line = line.replace(web=dataclasses.replace(line.web, damping=damping))
    p = tc.NonlinearPlant(line, transport=transport)
    rng = np.random.default_rng(1)
    x = p.x0 * (1 + 1e-4 * rng.standard_normal(p.n_states))
    for c in line.carriages:
        x[p.state_index(f"x_{c.name}")] += 0.002
        x[p.state_index(f"xdot_{c.name}")] = 0.01
    J = p.jacobian(0.0, x, p.u0)
    fd = np.empty_like(J)
    for k in range(p.n_states):
        h = 1e-7 * max(1.0, abs(x[k]))
        e = np.zeros(p.n_states)
        e[k] = h
        fd[:, k] = (p.rhs(0.0, x + e, p.u0) - p.rhs(0.0, x - e, p.u0)) / (2 * h)
    scale = np.abs(fd).max(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(J - fd) <= 1e-6 * scale), np.abs(J - fd).max()


@pytest.mark.parametrize("which", ["spring", "held", "festoon"])
def test_the_operating_point_is_an_equilibrium_with_the_load_balancing_the_spans(which):
    line = _lines()[which]
    p = tc.NonlinearPlant(line)
    f = p.rhs(0.0, p.x0, p.u0)
    t = p.tensions(p.x0)
    for c in line.carriages:
        x = p.x0[p.state_index(f"x_{c.name}")]
        total = sum(t[line.span_index(n)] for n in c.spans)
        assert abs(c.geometry * total - (c.preload - c.stiffness * x)) <= 1e-12 * c.preload
        assert abs(f[p.state_index(f"xdot_{c.name}")]) <= 1e-12 * c.preload / c.mass
        assert f[p.state_index(f"x_{c.name}")] == 0.0
    # every state but the roll radii is at rest
    rest = [k for k, n in enumerate(p.state_names) if not n.startswith("R_")]
    assert np.abs(f[rest]).max() <= 1e-9 * max(np.abs(f).max(), 1.0)


def test_the_dancer_rings_at_the_closed_form_natural_frequency_with_the_rollers_held():
    """Kinematic spans, carriage undamped, rollers held: a mass on its spring and on the spans'
    stiffness, ω² = (k + g² Σ λ_j t'(λ_j) / L_j) / m with t' the Neo-Hookean GA(1 + 2/λ³)."""
    line = tc.load_design(SPRING).line
    c = dataclasses.replace(line.carriages[0], damping=0.0, geometry=0.8)
    line = line.replace(carriages=(c,), transport="kinematic")
    p = tc.NonlinearPlant(line)
    keep = [k for k, n in enumerate(p.state_names) if n.startswith(("lambda_", "x_", "xdot_"))]
    A = p.jacobian(0.0, p.x0, p.u0)[np.ix_(keep, keep)]
    GA = line.web.youngs_modulus / 3.0 * line.web.width * line.web.thickness
    x0 = p.x0[p.state_index("x_dancer")]
    k_spans = 0.0
    for n in c.spans:
        lam = p.x0[p.state_index(f"lambda_{n}")]
        L = line.spans[line.span_index(n)].length + c.geometry * x0
        k_spans += c.geometry**2 * lam * GA * (1 + 2 / lam**3) / L
    w = np.sqrt((c.stiffness + k_spans) / c.mass)
    ev = np.linalg.eigvals(A)
    top = ev[np.argsort(-np.abs(ev))][:2]
    assert np.allclose(np.sort(top.imag), [-w, w], rtol=1e-12, atol=0)
    assert np.abs(top.real).max() <= 1e-9 * w
    assert tc.scaled_parameters(line).carriages["dancer"].omega_n == pytest.approx(w, rel=1e-12)


@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
def test_a_festoon_fills_at_the_speed_difference_over_its_strands(transport):
    """Equal strand stretches, idlers stepping down by g ẋ per strand: with the carriage at
    ẋ = (v_in - v_out)/(g N) no strand's stretch changes (the classical accumulator result)."""
    N = 8
    line = festoon(N, transport)
    p = tc.NonlinearPlant(line)
    x = p.x0.copy()
    v_in, v_out = line.speed * 1.05, line.speed * 0.97
    lam = p.x0[p.state_index("lambda_st0")]
    xdot = (v_in - v_out) / (1.0 * N)
    for k in range(N):
        x[p.state_index(f"lambda_st{k}")] = lam
    x[p.state_index("lambda_in")] = lam
    x[p.state_index("v_entry")] = v_in
    for k in range(N - 1):
        x[p.state_index(f"v_f{k}")] = v_in - (k + 1) * xdot
    x[p.state_index("v_exit")] = v_out
    x[p.state_index("xdot_acc")] = xdot
    f = p.rhs(0.0, x, p.u0)
    rates = [f[p.state_index(f"lambda_st{k}")] for k in range(N)]
    assert np.abs(rates).max() <= 1e-14 * lam * line.speed / 2.0


def test_the_web_stored_on_a_carriage_changes_by_what_flows_in_minus_out():
    """Mass balance through a moving carriage: Σ L_j(t)/λ_j over its strands changes by
    ∫ (v_in/λ_in - v_out/λ_out) dt, integrated alongside (tight tolerances)."""
    line = festoon(4)
    p = tc.NonlinearPlant(line)
    spans = [line.span_index(f"st{k}") for k in range(4)]
    first, last = spans[0], spans[-1]
    iv_in = p.state_index(f"v_{line.rollers[first].name}")  # the roller the web enters the strands from
    iv_out = p.state_index(f"v_{line.rollers[last + 1].name}")
    il = [p.state_index(f"lambda_{line.spans[j].name}") for j in spans]
    il_up = p.state_index(f"lambda_{line.spans[first - 1].name}")
    ix = p.state_index("x_acc")
    u = p.u0.copy()
    u[p.input_index("u_exit")] *= 1.02  # the exit pulls: the festoon empties and the carriage moves
    lengths = np.array([line.spans[j].length for j in spans])

    def f(t, z):
        x = z[:-1]
        q = x[iv_in] / x[il_up] - x[iv_out] / x[il[-1]]
        return np.append(p.rhs(t, x, u), q)

    def stored(x):
        return float(np.sum((lengths + x[ix]) / x[il]))

    z0 = np.append(p.x0, 0.0)
    sol = solve_ivp(f, (0.0, 0.5), z0, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
    assert sol.success
    for t in np.linspace(0.05, 0.5, 10):
        z = sol.sol(t)
        residual = stored(z[:-1]) - stored(p.x0) - z[-1]
        assert abs(residual) <= 1e-9 * stored(p.x0), (t, residual)
    assert abs(sol.y[ix, -1] - p.x0[ix]) > 1e-6  # the carriage did move


# ------------------------------------------------------------------- design and engines
@pytest.fixture(scope="module")
def dancer_runs():
    design = tc.load_design(SPRING)
    ctrl = tc.design_controller(design.controller("pi"), design.line)
    from tensionctl.verify.scenarios import Scenario, Step
    from tensionctl.verify.simulate import simulate

    sc = Scenario("step", 6.0, tension_changes={"s1": (Step(0.2, 1.0),)})
    return design.line, {e: simulate(design.line, ctrl, sc, engine=e) for e in ("compiled", "python")}


def test_both_engines_run_the_dancer_line_alike(dancer_runs):
    line, runs = dancer_runs
    a, b = runs["compiled"], runs["python"]
    for name in ("x_dancer", "xdot_dancer", "t_s1", "t_s2", "v_idler1"):
        ya, yb = np.asarray(a.signals[name]), np.asarray(b.signals[name])
        assert np.abs(ya - yb).max() <= 1e-9 * (np.abs(yb).max() + 1e-12), name


def test_the_dancer_comes_to_rest_where_its_load_balances_its_spans(dancer_runs):
    line, runs = dancer_runs
    run = runs["compiled"]
    c = line.carriages[0]
    x = np.asarray(run.signals["x_dancer"])
    total = np.asarray(run.signals["t_s1"]) + np.asarray(run.signals["t_s2"])
    # after the 1 N step the spans carry about 2 N more and the spring gives way by ~2/k
    assert x[-1] == pytest.approx(x[0] - 2.0 / c.stiffness, rel=0.05)
    assert abs(c.geometry * total[-1] - (c.preload - c.stiffness * x[-1])) <= 1e-3 * c.preload


def test_a_carriage_past_its_stroke_is_an_event_not_a_clip():
    design = tc.load_design(SPRING)
    c = dataclasses.replace(design.line.carriages[0], stroke=(-0.002, 0.05))  # rests at +4.6 mm; +6 N pulls it to -10 mm
    line = design.line.replace(carriages=(c,))
    from tensionctl.verify.scenarios import Scenario, Step
    from tensionctl.verify.simulate import simulate

    ctrl = tc.design_controller(design.controller("pi"), line)
    run = simulate(line, ctrl, Scenario("step", 1.5, tension_changes={"s1": (Step(0.1, 3.0),)}))
    stops = [e for e in run.events if e.kind == "end-stop"]
    assert run.status == "end-stop" and stops and "dancer" in stops[0].detail
    assert np.asarray(run.signals["x_dancer"]).min() < c.stroke[0]  # reported, not clipped


# -------------------------------------------------------------- the dancer-position loop
@pytest.fixture(scope="module")
def held_runs():
    from tensionctl.verify.scenarios import builtin_scenario
    from tensionctl.verify.simulate import simulate

    design = tc.load_design(DANCER)
    ctrl = tc.design_controller(design.controller("pi"), design.line)
    sc = builtin_scenario("torque-disturbance", design.line)
    return design.line, ctrl, {e: simulate(design.line, ctrl, sc, engine=e) for e in ("compiled", "python")}


def test_a_held_zone_measures_its_carriage_and_tracks_its_position_reference(held_runs):
    line, ctrl, _ = held_runs
    assert "x_dancer" in ctrl.measurement_names and "t_s1" not in ctrl.measurement_names
    assert ctrl.reference_names == ("r_x_dancer", "r_t_s3", "r_v")
    assert list(ctrl.references_at_operating_point()) == [0.0, 14.0, line.speed]


def test_the_position_loop_returns_the_dancer_to_its_setpoint_while_the_load_sets_the_tension(held_runs):
    line, _, runs = held_runs
    c = line.carriages[0]
    for run in runs.values():
        assert run.status == "ok"
        x = np.asarray(run.signals["x_dancer"])
        total = np.asarray(run.signals["t_s1"]) + np.asarray(run.signals["t_s2"])
        assert np.abs(x).max() > 1e-5  # the disturbance moved it
        assert abs(x[-1]) <= 1e-2 * np.abs(x).max()  # the integrator brought it back
        assert abs(total[-1] - c.preload) <= 1e-4 * c.preload  # at rest the load is the tension
        assert np.all(np.asarray(run.signals["r_x_dancer"]) == c.position)
    a, b = runs["compiled"], runs["python"]
    for name in ("x_dancer", "t_s1", "u_unwind"):
        ya, yb = np.asarray(a.signals[name]), np.asarray(b.signals[name])
        assert np.abs(ya - yb).max() <= 1e-9 * (np.abs(yb).max() + 1e-12), name


def test_the_position_loop_is_stable_with_margins_on_the_closed_loop_eigenvalues(held_runs):
    """Every plant form the check uses: stable closed loop (eigenvalues of the scaled loop) and
    the loop-at-a-time margins of the unwind's input (the position loop's actuator)."""
    from tensionctl.analysis.loops import loop_report

    line, ctrl, _ = held_runs
    for law in ("neo-hookean", "hookean"):
        rep = loop_report(ctrl, line, law)
        assert rep.stable
        a = {m.input: m for m in rep.actuators}["u_unwind"].margins
        assert a.gain_margin_db > 6 and a.phase_margin_deg > 30


def test_a_held_dancer_pi_round_trips_through_a_gain_file(tmp_path, held_runs):
    line, ctrl, _ = held_runs
    design = tc.load_design(DANCER)
    path = tmp_path / "gains.yaml"
    tc.write_gains([ctrl], design.line, path)
    back = tc.load_gains(path, design.line, "pi")
    y, r = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    rng = np.random.default_rng(3)
    ctrl.reset()
    back.reset()
    for _ in range(50):
        yk = y * (1 + 1e-3 * rng.standard_normal(len(y)))
        yk[list(ctrl.measurement_names).index("x_dancer")] = 1e-3 * rng.standard_normal()
        assert np.allclose(ctrl.step(yk, r), back.step(yk, r), rtol=1e-12, atol=0)


def test_the_position_loop_runs_as_a_generic_state_space_controller(held_runs):
    """The PI's linear form as a `statespace` controller (measurements x_dancer, t_s3, ...;
    references r_x_dancer, r_t_s3, r_v) runs the same disturbance to within its gain schedule's
    frozen radii (the linear form holds the gains at the line's radii)."""
    from tensionctl.design.statespace import StateSpaceController
    from tensionctl.verify.scenarios import builtin_scenario
    from tensionctl.verify.simulate import simulate

    line, ctrl, runs = held_runs
    ss = StateSpaceController.from_controller(ctrl)
    assert ss.measurement_names[:1] == ("x_dancer",) and ss.reference_names == ctrl.reference_names
    run = simulate(line, ss, builtin_scenario("torque-disturbance", line))
    x, ref = np.asarray(run.signals["x_dancer"]), np.asarray(runs["compiled"].signals["x_dancer"])
    assert run.status == "ok"
    assert np.abs(x - ref).max() <= 0.01 * np.abs(ref).max()
