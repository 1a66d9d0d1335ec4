"""The batched kernel (tensionctl._kernels_batch through tensionctl.verify.batch) against the
single-run compiled simulator, run by run: the same metrics (to 1e-12 relative), status and
first slack/saturation times on lines that differ in every parameter the sweep varies, on
both laws and span models, with noise and a load-cell filter, a saturating design, slack and
a diverging run; and its refusals of what it does not model."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tensionctl.design import load_design
from tensionctl.design.gains import design_controller
from tensionctl.design.settings import PISettings
from tensionctl.line import Transport
from tensionctl.materials import MaterialKind
from tensionctl.verify.batch import BatchUnsupported, Status, batch_unsupported, run_batched, run_one
from tensionctl.verify.scenarios import Scenario, Step, builtin_scenario

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture(scope="module")
def film():
    d = load_design(DESIGN)
    return d.line, design_controller(d.controller("pi"), d.line)


def _perturbed(line, rng: np.random.Generator, n: int) -> list:
    """``n`` lines with every parameter the sweep varies drawn at random (rolls core to full)."""
    out = []
    for _ in range(n):
        f = lambda s: 1.0 + s * rng.uniform(-1.0, 1.0)  # noqa: E731
        web = dataclasses.replace(line.web, youngs_modulus=line.web.youngs_modulus * f(0.3),
                                  width=line.web.width * f(0.05), thickness=line.web.thickness * f(0.05),
                                  density=line.web.density * f(0.2))
        rollers = []
        for r in line.rollers:
            changes = {"friction": r.friction * f(0.5), "inertia": r.inertia * f(0.3)}
            if r.is_driven:
                changes["torque_gain"] = (r.torque_gain or 1.0) * f(0.2)
            if r.is_roll:
                changes["radius"] = r.core_radius + rng.uniform(0.0, 1.0) * (r.full_radius - r.core_radius)
            rollers.append(dataclasses.replace(r, **changes))
        spans = tuple(dataclasses.replace(s, length=s.length * f(0.1)) for s in line.spans)
        out.append(line.replace(web=web, rollers=tuple(rollers), spans=spans, speed=line.speed * f(0.5),
                                wound_tension=rng.uniform(0.0, 5.0)))
    return out


def _same(batched, single) -> None:
    assert batched.status is single.status
    for t in ("slack_time", "saturation_time", "diverged_time"):
        a, b = getattr(batched, t), getattr(single, t)
        assert (math.isnan(a) and math.isnan(b)) or a == b, t
    assert batched.saturated_steps == single.saturated_steps
    assert batched.metrics.keys() == single.metrics.keys()
    for zone, m in single.metrics.items():
        assert batched.metrics[zone].keys() == m.keys()
        for k, v in m.items():
            got = batched.metrics[zone][k]
            if math.isnan(v) or math.isinf(v):
                assert got == v or (math.isnan(got) and math.isnan(v)), (zone, k, got, v)
            else:
                assert got == pytest.approx(v, rel=1e-12, abs=1e-300), (zone, k, got, v)


def test_batched_runs_equal_single_runs_on_perturbed_lines(film):
    line, ctrl = film
    lines = _perturbed(line, np.random.default_rng(5), 12)
    sc = builtin_scenario("default", line, 1.5)  # the +5 % setpoint step at 1 s
    batched = run_batched(lines, ctrl, sc)
    assert {b.engine for b in batched} == {"batched"}
    for b, ln in zip(batched, lines):
        _same(b, run_one(ln, ctrl, sc))


def test_noise_per_run_load_cell_filter_and_a_speed_ramp(film):
    line, ctrl = film
    lines = _perturbed(line, np.random.default_rng(6), 4)
    sc = Scenario("noisy-ramp", 1.5, {"s1": (Step(0.3, 1.0),)}, speed_changes=(Step(0.8, 0.1),),
                  noise={"t": 0.02, "v": 1e-4}, seed=4, load_cell_filter=0.002)
    noise = [None, 0.0, 0.05, 0.3]  # the scenario's, none on the load cells, two others
    batched = run_batched(lines, ctrl, sc, noise=noise)
    for b, ln, sd in zip(batched, lines, noise):
        ref = sc if sd is None else Scenario(**{**sc.__dict__, "noise": {"t": sd, "v": 1e-4}})
        _same(b, run_one(ln, ctrl, ref))


@pytest.mark.parametrize("material, transport", [(MaterialKind.HOOKEAN, Transport.KINEMATIC),
                                                 (MaterialKind.NEO_HOOKEAN, Transport.KINEMATIC)])
def test_the_other_law_and_span_model(film, material, transport):
    line, _ = film
    other = line.replace(web=dataclasses.replace(line.web, material=material), transport=transport)
    ctrl = design_controller(PISettings(name="pi", sample_time=0.001, feedforward=False, schedule_points=3), other)
    lines = _perturbed(other, np.random.default_rng(7), 3)
    sc = builtin_scenario("setpoint-step", other, 1.5)
    for b, ln in zip(run_batched(lines, ctrl, sc), lines):
        _same(b, run_one(ln, ctrl, sc))


def test_saturation_slack_and_divergence(film):
    line, ctrl = film
    tight = design_controller(PISettings(name="tight", sample_time=0.001, torque_limits={"unwind": 0.98, "rewind": 0.66}), line)
    sc = builtin_scenario("default", line, 1.5)

    def gain(f):
        return line.replace(rollers=tuple(dataclasses.replace(r, torque_gain=(r.torque_gain or 1.0) * f)
                                          if r.name == "lead" else r for r in line.rollers))

    sat = run_batched([line, gain(1.5)], tight, sc)
    refs = [run_one(ln, tight, sc) for ln in (line, gain(1.5))]
    assert refs[0].saturated_steps > 0  # the case saturates
    for b, r in zip(sat, refs):
        _same(b, r)
    lines = [gain(300.0), gain(1e5), line]  # slack, diverged (its first sample), as designed
    out = run_batched(lines, ctrl, sc)
    assert [o.status for o in out] == [Status.SLACK, Status.DIVERGED, Status.OK]
    assert out[1].engine != "batched"  # a diverged run's metrics come from the one-run path
    for b, ln in zip(out, lines):
        _same(b, run_one(ln, ctrl, sc))


def test_refuses_what_it_does_not_model(film):
    line, _ = film
    d = load_design(DESIGN)
    lqr = design_controller(d.controller("lqr"), line)
    assert "runs the cascaded PI only" in batch_unsupported(line, lqr)
    with pytest.raises(BatchUnsupported, match="cascaded PI only"):
        run_batched([line], lqr, builtin_scenario("default", line, 0.1))
    pi = design_controller(d.controller("pi"), line)
    damped = line.replace(web=dataclasses.replace(line.web, damping=1.0))
    assert "damped" in batch_unsupported(damped, pi)
    with pytest.raises(BatchUnsupported, match="damped"):
        run_batched([line, damped], pi, builtin_scenario("default", line, 0.1))


def test_refuses_a_line_with_carriages_and_the_one_run_path_takes_it():
    d = load_design(DESIGN.parent / "opp-film-dancer.yaml")
    assert d.line.carriages  # the dancer
    pi = design_controller(d.controller("pi"), d.line)
    why = batch_unsupported(d.line, pi)
    assert "carriages" in why
    sc = builtin_scenario("setpoint-step", d.line, 0.2)
    with pytest.raises(BatchUnsupported, match="carriages"):
        run_batched([d.line], pi, sc)
    assert run_one(d.line, pi, sc).status is Status.OK


def _far_apart(line, n: int) -> list:
    """``n`` lines that differ strongly from their neighbours: every other one slow, soft and
    light, the others fast, stiff and heavy (modulus x0.5 / x2, speed x0.4 / x2.5, friction x0.2 /
    x3, inertia x0.6 / x1.6, rolls at their cores / near full), each nudged a little further."""
    out = []
    for k in range(n):
        lo = k % 2 == 0
        f = (0.5 if lo else 2.0) * (1.0 + 0.01 * k)
        web = dataclasses.replace(line.web, youngs_modulus=line.web.youngs_modulus * f)
        rollers = []
        for r in line.rollers:
            ch = {"friction": r.friction * (0.2 if lo else 3.0), "inertia": r.inertia * (0.6 if lo else 1.6)}
            if r.is_roll:
                ch["radius"] = r.core_radius + (0.05 if lo else 0.9) * (r.full_radius - r.core_radius)
            rollers.append(dataclasses.replace(r, **ch))
        out.append(line.replace(web=web, rollers=tuple(rollers), speed=line.speed * (0.4 if lo else 2.5)))
    return out


def test_each_run_of_a_mixed_batch_is_its_own_line_in_any_order(film):
    """A batch of lines far apart from their neighbours: each run equals its own line's single
    run, whichever order the batch is in (a run given its neighbour's parameters, memory or
    windows would match the neighbour instead).  The scenario's tiny speed step (1e-9 m/s) is a
    change on the slow lines and none on the fast ones (changes are relative to the speed), so
    the batch is split into two kernel calls by its windows, which must go back in place."""
    line, ctrl = film
    lines = _far_apart(line, 6)
    sc = Scenario("mixed", 1.2, {"s1": (Step(0.2, 1.0),)}, speed_changes=(Step(0.7, 1e-9),))
    singles = [run_one(ln, ctrl, sc) for ln in lines]
    iae = [s.metrics[z]["iae"] for s in singles for z in s.metrics]
    assert max(iae) > 1.5 * min(iae)  # the runs differ: a swap would show
    slow, fast = singles[0], singles[1]  # the speed step is measured on the slow lines only
    assert not math.isnan(next(iter(slow.metrics.values()))["ramp_deviation_pct"])
    assert math.isnan(next(iter(fast.metrics.values()))["ramp_deviation_pct"])
    for order in (list(range(6)), list(range(6))[::-1], [3, 0, 5, 1, 4, 2]):
        out = run_batched([lines[i] for i in order], ctrl, sc)
        assert {o.engine for o in out} == {"batched"}
        for o, i in zip(out, order):
            _same(o, singles[i])


def test_refuses_a_line_element_with_a_field_it_does_not_model(film):
    """A field the model gains later (here an eccentric unwind, a roller class with one more
    field) is refused by name when it is set, on any line of a batch, and batched when left at
    its default."""
    from tensionctl.line import Roller
    from tensionctl.verify.batch_setup import bulk_unsupported, unmodelled

    @dataclasses.dataclass(frozen=True)
    class EccentricRoller(Roller):
        eccentricity: float = 0.0

    line, ctrl = film
    unwind = line.rollers[0]
    fields = {f.name: getattr(unwind, f.name) for f in dataclasses.fields(Roller)}
    off = line.replace(rollers=(EccentricRoller(**fields, eccentricity=1e-3),) + line.rollers[1:])
    centred = line.replace(rollers=(EccentricRoller(**fields),) + line.rollers[1:])
    assert unmodelled(off) == "rollers[0].eccentricity" and unmodelled(centred) is None
    assert "rollers[0].eccentricity" in batch_unsupported(off, ctrl)
    assert "rollers[0].eccentricity" in bulk_unsupported(off)
    sc = builtin_scenario("default", line, 0.2)
    with pytest.raises(BatchUnsupported, match="eccentricity"):
        run_batched([centred, off], ctrl, sc)
    assert run_batched([centred], ctrl, sc)[0].engine == "batched"


def test_refuses_lines_that_differ_in_what_the_runs_of_a_call_share(film):
    line, ctrl = film
    sc = builtin_scenario("default", line, 0.2)
    cored = line.replace(rollers=(dataclasses.replace(line.rollers[0], core_radius=line.rollers[0].core_radius * 0.9),)
                         + line.rollers[1:])
    with pytest.raises(BatchUnsupported, match="cores"):
        run_batched([line, cored], ctrl, sc)
    hookean = line.replace(web=dataclasses.replace(line.web, material=MaterialKind.HOOKEAN))
    with pytest.raises(BatchUnsupported, match="plant form"):
        run_batched([line, hookean], ctrl, sc)
