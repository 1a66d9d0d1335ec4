"""The PI's sequential loop closing on the whole line (``coupling``), and the design layer's closed
loop it stands on (:mod:`tensionctl.design.interconnect`).

Second methods: the closed loop's poles against the analysis layer's loop model (separate code),
the loop broken at a measurement against python-control's ``interconnect`` of the plant's named
state space and the controller's (a third implementation), and the verdict on lines nobody tuned
for: the benchmark's generated film lines, on which the zone-at-a-time PI leaves the whole loop
unstable, judged by ``loop_report`` (frequency search and eigenvalues of the scaled loop)."""

from __future__ import annotations

import cmath
import math
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import tensionctl as tc
from tensionctl.analysis.loop_model import loop_model
from tensionctl.analysis.loops import closed_loop_poles, loop_report
from tensionctl.design.base import DesignError
from tensionctl.design.interconnect import LinePlant, close
from tensionctl.design.pi import Coupling, PILoop
from tensionctl.design.settings import LQRSettings, PISettings
from tensionctl.linefile import load_line
from tensionctl.studies.bench import generated_line

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_carriage_generated import _dancer_line  # noqa: E402  (the generated dancer lines)

DESIGNS = Path(__file__).resolve().parents[2] / "designs"

UNSTABLE_ZONE_AT_A_TIME = {
    "gen9": lambda: generated_line(9),
    "gen13": lambda: generated_line(13),
    "dancer-held-5": lambda: _dancer_line(5, 0, True),
    "dancer-spring-7": lambda: _dancer_line(7, 1, False),
}
"""Lines on which the zone-at-a-time PI (1 kHz, the defaults) leaves the whole loop unstable."""


def _interconnect_break(line, ctrl, measurement: str, w: float) -> complex:
    """``-(measured / injected)`` at ``w`` with ``measurement`` cut, through python-control:
    the plant's named discrete state space and the controller's, connected by signal name."""
    model = tc.linearize(line, "exact", material=ctrl.material).discretize(ctrl.sample_time)
    P = model.ss
    K = ctrl.as_statespace()
    K = control.ss(K.A, K.B, K.C, K.D, K.dt, inputs=[("cut" if n == measurement else n) for n in K.input_labels],
                   outputs=list(K.output_labels), name="k")
    P = control.ss(P.A, P.B, P.C, P.D, P.dt, inputs=list(P.input_labels), outputs=list(P.output_labels), name="p")
    sys_ = control.interconnect([P, K], inplist=["cut"], outlist=[measurement], check_unused=False)
    return complex(-sys_(cmath.exp(1j * w * ctrl.sample_time)).item())


@pytest.fixture(scope="module")
def film():
    return load_line(DESIGNS / "opp-film-4roll.yaml")


def test_the_closed_loop_has_the_analysis_layers_poles(film):
    for ctrl in (tc.design_controller(PISettings(name="pi", sample_time=1e-3), film),
                 tc.design_controller(LQRSettings(name="lqr", sample_time=1e-3), film)):
        mine = np.linalg.eigvals(close(LinePlant.of(film, ctrl.material, 1e-3), ctrl.as_statespace()).A)
        theirs = closed_loop_poles(loop_model(ctrl, film))
        assert mine.shape == theirs.shape
        d = np.abs(mine[:, None] - theirs[None, :]).min(axis=1)
        assert d.max() <= 1e-9 * max(1.0, np.abs(theirs).max())


@pytest.mark.parametrize("which", ["film", "dancer"])
def test_the_broken_loop_equals_python_controls_interconnect(film, which):
    line = film if which == "film" else _dancer_line(5, 0, True)
    ctrl = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    cl = close(LinePlant.of(line, ctrl.material, 1e-3), ctrl.as_statespace())
    for z in ctrl.zones:
        if z.measured is None:
            continue
        for w in (0.7, 3.0, 20.0):
            mine = cl.broken_at(z.measured, w)
            ref = _interconnect_break(line, ctrl, z.measured, w)
            assert abs(mine - ref) <= 1e-8 * abs(ref), (z.measured, w, mine, ref)


