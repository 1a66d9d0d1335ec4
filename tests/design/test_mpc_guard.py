"""The MPC's margin guard (``guard_margins``, :mod:`tensionctl.design.mpc.guard`) on lines nobody
tuned for: the benchmark's generated film line, the same line as a 20 µm aluminium foil and as a
soft film.  The guard decides on eigenvalues with a complex gain at one actuator
(:func:`tensionctl.design.interconnect.ladder`); these tests judge its result with loop_report's
frequency search, which shares none of that code."""

from __future__ import annotations

import dataclasses
import math

import pytest

import tensionctl as tc
from tensionctl.analysis.loops import loop_report
from tensionctl.design.interconnect import radius_override, roll_points
from tensionctl.design.settings import MPCSettings
from tensionctl.studies.bench import generated_line


def _line(n: int, kind: str):
    line = generated_line(n)
    if kind == "foil":
        return line.replace(web=dataclasses.replace(line.web, youngs_modulus=70e9, density=2700.0))
    if kind == "soft":
        return line.replace(web=dataclasses.replace(line.web, youngs_modulus=5e7, density=200.0))
    return line


CASES = [(4, "film"), (4, "foil"), (8, "soft")]


@pytest.mark.parametrize("n,kind", CASES, ids=[f"{k}-{n}" for n, k in CASES])
def test_the_default_mpc_keeps_6_db_and_30_deg_where_the_bare_weights_do_not(n, kind):
    line = _line(n, kind)
    bare = tc.design_controller(MPCSettings(name="mpc", guard_margins=False), line)
    before = loop_report(bare, line)
    assert not before.stable or before.gain_margin_db < 6.0 or before.phase_margin_deg < 30.0
    mpc = tc.design_controller(MPCSettings(name="mpc"), line)
    after = loop_report(mpc, line)
    assert after.stable
    for a in after.actuators:
        assert a.margins.gain_margin_db >= 6.0 and a.margins.phase_margin_deg >= 29.5, a.input
    # the weight it used is the controller's setting, a power of 4 times the one asked
    w = mpc.settings.input_rate_weight / bare.settings.input_rate_weight
    assert w > 1.0 and abs(round(math.log(w, 4)) - math.log(w, 4)) < 1e-9


def test_a_robust_law_is_left_as_it_is():
    line = _line(4, "film")
    s = MPCSettings(name="mpc", input_rate_weight=10.24)
    mpc = tc.design_controller(s, line)
    assert mpc.settings.input_rate_weight == 10.24
    rep = loop_report(mpc, line)
    assert rep.gain_margin_db >= 6.0 and rep.phase_margin_deg >= 30.0


def test_the_guard_holds_the_margins_over_the_whole_roll():
    """An 8-span soft film (50 MPa): the weight one ×4 rung below the guard's keeps 6 dB and 30°
    at the line's own radii (where the guard used to stop) but 5.5 dB with the unwind at its core
    and the rewind full; the guard judges every roll point, and loop_report finds its law at or
    above 6 dB and 30° at each of them."""
    line = generated_line(8)
    line = line.replace(web=dataclasses.replace(line.web, youngs_modulus=5e7))
    mpc = tc.design_controller(MPCSettings(name="mpc"), line)
    w = mpc.settings.input_rate_weight
    lower = tc.design_controller(MPCSettings(name="mpc", input_rate_weight=w / 4, guard_margins=False), line)

    def holds(ctrl, R0, Rn) -> bool:
        rep = loop_report(ctrl, line.with_radii(radius_override(line, R0, Rn)))
        return rep.stable and all(a.margins.gain_margin_db >= 6.0 and a.margins.phase_margin_deg >= 29.5
                                  for a in rep.actuators)

    points = roll_points(line)
    assert len(points) == 3
    assert holds(lower, *points[0]) and not all(holds(lower, *p) for p in points[1:])
    for p in points:
        assert holds(mpc, *p), p
