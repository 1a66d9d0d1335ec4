"""The generic linear state-space controller (method ``statespace``) against independent
references: the LQR and PI controllers' own steps (their linear forms rebuilt as state-space
controllers), python-control's own simulation and discretisation of a system, a hand-computed
anti-windup step, python-control's ``interconnect`` of the loop, the loop analysis of the
controller it came from; then malformed settings (every refusal names the field) and the
gain-file round trip."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
import yaml

from lines import FILM, build
from tensionctl import LineFileError, load_design
from tensionctl.analysis.loops import closed_loop_poles, loop_model, loop_report
from tensionctl.design import (METHODS, DesignError, GainFileError, LQRSettings, Method, PISettings,
                               StateSpaceController, StateSpaceSettings, design_controller, load_gains, method_entry,
                               write_gains)
from tensionctl.design.statespace import settings_from_system
from tensionctl.linear import linearize
from tensionctl.linear.model import zoh

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"
TOL = 1e-12  # relative to the largest torque limit, as the compiled steps are held to


def _damped(line):
    web = line.web  # a Kelvin-Voigt web, relaxation time c/(E A) = 20 ms
    return line.replace(web=type(web)(**{**vars(web), "damping": 0.02 * web.youngs_modulus * web.area}))


def _random_run(ctrls, steps=400, seed=3, vary_radii=True, vary_references=True, first_at_op=False):
    """Feed every controller in ``ctrls`` the same random measurements (kicks that saturate
    every 40 steps) and references; yields their outputs per step."""
    c0 = ctrls[0]
    line = c0.line
    y0, r0 = c0.measurements_at_operating_point(), c0.references_at_operating_point()
    lo = np.array([line.rollers[0].core_radius, line.rollers[-1].core_radius])
    hi = np.array([line.rollers[0].full_radius, line.rollers[-1].full_radius])
    rng = np.random.default_rng(seed)
    for c in ctrls:
        c.reset()
    for k in range(steps):
        y = y0 * (1 + 2e-3 * rng.standard_normal(len(y0)))
        y[-2:] = lo + (hi - lo) * rng.random(2) if vary_radii else y0[-2:]
        r = r0 * (1 + 2e-3 * rng.standard_normal(len(r0))) if vary_references else r0.copy()
        if k % 40 == 20:
            y[:-2] *= 3.0
        if k == 0 and first_at_op:
            y = y0.copy()
        outs = []
        for c in ctrls:
            names = dict(zip(c0.measurement_names, y))
            outs.append(c.step({n: names[n] for n in c.measurement_names}, r, dt=c0.sample_time or 1e-3))
        yield outs


@pytest.mark.parametrize("case", ["decentralised", "centralised", "continuous", "damped", "no-feedforward"])
def test_an_lqr_rebuilt_from_its_linear_form_steps_as_the_lqr(case):
    line = _damped(build(FILM)) if case == "damped" else build(FILM)
    settings = dict(name="lqr", schedule_points=1)  # no gain schedule: the radii may roam
    if case == "centralised":
        settings["structure"] = "centralised"
    if case == "continuous":
        settings["sample_time"] = None  # ZOH of its integrators is its forward Euler
    if case == "no-feedforward":
        settings["feedforward"] = False
    lqr = design_controller(LQRSettings(**settings), line)
    ss = StateSpaceController.from_controller(lqr)
    assert ss.measurement_names == lqr.measurement_names and ss.input_names == lqr.input_names
    assert ss.sample_time == lqr.sample_time and ss.continuous == (lqr.sample_time is None)
    saturated = 0
    for u_lqr, u_ss in _random_run([lqr, ss]):
        np.testing.assert_allclose(u_ss, u_lqr, rtol=TOL, atol=TOL * lqr.limits.max())
        assert ss.info.saturated == lqr.info.saturated
        saturated += bool(lqr.info.saturated)
    assert 0 < saturated < 400  # the anti-windup ran, and so did the unsaturated law
    np.testing.assert_allclose(ss.x, lqr._z, rtol=1e-9, atol=1e-15)  # the same integrals
    assert ss.info.steps == lqr.info.steps and ss.info.saturated_steps == lqr.info.saturated_steps


def test_a_pi_rebuilt_from_its_linear_form_steps_as_the_pi_with_its_integrators_held():
    # The PI's feed-forward reads its prefiltered setpoint and its filters start at the first
    # reading: with the references held and the first reading at the operating point the two
    # laws coincide; the filters keep running while the integrators are held (windup_states).
    line = build(FILM)
    pi = design_controller(PISettings(name="pi", schedule_points=1), line)
    sys_ = pi.as_statespace()
    integrators = [s for s in sys_.state_labels if s.startswith("I_")]
    assert 0 < len(integrators) < len(sys_.state_labels)  # filters too
    ss = StateSpaceController.from_system(sys_, line, {"name": "pi-ss", "windup_states": integrators})
    blind = StateSpaceController.from_system(sys_, line, {"name": "pi-all"})  # holds its filters too
    saturated, parted = 0, False
    for u_pi, u_ss, u_blind in _random_run([pi, ss, blind], vary_references=False, first_at_op=True):
        np.testing.assert_allclose(u_ss, u_pi, rtol=TOL, atol=TOL * pi.limits.max())
        assert ss.info.saturated == pi.info.saturated
        saturated += bool(pi.info.saturated)
        parted |= not np.allclose(u_blind, u_pi, rtol=1e-6, atol=1e-6 * pi.limits.max())
    assert 0 < saturated < 400
    assert parted  # holding the filters is a different law: windup_states matters


def test_anti_windup_by_hand():
    """One integrator of the s1 tension error driving the unwind, a tiny torque limit: the
    state is held only in the step whose update pushes the clipped output further."""
    line = build(FILM)
    T, k = 0.001, 0.5
    base = design_controller(LQRSettings(name="lqr"), line)
    refs = list(base.reference_names)
    inputs = ["t_s1"] + refs
    B = [[T] + [0.0] * len(refs)]  # x+ = x + T (t_s1 - t_op)
    C = [[-k], [0.0], [0.0]]  # u_unwind = u_ff - k x
    D = [[0.0] * len(inputs) for _ in range(3)]
    u0 = base.u0
    limit = abs(u0[0]) * 1.01  # u_unwind may only leave its steady input by 1 %
    common = dict(A=[[1.0]], B=B, C=C, D=D, inputs=inputs, outputs=list(base.input_names), dt=T, feedforward=False,
                  torque_limits={"unwind": limit})
    ss = design_controller(StateSpaceSettings(name="aw", **common), line)
    free = design_controller(StateSpaceSettings(name="free", anti_windup="none", **common), line)
    y = dict(zip(ss.measurement_names, ss.measurements_at_operating_point()))
    r = ss.references_at_operating_point()
    t_op = y["t_s1"]
    ss.x[:] = free.x[:] = [0.0]
    # u = u0 - k x: a sign of u0[0] and x that drives u past the limit on the side of u0
    x_far = -np.sign(u0[0]) * 0.05 * abs(u0[0]) / k
    for c in (ss, free):
        c.x[:] = [x_far]
    push = np.sign(u0[0])
    # an error whose integral moves x further in the direction that pushes u past its limit
    e_worse = np.sign(x_far) * 2.0
    for c in (ss, free):
        u = c.step({**y, "t_s1": t_op + e_worse}, r)
        assert u[0] == pytest.approx(push * limit, rel=1e-15) and c.info.saturated == ("u_unwind",)
    assert ss.x[0] == x_far  # held
    assert free.x[0] == pytest.approx(x_far + T * e_worse, rel=1e-14)  # integrated
    # the opposite error pulls the output back: integrated although the output is still clipped
    x_before = ss.x[0]
    u = ss.step({**y, "t_s1": t_op - e_worse}, r)
    assert ss.info.saturated == ("u_unwind",) and u[0] == pytest.approx(push * limit)
    assert ss.x[0] == pytest.approx(x_before - T * e_worse, rel=1e-14)
    # unsaturated: the linear law, by hand
    ss.x[:] = [0.0]
    u = ss.step({**y, "t_s1": t_op + 0.1}, r)
    np.testing.assert_allclose(u, u0, rtol=1e-15)  # x was 0: u = u0
    assert ss.x[0] == pytest.approx(T * 0.1, rel=1e-12)
    u = ss.step({**y, "t_s1": t_op + 0.1}, r)
    assert u[0] == pytest.approx(u0[0] - k * T * 0.1, rel=1e-12)


def test_a_transfer_function_runs_as_python_control_simulates_it():
    """A discrete MIMO transfer function with its signals in a scrambled order, feed-forward off
    and limits out of reach: u - u0 is python-control's own response to the input deviations."""
    line = build(FILM)
    T = 0.002
    # columns: r_v, t_s3, r_t_s1, v_lead, t_s1, r_t_s3 ; rows: u_rewind, u_unwind, u_lead
    inputs = ["r_v", "t_s3", "r_t_s1", "v_lead", "t_s1", "r_t_s3"]
    outputs = ["u_rewind", "u_unwind", "u_lead"]
    rng = np.random.default_rng(5)
    num = [[[float(rng.normal()), float(rng.normal())] if (i + j) % 2 else [float(rng.normal())]
            for j in range(len(inputs))] for i in range(len(outputs))]
    den = [[[1.0, -0.5] if (i + j) % 2 else [1.0] for j in range(len(inputs))] for i in range(len(outputs))]
    tf = control.tf(num, den, T, inputs=inputs, outputs=outputs)
    ss = StateSpaceController.from_system(tf, line, {"name": "tf", "feedforward": False,
                                                     "torque_limits": {"unwind": 1e6, "lead": 1e6, "rewind": 1e6}})
    assert ss.sample_time == T and ss.A.shape[0] > 0
    y_names = ss.measurement_names
    assert y_names == ("t_s3", "v_lead", "t_s1", "R_unwind", "R_rewind")  # the system's order
    y0, r0 = ss.measurements_at_operating_point(), ss.references_at_operating_point()
    n = 60
    Y = y0 * (1 + 1e-2 * rng.standard_normal((n, len(y0))))
    R = r0 * (1 + 1e-2 * rng.standard_normal((n, len(r0))))
    U = np.array([ss.step(Y[k], R[k]) for k in range(n)])
    assert ss.info.saturated_steps == 0
    # python-control's response, on its own signal order
    dev = {**{nm: Y[:, i] - y0[i] for i, nm in enumerate(y_names[:-2])},
           **{nm: R[:, i] - r0[i] for i, nm in enumerate(ss.reference_names)}}
    resp = control.forced_response(control.ss(tf), T=np.arange(n) * T, U=np.array([dev[nm] for nm in inputs]))
    want = {nm: resp.outputs[i] for i, nm in enumerate(outputs)}
    for a, nm in enumerate(ss.input_names):
        np.testing.assert_allclose(U[:, a] - ss.u0[a], want[nm], rtol=1e-9, atol=1e-12 * np.abs(want[nm]).max())


