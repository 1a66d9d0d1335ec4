"""tensionctl's structured singular value (:mod:`tensionctl.analysis.ssv`) against slycot's ab13md
(directly, and through python-control's ``disk_margins``), the bounds that hold for every
matrix, the pruned sweep over frequencies against the brute-force one, and the MIMO disk margin
of :mod:`tensionctl.analysis.loops` (``ssv``; the unstructured ``bound`` only as the fallback).

Tolerances.  On random matrices ``μ_D`` and ab13md agree to ``SLYCOT_RTOL = 1e-6`` relative
(measured at most 3e-9).  On the shipped designs' ``S - I/2`` ab13md stops early where the
singular values cluster (``S ≈ 0`` at low frequency: all of them near 1/2), up to 1.3e-6 above
tensionctl's value, which is then certified (lower bound within ``ssv.RTOL = 1e-8``): there the
check is one-sided (tensionctl never above ab13md by more than its own ``2 · ssv.RTOL``, below it
only with a certificate, and within the 1e-4 asked of it either way; measured: disk margins
within 3e-8).  A weaker optimiser fails the two-sided check: on the random matrices of 4 to 12
blocks the Perron scaling alone is 0.4 % to 8 % above ab13md, one Newton step up to 4.5 %, and
σ_max (the old unstructured bound) 2 % to 29 %
(:func:`test_the_comparison_catches_a_weakened_optimiser`; also run with the Newton iterations
capped at 0 and at 2: 19 of these 33 tests fail).  Where ab13md is not run, matrices
are built so that ``μ_D`` is known exactly (scalings of a matrix, block-triangular matrices,
normal matrices) or checked against ``max ρ(Q M)`` over diagonal unitary ``Q`` (``μ`` itself:
equal to ``μ_D`` for up to three blocks).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from tensionctl import design_controller, load_design
from tensionctl.analysis import loops, ssv
from tensionctl.analysis.loops import _grid, _mimo_response, input_loop, loop_model

slycot = pytest.importorskip("slycot")

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))
SLYCOT_RTOL = 1e-6
TARGET_RTOL = 1e-4


def _ab13md(M: np.ndarray) -> float:
    m = M.shape[0]
    return float(slycot.ab13md(np.asarray(M, complex), np.ones(m, int), 2 * np.ones(m, int))[0])


def _check_against_ab13md(M: np.ndarray, tag) -> None:
    """tensionctl's ``μ_D`` is not above ab13md's bound (beyond its own tolerance); below it by
    more than ``SLYCOT_RTOL`` only with a certificate (then ab13md is the loose one)."""
    r = ssv.mu_bound(M)
    ref = _ab13md(M)
    assert r.value <= ref * (1 + 2 * ssv.RTOL), (tag, r.value, ref)
    assert r.value >= ref * (1 - TARGET_RTOL), (tag, r.value, ref)
    if r.value < ref * (1 - SLYCOT_RTOL):
        assert r.converged and r.value - r.lower <= ssv.RTOL * r.value, (tag, r, ref)


def _random(rng, m: int) -> np.ndarray:
    return rng.standard_normal((m, m)) + 1j * rng.standard_normal((m, m))


def _sigma(M: np.ndarray) -> float:
    return float(np.linalg.norm(M, 2))


def _rho(M: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(M)).max())


def _random_set(seed: int = 11, per_size: int = 4):
    rng = np.random.default_rng(seed)
    return [_random(rng, m) for m in range(1, 13) for _ in range(per_size)]


# --- against slycot ----------------------------------------------------------------------------

@pytest.mark.parametrize("m", range(1, 13))
def test_random_matrices_match_ab13md(m):
    rng = np.random.default_rng(100 + m)
    for _ in range(5):
        M = _random(rng, m)
        r = ssv.mu_bound(M)
        ref = _ab13md(M)
        assert r.value == pytest.approx(ref, rel=SLYCOT_RTOL), (m, r)
        assert r.converged, r
        assert r.lower <= r.value and r.value - r.lower <= ssv.RTOL * r.value
        assert r.lower <= ref * (1 + 1e-12)  # the certificate is a lower bound on anyone's μ_D
        d = r.scaling
        assert _sigma(d[:, None] * M / d[None, :]) == pytest.approx(r.value, rel=1e-12)  # attained


def _disk_margin(L, w) -> float:
    """``1 / max μ(S - I/2)`` over ``w`` by :func:`ssv.mu_max`, ``S = (I + L)⁻¹`` (dense)."""
    S = np.linalg.inv(np.eye(L.ninputs) + _mimo_response(L, w))
    return 1.0 / ssv.mu_max(S - 0.5 * np.eye(L.ninputs)).value


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
def test_shipped_designs_match_python_control_disk_margins(path):
    """Every controller of every shipped design, on the design's own line: the disk margin of the
    loop broken at the plant inputs (tensionctl's μ) against python-control's ``disk_margins``
    (slycot's ab13md at every grid point), and ``μ`` of ``S - I/2`` against ab13md point by point
    on every 20th grid point (the matrices the margin is made of)."""
    spec = load_design(path)
    for settings in spec.controllers:
        ctrl = design_controller(settings, spec.line)
        lm = loop_model(ctrl, disturbances=False)
        L, w = input_loop(lm), _grid(lm)
        dm = _disk_margin(L, w)
        ref = loops._ssv_disk_margin(L, w)
        assert ref is not None
        assert ref * (1 - 2 * ssv.RTOL) <= dm <= ref * (1 + TARGET_RTOL), (ctrl.name, dm, ref)
        S = np.linalg.inv(np.eye(L.ninputs) + _mimo_response(L, w[::20]))
        for wk, Mk in zip(w[::20], S - 0.5 * np.eye(L.ninputs)):
            _check_against_ab13md(Mk, (ctrl.name, wk))


def test_the_comparison_catches_a_weakened_optimiser():
    """The tolerance above has teeth: stopping at the Perron scaling (no Newton step) or after one
    Newton step, or keeping σ_max (the old bound), misses ab13md by far more than SLYCOT_RTOL
    (measured: up to 7.7 %, 4.5 % and 29 %)."""
    mats = [M for M in _random_set(seed=5) if M.shape[0] >= 4]
    refs = np.array([_ab13md(M) for M in mats])
    perron = np.array([ssv.mu_bound(M, maxiter=0).value for M in mats])
    one_step = np.array([ssv.mu_bound(M, maxiter=1).value for M in mats])
    sigma = np.array([_sigma(M) for M in mats])
    full = np.array([ssv.mu_bound(M).value for M in mats])
    assert np.max(np.abs(full / refs - 1)) <= SLYCOT_RTOL
    assert np.max(perron / refs - 1) > 1e3 * SLYCOT_RTOL
    assert np.max(one_step / refs - 1) > 100 * SLYCOT_RTOL
    assert np.min(sigma / refs - 1) > 100 * SLYCOT_RTOL and np.median(sigma / refs - 1) > 0.05


# --- bounds that always hold -------------------------------------------------------------------

def _structured(rng):
    """Matrices with known structure: diagonal, triangular, rank one, Hermitian, unitary, a
    permutation times a diagonal, with zero rows and columns, and nearly decoupled."""
    out = []
    for m in (2, 3, 5, 8):
        out.append(np.diag(_random(rng, m).diagonal()))
        out.append(np.triu(_random(rng, m)))
        u, v = _random(rng, m)[:, 0], _random(rng, m)[:, 0]
        out.append(np.outer(u, v))
        H = _random(rng, m)
        out.append(H + H.conj().T)
        out.append(np.linalg.qr(_random(rng, m))[0])
        out.append(np.roll(np.diag(_random(rng, m).diagonal()), 1, axis=1))
        Z = _random(rng, m)
        Z[0, :] = 0.0
        Z[:, -1] = 0.0
        out.append(Z)
        out.append(np.diag(np.linspace(1, 2, m)) + 1e-9 * _random(rng, m))
    return out


def test_bounds_hold():
    rng = np.random.default_rng(3)
    for M in _random_set(seed=3) + _structured(rng):
        r = ssv.mu_bound(M)
        lower = max(_rho(M), float(np.abs(np.diagonal(M)).max()))
        assert lower <= r.value * (1 + 1e-9), (M.shape, lower, r.value)
        assert r.lower <= r.value
        assert r.value <= _sigma(M) * (1 + 1e-12), (M.shape, r.value, _sigma(M))


def test_scalar_is_the_modulus():
    for z in (0.0, 3.0, -2.5 + 1.5j, 1e-300, 1e300):
        r = ssv.mu_bound(np.array([[z]]))
        assert r.value == abs(z) and r.converged


def test_normal_and_block_triangular_matrices_are_exact():
    rng = np.random.default_rng(8)
    for m in (2, 4, 7):
        H = _random(rng, m)
        N = H + H.conj().T  # normal: σ_max = ρ, so μ_D = ρ
        assert ssv.mu_bound(N).value == pytest.approx(_rho(N), rel=1e-9)
        T = np.triu(_random(rng, m))  # triangular: the infimum is max |T_ii| (D → 0 or ∞)
        r = ssv.mu_bound(T)
        assert r.value == pytest.approx(float(np.abs(T.diagonal()).max()), rel=1e-9)
        assert r.converged
    A, B = _random(rng, 3), _random(rng, 4)  # block upper triangular: the larger block's μ_D
    K = np.block([[A, _random(rng, 3)[:, :3] @ np.ones((3, 4))], [np.zeros((4, 3)), B]])
    want = max(ssv.mu_bound(A).value, ssv.mu_bound(B).value)
    assert ssv.mu_bound(K).value == pytest.approx(want, rel=1e-8)


def _mu_lower(M: np.ndarray, rng) -> float:
    """``max ρ(Q M)`` over diagonal unitary ``Q`` (= μ for scalar complex blocks; the first phase
    fixed at 0): a grid over the phases, then Nelder-Mead from the best few points."""
    m = M.shape[0]
    if m == 1:
        return abs(M[0, 0])

    def rho(th):
        q = np.exp(1j * np.r_[0.0, th])
        return _rho(q[:, None] * M)

    grid = np.linspace(0, 2 * np.pi, 73)[:-1]
    pts = np.stack(np.meshgrid(*([grid] * (m - 1)), indexing="ij"), axis=-1).reshape(-1, m - 1)
    q = np.exp(1j * np.hstack([np.zeros((len(pts), 1)), pts]))
    vals = np.abs(np.linalg.eigvals(q[:, :, None] * M[None])).max(axis=1)
    best = 0.0
    for k in np.argsort(vals)[-4:]:
        res = minimize(lambda th: -rho(th), pts[k], method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000})
        best = max(best, -res.fun, vals[k])
    return best


@pytest.mark.parametrize("m", [2, 3])
def test_up_to_three_blocks_mu_equals_the_scaling_bound(m):
    """``μ = μ_D`` for up to three scalar complex blocks: the D-scaling bound meets ``max ρ(Q M)``
    (computed independently, by search over the phases of ``Q``)."""
    rng = np.random.default_rng(40 + m)
    for _ in range(6):
        M = _random(rng, m)
        mu_d = ssv.mu_bound(M).value
        mu = _mu_lower(M, rng)
        assert mu <= mu_d * (1 + 1e-9)
        assert mu == pytest.approx(mu_d, rel=1e-7)


def test_badly_scaled_matrix_recovers_the_unscaled_value():
    """``M = D₀ N D₀⁻¹`` with ``D₀`` spanning 8 decades: σ_max(M) overstates μ by ~10⁷, μ_D(M) is
    μ_D(N) (the infimum over D does not see D₀), as ab13md finds it on ``N`` (on ``M`` itself
    ab13md stops at 2.4 times that: its own starting scaling does not undo ``D₀``)."""
    rng = np.random.default_rng(21)
    N = _random(rng, 6)
    d0 = np.logspace(-4, 4, 6)
    M = d0[:, None] * N / d0[None, :]
    mu_n, mu_m = ssv.mu_bound(N), ssv.mu_bound(M)
    assert _sigma(M) > 1e6 * mu_n.value
    assert mu_m.value == pytest.approx(mu_n.value, rel=1e-8)
    assert mu_m.converged
    assert mu_m.value == pytest.approx(_ab13md(N), rel=SLYCOT_RTOL)


# --- stacks: the pruned sweep ------------------------------------------------------------------

def _response_stack(rng, m: int = 4, n: int = 10, F: int = 120) -> np.ndarray:
    """``C (jωI - A)⁻¹ B + D`` on a log grid: a frequency response with resonances, as ``S - I/2``."""
    A = rng.standard_normal((n, n))
    A -= (np.abs(np.linalg.eigvals(A)).max() + 0.3) * np.eye(n)  # stable
    A += np.diag(rng.standard_normal(n)) * 0.1
    B, C = rng.standard_normal((n, m)), rng.standard_normal((m, n))
    D = 0.3 * _random(rng, m)
    w = np.geomspace(0.01, 100, F)
    return np.stack([C @ np.linalg.solve(1j * wk * np.eye(n) - A, B) + D for wk in w])


def _design_stack(path: Path, name: str) -> np.ndarray:
    spec = load_design(path)
    settings = next(s for s in spec.controllers if s.name == name)
    lm = loop_model(design_controller(settings, spec.line), disturbances=False)
    L = input_loop(lm)
    S = np.linalg.inv(np.eye(L.ninputs) + _mimo_response(L, _grid(lm)))
    return S - 0.5 * np.eye(L.ninputs)


@pytest.mark.parametrize("case", ["response", "process-line-lqr", "nonwoven-mpc"])
def test_pruned_max_equals_brute_force(case):
    if case == "response":
        M = _response_stack(np.random.default_rng(17))
    elif case == "process-line-lqr":
        M = _design_stack(ROOT / "designs" / "process-line-6span.yaml", "lqr")
    else:
        M = _design_stack(ROOT / "designs" / "nonwoven-large-strain.yaml", "mpc")
    brute = ssv.mu_values(M)
    got = ssv.mu_max(M)
    assert got.value == pytest.approx(brute.max(), rel=2 * ssv.RTOL)
    assert brute[got.index] == pytest.approx(brute.max(), rel=2 * ssv.RTOL)
    assert got.converged
    assert np.all(got.bounds >= brute * (1 - 2 * ssv.RTOL))  # every entry's bound is one
    assert got.optimised < len(M)
    if case != "response":  # S - I/2 of a design: a worst region, the rest pruned by the bounds
        assert got.optimised <= 0.05 * len(M)


def test_refinement_around_the_worst_point_finds_the_fine_grid_maximum():
    """A coarse stack (every 10th point) with a ``refine`` that hands back the fine points within
    10 of the worst: the fine grid's maximum, which the coarse points alone miss."""
    M = _design_stack(ROOT / "designs" / "opp-film-4roll.yaml", "pi")
    F, stride = len(M), 10
    coarse = np.r_[np.arange(0, F, stride), F - 1]
    order = list(coarse)

    def refine(k):
        new = [j for j in range(max(order[k] - stride, 0), min(order[k] + stride + 1, F)) if j not in order]
        order.extend(new)
        return M[new] if new else None

    brute = ssv.mu_values(M)
    alone = ssv.mu_max(M[coarse])
    got = ssv.mu_max(M[coarse], refine=refine)
    assert alone.value < brute.max() * (1 - 1e-6)  # the coarse points miss the peak ...
    assert got.value == pytest.approx(brute.max(), rel=2 * ssv.RTOL)  # ... the refinement finds it
    assert order[got.index] == int(np.argmax(brute))


def test_non_finite_data_is_refused():
    M = np.zeros((3, 2, 2), complex)
    M[1, 0, 1] = np.nan
    with pytest.raises(ValueError):
        ssv.mu_max(M)
    with pytest.raises(ValueError):
        ssv.mu_bound(M[1])
    with pytest.raises(ValueError):
        ssv.mu_max(M[[0, 2]], refine=lambda k: M[[1]])
    assert ssv.mu_max(M[[0, 2]]).value == 0.0


# --- the disk margins of tensionctl.analysis.loops -----------------------------------------------

@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
def test_loop_report_and_disk_margin_use_ssv(path):
    spec = load_design(path)
    for settings in spec.controllers:
        ctrl = design_controller(settings, spec.line)
        lm = loop_model(ctrl, disturbances=False)
        L, w = input_loop(lm), _grid(lm)
        dm, method = loops.disk_margin(L, w)
        assert method == "ssv"
        assert dm == pytest.approx(_disk_margin(L, w), rel=1e-12)
        rep = loops.loop_report(ctrl)
        assert rep.disk_method == "ssv"
        assert rep.disk_margin == pytest.approx(dm, rel=1e-7), ctrl.name


def test_the_unstructured_bound_is_the_fallback_where_mu_cannot_run(monkeypatch):
    M = np.zeros((3, 2, 2), complex)
    M[1, 0, 1] = np.nan
    assert loops._mu_worst(M + 0.5 * np.eye(2)) is None  # non-finite S: a pole on the grid
    assert loops._mu_worst(1.5 * np.eye(2)[None]) == pytest.approx(1.0)

    spec = load_design(ROOT / "designs" / "winder-3motor.yaml")
    ctrl = design_controller(next(s for s in spec.controllers if s.name == "lqr"), spec.line)
    lm = loop_model(ctrl, disturbances=False)
    L, w = input_loop(lm), _grid(lm)
    S = np.linalg.inv(np.eye(L.ninputs) + _mimo_response(L, w))
    bound = 1.0 / max(_sigma(Sk - 0.5 * np.eye(L.ninputs)) for Sk in S)
    ssv_dm = loops.loop_report(ctrl).disk_margin

    def refuse(*args, **kwargs):
        raise ValueError("non-finite")

    monkeypatch.setattr(loops, "mu_max", refuse)
    dm, method = loops.disk_margin(L, w)
    assert method == "bound" and dm == pytest.approx(bound, rel=1e-9)
    rep = loops.loop_report(ctrl)
    assert rep.disk_method == "bound" and rep.disk_margin == pytest.approx(bound, rel=1e-6)
    assert bound < 0.5 * ssv_dm  # the bound is what μ improves on: 0.22 against 1.06 here
    # the coarse-then-refined grid (long lines): the bound on its own subset, never below the full grid's
    sens = loops.InputSensitivity(lm)
    monkeypatch.setattr(loops, "_DISK_BUDGET", len(w) * sens.flops_per_frequency() / 8)
    rep = loops.loop_report(ctrl)
    assert rep.disk_method == "bound" and rep.disk_margin >= bound * (1 - 1e-6)
