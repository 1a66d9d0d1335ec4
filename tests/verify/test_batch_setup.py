"""The batched kernel's set-up of many lines at once (tensionctl.verify.batch_setup) against the
one-line path (NonlinearPlant, plan_run, kernel_arrays), line by line: the operating points,
inputs, plant arrays, Jacobians' stiffest rates and RK4 step counts equal to the last bit, on
random lines of both laws, both span models and both roll equations, a stiff variant that needs
several steps per sample, and the lines it leaves to the one-line path."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tensionctl.design import load_design
from tensionctl.line import RollEquation, Transport
from tensionctl.materials import MaterialKind
from tensionctl.studies.bench import generated_line
from tensionctl.verify import batch as vb
from tensionctl.verify.batch_setup import bulk_plans, bulk_unsupported
from tensionctl.verify.scenarios import builtin_scenario
from tensionctl.verify.simulate import MAX_STEPS, _stiffest_rate, plan_run

from test_batch import _perturbed

DESIGNS = Path(__file__).resolve().parents[2] / "designs"
FORMS = [(m, t, r) for m in MaterialKind for t in Transport for r in RollEquation]


def _lines(line, material, transport, roll_equation, n=16, seed=3, stiff=1.0):
    base = line.replace(web=dataclasses.replace(line.web, material=material,
                                                youngs_modulus=line.web.youngs_modulus * stiff),
                        transport=transport, roll_equation=roll_equation)
    return base, _perturbed(base, np.random.default_rng(seed), n)


def _check_equal(lines, sc, Ts=1e-3):
    first = plan_run(lines[0], sc, Ts)
    bp = bulk_plans(lines, sc, Ts, first.samples, MAX_STEPS)
    assert not bp.fallback.any()
    for b, ln in enumerate(lines):
        p = plan_run(ln, sc, Ts)
        a = p.plant.kernel_arrays()
        assert np.array_equal(bp.x0[:, b], p.plant.x0), b
        assert np.array_equal(bp.u0[:, b], p.plant.u0), b
        assert bp.rate[b] == _stiffest_rate(p.plant), b
        assert bp.substeps[b] == p.substeps, b
        for f in ("radius", "inertia", "friction", "gain", "length"):
            assert np.array_equal(getattr(bp, f)[:, b], getattr(a, f)), (b, f)
        for f in ("c_h", "k_rho", "stiffness", "lam_wound"):
            assert getattr(bp, f)[b] == getattr(a, f), (b, f)
        assert bp.stretch_limit[b] == p.plant.law.stretch(100 * max(s.tension for s in ln.spans if s.tension))
    return bp


@pytest.mark.parametrize("material, transport, roll_equation", FORMS)
def test_bulk_set_up_equals_the_one_line_path(material, transport, roll_equation):
    for line in (load_design(DESIGNS / "opp-film-4roll.yaml").line, generated_line(5)):
        base, lines = _lines(line, material, transport, roll_equation)
        assert bulk_unsupported(base) is None
        _check_equal(lines, builtin_scenario("default", base, 1.0))


def test_a_stiff_line_needs_several_steps_per_sample_and_they_agree():
    base, lines = _lines(generated_line(5), MaterialKind.NEO_HOOKEAN, Transport.MASS_BALANCE, RollEquation.MOMENTUM,
                         n=12, stiff=400.0)
    lines = [ln.replace(spans=tuple(dataclasses.replace(s, length=s.length * 0.1) for s in ln.spans)) for ln in lines]
    bp = _check_equal(lines, builtin_scenario("default", base, 0.5), Ts=2e-3)
    assert bp.substeps.min() > 1 and len(set(bp.substeps.tolist())) > 1  # several, and not all the same


def test_lines_near_the_step_cap_are_left_to_the_one_line_path():
    base, lines = _lines(generated_line(5), MaterialKind.NEO_HOOKEAN, Transport.MASS_BALANCE, RollEquation.MOMENTUM,
                         n=4)
    sc = builtin_scenario("default", base, 1.0)
    bp = bulk_plans(lines, sc, 1e-3, 1001, 999)  # 1000 steps needed, 999 allowed
    assert bp.fallback.all()


def test_what_it_leaves_to_the_one_line_path():
    upstream = load_design(DESIGNS / "foil-5span.yaml").line
    assert "upstream of its load cell" in bulk_unsupported(upstream)
    assert "carriages" in bulk_unsupported(load_design(DESIGNS / "opp-film-dancer.yaml").line)
    film = load_design(DESIGNS / "opp-film-4roll.yaml").line
    assert "damped" in bulk_unsupported(film.replace(web=dataclasses.replace(film.web, damping=1.0)))
    sc = builtin_scenario("default", film, 0.2)
    radii = dataclasses.replace(sc, radii={film.unwind.name: film.unwind.core_radius * 1.5})
    assert "radii" in bulk_unsupported(film, radii)


def test_batched_runs_are_the_same_either_way(monkeypatch):
    """run_batched through the bulk set-up and through one plan_run a line give the same summaries."""
    d = load_design(DESIGNS / "opp-film-4roll.yaml")
    from tensionctl.design.gains import design_controller

    ctrl = design_controller(d.controller("pi"), d.line)
    lines = _perturbed(d.line, np.random.default_rng(11), 6)
    sc = builtin_scenario("default", d.line, 0.6)
    bulk = vb.run_batched(lines, ctrl, sc)
    import tensionctl.verify.batch_setup as bs

    monkeypatch.setattr(bs, "bulk_unsupported", lambda line, scenario=None: "forced")
    one = vb.run_batched(lines, ctrl, sc)
    assert repr(bulk) == repr(one)  # to the last digit (nan included)