@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_a_continuous_system_is_discretised_as_python_control_does(method):
    line = build(FILM)
    pi = design_controller(PISettings(name="pi", sample_time=None, schedule_points=1), line)
    sys_c = pi.as_statespace(discrete=False)
    T = 0.001
    ss = StateSpaceController.from_system(sys_c, line, {"name": "pi-c", "sample_time": T, "discretize": method})
    ref = control.sample_system(sys_c, T, method=method)
    got = ss.as_statespace()
    assert got.dt == T and list(got.input_labels) == list(sys_c.input_labels)
    for a, b in ((got.A, ref.A), (got.B, ref.B), (got.C, ref.C), (got.D, ref.D)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(b).max()))
    np.testing.assert_array_equal(ss.as_statespace(discrete=False).A, sys_c.A)
    # a continuous controller (no sample time) discretises at each step's dt
    cont = StateSpaceController.from_system(sys_c, line, {"name": "pi-c2", "sample_time": None, "discretize": method})
    assert cont.sample_time is None
    for u_a, u_b in _random_run([ss, cont], steps=100):
        np.testing.assert_array_equal(u_a, u_b)
    assert not cont.as_statespace().isdtime(strict=True)
    with pytest.raises(ValueError, match="is continuous; give discrete=False"):
        cont.as_statespace(discrete=True)


