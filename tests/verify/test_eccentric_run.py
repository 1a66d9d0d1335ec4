"""Runs with an eccentric unwind (:mod:`tensionctl.eccentric`, the ``eccentric-roll`` scenario):
both engines alike, the ripple metric against its definition, the nonlinear ripple against the
linear closed loop's frequency response from the equivalent disturbances (an independent
reference: python-control's interconnection of the exact linear model and the controller), the
ripple proportional to the eccentricity, a dancer's attenuation against the same line with a
fixed idler, and the batched kernel's refusal."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import control
import numpy as np
import pytest

from tensionctl import linearize
from tensionctl import signals as sig
from tensionctl.design import design_controller, load_design
from tensionctl.eccentric import EccentricRoll
from tensionctl.verify import Scenario, simulate, simulate_linear
from tensionctl.verify.batch import BatchUnsupported, batch_unsupported, run_batched
from tensionctl.verify.batch_setup import bulk_unsupported
from tensionctl.verify.eccentric_metrics import harmonic_amplitude, revolution_window
from tensionctl.verify.scenarios import builtin_scenario, find_scenario

DESIGNS = Path(__file__).resolve().parents[2] / "designs"


@pytest.fixture(scope="module")
def dancer():
    d = load_design(DESIGNS / "opp-film-dancer.yaml")
    return d, design_controller(d.controller("pi"), d.line)


@pytest.fixture(scope="module")
def fixed():
    d = load_design(DESIGNS / "opp-film-4roll.yaml")
    return d, design_controller(d.controller("pi"), d.line)


def ripple_reference(line, ctrl, ecc: EccentricRoll, omega: float) -> dict[str, float]:
    """Each span's tension amplitude (N) at ``omega`` (rad/s) from the linear closed loop: the
    exact linear model with one more input, the eccentricity's equivalent disturbance to first
    order in ``e`` (the web speed ``ω e sin(θ + φ)`` into the spans' rows where the roll's speed
    enters them, and the torque ``± t e sin(θ + φ)`` of the tension's moment arm on the roll: the
    unwind's span pulls it forward, the rewind's back),
    discretised by ZOH for a sampled controller and closed with the controller's
    ``as_statespace()`` by python-control's ``interconnect``."""
    model = linearize(line)
    A, B = model.A.toarray(), model.B.toarray()
    states = list(model.states)
    iv = states.index(sig.speed(ecc.roller))
    tension_rows = np.array([sig.signal(s).kind is sig.SignalKind.TENSION for s in states])
    web_speed = np.where(tension_rows, A[:, iv], 0.0)
    cols = list(model.inputs + model.disturbances)
    unwind = line.roller_index(ecc.roller) == 0  # its span leaves it (t_down); the rewind's arrives (t_up)
    span = line.spans[0] if unwind else line.spans[-1]
    t0 = (1.0 if unwind else -1.0) * model.x_op[sig.tension(span.name)]
    b = ecc.eccentricity * (t0 * B[:, cols.index(sig.disturbance(ecc.roller))] + omega * web_speed)
    plant = control.ss(A, np.column_stack([B, b]), model._ss_output_matrix(), 0, inputs=cols + ["w_ecc"],
                       outputs=list(model.ss_outputs), states=states)
    K = ctrl.as_statespace()
    if K.isdtime(strict=True):
        plant = control.c2d(plant, K.dt, "zoh")
    refs = [n for n in K.input_labels if sig.signal(n).kind.is_reference]
    measured = [n for n in K.input_labels if n not in refs]
    outs = [sig.tension(s.name) for s in line.spans]
    closed = control.interconnect(
        [plant, K], inplist=refs + ["w_ecc"], inputs=refs + ["w_ecc"], outlist=outs, outputs=outs,
        ignore_outputs=[y for y in plant.output_labels if y not in measured and y not in outs],
        ignore_inputs=list(model.disturbances))
    s = np.exp(1j * omega * closed.dt) if closed.isdtime(strict=True) else 1j * omega
    g = np.asarray(closed(s))[:, -1]
    return {sp.name: float(abs(g[k])) for k, sp in enumerate(line.spans)}


