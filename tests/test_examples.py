"""The shipped examples run and say what they claim: examples/interconnect.py closes a PI and an
LQR around the plant's python-control system by signal name, with no warning, and the closed
loop has tensionctl's own loop model's eigenvalues."""

from __future__ import annotations

import runpy
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from tensionctl import linearize, load_design

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "interconnect.py"
FILM = ROOT / "designs" / "opp-film-4roll.yaml"  # controllers pi, pi-hookean, lqr, mpc; 1 ms
WINDER = ROOT / "designs" / "winder-3motor.yaml"  # idlers in two zones


@pytest.fixture(scope="module")
def example():
    return runpy.run_path(str(EXAMPLE))


@pytest.fixture(scope="module")
def damped(tmp_path_factory) -> Path:
    """The film line on a Kelvin-Voigt web (relaxation time c / (E A) = 1 ms): a load cell reads
    t_e + c λ̇/λ, not the tension state, so the plant's tension outputs have speed entries."""
    data = yaml.safe_load(FILM.read_text(encoding="utf-8"))
    web = load_design(FILM).line.web  # the file may write the modulus with a unit
    data["line"]["web"]["damping"] = 1e-3 * web.youngs_modulus * web.width * web.thickness
    path = tmp_path_factory.mktemp("damped") / "film-damped.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.parametrize("continuous", [False, True], ids=["sampled", "continuous"])
@pytest.mark.parametrize("design, controller", [(FILM, "pi"), (FILM, "lqr"), (WINDER, "pi"), (WINDER, "lqr"),
                                                ("damped", "pi"), ("damped", "lqr")],
                         ids=["film-pi", "film-lqr", "winder-pi", "winder-lqr", "damped-pi", "damped-lqr"])
def test_interconnect_equals_the_loop_model(example, damped, design, controller, continuous):
    design = damped if design == "damped" else design
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an unconnected signal is a python-control UserWarning
        err, closed = example["compare"](design, controller, continuous)
    assert closed.isdtime(strict=True) is not continuous
    assert all(n.startswith(("r_t_", "r_v", "d_")) for n in closed.input_labels), closed.input_labels
    assert err < 1e-9, err  # relative to max(1, |λ|)
    # and the loop really is closed: stable, as tensionctl's margins say of these designs
    ev = np.linalg.eigvals(np.asarray(closed.A, float))
    assert (np.all(np.abs(ev) < 1.0) if not continuous else np.all(ev.real < 0)), ev


def test_matching_pairs_close_eigenvalues(example):
    a = np.array([1.0, 1.0 + 1e-9, -2.0 + 3.0j, -2.0 - 3.0j])
    b = a[[3, 1, 0, 2]] + 1e-12
    x, y = example["matched_eigenvalues"](a, b)
    np.testing.assert_allclose(x, y - 1e-12, atol=1e-15)
    assert example["compare"].__doc__


def test_plant_outputs_what_controllers_measure(damped):
    """model.ss keeps its outputs and names first and adds every other span tension and roller
    speed, each row as the sensor reads it (on a damped web, not the state)."""
    for path in (FILM, damped):
        line = load_design(path).line
        for model in (linearize(line), linearize(line, scaled=True)):
            ss = model.ss
            n = len(model.outputs)
            assert ss.output_labels[:n] == list(model.outputs)
            want = {f"t_{s.name}" for s in line.spans} | {f"v_{r.name}" for r in line.rollers}
            assert set(ss.output_labels) == want and len(ss.output_labels) == len(want)
            np.testing.assert_array_equal(ss.C[:n], model.C.toarray())
            np.testing.assert_array_equal(ss.C[n:], model.measurement_matrix(ss.output_labels[n:]))
            assert not np.any(ss.D)
            dss = model.discretize(1e-3).ss
            assert dss.output_labels == ss.output_labels
            np.testing.assert_array_equal(dss.C, ss.C)
    # the damped load cell: the added t_s2 row has speed entries (c/L of the span), the elastic one a 1
    elastic, viscous = linearize(load_design(FILM).line).ss, linearize(load_design(damped).line).ss
    k = elastic.output_labels.index("t_s2")
    assert np.count_nonzero(elastic.C[k]) == 1 and np.count_nonzero(viscous.C[k]) > 1
