"""A generic linear state-space controller: H∞, LQG or a user's own design is its matrices.

The law, in the controllers' signal convention (:mod:`.base`)::

    x[k+1] = A x[k] + B w[k]
    u[k]   = u_ff[k] + C x[k] + D w[k],     clipped at the torque limits

``w = [y - y_op; r - r_op]``: the deviations of the measurements ``y`` (the system's inputs
``t_<span>`` N, ``v_<roller>`` m/s, in the system's order) and of the references ``r``
(``r_t_<span>`` N of every tension zone, then ``r_v`` m/s) from the design's operating point;
``u`` the inputs of the driven rollers, ``u_ff`` the steady-state and inertia feed-forward of
:class:`~.base.Feedforward` (``u0``, the steady input, when ``feedforward`` is off).  This is the
form every controller's :meth:`~.base.Controller.as_statespace` has, so a PI's or LQR's linear
form rebuilds that controller (without its gain schedule and, for the PI, its prefiltered
feed-forward).

A continuous system (``dt`` None: ``x' = A x + B w``) is discretised at the sample time by
zero-order hold (default; an integrator ``1/s`` becomes the forward-Euler ``T/(z - 1)`` the PI
and LQR steps use) or Tustin; a continuous controller (``sample_time`` None) is discretised at
each step's ``dt``.  A discrete system runs at its own sample time only.

Anti-windup is the PI's and LQR's conditional integration, per state of the system as given: in
a step in which output ``i`` is clipped (``push_i`` the sign of its excess), state ``j`` is held
(``x_j[k+1] = x_j[k]``) if its update ``Δx_j = (A x + B w)_j - x_j`` pushes a clipped output
further, ``sign(C_ij Δx_j) = push_i`` with ``C_ij ≠ 0``.  For an LQR's form (states its
integrals, ``A = I``) this is the LQR's own rule.  It is coordinate-dependent: it suits states
that are integrators or slow modes; ``windup_states`` names the states it may hold (a PI's
filters must keep running), ``anti_windup: none`` turns it off.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import control
import numpy as np
import scipy.signal
from pydantic import ValidationError

from ... import signals as sig
from ..._kernel_types import StateSpaceMemory, StateSpaceParams, contiguous
from ...line import Line
from ..base import Controller, DesignError, check_material, designs, numerics
from ..settings_base import plain_schema_error
from .settings import (AntiWindup, Discretize, StateSpaceSettings, statespace_shape_problem, statespace_signal_problem)

__all__ = ["StateSpaceController", "design_statespace", "discretize", "settings_from_system"]


def discretize(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float,
               method: Discretize | str = Discretize.ZOH) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The discrete ``(A_d, B_d, C_d, D_d)`` of the continuous system ``(A, B, C, D)`` at the
    sample time ``T`` (s): ``zoh`` (``C``, ``D`` unchanged) or ``tustin`` (bilinear,
    ``scipy.signal.cont2discrete(..., 'bilinear')``).

    Shapes: A (n, n), B (n, m), C (p, n), D (p, m); ``n = 0`` is a static gain, returned as it is.
    """
    method = Discretize(method)
    if A.shape[0] == 0:
        return A.copy(), B.copy(), C.copy(), D.copy()
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), T, method="zoh" if method is Discretize.ZOH
                                                   else "bilinear")
    return (np.ascontiguousarray(Ad, float), np.ascontiguousarray(Bd, float), np.ascontiguousarray(Cd, float),
            np.ascontiguousarray(Dd, float))


def _matrix(rows: list[list[float]], r: int, c: int) -> np.ndarray:
    return np.array(rows, float).reshape(r, c) if r and c else np.zeros((r, c))


