"""Drive units: the line file's ``rated_torque``, ``rated_speed`` (rad/s, motor side) and
``gear_ratio`` keys, and the per-unit PI gains, limits and feed-forward parts of the drive
parameter list, checked against conversions worked out by hand on the film line (numbers
written out below, not taken from the code)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from lines import FILM, build, cli_runner, stderr_of
from tensionctl.cli import cli
from tensionctl.design import LQRSettings, PISettings, design_controller
from tensionctl.errors import LineError
from tensionctl.export import export_controller

# The film line's lead roller: R = 0.025 m, torque_gain 0.5 N m per unit input, through a 4:1
# gearbox to a motor rated 2 N m at 150 rad/s.  The unwind roll: direct drive (gear ratio 1),
# torque_gain 1, motor rated 1 N m at 100 rad/s, schedule radii 0.04 m (core) and 0.065 m (full).
# Hand computation (see tensionctl.export.units for the definitions):
#   lead, speed loop      Kp_pu / kp = eta R w_b / (N^2 T_b) = 0.5 * 0.025 * 150 / (16 * 2) = 0.05859375
#   lead, motor side      Kp_motor / kp = eta R / N^2 = 0.5 * 0.025 / 16 = 7.8125e-4  (N m per rad/s)
#   lead, bases           N T_b = 8 N m of roller torque; u_b = N T_b / eta = 16 input units
#   unwind, speed loop    Kp_pu / kp = R * 100: 4.0 at the core, 6.5 at the full roll
#   unwind, tension loop  F_b = N T_b / R = 25 N and 15.384615... N; v_b = w_b R / N = 4 m/s and 6.5 m/s;
#                         Kp_pu / kp_t = F_b / v_b = 6.25 and 2.366863905... (= 1 / 0.065^2 / 100)
LEAD = {"torque_gain": 0.5, "gear_ratio": 4, "rated_torque": 2.0, "rated_speed": 150.0}
UNWIND = {"rated_torque": 1.0, "rated_speed": 100.0}


def _line(lead=LEAD, unwind=UNWIND):
    data = copy.deepcopy(FILM)
    data["rollers"][0].update(unwind)
    data["rollers"][2].update(lead)
    return data


def _params(settings, data, tmp_path):
    ctrl = design_controller(settings, build(data))
    return ctrl, yaml.safe_load(export_controller(ctrl, "c", tmp_path).files[-1].read_text())


def test_pi_gains_in_per_unit_by_hand(tmp_path):
    ctrl, doc = _params(PISettings(name="pi", schedule_points=2), _line(), tmp_path)
    loops = {z["roller"]: z for z in doc["pi_loops"]}
    zones = {z.roller: z for z in ctrl.zones}
    # lead: the master's speed loop
    kp = np.array([g.kp for g in zones["lead"].speed])
    ki = np.array([g.ki for g in zones["lead"].speed])
    sl = loops["lead"]["speed_loop"]
    np.testing.assert_allclose(sl["per_unit"]["Kp_pu"], 0.05859375 * kp, rtol=1e-14)
    np.testing.assert_allclose(sl["per_unit"]["Tn_s"], kp / ki, rtol=1e-14)
    np.testing.assert_allclose(sl["per_unit"]["Ki_pu_per_s"], 0.05859375 * ki, rtol=1e-14)
    np.testing.assert_allclose(sl["Kp_motor_Nm_per_rad_s"], 7.8125e-4 * kp, rtol=1e-14)
    np.testing.assert_allclose(sl["Kp_drive_Nm_per_rad_s"], 0.0125 * kp, rtol=1e-14)  # roller side: eta R
    # unwind: scheduled over its radius (core and full)
    np.testing.assert_array_equal(zones["unwind"].radii, [0.04, 0.065])
    kp = np.array([g.kp for g in zones["unwind"].speed])
    np.testing.assert_allclose(loops["unwind"]["speed_loop"]["per_unit"]["Kp_pu"], [4.0 * kp[0], 6.5 * kp[1]],
                               rtol=1e-14)
    kpt = np.array([g.kp for g in zones["unwind"].tension])
    kit = np.array([g.ki for g in zones["unwind"].tension])
    tl = loops["unwind"]["tension_loop"]["per_unit"]
    np.testing.assert_allclose(tl["tension_base_N"], [25.0, 15.384615384615385], rtol=1e-14)
    np.testing.assert_allclose(tl["speed_base_m_s"], [4.0, 6.5], rtol=1e-14)
    np.testing.assert_allclose(tl["Kp_pu"], [6.25 * kpt[0], 2.366863905325444 * kpt[1]], rtol=1e-14)
    np.testing.assert_allclose(tl["Ki_pu_per_s"], [6.25 * kit[0], 2.366863905325444 * kit[1]], rtol=1e-14)
    # rewind: no ratings, no per-unit, and the note says which keys would give it
    assert "per_unit" not in loops["rewind"]["speed_loop"]
    assert "rollers[3] (rewind)" in doc["per_unit"] and "rated_torque" in doc["per_unit"]
    assert "rated_speed" in doc["per_unit"]
    bases = doc["per_unit_bases"]
    assert set(bases) == {"unwind", "lead"}
    assert bases["lead"]["torque_base_roller_Nm"] == 8.0 and bases["lead"]["input_base"] == 16.0
    assert bases["lead"]["rated_speed_rpm"] == pytest.approx(1432.3944878270581, rel=1e-14)  # 150 * 60 / (2 pi)
    assert bases["unwind"]["gear_ratio"] == 1.0 and bases["unwind"]["input_base"] == 1.0


def test_limits_and_feedforward_in_per_unit_by_hand(tmp_path):
    ctrl, doc = _params(LQRSettings(name="lqr"), _line(), tmp_path)
    lim = dict(zip(ctrl.input_names, ctrl.limits))
    assert doc["torque_limits_pu"] == pytest.approx({"u_unwind": lim["u_unwind"] / 1.0, "u_lead": lim["u_lead"] / 16.0},
                                                     rel=1e-14)
    ff = {e["roller"]: e for e in doc["feedforward"]["rollers"]}
    lead = ff["lead"]
    # lead at the operating point: it holds the tension difference t_s2 - t_s1 (R = 0.025 m) and its bearing
    t = ctrl.op.tension
    tension_Nm = (t["s2"] - t["s3"]) * 0.025  # web arriving (s2, from the idler) minus leaving (s3)
    friction_Nm = 5.0e-4 * 1.0 / 0.025  # b_f v / R at 1 m/s
    pu = lead["per_unit"]
    assert pu["torque_base_roller_Nm"] == 8.0
    assert pu["tension_torque_pu"] == pytest.approx(tension_Nm / 8.0, rel=1e-12)
    assert pu["friction_compensation_pu"] == pytest.approx(friction_Nm / 8.0, rel=1e-12)
    assert pu["total_at_operating_point_pu"] == pytest.approx((tension_Nm + friction_Nm) / 8.0, rel=1e-12)
    assert pu["inertia_compensation_pu_per_m_s2"] == pytest.approx(1.1e-3 / 0.025 / 8.0, rel=1e-12)
    # in input units: total / torque_gain; in per-unit of the input base the same number as the torque
    assert lead["input_at_operating_point"] / 16.0 == pytest.approx(pu["total_at_operating_point_pu"], rel=1e-12)
    assert "per_unit" not in ff["rewind"]


def test_without_ratings_per_unit_is_omitted_with_a_note(tmp_path):
    ctrl, doc = _params(PISettings(name="pi"), copy.deepcopy(FILM), tmp_path)
    assert "per_unit_bases" not in doc and "torque_limits_pu" not in doc
    assert doc["per_unit"].startswith("not given: no driven roller has a rated torque and speed")
    assert "rated_speed (rad/s, motor side)" in doc["per_unit"]
    assert all("per_unit" not in z["speed_loop"] for z in doc["pi_loops"])
    # the gearbox alone still gives the motor-side gain
    ctrl2, doc2 = _params(PISettings(name="pi"), _line(lead={"gear_ratio": 2.0}, unwind={}), tmp_path / "g")
    lead = next(z for z in doc2["pi_loops"] if z["roller"] == "lead")["speed_loop"]
    np.testing.assert_allclose(lead["Kp_motor_Nm_per_rad_s"], np.array(lead["Kp_drive_Nm_per_rad_s"]) / 4.0,
                               rtol=1e-15)


def test_ratings_do_not_change_the_model_or_the_controller():
    plain = design_controller(PISettings(name="pi"), build(FILM))
    rated = design_controller(PISettings(name="pi"), build(_line(lead={"gear_ratio": 4, "rated_torque": 2.0,
                                                                      "rated_speed": 150.0})))
    for a, b in zip(plain.zones, rated.zones):
        assert [g.kp for g in a.speed] == [g.kp for g in b.speed]


@pytest.mark.parametrize("changes,path,problem", [
    ({"rated_torque": 2.0}, "rated_speed", "required with rated_torque"),
    ({"rated_speed": 150.0}, "rated_torque", "required with rated_speed"),
    ({"rated_torque": 1e8, "rated_speed": 150.0}, "rated_torque", "must be between 1e-6 and 1e7 N m"),
    ({"rated_torque": 2.0, "rated_speed": -1.0}, "rated_speed", "must be positive"),
    ({"gear_ratio": 1e5}, "gear_ratio", "must be between 1e-3 and 1e4"),
])
def test_bad_drive_keys_name_the_field(changes, path, problem, tmp_path):
    data = {"line": _line(lead=changes, unwind={})}
    file = tmp_path / "line.yaml"
    file.write_text(yaml.safe_dump(data))
    res = cli_runner().invoke(cli, ["export", str(file), "--format", "fmu", "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert stderr_of(res).startswith(f"error: {file}: line.rollers[2].{path}: {problem}"), stderr_of(res)


def test_idle_roller_takes_no_drive_keys():
    from tensionctl.line import Roller

    for key in ("rated_torque", "rated_speed", "gear_ratio"):
        with pytest.raises(LineError, match=f"an idle roller has no motor; remove {key}") as info:
            Roller(name="i", kind="idle", radius=0.02, inertia=1e-3, friction=0.0, **{key: 1.0})
        assert info.value.path == key
    assert Roller(name="i", kind="idle", radius=0.02, inertia=1e-3, friction=0.0).gear_ratio is None
    assert Roller(name="d", kind="driven", radius=0.02, inertia=1e-3, friction=0.0).gear_ratio == 1.0
