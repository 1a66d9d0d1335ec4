"""The exact form against central differences of the plant, the seed form, and itself
under a change of variables; block-tridiagonal structure; discretisation."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from lines import FILM, build, numeric_jacobian
from tensionctl import NonlinearPlant, load_line
from tensionctl.linear import compare_forms, linearize
from tensionctl.scaling import scaled_parameters

DESIGNS = sorted((Path(__file__).resolve().parents[2] / "designs").glob("*.yaml"))


def test_designs_found():
    assert len(DESIGNS) >= 4


def _tv_rhs(plant: NonlinearPlant, model, u0):
    """ż in the model's (tension, speed) coordinates, radius frozen, via the plant's rhs."""
    line = plant.line
    t_idx = {f"t_{s.name}": j for j, s in enumerate(line.spans)}

    def f(z):
        x = plant.x0.copy()
        for k, name in enumerate(model.states):
            if name in t_idx:
                x[plant.n_rollers + t_idx[name]] = plant.law.stretch(z[k])
            else:  # a speed, or a carriage's position or speed: a plant state as it is
                x[plant.state_index(name)] = z[k]
        dx = plant.rhs(0.0, x, u0)
        out = np.empty(len(model.states))
        for k, name in enumerate(model.states):
            if name in t_idx:
                j = t_idx[name]
                out[k] = plant.law.stiffness(x[plant.n_rollers + j]) * dx[plant.n_rollers + j]  # ṫ = t'(λ) λ̇
            else:
                out[k] = dx[plant.state_index(name)]
        return out

    return f


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
@pytest.mark.parametrize("law", ["neo-hookean", "hookean"])
def test_exact_form_matches_central_differences_of_the_plant(path, law):
    line = load_line(path)
    model = linearize(line, "exact", material=law)
    plant = NonlinearPlant(line, material=law)
    z0 = np.array([model.x_op[s] for s in model.states])
    jn = numeric_jacobian(_tv_rhs(plant, model, plant.u0), z0, rel=1e-6)
    A = model.A.toarray()
    scale = np.abs(A).max(axis=1, keepdims=True)
    np.testing.assert_allclose(A / scale, jn / scale, atol=1e-6, rtol=0)
    # input matrix: one column per driven roller, η R / J; then per actuated carriage η / m
    Bu = model.B.toarray()[:, : len(model.inputs)]
    carriages = {c.name: c for c in line.carriages if c.actuated}
    for k, name in enumerate(model.inputs):
        element = name[2:]
        if element in carriages:
            row = model.states.index(f"xdot_{element}")
            expected = carriages[element].force_gain / carriages[element].mass
        else:
            i = line.roller_index(element)
            row = model.states.index(f"v_{element}")
            expected = line.rollers[i].torque_gain * line.rollers[i].radius / line.roll_inertia(i)
        assert Bu[row, k] == pytest.approx(expected, rel=1e-14)
        assert np.count_nonzero(Bu[:, k]) == 1


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
def test_seed_and_exact_differ_only_in_the_dropped_xi_term(path):
    line = load_line(path).replace(transport="kinematic")  # the seed form is kinematic by definition
    cmp = compare_forms(line)
    par = scaled_parameters(line)
    rows = {(e.row, e.column) for e in cmp.entries}
    first, last = line.rollers[0].name, line.rollers[-1].name
    assert rows <= {(f"v_{first}", f"v_{first}"), (f"v_{last}", f"v_{last}")}
    # MODEL.md: the seed drops ± 2 τ β ξ ṽ / φ on the velocity diagonal (divided by M = τψ)
    for e in cmp.entries:
        p = par.rollers[e.row[2:]]
        sign = 1.0 if e.row == f"v_{first}" else -1.0
        dropped = sign * 2 * p.tau * p.beta / p.phi * p.xi * p.v_tilde / (p.tau * p.psi)
        assert e.exact - e.seed == pytest.approx(dropped, rel=1e-9)
    assert cmp.B_norm_rel < 1e-14


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
@pytest.mark.parametrize("form", ["exact", "seed"])
def test_scaling_is_a_change_of_variables(path, form):
    line = load_line(path)
    a = np.sort_complex(linearize(line, form, scaled=True).eigenvalues())
    b = np.sort_complex(linearize(line, form, scaled=False).eigenvalues())
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(a).max())


def _zone_index(model):
    idx = {}
    for k, (name, z) in enumerate(model.zones.items()):
        for s in z.states:
            idx[s] = k
    return np.array([idx[s] for s in model.states])


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
@pytest.mark.parametrize("form", ["exact", "seed"])
def test_block_tridiagonal_structure(path, form):
    line = load_line(path).replace(transport="kinematic")
    model = linearize(line, form)
    zi = _zone_index(model)
    r, c = model.A.nonzero()
    assert np.all(np.abs(zi[r] - zi[c]) <= 1), "coupling between non-neighbouring zones"
    for name, z in model.zones.items():
        k = list(model.zones).index(name)
        assert all(abs(list(model.zones).index(o) - k) == 1 for o in z.A)
        # the blocks reassemble the sparse matrix
        rows = [model.states.index(s) for s in z.states]
        np.testing.assert_array_equal(model.C_full.toarray()[np.ix_(rows, rows)], z.C)


def test_mass_balance_couples_tension_across_the_master_and_nothing_else():
    """Web entering the span after the master carries the stretch of the span before it."""
    line = build(FILM, transport="mass-balance")
    model = linearize(line, "exact")
    zi = _zone_index(model)
    r, c = model.A.nonzero()
    far = {(model.states[i], model.states[j]) for i, j in zip(r, c) if abs(zi[i] - zi[j]) > 1}
    assert far == {("t_s3", "t_s2")}


def test_sparse_storage_and_named_state_space(film):
    model = linearize(film)
    assert model.A.format == "csr"
    ss = model.ss
    assert isinstance(ss, control.StateSpace)
    assert ss.state_labels == list(model.states)
    assert ss.input_labels == ["u_unwind", "u_lead", "u_rewind", "d_unwind", "d_idler1", "d_lead", "d_rewind"]
    # the load cells and driven speeds, then what else a controller may measure (issue 18)
    assert ss.output_labels == ["t_s1", "t_s3", "v_unwind", "v_lead", "v_rewind", "t_s2", "v_idler1"]
    np.testing.assert_array_equal(ss.A, model.A.toarray())


def test_zero_order_hold_matches_scipy(film):
    model = linearize(film, scaled=True)
    Ts = 1e-3
    dm = model.discretize(Ts)
    Ad, Bd, *_ = scipy.signal.cont2discrete(
        (model.A.toarray(), model.B.toarray(), model.C.toarray(), model.D), Ts, method="zoh"
    )
    np.testing.assert_allclose(dm.Ad, Ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(dm.Bd, Bd, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(dm.Ad, scipy.linalg.expm(model.A.toarray() * Ts), rtol=1e-12, atol=1e-15)
    assert dm.ss.dt == Ts and dm.ss.state_labels == list(model.states)


@pytest.mark.parametrize("Ts", [0, -1e-3, float("nan"), float("inf"), True])
def test_bad_sample_time_is_refused(film, Ts):
    with pytest.raises(ValueError, match="Ts must be a positive sample time"):
        linearize(film).discretize(Ts)


def test_bad_form_material_and_radius(film):
    from tensionctl import LineError

    with pytest.raises(ValueError, match="unknown form 'full'"):
        linearize(film, form="full")
    with pytest.raises(ValueError, match="unknown material 'rubber'"):
        linearize(film, material="rubber")
    with pytest.raises(LineError, match=r"radius 0.01 m outside \[core 0.04 m"):
        linearize(film, radius={"unwind": 0.01})
    with pytest.raises(LineError, match="only the unwind and rewind"):
        linearize(film, radius={"lead": 0.05})
    with pytest.raises(LineError, match="no roller 'nope'"):
        linearize(film, radius={"nope": 0.05})


def test_radius_changes_the_roll_blocks_only(film):
    small = linearize(film, "seed", scaled=True, radius={"unwind": 0.045})
    big = linearize(film, "seed", scaled=True)
    assert small.zones["unwind"].M[-1, -1] < big.zones["unwind"].M[-1, -1]  # τψ grows with the roll
    np.testing.assert_array_equal(small.zones["rewind"].C, big.zones["rewind"].C)


def test_material_choice_changes_only_kappa(nonwoven):
    nh = linearize(nonwoven, "seed", material="neo-hookean", scaled=True)
    hk = linearize(nonwoven, "seed", material="hookean", scaled=True)
    diff = nh.C_full.toarray() != hk.C_full.toarray()
    rows = {nh.states[i] for i in np.nonzero(diff)[0]}
    assert rows == {s for s in nh.states if s.startswith("t_")}
    # at 75 % strain the Hookean κ̄* is far from κ̄ (the paper's point)
    k_nh = nh.zones["pull1"].C[0, 1]
    k_hk = hk.zones["pull1"].C[0, 1]
    assert (k_hk - k_nh) / k_nh > 0.3
