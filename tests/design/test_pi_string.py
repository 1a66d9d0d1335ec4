"""``trim: pair`` (:mod:`tensionctl.design.pi.trim`): a zone's speed trim as equal and opposite
forces at its two ends, against the string instability of long chains of stiff-web zones.

Judged by ``loop_report`` (the analysis layer's loop and frequency-search margins, separate code
from the design's guard) and by a nonlinear run; the trim map itself against its closed form."""

from __future__ import annotations

import numpy as np
import pytest

from steps import assert_compiled_steps_match, linear_response, step_differences
from tensionctl import LineFileError, load_design
from tensionctl.analysis.loops import loop_report
from tensionctl.design import PISettings, design_controller
from tensionctl.design.interconnect import roll_points
from tensionctl.design.pi import Trim
from tensionctl.studies.bench import generated_line, generated_mapping
from tensionctl.verify import builtin_scenario, simulate

import yaml


def _at_radii(line, R0: float, Rn: float):
    """``line`` with its unwind at ``R0`` and its rewind at ``Rn`` (m)."""
    from dataclasses import replace

    return line.replace(rollers=tuple(
        replace(r, radius=R0) if r.name == line.unwind.name else replace(r, radius=Rn) if r.name == line.rewind.name
        else r for r in line.rollers))


@pytest.fixture(scope="module")
def line21():
    return generated_line(21)


@pytest.fixture(scope="module")
def pair21(line21):
    return design_controller(PISettings(name="pi", trim=Trim.PAIR), line21)


def test_the_trim_map_is_equal_and_opposite_forces_and_the_draw_cascade_next_to_the_master():
    """Closed form on the 9-span line (master r2; process zones r4, r6, r8; the rewind, heavier
    and larger, pairs with r8): at the file's radii and with the rolls elsewhere."""
    line = generated_line(9)
    ctrl = design_controller(PISettings(name="pi", trim=Trim.PAIR, coupling="zone"), line)
    names = [line.rollers[i].name for i in line.driven]
    assert names == ["unwind", "r2", "r4", "r6", "r8", "rewind"]
    ratio = ctrl.ff.speed_ratio[list(line.driven)]
    for R0, Rn in roll_points(line):
        T = ctrl.trim_matrix(R0, Rn)
        kpv = ctrl.gains_at(R0, Rn)[0]
        radius = np.array([R0, 0.03, 0.03, 0.03, 0.03, Rn])
        force = kpv * 1.0 / radius  # N per m/s of speed error (torque_gain 1)
        want = np.eye(6)
        # r4's other end is the master: its trim goes to every drive downstream, at the draws
        want[3:, 2] = ratio[3:] / ratio[2]
        for own, other in ((3, 2), (4, 3), (5, 4)):  # r6, r8, rewind: the drive upstream takes -F
            want[other, own] = -force[own] / force[other]
        np.testing.assert_allclose(T, want, rtol=1e-13, atol=0)
        # the forces of a pair cancel
        for own, other in ((3, 2), (4, 3), (5, 4)):
            assert abs(T[own, own] * force[own] + T[other, own] * force[other]) < 1e-12 * force[own]
    # the rewind is heavier: its partner takes more than its own trim; r6's pair is symmetric
    T = ctrl.trim_matrix(line.unwind.radius, line.rewind.radius)
    assert T[4, 5] < -2.0 and T[2, 3] == pytest.approx(-1.0, rel=1e-12)


def test_zone_at_a_time_gains_unstable_with_own_trims_stable_with_pairs(line21):
    """The zone-at-a-time PI (coupling: zone) of the 21-span line: unstable on its own
    trims, stable with 6 dB and 30 deg at every actuator with pairs (the gains are the same)."""
    own = design_controller(PISettings(name="pi", coupling="zone"), line21)
    pair = design_controller(PISettings(name="pi", coupling="zone", trim=Trim.PAIR), line21)
    for a, b in zip(own.zones, pair.zones):
        assert a.speed == b.speed and a.tension == b.tension
    assert not loop_report(own, line21).stable
    rep = loop_report(pair, line21)
    assert rep.stable
    assert min(a.margins.gain_margin_db for a in rep.actuators) >= 6.0
    assert min(a.margins.phase_margin_deg for a in rep.actuators) >= 30.0


