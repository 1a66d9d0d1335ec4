"""The arguments of the batched closed-loop kernel (:mod:`tensionctl._kernels_batch`), by name.

Plain Python (importing it does not import numba), as :mod:`tensionctl._kernel_types`.  Every
per-run array has the runs on its last axis (``B`` runs, C-contiguous), so that the kernel's
innermost loops run over the runs and compile to SIMD code; arrays without ``B`` are shared by
every run (the controller, designed once, and the scenario).  Arrays are float64 unless marked
int (int64) or bool.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["BatchPlant", "BatchRun", "BatchTables", "BatchPIMemory", "BatchMetrics", "BatchOutput"]


class BatchPlant(NamedTuple):
    """The nonlinear plant of every run (:class:`tensionctl._kernel_types.PlantArrays` with the
    parameters that vary on a last axis of runs)."""

    radius: np.ndarray      #: (n_rollers, B) m (the rolls' entries are replaced by their radius states)
    inertia: np.ndarray     #: (n_rollers, B) kg m²
    friction: np.ndarray    #: (n_rollers, B) N m s
    gain: np.ndarray        #: (n_rollers, B) torque gain η
    roll_sign: np.ndarray   #: (n_rollers,) -1 unwind, +1 rewind, 0 otherwise
    core: np.ndarray        #: (n_rollers,) m
    length: np.ndarray      #: (n_spans, B) m
    c_h: np.ndarray         #: (B,) h/(2π), m
    k_rho: np.ndarray       #: (B,) 2πρb, kg/m²
    stiffness: np.ndarray   #: (B,) G A or E A, N
    lam_wound: np.ndarray   #: (B,) stretch of the web wound off the unwind
    law: float              #: 0 Neo-Hookean, 1 Hookean
    transport: float        #: 0 kinematic, 1 mass balance
    jdot: float             #: 1 paper's roll equation, 0 momentum balance
    roll_state: np.ndarray  #: int (n_rollers,) where the layout holds each roller's radius (-1: fixed)


class BatchRun(NamedTuple):
    """The runs' settings."""

    h: float                    #: RK4 step, s (the same for every run of a call)
    substeps: int               #: RK4 steps per sample
    Ts: float                   #: controller sample time, s
    speed_limit: np.ndarray     #: (B,) |v| beyond which a run stops (diverged), m/s
    stretch_limit: np.ndarray   #: (B,) stretch beyond which a run stops
    lc_pole: float              #: load-cell filter pole per sample (0: none)
    driven: np.ndarray          #: int (n_inputs,) the driven rollers


class BatchTables(NamedTuple):
    """References, disturbances and noise per sample."""

    r_t: np.ndarray         #: (n, nt) tension setpoints (shared)
    dv: np.ndarray          #: (n,) line-speed change from the run's own speed (shared), m/s
    speed: np.ndarray       #: (B,) each run's line speed, m/s
    d: np.ndarray           #: (n, n_rollers) torque disturbances (shared), N m
    z: np.ndarray           #: (n or 0, n_meas) standard normal draws of the measurement noise (shared)
    noise_sd: np.ndarray    #: (n_meas, B) each run's noise sd per measurement
    meas_kind: np.ndarray   #: int (n_meas,) 0 span tension, 1 roller speed, 2 roll radius
    meas_index: np.ndarray  #: int (n_meas,) the span (tensions), else the state
    is_tension: np.ndarray  #: bool (n_meas,)
    meas_gain: np.ndarray   #: (n_meas, B) each run's sensor reading per unit of the true value: a load cell's
    #: calibration (:attr:`tensionctl.line.Span.load_cell_gain`), 1 for speeds and radii


class BatchPIMemory(NamedTuple):
    """The cascaded PI's memory of every run (:class:`tensionctl._kernel_types.PIMemory`)."""

    It: np.ndarray       #: (nt, B)
    Iv: np.ndarray       #: (nd, B)
    tf: np.ndarray       #: (nt, B)
    rf: np.ndarray       #: (nt, B)
    last_v: np.ndarray   #: (B,) last speed reference (nan at start)
    first: np.ndarray    #: (1,) 1 before the first step, else 0
    cut_t: np.ndarray    #: (nt,) load-cell filter cut-off of a loop where it is not scheduled, rad/s (nan: scheduled)
    cut_r: np.ndarray    #: (nt,) setpoint prefilter cut-off likewise


class BatchMetrics(NamedTuple):
    """Where the kernel measures each tension zone (:func:`tensionctl.verify.result.metric_windows`
    as masks over the samples, the same for every run of a call)."""

    span: np.ndarray         #: int (nz,) the zones' setpoint spans (their tensions against r_t's columns)
    regulation: np.ndarray   #: bool (n, nz) sample k is in zone q's regulation windows
    ramp: np.ndarray         #: bool (n,) sample k is in a line-speed change's window
    step_first: np.ndarray   #: int (nz,) first sample of the zone's last setpoint change's window (-1: none)
    step_end: np.ndarray     #: int (nz,) its end (exclusive)
    step_before: np.ndarray  #: (nz,) the setpoint before that change, N
    step_size: np.ndarray    #: (nz,) the change's size, N
    band: float              #: settling band, fraction of the step (tensionctl.verify.metrics.SETTLING_BAND)


class BatchOutput(NamedTuple):
    """The runs' metrics' ingredients and events, filled by the kernel (the runs on the last axis;
    ``-inf`` where a window held no sample)."""

    last: np.ndarray         #: int (B,) samples completed (n: to the end)
    iae_sum: np.ndarray      #: (nz, B) sum over the samples of |t - r|, N (compensated: add iae_comp)
    iae_comp: np.ndarray     #: (nz, B) the compensated sum's running correction, N
    ramp_max: np.ndarray     #: (nz, B) largest |t - r| / |r| on the speed-change windows
    reg_max: np.ndarray      #: (nz, B) largest |t - r| / |r| on the regulation windows
    step_peak: np.ndarray    #: (nz, B) largest (t - before) / size on the last setpoint change's window
    step_out: np.ndarray     #: int (nz, B) last sample of that window outside the settling band (-1: none)
    peak_u: np.ndarray       #: (n_inputs, B) largest |u| over the run
    sat_steps: np.ndarray    #: int (B,) samples with an input at its limit
    sat_first: np.ndarray    #: int (n_inputs, B) first sample each input was at its limit (-1: never)
    slack_first: np.ndarray  #: int (B,) first sample a span was slack (-1: never)
