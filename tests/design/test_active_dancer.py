"""The active dancer (issue 15): the PI's force loop on an actuated carriage
(:mod:`tensionctl.design.pi.active`), and the LQR and MPC that take the force input in their
model.  Independent checks: the closed carriage mode against the closed form of a mass on its
spring and the spans' stiffness with the law's extra pull, the closed-loop linear response to an
entry disturbance with and without the loop, a nonlinear run against that linear prediction,
both engines, the linear form against the step, and the gain files."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import tensionctl as tc
from tensionctl.design.pi.settings import ActiveDancer
from tensionctl.design.base import DesignError
from tensionctl.design.gains import GainFileError
from tensionctl.linear.model import zoh
from tensionctl.linefile import line_from_mapping, read_yaml
from tensionctl.verify.scenarios import Scenario, Step
from tensionctl.verify.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]
SPRING = ROOT / "designs" / "opp-film-spring-dancer.yaml"
FIXED = ROOT / "designs" / "opp-film-4roll.yaml"  # the same line with its idler fixed
ETA, LIMIT = 10.0, 20.0


def _active_line(path: Path = SPRING) -> tc.Line:
    data = copy.deepcopy(read_yaml(path)["line"])
    data["carriages"][0].update(force_gain=ETA, force_limit=LIMIT)
    return line_from_mapping({"line": data})


@pytest.fixture(scope="module")
def line() -> tc.Line:
    return _active_line()


@pytest.fixture(scope="module")
def pis(line):
    s = tc.load_design(SPRING).controller("pi")
    return {"active": tc.design_controller(s, line),
            "passive": tc.design_controller(s.model_copy(update={"active_dancer": None}), line)}


@dataclasses.dataclass
class Sine:
    """A torque disturbance ``a sin(w t)`` from t = 0 (the scenarios' profile interface)."""

    a: float
    w: float

    def __call__(self, t: float) -> float:
        return self.a * float(np.sin(self.w * t))

    def on(self, t: np.ndarray) -> np.ndarray:
        return self.a * np.sin(self.w * t)


def _closed_response(line: tc.Line, ctrl, w: np.ndarray, out: str = "t_s1", dist: str = "d_unwind") -> np.ndarray:
    """``out / dist`` (N per N m) of the sampled closed loop at ``w`` (rad/s), built here from the
    exact linear model (zero-order hold) and the controller's linear form."""
    model = tc.linearize(line)
    K = ctrl.as_statespace()
    T = K.dt
    Minv = 1.0 / model.M
    Bu, Bd = model.B_u.toarray() * Minv[:, None], model.B_d.toarray() * Minv[:, None]
    Ad, BB = zoh(model.A.toarray(), np.hstack([Bu, Bd[:, [model.disturbances.index(dist)]]]), T)
    meas = tuple(n for n in K.input_labels if not tc.signals.signal(n).kind.is_reference)
    Cm = model.measurement_matrix(meas)
    B = BB[:, [model.inputs.index(u) for u in K.output_labels]]
    Ak, Bk, Ck, Dk = (np.asarray(M, float) for M in (K.A, K.B, K.C, K.D))
    Bk, Dk = Bk[:, :len(meas)], Dk[:, :len(meas)]
    Acl = np.block([[Ad + B @ Dk @ Cm, B @ Ck], [Bk @ Cm, Ak]])
    assert np.abs(np.linalg.eigvals(Acl)).max() < 1.0
    nk = Ak.shape[0]
    b = np.concatenate([BB[:, -1], np.zeros(nk)])
    c = np.concatenate([model.measurement_matrix((out,))[0], np.zeros(nk)])
    eye = np.eye(Acl.shape[0])
    return np.array([c @ np.linalg.solve(np.exp(1j * wk * T) * eye - Acl, b) for wk in w])


# ------------------------------------------------------------------------------ the law
def test_the_active_loop_sits_on_the_actuated_carriage_with_the_designed_gains(line, pis):
    ctrl = pis["active"]
    loops = [z.active for z in ctrl.zones if z.active is not None]
    assert len(loops) == 1 and ctrl.zones[0].active is loops[0]
    a = loops[0]
    assert (a.carriage, a.load_cell, a.input, a.force_gain) == ("dancer", "s1", "u_dancer", ETA)
    c = line.carriages[0]
    spec = ActiveDancer()
    assert a.active_frequency == pytest.approx(spec.frequency_ratio * a.passive_frequency, rel=1e-12)
    # the passive frequency is the carriage's closed form (tensionctl params gives it too)
    assert a.passive_frequency == pytest.approx(tc.scaled_parameters(line).carriages["dancer"].omega_n, rel=1e-9)
    assert a.speed_gain == pytest.approx(2 * spec.damping_ratio * c.mass * a.active_frequency - c.damping, rel=1e-12)
    assert ctrl.measurement_names[-3] == "xdot_dancer"
    assert pis["passive"].zones[0].active is None


def test_the_closed_carriage_mode_is_the_closed_form_with_the_laws_extra_pull(line, pis):
    """Rollers held, kinematic spans: the law ``η u = -K_t δt_1 - c_a ẋ`` adds ``K_t g k_1`` to the
    carriage's stiffness (``k_1 = λ_1 t'(λ_1) g / L_1``, span 1's tension per unit travel) and
    ``c_a`` to its damping: ``m s² + (c + c_a) s + k + k_s + K_t g k_1 = 0``."""
    a = pis["active"].zones[0].active
    kin = line.replace(transport="kinematic")
    p = tc.NonlinearPlant(kin)
    keep = [k for k, n in enumerate(p.state_names) if n.startswith(("lambda_", "x_", "xdot_"))]
    A = p.jacobian(0.0, p.x0, p.u0)[np.ix_(keep, keep)]
    b = p.input_jacobian(0.0, p.x0, p.u0)[keep, p.input_names.index("u_dancer")]
    dt1 = p.tension_jacobian(p.x0)[0, keep]  # δt_s1 in the kept states
    e_v = np.zeros(len(keep))
    e_v[keep.index(p.state_index("xdot_dancer"))] = 1.0
    Acl = A - np.outer(b, (a.tension_gain * dt1 + a.speed_gain * e_v) / a.force_gain)
    c = kin.carriages[0]
    GA = kin.web.youngs_modulus / 3.0 * kin.web.width * kin.web.thickness
    x0 = p.x0[p.state_index("x_dancer")]
    k_j = []
    for n in c.spans:
        lam = p.x0[p.state_index(f"lambda_{n}")]
        k_j.append(c.geometry * lam * GA * (1 + 2 / lam**3) / (kin.spans[kin.span_index(n)].length + c.geometry * x0))
    stiffness = c.stiffness + c.geometry * sum(k_j) + a.tension_gain * c.geometry * k_j[0]
    roots = np.roots([c.mass, c.damping + a.speed_gain, stiffness])
    ev = np.linalg.eigvals(Acl)
    top = np.sort_complex(ev[np.argsort(-np.abs(ev))][:2])
    np.testing.assert_allclose(top, np.sort_complex(roots), rtol=1e-9)
    # the design's assumption Σ δt_j ≈ n δt_1 (the spans differ in length) puts it near ω_a
    assert abs(roots[0]) == pytest.approx(a.active_frequency, rel=0.25)


# -------------------------------------------------------------- disturbance attenuation
def test_above_the_passive_dancers_frequency_the_active_loop_cuts_the_tension_response(line, pis):
    """The closed-loop linear response of t_s1 to an unwind torque disturbance (the zone's entry):
    above the passive carriage's natural frequency the passive dancer does no better than a
    fixed idler (its peak is not lower), and the active loop lowers that peak at least 5x."""
    w_n = pis["active"].zones[0].active.passive_frequency
    w = np.geomspace(w_n, 0.2 * np.pi / 1e-3, 300)
    act = np.abs(_closed_response(line, pis["active"], w))
    pas = np.abs(_closed_response(line, pis["passive"], w))
    fixed_line = tc.load_design(FIXED).line
    fixed = np.abs(_closed_response(fixed_line, tc.design_controller(tc.load_design(SPRING).controller("pi"),
                                                                       fixed_line), w))
    assert pas.max() >= fixed.max()
    assert act.max() <= 0.2 * pas.max(), (act.max(), pas.max(), w[pas.argmax()])


@pytest.fixture(scope="module")
def sine_runs(line, pis):
    """Both controllers on the nonlinear plant under a small sinusoidal unwind torque at the
    passive loop's worst frequency above ω_n (compiled engine), and the linear prediction."""
    w_n = pis["active"].zones[0].active.passive_frequency
    grid = np.geomspace(w_n, 0.2 * np.pi / 1e-3, 300)
    wd = float(grid[np.argmax(np.abs(_closed_response(line, pis["passive"], grid)))])
    amp = 1e-3
    sc = Scenario("sine", 3.0, torque_disturbances={"unwind": (Sine(amp, wd),)})  # the passive peak rings ~2 s
    runs = {k: simulate(line, c, sc, engine="compiled") for k, c in pis.items()}
    linear = {k: amp * abs(_closed_response(line, c, np.array([wd]))[0]) for k, c in pis.items()}
    return wd, runs, linear


def _amplitude(run, name: str, w: float, after: float) -> float:
    t = np.asarray(run.time)
    y = np.asarray(run.signals[name])
    keep = t >= after
    X = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())])
    coef = np.linalg.lstsq(X, y[keep], rcond=None)[0]
    return float(np.hypot(coef[0], coef[1]))


