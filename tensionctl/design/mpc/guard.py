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
"""

from __future__ import annotations

from typing import Callable

from ...line import Line
from ..interconnect import LinePlant, ladder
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
    plant = LinePlant.of(line, material, settings.sample_time)
    best = (ladder(plant, ctrl.as_statespace()), ctrl)
    s = settings
    for _ in range(GUARD_STEPS):
        if best[0].robust:
            break
        s = s.model_copy(update={"input_rate_weight": 4.0 * s.input_rate_weight})
        ctrl = build(s)
        fr = ladder(plant, ctrl.as_statespace())
        if fr.score > best[0].score:
            best = (fr, ctrl)
    return best[1]