def test_the_harmonic_fit_recovers_a_known_ripple():
    t = np.arange(0.0, 10.0, 1e-3)
    w = 14.0 * (1 + 0.003 * t)  # a rotation speeding up, as an emptying unwind's
    theta = np.cumsum(w) * 1e-3
    rng = np.random.default_rng(2)
    y = 14.0 + 0.05 * t + 0.3 * np.sin(theta + 0.7) + 0.02 * np.sin(7.3 * theta) + 1e-3 * rng.standard_normal(t.size)
    a, b, turns = revolution_window(t, theta)
    assert turns == int((theta[-1] - theta[np.searchsorted(t, 5.0)]) // (2 * math.pi))
    assert b == t.size and abs((theta[-1] - theta[a]) - 2 * math.pi * turns) <= w[-1] * 1e-3
    assert harmonic_amplitude(t[a:b], y[a:b], theta[a:b]) == pytest.approx(0.3, rel=2e-3)
    assert revolution_window(t[:100], theta[:100])[2] == 0  # not one revolution in the second half


def test_both_engines_give_the_same_eccentric_run(dancer):
    d, ctrl = dancer
    sc = Scenario("ecc", 2.0, eccentric=EccentricRoll("unwind", 3e-4, 1.1))
    a = simulate(d.line, ctrl, sc, engine="python")
    b = simulate(d.line, ctrl, sc, engine="compiled")
    assert (a.meta["engine"], b.meta["engine"]) == ("python", "compiled") and a.status == b.status == "ok"
    assert set(a.signals) == set(b.signals) and "theta_unwind" in a.signals
    for name in a.signals:
        scale = np.abs(a[name]).max()
        tol = 1e-6 if name.startswith("e_") else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)
    assert a.eccentric.keys() == b.eccentric.keys() == {"s1", "s2", "s3"}
    for span in a.eccentric:
        assert b.eccentric[span]["ripple_N"] == pytest.approx(a.eccentric[span]["ripple_N"], rel=1e-8)
    # the angle integrates ω = v/R of the roll's mean surface speed
    th, v, R = a["theta_unwind"], a["v_unwind"], a["R_unwind"]
    np.testing.assert_allclose(np.diff(th), 0.5 * (v[1:] / R[1:] + v[:-1] / R[:-1]) * 1e-3, rtol=1e-5)


def test_both_engines_give_the_same_eccentric_run_under_the_lqr(dancer):
    d, _ = dancer
    lqr = design_controller(d.controller("lqr"), d.line)
    sc = Scenario("ecc", 1.0, eccentric=EccentricRoll("unwind", 3e-4, 0.0))
    a = simulate(d.line, lqr, sc, engine="python")
    b = simulate(d.line, lqr, sc, engine="compiled")
    for name in a.signals:
        scale = np.abs(a[name]).max()
        tol = 1e-6 if name.startswith("e_") else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)


@pytest.mark.parametrize("roll", ["unwind", "rewind"])
@pytest.mark.parametrize("which", ["fixed", "dancer"])
def test_the_ripple_is_the_linear_closed_loops_response_and_grows_with_e(which, roll, request):
    d, ctrl = request.getfixturevalue(which)
    per_e = []
    for e in (5e-5, 2e-4):
        sc = Scenario("ecc", 10.0, eccentric=EccentricRoll(roll, e, 0.4))
        r = simulate(d.line, ctrl, sc, engine="compiled")
        assert r.status == "ok"
        omega = 2 * math.pi * r.eccentric["s1"]["rotation_hz"]
        R = next(x for x in d.line.rolls if x.name == roll).radius
        v = r[sig.speed(roll)][0]
        assert omega == pytest.approx(v / R, rel=0.02)  # ω = v/R, R changes by 1 % in 10 s
        ref = ripple_reference(d.line, ctrl, sc.eccentric, omega)
        for span, m in r.eccentric.items():
            assert m["revolutions"] >= 10
            assert m["ripple_N"] == pytest.approx(ref[span], rel=0.02), span  # measured: 0.04-0.9 %
            base = d.line.spans[d.line.span_index(span)].tension or r[sig.tension(span)][0]
            assert m["ripple_pct"] == pytest.approx(100 * m["ripple_N"] / base, rel=1e-3)
        per_e.append(np.array([m["ripple_N"] / e for m in r.eccentric.values()]))
    np.testing.assert_allclose(per_e[1], per_e[0], rtol=1e-3)  # ∝ e (measured: 2e-6)


