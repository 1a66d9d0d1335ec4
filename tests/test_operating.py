"""Operating point and zone decomposition against closed forms and the seed's layout."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from lines import FILM, NONWOVEN, build
from tensionctl import NonlinearPlant, ZoneKind, operating_point


def test_all_driven_line_reproduces_the_seed_subsystems(nonwoven):
    # seed: z0 = [t1, v0], z1 = [v1] (master), zi = [ti, vi], zn = [tn, vn]
    zones = {z.name: z for z in nonwoven.zones}
    assert [z.kind for z in nonwoven.zones] == [
        ZoneKind.UNWIND, ZoneKind.MASTER, ZoneKind.PROCESS, ZoneKind.PROCESS, ZoneKind.REWIND,
    ]
    assert zones["unwind"].spans == (0,)
    assert zones["master"].spans == ()
    assert zones["pull1"].spans == (1,)
    assert zones["pull2"].spans == (2,)
    assert zones["rewind"].spans == (3,)


def test_ownership_depends_on_the_master_position():
    line = build(NONWOVEN, master="pull1")
    zones = {z.name: z for z in line.zones}
    assert zones["master"].spans == (1,) and zones["master"].kind is ZoneKind.PROCESS  # upstream of master: downstream spans
    assert zones["pull1"].is_master and zones["pull1"].spans == ()
    assert zones["pull2"].spans == (2,)
    data = copy.deepcopy(NONWOVEN)
    data["master"] = "rewind"  # every other driven roller is upstream: each owns the span after it
    line = build(data)
    zones = {z.name: z for z in line.zones}
    assert zones["pull2"].spans == (3,) and zones["pull2"].kind is ZoneKind.PROCESS
    assert zones["rewind"].is_master and zones["unwind"].spans == (0,)


def test_default_master_is_the_first_driven_roller_after_the_unwind(film):
    data = copy.deepcopy(FILM)
    del data["master"]
    assert build(data).master == "lead"


def test_kinematic_steady_state(film):
    op = operating_point(film)
    assert set(op.speed.values()) == {1.0}
    assert op.tension["s1"] == 14.0 and op.tension["s3"] == 14.0
    # across idler1: t2 = t1 + b_f v / R²
    assert op.tension["s2"] == pytest.approx(14.0 + 2.0e-4 * 1.0 / 0.025**2, rel=1e-14)
    assert op.torque["unwind"] < 0  # the unwind brakes (seed sign convention)
    assert op.torque["rewind"] > 0
    for s in film.spans:
        assert film.law.tension(op.stretch[s.name]) == pytest.approx(op.tension[s.name], rel=1e-12)
    assert op.flow is None


def test_setpoint_in_the_middle_of_a_zone_propagates_both_ways():
    data = copy.deepcopy(FILM)
    data["rollers"].insert(2, {"name": "idler2", "kind": "idle", "radius": 0.03, "inertia": 1e-3, "friction": 3e-4})
    data["spans"] = [
        {"name": "s1", "length": 0.5},
        {"name": "s2", "length": 0.5, "tension": 20.0},
        {"name": "s2b", "length": 0.5},
        {"name": "s3", "length": 1.0, "tension": 14.0},
    ]
    op = operating_point(build(data))
    assert op.tension["s1"] == pytest.approx(20.0 - 2e-4 / 0.025**2, rel=1e-14)
    assert op.tension["s2b"] == pytest.approx(20.0 + 3e-4 / 0.03**2, rel=1e-14)


@pytest.mark.parametrize("law", ["neo-hookean", "hookean"])
def test_mass_balance_steady_state_conserves_unstretched_flow(law):
    data = copy.deepcopy(NONWOVEN)
    data["wound_tension"] = 10.0
    line = build(data, transport="mass-balance")
    op = operating_point(line, material=law)
    lam_w = line.web.law(law).stretch(10.0)
    v = np.array([op.speed[r.name] for r in line.rollers])
    lam = np.array([op.stretch[s.name] for s in line.spans])
    flow = np.concatenate(([v[0] / lam_w], v[1:] / lam))
    np.testing.assert_allclose(flow, op.flow, rtol=1e-14)
    assert op.speed["master"] == pytest.approx(line.speed, rel=1e-15)
    # large strain: rollers downstream of stretched spans run visibly faster
    assert op.speed["pull2"] / op.speed["unwind"] > 1.3
    p = NonlinearPlant(line, material=law)
    assert np.abs(p.rhs(0.0, p.x0, p.u0)[:-2]).max() < 1e-9  # m/s², 1/s; a 1e-6 torque error gives ~1e-5


def test_mass_balance_and_kinematic_agree_at_small_strain(film):
    a = operating_point(film, transport="kinematic")
    b = operating_point(film, transport="mass-balance")
    for s in film.spans:
        assert b.tension[s.name] == pytest.approx(a.tension[s.name], rel=1e-6)
    for r in film.rollers:
        assert b.speed[r.name] == pytest.approx(a.speed[r.name], rel=5e-4)  # strain ~2e-4


def test_default_rewind_full_radius_holds_the_web_of_both_rolls_and_is_kept_as_they_wind():
    # part-way through a roll: the rewind (0.06 m) holds more web than an empty core plus the
    # unwind's (0.065 m) would allow under the old default; all the web now on both rolls ends
    # on the rewind: pi (R_full^2 - 0.06^2) = pi (0.065^2 - 0.04^2)
    rollers = [dict(r) for r in FILM["rollers"]]
    rollers[-1]["radius"] = 0.06
    line = build(FILM, rollers=rollers)
    full = line.rollers[-1].full_radius
    assert full == pytest.approx(math.sqrt(0.06**2 + 0.065**2 - 0.04**2), rel=1e-15)
    # wind 1 cm of radius off the unwind: the same wound area moves to the rewind, and the
    # default computed from the new radii is the same full radius
    R_u = 0.055
    R_r = math.sqrt(0.06**2 + 0.065**2 - R_u**2)
    rollers[0]["radius"], rollers[-1]["radius"] = R_u, R_r
    assert build(FILM, rollers=rollers).rollers[-1].full_radius == pytest.approx(full, rel=1e-14)


def test_the_default_span_model_is_the_mass_balance():
    # the literature's span model by default; the paper's Eq. 12 by name
    data = {k: v for k, v in FILM.items() if k != "transport"}
    from tensionctl import Transport, line_from_mapping
    assert line_from_mapping({"line": data}).transport is Transport.MASS_BALANCE
    assert build(FILM).transport is Transport.KINEMATIC  # FILM names it
