"""The LQR on lines with carriages (dancers): the carriage states in the zone's block, Bryson's
weights in closed form, the reference map against the plant's own steady state, a held dancer
tracking its position reference, the compiled step and the linear form against the step, a
gain-file round trip.  (The Riccati residuals and closed-loop eigenvalues of both dancer lines,
both structures, continuous and 1 kHz: tests/design/test_lqr.py; both engines and the shipped
scenarios: tests/verify/; ``check``: tests/studies/test_check.py.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tensionctl as tc
from tensionctl._kernels import lqr_step
from tensionctl.design import LQRSettings, MPCSettings, design_lqr
from tensionctl.design.gains import load_gains, write_gains
from tensionctl.linear import linearize
from tensionctl.design._kernel_arrays import compiled_step
from tensionctl.verify.scenarios import Scenario, Step, builtin_scenario
from tensionctl.verify.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]
HELD = ROOT / "designs" / "opp-film-dancer.yaml"  # weight-loaded dancer, position loop (no s1 setpoint)
SPRING = ROOT / "designs" / "opp-film-spring-dancer.yaml"  # spring-loaded dancer, tension loop on s1


@pytest.fixture(scope="module")
def held():
    return tc.load_line(HELD)


@pytest.fixture(scope="module")
def spring():
    return tc.load_line(SPRING)


@pytest.fixture(scope="module")
def controllers(held, spring):
    """(line, structure) -> the 1 kHz LQR, each designed once."""
    out = {}
    for name, line in (("held", held), ("spring", spring)):
        for structure in ("decentralised", "centralised"):
            out[name, structure] = design_lqr(LQRSettings(name="lqr", structure=structure, sample_time=1e-3), line)
    return out


def test_the_carriage_states_are_in_the_unwind_zones_block_and_a_held_zone_integrates_its_position(controllers):
    held = controllers["held", "decentralised"]
    unwind = held.blocks[0]
    assert unwind.states == ("t_s1", "t_s2", "v_idler1", "v_unwind", "x_dancer", "xdot_dancer")
    assert unwind.integrals == ("x_dancer",)  # the load sets the tension: the zone holds the dancer
    assert unwind.K.shape == (5, 1, 7)
    assert [b.integrals for b in controllers["held", "centralised"].blocks] == [("x_dancer", "t_s3", "v_lead")]
    spring = controllers["spring", "decentralised"]
    assert spring.blocks[0].states[-2:] == ("x_dancer", "xdot_dancer")
    assert spring.blocks[0].integrals == ("t_s1",)  # a spring-loaded dancer floats under tension control
    assert held.reference_names == ("r_x_dancer", "r_t_s3", "r_v")


def test_bryson_weights_of_the_carriage_states_in_closed_form(held, controllers):
    ctrl = controllers["held", "decentralised"]
    s = ctrl.settings
    d = ctrl.designs[0]  # the unwind zone at core radius
    stroke = held.carriages[0].stroke
    half = 0.5 * (stroke[1] - stroke[0])  # 0.05 m
    t1 = ctrl.op.tension["s1"]  # a held zone has no setpoint: its steady tension scales the weight
    want = [1 / (s.tension_deviation * t1) ** 2, 1 / (s.tension_deviation * ctrl.op.tension["s2"]) ** 2,
            1 / (s.speed_deviation * held.speed) ** 2, 1 / (s.speed_deviation * held.speed) ** 2,
            1 / (s.position_deviation * half) ** 2, 1 / (s.speed_deviation * held.speed) ** 2,
            1 / (s.position_deviation * half * s.integral_time) ** 2]
    np.testing.assert_allclose(np.diag(d.Q), want, rtol=1e-15)
    assert d.Q[4, 4] == pytest.approx(1 / 0.005 ** 2)  # 10 % of the 50 mm half-stroke: 5 mm


@pytest.mark.parametrize("which", ["held", "spring"])
@pytest.mark.parametrize("structure", ["decentralised", "centralised"])
def test_the_sampled_step_equals_its_linear_form(which, structure, held, spring):
    """``as_statespace`` carries the reference map (a held position follows r_x, a floating one
    moves by -g n δr / k, no reference on a held zone's tensions); the step must agree with it
    under perturbations of every state, the carriage's included, and of every reference."""
    line = held if which == "held" else spring
    ctrl = design_lqr(LQRSettings(name="lqr", structure=structure, feedforward=False, schedule_points=1), line)
    ctrl.limits = ctrl.limits * 1e6
    rng = np.random.default_rng(5)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    n = len(y0) - 2
    scale = np.array([1e-3 if nm.startswith(("x_", "xdot_")) else 1e-3 * abs(v)
                      for nm, v in zip(ctrl.measurement_names[:n], y0[:n])])
    rscale = np.array([1e-3 if nm.startswith("r_x_") else 1e-3 * abs(v) for nm, v in zip(ctrl.reference_names, r0)])
    ss = ctrl.as_statespace()
    x = np.zeros(ss.nstates)
    for _ in range(100):
        dy, dr = scale * rng.standard_normal(n), rscale * rng.standard_normal(len(r0))
        u = ctrl.step(np.concatenate([y0[:n] + dy, y0[-2:]]), r0 + dr)
        w = np.concatenate([dy, dr])
        np.testing.assert_allclose(u - ctrl.u0, ss.C @ x + ss.D @ w, rtol=1e-9, atol=1e-12)
        x = ss.A @ x + ss.B @ w


@pytest.mark.parametrize("which", ["held", "spring"])
@pytest.mark.parametrize("structure", ["decentralised", "centralised"])
def test_the_compiled_step_equals_the_controllers_own(which, structure, controllers, held, spring):
    line = held if which == "held" else spring
    ctrl = controllers[which, structure]
    ctrl.reset()
    cs = compiled_step(ctrl)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    n = len(y0) - 2
    carriage = np.array([nm.startswith(("x_", "xdot_")) for nm in ctrl.measurement_names[:n]])
    rng = np.random.default_rng(3)
    u, hit = np.empty(len(ctrl.input_names)), np.zeros(len(ctrl.input_names), bool)
    lo = np.array([line.rollers[0].core_radius, line.rollers[-1].core_radius])
    hi = np.array([line.rollers[0].full_radius, line.rollers[-1].full_radius])
    saturated = 0
    for k in range(300):
        y = y0.copy()
        y[:n] = np.where(carriage, y0[:n] + 2e-3 * rng.standard_normal(n),  # m, m/s: additive (x_op may be 0)
                         y0[:n] * (1 + 2e-3 * rng.standard_normal(n)))
        y[-2:] = lo + (hi - lo) * rng.random(2) * 1.2 - 0.1 * (hi - lo)
        r = r0 + np.where([nm.startswith("r_x_") for nm in ctrl.reference_names], 2e-3, 2e-3 * r0) \
            * rng.standard_normal(len(r0))
        if k % 30 == 15:
            y[:n] = np.where(carriage, y[:n] + 0.05, y[:n] * 3.0)  # a kick that saturates: anti-windup runs
        ref = ctrl.step(y, r, dt=1e-3)
        lqr_step(y, r, 1e-3, cs.params, cs.state, cs.feedforward, u, hit)
        np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-12 * np.abs(ctrl.limits).max())
        assert tuple(nm for nm, h in zip(ctrl.input_names, hit) if h) == ctrl.info.saturated
        saturated += bool(hit.any())
    assert 0 < saturated < 300
    np.testing.assert_allclose(cs.state.z, ctrl._z, rtol=1e-10, atol=1e-15)


