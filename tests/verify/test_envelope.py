"""The operating envelope: radii over a roll (conserved wound area), speeds, parameter corners
and Latin-hypercube samples; ``check`` holds every requirement at every point."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tensionctl import LineFileError
from tensionctl.analysis.loops import loop_report
from tensionctl.design.gains import design_controller
from tensionctl.design.settings import load_design
from tensionctl.linefile import read_yaml
from tensionctl.studies.check import check_file
from tensionctl.verify.envelope import envelope_from, envelope_points, roll_radii

ROOT = Path(__file__).resolve().parents[2]
WINDER = ROOT / "designs" / "winder-3motor.yaml"


def _write(tmp_path, envelope=None, requirements=None, controllers=None):
    data = read_yaml(WINDER)
    data["controllers"] = controllers or [{"name": "pi", "method": "pi"}]
    data["requirements"] = dict(requirements or {}, laws=["neo-hookean"], transports=["mass-balance"])
    data.pop("envelope", None)
    if envelope is not None:
        data["envelope"] = envelope
    path = tmp_path / "d.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _wound(line, Ru, Rr):
    u, r = line.rollers[0], line.rollers[-1]
    return Ru**2 - u.core_radius**2 + Rr**2 - r.core_radius**2


def test_roll_radii_conserve_wound_area_from_full_to_empty():
    line = load_design(WINDER).line
    u, r = line.rollers[0], line.rollers[-1]
    pts = roll_radii(line, 7)
    area = _wound(line, u.radius, r.radius)
    assert len(pts) == 7
    for Ru, Rr in pts:
        assert _wound(line, Ru, Rr) == pytest.approx(area, rel=1e-12)
        assert u.core_radius <= Ru <= u.full_radius and r.core_radius <= Rr <= r.full_radius
    assert pts[0][0] == pytest.approx(u.full_radius)
    # the winder's rewind is full (its full_radius, given) before the unwind reaches its core
    assert pts[-1][1] == pytest.approx(r.full_radius) and pts[-1][0] > u.core_radius
    # with the default full radius (all the web of both rolls) the unwind empties to its core
    free = line.replace(rollers=line.rollers[:-1] + (type(r)(r.name, r.kind, r.radius, r.inertia, r.friction,
                                                             r.torque_gain, r.core_radius),))
    free_pts = roll_radii(free, 7)
    assert free_pts[-1][0] == pytest.approx(u.core_radius) and free_pts[-1][1] <= free.rollers[-1].full_radius
    assert all(a[0] > b[0] and a[1] < b[1] for a, b in zip(pts, pts[1:]))  # unwind empties, rewind fills
    assert roll_radii(line, 1) == [(u.radius, r.radius)]


def test_a_line_part_way_through_a_roll_keeps_its_web():
    """Rewind already wound: the fullest unwind holds all the web there is, not its full radius."""
    line = load_design(WINDER).line
    u, r = line.rollers[0], line.rollers[-1]
    mid = roll_radii(line, 3)[1]
    part = line.with_radii({u.name: mid[0], r.name: mid[1]})
    pts = roll_radii(part, 4)
    area = _wound(part, *mid)
    assert all(_wound(part, *p) == pytest.approx(area, rel=1e-12) for p in pts)
    # the fullest unwind: all of the web, or its full radius if that holds less (the winder's does)
    assert pts[0][0] == pytest.approx(min(u.full_radius, math.sqrt(u.core_radius**2 + area)))
    assert pts[0][1] < mid[1] and pts[-1][1] > mid[1]


def test_points_are_the_product_with_the_line_as_written_first():
    line = load_design(WINDER).line
    env = envelope_from({"radii": 3, "speeds": [0.5, 1.0], "uncertainty": {"youngs_modulus": 0.2, "friction": 0.5}})
    pts = envelope_points(line, env)
    assert pts[0].line is line and pts[0].factors == {} and pts[0].speed == 1.0
    # radii: 3 over the roll, the first of which is the file's (a full unwind): counted once;
    # speeds 2; parameters: nominal + 4 corners
    assert roll_radii(line, 3)[0] == pytest.approx((line.rollers[0].radius, line.rollers[-1].radius), rel=1e-12)
    assert len(pts) == 3 * 2 * 5
    corners = {tuple(sorted(p.factors.items())) for p in pts if p.factors}
    assert corners == {(("friction", f), ("youngs_modulus", e)) for f in (0.5, 1.5) for e in (0.8, 1.2)}
    p = next(p for p in pts if p.factors == {"youngs_modulus": 1.2, "friction": 0.5} and p.speed == 0.5)
    assert p.line.web.youngs_modulus == pytest.approx(1.2 * line.web.youngs_modulus)
    assert [x.friction for x in p.line.rollers] == pytest.approx([0.5 * x.friction for x in line.rollers])
    assert p.line.speed == pytest.approx(0.5 * line.speed)
    assert "youngs_modulus +20 %" in p.label and "speed x0.5" in p.label


def test_latin_hypercube_is_seeded_and_stratified():
    line = load_design(WINDER).line
    env = envelope_from({"radii": 1, "uncertainty": {"inertia": 0.3, "span_length": 0.1}, "samples": 10, "seed": 3})
    pts = envelope_points(line, env)
    assert len(pts) == 10
    again = envelope_points(line, env)
    assert [p.factors for p in pts] == [p.factors for p in again]
    other = envelope_points(line, env.model_copy(update={"seed": 4}))
    assert [p.factors for p in pts] != [p.factors for p in other]
    for key, spread in (("inertia", 0.3), ("span_length", 0.1)):
        u = (np.array([p.factors[key] for p in pts]) - 1.0) / spread  # in [-1, 1]
        strata = np.floor((u + 1.0) / 2.0 * 10).astype(int)
        assert sorted(strata) == list(range(10))  # one sample in each tenth


def test_a_design_that_passes_only_at_the_current_radii_fails(tmp_path):
    """An unscheduled PI on the winder (its gains those of the file's radii) keeps ~61 deg there
    and ~43 deg with the unwind near its core: a 50 deg requirement passes on the one point and
    fails on the envelope, at the empty roll.  The scheduled PI keeps 61-63 deg throughout."""
    req = {"phase_margin_deg": 50.0}
    fixed = [{"name": "pi", "method": "pi", "schedule_points": 1}]
    one = check_file(_write(tmp_path, envelope={"radii": 1}, requirements=req, controllers=fixed)).rows
    assert len(one) == 1 and one[0].passed, one[0].failures
    scheduled = check_file(_write(tmp_path, requirements=req)).rows
    assert scheduled[0].passed and scheduled[0].points == 5, scheduled[0].failures
    rows = check_file(_write(tmp_path, requirements=req, controllers=fixed)).rows  # default envelope: 5 radii
    row = rows[0]
    assert not row.passed and row.points == 5  # the file's radii are the full-unwind point
    assert any("phase margin" in f and row.pm_point in f for f in row.failures)
    # the worst point's margin, computed here directly on the line at that point
    worst = next(e for e in row.envelope if e["label"] == row.pm_point)
    design = load_design(_write(tmp_path, requirements=req, controllers=fixed))
    c = design_controller(design.controllers[0], design.line)
    at = design.line.with_radii({"unwind": worst["radius_unwind_m"], "rewind": worst["radius_rewind_m"]})
    assert loop_report(c, at).phase_margin_deg == pytest.approx(row.phase_margin_deg, rel=1e-12)
    assert row.phase_margin_deg == min(e["phase_margin_deg"] for e in row.envelope) < 50.0
    assert worst["radius_unwind_m"] < 0.5 * design.line.rollers[0].radius  # near the empty unwind


@pytest.mark.parametrize("env,where,words", [
    ({"radii": 0}, "envelope.radii", "at least 1"),
    ({"speeds": []}, "envelope.speeds", ""),
    ({"speeds": [1.0, 1.0]}, "envelope.speeds", "listed twice"),
    ({"speeds": [3.0]}, "envelope.speeds[0]", "at most 2"),
    ({"samples": 5}, "envelope.samples", "no uncertainty"),
    ({"uncertainty": {"youngs_modulus": 1.0}}, "envelope.uncertainty.youngs_modulus", "below 1"),
    ({"uncertainty": {"modulus": 0.1}}, "envelope.uncertainty.modulus", ""),
    ({"radii": 50, "speeds": [0.5, 1.0], "uncertainty": {"youngs_modulus": 0.1, "friction": 0.1, "inertia": 0.1,
                                                          "span_length": 0.1, "torque_gain": 0.1}}, "envelope", "more than"),
    ("five", "envelope", "mapping"),
])
def test_bad_envelopes_are_refused_by_field(tmp_path, env, where, words):
    path = _write(tmp_path, envelope=env)
    with pytest.raises(LineFileError) as err:
        check_file(path)
    assert err.value.path == where and words in str(err.value)


def test_step_requirement_is_judged_at_every_point(tmp_path):
    path = _write(tmp_path, envelope={"radii": 2}, requirements={"step": {"overshoot_pct": 1000.0, "duration": 1.5}})
    row = check_file(path).rows[0]
    assert row.points == 2 and math.isfinite(row.overshoot_pct) and row.step_point
    from tensionctl.verify.scenarios import builtin_scenario
    from tensionctl.verify.simulate import simulate
    design = load_design(path)
    c = design_controller(design.controllers[0], design.line)
    overs = []
    for p in envelope_points(design.line, envelope_from({"radii": 2})):
        res = simulate(p.line, c, builtin_scenario("setpoint-step", p.line, duration=1.5))
        overs.append(max(m["overshoot_pct"] for m in res.metrics.values()))
    assert row.overshoot_pct == pytest.approx(max(overs), rel=1e-12)


def test_tension_bandwidth_requirement(tmp_path):
    """A closed-loop tension bandwidth the design meets passes; one above it fails, naming the
    span and the envelope point; the number is the smallest over the points."""
    from tensionctl.analysis.bandwidth import tension_bandwidths
    env = {"radii": 2}
    row = check_file(_write(tmp_path, envelope=env, requirements={"tension_bandwidth": 0.01})).rows[0]
    assert row.passed and 0.01 < row.tension_bandwidth < math.inf
    design = load_design(_write(tmp_path, envelope=env))
    c = design_controller(design.controllers[0], design.line)
    each = [min(tension_bandwidths(c, p.line).values()) for p in envelope_points(design.line, envelope_from(env))]
    assert row.tension_bandwidth == pytest.approx(min(each), rel=1e-12)
    high = 2.0 * row.tension_bandwidth
    bad = check_file(_write(tmp_path, envelope=env, requirements={"tension_bandwidth": high})).rows[0]
    assert not bad.passed
    assert any(f.startswith("tension bandwidth") and bad.bw_span in f for f in bad.failures)