def test_the_default_pi_with_pairs_keeps_sane_margins_over_the_roll(line21, pair21):
    assert pair21.line_stable and pair21.warnings == ()
    for R0, Rn in roll_points(line21):
        rep = loop_report(pair21, _at_radii(line21, R0, Rn))
        assert rep.stable, (R0, Rn)
        gm = min(a.margins.gain_margin_db for a in rep.actuators)
        pm = min(a.margins.phase_margin_deg for a in rep.actuators)
        assert gm >= 6.0 and pm >= 30.0, (R0, Rn, gm, pm)


def test_the_linear_form_is_the_step_with_pairs():
    """``as_statespace(radii=)`` against ``step`` with those radii measured (small deviations,
    no saturation, feed-forward off): the trim map is scheduled with the rolls' radii."""
    line = generated_line(9)
    ctrl = design_controller(PISettings(name="pi", trim=Trim.PAIR, coupling="zone", feedforward=False), line)
    ctrl.limits = ctrl.limits * 1e6
    far = roll_points(line)[-1]
    rng = np.random.default_rng(3)
    y0 = ctrl.measurements_at_operating_point().copy()
    r0 = ctrl.references_at_operating_point()
    y0[-2:] = far
    n = len(ctrl.measurement_names) - 2
    dys = 1e-3 * rng.standard_normal((80, n)) * np.abs(y0[:n])
    drs = 1e-3 * rng.standard_normal((80, len(r0))) * np.abs(r0)
    got = step_differences(ctrl, y0, r0, dys, drs)
    ss = ctrl.as_statespace(radii=far)
    np.testing.assert_allclose(got, linear_response(ss, dys, drs), atol=1e-9 * np.abs(got).max())
    # and the trims do reach the other drives: the same law without pairs differs
    ctrl_own = design_controller(PISettings(name="pi", coupling="zone", feedforward=False), line)
    own = ctrl_own.as_statespace(radii=far)
    nt = len(line.zones) - 1  # the load-cell columns: every zone but the master
    assert np.abs(own.D[:, :nt] - ss.D[:, :nt]).max() > 0.5 * np.abs(ss.D[:, :nt]).max()


def test_a_nonlinear_run_of_the_21_span_line_stays_taut(line21, pair21):
    """The setpoint step (+1 N on every zone at 1 s) and the speed ramp (+20 % from 5 to 7 s) on
    the nonlinear plant: no slack span, every tension within 2 N of its setpoint after 0.5 s.
    (Measured outside the suite, 20 s of this scenario on the 41-span line: the own-trim PI goes
    slack, 54.6 N off its setpoint; with pairs 1.03 N at most, the python engine, 10 s of CPU.)"""
    res = simulate(line21, pair21, builtin_scenario("default", line21, 9.0), engine="python")
    assert res.status == "ok", res.events
    t = np.array([res.signals[f"t_{s.name}"] for s in line21.spans])
    ref = np.where(res.time >= 1.0, 21.0, 20.0)
    late = res.time > 0.5
    assert t.min() > 15.0
    assert np.abs(t[:, late] - ref[late]).max() < 2.0


def test_the_compiled_step_runs_the_trim_map_as_the_controllers_own_step(pair21, line21):
    """The compiled PI step (``tensionctl._kernels.pi_step`` with ``_trim_into``) against
    :meth:`PIController.step` over 300 random steps with the roll radii drawn across (and past)
    the schedules, so that the pairs' force ratios ``k_p η / R`` move; saturating kicks run the
    anti-windup branches.  Equal to the rounding of the map's sums (numpy's matrix product)."""
    from tensionctl._kernels import pi_step
    from tensionctl.design._kernel_arrays import compiled_step

    ctrl = pair21
    assert ctrl.trims_reach_other_drives
    ctrl.reset()
    cs = compiled_step(ctrl)
    assert cs.params.trim_partner.shape == (len(ctrl.zones),) and (cs.params.trim_partner >= 0).any()
    assert_compiled_steps_match(ctrl, cs, pi_step, line21, steps=300, kick=30, seed=5, past=True)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    dt = ctrl.sample_time or 1e-3
    rng = np.random.default_rng(6)
    u, hit = np.empty(len(ctrl.input_names)), np.zeros(len(ctrl.input_names), bool)
    # without the map (the own trims' empty layout) the same steps differ: the test sees it
    own = cs.params._replace(trim_partner=cs.params.trim_partner[:0], trim_cascade=np.zeros((0, 0)))
    ctrl.reset()
    cs2 = compiled_step(ctrl)
    y = y0 * (1 + 1e-2 * rng.standard_normal(len(y0)))
    ref = ctrl.step(y, r0, dt=dt)
    pi_step(y, r0, dt, own, cs2.state, cs2.feedforward, u, hit)
    assert np.abs(u - ref).max() > 1e-6 * np.abs(ref).max()


