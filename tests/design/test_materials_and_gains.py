"""Neo-Hookean against Hookean designs at small and large strain; gain-file round trips."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest
import yaml

from lines import FILM, NONWOVEN, build
from tensionctl import line_from_mapping
from tensionctl.design import (
    GainFileError, LQRSettings, MPCSettings, PISettings, design_controller, fingerprint, gain_file_controllers,
    load_gains, write_gains,
)


def _one_percent_film():
    """The film line with a modulus that puts its 14 N setpoints at 1 % strain."""
    data = copy.deepcopy(FILM)
    A = data["web"]["width"] * data["web"]["thickness"]
    data["web"]["youngs_modulus"] = 14.0 / (0.01 * A)
    return build(data)


def _tension_gains(line, material):
    c = design_controller(PISettings(name="pi", material=material, schedule_points=1, tension_bandwidth=1.0), line)
    return np.array([z.tension[0].kp for z in c.zones if z.tension]), c


def _lqr_gain(line, material):
    """The LQR gains on the tension states (those are what κ changes)."""
    c = design_controller(LQRSettings(name="lqr", material=material, schedule_points=1), line)
    cols = [b.K[0][:, [k for k, s in enumerate(b.states) if s.startswith("t_")]].ravel() for b in c.blocks]
    return np.concatenate(cols)


def test_designs_nearly_coincide_at_one_percent_strain():
    line = _one_percent_film()
    nh, _ = _tension_gains(line, "neo-hookean")
    hk, _ = _tension_gains(line, "hookean")
    rel = np.abs(hk - nh) / np.abs(nh)
    # κ̄* / κ̄ - 1 ≈ 2 % at the same tension and 1 % strain; the tension-loop gain scales as 1/κ
    assert rel.max() < 0.025
    k_nh, k_hk = _lqr_gain(line, "neo-hookean"), _lqr_gain(line, "hookean")
    assert np.max(np.abs(k_hk - k_nh) / np.abs(k_nh)) < 0.05  # measured 3.6 % at most


def test_designs_differ_at_large_strain():
    """At 15-60 % strain the Hookean design's tension-loop gains are 20-33 % off the
    Neo-Hookean ones (measured here), about what the stiffness ratio predicts."""
    line = build(NONWOVEN)  # setpoints at 15 %, 41 %, 59 %, 25 % strain
    nh, c = _tension_gains(line, "neo-hookean")
    hk, _ = _tension_gains(line, "hookean")
    rel = np.abs(hk - nh) / np.abs(nh)
    spans = [s.name for s in line.spans if s.tension]
    lam = np.array([c.op.stretch[s] for s in spans])
    t = np.array([c.op.tension[s] for s in spans])
    EA = line.web.youngs_modulus * line.web.area
    k_nh = EA / 3 * (lam + 2 / lam**2)  # λ dt/dλ, Neo-Hookean (Eq. 19)
    k_hk = EA + t  # Hookean at the same tension (Eq. 21)
    predicted = 1 - k_nh / k_hk  # tension-loop gain ∝ 1/κ at a fixed crossover
    print("strain", np.round(lam - 1, 3), "gain difference", np.round(rel, 3), "κ-ratio prediction", np.round(predicted, 3))
    assert rel.min() > 0.15
    assert np.all(rel > 0.5 * predicted) and np.all(rel < 1.2 * predicted)
    k_nh, k_hk = _lqr_gain(line, "neo-hookean"), _lqr_gain(line, "hookean")
    lqr_rel = np.abs(k_hk - k_nh) / np.abs(k_nh)
    print("LQR tension-gain differences", np.round(lqr_rel, 3))
    assert np.median(lqr_rel) > 0.1  # measured 9-28 %


@pytest.mark.parametrize(
    "settings",
    [
        PISettings(name="pi", sample_time=1e-3),
        PISettings(name="pi-c", sample_time=None, schedule_points=3),
        LQRSettings(name="lqr", sample_time=1e-3),
        LQRSettings(name="lqr-c", structure="centralised", sample_time=None),
        MPCSettings(name="mpc", sample_time=0.01, horizon=10),
    ],
    ids=lambda s: s.name,
)
def test_gain_file_round_trip_is_exact(tmp_path, nonwoven, settings):
    c = design_controller(settings, nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")
    back = load_gains(path, nonwoven)
    assert type(back) is type(c) and back.name == c.name and back.material == c.material
    y0, r0 = c.measurements_at_operating_point(), c.references_at_operating_point()
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = y0 * (1 + 1e-3 * rng.standard_normal(len(y0)))
        r = r0 * (1 + 1e-3 * rng.standard_normal(len(r0)))
        np.testing.assert_array_equal(c.step(y, r, dt=1e-3), back.step(y, r, dt=1e-3))
    ss_a, ss_b = c.as_statespace(), back.as_statespace()
    np.testing.assert_array_equal(ss_a.D, ss_b.D)
    doc = yaml.safe_load(path.read_text())
    assert doc["schema_version"] == 1 and doc["line"]["fingerprint"] == fingerprint(nonwoven)
    entry = doc["controllers"][0]
    assert entry["material"] == "neo-hookean" and entry["sample_time"] == settings.sample_time
    if settings.method.value == "pi":
        loop = entry["pi"]["loops"][0]
        assert loop["actuated"] == "u_unwind" and loop["measured"] == ["t_a", "v_unwind"]
        assert loop["speed_loop"]["continuous"]["kp_unit"] == "input per m/s"
        if settings.sample_time:
            np.testing.assert_allclose(loop["speed_loop"]["discrete"]["ki_per_sample"],
                                       np.array(loop["speed_loop"]["continuous"]["ki"]) * settings.sample_time)


def test_fingerprint_ignores_roll_radius_but_not_parameters(tmp_path, nonwoven):
    c = design_controller(PISettings(name="pi"), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")
    later = nonwoven.with_radii({"unwind": 0.1})  # the roll has run down: same machine
    assert fingerprint(later) == fingerprint(nonwoven)
    load_gains(path, later)
    data = copy.deepcopy(NONWOVEN)
    data["rollers"][2]["inertia"] = 3.5e-3
    other = line_from_mapping({"line": data})
    with pytest.raises(GainFileError, match=r"line\.rollers\[2\]\.inertia is 0\.0035 here, 0\.003 in the file"):
        load_gains(path, other)


# ------------------------------------------------------------------ gain files a person edits


def _edit(path, change):
    """Load the gain file as YAML, apply ``change`` to the document, write it back."""
    doc = yaml.safe_load(path.read_text())
    change(doc)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def _times(values, factor):
    return [v * factor for v in values]


def _speed_loop_scaled(zone: int, factor: float, discrete: str):
    """Scale ``kp`` and ``ki`` of zone ``zone``'s speed loop; the discrete block ``scaled`` too,
    ``deleted`` or left ``stale``."""
    def change(doc):
        loop = doc["controllers"][0]["pi"]["loops"][zone]["speed_loop"]
        loop["continuous"]["kp"] = _times(loop["continuous"]["kp"], factor)
        loop["continuous"]["ki"] = _times(loop["continuous"]["ki"], factor)
        if discrete == "scaled":  # the person scales the discrete block by the same factor: rounding differs
            loop["discrete"]["kp"] = _times(loop["discrete"]["kp"], factor)
            loop["discrete"]["ki_per_sample"] = _times(loop["discrete"]["ki_per_sample"], factor)
        elif discrete == "deleted":
            del loop["discrete"]
    return change


def _two_steps(c, y, r, dt):
    return c.step(y, r, dt=dt), c.step(y, r, dt=dt)


@pytest.mark.parametrize("discrete", ["scaled", "deleted"])
def test_edited_pi_gains_load_and_act(tmp_path, nonwoven, discrete):
    """Scale the unwind zone's speed-loop kp and ki by 1.1 in the YAML: the file loads, the
    rebuilt controller holds the new gains (every schedule point) and step() applies them."""
    c = design_controller(PISettings(name="pi", sample_time=1e-3), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")
    edited = tmp_path / "edited.yaml"
    edited.write_text(path.read_text())
    _edit(edited, _speed_loop_scaled(0, 1.1, discrete))
    orig, back = load_gains(path, nonwoven), load_gains(edited, nonwoven)
    for z0, z1 in zip(orig.zones, back.zones):
        if z0.zone == "unwind":
            np.testing.assert_allclose([g.kp for g in z1.speed], [1.1 * g.kp for g in z0.speed], rtol=1e-15)
            np.testing.assert_allclose([g.ki for g in z1.speed], [1.1 * g.ki for g in z0.speed], rtol=1e-15)
            assert z1.tension == z0.tension
        else:
            assert (z1.speed, z1.tension) == (z0.speed, z0.tension)
    # step(): a speed error on the unwind roller only; the first step is kp e, the second adds Ts ki e
    y0, r0 = orig.measurements_at_operating_point(), orig.references_at_operating_point()
    y = y0.copy()
    y[list(orig.measurement_names).index("v_unwind")] -= 1e-3
    base = load_gains(path, nonwoven).step(y0, r0, dt=1e-3)  # zero error: feed-forward alone
    np.testing.assert_array_equal(load_gains(edited, nonwoven).step(y0, r0, dt=1e-3), base)
    a1, a2 = _two_steps(orig, y, r0, 1e-3)
    b1, b2 = _two_steps(back, y, r0, 1e-3)
    k = list(orig.input_names).index("u_unwind")
    assert abs(a1[k] - base[k]) > 1e-6 and abs(a2[k] - a1[k]) > 1e-9  # the gains act (and nothing saturates)
    np.testing.assert_allclose(b1[k] - base[k], 1.1 * (a1[k] - base[k]), rtol=1e-9)
    np.testing.assert_allclose(b2[k] - b1[k], 1.1 * (a2[k] - a1[k]), rtol=1e-6)
    others = [j for j in range(len(base)) if j != k]
    np.testing.assert_array_equal(b1[others], a1[others])
    np.testing.assert_array_equal(b2[others], a2[others])
    D0, D1 = orig.as_statespace().D, back.as_statespace().D
    col = list(orig.as_statespace().input_labels).index("v_unwind")
    np.testing.assert_allclose(D1[k, col], 1.1 * D0[k, col], rtol=1e-12)


def test_scaling_both_blocks_of_every_loop_loads(tmp_path, nonwoven):
    """A person scales kp, ki and the discrete kp, ki_per_sample of every loop by 1.1: rounding
    makes some ki_per_sample differ from ki * Ts in the last bit, and the file still loads."""
    c = design_controller(PISettings(name="pi", sample_time=1e-3), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")

    def scale_all(doc):
        for lp in doc["controllers"][0]["pi"]["loops"]:
            for key in ("speed_loop", "tension_loop"):
                if key in lp:
                    g, d = lp[key]["continuous"], lp[key]["discrete"]
                    g["kp"], g["ki"] = _times(g["kp"], 1.1), _times(g["ki"], 1.1)
                    d["kp"], d["ki_per_sample"] = _times(d["kp"], 1.1), _times(d["ki_per_sample"], 1.1)
    _edit(path, scale_all)
    doc = yaml.safe_load(path.read_text())
    pairs = [(a * 1e-3, b) for lp in doc["controllers"][0]["pi"]["loops"] for key in ("speed_loop", "tension_loop")
             if key in lp for a, b in zip(lp[key]["continuous"]["ki"], lp[key]["discrete"]["ki_per_sample"])]
    assert any(a != b for a, b in pairs)  # the premise: bit-for-bit equality would refuse this file
    back = load_gains(path, nonwoven)
    for z0, z1 in zip(c.zones, back.zones):
        np.testing.assert_allclose([g.ki for g in z1.speed], [1.1 * g.ki for g in z0.speed], rtol=1e-15)


def test_edited_continuous_gains_with_a_stale_discrete_block_are_refused(tmp_path, nonwoven):
    """Edit the continuous gains and forget the discrete block: refused, naming the discrete
    value, the value the continuous gains give, and what to do."""
    c = design_controller(PISettings(name="pi", sample_time=1e-3), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")
    doc = yaml.safe_load(path.read_text())
    loop = doc["controllers"][0]["pi"]["loops"][0]["speed_loop"]
    stale, new = loop["discrete"]["kp"][0], 1.1 * loop["continuous"]["kp"][0]
    _edit(path, _speed_loop_scaled(0, 1.1, "stale"))
    with pytest.raises(GainFileError) as info:
        load_gains(path, nonwoven)
    msg = str(info.value)
    assert info.value.path == "controllers[0].pi.loops[0].speed_loop.discrete.kp[0]", msg
    assert f"is {stale!r} but speed_loop.continuous.kp[0] gives {new!r}" in msg, msg
    assert "the discrete block is derived from the continuous gains" in msg and "delete it" in msg, msg


def test_gain_file_comparisons_allow_rounding(tmp_path, nonwoven):
    """Numbers that must agree with the settings (sample time, torque limits) or with the
    continuous gains (discrete block) agree within a relative 1e-9, not bit for bit."""
    c = design_controller(PISettings(name="pi", sample_time=1e-3, torque_limits={"master": 7.5}), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")

    def nudge(doc):
        entry = doc["controllers"][0]
        entry["sample_time"] = 1e-3 * (1 + 1e-12)
        entry["torque_limits"]["u_master"] = 7.5 * (1 - 1e-12)
        entry["torque_limits"]["u_unwind"] *= 1 + 1e-12
        d = entry["pi"]["loops"][2]["tension_loop"]["discrete"]
        d["ki_per_sample"][0] *= 1 + 1e-11
    _edit(path, nudge)
    back = load_gains(path, nonwoven)
    assert back.sample_time == 1e-3  # the settings' value is the one used
    np.testing.assert_array_equal(back.limits, c.limits)

    def too_far(doc):
        doc["controllers"][0]["torque_limits"]["u_master"] = 7.5 * (1 + 1e-8)
    _edit(path, too_far)
    with pytest.raises(GainFileError, match=r"torque_limits\.u_master: is 7\.50000\d* but the settings give 7\.5 "
                                            r"for this line \(the torque limits follow from controllers\[0\]\.settings"):
        load_gains(path, nonwoven)


@pytest.mark.parametrize("structure", ["decentralised", "centralised"])
def test_edited_lqr_gains_load_and_act(tmp_path, nonwoven, structure):
    """Scale one block's K by 1.1 in the YAML: the file loads and step() applies it."""
    c = design_controller(LQRSettings(name="lqr", sample_time=1e-3, structure=structure), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")
    edited = tmp_path / "edited.yaml"
    edited.write_text(path.read_text())
    block = 2 if structure == "decentralised" else 0  # pull1's block, or the whole line's

    def scale(doc):
        b = doc["controllers"][0]["lqr"]["blocks"][block]
        b["K"] = [[[1.1 * v for v in row] for row in K] for K in b["K"]]
    _edit(edited, scale)
    orig, back = load_gains(path, nonwoven), load_gains(edited, nonwoven)
    np.testing.assert_allclose(back.blocks[block].K, 1.1 * orig.blocks[block].K, rtol=1e-15)
    y0, r0 = orig.measurements_at_operating_point(), orig.references_at_operating_point()
    y = y0.copy()
    y[list(orig.measurement_names).index("t_b")] += 0.5  # a tension error in pull1's zone
    base = load_gains(path, nonwoven).step(y0, r0, dt=1e-3)
    a, b = orig.step(y, r0, dt=1e-3), back.step(y, r0, dt=1e-3)
    rows = [list(orig.input_names).index(u) for u in orig.blocks[block].inputs]
    assert np.all(np.abs(a[rows] - base[rows]) > 1e-9)
    np.testing.assert_allclose(b[rows] - base[rows], 1.1 * (a[rows] - base[rows]), rtol=1e-9)
    others = [j for j in range(len(base)) if j not in rows]
    np.testing.assert_array_equal(b[others], a[others])


def test_gain_file_controllers_lists_the_names(tmp_path, nonwoven):
    built = [design_controller(s, nonwoven) for s in (PISettings(name="pi"), LQRSettings(name="lqr"))]
    path = write_gains(built, nonwoven, tmp_path / "g.yaml")
    assert gain_file_controllers(path) == ["pi", "lqr"]
    assert gain_file_controllers(path, nonwoven) == ["pi", "lqr"]
    data = copy.deepcopy(NONWOVEN)
    data["rollers"][2]["inertia"] = 3.5e-3
    with pytest.raises(GainFileError, match=r"line\.fingerprint: the gains were designed for another line"):
        gain_file_controllers(path, line_from_mapping({"line": data}))


def test_mpc_section_numbers_compare_with_a_tolerance(tmp_path, nonwoven):
    """The MPC section is rebuilt from the settings; its numbers agree within a relative 1e-9."""
    c = design_controller(MPCSettings(name="mpc", sample_time=0.01, horizon=10), nonwoven)
    path = write_gains([c], nonwoven, tmp_path / "g.yaml")

    def nudge(factor):
        def change(doc):
            mpc = doc["controllers"][0]["mpc"]
            mpc["weights"]["input_rate"] *= factor
            mpc["constraints"]["band_low"]["t_a"] *= factor
        return change
    _edit(path, nudge(1 + 1e-12))
    assert isinstance(load_gains(path, nonwoven), type(c))
    _edit(path, nudge(1 + 1e-6))
    # the settings hold the weight the margin guard chose (the design's input_rate_weight)
    w = re.escape(f"{c.settings.input_rate_weight:g}")
    with pytest.raises(GainFileError, match=r"controllers\[0\]\.mpc\.weights\.input_rate: is .* but the settings give "
                                            + w + r" for this line \(the MPC is rebuilt from controllers\[0\]\.settings"):
        load_gains(path, nonwoven)