def _interconnected_poles(ctrl, line):
    """Closed-loop poles of the sampled loop built by python-control's ``interconnect`` from the
    controller's ``as_statespace()`` and the line's exact linear model (ZOH), by signal name."""
    model = linearize(line, "exact")
    A = model.A.toarray()
    B = model.B_u.toarray() / model.M[:, None]
    K = ctrl.as_statespace()
    meas = [n for n in K.input_labels if not n.startswith("r_")]
    Ad, Bd = zoh(A, B, ctrl.sample_time)
    plant = control.ss(Ad, Bd, model.measurement_matrix(meas), np.zeros((len(meas), B.shape[1])), ctrl.sample_time,
                       inputs=list(model.inputs), outputs=meas, name="plant")
    refs = list(ctrl.reference_names)
    loop = control.interconnect([plant, K], inplist=refs, outlist=meas, inputs=refs, outputs=meas)
    return np.linalg.eigvals(loop.A)


def test_the_loop_is_stable_and_its_margins_are_the_lqrs():
    line = build(FILM)
    lqr = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
    ss = StateSpaceController.from_controller(lqr)
    poles = _interconnected_poles(ss, line)
    assert np.abs(poles).max() < 1.0
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(closed_loop_poles(loop_model(ss))),
                               rtol=1e-8, atol=1e-10)
    a, b = loop_report(ss), loop_report(lqr)
    assert a.stable and b.stable
    for ma, mb in zip(a.actuators, b.actuators):
        assert ma.input == mb.input
        for key in ("gain_margin_db", "phase_margin_deg"):
            assert getattr(ma.margins, key) == pytest.approx(getattr(mb.margins, key), rel=1e-6), key
    assert a.disk_margin == pytest.approx(b.disk_margin, rel=1e-6)


