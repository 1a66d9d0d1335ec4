"""Cascaded PI design: per tension zone an outer tension PI that corrects the speed reference
of an inner speed PI on the zone's driven roller; a speed PI on the master.

Each loop is tuned at one frequency, exactly: with the plant's response ``P`` at the target
crossover ``ω_c`` and the wanted phase margin ``φ_m``, the PI must make
``C(jω_c) P(jω_c) = exp(j(φ_m - π))``.  A PI has two real parameters, so this one complex
equation fixes both (continuous ``C = k_p + k_i/s``; discrete ``C = k_p + k_i T/(z - 1)`` on
the zero-order-hold plant).  A solution with ``k_p k_i <= 0`` would put the PI zero in the
right half-plane: that crossover is refused with a :class:`DesignError`.

Plants, from the zone's linear model (exact Jacobian, the design's material, roll radius
frozen): the inner loop sees the roller's own speed equation (web tension held); the outer
loop sees the whole zone with its inner loop closed (neighbouring zones held).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, replace
from typing import Mapping

import control
import numpy as np

from ... import signals as sig
from ..._kernel_types import PIMemory, PIParams, contiguous, ints, padded
from ...line import Line
from ...linear.build import ModelCache
from ...linear.model import zoh
from ..base import Controller, DesignError, blame, check_material, designs, interpolate, numerics, schedule_radii
from ..interconnect import Fragility
from .sequential import LinePlants, LineTuning, OuterLoop, close_sequentially, fragility, retune_master, weakest_point
from .active import ActiveLoop, close_active, design_active_loop
from .settings import Coupling, PISettings
from .trim import trim_layout, trim_matrix

__all__ = ["PIGains", "LoopDesign", "PIController", "design_pi", "pi_at_crossover"]


@dataclass(frozen=True)
class PIGains:
    """Parallel PI gains: ``u = kp e + ki ∫e`` (discrete: forward-Euler integral)."""

    kp: float
    ki: float


@dataclass(frozen=True)
class LoopDesign:
    """One tuned loop and the model it was tuned on.

    Attributes
    ----------
    zone, loop : str
        Zone name and ``"speed"`` or ``"tension"``.
    radius : float or None
        Roll radius of this design point (roll zones), m.
    plant : control.StateSpace
        SISO plant the loop was tuned on (discrete when the design is).
    gains : PIGains
    crossover, phase_margin : float
        The specification, rad/s and degrees (None for hand-entered gains).
    """

    zone: str
    loop: str
    radius: float | None
    plant: control.StateSpace
    gains: PIGains
    crossover: float | None
    phase_margin: float | None

    def pi_system(self) -> control.StateSpace:
        """The PI as a python-control system (same time base as the plant)."""
        kp, ki = self.gains.kp, self.gains.ki
        if self.plant.isdtime(strict=True):
            T = self.plant.dt
            return control.ss([[1.0]], [[T * ki]], [[1.0]], [[kp]], T)
        return control.ss([[0.0]], [[ki]], [[1.0]], [[kp]])

    def loop_transfer(self) -> control.StateSpace:
        """``L = C P``."""
        return control.series(self.pi_system(), self.plant)


def _response(A: np.ndarray, B: np.ndarray, C: np.ndarray, w: float, Ts: float | None) -> complex:
    z = cmath.exp(1j * w * Ts) if Ts else 1j * w
    n = A.shape[0]
    return complex((C @ np.linalg.solve(z * np.eye(n) - A, B)).item())


def pi_at_crossover(P: complex, w: float, phase_margin_deg: float, Ts: float | None, what: str) -> PIGains:
    """The PI with ``|C P| = 1`` and phase margin ``phase_margin_deg`` at ``w`` (rad/s)."""
    target = cmath.exp(1j * (math.radians(phase_margin_deg) - math.pi))
    Ct = target / P
    if Ts:
        F = Ts / (cmath.exp(1j * w * Ts) - 1.0)
        ki = Ct.imag / F.imag
        kp = Ct.real - ki * F.real
    else:
        kp, ki = Ct.real, -w * Ct.imag
    if not kp * ki > 0:
        phase = math.degrees(cmath.phase(P))
        raise DesignError(
            f"{what}: no PI reaches crossover {w:g} rad/s with phase margin {phase_margin_deg:g} deg "
            f"(plant phase there {phase:.1f} deg); choose a lower crossover or a smaller phase margin"
        )
    return PIGains(float(kp), float(ki))


class _ZoneModel:
    """The zone's own linear model (couplings ignored), physical units, as its drive sees it:
    ``B`` the drive's column, with the zone's active-dancer loop (``active``) closed."""

    def __init__(self, models: ModelCache, zone, radius: dict | None, active: ActiveLoop | None = None) -> None:
        line = models.line
        model = models.get(radius)
        blk = model.zones[zone.name]
        Minv = np.linalg.inv(blk.M)
        self.A, self.B = close_active(Minv @ blk.C, Minv @ blk.B, blk.states, blk.inputs, active)
        self.states = blk.states
        self.iv = blk.states.index(sig.speed(line.rollers[zone.roller].name))
        out = line.zone_output(zone)  # the load-cell tension, or the position of the carriage the zone holds
        self.it = blk.states.index(out.name) if out is not None else None


def _ss(A, B, C, Ts):
    return control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])), Ts) if Ts else control.ss(A, B, C, 0)


def _speed_plant(zm: _ZoneModel, Ts: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = zm.A[zm.iv, zm.iv]
    b = zm.B[zm.iv, 0]
    A, B = np.array([[a]]), np.array([[b]])
    if Ts:
        A, B = zoh(A, B, Ts)
    return A, B, np.array([[1.0]])


def _filter_pole(wf: float | None, Ts: float | None) -> float:
    """Discrete pole of the load-cell filter (0 for none, whose output is its input)."""
    return 0.0 if wf is None else math.exp(-wf * Ts)


def _tension_plant(zm: _ZoneModel, g: PIGains, Ts: float | None, wf: float | None):
    """Zone with its inner speed PI closed, then the load-cell filter: input the speed-
    reference correction (m/s), output the filtered load-cell tension (N)."""
    n = zm.A.shape[0]
    ev = np.zeros((1, n))
    ev[0, zm.iv] = 1.0
    ct = np.zeros((1, n + 1))
    ct[0, zm.it] = 1.0
    if Ts:
        Ad, Bd = zoh(zm.A, zm.B, Ts)
        A = np.block([[Ad - g.kp * Bd @ ev, Bd], [-Ts * g.ki * ev, np.ones((1, 1))]])
        B = np.vstack([g.kp * Bd, [[Ts * g.ki]]])
        if wf is None:
            return A, B, ct
        # y_f[k] = p y_f[k-1] + (1 - p) t[k]: with the state s[k] = y_f[k-1],
        # s[k+1] = p s[k] + (1 - p) t[k] and the output is that same value
        p = _filter_pole(wf, Ts)
        A2 = np.block([[A, np.zeros((n + 1, 1))], [(1 - p) * ct, p * np.ones((1, 1))]])
        B2 = np.vstack([B, [[0.0]]])
        C2 = np.hstack([(1 - p) * ct, [[p]]])
        return A2, B2, C2
    A = np.block([[zm.A - g.kp * zm.B @ ev, zm.B], [-g.ki * ev, np.zeros((1, 1))]])
    B = np.vstack([g.kp * zm.B, [[g.ki]]])
    if wf is None:
        return A, B, ct
    A2 = np.block([[A, np.zeros((n + 1, 1))], [wf * ct, -wf * np.ones((1, 1))]])
    B2 = np.vstack([B, [[0.0]]])
    C2 = np.zeros((1, n + 2))
    C2[0, -1] = 1.0
    return A2, B2, C2


def _auto_tension_bandwidth(zm: _ZoneModel, g: PIGains, wv: float) -> float:
    """A fifth of the lowest oscillatory mode of the zone with its speed loop closed, at most wv/5."""
    A, _, _ = _tension_plant(zm, g, None, None)
    ev = np.linalg.eigvals(A)
    osc = np.abs(ev.imag[np.abs(ev.imag) > 1e-6 * np.abs(ev).max()])
    w = wv / 5.0
    if osc.size:
        w = min(w, 0.2 * float(osc.min()))
    return w


def _auto_tension_loop(zm, g, wv, pm, Ts, filter_ratio, what):
    """The largest tension crossover (from a fifth of the zone's lowest resonance, at most wv/5,
    downwards by factors 0.8) whose tuned loop is stable and keeps every resonance peak of
    |L| below 0.5 (6 dB gain margin on the peaks)."""
    w = _auto_tension_bandwidth(zm, g, wv)
    for _ in range(40):
        wf = filter_ratio * w if filter_ratio else None
        A, B, C = _tension_plant(zm, g, Ts, wf)
        try:
            gains = pi_at_crossover(_response(A, B, C, w, Ts), w, pm, Ts, what)
            _check_closed_loop(A, B, C, gains, Ts, what)
        except DesignError:
            w *= 0.8
            continue
        top = math.pi / Ts if Ts else 1e3 * wv
        grid = np.geomspace(2.0 * w, top, 400)
        peak = max(abs(_response(A, B, C, x, Ts) * _pi_response(gains, x, Ts)) for x in grid)
        if peak < 0.5:
            return w, gains, (A, B, C)
        w *= 0.8
    raise DesignError(f"{what}: no stable tension crossover found down to {w:.3g} rad/s; give tension_bandwidth")


def speed_loop(zm: _ZoneModel, wv: float, pm: float, Ts: float | None, what: str):
    """The speed PI of a zone's roller at crossover ``wv`` (rad/s) and phase margin ``pm``
    (degrees) on its own speed equation: ``(A, B, C, gains)``, the plant it was tuned on and the
    gains; a :class:`DesignError` naming ``what`` when no PI reaches it or its loop is unstable."""
    A, B, C = _speed_plant(zm, Ts)
    g = pi_at_crossover(_response(A, B, C, wv, Ts), wv, pm, Ts, what)
    _check_closed_loop(A, B, C, g, Ts, what)
    return A, B, C, g


def _pi_response(g: PIGains, w: float, Ts: float | None) -> complex:
    if Ts:
        return g.kp + g.ki * Ts / (cmath.exp(1j * w * Ts) - 1.0)
    return g.kp + g.ki / (1j * w)


def _check_closed_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, g: PIGains, Ts: float | None, what: str) -> None:
    """Refuse a loop whose closed loop (unit negative feedback through the PI) is unstable."""
    if Ts:
        Acl = np.block([[A - g.kp * B @ C, B], [-Ts * g.ki * C, np.ones((1, 1))]])
        bad = np.abs(np.linalg.eigvals(Acl)).max() >= 1.0
    else:
        Acl = np.block([[A - g.kp * B @ C, B], [-g.ki * C, np.zeros((1, 1))]])
        bad = np.linalg.eigvals(Acl).real.max() >= 0.0
    if bad:
        raise DesignError(
            f"{what}: the tuned loop is unstable on its own model (another crossover, e.g. at a web "
            "resonance); lower the crossover or raise the load-cell filtering"
        )



@dataclass(frozen=True)
class ZoneLoops:
    """The PI gains of one zone, per schedule radius.

    Attributes
    ----------
    zone : str
    roller : str
        The zone's driven roller (its actuator).
    load_cell : str or None
        Span of the zone's tension measurement (None for the master and a dancer-position zone).
    roll : str or None
        Roll whose radius schedules the gains (unwind / rewind zones), else None.
    radii : ndarray
        Schedule radii, m (one entry, the current radius, for unscheduled zones).
    speed : tuple of PIGains
        Inner speed-loop gains per radius.
    tension : tuple of PIGains or None
        Outer-loop gains per radius (None for the master): the tension loop (m/s per N), or on a
        zone that holds its carriage at a position the dancer-position loop (m/s per m).
    tension_filter : tuple of float or None
        Load-cell filter cut-off per radius, rad/s (None: no filter).
    reference_filter : tuple of float or None
        Setpoint prefilter cut-off per radius, rad/s (None: no prefilter).
    """

    zone: str
    roller: str
    load_cell: str | None
    roll: str | None
    radii: np.ndarray
    speed: tuple[PIGains, ...]
    tension: tuple[PIGains, ...] | None
    tension_filter: tuple[float, ...] | None = None
    reference_filter: tuple[float, ...] | None = None
    carriage: str | None = None
    """The carriage whose position the outer loop holds (the classical dancer-position loop: the
    zone's drive trims its speed to keep the dancer at its setpoint while the load sets the
    tension); None for a tension loop."""
    active: ActiveLoop | None = None
    """The active-dancer loop on the zone's actuated carriage (:mod:`.active`); None: none (a
    passive carriage, or no carriage)."""

    @property
    def measured(self) -> str | None:
        """The outer loop's measurement: ``t_<load_cell>`` or ``x_<carriage>`` (None: the master)."""
        if self.load_cell is not None:
            return sig.tension(self.load_cell)
        if self.carriage is not None:
            return sig.position(self.carriage)
        return None


