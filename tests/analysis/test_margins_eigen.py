"""Loop-at-a-time gain and phase margins against an eigenvalue reference (no frequency response).

:func:`loop_report` (and the dense :func:`loop_margins` of :func:`actuator_loop`) find margins
by a crossing search on a frequency grid.  The reference (``tests/margin_reference.py``) finds
them from the closed-loop eigenvalues alone: a real gain ``k`` or a rotation ``e^{∓jφ}`` is
inserted at one plant input (every other loop closed), the closed-loop matrix
``[[A + B G Dk Cm, B G Ck], [Bk Cm, Ak]]`` is written out from the loop model, and the first
``k`` (up from 1 to +80 dB, down to -80 dB) or ``φ`` (0 to 180°) at which a pole leaves the
stability region is found by a fine scan and bisection.  It has no frequency axis, so it
cannot leave out a crossing at ``ω = 0`` or at the Nyquist point ``z = -1`` (where a sampled
loop is real and often negative: a gain margin there was reported as inf on every sampled PI
and LQR design before the fix).

Agreement: gain margin within ``GM_TOL_DB``; a reference beyond its ±80 dB scan agrees with a
reported margin beyond 80 dB (inf included); phase margin within ``PM_TOL_DEG``.  Margins are
compared only where the nominal loop is stable; the stability verdicts are compared always.

Coverage: every controller of every shipped design on both plant laws, and a dozen random
variations of the code-built lines of ``tests/lines.py`` under continuous and sampled PI,
sampled and continuous LQR and MPC (about 30 s of CPU on one core).
"""

from __future__ import annotations

import copy
import functools
import math
from pathlib import Path

import numpy as np
import pytest

import margin_reference as ref
from lines import FILM, FOIL, NONWOVEN, build
from tensionctl import design_controller, load_design
from tensionctl.analysis import loops
from tensionctl.analysis.loops import actuator_loop, loop_model, loop_report
from tensionctl.analysis.margins import loop_margins
from tensionctl.design.settings import LQRSettings, MPCSettings, PISettings, controller_settings
from tensionctl.materials import MaterialKind

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))
LAWS = (MaterialKind.NEO_HOOKEAN, MaterialKind.HOOKEAN)
GM_TOL_DB = 0.3
PM_TOL_DEG = 1.0


def _gm_agrees(got: float, want: float) -> bool:
    if math.isinf(want):  # stable over the whole scan: the reported margin must be beyond it too
        return got > ref.K_MAX_DB - GM_TOL_DB
    return abs(got - want) <= GM_TOL_DB


def _pm_agrees(got: float, want: float) -> bool:
    if math.isinf(want) or math.isinf(got):
        return got == want
    return abs(got - want) <= PM_TOL_DEG


def _fmt(x: float) -> str:
    return f"{x:8.3f}" if math.isfinite(x) else f"{x!s:>8}"


def _check(tag: str, lm, reported, signs=(-1,)) -> None:
    """Compare ``reported`` (per input: (stable, GM dB, PM deg)) with the eigenvalue reference."""
    rows = []
    for i, (stable, gm, pm) in enumerate(reported):
        e = ref.eigen_margins(lm, i, signs)
        assert stable == e.stable, f"{tag} {lm.inputs[i]}: reported stable={stable}, eigenvalues say {e.stable}"
        if not e.stable:
            continue
        if not (_gm_agrees(gm, e.gain_margin_db) and _pm_agrees(pm, e.phase_margin_deg)):
            rows.append(f"  {lm.inputs[i]:<12} GM {_fmt(gm)} vs {_fmt(e.gain_margin_db)} dB "
                        f"(up {_fmt(e.gain_margin_up_db)}, down {_fmt(e.gain_margin_down_db)})   "
                        f"PM {_fmt(pm)} vs {_fmt(e.phase_margin_deg)} deg")
    assert not rows, f"{tag}: margins (reported vs eigenvalue reference) disagree:\n" + "\n".join(rows)


def _check_report(tag: str, ctrl, line, law) -> None:
    rep = loop_report(ctrl, line, law)
    lm = loop_model(ctrl, line, law, disturbances=False)
    nominal = ref.EigenLoop(lm, 0).stable
    assert rep.stable == nominal, f"{tag}: loop_report stable={rep.stable}, eigenvalues say {nominal}"
    assert [a.input for a in rep.actuators] == list(lm.inputs)
    if not nominal:
        pytest.skip(f"{tag}: closed loop unstable (verdicts agree): no margins to compare")
    _check(tag, lm, [(a.margins.stable, a.margins.gain_margin_db, a.margins.phase_margin_deg)
                     for a in rep.actuators])


