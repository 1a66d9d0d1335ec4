"""Where each outer loop's speed trim goes (``PISettings.trim``): on its own drive, or as a force pair.

The cascaded PI's outer loop of a zone corrects the speed reference of the zone's drive by a trim
``dv`` (m/s).  On a stiff web the inner speed loops are soft against the web: a drive's speed PI
(40 rad/s on a 1.3 kg equivalent mass) gives about 180 N per m/s of speed error at 8 rad/s, where
one 0.8 m span of 20 µm × 0.3 m film is a 15 000 N/m spring.  Below the web-roller resonances the
rollers then move together as one body, and a trim on one drive is a force on that body: it
changes the tension of every span on both sides of the drive (the neighbouring zone's as much as
the zone's own), so that on a long chain of zones each loop drives its neighbour's measurement and
the zone-at-a-time loops go unstable together, in the chain's lowest standing wave (string
instability: the default PI of the generated 41-span film line at every roll point, growth
3.5 /s: spectral radius 1.0035 at 1 kHz).  Passing the
trim on to every drive on the zone's far side from the master (the classical draw cascade, which
keeps the other zones' draws where the drives are stiff speed sources) makes that worse there: a
39 rad/s mode already at 9 spans (every drive beyond the zone is pushed, so the body still is).

``pair`` applies the trim as a pair of equal and opposite forces at the zone's two ends instead:
the zone's drive gets ``dv`` and the drive at the zone's other end (towards the master) gets
``-dv g_i / g_p``, where ``g = k_p,v k_τ / R`` is each drive's speed-loop force per m/s of speed
error (its proportional gain, roller-side torque per unit input and radius, at the roll radii of
the moment).  A force pair inside the zone does not move the body: at the tension crossover it
changes the zone's tensions only.  A zone whose other end is the master (which holds the line
speed and takes no trim) passes its trim on instead to every drive on its far side, scaled by
the speed ratios (``ratio_j / ratio_i``: the draw cascade, which moves the whole far side as a
body against the master).  A zone with a carriage (a dancer: the web there is soft) and the
master keep their trims on their own drives.

The whole line's linear loop (the design's guard and ``loop_report``) sees the same law through
:meth:`~tensionctl.design.pi.controller.PIController.as_statespace`: the drives' trims are
``T dv`` with :func:`trim_matrix`'s ``T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...line import Line
from .settings import Trim

__all__ = ["TrimLayout", "trim_layout", "trim_matrix"]


@dataclass(frozen=True, eq=False)
class TrimLayout:
    """Which drives a trim reaches, independent of the gains and radii.

    Attributes
    ----------
    partner : ndarray of int, shape (nd,)
        Per drive (the line's driven order), the drive at the far end of its zone that takes the
        opposite force of a ``pair`` trim; -1 for none.
    cascade : ndarray, shape (nd, nd)
        The fixed part of the trim map: the identity, plus ``ratio_j / ratio_i`` at ``[j, i]`` for
        every drive ``j`` on the far side of a zone ``i`` whose other end is the master.
    torque_gain : ndarray, shape (nd,)
        Each drive's roller-side torque per unit input, N m.
    """

    partner: np.ndarray
    cascade: np.ndarray
    torque_gain: np.ndarray

    @property
    def identity(self) -> bool:
        """True when every trim stays on its own drive (``trim: own``, or no zone it applies to)."""
        return bool((self.partner < 0).all()) and bool(np.array_equal(self.cascade, np.eye(len(self.partner))))


def trim_layout(line: Line, trim: Trim, ratio: np.ndarray) -> TrimLayout:
    """The :class:`TrimLayout` of ``trim`` on ``line`` (``ratio``: each driven roller's steady
    speed over the line speed, shape (nd,))."""
    driven = list(line.driven)
    nd = len(driven)
    partner = np.full(nd, -1, dtype=np.int64)
    cascade = np.eye(nd)
    tg = np.array([float(line.rollers[i].torque_gain) for i in driven])
    if trim is Trim.OWN:
        return TrimLayout(partner, cascade, tg)
    zone_of = {z.roller: z for z in line.zones}
    master = next((k for k, i in enumerate(driven) if line.zone_output(zone_of[i]) is None), None)
    if master is None:
        return TrimLayout(partner, cascade, tg)
    for k, i in enumerate(driven):
        z = zone_of[i]
        if k == master or z.setpoint_span is None or z.carriage is not None or not z.spans:
            continue
        down = k > master
        p = k - 1 if down else k + 1
        # the zone's other end: the upstream roller of its first span (downstream of the master),
        # the downstream roller of its last span (upstream of it)
        end = z.spans[0] if down else z.spans[-1] + 1
        if driven[p] != end:
            continue
        if p == master:
            for j in (range(k + 1, nd) if down else range(0, k)):
                cascade[j, k] = ratio[j] / ratio[k]
        else:
            partner[k] = p
    return TrimLayout(partner, cascade, tg)


def trim_matrix(layout: TrimLayout, kpv: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """The map ``T`` (nd, nd) from the zones' trims to the drives' speed-reference corrections
    (both m/s, the line's driven order), at speed-loop proportional gains ``kpv`` (input per m/s,
    shape (nd,)) and drive radii ``radius`` (m, shape (nd,))."""
    T = layout.cascade.copy()
    k = np.flatnonzero(layout.partner >= 0)
    if k.size:
        g = np.asarray(kpv, float) * layout.torque_gain / np.asarray(radius, float)
        p = layout.partner[k]
        T[p, k] -= g[k] / g[p]
    return T