def test_a_tustin_pi_keeps_the_continuous_pis_margins_less_a_half_sample():
    """A controller no method designs: the continuous PI's linear form discretised by Tustin at
    1 kHz.  Its loop (interconnect) is stable, and each loop's phase margin is the continuous
    PI's less at most the phase of half a sample (ZOH) at its crossover, plus 1 degree."""
    line = build(FILM)
    pi = design_controller(PISettings(name="pi", sample_time=None, schedule_points=1), line)
    T = 0.001
    ss = StateSpaceController.from_system(pi.as_statespace(discrete=False), line,
                                          {"name": "pi-tustin", "sample_time": T, "discretize": "tustin"})
    assert np.abs(_interconnected_poles(ss, line)).max() < 1.0
    sampled, cont = loop_report(ss), loop_report(pi)
    assert sampled.stable and cont.stable
    for ms, mc in zip(sampled.actuators, cont.actuators):
        lag = np.degrees(mc.margins.pm_frequency * T / 2)  # ZOH: half a sample at the crossover
        assert ms.margins.phase_margin_deg == pytest.approx(mc.margins.phase_margin_deg, abs=lag + 1.0), ms.input


# ------------------------------------------------------------------ settings and design files
def _entry_from(ctrl, **changes):
    """A design-file entry holding ``ctrl``'s linear form (plain YAML types)."""
    s = settings_from_system(ctrl.as_statespace(), {"name": "ss"})
    entry = {"name": "ss", "method": "statespace", **s.model_dump(mode="json", include={"A", "B", "C", "D", "inputs",
                                                                                       "outputs", "states", "dt"})}
    entry.update(changes)
    return {k: v for k, v in entry.items() if v is not _DROP}


_DROP = object()


def _write(tmp_path, entry):
    data = yaml.safe_load(DESIGN.read_text(encoding="utf-8"))
    data["controllers"] = [{"name": "lqr", "method": "lqr", "schedule_points": 1}, entry]
    path = tmp_path / "design.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def film_lqr():
    design = load_design(DESIGN)
    return design_controller(LQRSettings(name="lqr", schedule_points=1), design.line)


def test_a_design_file_entry_builds_the_controller(tmp_path, film_lqr):
    path = _write(tmp_path, _entry_from(film_lqr))
    design = load_design(path)
    s = design.controller("ss")
    assert isinstance(s, StateSpaceSettings) and s.sample_time == film_lqr.sample_time  # defaults to dt
    ss = design_controller(s, design.line)
    assert method_entry(ss) is METHODS[Method.STATESPACE] is method_entry(s)
    for u_lqr, u_ss in _random_run([film_lqr, ss], steps=100):
        np.testing.assert_allclose(u_ss, u_lqr, rtol=TOL, atol=TOL * film_lqr.limits.max())


