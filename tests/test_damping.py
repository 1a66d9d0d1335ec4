"""Viscoelastic (Kelvin-Voigt) webs, ``web.damping``: a stretched span carries
``t = law(λ) + c λ̇/λ`` (clipped at 0), λ̇/λ from its transport equation.

Checked here: c = 0 is the elastic plant exactly; a speed step on a span against its closed form
(the tension jumps by c Δv / L, then the elastic tension follows the span's first-order lag); the
tension Jacobian against central differences; the compiled loop against the numpy loop; the
linear model's eigenvalues and measured outputs against the plant; closed loops stable with
margins and the LQR's loop poles those of its own design (the measurement map C_y⁻¹); the
loader's errors; the gain-file fingerprint.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lines import FILM, NONWOVEN, build, numeric_jacobian
from tensionctl import NonlinearPlant, linearize, load_line
from tensionctl.errors import LineFileError
from tensionctl.scaling import scaled_parameters

LAWS = ["neo-hookean", "hookean"]
TRANSPORTS = ["kinematic", "mass-balance"]


def damped(base: dict, relaxation: float, **changes) -> dict:
    """``base`` with a Kelvin-Voigt web of relaxation time c/(E A) = ``relaxation`` s."""
    out = copy.deepcopy(base)
    w = out["web"]
    w["damping"] = relaxation * w["youngs_modulus"] * w["width"] * w["thickness"]
    out.update(changes)
    return out


def perturbed(plant: NonlinearPlant, rng: np.random.Generator, speed: float = 1e-3) -> np.ndarray:
    """A state near x0, every span taut, speeds apart by about ``speed`` relative."""
    x = plant.x0.copy()
    x[plant._v] *= 1 + speed * rng.standard_normal(plant.n_rollers)
    strain = x[plant._lam] - 1
    x[plant._lam] = 1 + strain * (1 + 0.2 * rng.standard_normal(plant.n_spans)).clip(0.5)
    return x


# ------------------------------------------------------------------------------ (1) c = 0
@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_zero_damping_is_the_elastic_plant_exactly(base, transport):
    plain = build(base, transport=transport)
    zero = build(damped(base, 0.0), transport=transport)
    assert zero.web.damping == 0.0 and plain.web == zero.web
    a, b = NonlinearPlant(plain), NonlinearPlant(zero)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = perturbed(a, rng, 1e-2)
        u = a.u0 * (1 + 0.1 * rng.standard_normal(a.n_inputs))
        np.testing.assert_array_equal(b.rhs(0.0, x, u), a.rhs(0.0, x, u))
        np.testing.assert_array_equal(b.jacobian(0.0, x, u), a.jacobian(0.0, x, u))
        np.testing.assert_array_equal(b.tensions(x), a.law.tension(x[a._lam]))
    for form in ("exact", "seed") if transport == "kinematic" else ("exact",):
        ma, mb = linearize(plain, form), linearize(zero, form)
        for name in ("C_full", "B_u", "B_d", "C_out", "C_tension"):
            np.testing.assert_array_equal(getattr(mb, name).toarray(), getattr(ma, name).toarray(), err_msg=name)
        np.testing.assert_array_equal(mb.C_out.toarray(), mb.measurement_matrix(mb.outputs))
    assert all(p.zeta == 0.0 for p in scaled_parameters(zero).spans.values())


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("law", LAWS)
def test_the_operating_point_carries_no_damping(transport, law):
    """In steady state λ̇ = 0: the damped line's operating point is the elastic one and its
    measured tensions are the setpoints."""
    line = build(damped(NONWOVEN, 0.5), transport=transport)
    p, q = NonlinearPlant(line, material=law), NonlinearPlant(build(NONWOVEN, transport=transport), material=law)
    np.testing.assert_array_equal(p.x0, q.x0)
    np.testing.assert_array_equal(p.u0, q.u0)
    np.testing.assert_allclose(p.stretch_rates(p.x0), 0.0, atol=1e-15)
    np.testing.assert_allclose(p.tensions(p.x0), list(p.operating_point.tension.values()), rtol=1e-13)
    f = p.rhs(0.0, p.x0, p.u0)
    np.testing.assert_allclose(f[: p.n_rollers + p.n_spans], q.rhs(0.0, q.x0, q.u0)[: p.n_rollers + p.n_spans],
                               rtol=0, atol=1e-12)


# --------------------------------------------------------- (2) closed form of a span's step
def _one_span_step(transport: str, law: str, dv_rel: float):
    """Span 0 of the nonwoven line (soft web, 13 % strain) at steady state; at t = 0 its
    downstream roller steps by Δv and every speed is then held.  Returns the plant, the span's
    data and a function giving the numerical (λ(t), t(t)) by integrating the plant's own
    stretch equation."""
    line = build(damped(NONWOVEN, 2.0), transport=transport, wound_tension=40.0)
    p = NonlinearPlant(line, material=law)
    x = p.x0.copy()
    v0, v1 = x[0], x[1]
    dv = dv_rel * v1
    x[1] = v1 + dv
    j = p.n_rollers  # λ of span 0

    def f(_t, lam):
        y = x.copy()
        y[j] = lam[0]
        return [p.rhs(0.0, y, p.u0)[j]]

    def measured(lam):
        y = np.repeat(x[None, :], len(lam), axis=0)
        y[:, j] = lam
        return p.tensions(y)[:, 0]

    def run(times):
        sol = solve_ivp(f, (0.0, times[-1]), [p.x0[j]], t_eval=times, method="DOP853", rtol=1e-12, atol=1e-15)
        return sol.y[0], measured(sol.y[0])

    return p, dict(v0=v0, v1=v1, dv=dv, L=line.spans[0].length, c=line.web.damping, lam0=p.x0[j],
                   lam_w=p._lam_wound, t0=p.tensions(p.x0)[0]), run


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_speed_step_makes_the_tension_jump_by_c_dv_over_L(transport, law):
    p, s, run = _one_span_step(transport, law, 0.01)
    lam, t = run(np.array([0.0, 1e-9]))
    jump = s["c"] * s["dv"] / s["L"]
    assert jump > 0.05 * s["t0"]  # the damping term is large here: a missing factor λ (13 %) shows
    assert t[0] - s["t0"] == pytest.approx(jump, rel=1e-9)
    assert t[1] - t[0] == pytest.approx(0.0, abs=1e-6 * jump)  # no time for the stretch to move


@pytest.mark.parametrize("law", LAWS)
def test_kinematic_span_step_closed_form(law):
    """Eq. 12 with the speeds held: λ = λ0 exp(Δv t / L) exactly, and the damping term stays
    c Δv / L."""
    p, s, run = _one_span_step("kinematic", law, 0.01)
    T = np.linspace(0.0, 2.0, 41)
    lam, t = run(T)
    lam_cf = s["lam0"] * np.exp(s["dv"] * T / s["L"])
    np.testing.assert_allclose(lam, lam_cf, rtol=1e-10)
    np.testing.assert_allclose(t, p.law.tension(lam_cf) + s["c"] * s["dv"] / s["L"], rtol=1e-9)


@pytest.mark.parametrize("law", LAWS)
def test_mass_balance_span_step_closed_form(law):
    """The mass balance with the speeds held is a logistic equation, λ̇ = a λ - b λ² with
    a = v1'/L, b = v0/(λ_w L): λ(t) = λ∞ / (1 + (λ∞/λ0 - 1) e^{-a t}), λ∞ = λ_w v1'/v0, and the
    measured tension t = law(λ) + c (v1' - v0 λ/λ_w)/L.  Linearised: the elastic tension follows
    the first-order lag of time constant L/v1' to law(λ∞) and the damping term decays with it,
    t ≈ t0 + Δt∞ (1 - e^{-t/τ}) + (c Δv/L) e^{-t/τ}."""
    p, s, run = _one_span_step("mass-balance", law, 0.01)
    v1n, L, c = s["v1"] + s["dv"], s["L"], s["c"]
    a, tau = v1n / L, L / v1n
    lam_inf = s["lam_w"] * v1n / s["v0"]
    T = np.linspace(0.0, 8 * tau, 81)
    lam, t = run(T)
    lam_cf = lam_inf / (1 + (lam_inf / s["lam0"] - 1) * np.exp(-a * T))
    t_cf = p.law.tension(lam_cf) + c * (v1n - s["v0"] * lam_cf / s["lam_w"]) / L
    np.testing.assert_allclose(lam, lam_cf, rtol=1e-11)
    np.testing.assert_allclose(t, t_cf, rtol=1e-9)
    # towards the elastic steady value, with the span's time constant
    t_inf = p.law.tension(lam_inf)
    assert t[-1] == pytest.approx(t_inf, rel=2e-3 * abs(t_inf - s["t0"]) / t_inf + 1e-9)
    k = int(np.argmin(np.abs(T - tau)))
    lin = s["t0"] + (t_inf - s["t0"]) * (1 - np.exp(-T / tau)) + c * s["dv"] / L * np.exp(-T / tau)
    # the linearisation is good to O(Δv²): 1 % speed step, a few % of the change
    np.testing.assert_allclose(t, lin, rtol=0, atol=0.03 * max(abs(t_inf - s["t0"]), c * s["dv"] / L))
    assert (t[k] - t_inf) == pytest.approx((s["t0"] + c * s["dv"] / L - t_inf) * math.exp(-1), rel=0.05)


def test_the_tension_is_clipped_at_zero_and_zero_when_slack():
    p = NonlinearPlant(build(damped(FILM, 0.05)))
    x = p.x0.copy()
    x[p.state_index("v_idler1")] -= 0.01  # span s1's downstream roller slows: c Δv / L far below -14 N
    t = p.tensions(x)
    assert t[0] == 0.0 and p.elastic_tensions(x)[0] > 0
    assert np.all(p.tension_jacobian(x)[0] == 0.0)
    x = p.x0.copy()
    x[p.n_rollers + 1] = 0.9999  # s2 slack
    x[p.state_index("v_lead")] += 0.01  # a stretching speed difference does not make it pull
    assert p.tensions(x)[1] == 0.0


# ------------------------------------------------------------------- (3) tension Jacobian
@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_tension_jacobian_matches_central_differences(base, law, transport):
    p = NonlinearPlant(build(damped(base, 0.02), transport=transport, wound_tension=3.0), material=law)
    rng = np.random.default_rng(5)
    for _ in range(4):
        x = perturbed(p, rng)
        assert np.all(p.tensions(x) > 0) and not np.allclose(p.tensions(x), p.elastic_tensions(x))
        ja = p.tension_jacobian(x)
        jn = numeric_jacobian(p.tensions, x)
        scale = np.abs(ja).max(axis=1, keepdims=True)
        np.testing.assert_allclose(ja / scale, jn / scale, atol=2e-7, rtol=0)
        jp = p.jacobian(0.0, x, p.u0)
        np.testing.assert_allclose(jp, numeric_jacobian(lambda y: p.rhs(0.0, y, p.u0), x),
                                   rtol=0, atol=2e-7 * np.abs(jp).max())


# --------------------------------------------------------- (4) compiled loop against numpy
@pytest.mark.parametrize("method", ["pi", "lqr"])
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_compiled_loop_equals_the_numpy_loop_on_a_damped_web(method, transport):
    pytest.importorskip("numba")
    from tensionctl.design import LQRSettings, PISettings, design_controller
    from tensionctl.verify import Scenario, Step, simulate

    # the PI tuning rule reaches its 60 deg speed loops on the film up to about 1 ms
    line = build(damped(FILM, 1e-3 if method == "pi" else 0.02), transport=transport)
    settings = PISettings(name="pi") if method == "pi" else LQRSettings(name="lqr")
    ctrl = design_controller(settings, line)
    sc = Scenario("step", 0.4, {"s1": (Step(0.05, 1.0),)}, noise={"t": 0.01, "v": 1e-5}, seed=3)
    a = simulate(line, ctrl, sc, engine="python")
    b = simulate(line, ctrl, sc, engine="compiled")
    assert (a.meta["engine"], b.meta["engine"]) == ("python", "compiled") and a.status == b.status == "ok"
    for name in a.signals:
        if name.startswith("e_"):
            continue
        scale = np.abs(a[name]).max()
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9 * scale + 1e-300, err_msg=name)
    # the loop did see the damping: the same run on the elastic web differs
    elastic = simulate(build(FILM, transport=transport), design_controller(settings, build(FILM, transport=transport)),
                       sc, engine="compiled")
    u = f"u_{line.rollers[0].name}"
    assert np.abs(elastic[u] - b[u]).max() > 1e-6 * np.abs(b[u]).max()


# -------------------------------------------------------------------- (5) linear models
def _plant_coordinates(p: NonlinearPlant, model) -> tuple[np.ndarray, np.ndarray]:
    """Index into the plant state of each model state, and dλ/dt_e of each (1 for speeds)."""
    idx, fac = [], []
    k = p.law.stiffness(p.x0[p._lam])
    for name in model.states:
        if name.startswith("t_"):
            j = p.line.span_index(name[2:])
            idx.append(p.n_rollers + j)
            fac.append(1.0 / k[j])
        else:
            idx.append(p.line.roller_index(name[2:]))
            fac.append(1.0)
    return np.array(idx), np.array(fac)


@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_linear_model_eigenvalues_and_outputs_are_the_plants(base, law, transport):
    line = build(damped(base, 0.05), transport=transport)
    p = NonlinearPlant(line, material=law)
    model = linearize(line, "exact", material=law)
    # eigenvalues: the plant Jacobian with the radii frozen (v, λ) is similar to the model's (v, t_e)
    n = p.n_rollers + p.n_spans
    ev_p = np.linalg.eigvals(p.jacobian(0.0, p.x0, p.u0)[:n, :n])
    ev_m = model.eigenvalues()
    ev_p = ev_p[np.lexsort((ev_p.imag, ev_p.real))]
    np.testing.assert_allclose(ev_m, ev_p, rtol=1e-9, atol=1e-9 * np.abs(ev_p).max())
    elastic = linearize(build(base, transport=transport), "exact", material=law).eigenvalues()
    assert np.abs(elastic - ev_m).max() > 1e-3 * np.abs(ev_m).max()  # the damping moved them
    # outputs: finite differences of the nonlinear measured tension in the model's coordinates
    idx, fac = _plant_coordinates(p, model)
    T = model.C_tension.toarray()
    for col in range(model.n_states):
        h = 1e-6 * (line.speed if model.states[col].startswith("v_") else max(model.x_op.values()))
        step = np.zeros(p.n_states)
        if model.states[col].startswith("t_"):  # δλ for δt_e = h exactly through the law
            j = idx[col] - p.n_rollers
            te = p.law.tension(p.x0[idx[col]])
            up, down = p.x0.copy(), p.x0.copy()
            up[idx[col]], down[idx[col]] = p.law.stretch(te + h), p.law.stretch(te - h)
        else:
            up, down = p.x0.copy(), p.x0.copy()
            up[idx[col]] += h
            down[idx[col]] -= h
        fd = (p.tensions(up) - p.tensions(down)) / (2 * h)
        np.testing.assert_allclose(T[:, col], fd, rtol=1e-6, atol=1e-6 * np.abs(T).max(), err_msg=model.states[col])
    # the load-cell outputs are those rows, with speed entries c/L
    C = model.C.toarray()
    for k, name in enumerate(model.outputs):
        if name.startswith("t_"):
            j = line.span_index(name[2:])
            np.testing.assert_array_equal(C[k], T[j])
            down = model.states.index(f"v_{line.rollers[j + 1].name}")
            assert C[k, down] == pytest.approx(line.web.damping / line.spans[j].length, rel=1e-12)


@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
def test_seed_form_carries_the_damping_as_the_exact_form_does(base):
    """Kinematic: the seed form differs from the exact one only on the rolls' speed diagonals
    (the ξ term) -- with damping too, whose terms α ζ (ṽ_down - ṽ_up) both forms hold."""
    line = build(damped(base, 0.05), transport="kinematic")
    seed = linearize(line, "seed", scaled=True)
    exact = linearize(line, "exact", scaled=True)
    As, Ae = seed.A.toarray(), exact.A.toarray()
    rolls = [seed.states.index(f"v_{line.rollers[i].name}") for i in (0, -1)]
    mask = np.ones_like(As, bool)
    mask[rolls, rolls] = False
    np.testing.assert_allclose(As[mask], Ae[mask], rtol=1e-9, atol=1e-12 * np.abs(Ae).max())
    np.testing.assert_allclose(seed.C_tension.toarray(), exact.C_tension.toarray(), rtol=1e-12, atol=1e-15)
    elastic = linearize(build(base, transport="kinematic"), "seed", scaled=True).A.toarray()
    par = scaled_parameters(line)
    s0 = line.spans[1]
    zeta = par.spans[s0.name].zeta
    assert zeta == pytest.approx(line.web.damping * line.speed / (s0.length * par.t_ref), rel=1e-15)
    # roller 1's row: its tension coefficient on span 1 carries over to the span's two speeds
    r1, t1 = seed.states.index(f"v_{line.rollers[1].name}"), seed.states.index(f"t_{s0.name}")
    r2 = seed.states.index(f"v_{line.rollers[2].name}")
    assert As[r1, r2] - elastic[r1, r2] == pytest.approx(As[r1, t1] * zeta, rel=1e-12)


# ------------------------------------------------------------------------ (6) closed loops
def _lqr_settings(**kw):
    from tensionctl.design import LQRSettings

    return LQRSettings(name="lqr", **kw)


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("sample_time", [None, 0.001], ids=["continuous", "sampled"])
def test_centralised_lqr_loop_poles_are_its_designs(transport, sample_time):
    """Independent check of the measurement map: the loop analysis closes the controller's
    linear form (measurements in) around the plant as its load cells read it (t_e + c λ̇/λ);
    with y = C_y x and the feedback K C_y⁻¹ that is exactly the design's A - B K."""
    from tensionctl.analysis.loops import closed_loop_poles, loop_model
    from tensionctl.design import design_controller

    line = build(damped(FILM, 0.05), transport=transport)
    ctrl = design_controller(_lqr_settings(structure="centralised", sample_time=sample_time), line)
    design = ctrl.designs[0]
    lm = loop_model(ctrl)
    got = closed_loop_poles(lm)
    want = design.closed_loop_eigenvalues()
    key = (lambda z: np.lexsort((z.imag, z.real)))
    np.testing.assert_allclose(got[key(got)], want[key(want)], rtol=1e-7, atol=1e-7 * np.abs(want).max())
    # without the map (the load cells' reading taken for the state) the loop is another one
    from tensionctl.analysis.loops import LoopModel
    from tensionctl.analysis.sensitivity import closed_matrices

    Cy = lm.Cm
    wrong = LoopModel(lm.A, lm.B, lm.Cm, lm.Ak, lm.Bk @ Cy, lm.Ck, lm.Dk @ Cy, lm.dt, lm.inputs)
    bad = np.linalg.eigvals(closed_matrices(wrong, np.zeros(len(lm.inputs), bool))[0])
    assert np.abs(np.sort(np.abs(bad)) - np.sort(np.abs(want))).max() > 1e-4 * np.abs(want).max()


@pytest.mark.parametrize("method", ["pi", "lqr", "lqr-centralised", "mpc"])
def test_closed_loops_on_a_damped_web_are_stable_with_margins(method):
    from tensionctl.analysis.loops import loop_report
    from tensionctl.design import MPCSettings, PISettings, design_controller
    from tensionctl.design.lqr import interconnected_check

    line = build(damped(FILM, 1e-3 if method == "pi" else 0.05), transport="mass-balance")
    settings = {"pi": PISettings(name="pi"), "lqr": _lqr_settings(),
                "lqr-centralised": _lqr_settings(structure="centralised"),
                "mpc": MPCSettings(name="mpc", sample_time=0.01, horizon=10)}[method]
    ctrl = design_controller(settings, line)
    rep = loop_report(ctrl)
    assert rep.stable
    assert rep.gain_margin_db > 1.0 and rep.phase_margin_deg > 5.0 and rep.disk_margin > 0.05, rep
    if method.startswith("lqr"):
        chk = interconnected_check(ctrl)
        assert chk.stable
    if method == "mpc":  # the estimator reconstructs the state from the load cells
        x = np.array([ctrl.model.x_op[s] for s in ctrl.model.states])
        dx = np.zeros_like(x)
        dx[ctrl.model.states.index("v_lead")] = 1e-4
        Cy = ctrl.model.measurement_matrix(ctrl.model.states)
        y = x + Cy @ dx
        xs, _ = ctrl.estimate(x + ctrl._meas_map @ (y - x))
        np.testing.assert_allclose(xs * ctrl.scale, dx, atol=1e-12)


def test_lqr_step_maps_the_load_cells_to_the_state():
    """A reading that is the linear model's output at a state deviation δx gives the input
    u0 - K δx, whatever the damping makes the reading."""
    from tensionctl.design import design_controller

    line = build(damped(FILM, 0.05), transport="mass-balance")
    ctrl = design_controller(_lqr_settings(structure="centralised", sample_time=None), line)
    model = linearize(line, "exact")
    rng = np.random.default_rng(9)
    dx = 1e-3 * rng.standard_normal(model.n_states) * np.array([14.0 if s[0] == "t" else 1e-3 for s in model.states])
    y0 = ctrl.measurements_at_operating_point()
    y = y0.copy()
    y[:-2] += model.measurement_matrix(ctrl.measurement_names[:-2]) @ dx
    ctrl.reset()
    u = ctrl.step(y, ctrl.references_at_operating_point(), dt=1e-3)
    K = ctrl.blocks[0].K[0][:, : model.n_states]
    np.testing.assert_allclose(u, ctrl.u0 - K @ dx, rtol=1e-9, atol=1e-12 * np.abs(ctrl.u0).max())


# ------------------------------------------------------------------- (7) loader and gains
def _write(tmp_path: Path, damping) -> Path:
    import yaml

    doc = {"line": copy.deepcopy(FILM)}
    doc["line"]["web"]["damping"] = damping
    path = tmp_path / "line.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


@pytest.mark.parametrize("value,problem", [
    (-1.0, "must not be negative"),
    (float("nan"), "must be finite"),
    (float("inf"), "must be finite"),
    ("10", "must be a number"),
    (True, "must be a number"),
    (1e-13, "must be 0 or between 1e-12 and 1e14 N s"),
    (1e15, "must be 0 or between 1e-12 and 1e14 N s"),
    (1e7, "relaxation time c/(E A) = 166.7 s"),  # E A = 6e4 N: above 100 s
])
def test_loader_refuses_bad_damping(tmp_path, value, problem):
    path = _write(tmp_path, value)
    with pytest.raises(LineFileError) as info:
        load_line(path)
    text = str(info.value)
    assert text.startswith(f"{path}: line.web.damping: ") and problem in text, text


def test_loader_reads_damping_and_the_gain_file_knows_it(tmp_path):
    from tensionctl.design import PISettings, design_controller, load_gains, write_gains
    from tensionctl.design.gains import GainFileError

    line = load_line(_write(tmp_path, 60.0))
    assert line.web.damping == 60.0 and line.web.relaxation_time == pytest.approx(1e-3)
    assert load_line(_write(tmp_path, 0)).web.damping == 0.0
    ctrl = design_controller(PISettings(name="pi"), line)
    path = write_gains([ctrl], line, tmp_path / "gains.yaml")
    assert load_gains(path, line).name == "pi"
    for other in (build(FILM), line.replace(web=type(line.web)(**{**vars(line.web), "damping": 70.0}))):
        with pytest.raises(GainFileError, match="web.damping"):
            load_gains(path, other)