@pytest.mark.parametrize("name", sorted(UNSTABLE_ZONE_AT_A_TIME))
def test_the_default_pi_is_stable_where_the_zone_at_a_time_design_is_not(name):
    """The finding this stage answers: on these lines the zone-at-a-time PI is unstable on the
    whole line (loop_report, which shares no code with the design's closed loop); the default
    (``coupling: auto``) re-tunes it and the whole loop is stable with positive margins at every
    actuator on both laws."""
    line = UNSTABLE_ZONE_AT_A_TIME[name]()
    zone = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    assert not loop_report(zone, line).stable
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    assert pi.line_tuning and pi.line_stable
    for law in ("neo-hookean", "hookean"):
        rep = loop_report(pi, line, law)
        assert rep.stable, law
        for a in rep.actuators:
            assert a.margins.gain_margin_db > 3.0 and a.margins.phase_margin_deg > 15.0, (law, a.input)


FRAGILE_ZONE_AT_A_TIME = {
    "gen7": lambda: generated_line(7),  # 4.1 dB / 9.2 deg at the zone-at-a-time gains
    "dancer-held-9": lambda: _dancer_line(9, 2, True),  # 1.3 dB / 6.9 deg
}


@pytest.mark.parametrize("name", sorted(FRAGILE_ZONE_AT_A_TIME))
def test_a_stable_but_fragile_zone_at_a_time_design_is_retuned(name):
    """Stable, but not under a simultaneous 6 dB change at every actuator: the default re-tunes
    it, and every actuator's loop-at-a-time margins (loop_report, a frequency search) improve to
    at least 6 dB and 25 deg."""
    line = FRAGILE_ZONE_AT_A_TIME[name]()
    zone = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    before = loop_report(zone, line)
    assert before.stable and (before.gain_margin_db < 6.0 or before.phase_margin_deg < 25.0)
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    after = loop_report(pi, line)
    assert pi.line_tuning and after.stable
    assert after.gain_margin_db >= 6.0 and after.phase_margin_deg >= 25.0


def test_a_stable_zone_at_a_time_design_is_left_as_it_is(film):
    auto = tc.design_controller(PISettings(name="pi", sample_time=1e-3), film)
    zone = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), film)
    assert auto.line_stable and not auto.line_tuning and zone.line_stable is None
    assert [z.tension for z in auto.zones] == [z.tension for z in zone.zones]


def test_the_last_loop_tuned_crosses_over_where_it_was_tuned_on_the_whole_line():
    """Sequential closing is exact for the loop tuned last (its neighbours do not move after it):
    its loop, broken at its measurement on the whole line (python-control's interconnect), has
    ``|L| = 1`` and the phase margin asked at the recorded crossover; and every record's ``response``
    times its PI gives that target (the one-frequency PI).  One schedule point, so that every
    loop is tuned at the line's radii, where the interconnect is built."""
    line = generated_line(9)
    settings = PISettings(name="pi", sample_time=1e-3, coupling="sequential", coupling_passes=2, schedule_points=1)
    pi = tc.design_controller(settings, line)
    last = pi.line_tuning[-1]
    z = next(z for z in pi.zones if z.zone == last.zone)
    L = _interconnect_break(line, pi, z.measured, last.crossover)
    assert abs(L) == pytest.approx(1.0, rel=1e-6)
    assert math.degrees(cmath.phase(L)) + 180.0 == pytest.approx(settings.phase_margin, abs=1e-4)
    # an earlier loop is exact only for the gains its neighbours had when it was tuned
    first = pi.line_tuning[0]
    z0 = next(z for z in pi.zones if z.zone == first.zone)
    assert abs(_interconnect_break(line, pi, z0.measured, first.crossover) - L) > 1e-6
    Ts = settings.sample_time
    for rec in pi.line_tuning:
        g = next(x for x in pi.zones if x.zone == rec.zone).tension[0]
        C = g.kp + g.ki * Ts / (cmath.exp(1j * rec.crossover * Ts) - 1.0)
        assert abs(C * rec.response - cmath.exp(1j * (math.radians(settings.phase_margin) - math.pi))) <= 1e-9