def _steady_state(line, ctrl, dr: np.ndarray, d0: float):
    """The rest state of the 1 kHz closed loop on the discrete linear model (the controller's
    linear form, which equals its step: above), for reference changes ``dr`` and a constant torque
    disturbance ``d0`` on the unwind, solved exactly: ``(I - A_cl) s = B_cl w``.  Returns the model
    and the plant's state deviation (model order == the controller's measurement order)."""
    model = linearize(line, material=ctrl.material)
    dm = model.discretize(1e-3)
    m, n = len(model.inputs), model.n_states
    K = ctrl.as_statespace()
    Cm = model.measurement_matrix(ctrl.measurement_names[:-2])
    Ad, Bd = dm.Ad, dm.Bd[:, :m]
    Dy, Dr, By, Br = K.D[:, :n], K.D[:, n:], K.B[:, :n], K.B[:, n:]
    Acl = np.block([[Ad + Bd @ Dy @ Cm, Bd @ K.C], [By @ Cm, K.A]])
    assert np.abs(np.linalg.eigvals(Acl)).max() < 1.0  # a rest state to go to
    d = np.zeros(m)
    d[0] = d0
    w = np.concatenate([Bd @ (Dr @ dr + d), Br @ dr])
    return model, np.linalg.solve(np.eye(len(Acl)) - Acl, w)[:n]


