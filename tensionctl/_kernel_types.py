"""The arguments of the compiled kernels, by name: one named tuple per group.

numba compiles a named tuple like a tuple (the same machine code and cost), so the kernels
read ``P.radius`` and ``S.It`` instead of ``P[0]`` and ``S[0]``.  Plain Python: importing this
module does not import numba.  Who packs what:

* :class:`PlantArrays` — :meth:`tensionctl.NonlinearPlant.kernel_arrays`;
* :class:`FeedforwardArrays` — :meth:`tensionctl.design.base.Feedforward.kernel_arrays`;
* each controller's parameters and memory (:class:`PIParams`, :class:`PIMemory`,
  :class:`LQRParams`, :class:`LQRMemory`, :class:`StateSpaceParams`,
  :class:`StateSpaceMemory`) — the controller itself (``kernel_arrays`` and
  ``restore_kernel_memory`` of its class);
* the loop's (:class:`RunSettings`, :class:`Measurements`, :class:`Tables`,
  :class:`Record`, :class:`Scratch`) — :func:`tensionctl.verify.simulate`.

Arrays are float64 unless marked int (int64) or bool; every array is C-contiguous (numba
compiles one loop per array layout).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["PlantArrays", "FeedforwardArrays", "PIParams", "PIMemory", "LQRParams", "LQRMemory",
           "StateSpaceParams", "StateSpaceMemory", "RunSettings", "Measurements", "Tables", "Record",
           "Scratch", "contiguous", "ints", "padded", "scratch"]


def contiguous(group: NamedTuple) -> NamedTuple:
    """``group`` with every array C-contiguous (a stacked or transposed table would otherwise
    cost numba a second compile, and strided indexing)."""
    return type(group)(*(np.ascontiguousarray(a) if isinstance(a, np.ndarray) else a for a in group))


def ints(values) -> np.ndarray:
    """``values`` as a flat int64 array."""
    return np.asarray(values, dtype=np.int64).reshape(-1)


def padded(rows: list[np.ndarray], width: int) -> np.ndarray:
    """Stack 1-D arrays of different lengths, each padded with its last value (gain schedules
    of different lengths as one table)."""
    out = np.empty((len(rows), width))
    for k, r in enumerate(rows):
        out[k, : len(r)] = r
        out[k, len(r):] = r[-1]
    return out


class PlantArrays(NamedTuple):
    """The nonlinear plant (rollers ``i``, spans ``j``; :mod:`tensionctl._physics`)."""

    radius: np.ndarray      #: (n_rollers,) m; the rolls' entries are replaced by their radius states
    inertia: np.ndarray     #: (n_rollers,) kg m²; the rolls': core and motor, J_c
    friction: np.ndarray    #: (n_rollers,) b_f, N m s
    gain: np.ndarray        #: (n_rollers,) torque gain η, N m per unit input (0 idle)
    roll_sign: np.ndarray   #: (n_rollers,) -1 unwind, +1 rewind, 0 otherwise
    core: np.ndarray        #: (n_rollers,) core radius r_c of the rolls, m (0 otherwise)
    length: np.ndarray      #: (n_spans,) m
    inv_length: np.ndarray  #: (n_spans,) 1/length, 1/m (the kernels multiply: one division per run, not per step)
    inv_inertia: np.ndarray  #: (n_rollers,) 1/inertia, 1/(kg m²) (the fixed rollers'; a roll's inertia varies)
    inv_lam_wound: float    #: 1/lam_wound
    c_h: float              #: h/(2π), m
    k_rho: float            #: 2πρb, kg/m²
    law: float              #: 0 Neo-Hookean (``stiffness`` = G A), 1 Hookean (E A)
    stiffness: float        #: N
    transport: float        #: 0 kinematic, 1 mass balance
    lam_wound: float        #: stretch of the web wound off the unwind
    jdot: float             #: 1 paper's roll equation, 0 momentum balance
    damping: float          #: Kelvin-Voigt c, N s (0 elastic)
    roll_state: np.ndarray  #: int (n_rollers,) where the plant's layout holds the roller's radius (-1: a fixed radius)
    span_carriage: np.ndarray  #: int (n_spans,) the carriage carrying each span (-1: a fixed span)
    span_geometry: np.ndarray  #: (n_spans,) geometry g of the span's carriage (0: a fixed span)
    car_mass: np.ndarray       #: (n_carriages,) m, kg
    car_damping: np.ndarray    #: (n_carriages,) c, N s/m
    car_stiffness: np.ndarray  #: (n_carriages,) k, N/m
    car_preload: np.ndarray    #: (n_carriages,) F0, N
    car_geometry: np.ndarray   #: (n_carriages,) g
    car_gain: np.ndarray       #: (n_carriages,) force gain η, N per unit input (0: a passive carriage)
    car_input: np.ndarray      #: int (n_carriages,) where the input vector holds each carriage's input (-1: passive)
    car_x: np.ndarray          #: int (n_carriages,) where the layout holds each carriage's position
    car_v: np.ndarray          #: int (n_carriages,) where the layout holds each carriage's speed
    ecc_index: np.ndarray = np.zeros(0, np.int64)  #: int (2,) the eccentric roll (:mod:`tensionctl.eccentric`) and
    #: where the layout holds its angle θ; empty (0,): every roll is round
    ecc_e: float = 0.0         #: its eccentricity e, m
    ecc_phase: float = 0.0     #: its phase φ, rad: the web leaves it at R + e sin(θ + φ)


class FeedforwardArrays(NamedTuple):
    """The feed-forward of the driven rollers (:class:`tensionctl.design.base.Feedforward`)."""

    radius: np.ndarray        #: (n_rollers,) m
    inertia: np.ndarray       #: (n_rollers,) kg m²
    friction: np.ndarray      #: (n_rollers,) N m s
    gain: np.ndarray          #: (n_rollers,) η
    roll_sign: np.ndarray     #: (n_rollers,)
    core: np.ndarray          #: (n_rollers,) m
    t0: np.ndarray            #: (n_spans,) steady tensions at the operating point, N
    ratio: np.ndarray         #: (n_rollers,) steady speed over line speed
    zone_of_span: np.ndarray  #: int (n_spans,) tension zone (with a setpoint) of each span
    setpoint: np.ndarray      #: int (n_setpoints,) the setpoint span of each such zone
    driven: np.ndarray        #: int (n_inputs,) the driven rollers, in input order
    u0: np.ndarray            #: (n_inputs,) steady inputs (what the feed-forward gives when off)
    c_h: float                #: m
    k_rho: float              #: kg/m²
    enabled: float            #: 1 feed-forward on, 0 off (then ``u0``)
    jdot: float               #: as :attr:`PlantArrays.jdot`


class PIParams(NamedTuple):
    """The cascaded PI's constants (:class:`tensionctl.design.pi.PIController`); ``P`` points
    per gain schedule, padded with the last."""

    tz: np.ndarray       #: int (nt,) the driven zone of each tension loop
    ratio: np.ndarray    #: (nd,) steady speed ratio of each zone's driven roller
    col: np.ndarray      #: int (nd,) the roll whose radius schedules the zone (0 unwind, 1 rewind, -1 none)
    npts: np.ndarray     #: int (nd,) valid schedule points
    radii: np.ndarray    #: (nd, P) schedule radii, m
    kv: np.ndarray       #: (nd, P, 2) speed loop kp, ki
    kt: np.ndarray       #: (nt, P, 2) tension loop kp, ki
    tcut: np.ndarray     #: (nt, P) load-cell filter cut-off, rad/s (inf: none)
    rcut: np.ndarray     #: (nt, P) setpoint prefilter cut-off, rad/s (inf: none)
    limits: np.ndarray   #: (nd,) torque limits
    ffx: np.ndarray      #: (nt,) speed feed-forward per unit rate of the prefiltered reference (±g N on a held carriage's zone, 0 otherwise)
    act_u: np.ndarray    #: int (na,) each active dancer's input (:mod:`tensionctl.design.pi.active`)
    act_t: np.ndarray    #: int (na,) the tension loop (and measurement) it reads
    act_v: np.ndarray    #: int (na,) where the measurements hold its carriage speed
    act_kt: np.ndarray   #: (na,) K_t / η, input per N of tension error
    act_kv: np.ndarray   #: (na,) c_a / η, input per m/s of carriage speed
    trim_partner: np.ndarray  #: int (nd,) ``trim: pair``: the drive taking the opposite force of each zone's trim, -1 none; empty (0,) when every trim stays on its own drive
    trim_cascade: np.ndarray  #: (nd, nd) the trim map's fixed part (:class:`~tensionctl.design.pi.trim.TrimLayout`); (0, 0) with ``trim_partner``
    trim_gain: np.ndarray     #: (nd,) each drive's torque gain, N m per unit input; (0,) with ``trim_partner``
    trim_radius: np.ndarray   #: (nd,) each drive's radius where no roll schedules it, m; (0,) with ``trim_partner``


class PIMemory(NamedTuple):
    """The cascaded PI's memory (updated in place by the kernel) and scratch."""

    It: np.ndarray       #: (nt,) tension integrators
    Iv: np.ndarray       #: (nd,) speed integrators
    tf: np.ndarray       #: (nt,) load-cell filter states
    rf: np.ndarray       #: (nt,) prefilter states
    mem: np.ndarray      #: (2,) last speed reference (nan at start), 1 before the first step
    poles: np.ndarray    #: (nt, 6) the filter poles of the last cut-offs and step (nan at start)
    t_work: np.ndarray   #: (n_spans,) scratch
    dv: np.ndarray       #: (nd,) scratch: each zone's speed trim from its tension loop
    kpv: np.ndarray      #: (nd,) scratch: scheduled speed-loop gains
    kiv: np.ndarray      #: (nd,)
    e_v: np.ndarray      #: (nd,) scratch: speed errors
    push: np.ndarray     #: (n_inputs,) scratch: sign of each clipped input's excess
    e_t: np.ndarray      #: (nt,) scratch: tension errors
    kpt: np.ndarray      #: (nt,) scratch: scheduled tension-loop gains
    kit: np.ndarray      #: (nt,)
    dv_out: np.ndarray   #: (nd,) scratch: the drives' trims through the trim map (``trim: pair``)


