"""Model forms: a design made on another span model / roll equation (``controllers[].model``),
and ``check`` over the plant forms of ``requirements`` (``roll_equations``, ``models``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tensionctl import LineFileError
from tensionctl.analysis.loops import loop_report
from tensionctl.design.gains import design_controller, load_gains, write_gains
from tensionctl.design.settings import PISettings, LQRSettings, design_from_mapping, load_design
from tensionctl.forms import ModelForm
from tensionctl.line import RollEquation, Transport
from tensionctl.linefile import read_yaml
from tensionctl.materials import MaterialKind
from tensionctl.studies.check import check_design, check_file
from tensionctl.verify.scenarios import builtin_scenario
from tensionctl.verify.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]
WINDER = ROOT / "designs" / "winder-3motor.yaml"


def _data(**requirements):
    data = read_yaml(WINDER)
    data["line"]["transport"] = "mass-balance"
    data["line"]["roll_equation"] = "momentum"
    data["controllers"] = [{"name": "pi", "method": "pi"}]
    data["requirements"] = requirements
    return data


def _write(tmp_path, data, name="d.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _pi_gains(c):
    out = []
    for z in c.zones:
        for g in z.speed + (z.tension or ()):
            out += [g.kp, g.ki]
    return np.array(out, float)


@pytest.mark.parametrize("method", ["pi", "lqr"])
def test_design_on_another_form_is_the_design_of_that_line(method):
    """A design with ``model: {transport: kinematic, roll_equation: paper}`` on a mass-balance,
    momentum line is the same design as on the line written in that form, and it says so."""
    line = design_from_mapping(_data()).line
    other = line.replace(transport=Transport.KINEMATIC, roll_equation=RollEquation.PAPER)
    cls = PISettings if method == "pi" else LQRSettings
    s = cls(name="c", model={"transport": "kinematic", "roll_equation": "paper"})
    a = design_controller(s, line)
    b = design_controller(cls(name="c"), other)
    assert a.form == ModelForm(MaterialKind.NEO_HOOKEAN, Transport.KINEMATIC, RollEquation.PAPER)
    assert design_controller(cls(name="c"), line).form == ModelForm.of(line)
    # the same closed loop on the mass-balance plant (a second path to the same numbers)
    ra, rb = loop_report(a, line), loop_report(b, line)
    for x, y in zip(ra.actuators, rb.actuators):
        assert x.margins.phase_margin_deg == pytest.approx(y.margins.phase_margin_deg, rel=1e-9)
    # and a different design from the one on the line's own form (the option does something)
    own = loop_report(design_controller(cls(name="c"), line), line)
    pms = [x.margins.phase_margin_deg for x in own.actuators]
    assert not np.allclose(pms, [x.margins.phase_margin_deg for x in ra.actuators], rtol=1e-6)


def test_model_form_survives_a_gain_file(tmp_path):
    data = _data()
    data["controllers"] = [{"name": "pi", "method": "pi", "model": {"transport": "kinematic"}}]
    path = _write(tmp_path, data)
    design = load_design(path)
    c = design_controller(design.controllers[0], design.line)
    gains = write_gains([c], design.line, tmp_path / "g.yaml")
    back = load_gains(gains, design.line, "pi")
    assert back.form == c.form and back.form.transport is Transport.KINEMATIC
    np.testing.assert_allclose(_pi_gains(back), _pi_gains(c), rtol=1e-12)
    rep = check_file(path, gains=str(gains))
    assert rep.rows and all(r.design_form == c.form.label for r in rep.rows)


def test_roll_equations_and_models_choose_the_plant_forms(tmp_path):
    path = _write(tmp_path, _data(roll_equations=["momentum", "paper"], laws=["neo-hookean"]))
    rows = check_file(path).rows
    forms = [(r.law, r.transport, r.roll_equation) for r in rows]
    assert forms[0] == ("neo-hookean", "mass-balance", "momentum")  # the line's own form first
    assert sorted(forms) == sorted((("neo-hookean", t, e) for t in ("mass-balance", "kinematic")
                                    for e in ("momentum", "paper")))
    # the paper's roll equation is a different plant: its margins are not the momentum ones
    by = {(r.transport, r.roll_equation): r for r in rows}
    assert by["mass-balance", "paper"].phase_margin_deg != by["mass-balance", "momentum"].phase_margin_deg

    path = _write(tmp_path, _data(models=[{"transport": "kinematic"}, {"material": "hookean", "roll_equation": "paper"}]))
    rows = check_file(path).rows
    assert [(r.law, r.transport, r.roll_equation) for r in rows] == [
        ("neo-hookean", "kinematic", "momentum"), ("hookean", "mass-balance", "paper")]


@pytest.mark.parametrize("req,where,words", [
    ({"models": [{"transport": "kinematic"}], "laws": ["hookean"]}, "requirements.models", "not both"),
    ({"models": [{}, {"material": "neo-hookean"}]}, "requirements.models[1]", "listed twice"),
    ({"models": []}, "requirements.models", ""),
    ({"models": [{"transport": "kinematik"}]}, "requirements.models[0].transport", "kinematik"),
    ({"roll_equations": ["paper", "paper"]}, "requirements.roll_equations", "listed twice"),
    ({"roll_equations": ["newton"]}, "requirements.roll_equations[0]", "newton"),
])
def test_bad_plant_forms_are_refused_by_field(tmp_path, req, where, words):
    path = _write(tmp_path, _data(**req))
    with pytest.raises(LineFileError) as err:
        check_file(path)
    assert err.value.path == where and words in str(err.value)


def test_bad_design_model_is_refused_by_field(tmp_path):
    data = _data()
    data["controllers"] = [{"name": "pi", "method": "pi", "model": {"transport": "eulerian"}}]
    with pytest.raises(LineFileError) as err:
        load_design(_write(tmp_path, data))
    assert err.value.path == "controllers[0].model.transport"
    data["controllers"] = [{"name": "pi", "method": "pi", "model": {"material": "hookean"}}]
    with pytest.raises(LineFileError) as err:  # the law is the controller's `material`, not a model key
        load_design(_write(tmp_path, data))
    assert err.value.path.startswith("controllers[0].model")


def test_step_requirement_runs_on_every_plant_form(tmp_path):
    data = _data(laws=["neo-hookean"], step={"overshoot_pct": 1000.0, "duration": 2.0})
    data["envelope"] = {"radii": 1}  # the file's radii only: the step compared below is run there
    design = load_design(_write(tmp_path, data))
    rows = check_design(design).rows
    assert len(rows) == 2 and all(math.isfinite(r.overshoot_pct) for r in rows)
    kin = next(r for r in rows if r.transport == "kinematic")
    # the same number from a run made here on the kinematic plant
    c = design_controller(design.controllers[0], design.line)
    plant = design.line.replace(transport=Transport.KINEMATIC)
    res = simulate(plant, c, builtin_scenario("setpoint-step", plant, duration=2.0))
    assert kin.overshoot_pct == pytest.approx(max(m["overshoot_pct"] for m in res.metrics.values()), rel=1e-12)