def test_a_held_dancer_moves_to_a_new_position_reference_without_offset(held, controllers):
    """+10 mm on r_x_dancer and a constant torque disturbance on the unwind: the integral on x
    leaves no offset, and at rest the spans' tensions are back at what the load carries
    (δt1 + δt2 = -k δx / g = 0 for a weight-loaded dancer: Newton's law on the carriage)."""
    ctrl = controllers["held", "decentralised"]
    dr = np.zeros(len(ctrl.reference_names))
    dr[ctrl.reference_names.index("r_x_dancer")] = 0.01
    model, x = _steady_state(held, ctrl, dr, 0.02)
    at = model.states.index
    assert x[at("x_dancer")] == pytest.approx(0.01, abs=1e-12)
    assert x[at("xdot_dancer")] == pytest.approx(0.0, abs=1e-12)
    assert x[at("t_s1")] + x[at("t_s2")] == pytest.approx(0.0, abs=1e-9)
    assert x[at("t_s3")] == pytest.approx(0.0, abs=1e-9) and x[at("v_lead")] == pytest.approx(0.0, abs=1e-12)


def test_a_spring_loaded_dancer_floats_to_where_its_spring_balances_the_new_tension(spring, controllers):
    """+1 N on the unwind zone: t_s1 follows, and the carriage rests where Newton's law puts it,
    δx = -g (δt1 + δt2) / k with the model's own tensions (-5 mm here: 2 spans, 400 N/m)."""
    ctrl = controllers["spring", "centralised"]
    dr = np.zeros(len(ctrl.reference_names))
    dr[ctrl.reference_names.index("r_t_s1")] = 1.0
    model, x = _steady_state(spring, ctrl, dr, 0.02)
    at = model.states.index
    c = spring.carriages[0]
    assert x[at("t_s1")] == pytest.approx(1.0, abs=1e-9)
    assert x[at("x_dancer")] == pytest.approx(-c.geometry * (x[at("t_s1")] + x[at("t_s2")]) / c.stiffness, abs=1e-12)
    assert x[at("x_dancer")] == pytest.approx(-2 * 1.0 / 400.0, rel=1e-4)  # the idler's drag barely changes


def test_the_reference_map_puts_a_floating_dancer_where_the_nonlinear_plant_rests(spring):
    """A +5 % step on s1 on the nonlinear plant: at rest every state sits at the controller's
    reference (the carriage's position from the plant's force balance, F0 - g Σ t = k x, equals
    the map's x_op - g n δr / k: 3.5 mm for 0.7 N), so the controller does not fight the physics."""
    ctrl = tc.design_controller(tc.load_design(SPRING).controller("lqr"), spring)
    res = simulate(spring, ctrl, builtin_scenario("setpoint-step", spring, 8.0))
    assert res.status == "ok", res.events
    r_end = np.array([res[n][-1] for n in ctrl.reference_names])
    x_ref, _ = ctrl._references(r_end)
    c = spring.carriages[0]
    x_end = res["x_dancer"][-1]
    rest = (c.preload - c.geometry * (res["t_s1"][-1] + res["t_s2"][-1])) / c.stiffness
    assert x_end == pytest.approx(x_ref[ctrl._state_index["x_dancer"]], abs=2e-8)
    assert x_end == pytest.approx(rest, abs=2e-8)
    assert res["t_s1"][-1] == pytest.approx(r_end[0], rel=1e-5)


@pytest.fixture(scope="module")
def held_runs(held):
    ctrl = tc.design_controller(tc.load_design(HELD).controller("lqr"), held)
    return ctrl, {
        "disturbance": simulate(held, ctrl, Scenario("unwind-torque", 8.0, torque_disturbances={"unwind": (Step(1.0, 0.05),)})),
        "position": simulate(held, ctrl, Scenario("dancer-step", 8.0, position_changes={"dancer": (Step(1.0, 0.01),)})),
    }


def test_a_held_dancer_returns_to_its_setpoint_after_a_torque_disturbance_on_the_nonlinear_plant(held, held_runs):
    _, runs = held_runs
    res = runs["disturbance"]
    assert res.status == "ok", res.events
    c = held.carriages[0]
    x = np.asarray(res["x_dancer"])
    assert np.abs(x).max() > 5e-5  # the disturbance moved it (77 um)
    assert abs(x[-1]) < 2e-3 * np.abs(x).max()
    # at rest its load carries the spans: g (t1 + t2) = F0
    assert c.geometry * (res["t_s1"][-1] + res["t_s2"][-1]) == pytest.approx(c.preload, rel=1e-6)


