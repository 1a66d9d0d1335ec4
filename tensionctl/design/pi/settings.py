"""The cascaded PI's settings (``method: pi``), mapped one-to-one from a design file."""

from __future__ import annotations

import enum
from typing import Annotated, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, Strict


from ..settings_base import Name, Positive, Gain, Flag, Bandwidth, Method, _Settings


class Coupling(str, enum.Enum):
    """How the outer loops are tuned (``coupling``)."""

    AUTO = "auto"
    """Zone at a time; re-tuned sequentially on the whole line when the zone-at-a-time gains
    leave the whole line's loop unstable (and that re-tuning makes it stable)."""
    SEQUENTIAL = "sequential"
    """Zone at a time, then always re-tuned on the whole line with every other loop closed
    (sequential loop closing, :mod:`tensionctl.design.pi.sequential`)."""
    ZONE = "zone"
    """Zone at a time only, on the zone's own block (the paper's decomposition: couplings ignored)."""


class Trim(str, enum.Enum):
    """Where each outer loop's speed trim goes (``trim``; :mod:`tensionctl.design.pi.trim`)."""

    OWN = "own"
    """On the zone's own drive only."""
    PAIR = "pair"
    """As a pair of equal and opposite forces at the zone's two ends: the zone's drive gets the
    trim and the drive at the zone's other end (towards the master) minus the trim times the
    ratio of the two drives' speed-loop forces per m/s (``k_p,v k_τ / R``); a zone whose other
    end is the master passes its trim on to every drive on its far side instead (the draw
    cascade, scaled by the speed ratios).  Zones with a carriage keep their trims."""


class PILoop(BaseModel):
    """Per-zone overrides of a PI design (any omitted key takes the controller's value)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    speed_bandwidth: Optional[Bandwidth] = None
    """Crossover of the zone's inner speed loop, rad/s."""
    tension_bandwidth: Optional[Bandwidth] = None
    """Crossover of the zone's outer tension loop, rad/s."""
    phase_margin: Optional[Annotated[float, Strict(), Field(gt=0, lt=90)]] = None
    """Phase margin of both loops, degrees."""
    kp_speed: Optional[Gain] = None
    """Hand-entered speed-loop proportional gain, input units per m/s (with ki_speed)."""
    ki_speed: Optional[Gain] = None
    """Hand-entered speed-loop integral gain, input units per m (input per (m/s)·s)."""
    kp_tension: Optional[Gain] = None
    """Hand-entered tension-loop proportional gain, (m/s) per N."""
    ki_tension: Optional[Gain] = None
    """Hand-entered tension-loop integral gain, (m/s) per N s."""