@designs
def design_pi(settings: PISettings, line: Line) -> "PIController":
    """Tune every loop of a cascaded PI design from its specification (or take hand gains)."""
    material = check_material(line, settings.material)
    Ts = settings.sample_time
    models = ModelCache(line, material)
    zones, designs, outer = [], [], []
    for z in line.zones:
        roller = line.rollers[z.roller]
        spec = settings.loops.get(z.name)
        wv = (spec.speed_bandwidth if spec and spec.speed_bandwidth else settings.speed_bandwidth)
        wt_given = spec.tension_bandwidth if spec and spec.tension_bandwidth else settings.tension_bandwidth
        pm = (spec.phase_margin if spec and spec.phase_margin else settings.phase_margin)
        # the settings a failing loop points at: the zone's own override when it has one
        wv_field = f"loops.{z.name}.speed_bandwidth" if spec and spec.speed_bandwidth else "speed_bandwidth"
        wt_field = f"loops.{z.name}.tension_bandwidth" if spec and spec.tension_bandwidth else "tension_bandwidth"
        if Ts and max(wv, wt_given or 0.0) >= math.pi / Ts:
            raise DesignError(
                f"zone {z.name!r}: crossover {max(wv, wt_given or 0.0):g} rad/s is above the Nyquist "
                f"frequency {math.pi / Ts:.4g} rad/s of the sample time {Ts:g} s",
                wv_field if wv >= (wt_given or 0.0) else wt_field,
            )
        roll = roller.name if roller.is_roll else None
        radii = schedule_radii(line, z.roller, settings.schedule_points) if roll else np.array([roller.radius])
        speed_g, tension_g, filters, prefilters = [], [], [], []
        with numerics(f"zone {z.name!r}: active dancer"):  # on an actuated carriage (radius-independent)
            blk0 = models.get(None).zones[z.name]
            active = design_active_loop(line, z, np.linalg.solve(blk0.M, blk0.C), blk0.states,
                                        settings.active_dancer, Ts)
        for R in radii:
            where = f"zone {z.name!r}" + (f" at R = {R:.4g} m" if roll else "")
            with numerics(f"{where}: linear model"):
                zm = _ZoneModel(models, z, {roll: float(R)} if roll else None, active)
            with numerics(f"{where}: speed loop"), blame(wv_field):
                hand = spec is not None and spec.kp_speed is not None
                if hand:  # hand-entered gains are the user's; `tensionctl check` judges them
                    A, B, C = _speed_plant(zm, Ts)
                    g = PIGains(spec.kp_speed, spec.ki_speed)
                else:
                    A, B, C, g = speed_loop(zm, wv, pm, Ts, f"zone {z.name!r} speed loop at R = {R:.4g} m")
            speed_g.append(g)
            designs.append(LoopDesign(z.name, "speed", float(R) if roll else None, _ss(A, B, C, Ts), g,
                                      None if hand else wv, None if hand else pm))
            if line.zone_output(z) is None:  # the master: its speed loop only
                continue
            loop = "tension" if z.setpoint_span is not None else "dancer-position"
            what = f"zone {z.name!r} {loop} loop at R = {R:.4g} m"
            with numerics(f"{where}: tension loop"), blame(wt_field):
                if wt_given:
                    wt = wt_given
                    wf = settings.load_cell_filter * wt if settings.load_cell_filter else None
                    A, B, C = _tension_plant(zm, g, Ts, wf)
                    gt = pi_at_crossover(_response(A, B, C, wt, Ts), wt, pm, Ts, what)
                    _check_closed_loop(A, B, C, gt, Ts, f"{what}, crossover {wt:.4g} rad/s")
                else:
                    wt, gt, (A, B, C) = _auto_tension_loop(zm, g, wv, pm, Ts, settings.load_cell_filter, what)
            hand = spec is not None and spec.kp_tension is not None
            if hand:
                gt = PIGains(spec.kp_tension, spec.ki_tension)
            else:  # the sequential stage re-tunes it on the whole line
                outer.append(OuterLoop(len(zones), len(tension_g), float(wt), not wt_given, wt_field))
            designs.append(LoopDesign(z.name, "tension", float(R) if roll else None, _ss(A, B, C, Ts), gt,
                                      None if hand else wt, None if hand else pm))
            tension_g.append(gt)
            filters.append(settings.load_cell_filter * wt if settings.load_cell_filter else None)
            prefilters.append(settings.reference_filter * wt if settings.reference_filter else None)
        zones.append(
            ZoneLoops(
                zone=z.name,
                roller=roller.name,
                load_cell=line.spans[z.setpoint_span].name if z.setpoint_span is not None else None,
                roll=roll,
                radii=np.asarray(radii, float),
                speed=tuple(speed_g),
                tension=tuple(tension_g) if line.zone_output(z) is not None else None,
                tension_filter=tuple(filters) if (filters and filters[0] is not None) else None,
                reference_filter=tuple(prefilters) if (prefilters and prefilters[0] is not None) else None,
                carriage=line.carriages[z.carriage].name if z.setpoint_span is None and z.carriage is not None else None,
                active=active,
            ))
    tuning, stable = (), None
    if outer and settings.coupling is Coupling.SEQUENTIAL:
        zones, tuning, stable = close_sequentially(settings, line, material,
                                                   LinePlants(models, line, material, settings.sample_time), zones,
                                                   outer, settings.coupling_passes)
    elif outer and settings.coupling is Coupling.AUTO:
        plants = LinePlants(models, line, material, Ts)
        zones, tuning, fr = _auto_coupling(settings, line, material, plants, zones, outer)
        zones, designs, fr = retune_master(settings, line, models, plants, zones, designs, fr)
        stable = fr.stable
    zones = [scale_gains(z, settings.gain_scale) for z in zones]
    return PIController(settings, line, material, tuple(zones), tuple(designs), tuning, stable)