def test_on_the_nonlinear_plant_the_tension_ripple_is_the_linear_prediction_and_the_active_loop_cuts_it(sine_runs):
    wd, runs, linear = sine_runs
    amp = {k: _amplitude(r, "t_s1", wd, 2.0) for k, r in runs.items()}
    for k in runs:
        assert runs[k].status == "ok"
        assert amp[k] == pytest.approx(linear[k], rel=0.03), (k, amp[k], linear[k])
    assert amp["active"] <= 0.2 * amp["passive"], amp


def test_the_reported_load_is_the_preload_plus_the_actuator_force(line, sine_runs):
    _, runs, _ = sine_runs
    r = runs["active"]
    F = np.asarray(r.signals["F_dancer"])
    u = np.asarray(r.signals["u_dancer"])
    np.testing.assert_allclose(F, line.carriages[0].preload + ETA * u, rtol=1e-15)
    assert np.abs(u).max() > 0.0
    np.testing.assert_array_equal(np.asarray(runs["passive"].signals["u_dancer"]), 0.0)


# ----------------------------------------------------------------- engines and forms
def test_both_engines_run_the_active_dancer_alike(line, pis):
    sc = Scenario("step", 0.4, tension_changes={"s1": (Step(0.05, 1.0),)},
                  torque_disturbances={"unwind": (Step(0.2, 0.05),)})
    a = simulate(line, pis["active"], sc, engine="compiled")
    b = simulate(line, pis["active"], sc, engine="python")
    for name in ("t_s1", "t_s2", "x_dancer", "xdot_dancer", "u_dancer", "u_unwind", "F_dancer"):
        ya, yb = np.asarray(a.signals[name]), np.asarray(b.signals[name])
        assert np.abs(ya - yb).max() <= 1e-9 * (np.abs(yb).max() + 1e-12), name
    assert np.abs(np.asarray(b.signals["u_dancer"])).max() > 1e-3