def test_the_dancer_attenuates_the_ripple(dancer, fixed):
    """The same OPP line, its idler on a weight-loaded dancer or fixed, with a 0.2 mm eccentric
    unwind (the built-in scenario): the dancer cuts the ripple of the unwind zone's span s1 and of
    the rewind zone's s3 several-fold; the linear references say the same."""
    out = {}
    for name, (d, ctrl) in (("dancer", dancer), ("fixed", fixed)):
        sc = builtin_scenario("eccentric-roll", d.line)
        assert sc.eccentric.eccentricity == 2e-4
        r = simulate(d.line, ctrl, sc, engine="compiled")
        ref = ripple_reference(d.line, ctrl, sc.eccentric, 2 * math.pi * r.eccentric["s1"]["rotation_hz"])
        out[name] = (r.eccentric, ref)
    for span in ("s1", "s3"):
        ratio = out["fixed"][0][span]["ripple_N"] / out["dancer"][0][span]["ripple_N"]
        assert ratio > 4, span  # measured: 7.0 (s1), 8.5 (s3)
        assert ratio == pytest.approx(out["fixed"][1][span] / out["dancer"][1][span], rel=0.02)


def test_the_builtin_scenario_by_name_and_the_result_file(dancer, tmp_path):
    import json

    d, ctrl = dancer
    sc = find_scenario("eccentric-roll", d.line, duration=3.0)
    assert sc.eccentric is not None and sc.duration == 3.0
    r = simulate(d.line, ctrl, sc)
    _, meta = r.save(tmp_path)
    saved = json.loads(meta.read_text())
    assert saved["eccentric"]["s1"]["ripple_N"] == pytest.approx(r.eccentric["s1"]["ripple_N"], rel=1e-12)
    assert saved["units"]["theta_unwind"] == "rad"
    round_run = simulate(d.line, ctrl, builtin_scenario("setpoint-step", d.line, 1.0))
    assert round_run.eccentric == {} and "theta_unwind" not in round_run.signals


def test_the_linear_run_refuses_an_eccentric_roll(fixed):
    d, ctrl = fixed
    with pytest.raises(ValueError, match="eccentric roll"):
        simulate_linear(d.line, ctrl, Scenario("ecc", 1.0, eccentric=EccentricRoll("unwind", 1e-4)))


def test_the_batched_kernel_refuses_an_eccentric_run(fixed):
    d, ctrl = fixed
    sc = Scenario("ecc", 1.0, eccentric=EccentricRoll("unwind", 1e-4))
    assert batch_unsupported(d.line, ctrl) is None  # the line itself it runs
    assert "eccentric" in batch_unsupported(d.line, ctrl, sc)
    assert "eccentric" in bulk_unsupported(d.line, sc)
    with pytest.raises(BatchUnsupported, match="eccentric"):
        run_batched([d.line, d.line], ctrl, sc)


def test_the_requirement_fails_a_ripple_the_run_does_not_hold(dancer):
    from tensionctl.forms import ModelForm
    from tensionctl.studies.check import CheckRow, _judge_eccentric
    from tensionctl.verify.envelope import envelope_from, envelope_points
    from tensionctl.verify.requirements import EccentricRollRequirements

    d, ctrl = dancer
    sc = Scenario("ecc", 10.0, eccentric=EccentricRoll("unwind", 2e-4))
    worst = max(m["ripple_pct"] for m in simulate(d.line, ctrl, sc).eccentric.values())
    points = envelope_points(d.line, envelope_from(None))[:1]
    form = ModelForm.of(d.line)
    for limit, fails in ((2 * worst, 0), (0.5 * worst, 1)):
        row = CheckRow("f", ctrl.name, "pi", form.material.value, True, 0, 0, 0, "")
        _judge_eccentric(row, ctrl, form, points, EccentricRollRequirements(ripple_pct=limit), sc)
        assert len(row.failures) == fails, row.failures
        assert row.ripple_pct == pytest.approx(worst, rel=1e-9) and row.ripple_span == "s1"
        assert row.as_dict()["eccentric_ripple_pct"] == pytest.approx(worst, rel=1e-9)
    if fails:
        assert "tension ripple" in row.failures[0] and "s1" in row.failures[0]


