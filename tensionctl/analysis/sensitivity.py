"""Input sensitivity ``S = (I + L)⁻¹`` at the plant inputs of a closed loop, every loop closed.

Two evaluators with one interface (``sensitivity``, ``sensitivity_diagonal``, ``loops``,
``loop``, ``flops_per_frequency``):

* :class:`InputSensitivity`: the closed loop diagonalised (or dense solves when that is
  ill-conditioned); O(n m) per ``S_ii(ω)`` set when modal.
* :class:`PlantModalSensitivity`: the open-loop plant diagonalised instead, for long lines
  whose closed loop cannot be (see below); O(m² n) per frequency.

Open-loop modal form: on long lines the closed loop is too ill-conditioned to diagonalise
(eigenvector condition 2e12 at 40 zones, 7e16 at 100), the open-loop plant is not (≈ 250 at
100 zones).  With
``A = V Λ V⁻¹`` the zero-order hold of ``ẋ = A x + B u`` at sample time ``T`` is

    ``Ad = V e^{ΛT} V⁻¹``,  ``Bd = V diag(φ_k) V⁻¹ B``,  ``φ_k = (e^{λ_k T} - 1) / λ_k``

(``T`` for ``λ_k = 0``), so that ``P(z) = Cm V diag(φ_k / (z - e^{λ_k T})) V⁻¹ B``
(continuous: ``diag(1 / (s - λ_k))``).  The controller ``K(z) = Ck (zI - Ak)⁻¹ Bk + Dk`` is
diagonalised too, its poles grouped (integral action: ``Ak = I``, one group), and

    ``L(z) = -K(z) P(z) = -[X₀ + Σ_g R_g / (z - μ_g)] diag(φ_k / (z - p_k)) Y``

with ``X₀ = Dk Cm V``, ``R_g = Ck W_g W̃_g Bk Cm V`` (m × n) and ``Y = V⁻¹ B`` (n × m) computed
once: one (m × n)·(n × m) product per frequency, then ``S = (I + L)⁻¹``.
"""

from __future__ import annotations

import math
import numpy as np

from .loop_model import LoopModel, closed_matrices

__all__ = ["InputSensitivity", "PlantModalSensitivity", "closed_matrices"]

_TINY_S = np.finfo(float).tiny
_MODAL_COND = 1e10
"""Largest eigenvector condition number for a modal evaluation (closed loop, plant, controller;
as :func:`margins.response`)."""
_MODAL_RTOL = 1e-7
"""Largest relative error of the modal sensitivity against dense solves at the check frequencies."""
_PLANT_RTOL = 1e-9
"""Largest relative error (max-norm) of the modal ``Ad``, ``Bd`` against the loop model's own."""
_CHUNK = 16
"""Frequencies per stacked evaluation (keeps the (chunk, m, n) work array in cache)."""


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
    try_modal : bool
        Diagonalise (False: compute the poles only and evaluate by dense solves).

    Attributes
    ----------
    poles : ndarray, shape (n,)
        Closed-loop poles (1/s, or z for sampled loops).
    modal : bool
        Evaluation by the modal sum (else dense solves).
    """

    def __init__(self, lm: LoopModel, try_modal: bool = True):
        self.dt = lm.dt
        self.m = len(lm.inputs)
        self.A, self.Bw, self.Cz, _ = closed_matrices(lm, np.zeros(self.m, bool))
        self.modal = False
        if not try_modal:  # poles only: the caller knows the eigenvectors would be refused
            self.poles = np.linalg.eigvals(self.A)
            return
        self.poles, W = np.linalg.eig(self.A)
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

    def _dense_batch(self, zs: np.ndarray) -> np.ndarray:
        """``T`` at every ``zs`` by dense solves, batched (one LAPACK call per chunk), shape (F, m, m)."""
        n = self.A.shape[0]
        M = zs[:, None, None] * np.eye(n)[None, :, :] - self.A[None, :, :]
        X = np.linalg.solve(M, np.broadcast_to(self.Bw, (len(zs),) + self.Bw.shape))
        return self.Cz[None, :, :] @ X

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
                out[s:s + chunk] = self._dense_batch(zs)
        return out

    def _diag_T(self, w: np.ndarray, chunk: int = 512) -> np.ndarray:
        z = self._z(w)
        if not self.modal:
            out = np.empty((len(z), self.m), complex)
            step = max(1, 4096 // max(1, self.A.shape[0]))  # frequencies per batched solve (memory bound)
            for s in range(0, len(z), step):
                out[s:s + step] = np.diagonal(self._dense_batch(z[s:s + step]), axis1=1, axis2=2)
            return out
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

    def flops_per_frequency(self, diagonal: bool = False) -> float:
        """Complex multiply-adds at one frequency: the full ``S`` and its SVD (``diagonal``: only
        ``S_ii``, every i)."""
        n, m = self.A.shape[0], self.m
        if diagonal:
            return float(m * n if self.modal else n**3 + n * n * m)
        return float((m * m * n if self.modal else n**3 + n * n * m) + 10 * m**3)


def _group(mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct values of ``mu`` (to 12 digits) and the group of each entry."""
    keys, inv = np.unique(np.round(mu, 12), return_inverse=True)
    centres = np.array([mu[inv == g].mean() for g in range(len(keys))], complex)
    return centres, inv.ravel()