# --- the reference itself, on closed forms ---------------------------------------------------

def _static_loop(A, B, k, dt):
    """LoopModel of the plant (A, B, y = x) under the static feedback u = -k y (L = k P)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    return loops.LoopModel(A, B, np.eye(A.shape[0])[:1], np.zeros((0, 0)),
                           np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-k]]), dt, ("u",))


def test_reference_discrete_integrator_closed_form():
    # L(z) = k T / (z - 1): pole 1 - c k T; unstable for c k T > 2 (z = -1): GM = 20 log10(2 / kT);
    # crossover 2 sin(θ/2) = k T, PM = 90° - θ/2
    T, k = 0.01, 20.0
    e = ref.eigen_margins(_static_loop([[1.0]], [[T]], k, T), 0, signs=(-1, 1))
    assert e.gain_margin_db == pytest.approx(20 * math.log10(2 / (k * T)), abs=2 * ref.DB_TOL)
    assert math.isinf(e.gain_margin_down_db)
    theta = 2 * math.degrees(math.asin(k * T / 2))
    assert e.phase_margin_deg == pytest.approx(90 - theta / 2, abs=2 * ref.DEG_TOL)
    assert e.phase_margin_by_sign[0] == e.phase_margin_by_sign[1]


def test_reference_third_order_closed_form():
    # L = k / (s + 1)³: GM 20 log10(8 / k); |L| = 1 at ω² = k^(2/3) - 1, PM = 180° - 3 atan ω
    k = 4.0
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    e = ref.eigen_margins(_static_loop(A, B, k, None), 0)
    assert e.gain_margin_db == pytest.approx(20 * math.log10(8 / k), abs=2 * ref.DB_TOL)
    wc = math.sqrt(k ** (2 / 3) - 1)
    assert e.phase_margin_deg == pytest.approx(180 - 3 * math.degrees(math.atan(wc)), abs=2 * ref.DEG_TOL)


def test_reference_finds_a_window_between_samples():
    # stability distance dipping below zero only on (3.008, 3.018), between samples 0.05 apart
    def dist(p):
        p = np.asarray(p, float)
        return 0.1 * np.abs(p - 3.013) - 0.0005 + 0.2 * (p < 0.5)
    grid = np.arange(1, 101) * 0.05
    assert ref._first_unstable(dist, grid, float(dist(np.array([0.0]))[0]), 1e-6) == pytest.approx(3.008, abs=1e-5)


# --- shipped designs -------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _design(path: Path):
    return load_design(path)


@functools.lru_cache(maxsize=None)
def _controller(path: Path, name: str):
    spec = _design(path)
    (settings,) = [s for s in spec.controllers if s.name == name]
    return design_controller(settings, spec.line)


SHIPPED = [(path, s.name, law) for path in DESIGNS for s in _design(path).controllers for law in LAWS]


@pytest.mark.parametrize("path,name,law", SHIPPED,
                         ids=[f"{p.stem}-{n}-{law.value}" for p, n, law in SHIPPED])
def test_shipped_design_margins_match_eigenvalues(path, name, law):
    _check_report(f"{path.stem} {name} on {law.value}", _controller(path, name), _design(path).line, law)


DENSE = [("process-line-6span", "lqr", MaterialKind.NEO_HOOKEAN),
         ("winder-3motor", "mpc", MaterialKind.HOOKEAN),
         ("nonwoven-large-strain", "pi", MaterialKind.NEO_HOOKEAN)]


@pytest.mark.parametrize("stem,name,law", DENSE, ids=[f"{s}-{n}-{law.value}" for s, n, law in DENSE])
def test_dense_loop_margins_match_eigenvalues(stem, name, law):
    path = ROOT / "designs" / f"{stem}.yaml"
    lm = loop_model(_controller(path, name), _design(path).line, law, disturbances=False)
    reported = []
    for i in range(len(lm.inputs)):
        m = loop_margins(actuator_loop(lm, i))
        reported.append((m.stable, m.gain_margin_db, m.phase_margin_deg))
    _check(f"{stem} {name} on {law.value} (dense)", lm, reported, signs=(-1, 1))


# --- random lines ----------------------------------------------------------------------------

def _varied(base: dict, seed: int):
    """``base`` with speed, modulus, inertias, frictions, span lengths and tensions scaled by
    seeded log-uniform factors."""
    rng = np.random.default_rng(seed)

    def f(lo, hi):
        return float(np.exp(rng.uniform(math.log(lo), math.log(hi))))

    data = copy.deepcopy(base)
    data["speed"] *= f(0.5, 2.0)
    data["web"] = {**data["web"], "youngs_modulus": data["web"]["youngs_modulus"] * f(0.6, 1.6)}
    for r in data["rollers"]:
        r["inertia"] *= f(0.5, 2.0)
        r["friction"] *= f(0.5, 2.0)
    for s in data["spans"]:
        s["length"] *= f(0.7, 1.5)
        if "tension" in s:
            s["tension"] *= f(0.75, 1.35)
    data["name"] = f"{base['name']}-{seed}"
    return build(data)


CONTROLLERS = {
    "pi-continuous": PISettings(name="pi-c", sample_time=None, schedule_points=1),
    "pi-sampled": PISettings(name="pi", sample_time=0.001, schedule_points=1),
    "pi-sampled-hookean": controller_settings({"name": "pi-h", "method": "pi", "material": "hookean",
                                               "sample_time": 0.002, "schedule_points": 1}),
    "lqr-sampled": LQRSettings(name="lqr", sample_time=0.001, schedule_points=1),
    "lqr-continuous": LQRSettings(name="lqr-c", sample_time=None, schedule_points=1),
    "mpc": MPCSettings(name="mpc", sample_time=0.01, horizon=20, disturbance_gain=0.02, input_rate_weight=1.0),
}
NH, H = MaterialKind.NEO_HOOKEAN, MaterialKind.HOOKEAN
RANDOM = [  # (line, seed, controller, plant law)
    ("film", 1, "pi-continuous", NH),
    ("film", 2, "pi-sampled", H),
    ("film", 3, "lqr-sampled", NH),
    ("film", 4, "mpc", H),
    ("film", 5, "lqr-continuous", H),
    ("film", 6, "pi-sampled-hookean", NH),
    ("nonwoven", 7, "pi-continuous", H),
    ("nonwoven", 8, "pi-sampled", NH),
    ("nonwoven", 9, "lqr-sampled", H),
    ("nonwoven", 10, "mpc", NH),
    ("nonwoven", 11, "lqr-continuous", NH),
    ("nonwoven", 12, "pi-sampled-hookean", H),
]
BASES = {"film": FILM, "nonwoven": NONWOVEN}


@pytest.mark.parametrize("base,seed,kind,law", RANDOM,
                         ids=[f"{b}{s}-{k}-{law.value}" for b, s, k, law in RANDOM])
def test_random_line_margins_match_eigenvalues(base, seed, kind, law):
    line = _varied(BASES[base], seed)
    ctrl = design_controller(CONTROLLERS[kind], line)
    _check_report(f"{base} seed {seed} {kind} on {law.value}", ctrl, line, law)


FOIL_CASES = [(transport, kind) for transport in ("mass-balance", "kinematic") for kind in ("pi", "pi-continuous", "lqr", "mpc")]


@pytest.mark.parametrize("transport,kind", FOIL_CASES, ids=[f"foil-{t}-{k}" for t, k in FOIL_CASES])
def test_stiff_foil_line_margins_match_eigenvalues(transport, kind):
    """A line unlike the shipped ones (tests/lines.py FOIL: EA = 8.3e5 N, strong coupling through
    the web, small margins), with the default recipe of each method."""
    line = build(FOIL, transport=transport)
    settings = {"pi": PISettings(name="pi"), "pi-continuous": PISettings(name="pi", sample_time=None),
                "lqr": LQRSettings(name="lqr"), "mpc": MPCSettings(name="mpc")}[kind]
    _check_report(f"foil {transport} {kind}", design_controller(settings, line), line, MaterialKind.NEO_HOOKEAN)


# --- a tuned controller on a line nobody tuned for --------------------------------------------

def test_tuned_pi_on_a_generated_line_matches_eigenvalues_over_the_envelope():
    """A generated stiff line (tensionctl.studies._corpus, seed 0, line 0), its PI tuned by the tuner:
    at every envelope point the margins the tuner and check saw agree with the eigenvalue
    reference (which shares no frequency response with them)."""
    from tensionctl.studies._corpus import corpus_line
    from tensionctl.design import PISettings
    from tensionctl.forms import ModelForm
    from tensionctl.verify.envelope import envelope_from, envelope_points
    from tensionctl.verify.requirements import Requirements
    from tensionctl.studies.tune import tune_controller

    line = corpus_line(0, 0)
    req = Requirements(gain_margin_db=6.0, phase_margin_deg=35.0, disk_margin=0.1)
    points = envelope_points(line, envelope_from({"radii": 3}))
    form = ModelForm.of(line)
    res = tune_controller(PISettings(name="pi"), line, req, points, [form], max_evaluations=30)
    assert res.multipliers  # the tuner changed the recipe
    for p in points:
        _check_report(f"corpus-0-0 tuned pi at {p.label}", res.controller, p.line, form.material)
