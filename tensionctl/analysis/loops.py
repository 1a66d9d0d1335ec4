"""Closed loops of a controller around a line's linear model, and their margins.

The plant is the exact linear model of the line (the chosen material law, current radii) in
physical units, measured as its sensors read it (:meth:`LinearModel.measurement_matrix`: on a
damped web a load cell reads ``t_e + c λ̇/λ``, not the tension state t_e); sampled designs see its zero-order-hold discretisation (margins in discrete
time).  The controller is its linear form (:meth:`Controller.as_statespace`), references held.
The loop model itself (:class:`LoopModel`, :func:`loop_model`) is :mod:`.loop_model`'s, below this
module and :mod:`.sensitivity`; both names stay importable from here.

* :func:`closed_loop_poles`: every loop closed (margins of an unstable loop mean nothing).
* :func:`actuator_loop`: the SISO loop broken at one plant input with every other loop closed
  (loop-at-a-time margins).
* :func:`input_loop`: the MIMO loop broken at all plant inputs, ``L = -K P``.
* :func:`disk_margin`: balanced disk margin of the MIMO input loop, ``1 / max_ω μ(S - I/2)``
  with μ the structured singular value for one scalar complex block per input
  (:mod:`.ssv`, its D-scaling upper bound); the unstructured bound ``1 / max_ω σ_max(S - I/2)``
  (conservative) only where μ cannot be computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from .. import signals as sig
from .._blas import one_blas_thread
from ..design.base import Controller
from ..line import Line
from ..linear import LinearModel
from ..materials import MaterialKind
from .loop_model import LoopModel, closed_matrices as _closed, loop_model, plant_model
from .margins import Margins, frequency_range, grid_margins, loop_margins, response
from .banded import BandedSensitivity
from .sensitivity import InputSensitivity, PlantModalSensitivity
from .ssv import mu_max

__all__ = ["LoopModel", "loop_model", "plant_model", "loop_margins", "response", "closed_loop_poles",
           "actuator_loop", "input_loop", "disk_margin",
           "disturbance_to_tension", "InputSensitivity",
           "ActuatorMargins", "LoopReport", "loop_report"]


def _ss(A, B, C, D, dt):
    return control.ss(A, B, C, D, dt) if dt else control.ss(A, B, C, D)


def closed_loop_poles(lm: LoopModel) -> np.ndarray:
    """Poles with every loop closed (1/s, or z for discrete loops); ill-conditioned on long
    lines (see :func:`loop_report`)."""
    A, *_ = _closed(lm, np.zeros(len(lm.inputs), bool))
    return np.linalg.eigvals(A)


def is_stable(lm: LoopModel) -> bool:
    poles = closed_loop_poles(lm)
    return bool(np.abs(poles).max() < 1.0) if lm.dt else bool(poles.real.max() < 0.0)


def actuator_loop(lm: LoopModel, i: int) -> control.StateSpace:
    """SISO loop broken at plant input ``i``, every other loop closed: ``L_i = -z_i / w_i``."""
    mask = np.zeros(len(lm.inputs), bool)
    mask[i] = True
    A, Bw, Cz, Dz = _closed(lm, mask)
    return _ss(A, Bw[:, [i]], -Cz[[i], :], Dz[[i]][:, [i]], lm.dt)


def input_loop(lm: LoopModel) -> control.StateSpace:
    """MIMO loop broken at every plant input, ``L = -K P``."""
    A, Bw, Cz, Dz = _closed(lm, np.ones(len(lm.inputs), bool))
    return _ss(A, Bw, -Cz, Dz, lm.dt)


def disturbance_to_tension(lm: LoopModel, roller: str, span: str) -> control.StateSpace:
    """Closed loop (all loops closed) from the torque disturbance on ``roller`` (N m) to the
    tension of ``span`` (N; the measured tension, ``t_e + c λ̇/λ`` on a damped web)."""
    if lm.Bd is None:
        raise ValueError("loop model built without disturbance inputs (loop_model(..., disturbances=True))")
    A, *_ = _closed(lm, np.zeros(len(lm.inputs), bool))
    nk = lm.Ak.shape[0]
    Bw = np.vstack([lm.Bd[:, [lm.disturbances.index(sig.disturbance(roller))]], np.zeros((nk, 1))])
    C = np.zeros((1, A.shape[0]))
    if lm.Ct is not None and span in lm.spans:  # the measured tension (damping included)
        C[0, : lm.Ct.shape[1]] = lm.Ct[lm.spans.index(span)]
    else:
        C[0, lm.states.index(sig.tension(span))] = 1.0
    return _ss(A, Bw, C, np.zeros((1, 1)), lm.dt)


def _mimo_response(L: control.StateSpace, w: np.ndarray) -> np.ndarray:
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    z = np.exp(1j * w * L.dt) if L.isdtime(strict=True) else 1j * w
    n = A.shape[0]
    out = np.empty((len(w), C.shape[0], B.shape[1]), complex)
    for k, zk in enumerate(z):
        out[k] = C @ np.linalg.solve(zk * np.eye(n) - A, B) + D
    return out


def _worst_sigma(S: np.ndarray) -> np.ndarray:
    """``σ_max(S - I/2)`` of each matrix of the stack ``S`` (shape (F, m, m)), shape (F,): the
    square root of the largest eigenvalue of the Gram matrix (Hermitian), about half the cost of
    singular values; σ_max keeps full relative accuracy that way."""
    m = S.shape[-1]
    M = S - 0.5 * np.eye(m)
    G = np.conj(np.swapaxes(M, -1, -2)) @ M
    return np.sqrt(np.maximum(np.linalg.eigvalsh(G)[..., -1], 0.0))


def _ssv_disk_margin(L: control.StateSpace, w: np.ndarray) -> float | None:
    """Reference: python-control's ``disk_margins(L, w, skew=0)`` (slycot's ``ab13md``, the μ upper
    bound of Fan, Tits and Doyle, at every frequency of ``w``), None without slycot.  Not used by
    :func:`disk_margin` or :func:`loop_report`: it evaluates ``L`` densely at every frequency and
    one ``ab13md`` call takes minutes at 100 inputs; the tests compare :mod:`.ssv` with it."""
    try:
        dm, _, _ = control.disk_margins(L, w, skew=0.0)
        return float(dm)
    except (ImportError, control.ControlSlycot, control.ControlMIMONotImplemented):
        return None


def _mu_worst(S: np.ndarray, refine=None) -> float | None:
    """``max μ(S - I/2)`` over the stack ``S`` (shape (F, m, m)) by :func:`ssv.mu_max` (``refine``:
    see there; it returns ``S - I/2`` at further points), or None where it cannot be computed
    (non-finite ``S``: a closed-loop pole on the grid; a failed SVD)."""
    m = S.shape[-1]
    try:
        return mu_max(S - 0.5 * np.eye(m), refine=refine).value
    except (ValueError, np.linalg.LinAlgError):
        return None


def _alpha(worst: float) -> float:
    return 1.0 / worst if worst > 0 else math.inf


def disk_margin(L: control.StateSpace, w: np.ndarray) -> tuple[float, str]:
    """Balanced (skew 0) disk margin α of a MIMO loop over the frequencies ``w`` (rad/s) and the
    method used.

    ``ssv``: ``1 / max μ(S - I/2)``, ``S = (I + L)⁻¹``, μ for one scalar complex block per loop
    (its D-scaling upper bound, :func:`ssv.mu_max`: exact for up to 3 loops, conservative beyond,
    within ``ssv.RTOL`` of slycot's ``ab13md`` as python-control computes it);
    ``bound``: ``1 / max σ_max(S - I/2)``, a lower bound on the former, only where μ cannot be
    computed (non-finite ``S``).
    """
    H = _mimo_response(L, w)
    S = np.linalg.inv(np.eye(H.shape[1]) + H)
    mu = _mu_worst(S)
    if mu is not None:
        return _alpha(mu), "ssv"
    return _alpha(float(_worst_sigma(S).max(initial=0.0))), "bound"


@dataclass(frozen=True)
class ActuatorMargins:
    """Loop-at-a-time margins at one plant input (others closed), and its SISO disk margin."""

    input: str
    margins: Margins
    disk_margin: float

    def as_dict(self) -> dict[str, object]:
        """Plain Python numbers, lists and strings (write with ``tensionctl._json.dumps``, which
        writes a non-finite number as null: an infinite margin means no crossing, nan none
        measured)."""
        m = self.margins
        return {"input": self.input,
                "gain_margin_db": m.gain_margin_db,
                "gain_margin_up_db": m.gain_margin_up_db,
                "gain_margin_down_db": m.gain_margin_down_db,
                "gm_frequency_rad_s": m.gm_frequency,
                "phase_margin_deg": m.phase_margin_deg,
                "pm_frequency_rad_s": m.pm_frequency,
                "delay_margin_s": m.delay_margin,
                "delay_margin_samples": m.delay_margin_samples,
                "crossover_rad_s": m.crossover,
                "gain_crossovers_rad_s": [float(x) for x in m.gain_crossovers],
                "phase_crossovers_rad_s": [float(x) for x in m.phase_crossovers],
                "disk_margin": float(self.disk_margin)}


@dataclass(frozen=True)
class LoopReport:
    """Stability and margins of one controller on one plant.

    Attributes
    ----------
    stable : bool
        Every loop closed.
    spectral : float
        Largest real part of the closed-loop poles (continuous) or largest |z| (discrete).
    actuators : tuple of ActuatorMargins
    disk_margin : float
        MIMO balanced disk margin at the plant inputs.
    disk_method : str
        ``ssv`` (structured singular value) or ``bound`` (the unstructured lower bound).
    """

    stable: bool
    spectral: float
    actuators: tuple[ActuatorMargins, ...]
    disk_margin: float
    disk_method: str

    @property
    def dt(self) -> float | None:
        """Sample time of a sampled loop, s (None: continuous)."""
        return self.actuators[0].margins.dt if self.actuators else None

    def worst(self, which: str) -> ActuatorMargins:
        """The actuator loop with the smallest ``gain_margin_db``, ``phase_margin_deg``,
        ``delay_margin`` or ``disk_margin`` (first on ties)."""
        if which == "disk_margin":
            return min(self.actuators, key=lambda a: a.disk_margin)
        return min(self.actuators, key=lambda a: getattr(a.margins, which))

    @property
    def gain_margin_db(self) -> float:
        return self.worst("gain_margin_db").margins.gain_margin_db

    @property
    def phase_margin_deg(self) -> float:
        return self.worst("phase_margin_deg").margins.phase_margin_deg

    @property
    def delay_margin(self) -> float:
        return self.worst("delay_margin").margins.delay_margin


_PHASE_TRUST = 1e-6 / np.finfo(float).eps
"""|L_i| above which the phase of the loop-at-a-time response from ``S_ii`` is not trusted."""
_DISK_BUDGET = 2e9
"""Complex multiply-adds allowed for ``S(ω)`` (and its SVD) on the 800-point disk-margin grid;
beyond it a coarser grid is refined around its worst frequencies (see :func:`_disk_margins`)."""
_MARGIN_BUDGET = 2e9
"""Complex multiply-adds allowed for the ``S_ii(ω)`` of the crossing search on its grid; beyond it
every ``stride``-th point is evaluated first (see :func:`_sampled_loops`)."""
_BEND = 0.05
"""Largest change of slope of ``ln L_i`` (complex, per coarse interval) that the coarse crossing
grid may step over; where any loop bends more, the fine points in between are evaluated."""


_CLOSED_MODAL_MAX_STATES = 200
"""Above this many closed-loop states the closed loop is not diagonalised for evaluation (its
eigenvectors were measured too ill-conditioned from about 40 zones on: cond 2e12 at 40, 7e16
at 100); the open-loop modal plant is used instead."""


def _stride(points: int, flops: float, budget: float) -> int:
    """Every how many grid points to evaluate first so that ``points`` evaluations at ``flops``
    each stay within ``budget``."""
    return max(1, int(math.ceil(points * flops / budget)))


def _coarse(points: int, stride: int) -> np.ndarray:
    return np.unique(np.r_[np.arange(0, points, stride), points - 1])


def _around(centres, stride: int, points: int) -> np.ndarray:
    """Grid indices within ``stride`` of any of ``centres``."""
    return np.unique(np.concatenate([np.arange(max(c - stride, 0), min(c + stride + 1, points))
                                     for c in np.atleast_1d(centres)]))


def _grid(lm: LoopModel, points: int = 800) -> np.ndarray:
    """Disk-margin grid, rad/s: 1e-3 to Nyquist, or to 10 × the fastest plant pole."""
    if lm.dt:
        return np.geomspace(1e-3, math.pi / lm.dt * (1 - 1e-9), points)
    ev = np.abs(np.linalg.eigvals(lm.A))
    hi = 10 * max(ev.max(), 1.0)
    return np.geomspace(1e-3, hi, points)


def _margin_grid(lm: LoopModel, poles: np.ndarray, sens: InputSensitivity | PlantModalSensitivity,
                 points: int = 4000) -> np.ndarray:
    """Crossing-search grid shared by every loop-at-a-time transfer, rad/s.

    The characteristic frequencies are the closed-loop poles and the controller poles (the
    dense :func:`loop_margins` takes each ``L_i``'s own poles and zeros, which cost O(n³) per
    input; the open-loop plant poles are left out: a slow plant mode that the loops move would
    start the grid where ``L_i`` is at rounding level and its phase is noise); the limits then
    follow :func:`frequency_range`.  At least ``points`` points, and at least 300 per decade.
    """
    roots = np.concatenate([poles, np.linalg.eigvals(lm.Ak) if lm.Ak.size else []])
    if lm.dt:
        roots = roots[np.abs(roots) > 0]
        mags = np.abs(np.log(roots)) / lm.dt
    else:
        mags = np.abs(roots)
    lo, hi = frequency_range(mags, lm.dt, lambda x: np.abs(sens.loops(np.array([x]))[0]))
    return np.geomspace(lo, hi, max(points, int(math.ceil(300 * math.log10(hi / lo)))))


def _sampled_loops(sens: InputSensitivity | PlantModalSensitivity, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Loop-at-a-time responses on the points of the crossing grid ``w`` (rad/s, shape (F,)) that
    the search needs.

    Every point when ``S_ii`` on all of ``w`` costs at most ``_MARGIN_BUDGET``.  Else every
    ``stride``-th point, and then every point of each coarse interval where some loop's
    ``ln L_i`` (complex: log gain and phase) changes slope by more than ``_BEND`` from one of the
    neighbouring intervals (a resonance, a notch, a crossing pair that could hide in between);
    loops where ``|L_i|`` is beyond ``_PHASE_TRUST`` (phase at rounding level) are not looked at.
    Straight stretches of the Bode plot (power laws, slowly turning phase) stay coarse: a crossing
    there is a single sign change that :func:`margins.grid_margins` refines from the coarse bracket.

    Returns
    -------
    w : ndarray, shape (F',)
        The evaluated points, increasing, rad/s.
    H : ndarray, shape (F', m)
        ``L_i`` there.
    """
    F = len(w)
    stride = _stride(F, sens.flops_per_frequency(diagonal=True), _MARGIN_BUDGET)
    if stride == 1:
        return w, sens.loops(w)
    coarse = _coarse(F, stride)
    Hc = sens.loops(w[coarse])
    trusted = np.abs(Hc) < _PHASE_TRUST
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(Hc[1:] / Hc[:-1])  # (K-1, m): complex log change per coarse interval
    d = np.where(trusted[1:] & trusted[:-1], d, 0.0)
    bend = ~(np.abs(d[1:] - d[:-1]).max(axis=1, initial=0.0) <= _BEND)  # at the inner coarse points; nan: bend
    rough = np.zeros(len(coarse) - 1, bool)
    rough[:-1] |= bend
    rough[1:] |= bend
    fine = np.concatenate([np.arange(coarse[k] + 1, coarse[k + 1]) for k in np.nonzero(rough)[0]] + [np.zeros(0, int)])
    idx = np.concatenate([coarse, fine])
    order = np.argsort(idx)
    H = np.concatenate([Hc, sens.loops(w[fine])])[order]
    return w[idx[order]], H


def _disk_margins(sens: InputSensitivity | PlantModalSensitivity,
                  w: np.ndarray) -> tuple[np.ndarray, float, str]:
    """SISO disk margins ``1 / max |S_ii - 1/2|`` (shape (m,)), the balanced MIMO disk margin
    ``1 / max μ(S - I/2)`` over (a subset of) the grid ``w`` (rad/s) and its method (``ssv``, or
    ``bound`` where μ cannot be computed: ``1 / max σ_max(S - I/2)``; see :func:`disk_margin`).

    Every grid point when ``S`` on all of ``w`` costs at most ``_DISK_BUDGET``.  Else every
    ``stride``-th point, then every point within ``stride`` of the worst point of
    ``max_i |S_ii - 1/2|`` (a lower bound on μ); the SISO margins come from all of ``w`` when
    ``S_ii`` alone is cheap (closed-loop modal evaluation), else from the coarse points and every
    point within ``stride`` of each input's worst coarse point.  μ is maximised over every point
    evaluated, then over the points within ``stride`` of its worst (again while the worst moves to
    one of those: :func:`ssv.mu_max`'s ``refine``); the bound, when it is the fallback, over the
    coarse points and those within ``stride`` of its worst coarse point and of the worst point of
    ``max_i |S_ii - 1/2|``.  The subset can miss a peak narrower than the coarse spacing, so a
    margin is then at most optimistic by that peak (never lower than the full-grid value).
    """
    F = len(w)
    stride = _stride(F, sens.flops_per_frequency(), _DISK_BUDGET)
    if stride == 1:
        S = sens.sensitivity(w)
        dev = np.abs(np.diagonal(S, axis1=1, axis2=2) - 0.5)
        mu = _mu_worst(S)
        if mu is not None:
            return 1.0 / dev.max(axis=0), _alpha(mu), "ssv"
        return 1.0 / dev.max(axis=0), _alpha(float(_worst_sigma(S).max(initial=0.0))), "bound"
    coarse = _coarse(F, stride)
    S = sens.sensitivity(w[coarse])
    m = S.shape[-1]
    dev_c = np.abs(np.diagonal(S, axis1=1, axis2=2) - 0.5)  # (K, m)
    full_diag = _stride(F, sens.flops_per_frequency(diagonal=True), _DISK_BUDGET) == 1
    if full_diag:
        dev_all = np.abs(sens.sensitivity_diagonal(w) - 0.5)
        lower = int(np.argmax(dev_all.max(axis=1)))
        siso_centres = np.zeros(0, int)
    else:
        lower = int(coarse[np.argmax(dev_c.max(axis=1))])
        siso_centres = coarse[np.argmax(dev_c, axis=0)]
    near_lower = np.setdiff1d(_around([lower], stride, F), coarse)
    near_siso = np.setdiff1d(_around(siso_centres, stride, F) if siso_centres.size else siso_centres, coarse)
    fine = np.union1d(near_lower, near_siso)
    S_f = sens.sensitivity(w[fine])
    if full_diag:
        siso_worst = dev_all.max(axis=0)
    else:
        dev_f = np.abs(np.diagonal(S_f, axis1=1, axis2=2) - 0.5)
        siso_worst = np.maximum(dev_c.max(axis=0), dev_f.max(axis=0, initial=0.0))
    known = {int(j): Sj for j, Sj in zip(np.concatenate([coarse, fine]), np.concatenate([S, S_f]))}
    order = list(known)  # grid index of each matrix handed to mu_max, in its order

    def refine(k: int) -> np.ndarray | None:
        new = [int(j) for j in _around([order[k]], stride, F) if int(j) not in order]
        if not new:
            return None
        todo = [j for j in new if j not in known]
        if todo:
            known.update(zip(todo, sens.sensitivity(w[todo])))
        order.extend(new)
        return np.stack([known[j] for j in new]) - 0.5 * np.eye(m)

    mu = _mu_worst(np.stack([known[j] for j in order]), refine)
    if mu is not None:
        return 1.0 / siso_worst, _alpha(mu), "ssv"
    sig = _worst_sigma(S)
    near = [int(j) for j in np.setdiff1d(_around([int(coarse[np.argmax(sig)]), lower], stride, F), coarse)]
    todo = [j for j in near if j not in known]
    if todo:
        known.update(zip(todo, sens.sensitivity(w[todo])))
    sig_f = _worst_sigma(np.stack([known[j] for j in near])) if near else np.zeros(0)
    worst = float(max(sig.max(initial=0.0), sig_f.max(initial=0.0)))
    return 1.0 / siso_worst, _alpha(worst), "bound"


def _axis_ends(ev: InputSensitivity | PlantModalSensitivity, lm: LoopModel) -> list[tuple[float, np.ndarray]]:
    """Every ``L_i`` at ``ω = 0`` and, for sampled loops, at the Nyquist point ``z = -1`` (for
    :func:`margins.grid_margins`).  The loops are real, so their responses there are real: the
    imaginary part left by evaluating at ``e^{jπ}`` is rounding and is dropped.  Where ``|L_i|``
    is beyond ``_PHASE_TRUST`` (an integrator at ``ω = 0``: ``S_ii ≈ 0``) the value is not a
    crossing (nan).  Continuous loops end at ``ω → ∞`` with ``L_i → 0`` (strictly proper plant)."""
    m = len(lm.inputs)
    ends = [0.0] + ([math.pi / lm.dt] if lm.dt else [])
    out = []
    for w_end in ends:
        with np.errstate(all="ignore"):
            raw = np.asarray(ev.loop(np.full(m, w_end), np.arange(m)), complex)
        H = raw.real.astype(complex)
        H[~(np.abs(raw) < _PHASE_TRUST)] = np.nan  # |L| of the raw value: a pole shows in Im L too
        out.append((w_end, H))
    return out


def loop_report(controller: Controller, line: Line | None = None, material: MaterialKind | str | None = None, *,
                plant: LinearModel | None = None, banded: bool = True) -> LoopReport:
    """Closed-loop poles, loop-at-a-time margins at every actuator and the MIMO disk margin.

    The input sensitivity ``S`` (every loop closed) gives every loop-at-a-time transfer
    ``L_i = 1 / S_ii - 1`` (others closed) on one shared grid (:func:`_sampled_loops`) and at the
    refinement points (:func:`margins.grid_margins`), each input's SISO disk margin
    ``1 / max |S_ii - 1/2|`` and the MIMO disk margin (:func:`_disk_margins`, μ by :mod:`.ssv`).
    ``S`` comes from the closed loop diagonalised
    (:class:`InputSensitivity`) when that passes its checks, else from the banded loop matrix
    (:class:`.banded.BandedSensitivity`, long lines: block-tridiagonal sweeps; ``banded=False``
    skips it, the previous path, kept as the benchmark's baseline), else from the open-loop modal
    plant (:class:`PlantModalSensitivity`), else from dense solves; the grids are the same for
    the last three (:meth:`.banded.BandedSensitivity.flops_per_frequency`).  The dense
    :func:`actuator_loop` + :func:`loop_margins` give the same margins one input at a time, at
    O(n³) per input.

    The stability verdict is the spectral abscissa of the closed-loop poles as computed
    (``np.linalg.eig`` of the (n + n_k)-state closed loop).  On long lines these poles are
    ill-conditioned (eigenvalue condition numbers 1e12–1e14 measured at 100 zones: a pole may
    be off by ~1e-4 relative), so ``spectral`` is reported as it is; a verdict within that of
    the stability boundary is not resolved.

    ``plant``: :func:`plant_model` of ``line`` and ``material``, built once for several
    controllers (:func:`loop_model`).  BLAS runs on one thread here (:func:`tensionctl._blas.one_blas_thread`).
    """
    # small dense kernels (blocks of ~18, 101 x 101 mu, one eigenvalue problem of the closed loop):
    # a second BLAS thread gains little and, when the other core is busy, spins (measured at 101
    # zones on 2 cores: 36 s against 2 s with one thread)
    with one_blas_thread():
        return _loop_report(controller, line, material, plant, banded)


def _loop_report(controller, line, material, plant, banded) -> LoopReport:
    lm = loop_model(controller, line, material, disturbances=False, plant=plant)
    sens = InputSensitivity(lm, try_modal=lm.A.shape[0] + lm.Ak.shape[0] <= _CLOSED_MODAL_MAX_STATES)
    poles = sens.poles
    spectral = float(np.abs(poles).max()) if lm.dt else float(poles.real.max())
    stable = bool(spectral < 1.0 if lm.dt else spectral < 0.0)
    ev: InputSensitivity | PlantModalSensitivity | BandedSensitivity = sens
    if not sens.modal:
        band = BandedSensitivity(lm, sens.poles) if banded else None
        if band is not None and band.usable:
            ev = band
        else:
            plant = PlantModalSensitivity(lm)
            ev = plant if plant.usable else sens
    wm, H = _sampled_loops(ev, _margin_grid(lm, sens.poles, ev))
    # L_i = 1 / S_ii - 1 has a relative error of about eps |L_i| (S_ii is small where |L_i| is
    # large): no phase crossing is looked for where that error exceeds 1e-6 rad
    margins = grid_margins(ev.loop, wm, H, stable, phase_valid=np.abs(H) < _PHASE_TRUST,
                           ends=_axis_ends(ev, lm), dt=lm.dt)
    w = _grid(lm)
    siso_dm, dm, method = _disk_margins(ev, w)
    acts = tuple(ActuatorMargins(name, mg, float(d)) for name, mg, d in zip(lm.inputs, margins, siso_dm))
    return LoopReport(stable, spectral, acts, dm, method)