def test_the_sampled_step_equals_the_linear_form(line):
    s = tc.load_design(SPRING).controller("pi").model_copy(update={"feedforward": False, "schedule_points": 1})
    ctrl = tc.design_controller(s, line)
    ctrl.limits = ctrl.limits * 1e6
    rng = np.random.default_rng(0)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    K = ctrl.as_statespace()
    x = np.zeros(K.nstates)
    n = len(ctrl.measurement_names) - 2
    scale = np.where(np.abs(y0[:n]) > 0, np.abs(y0[:n]), 1e-2)  # the carriage speed is 0 at rest
    ctrl.step(y0, r0)
    for _ in range(200):
        dy = 1e-3 * rng.standard_normal(n) * scale
        dr = 1e-3 * rng.standard_normal(len(r0)) * np.abs(r0)
        u = ctrl.step(np.concatenate([y0[:n] + dy, y0[-2:]]), r0 + dr)
        w = np.concatenate([dy, dr])
        np.testing.assert_allclose(u - ctrl.u0, K.C @ x + K.D @ w, rtol=1e-9, atol=1e-12)
        x = K.A @ x + K.B @ w
    assert list(K.output_labels) == list(line.input_names)


# ----------------------------------------------------------------------- LQR, MPC, files
@pytest.mark.parametrize("name", ["lqr", "mpc"])
def test_the_lqr_and_the_mpc_take_the_force_input_in_the_zones_block(line, name):
    from tensionctl.design.settings import MPCSettings

    settings = MPCSettings(name="mpc", sample_time=0.002) if name == "mpc" else \
        tc.load_design(SPRING).controller("lqr")
    ctrl = tc.design_controller(settings, line)
    assert ctrl.input_names[-1] == "u_dancer" and ctrl.limits[-1] == LIMIT / ETA
    if name == "lqr":
        blk = next(b for b in ctrl.blocks if b.name == "unwind")
        assert blk.inputs == ("u_unwind", "u_dancer") and np.abs(blk.K[:, 1]).max() > 0
    sc = Scenario("step", 0.5, tension_changes={"s1": (Step(0.1, 1.0),)})
    run = simulate(line, ctrl, sc, engine="python")
    assert run.status == "ok"
    u = np.asarray(run.signals["u_dancer"])
    assert 0 < np.abs(u).max() <= LIMIT / ETA
    assert abs(np.asarray(run.signals["t_s1"])[-1] - 15.0) < 0.2


