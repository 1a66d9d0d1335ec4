"""Linear models of a line: per-zone blocks ``M_i ż_i = C_i z_i + Σ_j A_ij z_j + B_i u_i``
(paper Eqs. 28-31) and the assembled block-tridiagonal state space."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Mapping

import control
import numpy as np
import scipy.linalg
import scipy.sparse as sp

from ..line import Line, Transport, ZoneKind
from ..materials import MaterialKind
from .. import signals as sig
from ..signals import SignalKind, signal

__all__ = ["Form", "ZoneBlock", "LinearModel", "DiscreteModel", "zoh", "measurement_rows"]


def measurement_rows(line: Line, states: tuple[str, ...], tension_rows: np.ndarray, names) -> np.ndarray:
    """Rows of the measured signals ``names`` in the model's ``states``: ``t_<span>`` the span's
    row of ``tension_rows`` (the measured, damping-included tension, shape (n_spans, n)),
    ``v_<roller>`` a unit row on that speed state.

    Raises
    ------
    KeyError
        For a name that is neither a span tension nor a state.
    """
    rows = np.zeros((len(names), len(states)))
    index = {n: i for i, n in enumerate(states)}
    for k, name in enumerate(names):
        s = signal(name)
        if s.kind is SignalKind.TENSION:
            rows[k] = tension_rows[line.span_index(s.element)]
        else:
            rows[k, index[name]] = 1.0
    return rows


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Ad, Bd)`` of ``ẋ = A x + B u`` at sample time ``Ts``
    (one matrix exponential of the augmented system)."""
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A * Ts, B * Ts
    phi = scipy.linalg.expm(aug)
    return phi[:n, :n], phi[:n, n:]


class Form(str, enum.Enum):
    """Which linear model: the paper's simplified blocks or the plant's exact Jacobian."""

    SEED = "seed"
    EXACT = "exact"


