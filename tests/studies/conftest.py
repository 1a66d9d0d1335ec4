"""Fixtures of the studies tests: one quick report of the shipped film line, written once per
test run and read by the report's tests (tests/studies/test_report*.py).

Under pytest-xdist every worker is its own process: the report is written into the folder the
workers share (the parent of each worker's base temporary folder), under a file lock, by the
first worker that needs it; the others wait for it and read it (the xdist documentation's
pattern for session data, with the standard library's ``fcntl.flock``)."""

from __future__ import annotations

import fcntl
from pathlib import Path

import pytest
from click.testing import CliRunner

from tensionctl.cli import cli

OPP = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture(scope="session")
def quick_report(tmp_path_factory, request) -> Path:
    """The folder of ``tensionctl report designs/opp-film-4roll.yaml --quick``."""
    root = tmp_path_factory.getbasetemp()
    if hasattr(request.config, "workerinput"):  # an xdist worker: the folder all workers share
        root = root.parent
    out = root / "quick-report"
    with open(root / "quick-report.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (out / "index.html").exists():
                res = CliRunner().invoke(cli, ["report", str(OPP), "-o", str(out), "--quick"])
                assert res.exit_code == 0, res.output
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return out