class StateSpaceController(Controller):
    """A linear controller given by its matrices, with feed-forward, torque saturation and
    conditional anti-windup (module docstring).

    Build it with :func:`design_statespace` (a design file's ``method: statespace`` entry),
    :meth:`from_system` (a python-control system with named signals), :meth:`from_controller`
    (another controller's linear form) or :func:`tensionctl.load_gains`.

    Attributes
    ----------
    A, B, C, D : ndarray
        The system as given (continuous if :attr:`continuous`), columns of B and D reordered to
        ``measurement_names[:-2] + reference_names``, rows of C and D to ``input_names``: A
        (n, n), B (n, n_w), C (n_u, n), D (n_u, n_w); units of ``u`` per unit of ``w`` (N,
        m/s) and of the states.
    state_names : tuple of str
    continuous : bool
        The matrices are continuous-time (``dt: null``).
    y_op, r_op : ndarray
        The operating point ``w`` is measured from: measurements (without the radii) and
        references (N, m/s).
    """

    def __init__(self, settings: StateSpaceSettings, line: Line, material) -> None:
        super().__init__(settings, line, material)
        s = settings
        n, m, p = len(s.A), len(s.inputs), len(s.outputs)
        self._meas = tuple(name for name in s.inputs if not sig.signal(name).kind.is_reference)
        cols = [s.inputs.index(name) for name in self._meas + self.reference_names]
        rows = [s.outputs.index(name) for name in self.input_names]
        self.A = _matrix(s.A, n, n)
        self.B = np.ascontiguousarray(_matrix(s.B, n, m)[:, cols])
        self.C = np.ascontiguousarray(_matrix(s.C, p, n)[rows, :])
        self.D = np.ascontiguousarray(_matrix(s.D, p, m)[np.ix_(rows, cols)])
        self.state_names = s.state_names()
        self.continuous = s.dt is None
        self.method = s.discretize or Discretize.ZOH
        self.y_op = self.measurements_at_operating_point()[:-2]
        self.r_op = self.references_at_operating_point()
        hold = np.zeros(n, bool)
        if s.anti_windup is AntiWindup.CONDITIONAL:
            hold[:] = True if s.windup_states is None else [name in s.windup_states for name in self.state_names]
        self.hold = hold
        self._disc: tuple[float | None, tuple] = (None, ())
        if self.sample_time is not None:
            self.discrete_matrices(self.sample_time)  # fails here, at design, if it is not finite
        self._reset_state()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_system(cls, sys: control.StateSpace | control.TransferFunction, line: Line,
                    settings: StateSpaceSettings | Mapping[str, Any] | None = None) -> "StateSpaceController":
        """The controller that runs the python-control system ``sys`` on ``line``.

        Parameters
        ----------
        sys : control.StateSpace or control.TransferFunction
            Inputs named ``t_<span>``, ``v_<roller>`` (measurements of ``line``, any of them)
            and every reference ``r_t_<span>``, ``r_v``, in any order; outputs ``u_<roller>`` of
            every driven roller; in deviations from the operating point (module docstring).
            Continuous (``dt = 0``) or discrete with a sample time (``dt > 0``, s).
        line : Line
        settings : StateSpaceSettings or mapping, optional
            The other settings (``name``, default ``"statespace"``; ``torque_limits``,
            ``material``, ``model``, ``feedforward``, ``anti_windup``, ``windup_states``,
            ``discretize``, ``sample_time``); its matrices and signal names, if any, are
            replaced by the system's.

        Raises
        ------
        DesignError
            Naming the field (``inputs[2]``, ``outputs``, ``dt``, ...) for a name that is not a
            signal of the line, a missing reference or output, a system without a sample time.
        """
        return design_statespace(settings_from_system(sys, settings), line)

    @classmethod
    def from_controller(cls, ctrl: Controller, name: str | None = None, **settings: Any) -> "StateSpaceController":
        """The state-space controller of another controller's linear form
        (``ctrl.as_statespace()`` at the design line's radii) on the same line, with its
        material, model form, torque limits, sample time and feed-forward setting; ``settings``
        override them (``name`` default ``<ctrl.name>-ss``)."""
        base = {"name": name or f"{ctrl.name}-ss"[:64], "material": ctrl.material.value,
                "torque_limits": dict(ctrl.settings.torque_limits),
                "feedforward": bool(getattr(ctrl.settings, "feedforward", True))}
        if ctrl.settings.model is not None:
            base["model"] = ctrl.settings.model.model_dump(mode="json")
        if ctrl.sample_time is None:
            base["sample_time"] = None
        base.update(settings)
        return design_statespace(settings_from_system(ctrl.as_statespace(), base), ctrl.line)

    # ------------------------------------------------------------------ the law
    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self._meas + (sig.radius(self.line.unwind.name), sig.radius(self.line.rewind.name))

    def _reset_state(self) -> None:
        self.x = np.zeros(self.A.shape[0])

    def discrete_matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_d, B_d, C_d, D_d)`` the step runs at the time step ``dt`` (s): the matrices of
        a discrete system (``dt`` must be its sample time), or a continuous one's discretised
        at ``dt`` (cached for the last ``dt``).

        Raises
        ------
        ValueError
            A discrete system asked for another time step.
        DesignError
            A discretisation that is not finite (Tustin with a pole at ``2/dt``).
        """
        if not self.continuous:
            if not math.isclose(dt, self.sample_time, rel_tol=1e-9, abs_tol=0.0):
                raise ValueError(f"controller {self.name!r} is a discrete system at {self.sample_time!r} s; "
                                 f"it cannot step at {dt!r} s")
            return self.A, self.B, self.C, self.D
        if self._disc[0] != dt:
            with numerics(f"discretising the system at {dt:g} s", "discretize"):
                mats = discretize(self.A, self.B, self.C, self.D, dt, self.method)
            if not all(np.all(np.isfinite(a)) for a in mats):
                raise DesignError(f"the system discretised at {dt:g} s ({self.method.value}) is not finite",
                                  "discretize", self.name)
            self._disc = (dt, mats)
        return self._disc[1]

    # ------------------------------------------------------ compiled step
    def kernel_arrays(self, dt: float | None = None) -> tuple[StateSpaceParams, StateSpaceMemory]:
        """This controller's matrices at the time step ``dt`` (s; default the sample time, 1 ms for a
        continuous controller, as the simulator's) and memory for the compiled step
        (:func:`tensionctl._kernels_ss.ss_step`)."""
        dt = dt or self.sample_time or 1e-3
        A, B, C, D = self.discrete_matrices(dt)
        params = StateSpaceParams(A=A, B=B, Cm=C, D=D, y_op=np.asarray(self.y_op, float),
                                  r_op=np.asarray(self.r_op, float), hold=np.asarray(self.hold, np.bool_),
                                  limits=np.asarray(self.limits, float))
        n, nw = A.shape[0], B.shape[1]
        state = StateSpaceMemory(x=np.asarray(self.x, float).copy(),
                                 mem=np.array([math.nan if self._last_v_ref is None else self._last_v_ref]),
                                 w=np.zeros(nw), x_next=np.zeros(n), push=np.zeros(len(self.input_names)),
                                 t_work=np.zeros(self.line.n_spans))
        return contiguous(params), contiguous(state)

    def restore_kernel_memory(self, S: StateSpaceMemory) -> np.ndarray:
        """Take the memory the compiled step left in ``S``; returns its ``mem`` array."""
        self.x = S.x.copy()
        return S.mem

    def step(self, measurements, references, dt: float | None = None) -> np.ndarray:
        dt = self._dt(dt)
        A, B, C, D = self.discrete_matrices(dt)
        y = self._vector(measurements, self.measurement_names)
        r = self._vector(references, self.reference_names)
        R0, Rn = y[-2:]
        w = np.concatenate([y[:-2] - self.y_op, r - self.r_op])
        accel = self._acceleration(r[-1], dt)
        u_ff = self.ff(r[:-1], r[-1], accel, R0, Rn) if self.settings.feedforward else self.u0
        u = u_ff + C @ self.x + D @ w
        u_sat, hit = self._saturate(u)
        x_new = A @ self.x + B @ w
        if hit.any() and self.hold.any():  # conditional anti-windup (module docstring)
            push = np.sign(u - u_sat)
            dx = x_new - self.x
            worsen = np.any(hit[:, None] & (C != 0) & (np.sign(C * dx[None, :]) == push[:, None]), axis=0)
            x_new = np.where(worsen & self.hold, self.x, x_new)
        self.x = x_new
        return u_sat

    def as_statespace(self, discrete: bool | None = None,
                      radii: tuple[float, float] | None = None) -> control.StateSpace:
        """The system (``radii`` is accepted and ignored: it has no gain schedule), discrete at
        the sample time by default; a continuous system is discretised as the step does."""
        discrete = self.sample_time is not None if discrete is None else discrete
        names = dict(states=list(self.state_names), inputs=list(self._meas) + list(self.reference_names),
                     outputs=list(self.input_names), name=self.name)
        if discrete:
            if self.sample_time is None:
                raise ValueError(f"controller {self.name!r} is continuous; give discrete=False")
            return control.ss(*self.discrete_matrices(self.sample_time), self.sample_time, **names)
        if not self.continuous:
            raise ValueError(f"controller {self.name!r} is a discrete system (dt = {self.sample_time!r} s); "
                             "it has no continuous form: give discrete=True")
        return control.ss(self.A, self.B, self.C, self.D, **names)


def settings_from_system(sys: control.StateSpace | control.TransferFunction,
                         settings: StateSpaceSettings | Mapping[str, Any] | None = None) -> StateSpaceSettings:
    """:class:`StateSpaceSettings` holding the python-control system ``sys`` (its matrices, signal
    and state names, time base) and the other ``settings`` (see
    :meth:`StateSpaceController.from_system`).

    Raises
    ------
    DesignError
        A system that is neither a StateSpace nor a TransferFunction, a discrete one without a
        sample time, or settings that are not valid (naming the field).
    """
    if isinstance(settings, StateSpaceSettings):
        base = settings.model_dump(mode="json", include=settings.model_fields_set)
    else:
        base = dict(settings or {})
    name = str(base.get("name", "statespace"))
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise DesignError(f"expected a python-control StateSpace or TransferFunction, got {type(sys).__name__}",
                          "", name)
    if sys.dt is True:
        raise DesignError("the system is discrete without a sample time (dt=True): give it its sample time in s",
                          "dt", name)
    dt = float(sys.dt) if sys.isdtime(strict=True) else None
    for key in ("A", "B", "C", "D", "inputs", "outputs", "states", "dt"):
        base.pop(key, None)
    if dt is not None and "sample_time" in base and base["sample_time"] is None:
        base.pop("sample_time")  # a discrete system's sample time is its own
    base.setdefault("name", name)
    if dt is not None:
        base.pop("discretize", None)
    data = {**base, "A": np.asarray(sys.A, float).tolist(), "B": np.asarray(sys.B, float).tolist(),
            "C": np.asarray(sys.C, float).tolist(), "D": np.asarray(sys.D, float).tolist(),
            "inputs": list(sys.input_labels), "outputs": list(sys.output_labels),
            "states": list(sys.state_labels), "dt": dt}
    try:
        return StateSpaceSettings.model_validate(data)
    except ValidationError as exc:
        err = plain_schema_error(exc, StateSpaceSettings)
        raise DesignError(err.problem, err.path, name) from None


@designs
def design_statespace(settings: StateSpaceSettings, line: Line) -> StateSpaceController:
    """The :class:`StateSpaceController` of ``settings`` on ``line`` (no design step: the
    matrices are the design).

    Raises
    ------
    DesignError
        Naming the field: inconsistent shapes, a signal name that does not fit the line, a
        discretisation that is not finite, a torque limit below the steady input.
    """
    for problem in (statespace_shape_problem(settings), statespace_signal_problem(settings, line)):
        if problem:
            raise DesignError(problem[1], problem[0])
    material = check_material(line, settings.material)
    return StateSpaceController(settings, line, material)
