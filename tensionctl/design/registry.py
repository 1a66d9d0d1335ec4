"""The design methods, in one place: for each, its settings, its controller class, its design
function, whether the simulator's compiled engine runs its step and whether its step exports
as drive code.

Code that has to do something per method asks :func:`method_entry` (by method, settings or
controller) instead of testing classes one by one; an unknown method is an error that names
it and the known ones, never a silent fall-through to another method.  Gain files add their
per-method section handlers in :mod:`.gains` (checked there against :data:`METHODS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping

from ..line import Line
from .base import Controller
from .lqr import LQRController, design_lqr
from .lqr.settings import TUNING_KNOBS as LQR_KNOBS
from .mpc import MPCController, design_mpc
from .mpc.settings import TUNING_KNOBS as MPC_KNOBS
from .pi import PIController, design_pi
from .settings import LQRSettings, Method, MPCSettings, PISettings, StateSpaceSettings
from .statespace import StateSpaceController, design_statespace

__all__ = ["MethodEntry", "METHODS", "method_entry"]


@dataclass(frozen=True)
class MethodEntry:
    """One design method.

    Attributes
    ----------
    method : Method
    settings : type
        Its typed settings (:mod:`.settings`).
    controller : type
        Its controller class.
    design : callable
        ``design(settings, line) -> Controller``.
    compiled : bool
        The simulator's compiled engine has its step (else it runs on the python engine): then
        :class:`~._kernel_arrays.KernelKind` has a member of the method's name, which packs its
        arrays and names its kernels.
    exportable : bool
        Its step exports as C and Structured Text (:mod:`tensionctl.export`).
    tuning_knobs : tuple of str or None
        The settings ``tensionctl tune`` scales (its package's ``TUNING_KNOBS``); ``()`` for a
        method tuned through its designed gains instead (PI: ``gain_scale``), None for one with
        nothing to tune.
    """

    method: Method
    settings: type
    controller: type
    design: Callable[[Any, Line], Controller]
    compiled: bool
    exportable: bool
    tuning_knobs: tuple[str, ...] | None = None


METHODS: Mapping[Method, MethodEntry] = MappingProxyType({
    Method.PI: MethodEntry(Method.PI, PISettings, PIController, design_pi, compiled=True, exportable=True,
                           tuning_knobs=()),
    Method.LQR: MethodEntry(Method.LQR, LQRSettings, LQRController, design_lqr, compiled=True, exportable=True,
                            tuning_knobs=LQR_KNOBS),
    Method.MPC: MethodEntry(Method.MPC, MPCSettings, MPCController, design_mpc, compiled=False, exportable=True,
                            tuning_knobs=MPC_KNOBS),
    Method.STATESPACE: MethodEntry(Method.STATESPACE, StateSpaceSettings, StateSpaceController, design_statespace,
                                   compiled=True, exportable=True),
})
"""Every design method, by :class:`Method`."""


def method_entry(of: Method | str | Any) -> MethodEntry:
    """The entry of a method, given as a :class:`Method`, its name, a settings object or a
    controller.

    Raises
    ------
    KeyError
        For anything that is not a registered method, naming it and the known ones.
    """
    if isinstance(of, Controller):
        for entry in METHODS.values():
            if isinstance(of, entry.controller):
                return entry
        raise KeyError(f"no design method builds a {type(of).__name__}; methods: {', '.join(m.value for m in METHODS)}")
    method = getattr(of, "method", of)
    try:
        return METHODS[Method(method)]
    except (ValueError, KeyError):
        raise KeyError(f"unknown design method {method!r}; methods: {', '.join(m.value for m in METHODS)}") from None