def _bad(n_inputs):
    return [[0.0] * n_inputs]


BAD = [
    # (case, changes(entry) -> entry, field path, words)
    ("A_not_square", lambda e: {**e, "A": [row[:-1] for row in e["A"]]}, "A[0]", "expected 3 values (A is 3 × 3"),
    ("B_short_row", lambda e: {**e, "B": [e["B"][0][:-1]] + e["B"][1:]}, "B[0]", "expected 10 values (B is 3 × 10"),
    ("C_missing_row", lambda e: {**e, "C": e["C"][:-1]}, "C", "expected 3 × 3 (one row per output"),
    ("D_extra_row", lambda e: {**e, "D": e["D"] + e["D"][:1]}, "D", "got 4 rows"),
    ("nan_entry", lambda e: {**e, "B": [[float("nan")] + e["B"][0][1:]] + e["B"][1:]}, "B[0][0]", "must be finite"),
    ("inf_entry", lambda e: {**e, "D": [[float("inf")] + e["D"][0][1:]] + e["D"][1:]}, "D[0][0]", "must be finite"),
    ("huge_entry", lambda e: {**e, "A": [[1e300] + e["A"][0][1:]] + e["A"][1:]}, "A[0][0]", "must be at most 1e+15"),
    ("text_entry", lambda e: {**e, "C": [["one"] + e["C"][0][1:]] + e["C"][1:]}, "C[0][0]", "must be a number"),
    ("unknown_input", lambda e: {**e, "inputs": ["t_s9"] + e["inputs"][1:]}, "inputs[0]", "no signal 't_s9' on this line"),
    ("radius_input", lambda e: {**e, "inputs": ["R_unwind"] + e["inputs"][1:]}, "inputs[0]",
     "the roll radii feed the feed-forward only"),
    ("missing_reference", lambda e: {**e, "inputs": e["inputs"][:-1] + ["t_s3"]}, "inputs[9]",
     "'t_s3' is given twice"),
    ("reference_replaced", lambda e: {**e, "inputs": e["inputs"][:-1] + ["v_idler1"]}, "inputs[9]", "given twice"),
    ("unknown_output", lambda e: {**e, "outputs": ["u_idler1"] + e["outputs"][1:]}, "outputs[0]",
     "'u_idler1' is not the input of a driven roller"),
    ("states_count", lambda e: {**e, "states": e["states"][:-1]}, "states", "expected 3 names"),
    ("dt_not_sample_time", lambda e: {**e, "sample_time": 0.002}, "dt", "but sample_time is 0.002 s"),
    ("dt_missing", lambda e: {k: v for k, v in e.items() if k != "dt"}, "dt", "required key is missing"),
    ("discretize_discrete", lambda e: {**e, "discretize": "zoh"}, "discretize", "only for a continuous system"),
    ("discretize_unknown", lambda e: {**e, "dt": None, "discretize": "euler"}, "discretize", "'zoh' or 'tustin'"),
    ("windup_unknown_state", lambda e: {**e, "windup_states": ["Z_nope"]}, "windup_states[0]", "no state 'Z_nope'"),
    ("windup_without_anti_windup", lambda e: {**e, "anti_windup": "none", "windup_states": []}, "windup_states",
     "only with anti_windup: conditional"),
    ("unknown_key", lambda e: {**e, "Q": [[1.0]]}, "Q", "unknown key 'Q'"),
    ("tune", lambda e: {**e, "tune": True}, "tune", "has nothing to tune"),
]


@pytest.mark.parametrize("case,change,field,words", BAD, ids=[c[0] for c in BAD])
def test_bad_entries_are_refused_naming_the_field(tmp_path, film_lqr, case, change, field, words):
    path = _write(tmp_path, change(_entry_from(film_lqr)))
    with pytest.raises(LineFileError) as info:
        load_design(path)
    exc = info.value
    assert exc.file == str(path) and exc.path == f"controllers[1].{field}", str(exc)
    assert words in str(exc), str(exc)
    assert exc.__cause__ is None and "\n" not in str(exc) and "Input should" not in str(exc)


