"""The compiled simulator against the numpy reference, piece by piece and whole runs: the plant
kernel against :meth:`NonlinearPlant.rhs`, the compiled PI and LQR steps against the
controllers' own ``step``, and whole closed-loop runs of both engines (signals, events,
status, counters, controller memory)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lines import FILM, NONWOVEN, build
from steps import assert_compiled_steps_match
from tensionctl import NonlinearPlant
from tensionctl.design import LQRSettings, MPCSettings, PISettings, design_controller, load_design
from tensionctl.design._kernel_arrays import KernelKind, compiled_step
from tensionctl.verify import Scenario, Step, builtin_scenario, simulate
from tensionctl.verify.scenarios import Ramp

pytest.importorskip("numba")  # a dependency; this names the failure if it is missing
from tensionctl._kernels import lqr_step, pi_step, rhs_into  # noqa: E402

DESIGNS = sorted((Path(__file__).parents[2] / "designs").glob("*.yaml"))
EPS = np.finfo(float).eps


def _controllers():
    out = []
    for path in DESIGNS:
        design = load_design(path)
        for s in design.controllers:
            if s.method.value != "mpc":
                out.append(pytest.param(path, s.name, id=f"{path.stem}-{s.name}"))
    return out


def _controllers_and_roll_equation():
    """Every compiled controller on the line's roll equation, and the winder's under the paper's
    one too (the feed-forward's wound-roll term with J' w kept)."""
    out = [pytest.param(*p.values, "momentum", id=p.id) for p in _controllers()]
    winder = next(p for p in DESIGNS if p.stem == "winder-3motor")
    return out + [pytest.param(winder, name, "paper", id=f"winder-3motor-{name}-paper") for name in ("pi", "lqr")]


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
@pytest.mark.parametrize("material", ["neo-hookean", "hookean"])
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("roll", ["momentum", "paper"])
@pytest.mark.parametrize("relaxation", [0.0, 0.02], ids=["elastic", "damped"])
def test_plant_kernel_equals_the_numpy_plant(path, material, transport, roll, relaxation):
    line = load_design(path).line
    if relaxation:  # a Kelvin-Voigt web, relaxation time c/(E A) = 20 ms
        web = line.web
        line = line.replace(web=type(web)(**{**vars(web), "damping": relaxation * web.youngs_modulus * web.area}))
    plant = NonlinearPlant(line.replace(roll_equation=roll), material=material, transport=transport)
    rng = np.random.default_rng(7)
    P = plant.kernel_arrays()
    out, tens = np.empty(plant.n_states), np.empty(plant.n_spans)
    for _ in range(20):
        x = plant.x0 * (1 + 1e-3 * rng.standard_normal(plant.n_states))
        x[plant.n_rollers] = 0.999  # one slack span: the law's zero branch
        u = plant.u0 * (1 + rng.standard_normal(plant.n_inputs))
        d = rng.standard_normal(plant.n_rollers)
        ref = plant.rhs(0.0, x, u, d)
        rhs_into(x, plant.kernel_loads(u, d), P, tens, out)
        # each component is a handful of roundings of terms no larger than the largest term
        scale = np.abs(ref).max()
        np.testing.assert_allclose(out, ref, rtol=1e-13, atol=64 * EPS * scale)
        np.testing.assert_array_equal(tens, plant.tensions(x))


@pytest.mark.parametrize("path,name,roll", _controllers_and_roll_equation())
def test_compiled_steps_equal_the_controllers_own(path, name, roll):
    design = load_design(path)
    line = design.line.replace(roll_equation=roll)
    ctrl = design_controller(design.controller(name), line)
    ctrl.reset()
    cs = compiled_step(ctrl)
    step = pi_step if cs.kind is KernelKind.PI else lqr_step
    assert_compiled_steps_match(ctrl, cs, step, line, past=True)  # across (and past) the schedules


def _run_both(line, ctrl, sc, **kw):
    a = simulate(line, ctrl, sc, engine="python", **kw)
    memory_py = compiled_step(ctrl).state
    b = simulate(line, ctrl, sc, engine="compiled", **kw)
    memory_jit = compiled_step(ctrl).state
    return a, b, memory_py, memory_jit


def _assert_same_run(a, b, memory_py, memory_jit):
    assert b.meta["engine"] == "compiled" and a.meta["engine"] == "python"
    assert a.status == b.status
    assert [(e.time, e.kind, e.detail) for e in a.events] == [(e.time, e.kind, e.detail) for e in b.events]
    assert set(a.signals) == set(b.signals)
    np.testing.assert_array_equal(a.time, b.time)
    for name in a.signals:
        scale = np.abs(a[name]).max()
        # the elastodynamic term is a second difference of the stretch rate: rounding amplified by
        # 1/dt; everything else is the same arithmetic up to summation order
        tol = 1e-6 if name.startswith("e_") else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)
    for key in ("controller_steps", "saturated_steps", "rhs_evaluations", "substeps"):
        assert a.counters[key] == b.counters[key], key
    for mp, mj in zip(memory_py, memory_jit):  # the controller is left as its own steps leave it
        if mp.ndim == 1 and mp.size < 64:
            np.testing.assert_allclose(mj, mp, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("path,name", _controllers())
def test_both_engines_give_the_same_run(path, name):
    design = load_design(path)
    line = design.line
    ctrl = design_controller(design.controller(name), line)
    base = builtin_scenario("default", line, 3.0)
    # noise and a load-cell filter on top of the setpoint step and speed ramp
    sc = Scenario("noisy", 3.0, base.tension_changes, (Ramp(1.5, 2.5, 0.2 * line.speed),),
                  noise={"t": 0.01 * (line.spans[sp].tension if (sp := line.zones[0].setpoint_span) is not None
                                      else line.reference_tension), "v": 1e-4},  # a held dancer's zone: none
                  seed=11, load_cell_filter=0.005)
    _assert_same_run(*_run_both(line, ctrl, sc))


def test_both_engines_report_saturation_slack_and_divergence_alike():
    line = build(FILM)
    ctrl = design_controller(LQRSettings(name="lqr"), line)
    _assert_same_run(*_run_both(line, ctrl, Scenario("slacken", 1.5, {"s1": (Step(0.1, -20.0),)})))
    huge = {"unwind": 1e6, "lead": 1e6, "rewind": 1e6}
    bad = design_controller(PISettings(name="pi", torque_limits=huge,
                                       loops={"lead": {"kp_speed": -50.0, "ki_speed": -500.0}}), line)
    a, b, *mem = _run_both(line, bad, Scenario("sign-flip", 3.0))
    assert a.status == "diverged" and len(a.time) < 3001
    _assert_same_run(a, b, *mem)
    weak = design_controller(PISettings(name="pi", torque_limits={"unwind": 1.0, "lead": 0.04, "rewind": 0.5}), line)
    a, b, *mem = _run_both(line, weak, builtin_scenario("speed-ramp", line, 4.0))
    assert any(e.kind == "saturation" for e in a.events)
    _assert_same_run(a, b, *mem)


def test_schedules_and_mass_balance_on_a_large_strain_line():
    line = build(NONWOVEN)
    ctrl = design_controller(PISettings(name="pi", schedule_points=4), line)
    sc = builtin_scenario("run-down", line, 2.0)
    _assert_same_run(*_run_both(line, ctrl, sc, transport="mass-balance", material="hookean"))


def test_engine_choice():
    line = build(FILM)
    mpc = design_controller(MPCSettings(name="mpc", sample_time=0.01, horizon=10), line)
    sc = Scenario("short", 0.1)
    assert simulate(line, mpc, sc).meta["engine"] == "python"
    with pytest.raises(ValueError, match="no compiled step"):
        simulate(line, mpc, sc, engine="compiled")
    with pytest.raises(ValueError):
        simulate(line, mpc, sc, engine="fortran")
    pi = design_controller(PISettings(name="pi"), line)
    assert simulate(line, pi, sc).meta["engine"] == "compiled"


def test_step_sizing_on_long_lines_matches_the_dense_spectrum():
    from tensionctl.studies.bench import generated_line
    from tensionctl.verify.simulate import _stiffest_rate

    for n in (60, 120):  # past the dense/ARPACK switch
        plant = NonlinearPlant(generated_line(n))
        dense = np.abs(np.linalg.eigvals(plant.jacobian(0.0, plant.x0, plant.u0))).max()
        assert _stiffest_rate(plant) == pytest.approx(dense, rel=1e-5)


from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from test_properties import random_lines  # noqa: E402
from tensionctl.design import DesignError  # noqa: E402
from tensionctl.verify.simulate import _stiffest_rate  # noqa: E402


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(random_lines(), st.sampled_from(["kinematic", "mass-balance"]), st.sampled_from(["pi", "lqr"]))
def test_both_engines_agree_on_random_lines(line, transport, method):
    plant = NonlinearPlant(line, transport=transport)
    assume(_stiffest_rate(plant) * 1e-3 / 0.5 <= 40)  # the numpy engine is slow on very stiff lines
    settings_ = (PISettings(name="pi", schedule_points=2) if method == "pi"
                 else LQRSettings(name="lqr", schedule_points=2))
    try:
        ctrl = design_controller(settings_, line)
    except DesignError:
        assume(False)  # a line no loop can be tuned on: nothing to compare
    span = line.spans[line.zones[0].setpoint_span or 0].name if line.zones[0].setpoint_span is not None else None
    changes = {span: (Step(0.01, 0.01 * line.spans[line.span_index(span)].tension),)} if span else {}
    sc = Scenario("random", 0.06, changes, (Ramp(0.02, 0.04, 0.05 * line.speed),),
                  noise={"v": 1e-4 * line.speed}, seed=5, load_cell_filter=0.002)
    a, b, *_ = _run_both(line, ctrl, sc, transport=transport)
    assert a.status == b.status or "diverged" in (a.status, b.status)
    # Clipping is a discontinuity: once an input touches its limit, a rounding difference can
    # decide whether it clips, and the runs may part by more than rounding (seen on a random line
    # in a torque-limited oscillation). Compare everything up to the first clipped sample.
    first = [e.time for e in a.events + b.events if e.kind in ("saturation", "diverged")]
    k = int(round(min(first) / ctrl_dt(a))) if first else len(a.time)
    assume(k >= 10)
    for name in a.signals:
        if name.startswith("e_"):
            continue  # a second difference of the stretch rate: needs samples on both sides
        scale = np.abs(a[name][:k]).max()
        np.testing.assert_allclose(b[name][:k], a[name][:k], rtol=0, atol=1e-9 * scale + 1e-300, err_msg=name)
    before = [(e.time, e.kind, e.detail) for e in a.events if e.time < k * ctrl_dt(a)]
    assert before == [(e.time, e.kind, e.detail) for e in b.events if e.time < k * ctrl_dt(a)]


def ctrl_dt(res) -> float:
    return float(res.meta["sample_time"])


def test_without_numba_auto_falls_back_to_the_python_engine(monkeypatch):
    import tensionctl._jit as jit

    line = build(FILM)
    pi = design_controller(PISettings(name="pi"), line)
    sc = Scenario("short", 0.05)
    monkeypatch.setattr(jit, "available", lambda: False)
    assert simulate(line, pi, sc).meta["engine"] == "python"
    with pytest.raises(ValueError, match="numba is not importable"):
        simulate(line, pi, sc, engine="compiled")


@pytest.mark.parametrize("path,name", _controllers())
def test_kernel_arrays_share_one_layout(path, name):
    # numba compiles one loop per array type: a strided or wrongly typed table means a second
    # ~10 s compile (and slower indexing), so every design must hand over the same kinds
    design = load_design(path)
    cs = compiled_step(design_controller(design.controller(name), design.line))
    plant = NonlinearPlant(design.line)
    for group in (cs.params, cs.state, cs.feedforward, plant.kernel_arrays()):
        for field, a in zip(group._fields, group):  # named tuples: the kernels read them by name
            if isinstance(a, np.ndarray):
                assert a.flags.c_contiguous and a.dtype in (np.float64, np.int64, np.bool_), (field, a.dtype, a.flags)
            else:  # a scalar the kernels type as float64: a Python float, never an int or a numpy scalar
                assert type(a) is float, (field, type(a))


def test_the_kernels_know_every_material_law():
    """NonlinearPlant.kernel_arrays refuses a law the kernels do not know (NotImplementedError,
    never run as another law); every law tensionctl has must be one they know, and each must
    give the numpy plant's right-hand side."""
    from tensionctl.materials import MaterialKind

    line = load_design(Path(__file__).parents[2] / "designs" / "opp-film-4roll.yaml").line
    for kind in MaterialKind:
        plant = NonlinearPlant(line, material=kind)
        P = plant.kernel_arrays()
        out, tens = np.empty(plant.n_states), np.empty(plant.n_spans)
        x = plant.x0 * (1 + 1e-4 * np.arange(plant.n_states))
        rhs_into(x, plant.kernel_loads(plant.u0), P, tens, out)
        ref = plant.rhs(0.0, x, plant.u0)
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max(), err_msg=kind.value)