def _auto_coupling(settings: PISettings, line: Line, material, plants: LinePlants, zones: list,
                   outer: list) -> tuple[list, tuple, Fragility]:
    """``coupling: auto``: keep the zone-at-a-time gains when the whole line's loop stays stable
    under a gain ×2, ×½ or ×e^{±j30°} at each actuator over the roll; else re-tune sequentially
    (tuned at the file's radii, then at the roll point where the loop fares worst) and keep the
    result that fares best (:attr:`.sequential.Fragility.score`).  Returns the zones, the
    stage's record and their :class:`Fragility`."""
    with numerics("the whole line's loop"):
        before, weakest = weakest_point(settings, line, material, zones, plants)
    if before.robust:
        return zones, (), before
    own = (line.unwind.radius, line.rewind.radius)
    best = (before, zones, ())
    for at in dict.fromkeys((own, weakest)):  # tuned at the file's radii, then where the loop fares worst
        try:
            retuned, tuning, now = close_sequentially(settings, line, material, plants, zones,
                                                      [replace(lp) for lp in outer], settings.coupling_passes, at)
        except DesignError:  # no PI on the whole line at a crossover the user gave: theirs stays
            break
        if now:
            with numerics("the whole line's loop"):
                after = fragility(settings, line, material, retuned, plants)
            if after.score > best[0].score:
                best = (after, retuned, tuning)
        if best[0].robust:
            break
    return best[1], best[2], best[0]


