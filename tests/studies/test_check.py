"""tensionctl check: shipped designs pass, destabilised ones fail with exit 1, bad input exit 2."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from tensionctl.cli import cli
from tensionctl.linefile import read_yaml

from lines import stdout_of

ROOT = Path(__file__).resolve().parents[2]
OPP = ROOT / "designs" / "opp-film-4roll.yaml"


def _design(tmp_path, controllers, requirements=None, name="d.yaml"):
    data = yaml.safe_load(OPP.read_text())
    data["controllers"] = controllers
    if requirements is None:
        data.pop("requirements", None)
    else:
        data["requirements"] = requirements
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_shipped_designs_pass():
    res = CliRunner().invoke(cli, ["check", str(ROOT / "designs")])
    assert res.exit_code == 0, res.output
    assert res.output.count("pass") >= 30 and "FAIL" not in res.output


def test_sign_flipped_speed_loop_fails(tmp_path):
    # coupling: zone, the zone-at-a-time stage alone: the default (auto) re-tunes the other zones'
    # outer loops around the flipped loop on the whole line, which it then keeps stable at 23 deg,
    # and check fails it on its phase margin instead (test below)
    path = _design(tmp_path, [{"name": "flipped", "method": "pi", "coupling": "zone",
                               "loops": {"lead": {"kp_speed": -0.05, "ki_speed": -0.5}}}])
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 1
    assert "closed loop unstable" in res.output


def test_sign_flipped_speed_loop_fails_with_the_default_coupling_too(tmp_path):
    path = _design(tmp_path, [{"name": "flipped", "method": "pi",
                               "loops": {"lead": {"kp_speed": -0.05, "ki_speed": -0.5}}}])
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 1
    assert "FAIL" in res.output and "pass" not in res.output.split("\n", 2)[2]


def test_gains_times_ten_fail_through_a_gain_file(tmp_path):
    path = _design(tmp_path, [{"name": "lqr", "method": "lqr"}])
    gains = tmp_path / "g.yaml"
    runner = CliRunner()
    assert runner.invoke(cli, ["design", str(path), "-o", str(gains)]).exit_code == 0
    assert runner.invoke(cli, ["check", str(path), "--gains", str(gains)]).exit_code == 0
    doc = yaml.safe_load(gains.read_text())
    for block in doc["controllers"][0]["lqr"]["blocks"]:
        block["K"] = [[[10 * k for k in row] for row in K] for K in block["K"]]
    gains.write_text(yaml.safe_dump(doc, sort_keys=False))
    res = runner.invoke(cli, ["check", str(path), "--gains", str(gains)])
    assert res.exit_code == 1, res.output
    assert "FAIL" in res.output


def test_requirements_that_are_not_met_fail(tmp_path):
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}], {"phase_margin_deg": 89})
    res = CliRunner().invoke(cli, ["check", str(path), "--format", "json"])
    assert res.exit_code == 1 and '"passed": false' in res.output


@pytest.mark.parametrize(
    "requirements,needle",
    [
        ({"phase_margin": 30}, "requirements.phase_margin: unknown key"),
        ({"gain_margin_db": -1}, "requirements.gain_margin_db"),
        ({"controllers": {"nope": {"gain_margin_db": 3}}}, "requirements.controllers.nope: no such controller"),
        ({"laws": ["rubber"]}, "requirements.laws"),
    ],
)
def test_bad_requirements_exit_2(tmp_path, requirements, needle):
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}], requirements)
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2
    assert needle in res.stderr and "Traceback" not in res.output + res.stderr


def test_simulate_and_margins_commands(tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli, ["margins", str(OPP), "--controller", "lqr"])
    assert res.exit_code == 0 and "u_unwind" in res.output and "(all inputs, ssv)" in res.output
    out = tmp_path / "run"
    res = runner.invoke(cli, ["simulate", str(OPP), "--controller", "lqr", "--scenario", "setpoint-step",
                              "--duration", "2", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "run.csv").exists() and (out / "run.json").exists()
    res = runner.invoke(cli, ["simulate", str(OPP), "--controller", "nope"])
    assert res.exit_code == 2


def _strict(text: str):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


def test_json_rows_name_the_worst_actuator_and_carry_every_actuator(tmp_path):
    path = _design(tmp_path, [{"name": "lqr", "method": "lqr", "sample_time": 0.001}])
    one = read_yaml(path)
    one["envelope"] = {"radii": 1}  # the actuators listed are those at the one point
    path.write_text(yaml.safe_dump(one, sort_keys=False))
    res = CliRunner().invoke(cli, ["check", str(path), "--format", "json"])
    assert res.exit_code == 0, res.output
    doc = _strict(stdout_of(res))
    assert doc["passed"] is True and doc["skipped"] == []
    row = doc["checks"][0]
    inputs = [a["input"] for a in row["actuators"]]
    assert inputs == ["u_unwind", "u_lead", "u_rewind"]
    worst = min(row["actuators"], key=lambda a: a["gain_margin_db"])
    assert row["gm_input"] == worst["input"] and row["gain_margin_db"] == worst["gain_margin_db"]
    assert row["gm_frequency_rad_s"] == worst["gm_frequency_rad_s"]
    worst = min(row["actuators"], key=lambda a: a["phase_margin_deg"])
    assert row["pm_input"] == worst["input"] and row["pm_frequency_rad_s"] == worst["pm_frequency_rad_s"]
    assert row["disk_method"] == "ssv"
    assert row["delay_margin_samples"] == pytest.approx(row["delay_margin_s"] / 0.001)
    assert row["requirements"]["gain_margin_db"] == 6.0


def test_table_names_the_loop_and_frequency_of_a_shortfall(tmp_path):
    # a sampled LQR whose worst gain margin sits at z = -1 (the Nyquist point), over the roll
    # with the unwind part-empty: the message names the loop, the frequency and the point
    path = _design(tmp_path, [{"name": "lqr", "method": "lqr", "sample_time": 0.001}], {"gain_margin_db": 12})
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 1
    assert re.search(r"gain margin [\d.]+ dB < 12 \(u_\w+ at 3142 rad/s \(z = -1\), R [\d.]+/[\d.]+ m\)", res.output)


def test_delay_margin_requirement(tmp_path):
    ok = _design(tmp_path, [{"name": "pi", "method": "pi"}], {"delay_margin": 1e-4}, name="ok.yaml")
    assert CliRunner().invoke(cli, ["check", str(ok)]).exit_code == 0
    short = _design(tmp_path, [{"name": "pi", "method": "pi"}], {"delay_margin": 1.0}, name="short.yaml")
    res = CliRunner().invoke(cli, ["check", str(short)])
    assert res.exit_code == 1
    assert "delay margin" in res.output and "< 1000 ms (u_" in res.output
    bad = _design(tmp_path, [{"name": "pi", "method": "pi"}], {"delay_margin": -1}, name="bad.yaml")
    res = CliRunner().invoke(cli, ["check", str(bad)])
    assert res.exit_code == 2 and "requirements.delay_margin" in res.stderr


def test_gain_file_with_one_controller_checks_it_and_skips_the_others(tmp_path):
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}, {"name": "lqr", "method": "lqr"}])
    gains = tmp_path / "g.yaml"
    runner = CliRunner()
    assert runner.invoke(cli, ["design", str(path), "--controller", "lqr", "-o", str(gains)]).exit_code == 0
    res = runner.invoke(cli, ["check", str(path), "--gains", str(gains)])
    assert res.exit_code == 0, res.output
    assert "skipped d.yaml pi: not in the gain file g.yaml" in res.output
    rows = [line for line in res.output.splitlines() if line.startswith("d.yaml")]
    assert rows and all(" lqr " in line for line in rows)
    res = runner.invoke(cli, ["check", str(path), "--gains", str(gains), "--format", "json"])
    doc = _strict(stdout_of(res))
    assert {r["controller"] for r in doc["checks"]} == {"lqr"}
    assert doc["skipped"] == [{"file": str(path), "controller": "pi", "reason": "not in the gain file g.yaml"}]


def test_gain_file_controller_not_in_the_design_file_exits_2(tmp_path):
    path = _design(tmp_path, [{"name": "lqr", "method": "lqr"}])
    other = _design(tmp_path, [{"name": "lqr2", "method": "lqr"}], name="other.yaml")
    gains = tmp_path / "g.yaml"
    runner = CliRunner()
    assert runner.invoke(cli, ["design", str(other), "-o", str(gains)]).exit_code == 0
    res = runner.invoke(cli, ["check", str(path), "--gains", str(gains)])
    assert res.exit_code == 2
    assert "controller 'lqr2' is not in the design file" in res.stderr


def test_hand_edited_pi_gains_are_checked_and_a_destabilising_edit_fails(tmp_path):
    path = _design(tmp_path, [{"name": "pi", "method": "pi", "sample_time": 0.001}])
    gains = tmp_path / "g.yaml"
    runner = CliRunner()
    assert runner.invoke(cli, ["design", str(path), "-o", str(gains)]).exit_code == 0
    doc = yaml.safe_load(gains.read_text())
    for zone in doc["controllers"][0]["pi"]["loops"]:
        for loop in ("speed_loop", "tension_loop"):
            if zone.get(loop):
                c = zone[loop]["continuous"]
                c["kp"] = [25 * k for k in c["kp"]]
                c["ki"] = [25 * k for k in c["ki"]]
                zone[loop].pop("discrete", None)  # derived from the continuous gains on load
    gains.write_text(yaml.safe_dump(doc, sort_keys=False))
    res = runner.invoke(cli, ["check", str(path), "--gains", str(gains)])
    assert res.exit_code == 1, res.output + res.stderr
    assert "FAIL" in res.output


@pytest.mark.parametrize("laws,needle", [([], "requirements.laws"), (["hookean", "hookean"], "listed twice")])
def test_requirements_that_check_nothing_or_twice_exit_2(tmp_path, laws, needle):
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}], {"laws": laws})
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2 and needle in res.stderr


def test_step_duration_beyond_the_longest_run_exits_2(tmp_path):
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}], {"step": {"overshoot_pct": 30, "duration": 1e9}})
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2 and "requirements.step.duration" in res.stderr and "Traceback" not in res.output


def test_design_that_cannot_be_met_names_the_file_and_the_controller(tmp_path):
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}, {"name": "fast", "method": "pi", "speed_bandwidth": 1e6}])
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert f"{path}: controllers[1]" in res.stderr


def test_step_run_beyond_the_simulator_caps_is_refused_before_designing(tmp_path):
    # 1e4 s at 1 ms is 1e7 samples, beyond the compiled engine's sample cap
    path = _design(tmp_path, [{"name": "pi", "method": "pi"}],
                   {"step": {"overshoot_pct": 30, "duration": 1e4}})
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert f"{path}: requirements.step.duration: controller 'pi'" in res.stderr


def test_every_design_is_checked_on_both_span_models_by_default(tmp_path):
    path = _design(tmp_path, [{"name": "lqr", "method": "lqr"}])
    doc = _strict(stdout_of(CliRunner().invoke(cli, ["check", str(path), "--format", "json"])))
    assert sorted((r["law"], r["transport"]) for r in doc["checks"]) == sorted(
        (law, tr) for law in ("neo-hookean", "hookean") for tr in ("mass-balance", "kinematic"))
    only = _design(tmp_path, [{"name": "lqr", "method": "lqr"}], {"transports": ["kinematic"]}, name="only.yaml")
    doc = _strict(stdout_of(CliRunner().invoke(cli, ["check", str(only), "--format", "json"])))
    assert {r["transport"] for r in doc["checks"]} == {"kinematic"}
    twice = _design(tmp_path, [{"name": "lqr", "method": "lqr"}], {"transports": ["kinematic", "kinematic"]},
                    name="twice.yaml")
    res = CliRunner().invoke(cli, ["check", str(twice)])
    assert res.exit_code == 2 and "requirements.transports: a span model is listed twice" in res.stderr