def test_hand_gains_and_zone_coupling_are_not_retuned():
    line = generated_line(9)
    base = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    hand = {z.zone: PILoop(kp_tension=z.tension[0].kp, ki_tension=z.tension[0].ki)
            for z in base.zones if z.tension is not None}
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3, loops=hand), line)
    assert not pi.line_tuning
    assert [z.tension[0] for z in pi.zones if z.tension] == [z.tension[0] for z in base.zones if z.tension]


def test_a_given_bandwidth_is_never_lowered():
    """A user's tension_bandwidth is the crossover on the whole line too: the stage re-tunes at
    it (or refuses naming the field), it never lowers it."""
    line = generated_line(9)
    try:
        pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3, tension_bandwidth=4.0,
                                             coupling="sequential"), line)
    except DesignError as err:
        assert err.field == "tension_bandwidth"
        return
    assert pi.line_tuning and {rec.crossover for rec in pi.line_tuning} == {4.0}


def test_coupling_is_a_typed_setting():
    assert PISettings(name="pi").coupling is Coupling.AUTO
    with pytest.raises(ValueError):
        PISettings.model_validate({"name": "pi", "coupling": "both"})


@pytest.mark.parametrize("make", [lambda: generated_line(5), lambda: generated_line(7),
                                  lambda: _dancer_line(9, 2, True)], ids=["gen5", "gen7", "dancer-held-9"])
def test_the_guard_ladder_is_the_rung_of_the_frequency_search_margins(make):
    """Two methods that share nothing: the eigenvalues of the loop with a complex gain at one
    actuator (the ladder, :func:`~tensionctl.design.interconnect.ladder`) and loop_report's frequency search of the loop
    broken there.  Rung r needs 20 log10 2^(r/4) dB and 7.5 r degrees; on these lines the
    downward gain margin never binds, so the rung is the one read off the two margins."""
    from tensionctl.design.interconnect import RUNGS, ladder

    line = make()
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    fr = ladder(LinePlant.of(line, pi.material, 1e-3), pi.as_statespace())
    assert fr.stable
    for a in loop_report(pi, line).actuators:
        gm, pm = a.margins.gain_margin_db, a.margins.phase_margin_deg
        rung = min(RUNGS, math.floor(4 * gm / (20 * math.log10(2.0))), math.floor(pm / 7.5))
        assert fr.levels[a.input] == rung, (a.input, gm, pm)


def _foil(n: int):
    import dataclasses

    line = generated_line(n)
    return line.replace(web=dataclasses.replace(line.web, youngs_modulus=70e9, density=2700.0))


@pytest.mark.parametrize("n", [4, 8])
def test_the_sampled_lqr_guards_its_margins_on_a_stiff_foil(n):
    """A 20 µm aluminium foil (E = 70 GPa) at 1 kHz: Bryson's weights alone leave the roll drives
    below 6 dB and 30 deg (their crossover near 2000 rad/s, ωT ≈ 2); with ``guard_margins`` (the
    default) the raised input weights give at least 6 dB and 25 deg at every actuator of the whole
    line (loop_report), and every block's own loop passes the guard gains."""
    from tensionctl.design.interconnect import fragile_inputs

    line = _foil(n)
    bare = tc.design_controller(LQRSettings(name="lqr", sample_time=1e-3, guard_margins=False), line)
    before = loop_report(bare, line)
    assert before.gain_margin_db < 6.0 and before.phase_margin_deg < 30.0
    lqr = tc.design_controller(LQRSettings(name="lqr", sample_time=1e-3), line)
    after = loop_report(lqr, line)
    assert after.stable and after.gain_margin_db >= 6.0 and after.phase_margin_deg >= 25.0
    for d in lqr.designs:
        assert fragile_inputs(d.A, d.B, d.K, True) == ()
    raised = [d for d, b in zip(lqr.designs, bare.designs) if not np.array_equal(d.R, b.R)]
    assert raised and all(np.all(np.diag(d.R) >= np.diag(b.R)) for d, b in zip(lqr.designs, bare.designs))