def _position_feedforward(line: Line, z: "ZoneLoops") -> float:
    """The speed the zone's drive must add per unit rate of its carriage's position setpoint,
    ``±g N`` (m/s per m/s): a carriage on N spans stores ``g N`` m of web per m of travel, so the
    drive feeding it runs ``g N ẋ_r`` faster (the entry of an unwind-side zone) or slower (the exit
    of a rewind-side zone) than the line.  0 for a tension loop, and for a zone without a setpoint
    prefilter (the rate of an unfiltered sampled setpoint is not a proper linear form)."""
    if z.carriage is None or z.reference_filter is None:
        return 0.0
    k = next(i for i, c in enumerate(line.carriages) if c.name == z.carriage)
    c = line.carriages[k]
    zone = next(zz for zz in line.zones if zz.carriage == k)
    feeds = zone.roller <= zone.spans[0]  # the drive sits upstream of the carriage's spans
    return (1.0 if feeds else -1.0) * c.geometry * len(c.spans)


GAIN_SCALE_KEYS = ("kp_speed", "ki_speed", "kp_tension", "ki_tension")
"""The gains ``PISettings.gain_scale`` multiplies, per zone (``<zone>.<gain>``)."""


def scale_gains(z: ZoneLoops, scale: Mapping[str, float]) -> ZoneLoops:
    """Zone ``z`` with its gains multiplied, at every schedule radius, by ``scale``'s entries
    ``<zone>.kp_speed`` ... ``<zone>.ki_tension`` (absent: 1), as ``tensionctl tune`` finds them."""
    f = {k: float(scale.get(f"{z.zone}.{k}", 1.0)) for k in GAIN_SCALE_KEYS}
    if all(v == 1.0 for v in f.values()):
        return z
    return replace(z, speed=tuple(PIGains(g.kp * f["kp_speed"], g.ki * f["ki_speed"]) for g in z.speed),
                   tension=None if z.tension is None else tuple(
                       PIGains(g.kp * f["kp_tension"], g.ki * f["ki_tension"]) for g in z.tension))


