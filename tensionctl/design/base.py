"""What every controller shares: signal names, feed-forward, torque limits, radius schedules.

Signal conventions (physical units):

* measurements, in ``controller.measurement_names`` order: the states the controller reads
  (``t_<span>`` N, ``v_<roller>`` m/s) and the roll radii ``R_<unwind>``, ``R_<rewind>`` (m);
* references, in ``controller.reference_names`` order: the tension setpoint of every tension
  zone ``r_t_<span>`` (N) and the line speed ``r_v`` (m/s);
* outputs: the motor inputs ``u_<roller>`` of every driven roller, absolute (feed-forward
  included), saturated at the torque limits.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterator, Mapping, Sequence

import control
import numpy as np

from .. import signals as sig
from .. import equations as eq
from .._blas import one_blas_thread
from .._kernel_types import FeedforwardArrays, contiguous
from .._physics import LineArrays
from ..errors import LineError, LineFileError, OperatingPointError
from ..forms import ModelForm
from ..line import Line
from ..materials import MaterialKind
from ..operating import OperatingPoint, operating_point

if TYPE_CHECKING:  # settings gather the method packages, whose controllers import this module
    from .settings import ControllerSettings

__all__ = ["Controller", "DesignError", "Feedforward", "StepInfo", "torque_limits", "schedule_radii", "interpolate",
           "numerics", "blame", "designs", "design_error_in_file", "design_from_file", "design_form", "design_line"]


class DesignError(ValueError):
    """A design specification cannot be met (the message says which loop and why).

    Attributes
    ----------
    problem : str
        What cannot be met, naming the zone and loop (the message without the controller).
    field : str
        The setting to change, as a path inside the controller's entry of a design file
        (``speed_bandwidth``, ``loops.unwind.tension_bandwidth``, ``torque_limits.lead``), or
        ``""`` when no single setting is to blame.
    controller : str or None
        Name of the controller being designed; set on the way out of the design functions
        (:func:`~tensionctl.design_controller`), so the message starts ``controller 'name': ``.
    """

    def __init__(self, problem: str, field: str = "", controller: str | None = None) -> None:
        self.problem = problem
        self.field = field
        self.controller = controller
        super().__init__(f"controller {controller!r}: {problem}" if controller else problem)

    def of(self, controller: str) -> "DesignError":
        """The same error, naming ``controller`` (unchanged if it names one already)."""
        return self if self.controller else DesignError(self.problem, self.field, controller)


_NUMERICAL = (np.linalg.LinAlgError, ZeroDivisionError, OverflowError, FloatingPointError)


@contextmanager
def numerics(what: str, field: str = "") -> Iterator[None]:
    """Turn a numerical failure inside the block (a singular matrix, an eigenvalue or Riccati
    solver that does not converge, an overflow) into a :class:`DesignError` naming ``what``
    (the zone, loop and radius being designed)."""
    try:
        yield
    except _NUMERICAL as exc:
        detail = str(exc) or type(exc).__name__
        raise DesignError(f"{what}: numerical failure ({detail}); the line's model is too ill-conditioned "
                          "for this design: check the line's inertias, frictions and stiffness, or the "
                          "controller's settings", field) from None


@contextmanager
def blame(field: str) -> Iterator[None]:
    """A :class:`DesignError` raised inside the block without a field gets ``field`` (the setting
    the user can change to meet it)."""
    try:
        yield
    except DesignError as exc:
        if exc.field:
            raise
        raise DesignError(exc.problem, field, exc.controller) from None


def designs(func: Callable[..., "Controller"]) -> Callable[..., "Controller"]:
    """Decorate a design function ``f(settings, line)``: every :class:`DesignError` leaving it
    names the controller, and a numerical failure not caught closer to its cause becomes one.
    The design runs with BLAS on one thread (:func:`tensionctl._blas.one_blas_thread`: per-zone
    blocks of a few states, where a second thread only costs; measured on 2 cores at 101 zones,
    the decentralised LQR took 0.16-0.30 s on one thread against 0.48-1.44 s on two, and the
    centralised one, 500 states, 11.7-18.6 s against 13.8-26.9 s, the machine loaded)."""

    @functools.wraps(func)
    def wrapper(settings, line, *args, **kwargs):
        try:
            with numerics("design"), one_blas_thread():
                return func(settings, line, *args, **kwargs)
        except DesignError as exc:
            raise exc.of(settings.name) from None

    return wrapper


def design_error_in_file(exc: DesignError, file: str, index: int) -> LineFileError:
    """A :class:`DesignError` of the controller ``controllers[index]`` of the design file
    ``file`` as the file error a user sees: ``FILE: controllers[index].FIELD: controller
    'name': problem``."""
    path = f"controllers[{index}]" + (f".{exc.field}" if exc.field else "")
    return LineFileError(file, path, str(exc))


def design_from_file(settings: ControllerSettings, line: Line, file: str, index: int) -> "Controller":
    """:func:`~tensionctl.design_controller` for the controller ``controllers[index]`` of the
    design file ``file``: a design that cannot be met raises :class:`~tensionctl.LineFileError`
    naming the file and the field (``FILE: controllers[index].speed_bandwidth: ...``)."""
    from .gains import design_controller  # gains imports the design methods, which import this module

    try:
        return design_controller(settings, line)
    except DesignError as exc:
        raise design_error_in_file(exc.of(settings.name), file, index) from None


@dataclass
class StepInfo:
    """What happened in the last controller step (counters accumulate over a run).

    Attributes
    ----------
    saturated : tuple of str
        Inputs at their limit in the last step.
    status : str
        ``ok``, or the solver's status for MPC (``solved``, ``infeasible``, ...).
    steps, saturated_steps, failed_steps, relinearised : int
        Counters since the last :meth:`Controller.reset`.
    """

    saturated: tuple[str, ...] = ()
    status: str = "ok"
    steps: int = 0
    saturated_steps: int = 0
    failed_steps: int = 0
    solve_time: float = 0.0
    relinearised: int = 0
    """Times the controller rebuilt its model at the measured radii (MPC ``relinearise``)."""


def torque_limits(line: Line, op: OperatingPoint, given: Mapping[str, float]) -> np.ndarray:
    """Largest |u| per input (:attr:`Line.input_names`).  Driven rollers: the given ones, else a
    default that does not depend on the rolls' current radii: 3 × the largest of the steady
    input and the input for 1 m/s², over the rolls at core and at full radius.  Actuated
    carriages, after them: their actuator's rating in input units, ``force_limit / force_gain``
    (:attr:`Carriage.input_limit`; a line-file fact, not a controller setting: the steady input
    is 0, so no default could follow from the operating point)."""
    ends = [line.with_radii({line.rollers[k].name: getattr(line.rollers[k], attr) for k in line.iter_rolls()})
            for attr in ("core_radius", "full_radius")]
    ops = [operating_point(ln, op.material, op.transport) for ln in ends]
    out = []
    for i in line.driven:
        r = line.rollers[i]
        if r.name in given:
            out.append(float(given[r.name]))
            continue
        need = [abs(o.torque[r.name]) for o in ops]
        need += [ln.roll_inertia(i) / (r.torque_gain * ln.rollers[i].radius) * 1.0 for ln in ends]
        out.append(3.0 * max(need))
    out += [line.carriages[k].input_limit for k in line.actuated]
    return np.array(out)


def schedule_radii(line: Line, index: int, points: int) -> np.ndarray:
    """Radii from core to full roll (``points`` of them) for roll ``index``; the current radius if 1."""
    r = line.rollers[index]
    if points <= 1:
        return np.array([r.radius])
    return np.linspace(r.core_radius, r.full_radius, points)


def interpolate(radii: np.ndarray, values: np.ndarray, radius: float) -> np.ndarray:
    """Linear interpolation of scheduled ``values`` (first axis: radius), clamped at the ends.

    Written with plain float arithmetic: it runs every controller step.
    """
    n = len(radii)
    if n == 1:
        return values[0]
    r0, r1 = radii[0], radii[-1]
    if radius <= r0:
        return values[0]
    if radius >= r1:
        return values[-1]
    k = min(int(np.searchsorted(radii, radius)) - 1, n - 2)
    w = (radius - radii[k]) / (radii[k + 1] - radii[k])
    return values[k] + w * (values[k + 1] - values[k])


class Feedforward:
    """Steady-state and inertia feed-forward torques of the driven rollers.

    The steady-state input holds every speed at the reference tensions and line speed at the
    current roll radii (the torque balance of :mod:`tensionctl._physics`); the inertia term
    ``J(R)/(η R) · a`` supplies the acceleration of a speed ramp.
    """

    def __init__(self, line: Line, op: OperatingPoint) -> None:
        self.line, self.op = line, op
        self._arr = LineArrays.from_line(line)
        self._driven = np.array(line.driven)
        self._t0 = np.array([op.tension[s.name] for s in line.spans])
        self._ratio = np.array([op.speed[r.name] for r in line.rollers]) / line.speed
        self._zone_of_span = np.zeros(line.n_spans, dtype=int)
        self._setpoint = []
        # one entry per zone reference (reference_names order); a zone holding its carriage at a
        # position (setpoint -1) keeps its steady tensions: its load sets them, not the reference
        for k, z in enumerate(z for z in line.zones if line.zone_reference(z) is not None):
            self._zone_of_span[list(z.spans)] = k
            self._setpoint.append(-1 if z.setpoint_span is None else z.setpoint_span)
        self._setpoint = np.array(self._setpoint, dtype=int)

    @property
    def speed_ratio(self) -> np.ndarray:
        """Steady speed of every roller divided by the line speed (1 for kinematic transport)."""
        return self._ratio

    def tensions(self, r_t: np.ndarray) -> np.ndarray:
        """Steady span tensions for zone references ``r_t`` (each tension zone shifted by its
        change; a zone holding a carriage at a position keeps its tensions)."""
        r_t = np.asarray(r_t, float)
        held = self._setpoint < 0
        shift = np.where(held, 0.0, r_t - self._t0[np.where(held, 0, self._setpoint)])
        return self._t0 + shift[self._zone_of_span]

    def kernel_arrays(self, enabled: bool, u0: np.ndarray) -> FeedforwardArrays:
        """This feed-forward for the compiled steps (:mod:`tensionctl._kernels`); ``enabled``
        False gives the steady inputs ``u0`` instead."""
        a, i = self._arr, (lambda v: np.asarray(v, dtype=np.int64).reshape(-1))
        return contiguous(FeedforwardArrays(
            radius=a.radius, inertia=a.inertia, friction=a.friction, gain=a.gain, roll_sign=a.roll_sign,
            core=a.core, t0=self._t0, ratio=self._ratio, zone_of_span=i(self._zone_of_span),
            setpoint=i(self._setpoint), driven=i(self.line.driven), u0=np.asarray(u0, float),
            c_h=float(a.c_h), k_rho=float(a.k_rho), enabled=1.0 if enabled else 0.0, jdot=float(a.jdot)))

    def __call__(self, r_t: np.ndarray, v_line: float, accel: float, R0: float, Rn: float) -> np.ndarray:
        a = self._arr
        R = a.radii(R0, Rn)
        J = a.inertias(R)
        v = self._ratio * v_line
        load = a.load(v, self.tensions(r_t), R, J)
        d = self._driven
        u = eq.feedforward_input(load[d], J[d], self._ratio[d], accel, R[d], a.gain[d])
        if self.line.actuated:  # an actuated carriage: 0 (its preload carries the steady tensions)
            u = np.concatenate((u, np.zeros(len(self.line.actuated))))
        return u


class Controller(ABC):
    """A designed controller: sampled-data step and linear python-control form.

    Attributes
    ----------
    name : str
    settings : ControllerSettings
    line : Line
        The line in the model form the design used (:attr:`form`): its span model and roll
        equation may differ from the plant's.
    material : MaterialKind
        Law whose κ the design used.
    sample_time : float or None
        s; None for a continuous design (its :meth:`step` then integrates with the step's ``dt``).
    input_names, measurement_names, reference_names : tuple of str
    limits : ndarray
        Largest |u| per input: the driven rollers', then the actuated carriages'.
    info : StepInfo
    """

    def __init__(self, settings: ControllerSettings, line: Line, material: MaterialKind) -> None:
        self.name = settings.name
        self.settings = settings
        self._warnings: tuple[str, ...] | None = None
        self.line = line
        self.material = material
        self.sample_time = settings.sample_time
        try:
            self.op = operating_point(line, material)
            self.limits = torque_limits(line, self.op, settings.torque_limits)
        except OperatingPointError as exc:  # the line's own law has one (checked on loading): this one has not
            raise DesignError(f"the line has no operating point on the {MaterialKind(material).value} law the "
                              f"design uses: {exc}", "material") from None
        self.ff = Feedforward(line, self.op)
        self.input_names = line.input_names  # the motors', then the actuated carriages' force inputs
        self.reference_names = tuple(
            line.zone_reference(z).name for z in line.zones if line.zone_reference(z) is not None
        ) + (sig.SPEED_REFERENCE,)
        self.u0 = np.array([self.op.torque[line.rollers[i].name] for i in line.driven] + [0.0] * len(line.actuated))
        for name, lim, u in zip(self.input_names[:len(line.driven)], self.limits, self.u0):
            if not lim > abs(u):
                roller = sig.signal(name).element
                given = roller in settings.torque_limits
                raise DesignError(
                    f"torque limit {lim:g} of {name} is not above its steady input {u:.4g}: the line cannot "
                    "be held at its operating point" + ("" if given else " (the default limit: give one)"),
                    f"torque_limits.{roller}" if given else "torque_limits",
                    self.name,
                )
        self.info = StepInfo()
        self._last_v_ref: float | None = None

    # ---------------------------------------------------- compiled step
    def kernel_arrays(self, dt: float | None = None) -> tuple[tuple, tuple]:
        """This controller's constants and memory for its compiled step (named tuples of
        :mod:`tensionctl._kernel_types`); ``dt`` the run's time step, s.  Methods with a compiled
        step (``MethodEntry.compiled``) override it."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled step")

    def restore_kernel_memory(self, S: tuple) -> np.ndarray:
        """Take back the memory a compiled step left in ``S`` (as :meth:`kernel_arrays` packed
        it); returns its ``mem`` array (``mem[0]`` the last speed reference, nan before the first
        step)."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled step")

    def finish_compiled_run(self, S: tuple, steps: int, saturated_steps: int, last_hit: np.ndarray) -> None:
        """Leave the controller as its own :meth:`step` would have after ``steps`` compiled steps
        that left memory ``S``: its state, last speed reference and step counters."""
        if steps == 0:
            return
        mem = self.restore_kernel_memory(S)
        self._last_v_ref = None if math.isnan(mem[0]) else float(mem[0])
        self.info.steps += steps
        self.info.saturated_steps += saturated_steps
        self.info.saturated = tuple(n for n, h in zip(self.input_names, last_hit) if h)

    # ---------------------------------------------------------- helpers
    @property
    def warnings(self) -> tuple[str, ...]:
        """What is wrong with the design that it could not mend (one sentence each; empty when
        nothing): the controller is still built, and ``tensionctl design`` prints these on
        stderr so that no gain file leaves with a silent defect.  Here: its linear form closed
        around the whole line's exact linear model (couplings between zones included) is
        unstable at the line's radii or at an end of the roll
        (:func:`~tensionctl.design.interconnect.unstable_points`); judged on first use."""
        if self._warnings is None:
            from .interconnect import instability_warnings, unstable_points

            try:
                self._warnings = instability_warnings(self.line, unstable_points(self))
            except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
                self._warnings = (f"the whole line's linear loop could not be judged ({exc})",)
        return self._warnings

    @property
    def form(self) -> ModelForm:
        """The model form the design used (law, span model, roll equation)."""
        return ModelForm.of(self.line, self.material)

    @property
    @abstractmethod
    def measurement_names(self) -> tuple[str, ...]:
        """Names of the measured signals ``step`` expects, in order."""

    def references_at_operating_point(self) -> np.ndarray:
        """The reference vector of the design's operating point."""
        steady = {sig.SignalKind.TENSION_REFERENCE: self.op.tension, sig.SignalKind.POSITION_REFERENCE: self.op.position}
        return np.array(
            [steady[sig.signal(n).kind][sig.signal(n).element] for n in self.reference_names[:-1]] + [self.line.speed],
            float)

    def measurements_at_operating_point(self) -> np.ndarray:
        """The measurement vector at the operating point (current radii)."""
        vals = []
        steady = {sig.SignalKind.TENSION: self.op.tension, sig.SignalKind.SPEED: self.op.speed,
                  sig.SignalKind.RADIUS: self.op.radius, sig.SignalKind.POSITION: self.op.position,
                  sig.SignalKind.CARRIAGE_SPEED: {c.name: 0.0 for c in self.line.carriages}}  # at rest
        for n in self.measurement_names:
            s = sig.signal(n)
            vals.append(steady[s.kind][s.element])
        return np.array(vals, float)

    def _vector(self, values: Mapping[str, float] | Sequence[float] | np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        if isinstance(values, Mapping):
            missing = [n for n in names if n not in values]
            if missing:
                raise KeyError(f"controller {self.name!r}: missing signal(s) {', '.join(missing)}")
            return np.array([values[n] for n in names], float)
        arr = np.asarray(values, float)
        if arr.shape != (len(names),):
            raise ValueError(f"controller {self.name!r}: expected {len(names)} values ({', '.join(names)}), got shape {arr.shape}")
        return arr

    def _acceleration(self, v_ref: float, dt: float) -> float:
        accel = 0.0 if self._last_v_ref is None else (v_ref - self._last_v_ref) / dt
        self._last_v_ref = v_ref
        return accel

    def _saturate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sat = np.clip(u, -self.limits, self.limits)
        hit = sat != u
        self.info.saturated = tuple(n for n, h in zip(self.input_names, hit) if h)
        self.info.steps += 1
        self.info.saturated_steps += int(hit.any())
        return sat, hit

    def reset(self) -> None:
        """Clear the controller's memory (integrators, previous inputs) and counters."""
        self.info = StepInfo()
        self._last_v_ref = None
        self._reset_state()

    @abstractmethod
    def _reset_state(self) -> None:
        """Clear method-specific state."""

    @abstractmethod
    def step(self, measurements, references, dt: float | None = None) -> np.ndarray:
        """One sampled-data step: measurements and references in, absolute inputs out.

        Parameters
        ----------
        measurements : mapping name -> value, or array in ``measurement_names`` order
        references : mapping name -> value, or array in ``reference_names`` order
        dt : float, optional
            Time since the last step, s (default the sample time; required for continuous designs).

        Returns
        -------
        ndarray (n_inputs,)
            Motor inputs in ``input_names`` order, saturated at the torque limits.
        """

    @abstractmethod
    def as_statespace(self, discrete: bool | None = None,
                      radii: tuple[float, float] | None = None) -> control.StateSpace:
        """Linear form without saturation or feed-forward, in deviations from the operating point.

        Inputs are ``measurement_names`` (without the radii) then ``reference_names``, outputs
        the input deviations ``u_<roller>``.  ``discrete`` defaults to whether the design has a
        sample time.  ``radii`` = (unwind, rewind) roll radii, m, at which gain schedules are
        evaluated (the controller measures them; default the design line's current radii):
        the loop around a line at other radii uses the gains the controller would use there.
        """

    def _dt(self, dt: float | None) -> float:
        if dt is None:
            if self.sample_time is None:
                raise ValueError(f"controller {self.name!r} is continuous: step() needs dt")
            return self.sample_time
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive time step in s (got {dt!r})")
        return float(dt)


def check_material(line: Line, material: MaterialKind | None) -> MaterialKind:
    """The design's material (the line's by default)."""
    return line.web.material if material is None else MaterialKind(material)


def design_form(settings: ControllerSettings, line: Line) -> ModelForm:
    """The model form a controller is designed on: its ``material`` and ``model`` settings,
    the line's law, span model and roll equation where they say nothing."""
    own = ModelForm.of(line, settings.material)
    m = settings.model
    if m is None:
        return own
    return ModelForm(own.material, own.transport if m.transport is None else m.transport,
                     own.roll_equation if m.roll_equation is None else m.roll_equation)


def design_line(settings: ControllerSettings, line: Line) -> Line:
    """``line`` in the span model and roll equation the controller is designed on
    (:func:`design_form`); a form in which the line has no steady state is a
    :class:`DesignError` at ``model``."""
    form = design_form(settings, line)
    try:
        designed = form.on(line)
        if designed is not line:
            operating_point(designed, form.material)
    except (LineError, OperatingPointError) as exc:
        raise DesignError(f"the line has no operating point in the design's model form ({form.label}): {exc}",
                          "model", settings.name) from None
    return designed

