"""The MPC's margin guard (``guard_margins``): the input-change weight raised until the
unconstrained law keeps 6 dB and 30° at every actuator of the whole line.

Between constraints a linear MPC is a linear controller (its unconstrained law with the
disturbance estimator, :meth:`~tensionctl.design.mpc.MPCController.as_statespace`), and a short
horizon without a terminal cost guarantees it no margin: with the defaults (horizon 20 at 10 ms,
input-change weight 0.01) the generated 4-span film line keeps 1.8 dB and 17°, a 20 µm aluminium
foil 0.1 dB and 3°, and an 8-span soft film is unstable.  Raising the input-change weight slows
the law and widens the margins monotonically on those lines, so the guard multiplies it by 4 (at
most :data:`GUARD_STEPS` times) until the loop on the whole line's exact linear model (the design
law, current radii) reaches rung :data:`~tensionctl.design.interconnect.WANTED` of the guard
ladder at every actuator (:func:`~tensionctl.design.interconnect.ladder`: eigenvalues with a gain
×2, ×½, ×e^{±j30°} at one actuator), and keeps the best design it met.  The weight it used is the
controller's ``settings.input_rate_weight`` (so a gain file records it).

It judges the law at every :func:`~tensionctl.design.interconnect.roll_points` point: the line's
own radii and both ends of a roll, each with the whole line's exact linear model there and the
law the controller holds there (``as_statespace(radii=...)``: re-linearised with
``relinearise``), and a design fares as its worst point does, as ``tensionctl check`` and the PI's
coupling stage judge one.  At the line's radii alone the default law of a generated 15-span
aluminium foil kept 6.2 dB there and 4.7 dB with the unwind full and the rewind at its core.
"""

from __future__ import annotations

from typing import Callable

from ...line import Line
from ..base import DesignError
from ..interconnect import Fragility, LinePlant, ladder, roll_points
from .settings import MPCSettings

__all__ = ["GUARD_STEPS", "guarded"]

GUARD_STEPS = 8
"""At most this many ×4 raises of the input-change weight (0.01 becomes at most 655)."""


def guarded(settings: MPCSettings, line: Line, material, build: Callable[[MPCSettings], object]):
    """``build(settings)``, and with ``settings.guard_margins`` the guard's raises of
    ``input_rate_weight`` (module docstring); returns the controller that fares best."""
    ctrl = build(settings)
    if not settings.guard_margins:
        return ctrl
    plants = _plants(line, material, settings.sample_time)
    best = (_fares(plants, ctrl), ctrl)
    s = settings
    for _ in range(GUARD_STEPS):
        if best[0].robust:
            break
        s = s.model_copy(update={"input_rate_weight": 4.0 * s.input_rate_weight})
        ctrl = build(s)
        fr = _fares(plants, ctrl, best[0].score)
        if fr.score > best[0].score:
            best = (fr, ctrl)
    return best[1]


def _weakest_first(plants: list, point: tuple[float, float]) -> None:
    """Move the roll ``point`` to the front of ``plants`` (in place): the next design, a slower
    one, most likely fares worst there too, and is then rejected after one point."""
    k = next(i for i, (p, _) in enumerate(plants) if p == point)
    plants.insert(0, plants.pop(k))


def _plants(line: Line, material, dt: float) -> list[tuple[tuple[float, float], LinePlant]]:
    """The whole line's plant at each roll point ``(R_unwind, R_rewind)`` (m), the line's own
    first, as a list of ``(point, plant)`` that :func:`_fares` reorders."""
    return [((R0, Rn), LinePlant.at_roll_point(line, material, dt, R0, Rn)) for R0, Rn in roll_points(line)]


def _fares(plants: list, ctrl, floor: tuple[int, int] | None = None) -> Fragility:
    """The :class:`Fragility` of ``ctrl``'s law at the roll point where it fares worst (by
    :attr:`~Fragility.score`), the points in the order of ``plants``, which this reorders
    (:func:`_weakest_first`).  ``floor``: the best score met so far; the points after one at
    or below it are skipped (the design cannot beat it), so the result may then be better than
    the true worst, never above ``floor``.  A point where the law cannot be formed (the MPC
    re-linearised there refuses: a torque limit below the steady torque there) is skipped; the
    line's own radii, first, always have one."""
    worst, where = None, None
    for (R0, Rn), plant in list(plants):
        try:
            K = ctrl.as_statespace(radii=(R0, Rn))
        except DesignError:  # no law there (the line cannot be held at that point): nothing to judge
            continue
        fr = ladder(plant, K)
        if worst is None or fr.score < worst.score:
            worst, where = fr, (R0, Rn)
        if floor is not None and worst.score <= floor:
            break
    _weakest_first(plants, where)
    return worst
