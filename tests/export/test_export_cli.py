"""``tensionctl export`` and the API around it: files written, the gain-file path, the refusals
(MPC, continuous designs, bad options) and the drive parameter list."""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from exporting import DESIGNS
from lines import FILM, cli_runner, stderr_of, stdout_of
from tensionctl.cli import cli
from tensionctl.design import design_controller, load_design
from tensionctl.design.base import DesignError
from tensionctl.export import ExportError, default_prefix, export_controller

OPP = str(DESIGNS / "opp-film-4roll.yaml")


def _run(*args: str):
    return cli_runner().invoke(cli, list(args))


@pytest.mark.parametrize("fmt,names", [("c", ["tc_lqr.h", "tc_lqr.c", "tc_lqr_params.yaml"]),
                                       ("st", ["tc_lqr.st", "tc_lqr_params.yaml"])])
def test_export_writes_the_code_and_the_parameter_list(fmt, names, tmp_path):
    out = tmp_path / "new" / "folder"
    res = _run("export", OPP, "--controller", "lqr", "--format", fmt, "-o", str(out))
    assert res.exit_code == 0, stderr_of(res)
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    assert stdout_of(res).splitlines() == [f"wrote {out / n}" for n in names]


@pytest.mark.parametrize("name", ["pi", "lqr"])
def test_export_from_a_gain_file_writes_the_same_code(name, tmp_path):
    gains = tmp_path / "gains.yaml"
    assert _run("design", OPP, "--controller", name, "-o", str(gains)).exit_code == 0
    for fmt in ("c", "st"):
        a, b = tmp_path / f"design-{fmt}", tmp_path / f"gains-{fmt}"
        assert _run("export", OPP, "--controller", name, "--format", fmt, "-o", str(a)).exit_code == 0
        res = _run("export", OPP, "--controller", name, "--format", fmt, "--gains", str(gains), "-o", str(b))
        assert res.exit_code == 0, stderr_of(res)
        for f in a.iterdir():
            assert (b / f.name).read_text() == f.read_text(), f.name


def test_mpc_exports_from_the_cli(tmp_path):
    """An MPC exports as C and ST; the code says what the step solves and its cap."""
    for fmt, names in (("c", ["tc_mpc.h", "tc_mpc.c", "tc_mpc_params.yaml"]), ("st", ["tc_mpc.st", "tc_mpc_params.yaml"])):
        out = tmp_path / fmt
        res = _run("export", OPP, "--controller", "mpc", "--format", fmt, "--qp-iterations", "50", "-o", str(out))
        assert res.exit_code == 0, stderr_of(res)
        assert sorted(p.name for p in out.iterdir()) == sorted(names)
        code = (out / names[0]).read_text()
        assert "dual active-set method" in code and "at most 50 active-set changes per step" in code
        params = yaml.safe_load((out / "tc_mpc_params.yaml").read_text())
        assert params["method"] == "mpc" and params["mpc"]["horizon"] == 20


def test_mpc_from_a_gain_file_is_the_design_files_mpc(tmp_path):
    """A gain file holds an MPC's settings (its guarded input-change weight among them), from
    which load_gains rebuilds the same controller: the code exported from it is the code exported
    from the design file, byte for byte."""
    gains = tmp_path / "gains.yaml"
    assert _run("design", OPP, "--controller", "mpc", "-o", str(gains)).exit_code == 0
    a, b = tmp_path / "from-gains", tmp_path / "from-design"
    res = _run("export", OPP, "--controller", "mpc", "--format", "c", "--gains", str(gains), "-o", str(a))
    assert res.exit_code == 0, stderr_of(res)
    assert _run("export", OPP, "--controller", "mpc", "--format", "c", "-o", str(b)).exit_code == 0
    names = sorted(p.name for p in b.iterdir())
    assert sorted(p.name for p in a.iterdir()) == names and names
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n