@dataclass(frozen=True)
class ZoneBlock:
    """One zone's block row of the linear model.

    ``M ż = C z + Σ_other A[other] z_other + B u + E d`` with ``z`` the zone's states.

    Attributes
    ----------
    name : str
        Zone name (its driven roller).
    kind : ZoneKind
    states : tuple of str
        ``t_<span>`` for its spans, ``v_<idler>`` for its idlers, ``v_<roller>`` for its
        driven roller, in that order (the seed's z_i = [δt̃_i, δṽ_i]).
    inputs : tuple of str
        ``u_<roller>`` of its driven roller.
    disturbances : tuple of str
        ``d_<roller>`` of its rollers (idlers, then the driven roller).
    outputs : tuple of str
        Its load-cell tension (if any) and its driven roller's speed.
    M, C : ndarray (n_z, n_z)
    B : ndarray (n_z, 1)
    E : ndarray (n_z, n_d)
    A : mapping zone name -> ndarray (n_z, n_other)
        Couplings to the neighbouring zones (only neighbours appear).
    """

    name: str
    kind: ZoneKind
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    disturbances: tuple[str, ...]
    outputs: tuple[str, ...]
    M: np.ndarray
    C: np.ndarray
    B: np.ndarray
    E: np.ndarray
    A: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class LinearModel:
    """Linear model of a line around its operating point, roll radii frozen.

    Attributes
    ----------
    line : Line
        The line at the radii the model was built for.
    form : Form
    material : MaterialKind
        Law whose stiffness κ the model uses.
    transport : Transport
        Span model (the seed form is kinematic by definition).
    scaled : bool
        True: states δt̃ = δt/t_ref, δṽ = δv/v_ref (inputs stay physical, as in the paper).
        False: δt in N, δv in m/s.
    t_ref, v_ref : float
        Reference tension (N) and speed (m/s) of the scaling.
    states, inputs, disturbances, outputs : tuple of str
        Signal names; ``inputs`` are the motor inputs ``u_<roller>``, ``disturbances`` the
        torque disturbances ``d_<roller>`` (N m).
    M : ndarray (n,)
        Diagonal of the mass matrix.
    C_full, B_u, B_d : scipy.sparse.csr_array
        Assembled right-hand side: ``M ẋ = C_full x + B_u u + B_d d``.
    C_out : scipy.sparse.csr_array
        Output matrix of ``outputs`` (load-cell tensions, driven-roller speeds): a selection of
        states on an elastic web; on a damped one the tension rows are those of ``C_tension``.
    C_tension : scipy.sparse.csr_array
        Measured tension of every span (what acts on the rollers and a load cell reads) in the
        states, shape (n_spans, n), span order: ``δt_j = δt_e,j`` (the state) on an elastic web,
        ``δt_e,j + c δ(λ̇/λ)_j`` on a damped one (speed entries ``± c/L_j``, kinematic; mass balance
        ``c/L_j`` and ``-c λ_j/(λ_{j-1} L_j)``, and tension entries from the stretches in λ̇/λ).
        Scaled models: ``δt̃`` in the scaled states.
    zones : mapping zone name -> ZoneBlock
    x_op : mapping state name -> float
        Operating-point value of each state (physical units).
    """

    line: Line
    form: Form
    material: MaterialKind
    transport: Transport
    scaled: bool
    t_ref: float
    v_ref: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    disturbances: tuple[str, ...]
    outputs: tuple[str, ...]
    M: np.ndarray
    C_full: sp.csr_array
    B_u: sp.csr_array
    B_d: sp.csr_array
    C_out: sp.csr_array
    C_tension: sp.csr_array = field(repr=False)
    zones: Mapping[str, ZoneBlock] = field(repr=False)
    x_op: Mapping[str, float] = field(repr=False)

    # ------------------------------------------------------ explicit form
    @cached_property
    def A(self) -> sp.csr_array:
        """``M⁻¹ C_full`` (sparse, shape (n, n))."""
        return sp.csr_array(sp.diags_array(1.0 / self.M) @ self.C_full)

    @cached_property
    def B(self) -> sp.csr_array:
        """``M⁻¹ [B_u  B_d]`` (sparse, shape (n, n_u + n_d)); columns ``inputs + disturbances``."""
        return sp.csr_array(sp.diags_array(1.0 / self.M) @ sp.hstack([self.B_u, self.B_d]))

    @property
    def C(self) -> sp.csr_array:
        """Output matrix (sparse, shape (n_y, n))."""
        return self.C_out

    def measurement_matrix(self, names) -> np.ndarray:
        """Rows of the measured signals ``names`` (``t_<span>`` of any span, ``v_<roller>`` of any
        roller) in the model's states, dense, shape (len(names), n): what a controller that
        measures them sees (:func:`measurement_rows`)."""
        return measurement_rows(self.line, self.states, self.C_tension.toarray(), names)

    @property
    def D(self) -> np.ndarray:
        """Feed-through, zero (shape (n_y, n_u + n_d)): the damping term of a tension output
        depends on the speeds, not on the inputs."""
        return np.zeros((len(self.outputs), len(self.inputs) + len(self.disturbances)))

    @property
    def n_states(self) -> int:
        return len(self.states)

    @cached_property
    def ss_outputs(self) -> tuple[str, ...]:
        """Outputs of :attr:`ss`: ``outputs`` (load cells, driven speeds), then every other span
        tension ``t_<span>`` and roller speed ``v_<roller>`` a controller may measure (an LQR
        measures every state), so that ``control.interconnect`` connects any controller's
        ``as_statespace()`` to the plant by name."""
        more = [sig.tension(s.name) for s in self.line.spans] + [sig.speed(r.name) for r in self.line.rollers]
        return self.outputs + tuple(n for n in more if n not in self.outputs)

    def _ss_output_matrix(self) -> np.ndarray:
        """``C`` then the :meth:`measurement_matrix` rows of the added :attr:`ss_outputs`."""
        return np.vstack([self.C.toarray(), self.measurement_matrix(list(self.ss_outputs[len(self.outputs):]))])

    @cached_property
    def ss(self) -> control.StateSpace:
        """The whole line as a continuous python-control ``StateSpace`` with named signals;
        outputs :attr:`ss_outputs`, each as its sensor reads it (:meth:`measurement_matrix`)."""
        C = self._ss_output_matrix()
        return control.ss(
            self.A.toarray(),
            self.B.toarray(),
            C,
            np.zeros((C.shape[0], len(self.inputs) + len(self.disturbances))),
            states=list(self.states),
            inputs=list(self.inputs + self.disturbances),
            outputs=list(self.ss_outputs),
            name=f"{self.line.name}-{self.form.value}",
        )

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` (1/s), sorted by real part."""
        ev = scipy.linalg.eigvals(self.A.toarray())
        return ev[np.lexsort((ev.imag, ev.real))]

    def discretize(self, Ts: float) -> "DiscreteModel":
        """Zero-order-hold discretisation at sample time ``Ts`` (s).

        Raises
        ------
        ValueError
            If ``Ts`` is not a positive finite number.
        """
        if isinstance(Ts, bool) or not isinstance(Ts, (int, float)) or not math.isfinite(Ts) or Ts <= 0:
            raise ValueError(f"Ts must be a positive sample time in s (got {Ts!r})")
        Ad, Bd = zoh(self.A.toarray(), self.B.toarray(), Ts)
        return DiscreteModel(self, float(Ts), Ad, Bd)


@dataclass(frozen=True)
class DiscreteModel:
    """Zero-order-hold discretisation of a :class:`LinearModel`.

    ``x[k+1] = Ad x[k] + Bd [u[k]; d[k]]``, ``y[k] = C x[k]``.
    """

    continuous: LinearModel
    Ts: float
    Ad: np.ndarray
    Bd: np.ndarray

    @property
    def states(self) -> tuple[str, ...]:
        return self.continuous.states

    @property
    def inputs(self) -> tuple[str, ...]:
        return self.continuous.inputs

    @property
    def disturbances(self) -> tuple[str, ...]:
        return self.continuous.disturbances

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.continuous.outputs

    @property
    def C(self) -> np.ndarray:
        return self.continuous.C.toarray()

    @property
    def D(self) -> np.ndarray:
        return self.continuous.D

    @cached_property
    def ss(self) -> control.StateSpace:
        """Discrete python-control ``StateSpace`` (``dt = Ts``) with named signals, outputs as the
        continuous model's :attr:`~LinearModel.ss_outputs`."""
        c = self.continuous
        C = c._ss_output_matrix()
        return control.ss(
            self.Ad, self.Bd, C, np.zeros((C.shape[0], self.Bd.shape[1])), self.Ts,
            states=list(c.states), inputs=list(c.inputs + c.disturbances), outputs=list(c.ss_outputs),
            name=f"{c.line.name}-{c.form.value}-zoh",
        )


def freeze(mapping: dict) -> Mapping:
    """Read-only view of a dict."""
    return MappingProxyType(mapping)
