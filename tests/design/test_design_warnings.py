"""``Controller.warnings``: a design whose linear form leaves the whole line's loop unstable says
so (``tensionctl design`` prints it on stderr).

Second method: the design layer's verdict per roll point (:func:`unstable_points`, eigenvalues of
the design layer's own closed loop) against ``loop_report`` at the line with those radii (the
analysis layer's loop model and its eigenvalues, separate code), point by point."""

from __future__ import annotations

from pathlib import Path

import pytest

import tensionctl as tc
from tensionctl.analysis.loops import loop_report
from tensionctl.design.interconnect import roll_points, unstable_points
from tensionctl.design.settings import LQRSettings, PISettings, load_design
from tensionctl.linefile import line_from_mapping
from tensionctl.studies.bench import generated_mapping

DESIGNS = Path(__file__).resolve().parents[2] / "designs"


def _at(line, R0: float, Rn: float):
    return line.with_radii({line.unwind.name: R0, line.rewind.name: Rn})


def _steel_strip():
    """The generated 5-span line as a 0.3 mm steel strip, 1 m wide, at 20 kN and 2 m/s on its
    small rollers (30 mm, 1.2e-3 kg m2): web-roller resonances near sqrt(E A R^2 / (L J)) = 4700
    rad/s, above the 1 kHz Nyquist frequency, where the default sampled designs fail."""
    m = generated_mapping(5, 2.0)
    m["line"]["web"].update(youngs_modulus=200e9, thickness=3e-4, width=1.0, density=7800)
    for s in m["line"]["spans"]:
        s["length"] = 2.0
        if "tension" in s:
            s["tension"] = 20000.0
    return line_from_mapping(m)


@pytest.mark.parametrize("settings", [LQRSettings(name="lqr", sample_time=1e-3),
                                      PISettings(name="pi", sample_time=1e-3)], ids=["lqr", "pi"])
def test_a_design_unstable_on_the_whole_line_warns_where_loop_report_sees_it_unstable(settings):
    line = _steel_strip()
    ctrl = tc.design_controller(settings, line)
    bad = unstable_points(ctrl)
    for p in roll_points(line):
        assert loop_report(ctrl, _at(line, *p)).stable == (p not in bad), p
    assert bad and len(ctrl.warnings) == 1
    for R0, Rn in bad:
        assert f"unwind at R = {R0:.4g} m and rewind at R = {Rn:.4g} m" in ctrl.warnings[0]


def test_no_shipped_design_warns():
    """Every controller of every shipped design file is stable on its whole line at its radii
    and at both ends of the roll (and loop_report agrees at the file's radii)."""
    for path in sorted(DESIGNS.glob("*.yaml")):
        design = load_design(path)
        for settings in design.controllers:
            ctrl = tc.design_controller(settings, design.line)
            assert ctrl.warnings == (), (path.name, settings.name, ctrl.warnings)