class LQRParams(NamedTuple):
    """The LQR with integral action (:class:`tensionctl.design.lqr.LQRController`); ``nb``
    blocks, ``P`` schedule points."""

    kind: np.ndarray       #: int (nx,) 0 tension of span ``elem``, 1 speed of roller ``elem``, 2 a carriage's
    #: position (reference ``xbase + xcoef r[elem]``), 3 a carriage's speed (reference 0)
    elem: np.ndarray       #: int (nx,)
    int_state: np.ndarray  #: int (nz,) the integrated states
    bns: np.ndarray        #: int (nb,) states per block
    bni: np.ndarray        #: int (nb,) integrals per block
    bnu: np.ndarray        #: int (nb,) inputs per block
    xrows: np.ndarray      #: int (nb, max ns) each block's state rows
    urows: np.ndarray      #: int (nb, max nu) each block's input rows
    zoff: np.ndarray       #: int (nb,) each block's first integral
    col: np.ndarray        #: int (nb,) the scheduling roll (as :attr:`PIParams.col`)
    npts: np.ndarray       #: int (nb,)
    radii: np.ndarray      #: (nb, P) m
    K: np.ndarray          #: (nb, P, max nu, max ns + max ni) gains
    limits: np.ndarray     #: (n_inputs,)
    mptr: np.ndarray       #: int: a damped web's measurement map C_y⁻¹ in CSR form (empty: none)
    mcol: np.ndarray       #: int
    mval: np.ndarray       #: the map's values
    xop: np.ndarray        #: (nx,) operating point of the measured states (empty: no map)
    xbase: np.ndarray      #: (nx,) m: a carriage position's reference offset (0 for other kinds)
    xcoef: np.ndarray      #: (nx,) its slope on reference ``elem`` (1 held; -g n / k floating, m/N)