@pytest.mark.parametrize("args,message", [
    (["--controller", "pi", "--qp-iterations", "10"], "applies to an MPC only (controller 'pi' is pi)"),
    (["--controller", "mpc", "--qp-iterations", "0"], "0 is not in the range"),
    (["--controller", "mpc", "--format", "st", "--real-type", "REAL"], "an MPC exports in LREAL only"),
])
def test_mpc_option_misuse_is_refused(args, message, tmp_path):
    fmt = [] if "--format" in args else ["--format", "c"]
    res = _run("export", OPP, *fmt, "-o", str(tmp_path / "o"), *args)
    assert res.exit_code == 2 and message in stderr_of(res), stderr_of(res)
    assert not (tmp_path / "o").exists()


def test_mpc_with_osqp_refused_by_the_api(tmp_path):
    """The exported step solves the condensed QP of solver: daqp; an OSQP design is refused."""
    design = load_design(OPP)
    settings = design.controller("mpc").model_copy(update={"solver": "osqp"})
    mpc = design_controller(settings, design.line)
    with pytest.raises(ExportError, match="set solver: daqp") as info:
        export_controller(mpc, "st", tmp_path / "x")
    assert isinstance(info.value, DesignError) and info.value.field == "solver"
    assert not (tmp_path / "x").exists()
    pi = design_controller(design.controller("pi"), design.line)
    with pytest.raises(ValueError, match="applies to an MPC only"):
        export_controller(pi, "c", tmp_path / "y", qp_iterations=5)
    daqp = design_controller(design.controller("mpc"), design.line)
    with pytest.raises(ValueError, match="LREAL only"):
        export_controller(daqp, "st", tmp_path / "z", real_type="REAL")
    assert not (tmp_path / "y").exists() and not (tmp_path / "z").exists()


def test_continuous_design_refused_before_designing(tmp_path):
    data = {"line": copy.deepcopy(FILM), "controllers": [{"name": "cont", "method": "pi", "sample_time": None}]}
    file = tmp_path / "cont.yaml"
    file.write_text(yaml.safe_dump(data))
    res = _run("export", str(file), "--controller", "cont", "--format", "c", "-o", str(tmp_path / "o"))
    assert res.exit_code == 2
    assert stderr_of(res).startswith(f"error: {file}: controllers[0].sample_time: controller 'cont': a continuous "
                                     "design cannot be exported")


@pytest.mark.parametrize("args,message", [
    (["--format", "c", "--real-type", "REAL"], "--real-type: applies to --format st only"),
    (["--format", "st", "--prefix", "9lives"], "must start with a letter"),
    (["--format", "st", "--prefix", "a__b"], "single underscores"),
    (["--format", "fmi"], "'fmi' is not one of 'c', 'st', 'fmu'"),
    (["--format", "fmu", "--prefix", "x"], "applies to --format c and st only"),
    (["--format", "c", "--controller", "nope"], "no controller 'nope'"),
])
def test_bad_options_are_refused(args, message, tmp_path):
    argv = ["export", OPP, "-o", str(tmp_path / "o")] + args
    if "--controller" not in args:
        argv += ["--controller", "pi"]
    res = _run(*argv)
    assert res.exit_code == 2
    assert message in stderr_of(res)
    assert not (tmp_path / "o").exists()


def test_gain_file_of_another_line_is_refused(tmp_path):
    gains = tmp_path / "gains.yaml"
    assert _run("design", OPP, "--controller", "pi", "-o", str(gains)).exit_code == 0
    other = str(DESIGNS / "winder-3motor.yaml")
    res = _run("export", other, "--controller", "pi", "--format", "c", "--gains", str(gains), "-o", str(tmp_path / "o"))
    assert res.exit_code == 2
    assert stderr_of(res).startswith(f"error: {gains}")


def test_default_prefix():
    assert default_prefix("pi-hookean") == "tc_pi_hookean"
    assert default_prefix("2--zones__x") == "tc_2_zones_x"


