"""Tuning to the requirements: the recipe falls short, the tuned controller meets every hard
goal over the envelope (re-checked by ``check`` on the design rebuilt from the settings tune
prints), deterministically; what cannot be met is reported with the goal that binds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from lines import stderr_of, stdout_of
from tensionctl import LineFileError
from tensionctl.cli import cli
from tensionctl.design.gains import design_controller, load_gains
from tensionctl.design.settings import load_design
from tensionctl.linefile import read_yaml
from tensionctl.studies.check import check_design, check_file
from tensionctl.studies.tune import tune_design_controller

ROOT = Path(__file__).resolve().parents[2]
OPP = ROOT / "designs" / "opp-film-4roll.yaml"

# the OPP film's PI keeps 54.5-59 deg over the roll: 62 deg needs tuning
REQ = {"phase_margin_deg": 62.0, "gain_margin_db": 6.0, "disk_margin": 0.1, "laws": ["neo-hookean"],
       "transports": ["mass-balance"]}


def _write(tmp_path, controllers, requirements=REQ, name="d.yaml"):
    data = read_yaml(OPP)
    data["controllers"] = controllers
    data["requirements"] = requirements
    data["envelope"] = {"radii": 3}
    data.pop("scenarios", None)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _gains(c):
    return np.array([[g.kp, g.ki] for z in c.zones for g in z.speed + (z.tension or ())])


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("tune"), [{"name": "pi", "method": "pi"}])
    return path, tune_design_controller(load_design(path), "pi", max_evaluations=80)


def test_recipe_falls_short_and_the_tuned_pi_meets_every_goal(tuned):
    path, res = tuned
    assert not check_file(path).passed  # the recipe
    assert res.recipe.value < 0 and res.recipe.what == "phase margin"
    assert res.met and res.worst.value >= 0 and res.multipliers
    # the settings tune prints rebuild the same controller, and check passes them on its own
    again = design_controller(res.settings, load_design(path).line)
    np.testing.assert_allclose(_gains(again), _gains(res.controller), rtol=1e-12)
    data = read_yaml(path)
    data["controllers"] = [res.settings.model_dump(mode="json", exclude_defaults=True) | {"name": "pi", "method": "pi"}]
    path2 = path.with_name("tuned.yaml")
    path2.write_text(yaml.safe_dump(data, sort_keys=False))
    rep = check_file(path2)
    assert rep.passed, [r.failures for r in rep.rows]
    assert min(r.phase_margin_deg for r in rep.rows) >= 62.0


def test_tuning_is_deterministic(tuned):
    path, res = tuned
    a = tune_design_controller(load_design(path), "pi", max_evaluations=15)
    b = tune_design_controller(load_design(path), "pi", max_evaluations=15)
    assert a.multipliers == b.multipliers and a.worst.value == b.worst.value and a.history == b.history


def test_tune_true_tunes_in_check_and_the_gain_file_records_it(tmp_path):
    path = _write(tmp_path, [{"name": "pi", "method": "pi", "tune": True, "tune_evaluations": 25}])
    rep = check_file(path)
    assert rep.passed and all(r.tuned for r in rep.rows)
    gains = tmp_path / "g.yaml"
    res = CliRunner().invoke(cli, ["design", str(path), "-o", str(gains)])
    assert res.exit_code == 0, res.output
    doc = yaml.safe_load(gains.read_text())
    tuning = doc["controllers"][0]["tuning"]
    assert tuning["met"] is True and tuning["envelope_points"] == 3 and tuning["tuned_worst"]["value"] >= 0
    assert check_file(path, gains=str(gains)).passed  # check --gains re-verifies the tuned gains
    assert load_gains(gains, load_design(path).line, "pi").name == "pi"


def test_cli_reports_what_cannot_be_met_and_still_writes_the_best(tmp_path):
    path = _write(tmp_path, [{"name": "pi", "method": "pi"}], dict(REQ, gain_margin_db=80.0))
    out = tmp_path / "best.yaml"
    res = CliRunner().invoke(cli, ["tune", str(path), "--controller", "pi", "--max-evaluations", "6", "-o", str(out)])
    assert res.exit_code == 1, res.output
    text = stdout_of(res)
    assert "NOT every hard goal met" in text and "gain margin" in text and "required 80" in text
    assert out.exists() and yaml.safe_load(out.read_text())["controllers"][0]["tuning"]["met"] is False
    res = CliRunner().invoke(cli, ["tune", str(path), "--controller", "pi", "--max-evaluations", "3", "--format", "json"])
    doc = json.loads(stdout_of(res))
    assert doc["met"] is False and doc["tuned_worst"]["goal"] == "gain margin" and doc["settings"]["method"] == "pi"


def test_bad_tune_input_exits_2(tmp_path):
    path = _write(tmp_path, [{"name": "pi", "method": "pi"}])
    res = CliRunner().invoke(cli, ["tune", str(path), "--controller", "nope"])
    assert res.exit_code == 2 and "nope" in stderr_of(res)
    bad = _write(tmp_path, [{"name": "pi", "method": "pi", "gain_scale": {"lead.kp_tension": 2.0}}], name="b.yaml")
    with pytest.raises(LineFileError) as err:
        load_design(bad)
    assert err.value.path == "controllers[0].gain_scale.lead.kp_tension" and "no tension loop" in str(err.value)
    bad = _write(tmp_path, [{"name": "pi", "method": "pi", "gain_scale": {"nozone.kp_speed": 2.0}}], name="c.yaml")
    with pytest.raises(LineFileError) as err:
        load_design(bad)
    assert "no zone 'nozone'" in str(err.value)


def test_the_shipped_foil_line_needs_its_tuning():
    """designs/foil-5span.yaml: the recipe PI (its gain_scale removed) falls short over the
    envelope; the tuned one in the file meets every requirement (CI's check holds it too)."""
    path = ROOT / "designs" / "foil-5span.yaml"
    design = load_design(path)
    tuned = check_design(design)
    assert tuned.passed, [r.failures for r in tuned.rows]
    pi = design.controller("pi")
    assert pi.gain_scale
    recipe = design.__class__(design.line, (pi.model_copy(update={"gain_scale": {}}),), design.requirements,
                              design.scenarios, design.source, design.envelope)
    rows = check_design(recipe).rows
    assert not any(r.passed for r in rows)
    assert any("unstable" in f for r in rows for f in r.failures)
