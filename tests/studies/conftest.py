"""Fixtures of the studies tests: one quick report of the shipped film line, written once per
session and read by the report's tests (tests/studies/test_report*.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from tensionctl.cli import cli

OPP = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture(scope="session")
def quick_report(tmp_path_factory) -> Path:
    """The folder of ``tensionctl report designs/opp-film-4roll.yaml --quick``."""
    out = tmp_path_factory.mktemp("quick") / "report"
    res = CliRunner().invoke(cli, ["report", str(OPP), "-o", str(out), "--quick"])
    assert res.exit_code == 0, res.output
    return out
