"""Closed loops of a controller around a line's linear model, and their margins.

The plant is the exact linear model of the line (the chosen material law, current radii) in
physical units; sampled designs see its zero-order-hold discretisation (margins in discrete
time).  The controller is its linear form (:meth:`Controller.as_statespace`), references held.

* :func:`closed_loop_poles`: every loop closed (margins of an unstable loop mean nothing).
* :func:`actuator_loop`: the SISO loop broken at one plant input with every other loop closed
  (loop-at-a-time margins).
* :func:`input_loop`: the MIMO loop broken at all plant inputs, ``L = -K P``.
* :func:`disk_margin`: balanced disk margin of the MIMO input loop, by python-control's
  ``disk_margins`` when slycot is installed, else the unstructured bound
  ``1 / max_ω σ_max(S - I/2)`` (a lower bound: conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ..design.base import Controller
from ..line import Line
from ..linear import linearize
from ..linear.model import zoh
from ..materials import MaterialKind
from .margins import Margins, frequency_range, grid_margins, loop_margins, response

__all__ = ["LoopModel", "loop_model", "closed_loop_poles", "actuator_loop", "input_loop", "disk_margin",
           "disturbance_to_tension", "InputSensitivity",
           "ActuatorMargins", "LoopReport", "loop_report"]


@dataclass(frozen=True)
class LoopModel:
    """Plant and controller matrices of one closed loop (deviations, references at zero).

    ``x⁺ (or ẋ) = A x + B u``, measurements ``y = Cm x``; controller ``ξ⁺ = Ak ξ + Bk y``,
    ``u = Ck ξ + Dk y``.  ``dt`` is None for continuous loops.
    """

    A: np.ndarray
    B: np.ndarray
    Cm: np.ndarray
    Ak: np.ndarray
    Bk: np.ndarray
    Ck: np.ndarray
    Dk: np.ndarray
    dt: float | None
    inputs: tuple[str, ...]
    Bd: np.ndarray | None = None
    """Torque-disturbance input matrix (one column per roller), same time base."""
    states: tuple[str, ...] = ()
    """Plant state names (``t_<span>``, ``v_<roller>``)."""
    disturbances: tuple[str, ...] = ()


def loop_model(controller: Controller, line: Line | None = None, material: MaterialKind | str | None = None,
               discrete: bool | None = None) -> LoopModel:
    """The loop of ``controller`` around the linear model of ``line`` (default the controller's)
    with the plant law ``material`` (default the line's)."""
    line = controller.line if line is None else line
    K = controller.as_statespace(discrete=discrete)
    dt = K.dt if K.isdtime(strict=True) else None
    model = linearize(line, "exact", material=material)
    A = model.A.toarray()
    B = model.B_u.toarray() / model.M[:, None]
    meas = [n for n in K.input_labels if not n.startswith("r_")]
    Cm = np.zeros((len(meas), model.n_states))
    for k, name in enumerate(meas):
        Cm[k, model.states.index(name)] = 1.0
    order = [model.inputs.index(u) for u in K.output_labels]
    B = B[:, order]
    Bd = model.B_d.toarray() / model.M[:, None]
    m = B.shape[1]
    if dt:
        A, BB = zoh(A, np.hstack([B, Bd]), dt)
        B, Bd = BB[:, :m], BB[:, m:]
    nm = len(meas)
    return LoopModel(A, B, Cm, np.asarray(K.A, float), np.asarray(K.B, float)[:, :nm],
                     np.asarray(K.C, float), np.asarray(K.D, float)[:, :nm], dt, tuple(K.output_labels),
                     Bd, model.states, model.disturbances)


def _closed(lm: LoopModel, open_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State matrices with the inputs in ``open_mask`` not fed back; returns (A, Bw, Cz, Dz) with
    w injected at every plant input and z the controller outputs."""
    S = np.diag((~open_mask).astype(float))
    A = np.block([[lm.A + lm.B @ S @ lm.Dk @ lm.Cm, lm.B @ S @ lm.Ck], [lm.Bk @ lm.Cm, lm.Ak]])
    Bw = np.vstack([lm.B, np.zeros((lm.Ak.shape[0], lm.B.shape[1]))])
    Cz = np.hstack([lm.Dk @ lm.Cm, lm.Ck])
    return A, Bw, Cz, np.zeros((Cz.shape[0], Bw.shape[1]))


def _ss(A, B, C, D, dt):
    return control.ss(A, B, C, D, dt) if dt else control.ss(A, B, C, D)


def closed_loop_poles(lm: LoopModel) -> np.ndarray:
    """Poles with every loop closed (1/s, or z for discrete loops)."""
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
    tension of ``span`` (N)."""
    A, *_ = _closed(lm, np.zeros(len(lm.inputs), bool))
    nk = lm.Ak.shape[0]
    Bw = np.vstack([lm.Bd[:, [lm.disturbances.index(f"d_{roller}")]], np.zeros((nk, 1))])
    C = np.zeros((1, A.shape[0]))
    C[0, lm.states.index(f"t_{span}")] = 1.0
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
    """``σ_max(S_k - I/2)`` for a stack of sensitivities ``S``, shape (F, m, m) -> (F,)."""
    m = S.shape[-1]
    return np.linalg.svd(S - 0.5 * np.eye(m), compute_uv=False)[..., 0]


def _ssv_disk_margin(L: control.StateSpace, w: np.ndarray) -> float | None:
    try:
        dm, _, _ = control.disk_margins(L, w, skew=0.0)
        return float(dm)
    except (ImportError, control.ControlSlycot, control.ControlMIMONotImplemented):
        return None


def disk_margin(L: control.StateSpace, w: np.ndarray) -> tuple[float, str]:
    """Balanced (skew 0) disk margin α of a MIMO loop and the method used.

    ``ssv``: python-control's structured-singular-value computation (needs slycot);
    ``unstructured``: ``1 / max σ_max(S - I/2)`` over ``w``, a lower bound on the former.
    """
    dm = _ssv_disk_margin(L, w)
    if dm is not None:
        return dm, "ssv"
    H = _mimo_response(L, w)
    S = np.linalg.inv(np.eye(H.shape[1]) + H)
    worst = float(_worst_sigma(S).max(initial=0.0))
    return (1.0 / worst if worst > 0 else math.inf), "unstructured"


@dataclass(frozen=True)
class ActuatorMargins:
    """Loop-at-a-time margins at one plant input (others closed), and its SISO disk margin."""

    input: str
    margins: Margins
    disk_margin: float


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
    """

    stable: bool
    spectral: float
    actuators: tuple[ActuatorMargins, ...]
    disk_margin: float
    disk_method: str

    @property
    def gain_margin_db(self) -> float:
        return min(a.margins.gain_margin_db for a in self.actuators)

    @property
    def phase_margin_deg(self) -> float:
        return min(a.margins.phase_margin_deg for a in self.actuators)

    @property
    def delay_margin(self) -> float:
        return min(a.margins.delay_margin for a in self.actuators)


_TINY_S = np.finfo(float).tiny
_PHASE_TRUST = 1e-6 / np.finfo(float).eps
"""|L_i| above which the phase of the loop-at-a-time response from ``S_ii`` is not trusted."""
_MODAL_COND = 1e10
"""Largest eigenvector condition number for the modal evaluation (as :func:`margins.response`)."""
_MODAL_RTOL = 1e-7
"""Largest relative error of the modal sensitivity against dense solves at the check frequencies."""
_DISK_BUDGET = 2e9
"""Complex multiply-adds allowed for the full S(ω) of the MIMO disk margin on the 800-point grid;
beyond it a coarser grid is refined around its worst frequencies (see :func:`_mimo_disk_margin`)."""


class InputSensitivity:
    """Input sensitivity ``S(ω) = (I + L(ω))⁻¹`` at the plant inputs, every loop closed.

    ``T = S - I`` is the closed-loop transfer from a disturbance ``w`` added at the plant inputs to
    the controller outputs ``z``; the loop broken at input ``i`` with every other loop closed
    (:func:`actuator_loop`, ``L_i = -z_i / w_i``) is ``L_i = 1 / S_ii - 1 = -T_ii / (1 + T_ii)``.
    The closed loop is diagonalised once, ``A_cl = W Λ W⁻¹``, so that one ``S_ii(ω)`` costs O(n)
    and every ``S_ii(ω)`` O(n m); when ``W`` is ill-conditioned, or the modal sum disagrees with
    dense solves at a few check frequencies by more than ``_MODAL_RTOL``, every evaluation is a
    dense solve of ``(zI - A_cl) X = B_w`` instead (exact but O(n³) per frequency).

    Parameters
    ----------
    lm : LoopModel
        Plant and controller, ``n`` closed-loop states, ``m`` plant inputs.

    Attributes
    ----------
    poles : ndarray, shape (n,)
        Closed-loop poles (1/s, or z for sampled loops).
    modal : bool
        Evaluation by the modal sum (else dense solves).
    """

    def __init__(self, lm: LoopModel):
        self.dt = lm.dt
        self.m = len(lm.inputs)
        self.A, self.Bw, self.Cz, _ = _closed(lm, np.zeros(self.m, bool))
        self.poles, W = np.linalg.eig(self.A)
        self.modal = False
        if self.A.shape[0] and np.linalg.cond(W) < _MODAL_COND:
            self._P = self.Cz @ W  # (m, n)
            self._Q = np.linalg.solve(W, self.Bw)  # (n, m)
            self._R = self._P * self._Q.T  # (m, n): residues of T_ii
            self.modal = True
            self.modal = self._modal_agrees()

    def _z(self, w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, float)
        return np.exp(1j * w * self.dt) if self.dt else 1j * w

    def _dense_T(self, zk: complex, cols: np.ndarray | slice = slice(None)) -> np.ndarray:
        n = self.A.shape[0]
        return self.Cz @ np.linalg.solve(zk * np.eye(n) - self.A, self.Bw[:, cols])

    def _modal_agrees(self) -> bool:
        """Modal ``T`` against dense solves at the frequency of the pole nearest the stability
        boundary and at three frequencies spread over the band."""
        p = self.poles
        if self.dt:
            k = np.argmax(np.abs(p))
            top = math.pi / self.dt * 0.9
            w_pole = abs(np.angle(p[k])) / self.dt
        else:
            k = np.argmax(p.real)
            top = max(float(np.abs(p).max()), 1.0)
            w_pole = abs(p[k].imag)
        check = np.concatenate([[max(w_pole, 1e-3)], np.geomspace(1e-2, top, 3)])
        T = self._full_T(check)
        for zk, Tk in zip(self._z(check), T):
            ref = self._dense_T(zk)
            scale = max(1.0, float(np.abs(ref).max()))
            if np.abs(Tk - ref).max() > _MODAL_RTOL * scale:
                return False
            d = np.diag(ref)
            if np.max(np.abs(np.diag(Tk) - d) / np.maximum(np.abs(1 + d), _TINY_S)) > _MODAL_RTOL:
                return False
        return True

    def _full_T(self, w: np.ndarray, chunk: int = 32) -> np.ndarray:
        z = self._z(w)
        out = np.empty((len(z), self.m, self.m), complex)
        for s in range(0, len(z), chunk):
            zs = z[s:s + chunk]
            if self.modal:
                G = 1.0 / (zs[:, None] - self.poles[None, :])
                out[s:s + chunk] = (self._P[None, :, :] * G[:, None, :]) @ self._Q
            else:
                out[s:s + chunk] = [self._dense_T(zk) for zk in zs]
        return out

    def _diag_T(self, w: np.ndarray, chunk: int = 512) -> np.ndarray:
        z = self._z(w)
        if not self.modal:
            return np.array([np.diag(self._dense_T(zk)) for zk in z]).reshape(len(z), self.m)
        out = np.empty((len(z), self.m), complex)
        for s in range(0, len(z), chunk):
            out[s:s + chunk] = (1.0 / (z[s:s + chunk, None] - self.poles[None, :])) @ self._R.T
        return out

    def sensitivity(self, w: np.ndarray) -> np.ndarray:
        """``S(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m, m)."""
        return np.eye(self.m) + self._full_T(w)

    def sensitivity_diagonal(self, w: np.ndarray) -> np.ndarray:
        """``S_ii(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m)."""
        return 1.0 + self._diag_T(w)

    def loops(self, w: np.ndarray) -> np.ndarray:
        """Loop-at-a-time transfers ``L_i(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m)."""
        T = self._diag_T(w)
        return -T / (1.0 + T)

    def loop(self, w: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """``L_i(ω)`` for ``i = inputs[k]`` at ``ω = w[k]`` (rad/s; both shape (K,)), shape (K,)."""
        z, idx = self._z(w), np.asarray(inputs, int)
        if self.modal:
            T = (self._R[idx] / (z[:, None] - self.poles[None, :])).sum(axis=1)
        else:
            T = np.array([self._dense_T(zk, [i])[i, 0] for zk, i in zip(z, idx)], complex)
        return -T / (1.0 + T)

    def flops_per_frequency(self) -> float:
        """Complex multiply-adds for the full ``S`` and its SVD at one frequency."""
        n, m = self.A.shape[0], self.m
        return float((m * m * n if self.modal else n**3 + n * n * m) + 10 * m**3)


def _grid(lm: LoopModel, points: int = 800) -> np.ndarray:
    """Disk-margin grid, rad/s: 1e-3 to Nyquist, or to 10 × the fastest plant pole."""
    if lm.dt:
        return np.geomspace(1e-3, math.pi / lm.dt * (1 - 1e-9), points)
    ev = np.abs(np.linalg.eigvals(lm.A))
    hi = 10 * max(ev.max(), 1.0)
    return np.geomspace(1e-3, hi, points)


def _margin_grid(lm: LoopModel, sens: InputSensitivity, points: int = 4000) -> np.ndarray:
    """Crossing-search grid shared by every loop-at-a-time transfer, rad/s.

    The characteristic frequencies are the closed-loop poles and the controller poles (the
    dense :func:`loop_margins` takes each ``L_i``'s own poles and zeros, which cost O(n³) per
    input; the open-loop plant poles are left out: a slow plant mode that the loops move would
    start the grid where ``L_i`` is at rounding level and its phase is noise); the limits then
    follow :func:`frequency_range`.  At least ``points`` points, and at least 300 per decade.
    """
    roots = np.concatenate([sens.poles, np.linalg.eigvals(lm.Ak) if lm.Ak.size else []])
    if lm.dt:
        roots = roots[np.abs(roots) > 0]
        mags = np.abs(np.log(roots)) / lm.dt
    else:
        mags = np.abs(roots)
    lo, hi = frequency_range(mags, lm.dt, lambda x: np.abs(sens.loops(np.array([x]))[0]))
    return np.geomspace(lo, hi, max(points, int(math.ceil(300 * math.log10(hi / lo)))))


def _mimo_disk_margin(sens: InputSensitivity, w: np.ndarray, S_diag: np.ndarray) -> float:
    """Unstructured balanced disk margin ``1 / max σ_max(S - I/2)`` over (a subset of) ``w``.

    Every grid point when the full ``S`` on ``w`` costs at most ``_DISK_BUDGET``; else every
    ``stride``-th point, then every point within ``stride`` of the worst coarse point and of the
    worst point of the lower bound ``max_i |S_ii - 1/2|`` (``S_diag``, shape (F, m), on all of
    ``w``).  The subset can miss a peak narrower than the coarse spacing, so the margin is then
    at most optimistic by that peak (never lower than the full-grid value).
    """
    F = len(w)
    stride = max(1, int(math.ceil(F * sens.flops_per_frequency() / _DISK_BUDGET)))
    if stride == 1:
        worst = float(_worst_sigma(sens.sensitivity(w)).max(initial=0.0))
    else:
        coarse = np.unique(np.r_[np.arange(0, F, stride), F - 1])
        sig = _worst_sigma(sens.sensitivity(w[coarse]))
        centres = [int(coarse[np.argmax(sig)]), int(np.argmax(np.abs(S_diag - 0.5).max(axis=1)))]
        fine = np.unique(np.concatenate([np.arange(max(c - stride, 0), min(c + stride + 1, F)) for c in centres]))
        fine = np.setdiff1d(fine, coarse)
        worst = float(max(sig.max(initial=0.0), _worst_sigma(sens.sensitivity(w[fine])).max(initial=0.0)))
    return 1.0 / worst if worst > 0 else math.inf


def loop_report(controller: Controller, line: Line | None = None, material: MaterialKind | str | None = None) -> LoopReport:
    """Closed-loop poles, loop-at-a-time margins at every actuator and the MIMO disk margin.

    One :class:`InputSensitivity` (every loop closed) gives the poles, every loop-at-a-time
    transfer ``L_i`` (others closed) on one shared grid and at the bisection points
    (:func:`margins.grid_margins`), each input's SISO disk margin ``1 / max |S_ii - 1/2|`` and the
    MIMO disk margin (:func:`_mimo_disk_margin`; python-control's ``disk_margins`` when slycot
    is installed).  The dense :func:`actuator_loop` + :func:`loop_margins` give the same
    margins one input at a time, at O(n³) per input.
    """
    lm = loop_model(controller, line, material)
    sens = InputSensitivity(lm)
    poles = sens.poles
    spectral = float(np.abs(poles).max()) if lm.dt else float(poles.real.max())
    stable = bool(spectral < 1.0 if lm.dt else spectral < 0.0)
    wm = _margin_grid(lm, sens)
    H = sens.loops(wm)
    # L_i = -T_ii / (1 + T_ii) has a relative error of about eps |L_i| (1 + T_ii cancels where
    # |L_i| is large): no phase crossing is looked for where that error exceeds 1e-6 rad
    margins = grid_margins(sens.loop, wm, H, stable, phase_valid=np.abs(H) < _PHASE_TRUST)
    w = _grid(lm)
    S_diag = sens.sensitivity_diagonal(w)
    siso_dm = 1.0 / np.abs(S_diag - 0.5).max(axis=0)
    acts = tuple(ActuatorMargins(name, mg, float(d)) for name, mg, d in zip(lm.inputs, margins, siso_dm))
    dm = _ssv_disk_margin(input_loop(lm), w)
    if dm is not None:
        return LoopReport(stable, spectral, acts, dm, "ssv")
    return LoopReport(stable, spectral, acts, _mimo_disk_margin(sens, w, S_diag), "unstructured")