class LQRMemory(NamedTuple):
    """The LQR's memory and scratch."""

    z: np.ndarray        #: (nz,) integrals
    mem: np.ndarray      #: (1,) last speed reference (nan at start)
    x_ref: np.ndarray    #: (nx,) scratch
    e_int: np.ndarray    #: (nz,) scratch
    push: np.ndarray     #: (n_inputs,) scratch
    t_work: np.ndarray   #: (n_spans,) scratch
    dev: np.ndarray      #: (nx,) scratch


class StateSpaceParams(NamedTuple):
    """The generic state-space controller at the run's time step
    (:class:`tensionctl.design.statespace.StateSpaceController`)."""

    A: np.ndarray        #: (n, n)
    B: np.ndarray        #: (n, n_w): the measurements without the radii, then the references
    Cm: np.ndarray       #: (n_u, n)
    D: np.ndarray        #: (n_u, n_w)
    y_op: np.ndarray     #: (n_y,) operating point of the measurements
    r_op: np.ndarray     #: (n_r,) of the references
    hold: np.ndarray     #: bool (n,) the states anti-windup may hold
    limits: np.ndarray   #: (n_u,)


class StateSpaceMemory(NamedTuple):
    """The state-space controller's state and scratch."""

    x: np.ndarray        #: (n,) controller state
    mem: np.ndarray      #: (1,) last speed reference (nan at start)
    w: np.ndarray        #: (n_w,) scratch
    x_next: np.ndarray   #: (n,) scratch
    push: np.ndarray     #: (n_u,) scratch
    t_work: np.ndarray   #: (n_spans,) scratch


