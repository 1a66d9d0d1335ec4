"""Studies: the jobs built on verification and analysis, which receive designed controllers.

* :mod:`.check`: the CI check of a design file against its ``requirements``;
* :mod:`.tune`: tuning a controller to those requirements over the envelope;
* :mod:`.robustness`: designed on each model form, run on each plant form;
* :mod:`.sweep`: margins against operating strain, designed on κ̄* and on κ̄;
* :mod:`.report`: the main job, one design file to a folder of tables, figures and runs;
* :mod:`.bench` (with :mod:`._corpus`, its generated lines): the benchmarks.

This layer sits above :mod:`tensionctl.verify` and :mod:`tensionctl.analysis` (the layering rule
of the README, enforced by ``tests/test_layering.py``).
"""

from .check import CHECK_HEADERS, CheckReport, CheckRow, check_design, check_file, check_table
from .report import make_report
from .robustness import FormCell, default_forms, form_matrix
from .sweep import DEFAULT_STRAINS, SweepPoint, line_at_strain, strain_sweep, sweep_figure
from .tune import DEFAULT_EVALUATIONS, TuneResult, controller_for, tune_controller, tune_design_controller

__all__ = ["CHECK_HEADERS", "CheckReport", "CheckRow", "DEFAULT_EVALUATIONS", "DEFAULT_STRAINS", "FormCell",
           "SweepPoint", "TuneResult", "check_design", "check_file", "check_table", "controller_for", "default_forms",
           "form_matrix", "line_at_strain", "make_report", "strain_sweep", "sweep_figure", "tune_controller",
           "tune_design_controller"]
