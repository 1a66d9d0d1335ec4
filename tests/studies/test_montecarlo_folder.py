"""A finished sweep's folder used by other commands (tensionctl.studies.montecarlo_folder):
``tune --sweep DIR`` holds the sweep's worst points as envelope points (each the line of its
row's parameters, in the summary's order, invalid points skipped), ``report --sweep DIR`` adds
a section with the yield, the worst points, the rank correlations and the figures, both as the
folder's own files say; a folder of another file or of other parameters is refused (exit 2)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from lines import cli_runner, stderr_of, stdout_of
from tensionctl.cli import cli
from tensionctl.errors import LineFileError
from tensionctl.studies.montecarlo import load_sweep_design, run_sweep
from tensionctl.studies.montecarlo_folder import read_sweep_folder, sweep_section, worst_envelope_points
from tensionctl.studies.montecarlo_summary import worst_order
from tensionctl.studies.tune import tune_design_controller
from tensionctl.verify.envelope import envelope_from, envelope_points
from tensionctl.verify.uncertainty import apply_point

SHIPPED = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"
UNCERTAINTY = {"web": {"youngs_modulus": {"relative": 0.3}}, "speed": {"range": [0.5, 1.5]},
               "friction": {"relative": 0.5}, "rollers": {"unwind": {"radius": {"range": "core-to-full"}}}}


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory):
    """A design file with an uncertainty section and a finished 16-point sweep of it."""
    tmp = tmp_path_factory.mktemp("mc-folder")
    data = yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))
    data["uncertainty"] = UNCERTAINTY
    data["requirements"]["step"] = {"overshoot_pct": 6.0, "settling_time": 0.9}  # some points miss it
    data["controllers"] = [c for c in data["controllers"] if c["name"] == "pi"]  # a report of one controller
    path = tmp / "film-uncertain.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    folder = tmp / "sweep"
    run_sweep(load_sweep_design(path), "pi", folder, samples=16, seed=5, scenarios=("setpoint-step",), duration=1.5,
              chunk=8, workers=0)
    return path, folder


def test_the_worst_points_are_the_rows_lines_in_the_summarys_order(swept):
    path, folder = swept
    sd = load_sweep_design(path)
    sweep = read_sweep_folder(folder, sd)
    points = worst_envelope_points(sweep, sd, 4)
    assert len(points) == 4
    summary = json.loads((folder / "summary.json").read_text())
    order = worst_order(sweep.table, "setpoint-step.iae_total")
    assert [w["sample"] for w in summary["worst"]] == [int(sweep.table["sample"][i]) for i in order[:len(summary["worst"])]]
    names = [p["name"] for p in sweep.manifest["parameters"]]
    from tensionctl.verify.uncertainty import parameters, uncertainty_from

    params = parameters(uncertainty_from(sd.uncertainty, sd.design.line), sd.design.line)
    for p, i in zip(points, order):
        row = np.array([float(sweep.table[n][i]) for n in names])
        assert p.line == apply_point(sd.design.line, params, row)[0]
        assert p.speed == pytest.approx(row[names.index("speed")] / sd.design.line.speed, rel=1e-15)
        assert p.radii[0] == row[names.index("rollers.unwind.radius")]
    # a point whose line is invalid is skipped: mark the worst one invalid
    table = dict(sweep.table)
    table["status"] = np.array(["invalid" if k == order[0] else s for k, s in enumerate(table["status"])], object)
    fewer = worst_envelope_points(type(sweep)(sweep.folder, sweep.manifest, sweep.summary, table), sd, 2)
    assert [p.line for p in fewer] != [p.line for p in points[:2]]
    assert fewer[0].line == points[1].line


def test_tune_holds_them_as_envelope_points(swept):
    path, folder = swept
    sd = load_sweep_design(path)
    extra = worst_envelope_points(read_sweep_folder(folder, sd), sd, 3)
    base = len(envelope_points(sd.design.line, envelope_from(sd.design.envelope)))
    res = tune_design_controller(sd.design, "pi", max_evaluations=1, extra_points=extra)
    assert res.points == base + 3
    r = cli_runner().invoke(cli, ["tune", str(path), "--controller", "pi", "--sweep", str(folder), "--worst", "2",
                                  "--max-evaluations", "1", "--format", "json", "--quiet"])
    assert r.exit_code in (0, 1), stderr_of(r)
    assert json.loads(stdout_of(r))["envelope_points"] == base + 2


def test_the_report_section_says_what_the_folder_says(swept, tmp_path: Path):
    path, folder = swept
    sd = load_sweep_design(path)
    sweep = read_sweep_folder(folder, sd)
    md = "\n".join(sweep_section(sweep, tmp_path))
    s = sweep.summary
    assert f"**Yield {100 * s['yield']:.1f} %**" in md
    assert f"({s['meets_requirements']} of {s['samples']};" in md
    for w in s["worst"]:
        assert f"| {w['sample']} | {w['status']} |" in md
    for p in sweep.manifest["parameters"]:
        assert f"| {p['name']} | " in md
    for name in ("yield", "ecdf", "influence"):
        assert (tmp_path / f"montecarlo-{name}.png").read_bytes() == (folder / f"{name}.png").read_bytes()
        assert f"(montecarlo-{name}.png)" in md


def test_report_with_a_sweep(swept, tmp_path: Path):
    path, folder = swept
    r = cli_runner().invoke(cli, ["report", str(path), "-o", str(tmp_path / "rep"), "--quick", "--quiet",
                                  "--sweep", str(folder)])
    assert r.exit_code == 0, stderr_of(r)
    index = (tmp_path / "rep" / "index.md").read_text()
    assert "## Monte Carlo sweep: pi on 16 points" in index
    assert "montecarlo-yield.png" in (tmp_path / "rep" / "index.html").read_text()


def test_a_folder_of_another_file_or_not_a_sweep_is_refused(swept, tmp_path: Path):
    path, folder = swept
    sd = load_sweep_design(path)
    edited = tmp_path / "edited.yaml"
    edited.write_text(path.read_text() + "\n# an edit\n")
    with pytest.raises(LineFileError, match="design_sha256: the sweep is of another design file"):
        read_sweep_folder(folder, load_sweep_design(edited))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LineFileError, match="sweep.json: missing"):
        read_sweep_folder(empty, sd)
    for cmd in (["report", str(edited), "-o", str(tmp_path / "r"), "--sweep", str(folder)],
                ["tune", str(path), "--controller", "pi", "--sweep", str(empty)]):
        r = cli_runner().invoke(cli, cmd)
        assert r.exit_code == 2, (cmd, stdout_of(r))
        assert "sweep.json" in stderr_of(r)
    assert not (tmp_path / "r").exists()  # refused before anything was written
    # parameters that are no longer the file's uncertainty section's
    other = tmp_path / "other"
    shutil.copytree(folder, other)
    m = json.loads((other / "sweep.json").read_text())
    m["parameters"] = m["parameters"][:-1]
    (other / "sweep.json").write_text(json.dumps(m))
    with pytest.raises(LineFileError, match="parameters: the sweep varies"):
        worst_envelope_points(read_sweep_folder(other, sd), sd, 2)
