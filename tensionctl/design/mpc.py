"""Linear MPC of the whole line, offset-free, solved with OSQP in sparse form.

Model: the zero-order-hold discretisation of the exact linear model (design material, current
roll radii), in deviations ``x̃ = x - x_op``, ``ũ = u - u_op``, scaled so that every variable
is O(1) (states by their zone setpoint or the line speed, inputs by their torque limit).
Offset-free tracking uses a constant state-disturbance model: each step estimates
``d̂ ← d̂ + β (x̃_k - A x̃_{k-1} - B ũ_{k-1} - d̂)`` from the measured state and predicts with
``x̃_{k+1} = A x̃_k + B ũ_k + d̂``; any constant model error or load is absorbed by ``d̂`` and
the tracked outputs settle on their references.

On a damped web (``web.damping``) the model's tension states are the elastic tensions t_e and a
load cell reads ``t_e + c λ̇/λ``: the step maps the measurements to the state by the model's
measurement map, ``x̃ = C_y⁻¹ (y - y_op)`` (:func:`~tensionctl.design.lqr.measurement_map`),
and the tracking cost weighs the tracked outputs as the model's output rows give them (the
load cells' reading); the bands constrain the states (the elastic tensions, equal to the
reading in steady state).

QP over the horizon N (decision vector ``[x̃_1..x̃_N, ũ_0..ũ_{N-1}, ε]``)::

    min  Σ_k (C_y x̃_k - ỹ_ref)' Q_y (C_y x̃_k - ỹ_ref) + Σ_k Δũ_k' R_Δ Δũ_k + ρ Σ ε + ρ_2 ε'ε
    s.t. x̃_{k+1} = A x̃_k + B ũ_k + d̂,  x̃_0 measured
         |u| ≤ limit                            (hard, every step)
         band_lo - ε ≤ x / scale ≤ band_hi + ε   (soft: every span tension and roller speed)
         ε ≥ 0

The constraint matrix and Hessian are built once; each step writes only the vectors that change
into preallocated buffers (the equality right-hand side from x̃_0 and d̂, the linear cost from the
reference and the last input), passes them to OSQP in one update and warm-starts: from the previous
solution shifted one step along the horizon (primal and dual) when the state moved as that plan
predicted, else from the previous solution as it is (see :meth:`MPCController._warm_start`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import control
import numpy as np
import osqp
import scipy.sparse as sp

from .. import signals as sig
from ..line import Line
from ..linear import linearize
from .base import Controller, DesignError, check_material, designs, numerics
from .lqr import measurement_map
from .settings import MPCSettings

__all__ = ["MPCController", "design_mpc", "MPCPrediction", "cvxpy_problem"]

_CHECK_TERMINATION = 5
"""OSQP evaluates its termination criteria (same ``eps_abs``/``eps_rel``) every this many
iterations. Its default, 25, makes every warm-started solve last at least 25 iterations where 5 to
10 reach the tolerance; a check costs about half an iteration, so checking every iteration is no
faster than every 5th."""

_DENSE_LIMIT = 5e7
"""Most entries of the dense prediction matrix (horizon² × states × inputs, 400 MB) that
:meth:`MPCController.as_statespace` forms for margins and Bode plots; a longer horizon is refused at
design time, with the field to change, instead of exhausting memory later."""

_SHIFT_FACTOR = 0.5
"""The shifted warm start is taken only when it misses the new QP by less than this fraction of
what the unshifted one misses (see :meth:`MPCController._warm_start`)."""


def _shift_index(blocks: int, width: int) -> np.ndarray:
    """Indices that move ``blocks`` consecutive blocks of ``width`` entries one block earlier,
    repeating the last block (the shift of a trajectory along the horizon)."""
    idx = np.arange(blocks * width).reshape(blocks, width)
    return np.concatenate([idx[1:], idx[-1:]]).ravel()


@dataclass(frozen=True)
class MPCPrediction:
    """The last solve's predicted trajectory (physical units, absolute).

    Attributes
    ----------
    x : ndarray (N, n_states)
        Predicted states x_1..x_N.
    u : ndarray (N, n_inputs)
        Planned inputs u_0..u_{N-1}.
    slack : ndarray (n_states,)
        Largest band violation of each state over the horizon (scaled units; 0 if none).
    status : str
        OSQP status.
    """

    x: np.ndarray
    u: np.ndarray
    slack: np.ndarray
    status: str


@dataclass(frozen=True)
class _Solution:
    """The last successful QP solve (scaled): its initial state ``x0``, primal ``z``, dual ``y``."""

    x0: np.ndarray
    z: np.ndarray
    y: np.ndarray
    status: str


class MPCController(Controller):
    """Offset-free linear MPC (see the module docstring); build it with :func:`design_mpc`."""

    def __init__(self, settings: MPCSettings, line: Line, material) -> None:
        super().__init__(settings, line, material)
        self.horizon = settings.horizon
        Ts = settings.sample_time
        with numerics("MPC: zero-order-hold model of the line"):
            model = linearize(line, "exact", material=material)
            self.model = model
            dm = model.discretize(Ts)
        n, m = model.n_states, len(model.inputs)
        if not (np.all(np.isfinite(dm.Ad)) and np.all(np.isfinite(dm.Bd))):
            raise DesignError(f"MPC: the zero-order-hold model at sample time {Ts:g} s is not finite (a mode of "
                              "the line grows too fast over one sample)", "sample_time")
        dense = float(self.horizon) ** 2 * n * m
        if dense > _DENSE_LIMIT:
            raise DesignError(
                f"MPC: horizon {self.horizon} on a line of {n} states and {m} inputs makes the unconstrained "
                f"law's dense prediction matrix (horizon² × states × inputs = {dense:.3g} entries, which margins "
                f"and Bode plots need) larger than {_DENSE_LIMIT:.0e}; shorten the horizon to at most "
                f"{int(math.sqrt(_DENSE_LIMIT / (n * m)))}", "horizon")
        self.Ad, self.Bd = dm.Ad, dm.Bd[:, :m]
        self._built_radii = (line.unwind.radius, line.rewind.radius)
        self.n, self.m = n, m
        self.x_op = np.array([model.x_op[s] for s in model.states])
        self._layout = model.states
        # tracked outputs: each zone's load cell, the master's speed
        tracked = [sig.tension(line.spans[z.setpoint_span].name) for z in line.zones if z.setpoint_span is not None]
        tracked.append(sig.speed(line.master))
        self.tracked = tuple(tracked)
        self.Cy = model.measurement_matrix(tracked)  # a selection of states on an elastic web
        self._y_op_tracked = np.array([self.x_op[model.states.index(name)] for name in tracked])
        mapped = measurement_map(line, material, model.states)
        self._meas_map = None if mapped is None else mapped[0]
        # scales: tensions by their zone setpoint, speeds by the line speed
        zone_setpoint = {}
        for z in line.zones:
            for j in z.spans:
                zone_setpoint[line.spans[j].name] = line.spans[z.setpoint_span].tension
        states = [sig.signal(s) for s in model.states]
        is_t = [s.kind is sig.SignalKind.TENSION for s in states]
        self.scale = np.array([zone_setpoint[s.element] if t else line.speed for s, t in zip(states, is_t)])
        ratio = np.array([self.ff.speed_ratio[line.roller_index(s.element)] if s.kind is sig.SignalKind.SPEED else 1.0
                          for s in states])
        lo = np.where(is_t, settings.tension_band[0], settings.speed_band[0] * ratio)
        hi = np.where(is_t, settings.tension_band[1], settings.speed_band[1] * ratio)
        self.band = (lo, hi)  # in units of scale (absolute x / scale)
        self.Qy = np.diag(
            [settings.tension_weight / self.scale[model.states.index(t)] ** 2 if sig.signal(t).kind is sig.SignalKind.TENSION
             else settings.speed_weight / line.speed**2 for t in tracked]
        )
        self.Rd = np.diag(settings.input_rate_weight / self.limits**2)
        try:
            with numerics("MPC: QP set-up"):
                self._build()
        except (osqp.OSQPException, osqp.SolverError) as exc:
            raise DesignError(f"MPC: OSQP refused the QP ({exc or type(exc).__name__}); the line's model or the "
                              "weights are too ill-conditioned") from None
        self._reset_state()

    # ---------------------------------------------------------------- QP
    def _build(self) -> None:
        """Set up the QP in scaled variables: states / scale, inputs / torque limit (O(1))."""
        n, m, N = self.n, self.m, self.horizon
        Dx, Du = self.scale, self.limits
        self.As = self.Ad / Dx[:, None] * Dx[None, :]
        self.Bs = self.Bd / Dx[:, None] * Du[None, :]
        As, Bs = sp.csc_matrix(self.As), sp.csc_matrix(self.Bs)
        nX, nU, nE = N * n, N * m, n
        self._sizes = (nX, nU, nE)
        # equality: x̃_{k+1} - A x̃_k - B ũ_k = d̂ (k = 0: right-hand side A x̃_0 + d̂)
        Aeq = sp.hstack([
            sp.eye(nX) - sp.kron(sp.eye(N, k=-1), As),
            -sp.kron(sp.eye(N), Bs),
            sp.csc_matrix((nX, nE)),
        ])
        Ain_u = sp.hstack([sp.csc_matrix((nU, nX)), sp.eye(nU), sp.csc_matrix((nU, nE))])
        E = sp.kron(np.ones((N, 1)), sp.eye(n))
        Ain_lo = sp.hstack([sp.eye(nX), sp.csc_matrix((nX, nU)), E])
        Ain_hi = sp.hstack([sp.eye(nX), sp.csc_matrix((nX, nU)), -E])
        Aeps = sp.hstack([sp.csc_matrix((nE, nX + nU)), sp.eye(nE)])
        self.A_qp = sp.vstack([Aeq, Ain_u, Ain_lo, Ain_hi, Aeps], format="csc")
        lo, hi = self.band
        off = self.x_op / self.scale
        self._l_fixed = np.concatenate([
            np.zeros(nX), np.tile((-self.limits - self.u0) / Du, N), np.tile(lo - off, N),
            np.full(nX, -np.inf), np.zeros(nE),
        ])
        self._u_fixed = np.concatenate([
            np.zeros(nX), np.tile((self.limits - self.u0) / Du, N), np.full(nX, np.inf),
            np.tile(hi - off, N), np.full(nE, np.inf),
        ])
        # cost: tracking on x̃_k, rate Δũ_k = ũ_k - ũ_{k-1} (ũ_{-1} the last applied input)
        self.Cy_s = self.Cy * Dx[None, :]
        Px = self.Cy_s.T @ self.Qy @ self.Cy_s
        self.Rd_s = self.Rd * np.outer(Du, Du)
        D = sp.eye(N) - sp.eye(N, k=-1)  # first differences over the horizon
        Pu = sp.kron(D.T @ D, sp.csc_matrix(self.Rd_s))
        rho = self.settings.soft_penalty
        self.P_qp = sp.block_diag([sp.kron(sp.eye(N), 2.0 * sp.csc_matrix(Px)), 2.0 * Pu, 2e-2 * rho * sp.eye(nE)],
                                  format="csc")
        self._q_eps = np.full(nE, rho)
        # per-step vectors: preallocated; each step overwrites only the entries that change
        self._q = np.concatenate([np.zeros(nX + nU), self._q_eps])
        self._l, self._u = self._l_fixed.copy(), self._u_fixed.copy()
        self._ref_gain = -2.0 * self.Cy_s.T @ self.Qy  # q of every x̃_k = ref_gain @ ỹ_ref
        self._rate_gain = -2.0 * self.Rd_s  # q of ũ_0 = rate_gain @ ũ_{-1}
        self._y_op = self._y_op_tracked  # the tracked outputs at the operating point
        self._master_ratio = float(self.ff.speed_ratio[self.line.master_index])
        # shifted warm start: the last solution one step further along the horizon
        nC = self.A_qp.shape[0]
        self._shift_x = np.concatenate([_shift_index(N, n), nX + _shift_index(N, m), np.arange(nX + nU, nX + nU + nE)])
        self._shift_y = np.concatenate([
            _shift_index(N, n), nX + _shift_index(N, m), nX + nU + _shift_index(N, n),
            2 * nX + nU + _shift_index(N, n), np.arange(3 * nX + nU, nC),
        ])
        # cold start: x = 0 and the duals every solve has while no band binds (ε = 0 and its
        # bound's multiplier balancing the penalty ρ); the all-zero default leaves OSQP to find them
        self._cold_y = np.zeros(nC)
        self._cold_y[3 * nX + nU :] = -self._q_eps
        if not all(np.all(np.isfinite(a.data)) for a in (self.P_qp, self.A_qp)):
            raise DesignError("MPC: the QP's matrices are not finite (the line's model or the weights are too "
                              "ill-conditioned)")
        self.solver = osqp.OSQP()
        self.solver.setup(
            self.P_qp, self._q.copy(), self.A_qp, self._l_fixed.copy(), self._u_fixed.copy(),
            eps_abs=self.settings.eps, eps_rel=self.settings.eps, max_iter=self.settings.max_iter,
            check_termination=_CHECK_TERMINATION, warm_starting=True, polishing=False, verbose=False,
        )

    def _fill_vectors(self, x0: np.ndarray, d: np.ndarray, u_last: np.ndarray, y_ref: np.ndarray) -> None:
        """Write the per-step entries of ``q``, ``l``, ``u`` into the preallocated buffers (the
        fixed entries were set once by :meth:`_build`); arguments as :meth:`qp_vectors`."""
        nX, n, m = self._sizes[0], self.n, self.m
        self._q[:nX].reshape(self.horizon, n)[:] = self._ref_gain @ y_ref
        self._q[nX : nX + m] = self._rate_gain @ u_last
        rhs = self._l[:nX].reshape(self.horizon, n)
        rhs[:] = d
        rhs[0] += self.As @ x0
        self._u[:nX] = self._l[:nX]

    def qp_vectors(
        self, x0: np.ndarray, d: np.ndarray, u_last: np.ndarray, y_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The QP's per-step vectors, as :meth:`step` passes them to OSQP.

        Parameters
        ----------
        x0 : ndarray (n_states,)
            Measured state deviation x̃_0, scaled (state / its scale).
        d : ndarray (n_states,)
            Disturbance estimate d̂, scaled like ``x0``.
        u_last : ndarray (n_inputs,)
            Last applied input deviation ũ_{-1}, scaled (torque / its limit).
        y_ref : ndarray (n_tracked,)
            Tracked-output reference deviation ỹ_ref, physical units (N, m/s).

        Returns
        -------
        q, l, u : ndarray
            Linear cost and constraint bounds (fresh copies).
        """
        self._fill_vectors(x0, d, u_last, y_ref)
        return self._q.copy(), self._l.copy(), self._u.copy()

    # ------------------------------------------------------------ control
    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self._layout + (sig.radius(self.line.unwind.name), sig.radius(self.line.rewind.name))

    def _reset_state(self) -> None:
        self._x_prev: np.ndarray | None = None  # last measured x̃, scaled
        self._u_prev = np.zeros(self.m)  # last applied ũ, scaled
        self._d = np.zeros(self.n)  # disturbance estimate, scaled
        self._solution: _Solution | None = None  # last successful solve
        self._prediction: MPCPrediction | None = None

    @property
    def prediction(self) -> MPCPrediction | None:
        """The last successful solve's prediction (None before one); built on first access."""
        if self._prediction is None and self._solution is not None:
            z, status = self._solution.z, self._solution.status
            nX, nU, _ = self._sizes
            self._prediction = MPCPrediction(
                x=z[:nX].reshape(self.horizon, self.n) * self.scale + self.x_op,
                u=z[nX : nX + nU].reshape(self.horizon, self.m) * self.limits + self.u0,
                slack=z[nX + nU :].copy(),
                status=status,
            )
        return self._prediction

    def _y_ref(self, r: np.ndarray) -> np.ndarray:
        """Tracked-output reference deviation ỹ_ref (N, m/s) from a reference vector ``r``."""
        y = np.empty(len(r))
        y[:-1] = r[:-1]
        y[-1] = self._master_ratio * r[-1]
        y -= self._y_op
        return y

    def estimate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled ``(x̃_0, d̂)`` from a measured state ``x`` (absolute); updates the estimate."""
        xs = (x - self.x_op) / self.scale
        if self._x_prev is not None:
            innovation = xs - self.As @ self._x_prev - self.Bs @ self._u_prev - self._d
            self._d = self._d + self.settings.disturbance_gain * innovation
        self._x_prev = xs
        return xs, self._d

    # ------------------------------------------------------ re-linearising
    def _radii_moved(self, R0: float, Rn: float) -> bool:
        """Whether a roll radius moved by more than ``relinearise`` of its core-to-full range
        since the model was built."""
        tol = self.settings.relinearise
        if tol is None:
            return False
        for roll, R, built in ((self.line.unwind, R0, self._built_radii[0]),
                               (self.line.rewind, Rn, self._built_radii[1])):
            if abs(R - built) > tol * (roll.full_radius - roll.core_radius):
                return True
        return False

    def _at_radii(self, R0: float, Rn: float) -> "MPCController":
        """A fresh MPC of the same settings with its model at roll radii ``(R0, Rn)`` (clamped to
        [core, full]); its ``line`` is that line."""
        u, r = self.line.unwind, self.line.rewind
        R0 = min(max(float(R0), u.core_radius), u.full_radius)
        Rn = min(max(float(Rn), r.core_radius), r.full_radius)
        return MPCController(self.settings, self.line.with_radii({u.name: R0, r.name: Rn}), self.material)

    def _relinearise(self, R0: float, Rn: float) -> None:
        """Rebuild the model and the QP at radii ``(R0, Rn)``, keeping the controller's memory:
        the last measured state and the disturbance estimate (deviations of tensions and speeds,
        whose operating point does not depend on the radii) and the last applied input (its
        deviation re-expressed around the new steady input; before any step, the steady input
        there)."""
        fresh = self._at_radii(R0, Rn)
        u_last = self.u0 + self._u_prev * self.limits
        for key in ("Ad", "Bd", "As", "Bs", "model", "u0", "op", "ff", "A_qp", "P_qp", "_l_fixed", "_u_fixed", "_l",
                    "_u", "_q", "solver", "_cold_y", "_built_radii"):
            setattr(self, key, getattr(fresh, key))
        # no step since the last reset: no input applied yet, start from the steady one here
        self._u_prev = np.zeros(self.m) if self._x_prev is None else (u_last - self.u0) / self.limits
        self._solution, self._prediction = None, None  # the new QP starts cold
        self.info.relinearised += 1

    def step(self, measurements, references, dt: float | None = None) -> np.ndarray:
        self._dt(dt)
        y = self._vector(measurements, self.measurement_names)
        r = self._vector(references, self.reference_names)
        if self._radii_moved(y[-2], y[-1]):
            self._relinearise(y[-2], y[-1])
        x = y[:-2]
        if self._meas_map is not None:  # a damped web: the state from the load cells' t_e + c λ̇/λ
            x = self.x_op + self._meas_map @ (x - self.x_op)
        xs, d = self.estimate(x)
        self._fill_vectors(xs, d, self._u_prev, self._y_ref(r))
        solver = self.solver
        solver.update(q=self._q, l=self._l, u=self._u)
        self._warm_start(xs)
        t0 = time.perf_counter()
        res = solver.solve(raise_error=False)
        self.info.solve_time = time.perf_counter() - t0
        status = str(res.info.status)
        self.info.status = status
        z = res.x
        if status in ("solved", "solved inaccurate") and z is not None and np.all(np.isfinite(z)):
            nX = self._sizes[0]
            u0s = z[nX : nX + self.m].copy()
            self._solution = _Solution(x0=xs, z=z.copy(), y=res.y.copy(), status=status)
            self._prediction = None
        else:
            self.info.failed_steps += 1
            u0s = self._u_prev  # hold the last input
            self._solution = None  # the next solve starts cold
        u_sat, _ = self._saturate(self.u0 + u0s * self.limits)
        self._u_prev = (u_sat - self.u0) / self.limits
        return u_sat

    def _warm_start(self, x0: np.ndarray) -> None:
        """Warm-start OSQP for the QP from state ``x0`` (scaled) with the better of two guesses.

        The last solution shifted one step along the horizon (primal and dual, the last stage
        repeated) is the right guess when the state moved as that plan predicted and the plan
        ends at rest; the last solution as it is (OSQP's own warm start, kept by not calling
        ``warm_start``) is the right one when the state barely moved. The shifted guess is taken
        when it misses the new constraints clearly less: the largest of ``|x̃_1 - x̃_0|`` and
        ``|x̃_N - x̃_{N-1}|`` (old plan) below ``_SHIFT_FACTOR`` times ``|x̃_0 - x̃_0^old|`` (scaled
        units). A finite horizon without terminal cost can keep planning a move it never makes;
        shifting such a plan every step costs ten times the iterations. Near steady state the
        unshifted guess lets the iterate keep converging from step to step (shifting there would
        leave each step's answer only just inside the tolerance, a small tracking offset).
        Without a previous solution: x = 0 and the duals of the unbound bands (``_cold_y``).
        """
        last = self._solution
        if last is None:
            self.solver.warm_start(x=np.zeros(self.A_qp.shape[1]), y=self._cold_y)
            return
        X = last.z[: self._sizes[0]].reshape(self.horizon, self.n)
        shifted_miss = max(np.abs(X[0] - x0).max(), np.abs(X[-1] - X[-2]).max()) if self.horizon > 1 else np.inf
        if shifted_miss < _SHIFT_FACTOR * np.abs(last.x0 - x0).max():
            self.solver.warm_start(x=last.z[self._shift_x], y=last.y[self._shift_y])

    def as_statespace(self, discrete: bool | None = None,
                      radii: tuple[float, float] | None = None) -> control.StateSpace:
        """The unconstrained MPC law (no active bounds) as a discrete linear system, deviations.

        Then the first move is linear: ``ũ_0 = -K_x x̃_0 - K_d d̂ + K_u ũ_{-1} + K_r ỹ_ref``.
        Controller states: the estimate d̂, the last measured x̃ and the last input ũ (scaled
        internally; inputs and outputs in physical units).  With ``radii``, the law of the MPC
        re-linearised there (``relinearise``): the model the controller would hold at those
        radii; without ``relinearise`` (null) the model stays at the design radii.
        """
        if discrete is False:
            raise ValueError("MPC is a discrete-time controller")
        if radii is not None and self.settings.relinearise is not None and not np.allclose(
                radii, self._built_radii, rtol=1e-12, atol=0.0):
            return self._at_radii(*radii).as_statespace()
        n, m, N = self.n, self.m, self.horizon
        nX, nU, nE = self._sizes
        # eliminate the dynamics: X = Fx x0 + Fd d + H U
        Fx, Fd, H = np.zeros((nX, n)), np.zeros((nX, n)), np.zeros((nX, nU))
        Sk = np.zeros((n, n))
        powers = [np.eye(n)]
        for k in range(1, N + 1):
            powers.append(self.As @ powers[-1])
        for k in range(N):
            Sk = Sk + powers[k]
            Fx[k * n : (k + 1) * n] = powers[k + 1]
            Fd[k * n : (k + 1) * n] = Sk
            for j in range(k + 1):
                H[k * n : (k + 1) * n, j * m : (j + 1) * m] = powers[k - j] @ self.Bs
        PX = self.P_qp[:nX, :nX].toarray()
        PU = self.P_qp[nX : nX + nU, nX : nX + nU].toarray()
        Hess = H.T @ PX @ H + PU
        # linear terms: q_X = Qr y_ref (stacked), q_U = Uq u_last (first block)
        Qr = np.tile(self._ref_gain, (N, 1))
        Uq = np.zeros((nU, m))
        Uq[:m] = self._rate_gain
        first = np.linalg.solve(Hess, np.hstack([H.T @ PX @ Fx, H.T @ PX @ Fd, Uq, H.T @ Qr]))[:m]
        Kx, Kd, Ku, Kr = (-first[:, :n], -first[:, n : 2 * n], -first[:, 2 * n : 2 * n + m], -first[:, 2 * n + m :])
        # ũ0 = Kx xs + Kd d + Ku u_prev + Kr yr  (scaled), with yr = R_sel δr / (C_y scale)
        beta = self.settings.disturbance_gain
        # controller state c = [d, x_prev, u_prev] (scaled); measurement xs = δx / scale
        Sx = np.diag(1.0 / self.scale)
        if self._meas_map is not None:  # measurements to the state: δx = C_y⁻¹ δy
            Sx = Sx @ self._meas_map
        nr = len(self.reference_names)
        Rsel = np.zeros((len(self.tracked), nr))
        Rsel[: nr - 1, : nr - 1] = np.eye(nr - 1)
        Rsel[-1, -1] = self.ff.speed_ratio[self.line.master_index]
        # d_new = (1-β) d + β (xs - As x_prev - Bs u_prev)
        Dd = np.hstack([(1 - beta) * np.eye(n), -beta * self.As, -beta * self.Bs])
        Ddx = beta * Sx
        # u (scaled) = Kx xs + Kd d_new + Ku u_prev + Kr yr
        Cu = Kd @ Dd + np.hstack([np.zeros((m, 2 * n)), Ku])
        Du_x = Kx @ Sx + Kd @ Ddx
        Du_r = Kr @ Rsel
        L = np.diag(self.limits)
        A = np.vstack([Dd, np.zeros((n, 2 * n + m)), Cu])
        B = np.vstack([np.hstack([Ddx, np.zeros((n, nr))]), np.hstack([Sx, np.zeros((n, nr))]), np.hstack([Du_x, Du_r])])
        C = L @ Cu
        D = L @ np.hstack([Du_x, Du_r])
        return control.ss(
            A, B, C, D, self.sample_time,
            states=[f"d_{s}" for s in self._layout] + [f"xprev_{s}" for s in self._layout]
            + [f"uprev_{u}" for u in self.input_names],
            inputs=list(self._layout) + list(self.reference_names),
            outputs=list(self.input_names),
            name=self.name,
        )


@designs
def design_mpc(settings: MPCSettings, line: Line) -> MPCController:
    """Build the MPC (its QP is set up once here)."""
    return MPCController(settings, line, check_material(line, settings.material))


def cvxpy_problem(controller: MPCController):
    """The same QP written with cvxpy, with DPP parameters for the vectors that change per
    step, for cross-checks and benchmarks (same scaled variables as the OSQP problem).

    Returns ``(problem, params, variables)``: ``params`` a dict of cvxpy Parameters ``x0``,
    ``d``, ``u_last``, ``y_ref`` (scaled, as :meth:`MPCController.qp_vectors` takes them) and
    ``variables`` the tuple ``(X, U, eps)`` with X of shape (N, n), U of shape (N, m).
    """
    import cvxpy as cp

    c = controller
    N, n, m = c.horizon, c.n, c.m
    X, U, eps = cp.Variable((N, n)), cp.Variable((N, m)), cp.Variable(n)
    par = {"x0": cp.Parameter(n), "d": cp.Parameter(n), "u_last": cp.Parameter(m), "y_ref": cp.Parameter(len(c.tracked))}
    lo, hi = c.band
    off = c.x_op / c.scale
    Lq = np.linalg.cholesky(c.Qy)
    Lr = np.linalg.cholesky(c.Rd_s)
    cons, cost = [eps >= 0], 0
    for k in range(N):
        prev = par["x0"] if k == 0 else X[k - 1]
        cons.append(X[k] == c.As @ prev + c.Bs @ U[k] + par["d"])
        cons += [U[k] >= (-c.limits - c.u0) / c.limits, U[k] <= (c.limits - c.u0) / c.limits]
        cons += [X[k] + eps >= lo - off, X[k] - eps <= hi - off]
        du = U[k] - (par["u_last"] if k == 0 else U[k - 1])
        cost += cp.sum_squares(Lq.T @ (c.Cy_s @ X[k] - par["y_ref"])) + cp.sum_squares(Lr.T @ du)
    rho = c.settings.soft_penalty
    cost += rho * cp.sum(eps) + 1e-2 * rho * cp.sum_squares(eps)
    return cp.Problem(cp.Minimize(cost), cons), par, (X, U, eps)
