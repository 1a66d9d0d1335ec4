"""Sequential loop closing: the PI's outer loops re-tuned on the whole line, every other loop closed.

The paper's decomposition tunes each zone on its own block (neighbouring zones held), which is
exact only when the couplings ``A_ij`` between zones are weak at the crossovers.  On lines
where they are not (many short process zones, a dancer in a process zone downstream of the
master, a spring-loaded dancer beside a stiff zone) the zone-at-a-time gains can leave the whole
line's loop unstable although every zone is stable on its own block: the benchmark's generated
9- and 13-span film lines, and two of four generated dancer lines, were (spectral radius 1.0001
to 1.0007 at 1 kHz).

This stage is the classical remedy for decentralised control, sequential loop closing with
iteration (Mayne 1973, "The design of linear multivariable systems"; Hovd & Skogestad 1994,
"Sequential design of decentralized controllers"; Skogestad & Postlethwaite, *Multivariable
Feedback Control*, 2nd ed., §10.6): starting from the zone-at-a-time gains, each outer loop in
turn is re-tuned at its own crossover, with the same one-frequency exact PI
(:func:`~tensionctl.design.pi.controller.pi_at_crossover`), on the plant it really sees: the
whole line's exact linear model with every other loop closed (inner speed loops included) and
its own load-cell filter, at each of its schedule radii (the other roll at its current radius).
Passes repeat over all zones (Gauss-Seidel), so each loop is re-tuned with its neighbours'
re-tuned gains.  A crossover no PI reaches on the line (the plant's phase there would need a PI
zero in the right half-plane) is lowered by factors 0.8 when it was chosen automatically, and
refused naming the setting when the user gave it.  When the whole loop at the line's radii is
still unstable, or below 6 dB and 30° at an actuator (:func:`fragility`), after the passes, every
automatically chosen outer crossover is lowered by 0.8 and the passes run again (at most
:data:`ROUNDS` times); the round that fares best (:attr:`Fragility.score`) is kept.

``coupling: auto`` (the default) runs this stage only when the zone-at-a-time gains do not keep
the whole line stable at its radii and at both ends of the roll (:func:`roll_points`) under a gain ×2, ×½ or ×e^{±j30°} at some actuator
(:func:`fragility`: 6 dB and 30° loop-at-a-time), and keeps its result only when it fares better
(:attr:`Fragility.score`: the worst actuator's rung on the guard ladder, then all at once);
otherwise the zone-at-a-time gains stay, and ``tensionctl check`` judges them.  ``sequential``
always runs it and keeps its result.  Scheduled roll zones are re-tuned at each schedule radius
with the other roll at its current radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ... import signals as sig
from ...line import Line
from ...linear.build import ModelCache
from ..base import DesignError, blame, numerics
from ..interconnect import WANTED, Fragility, LinePlant, close, ladder, radius_override, roll_points
from .settings import PISettings

ROUNDS = 4
"""Rounds of lowering every automatic outer crossover by 0.8 when the passes leave the line
unstable or fragile."""

_LOWER = 0.8
_TRIES = 30


class LinePlants:
    """The whole line's :class:`~tensionctl.design.interconnect.LinePlant` by roll radii, each
    built once per design (its linear model from the design's :class:`ModelCache`; radii equal
    to the line's own share the model the zone-at-a-time design used)."""

    def __init__(self, models: ModelCache, line: Line, material, dt: float | None) -> None:
        self.models, self.line, self.material, self.dt = models, line, material, dt
        self._plants: dict[tuple, LinePlant] = {}

    def at(self, R0: float, Rn: float) -> LinePlant:
        """The plant with the unwind at ``R0`` and the rewind at ``Rn`` (m)."""
        radius = radius_override(self.line, R0, Rn)
        key = tuple(sorted(radius.items()))
        if key not in self._plants:
            model = self.models.get(radius or None)
            self._plants[key] = LinePlant.of(self.line, self.material, self.dt, model=model)
        return self._plants[key]


@dataclass
class OuterLoop:
    """One outer loop (a tension or dancer-position loop) at one schedule radius, as the stage tunes it.

    Attributes
    ----------
    zone : int
        Index of the zone in the controller's zone order (the line's driven order).
    point : int
        Index of the schedule radius.
    crossover : float
        Target crossover, rad/s (lowered in place when no PI reaches it).
    auto : bool
        The crossover was chosen by the design (it may be lowered); False: the user's ``tension_bandwidth``.
    field : str
        The setting a refusal names.
    """

    zone: int
    point: int
    crossover: float
    auto: bool
    field: str


@dataclass(frozen=True)
class LineTuning:
    """What the stage did to one outer loop (:attr:`PIController.line_tuning`).

    Attributes
    ----------
    zone : str
    radius : float or None
        Schedule radius, m (None: an unscheduled zone).
    crossover : float
        Crossover the loop was tuned at on the whole line, rad/s.
    zone_crossover : float
        Crossover the zone-at-a-time design chose, rad/s.
    response : complex
        The plant the loop sees at ``crossover`` on the whole line (every other loop closed, its
        load-cell filter included), from its speed-reference correction (m/s) to its measurement.
    """

    zone: str
    radius: float | None
    crossover: float
    zone_crossover: float
    response: complex


def close_sequentially(settings: PISettings, line: Line, material, plants: LinePlants, zones: list,
                       loops: list[OuterLoop], passes: int,
                       at: tuple[float, float] | None = None) -> tuple[list, tuple[LineTuning, ...], bool]:
    """Re-tune the outer loops ``loops`` of ``zones`` (unscaled :class:`ZoneLoops`, the
    zone-at-a-time design) on the whole line; returns the new zones (the round that fared best
    under the guard, :func:`fragility`), a record per loop and whether that round's whole loop is
    stable at every :func:`roll_points` point.

    ``at``: the roll radii ``(R_unwind, R_rewind)``, m, at which the unscheduled loops are tuned
    (and the other roll stands while a scheduled roll zone is tuned at its schedule radii);
    default the line's own.  ``loops``' crossovers are lowered in place."""
    from .controller import PIController, PIGains, pi_at_crossover

    Ts = settings.sample_time
    pm_of = {k: _phase_margin(settings, zones[k].zone) for k in {lp.zone for lp in loops}}
    first = {(lp.zone, lp.point): lp.crossover for lp in loops}
    R_line = (line.unwind.radius, line.rewind.radius) if at is None else (float(at[0]), float(at[1]))
    roll_index = {line.unwind.name: 0, line.rewind.name: 1}

    def with_loop(zs: list, lp: OuterLoop, gains, w: float) -> list:
        z = zs[lp.zone]
        tension = list(z.tension)
        tension[lp.point] = gains
        new = replace(z, tension=tuple(tension))
        if z.tension_filter is not None:
            filt = list(z.tension_filter)
            filt[lp.point] = settings.load_cell_filter * w
            new = replace(new, tension_filter=tuple(filt))
        if z.reference_filter is not None:
            pre = list(z.reference_filter)
            pre[lp.point] = settings.reference_filter * w
            new = replace(new, reference_filter=tuple(pre))
        out = list(zs)
        out[lp.zone] = new
        return out

    records: dict[tuple[int, int], LineTuning] = {}
    best = None
    for _round in range(ROUNDS + 1):
        for _pass in range(passes):
            for lp in loops:
                z = zones[lp.zone]
                R = float(z.radii[lp.point]) if z.roll is not None else None
                radii = R_line if z.roll is None else tuple(R if i == roll_index[z.roll] else R_line[i] for i in (0, 1))
                what = f"zone {z.zone!r} {'tension' if z.load_cell else 'dancer-position'} loop on the whole line" + (
                    f" at R = {R:.4g} m" if R is not None else "")
                with numerics(what), blame(lp.field):
                    for _ in range(_TRIES):
                        trial = with_loop(zones, lp, PIGains(1.0, 0.0), lp.crossover)
                        K = PIController(settings, line, material, tuple(trial)).as_statespace(radii=radii)
                        P = close(plants.at(*radii), K).broken_at(z.measured, lp.crossover)
                        try:
                            g = pi_at_crossover(P, lp.crossover, pm_of[lp.zone], Ts, what)
                            break
                        except DesignError:
                            if not lp.auto:
                                raise
                            lp.crossover *= _LOWER
                    else:
                        raise DesignError(f"{what}: no PI reaches a crossover down to {lp.crossover:.3g} rad/s; "
                                          "give tension_bandwidth or coupling: zone")
                zones = with_loop(zones, lp, g, lp.crossover)
                records[(lp.zone, lp.point)] = LineTuning(z.zone, R, lp.crossover, first[(lp.zone, lp.point)], P)
        with numerics("the whole line's loop"):
            now = fragility(settings, line, material, zones, plants)
        if best is None or now.score > best[0].score:
            best = (now, zones, tuple(records[k] for k in sorted(records)))
        if now.robust or not any(lp.auto for lp in loops):
            break
        for lp in loops:
            if lp.auto:
                lp.crossover *= _LOWER
    return best[1], best[2], best[0].stable


MASTER_VARIANTS = ((1.0, 10.0), (1.0, 15.0), (1.5, 0.0), (1.5, 10.0), (2.0, 0.0))
"""The master's speed loop tried in turn when it fails the guard on the whole line: (factor on
the speed crossover, degrees added to the phase margin, at most :data:`MASTER_PM_MAX`)."""

MASTER_PM_MAX = 80.0


def retune_master(settings: PISettings, line: Line, models: ModelCache, plants: LinePlants, zones: list,
                  designs: list, now: Fragility) -> tuple[list, list, Fragility]:
    """Re-tune the master's speed loop when it is the actuator that fails the guard on the whole line.

    The master is speed-controlled only, and every tension loop of the line holds its web to it:
    below the tension crossovers the neighbouring drives follow the master, so its loop sees the
    inertia of the line they move with it and crosses unity a second time, at a few rad/s, where
    its speed PI's integral action leaves little phase (14.8-22° on generated 8- and 15-span film
    lines at 5 m/s).  A PI zero further below the crossover (a larger phase margin) or a faster
    speed loop restores that phase.  Tried in turn (:data:`MASTER_VARIANTS`) only when the
    master's rung is below :data:`~tensionctl.design.interconnect.WANTED` and its speed loop is
    the design's own (no ``loops.<master>`` override, no hand gains); the first variant that
    passes the guard is kept, else the best that fares better than the gains as they were
    (:attr:`Fragility.score`), else those.  Returns the zones, the loop designs (the master's
    speed design replaced by the one kept) and their :class:`Fragility`."""
    from .controller import LoopDesign, _ss, _ZoneModel, speed_loop

    zone = next((z for z in line.zones if line.zone_output(z) is None), None)
    if zone is None or settings.loops.get(zone.name) is not None:
        return zones, designs, now
    label = sig.motor_input(line.rollers[zone.roller].name)
    if not now.stable or now.levels.get(label, WANTED) >= WANTED:  # an unstable loop is not the master's to fix
        return zones, designs, now
    k = next(i for i, z in enumerate(zones) if z.zone == zone.name)
    z = zones[k]
    Ts = settings.sample_time
    best = (now, zones, designs)
    for factor, more in MASTER_VARIANTS:
        wv, pm = factor * settings.speed_bandwidth, min(MASTER_PM_MAX, settings.phase_margin + more)
        if Ts and wv >= 0.5 * math.pi / Ts:
            continue
        gains, loops = [], []
        try:
            for R in z.radii:
                zm = _ZoneModel(models, zone, {z.roll: float(R)} if z.roll else None)
                with numerics(f"zone {zone.name!r} speed loop"):
                    A, B, C, g = speed_loop(zm, wv, pm, Ts, f"zone {zone.name!r} speed loop")
                gains.append(g)
                loops.append(LoopDesign(zone.name, "speed", float(R) if z.roll else None, _ss(A, B, C, Ts), g, wv, pm))
        except DesignError:
            continue
        trial = list(zones)
        trial[k] = replace(z, speed=tuple(gains))
        with numerics("the whole line's loop"):
            fr = fragility(settings, line, plants.material, trial, plants)
        if fr.score > best[0].score:
            kept = [d for d in designs if not (d.zone == zone.name and d.loop == "speed")]
            at = next(i for i, d in enumerate(designs) if d.zone == zone.name and d.loop == "speed")
            best = (fr, trial, kept[:at] + loops + kept[at:])
        if fr.robust:
            break
    return best[1], best[2], best[0]


def fragility(settings: PISettings, line: Line, material, zones: list, plants: LinePlants) -> Fragility:
    """:class:`~tensionctl.design.interconnect.Fragility` of the PI of ``zones`` (unscaled) on the
    whole line's exact linear loop, the worst over :func:`roll_points` (the gains scheduled there;
    an actuator's rung is its lowest, the loop stable only when stable at every point)."""
    return weakest_point(settings, line, material, zones, plants)[0]


def weakest_point(settings: PISettings, line: Line, material, zones: list,
                  plants: LinePlants) -> tuple[Fragility, tuple[float, float]]:
    """:func:`fragility` and the :func:`roll_points` point that fares worst there (the first
    where the loop is unstable, else the lowest :attr:`Fragility.score`)."""
    from .controller import PIController

    ctrl = PIController(settings, line, material, tuple(zones))
    worst: Fragility | None = None
    weakest: tuple[Fragility, tuple[float, float]] | None = None
    for R0, Rn in roll_points(line):
        fr = ladder(plants.at(R0, Rn), ctrl.as_statespace(radii=(R0, Rn)))
        if not fr.stable:
            return fr, (R0, Rn)
        if weakest is None or fr.score < weakest[0].score:
            weakest = (fr, (R0, Rn))
        if worst is None:
            worst = fr
        else:
            worst = Fragility(True, {k: min(v, fr.levels[k]) for k, v in worst.levels.items()},
                              min(worst.together, fr.together))
    return worst, weakest[1]


def _phase_margin(settings: PISettings, zone: str) -> float:
    spec = settings.loops.get(zone)
    return spec.phase_margin if spec and spec.phase_margin else settings.phase_margin