class PlantModalSensitivity:
    """Input sensitivity ``S(ω) = (I + L(ω))⁻¹`` from the open-loop modal plant (module docstring).

    Parameters
    ----------
    lm : LoopModel
        With the continuous plant ``Ac`` (n × n, 1/s) and ``Bc`` (n × m); ``A``, ``B`` (its
        zero-order hold for sampled loops) are the reference the modal form is checked against.

    Attributes
    ----------
    usable : bool
        Plant and controller diagonalisable with eigenvector condition below ``_MODAL_COND``, and the
        modal ``Ad``, ``Bd`` (or ``A``) within ``_PLANT_RTOL`` of the loop model's.  When False no
        evaluation may be made.
    error : float
        Relative max-norm error of the modal plant matrices (inf if not diagonalisable).
    """

    def __init__(self, lm: LoopModel):
        self.dt, self.m = lm.dt, len(lm.inputs)
        self.usable, self.error = False, math.inf
        if lm.Ac is None or lm.Bc is None:
            return
        lam, V = np.linalg.eig(lm.Ac)
        if not lam.size or np.linalg.cond(V) >= _MODAL_COND:
            return
        Vi = np.linalg.inv(V)
        Y = Vi @ lm.Bc  # (n, m)
        if lm.dt:
            T = lm.dt
            self._p = np.exp(lam * T)
            safe = np.where(lam == 0, 1.0, lam)
            phi = np.where(lam == 0, T, np.expm1(lam * T) / safe)
            A_modal, B_modal = (V * self._p) @ Vi, V @ (phi[:, None] * Y)
        else:
            self._p, phi = lam, np.ones_like(lam)
            A_modal, B_modal = (V * lam) @ Vi, lm.Bc.astype(complex)
        self.error = max(_rel_err(A_modal, lm.A), _rel_err(B_modal, lm.B))
        if self.error > _PLANT_RTOL or not self._controller(lm, V):
            return
        self._Y = phi[:, None] * Y  # (n, m)
        self.usable = True

    def _controller(self, lm: LoopModel, V: np.ndarray) -> bool:
        """``X₀`` (m, n), ``R`` (d, m, n) and the controller pole groups ``μ`` (d,)."""
        self._CmV = CmV = lm.Cm @ V
        self._X0 = lm.Dk @ CmV
        if not lm.Ak.size:
            self._mu, self._R = np.zeros(0, complex), np.zeros((0,) + self._X0.shape, complex)
            return True
        mu, W = np.linalg.eig(lm.Ak)
        if np.linalg.cond(W) >= _MODAL_COND:
            return False
        CkW, E = lm.Ck @ W, np.linalg.solve(W, lm.Bk) @ CmV
        self._mu, grp = _group(mu)
        self._R = np.stack([CkW[:, grp == g] @ E[grp == g] for g in range(len(self._mu))])
        return True

    def _z(self, w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, float)
        return np.exp(1j * w * self.dt) if self.dt else 1j * w

    def return_difference(self, w: np.ndarray) -> np.ndarray:
        """``I + L(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m, m)."""
        z = self._z(w)
        m, n = self._X0.shape
        out = np.empty((len(z), m, m), complex)
        U = np.empty((min(len(z), _CHUNK), m, n), complex)  # reused: allocation costs more than the products
        R, X0 = self._R.reshape(len(self._mu), m * n), self._X0.reshape(1, m * n)
        for s in range(0, len(z), _CHUNK):
            zs = z[s:s + _CHUNK]
            u = U[:len(zs)]
            flat = u.reshape(len(zs), m * n)
            np.matmul(1.0 / (zs[:, None] - self._mu[None, :]), R, out=flat)  # K(z) Cm V, stacked
            flat += X0
            np.multiply(u, (1.0 / (zs[:, None] - self._p[None, :]))[:, None, :], out=u)
            np.matmul(u.reshape(-1, n), self._Y, out=out[s:s + len(zs)].reshape(-1, m))
        np.negative(out, out=out)
        out += np.eye(m)
        return out

    def plant_response(self, w: np.ndarray) -> np.ndarray:
        """Measured plant ``Cm P(ω) = Cm V diag(φ_k / (z - p_k)) V⁻¹ B`` at ``w`` (rad/s, shape
        (F,)), shape (F, p, m) (measurement units per input unit)."""
        G = 1.0 / (self._z(w)[:, None] - self._p[None, :])
        return (self._CmV[None, :, :] * G[:, None, :]) @ self._Y

    def sensitivity(self, w: np.ndarray) -> np.ndarray:
        """``S(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m, m)."""
        return np.linalg.inv(self.return_difference(w))

    def sensitivity_diagonal(self, w: np.ndarray) -> np.ndarray:
        """``S_ii(ω)`` at ``w`` (rad/s, shape (F,)), shape (F, m)."""
        return np.diagonal(self.sensitivity(w), axis1=1, axis2=2)

    def loops(self, w: np.ndarray) -> np.ndarray:
        """Loop-at-a-time transfers ``L_i(ω) = 1 / S_ii - 1`` at ``w`` (rad/s, shape (F,)), shape (F, m)."""
        return 1.0 / self.sensitivity_diagonal(w) - 1.0

    def loop(self, w: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """``L_i(ω)`` for ``i = inputs[k]`` at ``ω = w[k]`` (rad/s; both shape (K,)), shape (K,).

        Each distinct frequency is evaluated once: ``S`` inverted where several inputs share
        it, else one LU solve for the one column of ``S``.
        """
        idx = np.asarray(inputs, int)
        if not idx.size:
            return np.zeros(0, complex)
        u, at = np.unique(np.asarray(w, float), return_inverse=True)
        at = at.ravel()
        M = self.return_difference(u)
        if len(u) < len(idx):
            return 1.0 / np.linalg.inv(M)[at, idx, idx] - 1.0
        rhs = np.zeros((len(idx), self.m, 1), complex)
        rhs[np.arange(len(idx)), idx, 0] = 1.0
        col = np.linalg.solve(M[at], rhs)[:, :, 0]
        return 1.0 / col[np.arange(len(idx)), idx] - 1.0

    def flops_per_frequency(self, diagonal: bool = False) -> float:
        """Complex multiply-adds per frequency: ``L`` and ``S`` (``diagonal``: what ``S_ii`` needs),
        plus the SVD of ``S`` for the MIMO disk margin."""
        m, n = self._X0.shape
        return float(m * m * n + len(self._mu) * m * n + m**3 + (0 if diagonal else 10 * m**3))


def _rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    scale = float(np.abs(ref).max(initial=0.0))
    return float(np.abs(a - ref).max(initial=0.0)) / (scale if scale > 0 else 1.0)
