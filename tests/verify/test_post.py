"""The compiled post-processing of a run's record (:mod:`tensionctl._kernels_post`) against the
numpy code it replaces, to the bit: the transpose, the span tensions (from one row per state) against
:meth:`NonlinearPlant.tensions` (every law, span model, elastic and damped webs, carriages) and
the elastodynamic term against :func:`elastodynamic_term` (numpy's gradient)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tensionctl import NonlinearPlant
from tensionctl.design import load_design
from tensionctl.verify.result import elastodynamic_coefficient, elastodynamic_term

pytest.importorskip("numba")  # a dependency; this names the failure if it is missing
from tensionctl._kernels_post import elastodynamic_into, rows_into, tensions_into  # noqa: E402

DESIGNS = sorted((Path(__file__).parents[2] / "designs").glob("*.yaml"))


def _record(plant: NonlinearPlant, n: int, seed: int) -> np.ndarray:
    """``n`` states around the operating point, one row each, with slack spans among them."""
    rng = np.random.default_rng(seed)
    X = plant.x0 * (1 + 1e-3 * rng.standard_normal((n, plant.n_states)))
    lam = X[:, plant.n_rollers:plant.n_rollers + plant.n_spans]
    lam[rng.random(lam.shape) < 0.05] = 0.999  # the law's zero branch (and a damped web's)
    return X


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
@pytest.mark.parametrize("material", ["neo-hookean", "hookean"])
@pytest.mark.parametrize("transport", ["kinematic", "mass-balance"])
@pytest.mark.parametrize("relaxation", [0.0, 0.02], ids=["elastic", "damped"])
def test_tensions_and_rows_equal_numpy(path, material, transport, relaxation):
    line = load_design(path).line
    if relaxation:  # a Kelvin-Voigt web, relaxation time c/(E A) = 20 ms
        web = line.web
        line = line.replace(web=type(web)(**{**vars(web), "damping": relaxation * web.youngs_modulus * web.area}))
    plant = NonlinearPlant(line, material=material, transport=transport)
    X = _record(plant, 300, 5)
    last = 257  # samples past it are not read
    out = np.full((plant.n_spans, last + 3), np.nan)
    tensions_into(np.ascontiguousarray(X.T), last, plant.kernel_arrays(), np.empty(plant.n_states), out)
    np.testing.assert_array_equal(out[:, :last], plant.tensions(X[:last]).T)
    assert np.isnan(out[:, last:]).all()
    rows = np.full((plant.n_states, last), np.nan)
    rows_into(X, last, rows)
    np.testing.assert_array_equal(rows, X[:last].T)


@pytest.mark.parametrize("path", DESIGNS[:3], ids=lambda p: p.stem)
@pytest.mark.parametrize("last", [3, 4, 1000])
def test_elastodynamic_term_equals_numpy(path, last):
    line = load_design(path).line
    plant = NonlinearPlant(line)
    X = _record(plant, last + 5, 11)
    nr, ns = plant.n_rollers, plant.n_spans
    lam = np.ascontiguousarray(X[:, nr:nr + ns].T)
    dlam = np.random.default_rng(2).standard_normal((ns, last + 5))
    dt = 1e-3
    out = np.empty((ns, last))
    elastodynamic_into(lam, dlam, last, dt, elastodynamic_coefficient(line), out)
    ref = elastodynamic_term(line, lam[:, :last], dlam[:, :last], dt)
    np.testing.assert_array_equal(out, ref)
    assert np.abs(ref).max() > 0


@pytest.mark.parametrize("stem,relaxation", [("opp-film-4roll", 0.0), ("opp-film-spring-dancer", 0.02),
                                             ("festoon-accumulator", 0.0)])
def test_a_compiled_runs_rows_equal_the_numpy_post_processing(monkeypatch, stem, relaxation):
    """The simulator's ``_rows`` after a compiled run (the compiled post-processing) and the same
    record through the numpy path: every row to the bit (states, tensions, elastodynamic term,
    inputs, references), on an elastic line, a damped web with a carriage and a festoon."""
    import sys

    from tensionctl.design import design_controller
    from tensionctl.verify import builtin_scenario, simulate

    sim = sys.modules["tensionctl.verify.simulate"]
    design = load_design(next(p for p in DESIGNS if p.stem == stem))
    line = design.line
    if relaxation:
        web = line.web
        line = line.replace(web=type(web)(**{**vars(web), "damping": relaxation * web.youngs_modulus * web.area}))
    ctrl = design_controller(next(s for s in design.controllers if s.method.value == "pi"), design.line)
    runs = []
    real = sim._result
    monkeypatch.setattr(sim, "_result", lambda run, *a: runs.append(run) or real(run, *a))
    res = simulate(line, ctrl, builtin_scenario("setpoint-step", line, duration=1.5))
    (run,) = runs
    assert res.meta["engine"] == "compiled" and run.kernel_plant is not None and run.last > 1000
    compiled = sim._rows(run)
    run.kernel_plant = None
    for a, b in zip(compiled, sim._rows(run)):
        np.testing.assert_array_equal(a, b)