def test_a_continuous_lqr_is_not_guarded():
    line = _foil(4)
    a = tc.design_controller(LQRSettings(name="lqr", sample_time=None), line)
    b = tc.design_controller(LQRSettings(name="lqr", sample_time=None, guard_margins=False), line)
    assert all(np.array_equal(x.K, y.K) for x, y in zip(a.designs, b.designs))


def _at_radii(line, R0: float, Rn: float):
    import dataclasses

    return line.replace(rollers=tuple(
        dataclasses.replace(r, radius=R0) if r.name == line.unwind.name
        else dataclasses.replace(r, radius=Rn) if r.name == line.rewind.name else r for r in line.rollers))


def test_the_default_pi_is_judged_over_the_roll():
    """The generated 7-span film line's zone-at-a-time PI is stable at the file's radii but
    unstable at an end of the roll; the default judges the ends of the roll too
    (:func:`roll_points`) and its PI is stable at each (loop_report at those radii)."""
    from tensionctl.design.interconnect import roll_points

    line = generated_line(7)
    zone = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    assert loop_report(zone, line).stable
    assert not all(loop_report(zone, _at_radii(line, *p)).stable for p in roll_points(line))
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    for p in roll_points(line):
        rep = loop_report(pi, _at_radii(line, *p))
        assert rep.stable and rep.gain_margin_db >= 6.0 and rep.phase_margin_deg >= 25.0, p


from hypothesis import HealthCheck, assume, given, settings as hyp_settings  # noqa: E402

from test_properties import random_lines  # noqa: E402


@hyp_settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(random_lines())
def test_on_random_lines_the_default_pi_fares_no_worse_and_the_two_verdicts_agree(line):
    """Over random lines (1-9 spans, strains 1e-5 to 1, any roller mix): the default PI's guard
    score over the roll is never below the zone-at-a-time PI's, it keeps the zone-at-a-time gains
    exactly when those pass the guard, and the ladder's verdict on the nominal loop's stability
    (eigenvalues of the design layer's closed loop) is loop_report's (the analysis layer's)."""
    from tensionctl.design.interconnect import ladder
    from tensionctl.design.pi.sequential import LinePlants, fragility
    from tensionctl.linear.build import ModelCache

    try:
        zone = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
        auto = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    except DesignError:
        assume(False)
    plants = LinePlants(ModelCache(line, zone.material), line, zone.material, 1e-3)
    f_zone = fragility(zone.settings, line, zone.material, list(zone.zones), plants)
    f_auto = fragility(auto.settings, line, auto.material, list(auto.zones), plants)
    assert f_auto.score >= f_zone.score
    if f_zone.robust:
        assert not auto.line_tuning and [z.tension for z in auto.zones] == [z.tension for z in zone.zones]
    for ctrl in (zone, auto):
        nominal = ladder(LinePlant.of(line, ctrl.material, 1e-3), ctrl.as_statespace())
        assert nominal.stable == loop_report(ctrl, line).stable


def _worst_over_roll(ctrl, line):
    """``(stable everywhere, worst gain margin dB, worst phase margin deg)`` of ``ctrl`` over
    :func:`roll_points` (loop_report at the line with those radii)."""
    from tensionctl.design.interconnect import roll_points

    reps = [loop_report(ctrl, _at_radii(line, *p)) for p in roll_points(line)]
    return (all(r.stable for r in reps), min(r.gain_margin_db for r in reps), min(r.phase_margin_deg for r in reps))


