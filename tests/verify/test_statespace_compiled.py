"""The compiled state-space step (:mod:`tensionctl._kernels_ss`) against the controller's own
``step``, and whole closed-loop runs of both engines, with the tolerances of
``test_compiled.py``."""

from __future__ import annotations

import numpy as np
import pytest
from test_compiled import _assert_same_run, _run_both

from lines import FILM, NONWOVEN, build
from steps import assert_compiled_steps_match
from tensionctl import NonlinearPlant
from tensionctl.design import (METHODS, LQRSettings, PISettings, StateSpaceController, design_controller,
                               method_entry)
from tensionctl.design._kernel_arrays import KernelKind, compiled_step
from tensionctl.verify import Scenario, builtin_scenario, simulate
from tensionctl.verify.scenarios import Ramp
from tensionctl.verify.simulate import runs_compiled

pytest.importorskip("numba")


def _damped(line):
    web = line.web
    return line.replace(web=type(web)(**{**vars(web), "damping": 0.02 * web.youngs_modulus * web.area}))


def _controllers(kind: str, line):
    if kind == "lqr":
        return StateSpaceController.from_controller(design_controller(LQRSettings(name="lqr"), line))
    # the PI of the elastic web (no PI reaches its crossovers on the damped one), run on ``line``
    elastic = line.replace(web=type(line.web)(**{**vars(line.web), "damping": 0.0}))
    pi = design_controller(PISettings(name="pi", sample_time=None), elastic)
    sys_ = pi.as_statespace(discrete=False)
    holds = [s for s in sys_.state_labels if s.startswith("I_")]
    if kind == "pi-tustin":
        return StateSpaceController.from_system(sys_, line, {"name": "pi-t", "sample_time": 0.001,
                                                             "discretize": "tustin", "windup_states": holds})
    # continuous, no sample time: discretised (ZOH) at the run's time step
    return StateSpaceController.from_system(sys_, line, {"name": "pi-c", "sample_time": None, "windup_states": holds})


def test_every_compiled_method_has_a_kernel_kind():
    for m, entry in METHODS.items():
        if entry.compiled:
            kind = KernelKind(m.value)
            assert callable(kind.step()) and callable(kind.loop())
    assert method_entry(_controllers("lqr", build(FILM))).compiled


@pytest.mark.parametrize("kind", ["lqr", "pi-tustin", "pi-continuous"])
@pytest.mark.parametrize("web", ["elastic", "damped"])
def test_the_compiled_step_equals_the_controllers_own(kind, web):
    line = build(FILM)
    line = _damped(line) if web == "damped" else line
    ctrl = _controllers(kind, line)
    ctrl.reset()
    dt = ctrl.sample_time or 1e-3
    cs = compiled_step(ctrl, dt)
    assert cs.kind is KernelKind.STATESPACE
    assert_compiled_steps_match(ctrl, cs, cs.kind.step(), line)
    np.testing.assert_allclose(cs.state.x, ctrl.x, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(ctrl.x).max()))


@pytest.mark.parametrize("kind", ["lqr", "pi-tustin", "pi-continuous"])
def test_both_engines_give_the_same_run(kind):
    line = build(FILM)
    ctrl = _controllers(kind, line)
    assert runs_compiled(ctrl)
    base = builtin_scenario("default", line, 3.0)
    sc = Scenario("noisy", 3.0, base.tension_changes, (Ramp(1.5, 2.5, 0.2 * line.speed),),
                  noise={"t": 0.01 * line.spans[0].tension, "v": 1e-4}, seed=11, load_cell_filter=0.005)
    a, b, *mem = _run_both(line, ctrl, sc)
    assert a.status == "ok"
    _assert_same_run(a, b, *mem)
    np.testing.assert_allclose(mem[1][0], mem[0][0], rtol=1e-8, atol=1e-12)  # the controller's state


def test_both_engines_agree_on_a_damped_web_and_in_saturation():
    line = _damped(build(FILM))
    ctrl = _controllers("lqr", line)
    _assert_same_run(*_run_both(line, ctrl, builtin_scenario("setpoint-step", line, 1.0)))
    weak = StateSpaceController.from_controller(
        design_controller(LQRSettings(name="lqr", torque_limits={"unwind": 0.91, "lead": 0.035, "rewind": 0.41}),
                          build(FILM)))  # the speed ramp needs up to 0.92, 0.043, 0.43
    a, b, *mem = _run_both(build(FILM), weak, builtin_scenario("speed-ramp", build(FILM), 4.0))
    assert any(e.kind == "saturation" for e in a.events)
    _assert_same_run(a, b, *mem)


def test_a_state_space_lqr_runs_as_the_lqr_on_the_nonlinear_plant():
    # the unscheduled LQR and its linear form: the same run, compiled, to rounding
    line = build(NONWOVEN)
    lqr = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
    ss = StateSpaceController.from_controller(lqr)
    sc = builtin_scenario("default", line, 2.0)
    a, b = simulate(line, lqr, sc), simulate(line, ss, sc)
    assert a.meta["engine"] == b.meta["engine"] == "compiled"
    for name in a.signals:
        scale = np.abs(a[name]).max()
        tol = 1e-6 if name.startswith("e_") else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)


def test_kernel_arrays_share_the_plants_layout():
    line = build(FILM)
    for kind in ("lqr", "pi-continuous"):
        cs = compiled_step(_controllers(kind, line))
        for a in cs.params + cs.state + cs.feedforward + NonlinearPlant(line).kernel_arrays():
            if isinstance(a, np.ndarray):
                assert a.flags.c_contiguous and a.dtype in (np.float64, np.int64, np.bool_), (a.dtype, a.flags)
            else:
                assert type(a) is float, type(a)


def test_a_discrete_system_at_another_sample_time_is_refused_by_both_engines():
    line = build(FILM)
    ctrl = _controllers("lqr", line)
    for engine in ("python", "compiled"):
        with pytest.raises(ValueError, match="cannot step at 0.002 s"):
            simulate(line, ctrl, Scenario("short", 0.05), sample_time=0.002, engine=engine)