def test_a_held_dancer_follows_a_position_step_within_its_stroke_on_the_nonlinear_plant(held, held_runs):
    _, runs = held_runs
    res = runs["position"]
    assert res.status == "ok", res.events
    c = held.carriages[0]
    x = np.asarray(res["x_dancer"])
    assert c.stroke[0] < x.min() and x.max() < c.stroke[1]
    assert res["r_x_dancer"][-1] == 0.01
    assert x[-1] == pytest.approx(0.01, abs=5e-5)  # 8 s: the slowest mode near -1 1/s has almost gone
    assert c.geometry * (res["t_s1"][-1] + res["t_s2"][-1]) == pytest.approx(c.preload, rel=1e-4)


def test_a_dancer_lqr_round_trips_through_a_gain_file(tmp_path, held, controllers):
    ctrl = controllers["held", "decentralised"]
    path = write_gains([ctrl], held, tmp_path / "g.yaml")
    back = load_gains(path, held)
    ctrl.reset()
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    rng = np.random.default_rng(1)
    for _ in range(20):
        y = y0 + 1e-3 * rng.standard_normal(len(y0)) * np.r_[np.ones(len(y0) - 2), 0, 0]
        np.testing.assert_allclose(back.step(y, r0, dt=1e-3), ctrl.step(y, r0, dt=1e-3), rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------------------------- MPC
@pytest.fixture(scope="module")
def mpcs(held, spring):
    return {name: tc.design_controller(MPCSettings(name="mpc"), line) for name, line in (("held", held),
                                                                                         ("spring", spring))}


def test_the_mpc_predicts_the_carriage_states_and_tracks_what_each_zone_regulates(mpcs, held):
    c = mpcs["held"]
    assert c.tracked == ("x_dancer", "t_s3", "v_lead")  # the held zone's position, not a tension
    assert c._layout[4:6] == ("x_dancer", "xdot_dancer") and c.n == 9
    ix = c._layout.index("x_dancer")
    half = 0.05
    assert c.scale[ix] == half
    # the stroke's band: stroke_band (0.9) of the half-stroke either side of its middle, in m
    np.testing.assert_allclose([c.band[0][ix] * c.scale[ix], c.band[1][ix] * c.scale[ix]], [-0.045, 0.045],
                               rtol=1e-15)
    assert c.Qy[0, 0] == pytest.approx(c.settings.position_weight / half ** 2)
    assert mpcs["spring"].tracked == ("t_s1", "t_s3", "v_lead")


CLARABEL = {"solver": "CLARABEL", "tol_gap_abs": 1e-14, "tol_gap_rel": 1e-14, "tol_feas": 1e-14, "max_iter": 500}
"""As in tests/design/test_mpc_condensed.py."""


def test_the_daqp_first_move_equals_clarabels_with_the_stroke_binding(held):
    """A position reference of 48 mm, beyond the 45 mm band of the 50 mm stroke: every plan runs
    the dancer into the band (measured: on all of these steps), and holds it there at rest.  The
    condensed QP (DAQP and its active-set test) against Clarabel on the cvxpy problem, a step at
    a time on the controller's own model, through the approach and at rest on the band (from step
    ~130 the active-set test answers: before it checked that the active constraints hold with
    equality it returned a plan with ε = 2.8e-8 on the band at rest, 2e-8 to 3.5e-8 of the limit
    off and 4e-5 (relative) above the optimum's cost, which the cost check here catches).
    Tolerance: 1e-7 of the torque limit, not the 1e-8 of the lines without carriages: with the
    dancer held at the band at every stage the active constraints are nearly dependent
    (cond(W_SS) ~ 1e9) and DAQP's own move is up to 6e-8 off (step 114), its plan's cost 1.5e-8
    (relative) above Clarabel's (measured)."""
    pytest.importorskip("cvxpy")
    pytest.importorskip("daqp")
    from tensionctl.design import cvxpy_problem

    # the weights as given (guard_margins off): the measurements above are of this law
    ctrl = tc.design_controller(MPCSettings(name="mpc", guard_margins=False), held)
    ix = ctrl._layout.index("x_dancer")
    hi = ctrl.band[1][ix] * ctrl.scale[ix]
    prob, par, (X, U, eps) = cvxpy_problem(ctrl)
    y_op = ctrl.measurements_at_operating_point()
    r = ctrl.references_at_operating_point()
    r[ctrl.reference_names.index("r_x_dancer")] = 0.048
    x = np.zeros(ctrl.n)
    binding, checked = 0, 0
    for k in range(170):
        u_last = ctrl._u_prev.copy()
        u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
        if k % (8 if k < 128 else 2) == 0:
            par["x0"].value, par["d"].value, par["u_last"].value, par["y_ref"].value = (
                ctrl._x_prev, ctrl._d, u_last, ctrl._y_ref(r))
            prob.solve(**CLARABEL)
            assert prob.status == "optimal"
            p = ctrl.prediction
            np.testing.assert_allclose(p.u[0], U.value[0] * ctrl.limits + ctrl.u0, rtol=0,
                                       atol=1e-7 * ctrl.limits.max(), err_msg=f"step {k}")
            best = prob.value
            U.value, X.value, eps.value = (p.u - ctrl.u0) / ctrl.limits, (p.x - ctrl.x_op) / ctrl.scale, p.slack
            assert prob.objective.value <= best + 1e-7 * abs(best)  # the plan is as good as the optimum
            binding += bool(np.any(p.x[:, ix] >= hi - 1e-9))
            checked += 1
        x = ctrl.Ad @ x + ctrl.Bd @ (u - ctrl.u0)
    assert binding == checked
    assert ctrl.info.failed_steps == 0
    assert x[ix] + ctrl.x_op[ix] == pytest.approx(hi, abs=1e-9)  # held at the band (the exact penalty)


def test_an_mpc_run_keeps_the_dancer_inside_its_stroke_on_the_nonlinear_plant(held, mpcs):
    ctrl = mpcs["held"]
    res = simulate(held, ctrl, Scenario("past-the-band", 4.0, position_changes={"dancer": (Step(0.5, 0.048),)}))
    assert res.status == "ok", res.events
    assert not [e for e in res.events if e.kind == "end-stop"]
    x = np.asarray(res["x_dancer"])
    lo, hi = held.carriages[0].stroke
    assert lo < x.min() and x.max() < hi
    assert x.max() < 0.045 + 1e-5 and x[-1] == pytest.approx(0.045, abs=1e-6)  # at the band, not the reference


def test_an_mpc_moves_a_held_dancer_and_a_floating_one_as_its_zone_asks(held, spring, mpcs):
    pos = simulate(held, mpcs["held"], Scenario("dancer-step", 4.0, position_changes={"dancer": (Step(0.5, 0.01),)}))
    assert pos.status == "ok" and pos["x_dancer"][-1] == pytest.approx(0.01, abs=1e-6)
    c = spring.carriages[0]
    step = simulate(spring, mpcs["spring"], builtin_scenario("setpoint-step", spring, 4.0))
    assert step.status == "ok" and step["t_s1"][-1] == pytest.approx(step["r_t_s1"][-1], rel=1e-5)
    rest = (c.preload - c.geometry * (step["t_s1"][-1] + step["t_s2"][-1])) / c.stiffness
    assert step["x_dancer"][-1] == pytest.approx(rest, abs=1e-8)


def test_a_dancer_mpc_round_trips_through_a_gain_file(tmp_path, held, mpcs):
    ctrl = mpcs["held"]
    path = write_gains([ctrl], held, tmp_path / "g.yaml")
    back = load_gains(path, held)
    assert back.tracked == ctrl.tracked
    np.testing.assert_array_equal(back.band[1], ctrl.band[1])


def test_design_controller_takes_carriage_lines_for_every_method(held):
    for settings in (LQRSettings(name="lqr", sample_time=1e-3), MPCSettings(name="mpc")):
        assert tc.design_controller(settings, held).line.carriages


@pytest.mark.parametrize("which", ["held", "spring"])
def test_the_lqr_runs_alike_on_the_nonlinear_plant_and_the_linear_model(which, held, spring):
    """Small steps (0.1 N on s3, 1 mm on the held dancer's position reference): the linear run
    (the model's states as the controller's measurements, xdot_<c> included) and the nonlinear one
    agree to 1e-3 of the tension responses (measured on t_s1: 8e-5 of it on the held line, 5e-5 on
    the spring-loaded one)."""
    from tensionctl.verify.simulate import simulate_linear

    line, path = (held, HELD) if which == "held" else (spring, SPRING)
    ctrl = tc.design_controller(tc.load_design(path).controller("lqr"), line)
    moves = {"dancer": (Step(0.3, 0.001),)} if which == "held" else {}
    sc = Scenario("small", 1.5, {"s3": (Step(0.5, 0.1),)}, position_changes=moves)
    a, b = simulate(line, ctrl, sc), simulate_linear(line, ctrl, sc)
    assert a.status == b.status == "ok"
    for name in ("t_s1", "t_s2", "t_s3"):
        ya, yb = np.asarray(a[name]), np.asarray(b[name])
        assert np.abs(ya - yb).max() < 1e-3 * np.ptp(ya), name
