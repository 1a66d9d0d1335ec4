"""Gains, schedules and memory of the compiled controllers (PI, LQR, state-space) as the arrays
the compiled steps (:mod:`tensionctl._kernels`, :mod:`tensionctl._kernels_ss`) take, and back.
Plain numpy: importing this module does not import numba (:meth:`KernelKind.loop` imports the
kernels when asked).

Each compiled method of the registry (``MethodEntry.compiled``) has the :class:`KernelKind` of
its name; the kind packs the controller's arrays, writes the kernel's memory back and names its
step and closed-loop kernels, so that the simulator dispatches on the kind alone."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .base import Controller, Feedforward

__all__ = ["CompiledStep", "KernelKind", "compiled_step", "finish_compiled_step"]


class KernelKind(enum.Enum):
    """Which compiled step a controller runs (the name of its design method)."""

    PI = "pi"
    LQR = "lqr"
    STATESPACE = "statespace"

    def step(self) -> Callable:
        """The compiled step ``step(y, r, dt, C, S, FF, u, hit)`` (imports numba)."""
        return _KERNELS[self].functions()[0]

    def loop(self) -> Callable:
        """The compiled closed loop ``run(x, P, run, meas, tables, rec, C, S, FF)`` (imports numba)."""
        return _KERNELS[self].functions()[1]


@dataclass(frozen=True)
class CompiledStep:
    """A controller's compiled step: its kind, constant arrays, memory (updated in place by the
    kernel) and feed-forward arrays (layouts in :mod:`tensionctl._kernels`)."""

    kind: KernelKind
    params: tuple
    state: tuple
    feedforward: tuple


def _i(values) -> np.ndarray:
    return np.asarray(values, dtype=np.int64).reshape(-1)


def _feedforward(ff: Feedforward, enabled: bool, u0: np.ndarray) -> tuple:
    a = ff._arr
    return (a.radius, a.inertia, a.friction, a.gain, a.roll_sign, a.core, ff._t0, ff._ratio,
            _i(ff._zone_of_span), _i(ff._setpoint), _i(ff.line.driven),
            np.array([a.c_h, a.k_rho, 1.0 if enabled else 0.0, a.jdot]), np.asarray(u0, float))


def _padded(rows: list[np.ndarray], width: int) -> np.ndarray:
    """Stack 1-D arrays of different lengths, each padded with its last value."""
    out = np.empty((len(rows), width))
    for k, r in enumerate(rows):
        out[k, : len(r)] = r
        out[k, len(r):] = r[-1]
    return out


def _pi(ctrl) -> tuple[tuple, tuple]:
    zones, tz = ctrl.zones, ctrl._tz
    width = max(len(z.radii) for z in zones)
    radii = _padded([np.asarray(z.radii, float) for z in zones], width)
    kv = np.stack([_padded([np.array([g.kp for g in z.speed]), np.array([g.ki for g in z.speed])], width).T
                   for z in zones])
    kt = np.stack([_padded([np.array([g.kp for g in zones[k].tension]), np.array([g.ki for g in zones[k].tension])],
                           width).T for k in tz]).reshape(len(tz), width, 2)

    def cutoffs(which: str) -> np.ndarray:
        rows = [np.array(getattr(zones[k], which), float) if getattr(zones[k], which) is not None
                else np.array([math.inf]) for k in tz]
        return _padded(rows, width) if rows else np.zeros((0, width))

    params = (_i(tz), np.asarray(ctrl._ratio, float), _i([-1 if c is None else c for c in ctrl._roll_col]),
              _i([len(z.radii) for z in zones]), radii, kv, kt, cutoffs("tension_filter"),
              cutoffs("reference_filter"), np.asarray(ctrl.limits, float))
    nt, nd = len(tz), len(zones)
    first = ctrl._tf is None
    state = (ctrl._It.copy(), ctrl._Iv.copy(),
             np.zeros(nt) if first else ctrl._tf.copy(), np.zeros(nt) if first else ctrl._rf.copy(),
             np.array([math.nan if ctrl._last_v_ref is None else ctrl._last_v_ref, 1.0 if first else 0.0]),
             np.zeros((8, max(nt, nd, 1))), np.zeros(ctrl.line.n_spans), np.full((nt, 6), math.nan))
    return params, state


def _lqr(ctrl) -> tuple[tuple, tuple]:
    line, blocks = ctrl.line, ctrl.blocks
    kind = _i([0 if n[0] == "t" else 1 for n in ctrl._layout])
    elem = _i([line.span_index(n[2:]) if n[0] == "t" else line.roller_index(n[2:]) for n in ctrl._layout])
    int_state = _i([ctrl._state_index[n] for n in ctrl._integrals])
    nb = len(blocks)
    bns, bni, bnu = (_i([len(getattr(b, f)) for b in blocks]) for f in ("states", "integrals", "inputs"))
    width = max(len(b.radii) for b in blocks)
    mx, mu = int(bns.max()), int(bnu.max())
    mc = int((bns + bni).max())
    xrows, urows = np.zeros((nb, mx), np.int64), np.zeros((nb, mu), np.int64)
    K = np.zeros((nb, width, mu, mc))
    for b, blk in enumerate(blocks):
        xrows[b, : bns[b]] = ctrl._x_rows[b]
        urows[b, : bnu[b]] = ctrl._u_rows[b]
        n = len(blk.radii)
        K[b, :n, : bnu[b], : bns[b] + bni[b]] = blk.K
        K[b, n:] = K[b, n - 1]
    zoff = _i(np.concatenate(([0], np.cumsum(bni)[:-1])))
    # a damped web's measurement map C_y⁻¹ (LQRController._meas_map) in CSR form; empty: none
    if ctrl._meas_map is None:
        mptr, mcol, mval, xop = _i([]), _i([]), np.zeros(0), np.zeros(0)
    else:
        Mm = np.asarray(ctrl._meas_map, float)
        nz = Mm != 0.0
        mptr = _i(np.concatenate(([0], np.cumsum(nz.sum(axis=1)))))
        mcol = _i(np.nonzero(nz)[1])
        mval = Mm[nz]
        xop = np.asarray(ctrl._x_op, float)
    params = (kind, elem, int_state, bns, bni, bnu, xrows, urows, zoff,
              _i([-1 if c is None else c for c in ctrl._roll_col]), _i([len(b.radii) for b in blocks]),
              _padded([np.asarray(b.radii, float) for b in blocks], width), K, np.asarray(ctrl.limits, float),
              mptr, mcol, mval, xop)
    state = (ctrl._z.copy(), np.array([math.nan if ctrl._last_v_ref is None else ctrl._last_v_ref]),
             np.zeros(len(kind)), np.zeros(len(int_state)), np.zeros(len(ctrl.input_names)),
             np.zeros(line.n_spans), np.zeros(len(kind)))
    return params, state


def _statespace(ctrl, dt: float | None) -> tuple[tuple, tuple]:
    """``C = (A_d, B_d, C_d, D_d, y_op, r_op, hold (bool), limits)``, ``S = (x, mem, w, x_next,
    push, t_work)`` (:func:`tensionctl._kernels_ss.ss_step`); the matrices at ``dt`` (s;
    default the sample time, 1 ms for a continuous controller, as the simulator's)."""
    dt = dt or ctrl.sample_time or 1e-3
    A, B, C, D = ctrl.discrete_matrices(dt)
    params = (A, B, C, D, np.asarray(ctrl.y_op, float), np.asarray(ctrl.r_op, float),
              np.asarray(ctrl.hold, np.bool_), np.asarray(ctrl.limits, float))
    n, nw = A.shape[0], B.shape[1]
    state = (np.asarray(ctrl.x, float).copy(), np.array([math.nan if ctrl._last_v_ref is None else ctrl._last_v_ref]),
             np.zeros(nw), np.zeros(n), np.zeros(len(ctrl.input_names)), np.zeros(ctrl.line.n_spans))
    return params, state


def _finish_pi(ctrl, state: tuple) -> np.ndarray:
    It, Iv, tf, rf, mem = state[:5]
    ctrl._It, ctrl._Iv, ctrl._tf, ctrl._rf = It.copy(), Iv.copy(), tf.copy(), rf.copy()
    return mem


def _finish_lqr(ctrl, state: tuple) -> np.ndarray:
    ctrl._z = state[0].copy()
    return state[1]


def _finish_statespace(ctrl, state: tuple) -> np.ndarray:
    ctrl.x = state[0].copy()
    return state[1]


def _pi_kernels() -> tuple[Callable, Callable]:
    from .._kernels import pi_step, run_pi

    return pi_step, run_pi


def _lqr_kernels() -> tuple[Callable, Callable]:
    from .._kernels import lqr_step, run_lqr

    return lqr_step, run_lqr


def _statespace_kernels() -> tuple[Callable, Callable]:
    from .._kernels_ss import run_ss, ss_step

    return ss_step, run_ss


@dataclass(frozen=True)
class _Kernel:
    """A kind's arrays and kernels: ``pack(ctrl, dt) -> (params, state)``; ``finish(ctrl,
    state) -> mem`` writes the kernel's memory back into the controller and returns its
    ``mem`` array (``mem[0]`` the last speed reference, nan before the first step);
    ``functions() -> (step, loop)``."""

    pack: Callable[[Controller, float | None], tuple[tuple, tuple]]
    finish: Callable[[Controller, tuple], np.ndarray]
    functions: Callable[[], tuple[Callable, Callable]]


_KERNELS: dict[KernelKind, _Kernel] = {
    KernelKind.PI: _Kernel(lambda c, dt: _pi(c), _finish_pi, _pi_kernels),
    KernelKind.LQR: _Kernel(lambda c, dt: _lqr(c), _finish_lqr, _lqr_kernels),
    KernelKind.STATESPACE: _Kernel(_statespace, _finish_statespace, _statespace_kernels),
}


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
    kind = KernelKind(entry.method.value)
    params, state = _KERNELS[kind].pack(ctrl, dt)
    return CompiledStep(kind, _contiguous(params), _contiguous(state),
                        _contiguous(_feedforward(ctrl.ff, bool(ctrl.settings.feedforward), ctrl.u0)))


def _contiguous(arrays: tuple) -> tuple:
    """Every array C-contiguous: numba compiles one loop per array layout, and a stacked or
    transposed gain table would otherwise cost a second compile (and strided indexing)."""
    return tuple(np.ascontiguousarray(a) for a in arrays)


def finish_compiled_step(ctrl: Controller, cs: CompiledStep, steps: int, saturated_steps: int,
                         last_hit: np.ndarray) -> None:
    """Write the memory the kernel left in ``cs`` back into ``ctrl`` and count its steps, so that
    the controller is in the state its own :meth:`~Controller.step` would have left."""
    if steps == 0:
        return
    mem = _KERNELS[cs.kind].finish(ctrl, cs.state)
    ctrl._last_v_ref = None if math.isnan(mem[0]) else float(mem[0])
    info = ctrl.info
    info.steps += steps
    info.saturated_steps += saturated_steps
    info.saturated = tuple(n for n, h in zip(ctrl.input_names, last_hit) if h)
