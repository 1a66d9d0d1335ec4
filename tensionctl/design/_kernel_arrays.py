"""The compiled steps of the controllers (PI, LQR, state-space): which kernels run a controller
and its arrays for them (:mod:`tensionctl._kernels`, :mod:`tensionctl._kernels_ss`).  Plain
numpy: importing this module does not import numba (:meth:`KernelKind.loop` imports the kernels
when asked).

Each compiled method of the registry (``MethodEntry.compiled``) has the :class:`KernelKind` of
its name, which names its step and closed-loop kernels, so that the simulator dispatches on the
kind alone.  Each controller packs its own constants and memory (``kernel_arrays``) and takes
its memory back (``restore_kernel_memory``)."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from .._kernel_types import FeedforwardArrays
from .base import Controller

__all__ = ["CompiledStep", "KernelKind", "compiled_step", "finish_compiled_step"]


class KernelKind(enum.Enum):
    """Which compiled step a controller runs (the name of its design method)."""

    PI = "pi"
    LQR = "lqr"
    STATESPACE = "statespace"

    def step(self) -> Callable:
        """The compiled step ``step(y, r, dt, C, S, FF, u, hit)`` (imports numba)."""
        return _KERNELS[self]()[0]

    def loop(self, eccentric: bool = False) -> Callable:
        """The compiled closed loop ``run(x, P, run, meas, tables, rec, C, S, FF, W)`` (imports numba;
        ``W`` its work arrays, :func:`tensionctl._kernel_types.scratch`); ``eccentric``: the loop for
        a plant with an eccentric roll (:mod:`tensionctl.eccentric`), compiled apart."""
        return _KERNELS[self]()[2 if eccentric else 1]


@dataclass(frozen=True)
class CompiledStep:
    """A controller's compiled step: its kind, constants, memory (updated in place by the
    kernel) and feed-forward (named tuples of :mod:`tensionctl._kernel_types`)."""

    kind: KernelKind
    params: NamedTuple
    state: NamedTuple
    feedforward: FeedforwardArrays


def _pi_kernels() -> tuple[Callable, Callable, Callable]:
    from .._kernels import pi_step, run_pi, run_pi_eccentric

    return pi_step, run_pi, run_pi_eccentric


def _lqr_kernels() -> tuple[Callable, Callable, Callable]:
    from .._kernels import lqr_step, run_lqr, run_lqr_eccentric

    return lqr_step, run_lqr, run_lqr_eccentric


def _statespace_kernels() -> tuple[Callable, Callable, Callable]:
    from .._kernels_ss import run_ss, run_ss_eccentric, ss_step

    return ss_step, run_ss, run_ss_eccentric


_KERNELS: dict[KernelKind, Callable[[], tuple[Callable, Callable, Callable]]] = {
    KernelKind.PI: _pi_kernels,
    KernelKind.LQR: _lqr_kernels,
    KernelKind.STATESPACE: _statespace_kernels,
}
"""Each kind's ``(step, loop, eccentric loop)`` kernels (imported when asked: they import numba)."""


def compiled_step(ctrl: Controller, dt: float | None = None) -> CompiledStep | None:
    """The compiled form of ``ctrl``'s step, from its current memory; None for controllers
    without one (MPC, whose step is a QP solve, and any controller no method builds).

    ``dt`` (s) is the time step the run will take (the simulator's sample time): a continuous
    state-space controller is discretised at it (default its sample time, else 1 ms); the PI
    and LQR kernels take the time step at each call instead.
    """
    from .registry import method_entry  # the registry imports every method's module

    try:
        entry = method_entry(ctrl)
    except KeyError:
        return None
    if not entry.compiled:
        return None
    params, state = ctrl.kernel_arrays(dt)  # each method packs its own
    return CompiledStep(KernelKind(entry.method.value), params, state,
                        ctrl.ff.kernel_arrays(bool(ctrl.settings.feedforward), ctrl.u0))


def finish_compiled_step(ctrl: Controller, cs: CompiledStep, steps: int, saturated_steps: int,
                         last_hit: np.ndarray) -> None:
    """Write the memory the kernel left in ``cs`` back into ``ctrl`` and count its steps, so that
    the controller is in the state its own :meth:`~Controller.step` would have left."""
    ctrl.finish_compiled_run(cs.state, steps, saturated_steps, last_hit)
