"""The main job end to end (quick mode) and the figure commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from tensionctl.cli import cli
from tensionctl.design import load_gains
from tensionctl import load_line

ROOT = Path(__file__).resolve().parents[2]
OPP = ROOT / "designs" / "opp-film-4roll.yaml"
PNG = b"\x89PNG\r\n\x1a\n"


def test_report_quick(quick_report):
    out = quick_report
    index = (out / "index.md").read_text()
    for section in ("## Linear model", "## Controllers", "## Stability and margins", "## Loops at each actuator",
                    "## Nonlinear verification", "## Strain sweep", "## What the metrics mean"):
        assert section in index
    for fig in ("kappa.png", "bode.png", "nyquist.png", "gang.png", "step.png", "sweep.png"):
        assert (out / fig).read_bytes()[:8] == PNG and f"({fig})" in index
    for name in ("pi", "lqr", "mpc"):
        assert (out / "runs" / f"default-{name}.csv").exists() and (out / "runs" / f"noisy-step-{name}.csv").exists()
    line = load_line(OPP)
    assert load_gains(out / "gains.yaml", line, "lqr").name == "lqr"
    assert "FAIL" not in index
    assert yaml.safe_load((out / "gains.yaml").read_text())["schema_version"] == 1
    # every JSON file is strict JSON (null for a non-finite number, never NaN or Infinity)
    found = sorted(out.rglob("*.json"))
    assert {"margins.json", "linear_exact.json", "default-pi.json"} <= {f.name for f in found}
    for f in found:
        json.loads(f.read_text(), parse_constant=lambda name: pytest.fail(f"{f.name}: {name} is not strict JSON"))
    # design form x plant form: each method's first controller, 4 x 4 cells; the cell designed and
    # run on the line's own form is the check of that controller (two paths to the same margins)
    assert "## Model-form robustness" in index
    cells = json.loads((out / "forms.json").read_text())
    assert sorted({c["controller"] for c in cells}) == ["lqr", "mpc", "pi"] and len(cells) == 3 * 16
    checked = {(r["controller"], r["law"], r["transport"]): r for r in json.loads((out / "margins.json").read_text())}
    own = {"material": line.web.material.value, "transport": line.transport.value,
           "roll_equation": line.roll_equation.value}
    compared = 0
    for c in cells:
        if c["design"] == own:  # designed as the check designs them; on every plant form the check holds
            row = checked[c["controller"], c["plant"]["material"], c["plant"]["transport"]]
            at_file_radii = row["envelope"][0] if row["envelope"] else row  # the cells are at the file's radii
            assert c["phase_margin_deg"] == pytest.approx(at_file_radii["phase_margin_deg"], rel=1e-9)
            assert c["gain_margin_db"] == pytest.approx(at_file_radii["gain_margin_db"], rel=1e-9)
            compared += 1
    assert compared == 3 * 4


def test_bode_and_step_commands(tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli, ["bode", str(OPP), "--controller", "pi", "--controller", "lqr", "-o", str(tmp_path / "b.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "b.png").read_bytes()[:8] == PNG
    res = runner.invoke(cli, ["step", str(OPP), "--controller", "lqr", "--duration", "1.5", "-o", str(tmp_path / "s.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "s.png").read_bytes()[:8] == PNG
    res = runner.invoke(cli, ["bode", str(OPP), "--controller", "nope", "-o", str(tmp_path / "x.png")])
    assert res.exit_code == 2


def test_report_needs_controllers(tmp_path):
    data = yaml.safe_load(OPP.read_text())
    data.pop("controllers")
    data.pop("requirements")
    path = tmp_path / "bare.yaml"
    path.write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(cli, ["report", str(path), "-o", str(tmp_path / "r")])
    assert res.exit_code == 2 and "no controllers" in res.stderr


def test_report_shows_recipe_against_tuned_over_the_envelope(tmp_path):
    """The foil line's PI carries a tuned gain_scale: the report holds the margins over the roll
    and a recipe-against-tuned section (table, margins against radius, Bode, steps)."""
    out = tmp_path / "report"
    res = CliRunner().invoke(cli, ["report", str(ROOT / "designs" / "foil-5span.yaml"), "-o", str(out), "--quick"])
    assert res.exit_code == 0, res.output
    index = (out / "index.md").read_text()
    assert "## Margins over the operating envelope" in index and "### pi: recipe against tuned" in index
    for fig in ("envelope.png", "tuning-pi.png", "tuning-pi-bode.png", "tuning-pi-step.png"):
        assert (out / fig).read_bytes()[:8] == PNG and f"({fig})" in index
    table = index.split("### pi: recipe against tuned")[1]
    assert "| recipe | NO |" in table and "| tuned | yes |" in table