def test_every_gain_file_records_the_force_input_and_the_pi_active_loop_round_trips(tmp_path, line, pis):
    from tensionctl.design.gains import load_gains, write_gains

    from tensionctl.design.settings import MPCSettings
    from tensionctl.design.statespace import StateSpaceController

    lqr = tc.design_controller(tc.load_design(SPRING).controller("lqr"), line)
    mpc = tc.design_controller(MPCSettings(name="mpc", sample_time=0.002), line)
    ss = StateSpaceController.from_controller(pis["active"], name="ss")
    f = write_gains([pis["active"], lqr, mpc, ss], line, tmp_path / "g.yaml")
    doc = read_yaml(f)
    for entry in doc["controllers"]:  # every method records the force input and its limit
        assert entry["torque_limits"]["u_dancer"] == LIMIT / ETA
    assert doc["controllers"][2]["mpc"]["constraints"]["torque_limit"]["u_dancer"] == LIMIT / ETA
    assert doc["controllers"][3]["statespace"]["outputs"][-1] == "u_dancer"
    for name in ("mpc", "ss"):
        assert load_gains(f, line, name).input_names == line.input_names
    loop = doc["controllers"][0]["pi"]["loops"][0]["active_dancer"]
    assert loop["input"] == "u_dancer" and loop["measured"] == ["t_s1", "xdot_dancer"]
    assert doc["controllers"][1]["lqr"]["blocks"][0]["inputs"] == ["u_unwind", "u_dancer"]
    back = load_gains(f, line, "pi")
    a, b = pis["active"].zones[0].active, back.zones[0].active
    assert (b.tension_gain, b.speed_gain, b.force_gain) == (a.tension_gain, a.speed_gain, a.force_gain)
    y0, r0 = pis["active"].measurements_at_operating_point(), pis["active"].references_at_operating_point()
    y = y0.copy()
    y[0] += 0.3
    y[-3] = 0.01
    pis["active"].reset()
    np.testing.assert_array_equal(back.step(y, r0), pis["active"].step(y, r0))
    np.testing.assert_array_equal(load_gains(f, line, "lqr").blocks[0].K, lqr.blocks[0].K)
    # a file without the loop where the design has one names the block
    del doc["controllers"][0]["pi"]["loops"][0]["active_dancer"]
    import yaml

    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(GainFileError, match=r"controllers\[0\]\.pi\.loops\[0\]\.active_dancer"):
        load_gains(bad, line, "pi")