class RunSettings(NamedTuple):
    """One closed-loop run's settings."""

    h: float             #: RK4 step, s
    substeps: int        #: RK4 steps per controller sample
    Ts: float            #: controller sample time, s
    speed_limit: float   #: |v| beyond which the run stops (diverged), m/s
    stretch_limit: float  #: stretch beyond which the run stops (the tension limit through the law)
    lc_pole: float       #: load-cell filter pole per sample (0: none)
    driven: np.ndarray   #: int (n_inputs,) the driven rollers


class Measurements(NamedTuple):
    """What the controller measures, in its measurement order."""

    kind: np.ndarray        #: int (n_meas,) 0 span tension, 1 roller speed, 2 roll radius
    index: np.ndarray       #: int (n_meas,) the span (tensions), else the state in the plant's layout
    is_tension: np.ndarray  #: bool (n_meas,)
    gain: np.ndarray        #: (n_meas,) what the sensor reads per unit of the true value: a load cell's calibration
    #: (:attr:`tensionctl.line.Span.load_cell_gain`), 1 for speeds and states


class Tables(NamedTuple):
    """The run's inputs per sample."""

    r: np.ndarray      #: (n, n_refs) references
    d: np.ndarray      #: (n, n_rollers) torque disturbances, N m
    noise: np.ndarray  #: (n or 0, n_meas) measurement noise


class Record(NamedTuple):
    """What the run records per sample (filled in place), one row per signal: the rows of a
    run's result without a transpose."""

    X: np.ndarray      #: (n_states, n)
    U: np.ndarray      #: (n_inputs, n)
    HIT: np.ndarray    #: bool (n_inputs, n) saturated
    DLAM: np.ndarray   #: (n_spans, n) stretch rates


class Scratch(NamedTuple):
    """The closed loop's work arrays, allocated by its caller (:func:`scratch`): the loops
    allocate nothing, so that they compile without reference counting
    (:func:`tensionctl._jit.njit`)."""

    y: np.ndarray       #: (n_meas,) measurements
    y_filt: np.ndarray  #: (n_meas,) load-cell filter states
    u: np.ndarray       #: (n_inputs,) inputs
    hit: np.ndarray     #: bool (n_inputs,) saturated
    tau: np.ndarray     #: (n_rollers + n_carriages,) roller torques, N m, then the carriages' actuator forces η u, N
    k1: np.ndarray      #: (n_states,) the first RK4 stage
    work: np.ndarray    #: (5, n_states) the RK4 stages and the stage state
    tens: np.ndarray    #: (n_spans,) span tensions


def scratch(n_meas: int, n_inputs: int, n_rollers: int, n_states: int, n_spans: int,
            n_carriages: int = 0) -> Scratch:
    """A closed loop's :class:`Scratch` (each array written before it is read; ``tau`` holds
    the carriages' actuator forces after the roller torques)."""
    return Scratch(np.empty(n_meas), np.empty(n_meas), np.empty(n_inputs), np.zeros(n_inputs, np.bool_),
                   np.empty(n_rollers + n_carriages), np.empty(n_states), np.empty((5, n_states)), np.empty(n_spans))
