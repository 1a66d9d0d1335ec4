"""Carriages on lines nobody tuned: the benchmark's generated film lines with a dancer put on a
random zone (seeded), held at a position or spring-loaded, with random mass, damping, geometry
and load.  The equations against finite differences and the compiled kernel, the operating point
against its balance, and the designed PI's closed loop: the eigenvalue verdict against the nonlinear plant's
behaviour after a torque step; both engines alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import tensionctl as tc
from tensionctl.analysis.loops import loop_report
from tensionctl.carriage import Carriage
from tensionctl.design.settings import PISettings
from tensionctl.studies.bench import generated_line
from tensionctl.verify.scenarios import Scenario, Step
from tensionctl.verify.simulate import simulate

CASES = [(5, 0, True), (7, 1, False), (9, 2, True), (6, 3, False)]


def _dancer_line(n_spans: int, seed: int, held: bool) -> tc.Line:
    rng = np.random.default_rng(seed)
    base = generated_line(n_spans)
    op = tc.operating_point(base)
    zones = [z for z in base.zones if z.setpoint_span is not None and len(z.spans) >= 2]
    z = zones[int(rng.integers(len(zones)))]
    names = [base.spans[j].name for j in z.spans]
    g = float(rng.uniform(0.5, 1.0))
    load = g * sum(op.tension[n] for n in names)
    common = dict(name="dancer", spans=tuple(names), mass=float(rng.uniform(0.5, 5.0)),
                  damping=float(rng.uniform(2.0, 40.0)), stroke=(-0.05, 0.05), geometry=g)
    spans = list(base.spans)
    if held:  # the load sets the tension: the zone gives up its setpoint
        spans[z.setpoint_span] = dataclasses.replace(spans[z.setpoint_span], tension=None)
        c = Carriage(preload=float(load * rng.uniform(0.8, 1.2)), position=0.0, **common)
    else:  # a spring-loaded dancer resting a few millimetres out
        k = float(rng.uniform(200.0, 2000.0))
        c = Carriage(preload=load + k * float(rng.uniform(-0.01, 0.01)), stiffness=k, **common)
    return base.replace(spans=tuple(spans), carriages=(c,))


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0]}span-seed{c[1]}-{'held' if c[2] else 'spring'}")
def line(request):
    return _dancer_line(*request.param)


def test_the_equations_agree_with_finite_differences_and_the_kernel(line):
    from numba import njit

    from tensionctl import _kernels as K

    for transport in ("mass-balance", "kinematic"):
        p = tc.NonlinearPlant(line, transport=transport)
        rng = np.random.default_rng(7)
        x = p.x0 * (1 + 1e-4 * rng.standard_normal(p.n_states))
        x[p.state_index("x_dancer")] += 0.003
        x[p.state_index("xdot_dancer")] = 0.02
        J = p.jacobian(0.0, x, p.u0)
        fd = np.empty_like(J)
        for k in range(p.n_states):
            h = 1e-7 * max(1.0, abs(x[k]))
            e = np.zeros(p.n_states)
            e[k] = h
            fd[:, k] = (p.rhs(0.0, x + e, p.u0) - p.rhs(0.0, x - e, p.u0)) / (2 * h)
        assert np.all(np.abs(J - fd) <= 1e-6 * (np.abs(fd).max(axis=1, keepdims=True) + 1e-300))

        @njit
        def rhs(x, tau, P, tens, out):
            K.rhs_into(x, tau, P, tens, out)

        out, tens = np.zeros(p.n_states), np.zeros(p.n_spans)
        rhs(x, p.kernel_loads(p.u0), p.kernel_arrays(), tens, out)  # torques, then carriage forces
        ref = p.rhs(0.0, x, p.u0)
        # to rounding: the kernel multiplies by 1/L and 1/J where the numpy plant divides (0d5a4c5),
        # the tolerance of the plant kernel's test on every shipped design (test_compiled)
        np.testing.assert_allclose(out, ref, rtol=1e-13, atol=64 * np.finfo(float).eps * np.abs(ref).max())


def test_the_operating_point_balances_the_load(line):
    p = tc.NonlinearPlant(line)
    c = line.carriages[0]
    x0 = p.x0[p.state_index("x_dancer")]
    total = sum(p.tensions(p.x0)[line.span_index(n)] for n in c.spans)
    assert abs(c.geometry * total - (c.preload - c.stiffness * x0)) <= 1e-12 * c.preload
    assert c.stroke[0] < x0 < c.stroke[1]
    assert abs(p.rhs(0.0, p.x0, p.u0)[p.state_index("xdot_dancer")]) <= 1e-11 * c.preload / c.mass


def test_the_loops_verdict_is_what_the_nonlinear_plant_does(line):
    """The designed PI's closed loop judged two ways that share no code: the eigenvalues of the
    sampled linear loop (loop_report.stable), and the nonlinear plant after a torque kick: a
    stable loop's dancer settles (and a held one returns to its setpoint), an unstable one's
    swings grow.  The zone-at-a-time PI left 2 of these 4 lines unstable (spectral radius 1.0001
    and 1.0007, the dancer downstream of the master); the default design now re-tunes those on the
    whole line (``coupling: auto``, tests/design/test_pi_sequential.py), and either verdict is held
    to the plant's own behaviour here."""
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    rep = loop_report(pi, line)
    if rep.stable:  # the frequency search's margins exist and are positive on both laws
        for law in ("neo-hookean", "hookean"):
            for a in loop_report(pi, line, law).actuators:
                assert a.margins.gain_margin_db > 0 and a.margins.phase_margin_deg > 0, (law, a.input)
    roller = line.rollers[line.zones[0].roller].name
    run = simulate(line, pi, Scenario("kick", 30.0, torque_disturbances={roller: (Step(0.5, 0.02),)}))
    c = line.carriages[0]
    x = np.asarray(run.signals["x_dancer"])
    t = run.time
    x_end = c.position if c.position is not None else x[-1]
    early = np.abs(x[(t > 1.0) & (t < 5.0)] - x_end).max()
    late = np.abs(x[t > 26.0] - x_end).max()
    if rep.stable:
        assert run.status == "ok" and late < 0.2 * early, (early, late)
        assert run.carriages["dancer"]["mass_residual"] < 1e-6
    else:  # its swings grow (or the run leaves the physical range)
        assert np.ptp(x[t > 26.0]) > np.ptp(x[(t > 1.0) & (t < 5.0)]) or run.status != "ok"


def test_both_engines_run_the_dancer_alike(line):
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    roller = line.rollers[line.zones[0].roller].name
    sc = Scenario("kick", 2.0, torque_disturbances={roller: (Step(0.5, 0.02),)})
    a, b = (np.asarray(simulate(line, pi, sc, engine=e).signals["x_dancer"]) for e in ("compiled", "python"))
    assert np.abs(a - b).max() <= 1e-9 * (np.abs(b).max() + 1e-12)
