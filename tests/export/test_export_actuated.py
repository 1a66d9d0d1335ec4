"""Export of a line with an actuated carriage (issue 15's force input): the C, Structured Text
and FMU writers have no force input yet, so they refuse it with a clear error instead of writing
a step or a plant that would run it as a passive carriage."""

from __future__ import annotations

from pathlib import Path

import pytest

import tensionctl as tc
from tensionctl.export import export_controller
from tensionctl.export.build import ExportError, build_program
from tensionctl.export.fmu import export_fmu

ROOT = Path(__file__).resolve().parents[2]
ACTIVE = ROOT / "designs" / "opp-film-active-dancer.yaml"


@pytest.mark.parametrize("name", ["pi", "lqr"])
@pytest.mark.parametrize("fmt", ["c", "st"])
def test_controllers_of_an_actuated_line_are_refused_naming_the_force_input(tmp_path, name, fmt):
    design = tc.load_design(ACTIVE)
    ctrl = tc.design_controller(design.controller(name), design.line)
    with pytest.raises(ExportError) as err:
        build_program(ctrl)
    assert "u_dancer" in str(err.value) and "actuated carriage" in str(err.value)
    assert err.value.field == "line.carriages"
    with pytest.raises(ExportError):
        export_controller(ctrl, fmt, tmp_path)
    assert not any(tmp_path.iterdir())  # nothing written


def test_the_fmu_of_an_actuated_line_is_refused(tmp_path):
    with pytest.raises(ExportError, match="actuated carriage") as err:
        export_fmu(tc.load_design(ACTIVE).line, tmp_path / "a.fmu", binary=False)
    assert "dancer" in str(err.value) and err.value.field == "line.carriages"
    assert not (tmp_path / "a.fmu").exists()


def test_the_cli_says_why_and_fails(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "tensionctl.cli", "export", str(ACTIVE), "--controller", "pi",
                           "--format", "c", "--output", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "actuated carriage" in proc.stderr and "u_dancer" in proc.stderr