class PIController(Controller):
    """Cascaded PI controller with feed-forward, anti-windup and radius scheduling.

    Build it with :func:`design_pi` (or from a gain file, :func:`tensionctl.load_gains`).
    """

    def __init__(self, settings: PISettings, line: Line, material, zones: tuple[ZoneLoops, ...],
                 designs: tuple[LoopDesign, ...] = (), line_tuning: tuple[LineTuning, ...] = (),
                 line_stable: bool | None = None) -> None:
        super().__init__(settings, line, material)
        self.zones = zones
        self.designs = designs
        self.line_tuning = line_tuning
        """What sequential loop closing did to each outer loop (:mod:`.sequential`; empty with
        ``coupling: zone``, hand gains or a gain file): the zone-at-a-time ``designs`` hold the
        first stage, these the gains the controller runs (before ``gain_scale``)."""
        self.line_stable = line_stable
        """Whether the whole line's linear loop is stable at the line's radii and both ends of the
        roll (:func:`~tensionctl.design.interconnect.roll_points`), as the ``coupling`` stage judged it (None:
        ``coupling: zone``, or no outer loop to judge)."""
        if [z.roller for z in zones] != [line.rollers[i].name for i in line.driven]:
            raise ValueError("PI zones must be given in the line's driven-roller order")
        self._tz = [k for k, z in enumerate(zones) if z.measured is not None]  # outer-loop zones, driven index
        self._ffx = np.array([_position_feedforward(line, zones[k]) for k in self._tz], float)
        # active dancers (:mod:`.active`): u_<carriage> = -(K_t (t_m - r_f) + c_a ẋ) / η on the
        # load cell of their zone's tension loop and the carriage's speed
        act = [(k, z.active) for k, z in enumerate(zones) if z.active is not None]
        self._active = tuple(a for _, a in act)
        self._act_t = np.array([self._tz.index(k) for k, _ in act], int)
        self._act_u = np.array([self.input_names.index(a.input) for a in self._active], int)
        self._act_kt = np.array([a.tension_gain / a.force_gain for a in self._active], float)
        self._act_kv = np.array([a.speed_gain / a.force_gain for a in self._active], float)
        self._ratio = self.ff.speed_ratio[list(line.driven)]
        roll_names = (line.unwind.name, line.rewind.name)
        self._roll_col = [None if z.roll is None else roll_names.index(z.roll) for z in zones]
        self._tables: list | None = None  # gain schedules as arrays, built on first use
        self._trim = trim_layout(line, settings.trim, self._ratio)
        self._mixed = not self._trim.identity  # some zone's trim reaches another drive
        self._reset_state()

    @property
    def warnings(self) -> tuple[str, ...]:
        if self.line_stable:  # the coupling stage judged the same loop at the same points
            return ()
        return super().warnings

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return (
            tuple(self.zones[k].measured for k in self._tz)
            + tuple(sig.speed(z.roller) for z in self.zones)
            + tuple(a.speed_measurement for a in self._active)
            + (sig.radius(self.line.unwind.name), sig.radius(self.line.rewind.name))
        )

    def _reset_state(self) -> None:
        self._It = np.zeros(len(self._tz))
        self._Iv = np.zeros(len(self.zones))
        self._tf: np.ndarray | None = None  # filtered load-cell tensions (set on the first step)
        self._rf: np.ndarray | None = None  # prefiltered tension setpoints (set on the first step)

    def filters_at(self, R0: float, Rn: float, which: str = "tension_filter") -> np.ndarray:
        """Cut-off of each tension zone's load-cell filter (``which="tension_filter"``) or
        setpoint prefilter (``"reference_filter"``) at the roll radii, rad/s (inf: none)."""
        radii = (R0, Rn)
        out = []
        for k in self._tz:
            z, col = self.zones[k], self._roll_col[k]
            cut = getattr(z, which)
            if cut is None:
                out.append(np.inf)
                continue
            R = radii[col] if col is not None else z.radii[0]
            out.append(float(interpolate(z.radii, np.array(cut), R)))
        return np.array(out)

    def gains_at(self, R0: float, Rn: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(kp_v, ki_v, kp_t, ki_t)`` at roll radii R0, Rn (interpolated on the schedules)."""
        if self._tables is None:
            self._tables = [
                (np.array([[g.kp, g.ki] for g in z.speed]),
                 np.array([[g.kp, g.ki] for g in z.tension]) if z.tension is not None else None)
                for z in self.zones
            ]
        radii = (R0, Rn)
        kv, kt = [], []
        for z, col, (sv, st) in zip(self.zones, self._roll_col, self._tables):
            R = radii[col] if col is not None else z.radii[0]
            kv.append(interpolate(z.radii, sv, R))
            if st is not None:
                kt.append(interpolate(z.radii, st, R))
        kv = np.array(kv)
        kt = np.array(kt).reshape(-1, 2)
        return kv[:, 0], kv[:, 1], kt[:, 0], kt[:, 1]

    def trim_matrix(self, R0: float, Rn: float, kpv: np.ndarray | None = None) -> np.ndarray:
        """The map (nd, nd) from the zones' speed trims to the drives' speed-reference
        corrections at roll radii ``R0``, ``Rn`` (m) (``settings.trim``,
        :func:`~tensionctl.design.pi.trim.trim_matrix`; the identity for ``trim: own``);
        ``kpv``: the speed-loop gains scheduled there, if already at hand."""
        if not self._mixed:
            return np.eye(len(self.zones))
        if kpv is None:
            kpv = self.gains_at(R0, Rn)[0]
        radii = (R0, Rn)
        R = np.array([self.line.rollers[i].radius if c is None else radii[c]
                      for i, c in zip(self.line.driven, self._roll_col)])
        return trim_matrix(self._trim, kpv, R)

    # ------------------------------------------------------ compiled step
    @property
    def trims_reach_other_drives(self) -> bool:
        """Whether ``trim`` sends some zone's trim to drives other than its own (``trim: pair``
        where it applies): the compiled step runs the map (:func:`tensionctl._kernels._trim_into`);
        the batched runs and the code export do not have it yet and refuse such a controller."""
        return self._mixed

    def kernel_arrays(self, dt: float | None = None) -> tuple[PIParams, PIMemory]:
        """This controller's constants and memory for the compiled step (:func:`tensionctl._kernels.pi_step`;
        ``dt`` unused: the kernel takes the time step at each call)."""
        zones, tz = self.zones, self._tz
        width = max(len(z.radii) for z in zones)
        radii = padded([np.asarray(z.radii, float) for z in zones], width)
        kv = np.stack([padded([np.array([g.kp for g in z.speed]), np.array([g.ki for g in z.speed])], width).T
                       for z in zones])
        kt = np.stack([padded([np.array([g.kp for g in zones[k].tension]), np.array([g.ki for g in zones[k].tension])],
                               width).T for k in tz]).reshape(len(tz), width, 2)

        def cutoffs(which: str) -> np.ndarray:
            rows = [np.array(getattr(zones[k], which), float) if getattr(zones[k], which) is not None
                    else np.array([math.inf]) for k in tz]
            return padded(rows, width) if rows else np.zeros((0, width))

        params = PIParams(tz=ints(tz), ratio=np.asarray(self._ratio, float),
                          col=ints([-1 if c is None else c for c in self._roll_col]),
                          npts=ints([len(z.radii) for z in zones]), radii=radii, kv=kv, kt=kt,
                          tcut=cutoffs("tension_filter"), rcut=cutoffs("reference_filter"),
                          limits=np.asarray(self.limits, float), ffx=np.asarray(self._ffx, float),
                          act_u=ints(self._act_u), act_t=ints(self._act_t),
                          act_v=ints(len(tz) + len(zones) + np.arange(len(self._active))),
                          act_kt=np.asarray(self._act_kt, float), act_kv=np.asarray(self._act_kv, float),
                          **self._trim_arrays())
        nt, nd = len(tz), len(zones)
        first = self._tf is None
        state = PIMemory(It=self._It.copy(), Iv=self._Iv.copy(),
                         tf=np.zeros(nt) if first else self._tf.copy(), rf=np.zeros(nt) if first else self._rf.copy(),
                         mem=np.array([math.nan if self._last_v_ref is None else self._last_v_ref,
                                       1.0 if first else 0.0]),
                         poles=np.full((nt, 6), math.nan), t_work=np.zeros(self.line.n_spans),
                         dv=np.zeros(nd), kpv=np.zeros(nd), kiv=np.zeros(nd), e_v=np.zeros(nd),
                         push=np.zeros(len(self.input_names)),
                         e_t=np.zeros(nt), kpt=np.zeros(nt), kit=np.zeros(nt), dv_out=np.zeros(nd))
        return contiguous(params), contiguous(state)

    def _trim_arrays(self) -> dict[str, np.ndarray]:
        """:class:`PIParams`' ``trim_*`` fields: the trim map's layout, empty when every trim
        stays on its own drive (the compiled step then skips the map)."""
        if not self._mixed:
            return {"trim_partner": ints([]), "trim_cascade": np.zeros((0, 0)), "trim_gain": np.zeros(0),
                    "trim_radius": np.zeros(0)}
        return {"trim_partner": ints(self._trim.partner), "trim_cascade": np.asarray(self._trim.cascade, float),
                "trim_gain": np.asarray(self._trim.torque_gain, float),
                "trim_radius": np.array([float(self.line.rollers[i].radius) for i in self.line.driven])}

    def restore_kernel_memory(self, S: PIMemory) -> np.ndarray:
        """Take the memory the compiled step left in ``S``; returns its ``mem`` array."""
        self._It, self._Iv, self._tf, self._rf = S.It.copy(), S.Iv.copy(), S.tf.copy(), S.rf.copy()
        return S.mem


    def step(self, measurements, references, dt: float | None = None) -> np.ndarray:
        dt = self._dt(dt)
        y = self._vector(measurements, self.measurement_names)
        r = self._vector(references, self.reference_names)
        nt = len(self._tz)
        nd, na = len(self.zones), len(self._active)
        t_meas, v_meas, xd_meas, (R0, Rn) = y[:nt], y[nt:nt + nd], y[nt + nd:nt + nd + na], y[-2:]
        r_t, v_line = r[:-1], r[-1]
        kpv, kiv, kpt, kit = self.gains_at(R0, Rn)
        if self._tf is None:
            self._tf = t_meas.copy()
        pole = np.exp(-self.filters_at(R0, Rn) * dt)
        self._tf = pole * self._tf + (1.0 - pole) * t_meas
        if self._rf is None:
            self._rf = r_t.copy()
        rpole = np.exp(-self.filters_at(R0, Rn, "reference_filter") * dt)
        rf_old = self._rf
        self._rf = rpole * self._rf + (1.0 - rpole) * r_t
        r_t = self._rf
        e_t = r_t - self._tf
        dv = np.zeros(len(self.zones))
        dv[self._tz] = kpt * e_t + self._It
        if self._ffx.any():  # a held carriage: the speed its moving setpoint asks of the drive
            dv[self._tz] = dv[self._tz] + self._ffx * (self._rf - rf_old) / dt
        if self._mixed:  # settings.trim: the zones' trims onto the drives
            dv = self.trim_matrix(R0, Rn, kpv) @ dv
        e_v = self._ratio * v_line + dv - v_meas
        accel = self._acceleration(v_line, dt)
        u_ff = self.ff(r_t, v_line, accel, R0, Rn) if self.settings.feedforward else self.u0
        u = np.array(u_ff, float)  # the motors' feed-forward; 0 for the carriages' force inputs
        u[:nd] = u[:nd] + kpv * e_v + self._Iv
        if na:  # the active dancers (:mod:`.active`)
            u[self._act_u] = -(self._act_kt * (t_meas[self._act_t] - self._rf[self._act_t]) + self._act_kv * xd_meas)
        u_sat, hit = self._saturate(u)
        push = np.sign(u - u_sat)  # direction of the violated limit (0 if none)
        grow_v = hit[:nd] & (np.sign(kiv * e_v) == push[:nd])
        self._Iv += np.where(grow_v, 0.0, dt * kiv * e_v)
        grow_t = hit[self._tz] & (np.sign(kit * e_t * kpv[self._tz]) == push[self._tz])
        self._It += np.where(grow_t, 0.0, dt * kit * e_t)
        return u_sat

    def as_statespace(self, discrete: bool | None = None,
                      radii: tuple[float, float] | None = None) -> control.StateSpace:
        discrete = self.sample_time is not None if discrete is None else discrete
        if discrete and self.sample_time is None:
            raise ValueError(f"controller {self.name!r} is continuous; give discrete=False")
        R0, Rn = (self.line.unwind.radius, self.line.rewind.radius) if radii is None else radii
        kpv, kiv, kpt, kit = self.gains_at(R0, Rn)
        T = self.sample_time if discrete else None
        nt, nd = len(self._tz), len(self.zones)
        # first-order filters, y = C x + D u with x' (or x[k+1]) = A x + B u, on the load cells
        # (u = t) and on the setpoints (u = r_t); a zone without a filter passes its input through
        Af, Bf, Cf, Df, fz = _filter_bank(self.filters_at(R0, Rn), T)
        Ar, Br, Cr, Dr, rz = _filter_bank(self.filters_at(R0, Rn, "reference_filter"), T)
        nf, nr = len(fz), len(rz)
        na = len(self._active)
        nw = 2 * nt + nd + na + 1  # inputs: t (nt), v (nd), the active dancers' ẋ (na), r_t (nt), r_v
        Z = np.zeros((nd, nt))
        Z[self._tz, np.arange(nt)] = 1.0
        if self._mixed:  # settings.trim: the zones' trims onto the drives
            Z = self.trim_matrix(R0, Rn, kpv) @ Z
        # states x = [xf (nf), xr (nr), I_t (nt), I_v (nd)]
        sel_t = np.zeros((nt, nw))
        sel_t[:, :nt] = np.eye(nt)
        sel_r = np.zeros((nt, nw))
        sel_r[:, nt + nd + na : 2 * nt + nd + na] = np.eye(nt)
        # e_t = r_f - t_f = Et_w w + Et_x x
        Et_w = Dr @ sel_r - Df @ sel_t
        Et_x = np.hstack([-Cf, Cr, np.zeros((nt, nt + nd))])
        # dv = kp_t e_t + I_t ;  e_v = ratio r_v + Z dv - v
        It_x = np.hstack([np.zeros((nt, nf + nr)), np.eye(nt), np.zeros((nt, nd))])
        Ev_w = Z @ np.diag(kpt) @ Et_w
        Ev_w[:, nt : nt + nd] -= np.eye(nd)
        Ev_w[:, -1] += self._ratio
        Ev_x = Z @ (np.diag(kpt) @ Et_x + It_x)
        if self._ffx.any():  # dv += ffx * rate of the prefiltered setpoint (held carriages; a prefilter is required)
            sel = np.zeros((nt, nr))
            sel[rz, np.arange(nr)] = 1.0
            if T:  # (rf[k] - rf[k-1]) / T = ((Cr - sel) xr + Dr r) / T
                Rd_x, Rd_w = (Cr - sel) / T, (Dr @ sel_r) / T
            else:  # the filter's own rate, sel (Ar xr + Br r)
                Rd_x, Rd_w = sel @ Ar, sel @ Br @ sel_r
            F = Z @ np.diag(self._ffx)
            Ev_x = Ev_x + F @ np.hstack([np.zeros((nt, nf)), Rd_x, np.zeros((nt, nt + nd))])
            Ev_w = Ev_w + F @ Rd_w
        Iv_x = np.hstack([np.zeros((nd, nf + nr + nt)), np.eye(nd)])
        # u = kp_v e_v + I_v
        C = np.diag(kpv) @ Ev_x + Iv_x
        D = np.diag(kpv) @ Ev_w
        if len(self.input_names) > nd:  # the carriages' force inputs: 0, or an active dancer's law
            C, D = self._active_rows(C, D, sel_t, sel_r, Cr, Dr, nf, nw)
        nfr = nf + nr
        A_filt = np.zeros((nfr, nfr + nt + nd))
        A_filt[:nf, :nf], A_filt[nf:nfr, nf:nfr] = Af, Ar
        B_filt = np.vstack([Bf @ sel_t, Br @ sel_r])
        # integrators (rates; discrete: forward Euler of the error computed from the updated
        # filter outputs, as step() does)
        A_int = np.vstack([np.diag(kit) @ Et_x, np.diag(kiv) @ Ev_x])
        B_int = np.vstack([np.diag(kit) @ Et_w, np.diag(kiv) @ Ev_w])
        names = dict(
            states=[f"F_{self.zones[self._tz[k]].zone}" for k in fz]
            + [f"Fr_{self.zones[self._tz[k]].zone}" for k in rz]
            + [f"I_{self.zones[k].zone}_t" for k in self._tz]
            + [f"I_{z.zone}_v" for z in self.zones],
            inputs=list(self.measurement_names[:-2]) + list(self.reference_names),
            outputs=list(self.input_names),
            name=self.name,
        )
        if discrete:
            Ad = np.vstack([A_filt, np.hstack([np.zeros((nt + nd, nfr)), np.eye(nt + nd)]) + T * A_int])
            Bd = np.vstack([B_filt, T * B_int])
            return control.ss(Ad, Bd, C, D, T, **names)
        return control.ss(np.vstack([A_filt, A_int]), np.vstack([B_filt, B_int]), C, D, **names)


    def _active_rows(self, C: np.ndarray, D: np.ndarray, sel_t: np.ndarray, sel_r: np.ndarray, Cr: np.ndarray,
                     Dr: np.ndarray, nf: int, nw: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`as_statespace`'s output rows with the carriages' force inputs appended: an
        active dancer's ``u = -(K_t (t_m - r_f) + c_a ẋ)/η`` (``r_f = Cr x_r + Dr r``, its
        zone's prefiltered setpoint), 0 for a carriage without one."""
        nt, nd, na = len(self._tz), len(self.zones), len(self._active)
        n_in = len(self.input_names)
        Cf, Df = np.zeros((n_in, C.shape[1])), np.zeros((n_in, nw))
        Cf[:nd], Df[:nd] = C, D
        Rx = np.hstack([np.zeros((nt, nf)), Cr, np.zeros((nt, C.shape[1] - nf - Cr.shape[1]))])
        Rw = Dr @ sel_r
        for m in range(na):
            q, i = self._act_t[m], self._act_u[m]
            sel_v = np.zeros(nw)
            sel_v[nt + nd + m] = 1.0
            Cf[i] = self._act_kt[m] * Rx[q]
            Df[i] = -self._act_kt[m] * (sel_t[q] - Rw[q]) - self._act_kv[m] * sel_v
        return Cf, Df


def _filter_bank(cutoffs: np.ndarray, T: float | None):
    """First-order low-pass filters with the given cut-offs (inf: none) as ``(A, B, C, D, idx)``
    over the n inputs: ``y = C x + D u``; discrete ones are the recursion
    ``y[k] = p y[k-1] + (1 - p) u[k]`` with the state ``x[k] = y[k-1]``."""
    n = len(cutoffs)
    idx = [k for k in range(n) if np.isfinite(cutoffs[k])]
    m = len(idx)
    A, B, C, D = np.zeros((m, m)), np.zeros((m, n)), np.zeros((n, m)), np.eye(n)
    for i, k in enumerate(idx):
        if T:
            p = float(np.exp(-cutoffs[k] * T))
            A[i, i], B[i, k], C[k, i], D[k, k] = p, 1.0 - p, p, 1.0 - p
        else:
            A[i, i], B[i, k], C[k, i], D[k, k] = -cutoffs[k], cutoffs[k], 1.0, 0.0
    return A, B, C, D, idx