class ActiveDancer(BaseModel):
    """The active-dancer loop of a zone whose carriage is actuated (``force_gain``): the force
    input feeds back the zone's load-cell tension error and the carriage speed
    (:mod:`tensionctl.design.pi.active`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    frequency_ratio: Annotated[float, Strict(), Field(gt=1, le=20, allow_inf_nan=False)] = 3.0
    """The carriage's natural frequency with the loop closed over the passive one's (at most:
    lowered by steps of 0.9 where it would drive a web-roller mode of the zone unstable): the
    tension feedback makes the spans' pull on the carriage ``1 + K_F`` times larger, as if its
    mass were that much smaller, so the dancer absorbs entry-speed disturbances up to this
    many times higher a frequency."""
    damping_ratio: Annotated[float, Strict(), Field(gt=0, le=2, allow_inf_nan=False)] = 0.7
    """Damping ratio of that mode, from the carriage-speed feedback (added to the guide's).  The
    speed feedback also resists the slow carriage motion by which a passive dancer absorbs
    low-frequency disturbances; less of it lowers the tension's peak response but costs the
    force loop its phase margin (designs/opp-film-active-dancer.yaml, ratio 3, tensionctl check,
    2026-12-25: 0.4 kept 26.6 deg, 0.7 45.9 deg, 1.0 52.5 deg; the peak per unit entry
    disturbance rose 1.95, 2.44, 3.14 N per N m, against 47 for the passive dancer)."""


class PISettings(_Settings):
    """Cascaded PI: per zone an outer tension PI feeding the speed reference of an inner
    speed PI on the owning roller; a speed PI on the master.  Tuned for a crossover and a
    phase margin on the zone's linear model (and, per ``coupling``, re-tuned on the whole line),
    with steady-state and inertia feed-forward and anti-windup (conditional integration) against
    the torque limits."""

    method: Literal[Method.PI] = Method.PI
    speed_bandwidth: Bandwidth = 40.0
    """Crossover of the inner speed loops (and the master's), rad/s."""
    tension_bandwidth: Optional[Bandwidth] = None
    """Crossover of the outer tension loops, rad/s.  Default per zone: a fifth of the zone's
    lowest web-roller resonance (with its speed loop closed), at most a fifth of the speed
    crossover."""
    phase_margin: Annotated[float, Strict(), Field(gt=0, lt=90)] = 60.0
    """Phase margin of every loop, degrees."""
    loops: dict[Name, PILoop] = {}
    """Per-zone overrides, by zone (driven roller) name."""
    load_cell_filter: Optional[Positive] = 5.0
    """Cut-off of a first-order low-pass filter on each load cell, as a multiple of the zone's
    tension crossover (null: no filter).  It keeps the lightly damped web-roller resonance
    (typically 100-300 rad/s on stiff films) out of the tension loop; the loops are tuned with
    the filter in the plant."""
    reference_filter: Optional[Positive] = 1.0
    """Cut-off of a first-order prefilter on each tension setpoint, as a multiple of the zone's
    tension crossover (null: none).  Setpoint changes then reach the loop, and the steady-state
    feed-forward, at the loop's own pace instead of as a step; margins and disturbance
    rejection are unchanged."""
    schedule_points: Annotated[int, Strict(), Field(ge=1, le=50)] = 5
    """Radii from core to full roll at which the unwind and rewind zones are designed (1: no schedule)."""
    feedforward: Flag = True
    """Steady-state and inertia (acceleration) torque feed-forward."""
    coupling: Coupling = Coupling.AUTO
    """How the zones' couplings enter the outer loops' tuning.  ``sequential``: after the
    zone-at-a-time design, every outer loop not given by hand is re-tuned at its crossover on the
    whole line's exact linear model with every other loop closed (passes over all zones; a
    crossover no PI reaches there is lowered when it was chosen automatically).  ``auto``
    (default): the same, but only when the zone-at-a-time gains fail the guard on the whole line
    (stable under a gain ×2, ×½ or ×e^{±j30°} at each actuator, at the file's radii and both ends
    of the roll), tuned at the file's radii and then at the roll point that fares worst, and kept
    only when it fares better (re-tuning a robust loop at one frequency per loop can cost margin
    elsewhere); then, when the master is the actuator that fails the guard, its speed loop is
    re-tuned (:data:`~tensionctl.design.pi.sequential.MASTER_VARIANTS`).  ``zone``: the
    zone-at-a-time design only (the paper's decomposition, couplings ignored)."""
    trim: Trim = Trim.OWN
    """Where each outer loop's speed trim goes.  ``own`` (default): on the zone's own drive.
    ``pair``: as equal and opposite forces at the zone's two ends (the drive at the zone's other
    end takes the opposite force; next to the master, the draw cascade on the far side), which
    makes long chains of stiff-web zones string-stable where ``own`` is not: the generated 41-span
    film line (21 tension zones) is unstable under ``own`` at every roll point and keeps 16 dB /
    45° under ``pair``, the 81-span one 13 dB / 45° (loop_report: the smallest gain and phase
    margins over the actuators and :func:`~tensionctl.design.interconnect.roll_points`).  Opt-in: it lowers the
    master's phase margin on the generated 5- and 8-span foil lines (43 -> 31°, 45 -> 32°) and
    changes the shipped designs with three or more tension zones (nonwoven-large-strain,
    process-line-6span: more gain margin, less phase margin).  The simulator's compiled step runs
    it (:func:`tensionctl._kernels._trim_into`); the code export and the batched runs do not have
    it yet and refuse it.  :mod:`tensionctl.design.pi.trim`."""
    coupling_passes: Annotated[int, Strict(), Field(ge=1, le=10)] = 2
    """Passes of the sequential stage over all outer loops."""
    active_dancer: Optional[ActiveDancer] = ActiveDancer()
    """The active-dancer loop on every actuated carriage (``force_gain`` in the line file) of a
    zone under tension control (its load cell measures the error the loop feeds back); null: the
    carriage's force input stays 0 (a passive dancer).  A zone that holds its carriage at a
    position has no load cell: its carriage stays passive."""
    gain_scale: dict[Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_-]+\.(kp|ki)_(speed|tension)$")],
                     Annotated[float, Strict(), Field(gt=0, le=1e6, allow_inf_nan=False)]] = {}
    """Multipliers on the tuned gains of a zone at every schedule radius, ``<zone>.kp_speed``,
    ``.ki_speed``, ``.kp_tension``, ``.ki_tension`` (absent: 1): what ``tensionctl tune`` finds,
    written back into the design file so that the tuned design is reproduced without tuning."""