def test_both_engines_run_a_pair_design_alike_and_the_rest_refuse_it(pair21, line21, tmp_path):
    """A pair design runs compiled by default, the same run as the python engine to test_compiled's
    tolerance (1e-9 of each signal's scale); the batched runs and the code export, which have no
    trim map yet, refuse it with the reason."""
    from tensionctl.export import export_controller
    from tensionctl.verify.batch import batch_unsupported
    from tensionctl.verify.simulate import runs_compiled

    assert runs_compiled(pair21)
    sc = builtin_scenario("setpoint-step", line21, 1.5)
    a = simulate(line21, pair21, sc, engine="python")
    b = simulate(line21, pair21, sc)
    assert (a.meta["engine"], b.meta["engine"]) == ("python", "compiled") and a.status == b.status == "ok"
    for name in a.signals:
        scale = np.abs(a[name]).max()
        tol = 1e-6 if name.startswith("e_") else 1e-9
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=tol * scale + 1e-300, err_msg=name)
    with pytest.raises(ValueError, match="no compiled form to export"):
        export_controller(pair21, "c", tmp_path)
    assert not any(tmp_path.iterdir())
    assert "trim: pair" in batch_unsupported(line21, pair21)


def test_pairs_change_nothing_on_a_two_zone_line():
    """Unwind, master, rewind: both tension zones end at the master, with no drive beyond: the
    same controller, gains and linear form with either trim."""
    line = generated_line(3)
    assert [line.zone_output(z) is None for z in line.zones] == [False, True, False]
    own = design_controller(PISettings(name="pi"), line)
    pair = design_controller(PISettings(name="pi", trim=Trim.PAIR), line)
    np.testing.assert_array_equal(pair.trim_matrix(*roll_points(line)[1]), np.eye(3))
    for a, b in zip(own.zones, pair.zones):
        assert a.speed == b.speed and a.tension == b.tension
    for R in roll_points(line):
        x, y = own.as_statespace(radii=R), pair.as_statespace(radii=R)
        for m in "ABCD":
            np.testing.assert_array_equal(getattr(x, m), getattr(y, m))
    assert not pair.trims_reach_other_drives
    assert pair.kernel_arrays()[0].trim_partner.shape == (0,)  # the compiled step skips the map


def test_a_design_file_sets_trim_and_a_bad_value_names_the_field(tmp_path):
    doc = generated_mapping(5)
    doc["controllers"] = [{"name": "pi", "method": "pi", "trim": "pair"}, {"name": "pi-own", "method": "pi"}]
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(doc))
    design = load_design(good)
    assert [c.trim for c in design.controllers] == [Trim.PAIR, Trim.OWN]
    doc["controllers"] = [{"name": "pi", "method": "pi", "trim": "twin"}]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(LineFileError) as info:
        load_design(bad)
    msg = str(info.value)
    assert str(bad) in msg and "controllers[0].trim" in msg and "'own'" in msg and "'pair'" in msg, msg


def test_a_gain_file_keeps_the_trim(tmp_path):
    from tensionctl.design import load_gains, write_gains

    line = generated_line(9)
    ctrl = design_controller(PISettings(name="pi", trim=Trim.PAIR, coupling="zone"), line)
    path = tmp_path / "gains.yaml"
    write_gains([ctrl], line, path)
    back = load_gains(path, line)
    assert back.settings.trim is Trim.PAIR
    R = roll_points(line)[2]
    np.testing.assert_array_equal(back.trim_matrix(*R), ctrl.trim_matrix(*R))
    a, b = ctrl.as_statespace(radii=R), back.as_statespace(radii=R)
    for m in "ABCD":
        np.testing.assert_allclose(getattr(b, m), getattr(a, m), rtol=1e-12, atol=0)