def test_missing_references_and_outputs_are_named(tmp_path, film_lqr):
    e = _entry_from(film_lqr)
    keep = [j for j, n in enumerate(e["inputs"]) if n != "r_t_s3"]
    dropped = {**e, "inputs": [e["inputs"][j] for j in keep], "B": [[row[j] for j in keep] for row in e["B"]],
               "D": [[row[j] for j in keep] for row in e["D"]]}
    with pytest.raises(LineFileError, match=r"controllers\[1\]\.inputs: missing reference\(s\) r_t_s3"):
        load_design(_write(tmp_path, dropped))
    fewer = {**e, "outputs": e["outputs"][:-1], "C": e["C"][:-1], "D": e["D"][:-1]}
    with pytest.raises(LineFileError, match=r"controllers\[1\]\.outputs: missing u_rewind"):
        load_design(_write(tmp_path, fewer))


def test_the_cli_exits_2_on_a_bad_entry(tmp_path, film_lqr):
    e = _entry_from(film_lqr)
    path = _write(tmp_path, {**e, "inputs": ["t_s9"] + e["inputs"][1:]})
    exe = Path(sys.executable).with_name("tensionctl")  # the console script of this environment
    out = subprocess.run([str(exe), "design", str(path), "-o", str(tmp_path / "g.yaml")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    assert "controllers[1].inputs[0]" in out.stderr and "Traceback" not in out.stderr


def test_from_system_refuses_names_that_do_not_fit(film_lqr):
    line = film_lqr.line
    K = film_lqr.as_statespace()
    bad = control.ss(K.A, K.B, K.C, K.D, K.dt)  # python-control's default names u[0], y[0], ...
    with pytest.raises(DesignError, match=r"no signal 'u\[0\]' on this line") as info:
        StateSpaceController.from_system(bad, line)
    assert info.value.field == "inputs[0]"
    extra = control.ss(K.A, K.B, np.vstack([K.C, K.C[:1]]), np.vstack([K.D, K.D[:1]]), K.dt,
                       inputs=K.input_labels, outputs=list(K.output_labels) + ["u_idler1"])
    with pytest.raises(DesignError, match="'u_idler1' is not the input of a driven roller") as info:
        StateSpaceController.from_system(extra, line)
    assert info.value.field == "outputs[3]"
    with pytest.raises(DesignError, match="without a sample time") as info:
        StateSpaceController.from_system(control.ss(K.A, K.B, K.C, K.D, True, inputs=K.input_labels,
                                                    outputs=K.output_labels), line)
    assert info.value.field == "dt"
    with pytest.raises(DesignError, match="expected a python-control StateSpace"):
        StateSpaceController.from_system(np.eye(2), line)
    with pytest.raises(DesignError, match="must be at most 1e\\+15") as info:
        StateSpaceController.from_system(control.ss(K.A * 1e300, K.B, K.C, K.D, K.dt, inputs=K.input_labels,
                                                    outputs=K.output_labels), line)
    assert info.value.field == "A[0][0]"


def test_a_discrete_system_steps_at_its_own_sample_time_only(film_lqr):
    ss = StateSpaceController.from_controller(film_lqr)
    y, r = ss.measurements_at_operating_point(), ss.references_at_operating_point()
    with pytest.raises(ValueError, match="cannot step at 0.002 s"):
        ss.step(y, r, dt=0.002)
    with pytest.raises(ValueError, match="no continuous form"):
        ss.as_statespace(discrete=False)


# ------------------------------------------------------------------ gain files
@pytest.mark.parametrize("kind", ["discrete", "continuous-zoh", "tustin", "static"])
def test_gain_file_round_trip(tmp_path, kind):
    line = build(FILM)
    if kind == "discrete":
        ss = StateSpaceController.from_controller(design_controller(LQRSettings(name="lqr"), line))
    elif kind == "static":
        lqr = design_controller(LQRSettings(name="lqr"), line)
        K = lqr.as_statespace()
        ss = StateSpaceController.from_system(control.ss([], [], [], K.D, K.dt, inputs=K.input_labels,
                                                         outputs=K.output_labels), line, {"name": "static"})
        assert ss.A.shape == (0, 0)
    else:
        pi = design_controller(PISettings(name="pi", sample_time=None), line)
        ss = StateSpaceController.from_system(pi.as_statespace(discrete=False), line,
                                              {"name": "pi-c", "sample_time": None if kind == "continuous-zoh"
                                               else 0.001, "discretize": "zoh" if kind == "continuous-zoh"
                                               else "tustin", "torque_limits": {"lead": 0.5}})
    path = write_gains([ss], line, tmp_path / "gains.yaml")
    back = load_gains(path, line)
    assert isinstance(back, StateSpaceController) and back.settings == ss.settings
    for u_a, u_b in _random_run([ss, back], steps=200):
        np.testing.assert_array_equal(u_a, u_b)
    # the section follows from the settings: an edit to it is refused, naming the entry
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    doc["controllers"][0]["statespace"]["D"][0][0] += 1.0
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    with pytest.raises(GainFileError, match=r"controllers\[0\]\.statespace\.D\[0\]\[0\]: .*rebuilt from "
                                            r"controllers\[0\]\.settings"):
        load_gains(path, line)


def test_a_gain_file_settings_edit_is_checked_like_a_design_file(tmp_path):
    line = build(FILM)
    ss = StateSpaceController.from_controller(design_controller(LQRSettings(name="lqr"), line))
    path = write_gains([ss], line, tmp_path / "gains.yaml")
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    doc["controllers"][0]["settings"]["inputs"][0] = "t_nowhere"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    with pytest.raises(GainFileError, match=r"controllers\[0\]\.settings\.inputs\[0\]: no signal 't_nowhere'"):
        load_gains(path, line)


def test_built_from_another_controllers_gain_file(tmp_path):
    line = build(FILM)
    lqr = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
    path = write_gains([lqr], line, tmp_path / "lqr.yaml")
    ss = StateSpaceController.from_controller(load_gains(path, line), name="from-file")
    for u_lqr, u_ss in _random_run([lqr, ss], steps=100):
        np.testing.assert_allclose(u_ss, u_lqr, rtol=TOL, atol=TOL * lqr.limits.max())


def test_the_readmes_example_loads_and_holds_the_loop():
    """The YAML entry of the README's state-space subsection, on the line it names: it loads,
    its loop is stable at the file's radii with the margins the README quotes, and it tracks
    a setpoint step on the nonlinear plant without offset."""
    from tensionctl.verify import builtin_scenario, simulate

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = text[text.index("### State-space controllers"):]
    block = section[section.index("```yaml\n") + 8:]
    entry = yaml.safe_load(block[: block.index("```")])
    from tensionctl.design import design_from_mapping
    from tensionctl.linefile import read_yaml

    data = read_yaml(str(DESIGN))  # the loader's YAML (2.0e9 is a number)
    data["controllers"] = entry

    design = design_from_mapping(data)
    ctrl = design_controller(design.controllers[0], design.line)
    assert isinstance(ctrl, StateSpaceController) and ctrl.continuous and ctrl.sample_time == 0.001
    rep = loop_report(ctrl)
    assert rep.stable
    gm = [a.margins.gain_margin_db for a in rep.actuators]
    pm = [a.margins.phase_margin_deg for a in rep.actuators]
    assert min(gm) == pytest.approx(35, abs=0.5) and 86.5 <= min(pm) and max(pm) <= 103.5
    assert rep.disk_margin == pytest.approx(0.97, abs=0.005)
    res = simulate(design.line, ctrl, builtin_scenario("setpoint-step", design.line, 3.0))
    assert res.status == "ok"
    for zone in ("s1", "s3"):
        final = res[f"t_{zone}"][-100:].mean()
        assert final == pytest.approx(res[f"r_t_{zone}"][-1], rel=1e-3)


def test_the_tuner_refuses_a_statespace_entry_by_name(tmp_path, film_lqr):
    """The tuner has knobs for pi, lqr and mpc only: a statespace entry is an input error (exit 2)
    naming the method, never tuned as if it were another method."""
    from click.testing import CliRunner

    from tensionctl.cli import cli
    from tensionctl.studies.tune import tune_design_controller

    path = _write(tmp_path, _entry_from(film_lqr))
    with pytest.raises(DesignError, match="no knobs for the statespace method"):
        tune_design_controller(load_design(path), "ss", max_evaluations=2)
    res = CliRunner().invoke(cli, ["tune", str(path), "--controller", "ss", "--max-evaluations", "2"])
    assert res.exit_code == 2, res.output
    assert "statespace" in res.output and "Traceback" not in res.output