def test_drive_parameters_pi(tmp_path):
    design = load_design(DESIGNS / "process-line-6span.yaml")
    ctrl = design_controller(design.controller("pi"), design.line)
    res = export_controller(ctrl, "c", tmp_path)
    doc = yaml.safe_load(res.files[-1].read_text())
    assert doc["controller"] == "pi" and doc["generated_code"] == [f"{res.prefix}.h", f"{res.prefix}.c"]
    assert "rated" in doc["per_unit"]
    for zone, loops in zip(ctrl.zones, doc["pi_loops"]):
        eta = design.line.rollers[design.line.roller_index(zone.roller)].torque_gain
        kp = np.array([g.kp for g in zone.speed])
        ki = np.array([g.ki for g in zone.speed])
        np.testing.assert_allclose(loops["speed_loop"]["Tn_s"], kp / ki, rtol=1e-15)
        np.testing.assert_allclose(loops["speed_loop"]["Kp_drive_Nm_per_rad_s"], eta * kp * zone.radii, rtol=1e-15)
        if zone.tension is not None:
            kpt = np.array([g.kp for g in zone.tension])
            kit = np.array([g.ki for g in zone.tension])
            np.testing.assert_allclose(loops["tension_loop"]["Tn_s"], kpt / kit, rtol=1e-15)
            assert loops["load_cell"] == f"t_{zone.load_cell}"
    _check_feedforward(ctrl, doc)


@pytest.mark.parametrize("file", ["winder-3motor.yaml", "opp-film-4roll.yaml"])
def test_drive_parameters_feedforward_parts_add_up(file, tmp_path):
    design = load_design(DESIGNS / file)
    line = design.line.replace(roll_equation="paper") if file.startswith("winder") else design.line
    ctrl = design_controller(design.controller("lqr"), line)
    doc = yaml.safe_load(export_controller(ctrl, "st", tmp_path).files[-1].read_text())
    _check_feedforward(ctrl, doc)


def _check_feedforward(ctrl, doc) -> None:
    """The named torques at the operating point add up to the feed-forward's input there."""
    line = ctrl.line
    R0, Rn = line.rollers[0].radius, line.rollers[-1].radius
    r = ctrl.references_at_operating_point()
    want = ctrl.ff(r[:-1], r[-1], 0.0, R0, Rn)
    ff = doc["feedforward"]
    assert [e["input"] for e in ff["rollers"]] == list(ctrl.input_names)
    for entry, u in zip(ff["rollers"], want):
        parts = (entry["friction_compensation_Nm"]["at_operating_point"]
                 + entry["tension_torque_Nm"]["at_operating_point"]
                 + entry.get("winding_term_Nm", {}).get("at_operating_point", 0.0))
        assert parts == pytest.approx(entry["total_at_operating_point_Nm"], rel=1e-14)
        assert entry["input_at_operating_point"] == pytest.approx(u, rel=1e-12, abs=1e-12 * np.abs(ctrl.limits).max())
        assert "J(R) * a / R" in entry["inertia_compensation_Nm"]["formula"]
    np.testing.assert_allclose(list(ff["steady_inputs"].values()), ctrl.u0, rtol=1e-15)


def test_export_result_lists_written_files(tmp_path):
    design = load_design(OPP)
    ctrl = design_controller(design.controller("pi"), design.line)
    res = export_controller(ctrl, "st", tmp_path, prefix="FB_Tension", real_type="REAL")
    assert res.files == (tmp_path / "FB_Tension.st", tmp_path / "FB_Tension_params.yaml")
    assert all(Path(p).is_file() for p in res.files)
    assert "FUNCTION_BLOCK FB_Tension" in res.files[0].read_text()
    with pytest.raises(ValueError, match="format must be one of c, st"):
        export_controller(ctrl, "fmi", tmp_path)


def test_export_runs_without_runtime_warnings(tmp_path):
    for name in ("pi", "lqr"):
        for fmt in ("c", "st"):
            with warnings.catch_warnings():
                warnings.simplefilter("error", RuntimeWarning)
                res = _run("export", OPP, "--controller", name, "--format", fmt, "-o", str(tmp_path / f"{name}-{fmt}"))
            assert res.exit_code == 0, stderr_of(res)
            assert "Warning" not in stderr_of(res)