def test_the_unscheduled_loops_are_retuned_where_the_roll_makes_the_line_unstable():
    """A 15-span aluminium foil: the zone-at-a-time PI, and the sequential stage tuned at the
    file's radii, are both unstable with the unwind at its core and the rewind full (a slow mode
    of the downstream zones' tensions, 12 rad/s); tuned at that end of the roll, the default is
    stable at every roll point (loop_report; 2.8 dB and 19.7 deg at its weakest actuators, measured
    2026-12-25: stable, not yet robust)."""
    line = _foil(15)
    zone = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="zone"), line)
    assert not _worst_over_roll(zone, line)[0]
    at_file = tc.design_controller(PISettings(name="pi", sample_time=1e-3, coupling="sequential"), line)
    assert not _worst_over_roll(at_file, line)[0]
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    stable, gm, pm = _worst_over_roll(pi, line)
    assert pi.line_stable and stable and gm > 2.0 and pm > 15.0, (gm, pm)


def test_the_master_speed_loop_is_retuned_when_it_fails_the_guard():
    """The generated 8-span film at 5 m/s: with the master's speed loop as specified (60 deg at
    40 rad/s, here fixed by a ``loops`` override, which the stage never touches) its loop on the
    whole line crosses unity again at a few rad/s with under 25 deg; the default re-tunes it
    (:data:`MASTER_VARIANTS`) and keeps at least 6 dB and 30 deg at every actuator over the roll
    (loop_report).  The loop design it records is the one the controller runs."""
    from tensionctl.design.pi.sequential import MASTER_VARIANTS

    line = generated_line(8, 5.0)
    master = line.master
    held = tc.design_controller(PISettings(name="pi", sample_time=1e-3, loops={master: PILoop(phase_margin=60.0)}), line)
    stable, _, pm = _worst_over_roll(held, line)
    assert stable and pm < 25.0
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3), line)
    stable, gm, pm = _worst_over_roll(pi, line)
    assert stable and gm >= 6.0 and pm >= 30.0, (gm, pm)
    [speed] = [d for d in pi.designs if d.zone == master and d.loop == "speed"]
    [z] = [z for z in pi.zones if z.zone == master]
    assert z.speed == (speed.gains,)
    assert (speed.crossover / 40.0, speed.phase_margin - 60.0) in [(f, min(d, 20.0)) for f, d in MASTER_VARIANTS]
    held_speed = next(z for z in held.zones if z.zone == master).speed
    assert held_speed != z.speed


def test_a_design_that_stays_unstable_on_the_whole_line_says_so(tmp_path):
    """A user's tension crossover is never lowered: at 6 rad/s on the generated 9-span film the
    whole line's loop stays unstable (loop_report, at the file's radii or an end of the roll).
    The controller is built, but it carries a warning and ``tensionctl design`` prints it on
    stderr (the gain file is written: the user asked for these gains); the default design of the
    same line has no warning."""
    import yaml

    from tensionctl.cli import cli
    from tensionctl.design.interconnect import roll_points
    from tensionctl.studies.bench import generated_mapping

    from lines import cli_runner, stderr_of

    line = generated_line(9)
    pi = tc.design_controller(PISettings(name="pi", sample_time=1e-3, tension_bandwidth=6.0), line)
    assert pi.line_stable is False and len(pi.warnings) == 1
    assert not all(loop_report(pi, _at_radii(line, *p)).stable for p in roll_points(line))
    assert tc.design_controller(PISettings(name="pi", sample_time=1e-3), line).warnings == ()
    design = {**generated_mapping(9), "controllers": [{"name": "pi", "method": "pi", "tension_bandwidth": 6.0}]}
    path = tmp_path / "gen9.yaml"
    path.write_text(yaml.safe_dump(design))
    out = cli_runner().invoke(cli, ["design", str(path), "-o", str(tmp_path / "gains.yaml")])
    assert out.exit_code == 0 and (tmp_path / "gains.yaml").is_file()
    err = stderr_of(out)
    assert f"{path}: controller 'pi': warning: the whole line's linear loop" in err and "do not run" in err