def test_the_requirement_names_its_scenario_field(dancer):
    from tensionctl.errors import LineError
    from tensionctl.studies.check import _eccentric_scenario
    from tensionctl.verify.requirements import requirements_from

    d, _ = dancer
    raw = [{"name": "plain", "duration": 2.0},
           {"name": "runout", "duration": 4.0, "eccentric_roll": {"roller": "unwind", "eccentricity": 1e-4}}]
    design = dataclasses.replace(d, scenarios=raw)

    def with_req(req):
        return dataclasses.replace(design, requirements={"eccentric_roll": req})

    assert _eccentric_scenario(with_req({"ripple_pct": 1.0}), requirements_from(with_req({"ripple_pct": 1.0}))).name \
        == "runout"  # the file's first with an eccentric roll
    for name, words in (("plain", "has no eccentric_roll"), ("nope", "no scenario 'nope'")):
        dd = with_req({"ripple_pct": 1.0, "scenario": name})
        with pytest.raises(LineError, match=words) as info:
            _eccentric_scenario(dd, requirements_from(dd))
        assert info.value.path == "requirements.eccentric_roll.scenario"
    bare = dataclasses.replace(d, scenarios=None, requirements={"eccentric_roll": {"ripple_pct": 1.0}})
    assert _eccentric_scenario(bare, requirements_from(bare)).name == "eccentric-roll"  # the built-in
    with pytest.raises(LineError, match="ripple_pct"):
        requirements_from(with_req({"ripple_pct": -1.0}))


def test_simulate_prints_the_ripple(tmp_path):
    from lines import cli_runner
    from tensionctl.cli import cli

    res = cli_runner().invoke(cli, ["simulate", str(DESIGNS / "opp-film-dancer.yaml"), "--controller", "pi",
                                     "--scenario", "eccentric-roll", "--duration", "4", "-o", str(tmp_path)])
    assert res.exit_code == 0, res.output + res.stderr
    assert "eccentric unwind: e = 0.2 mm" in res.output and "ripple %" in res.output
    bad = tmp_path / "bad.yaml"
    text = (DESIGNS / "opp-film-dancer.yaml").read_text()
    bad.write_text(text.replace("scenarios:\n", "scenarios:\n  - {name: bad, duration: 2.0, eccentric_roll: "
                                "{roller: lead, eccentricity: 1.0e-4}}\n", 1))
    res = cli_runner().invoke(cli, ["simulate", str(bad), "--controller", "pi", "--scenario", "bad"])
    assert res.exit_code == 2 and "scenarios[0].eccentric_roll.roller" in res.stderr and "not a roll" in res.stderr


def test_both_engines_give_the_same_eccentric_run_under_a_state_space_controller(fixed):
    from tensionctl.design import StateSpaceController

    d, _ = fixed
    ss = StateSpaceController.from_controller(design_controller(d.controller("lqr"), d.line))
    sc = Scenario("ecc", 1.0, eccentric=EccentricRoll("unwind", 3e-4, 2.0))
    a = simulate(d.line, ss, sc, engine="python")
    b = simulate(d.line, ss, sc, engine="compiled")
    assert (a.meta["engine"], b.meta["engine"]) == ("python", "compiled")
    for name in a.signals:
        scale = np.abs(a[name]).max()
        tol = 1e-6 if name.startswith("e_") else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)


def test_a_sweep_runs_an_eccentric_scenario_one_line_at_a_time(tmp_path):
    import yaml

    from tensionctl.errors import LineFileError
    from tensionctl.studies.montecarlo import load_sweep_design, run_sweep

    data = yaml.safe_load((DESIGNS / "opp-film-4roll.yaml").read_text(encoding="utf-8"))
    data["uncertainty"] = {"web": {"youngs_modulus": {"relative": 0.2}}}
    data["scenarios"] = [{"name": "ecc", "duration": 2.0, "eccentric_roll": {"roller": "unwind", "eccentricity": 2e-4}},
                         {"name": "plain", "duration": 2.0, "tension_steps": [{"span": "s1", "time": 0.5, "size": 1.0}]}]
    path = tmp_path / "film-ecc.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    sd = load_sweep_design(path)
    res = run_sweep(sd, "pi", tmp_path / "sweep", workers=0, samples=3, seed=1, scenarios=("ecc", "plain"), chunk=3,
                    summary=False)
    assert set(res.table["ecc.engine"]) == {"compiled"}  # the one-run path, not the batched kernel
    assert set(res.table["plain.engine"]) == {"batched"}
    with pytest.raises(LineFileError, match="eccentric"):
        run_sweep(sd, "pi", tmp_path / "refused", workers=0, samples=3, seed=1, scenarios=("ecc",), chunk=3,
                  engine="batched", summary=False)