def test_a_too_fast_active_mode_is_refused_naming_the_setting(line):
    s = tc.load_design(SPRING).controller("pi").model_copy(
        update={"active_dancer": ActiveDancer(frequency_ratio=20.0), "sample_time": 0.002})
    with pytest.raises(DesignError) as err:
        tc.design_controller(s, line)
    assert err.value.field == "active_dancer.frequency_ratio" and "Nyquist" in str(err.value)


# ------------------------------------------------------------ lines nobody tuned by hand
@pytest.mark.parametrize("case", [(7, 1), (6, 3)], ids=["7span-seed1", "6span-seed3"])
def test_the_defaults_hold_on_generated_spring_dancer_lines_with_an_actuator(case):
    """The benchmark's generated film lines with a spring-loaded dancer (tests/test_carriage_generated.py),
    its carriage actuated: the default PI (active loop) and LQR give a stable whole-line loop with
    6 dB and 30 deg; where the default ratio would drive a web-roller mode of the zone unstable
    the design lowers it, to the largest of its 0.9 steps that keeps the zone's modes stable."""
    from test_carriage_generated import _dancer_line
    from tensionctl.analysis.loops import loop_report
    from tensionctl.design.pi.active import close_active, design_active_loop
    from tensionctl.design.settings import LQRSettings, PISettings

    base = _dancer_line(*case, False)
    line = base.replace(carriages=(dataclasses.replace(base.carriages[0], force_gain=ETA, force_limit=100.0),))
    for settings in (PISettings(name="pi", sample_time=1e-3), LQRSettings(name="lqr", sample_time=1e-3)):
        ctrl = tc.design_controller(settings, line)
        rep = loop_report(ctrl, line)
        assert rep.stable and rep.gain_margin_db >= 6.0 and rep.phase_margin_deg >= 30.0, (settings.name, rep)
        if settings.name == "pi":
            zone = next(z for z in line.zones if z.carriage is not None)
            a = next(z.active for z in ctrl.zones if z.zone == zone.name)
            assert a is not None
            ratio = a.active_frequency / a.passive_frequency
            blk = tc.linearize(line).zones[zone.name]
            A, B = np.linalg.solve(blk.M, blk.C), np.linalg.solve(blk.M, blk.B)
            abscissa = np.linalg.eigvals(close_active(A, B, blk.states, blk.inputs, a)[0]).real.max()
            assert abscissa < 0.0
            if ratio < ActiveDancer().frequency_ratio - 1e-12:  # lowered: one step up drives a mode unstable
                up = design_active_loop(line, zone, A, blk.states, ActiveDancer(frequency_ratio=ratio / 0.9), None)
                assert up.active_frequency / up.passive_frequency < ratio / 0.9 - 1e-12


def test_the_active_pi_runs_as_a_generic_state_space_controller(line):
    """``method: statespace`` takes the force input as an output (``Line.input_names``): the PI's
    linear form with its active loop (unscheduled, so that the form is the law at every radius),
    run as a state-space controller, gives the PI's own run."""
    from tensionctl.design.statespace import StateSpaceController

    s = tc.load_design(SPRING).controller("pi").model_copy(update={"schedule_points": 1})
    pi = tc.design_controller(s, line)
    ss = StateSpaceController.from_controller(pi)
    assert ss.input_names == line.input_names
    sc = Scenario("step", 0.3, torque_disturbances={"unwind": (Step(0.05, 0.02),)})
    a, b = simulate(line, ss, sc, engine="compiled"), simulate(line, pi, sc, engine="compiled")
    for name, base in (("t_s1", 14.0), ("u_dancer", 0.0), ("x_dancer", float(np.asarray(b.signals["x_dancer"])[0]))):
        ya, yb = np.asarray(a.signals[name]) - base, np.asarray(b.signals[name]) - base
        assert np.abs(yb).max() > 0 and np.abs(ya - yb).max() <= 1e-6 * np.abs(yb).max(), name
