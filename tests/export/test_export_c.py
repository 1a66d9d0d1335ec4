"""The generated C against ``Controller.step``: compiled with the system C compiler into a shared
library (``-std=c99 -pedantic -Wall -Wextra -Werror``), driven through ctypes with the same
random measurement sequences (radii across the schedules, kicks into the torque limits so the
anti-windup acts, a moving speed reference for the feed-forward), agreeing to 1e-12."""

from __future__ import annotations

import re

import numpy as np
import pytest

from exporting import CStep, compare, controller_cases
from tensionctl.export import export_controller


@pytest.mark.parametrize("make", controller_cases())
def test_c_step_equals_the_controllers_own(make, tmp_path):
    ctrl = make()
    res = export_controller(ctrl, "c", tmp_path)
    assert [p.name for p in res.files] == [f"{res.prefix}.h", f"{res.prefix}.c", f"{res.prefix}_params.yaml"]
    n_meas = len(ctrl.measurement_names) - 2
    step = CStep(tmp_path, res.prefix, n_meas, len(ctrl.reference_names), len(ctrl.input_names))
    saturated = compare(ctrl, step)
    assert 0 < saturated < 300  # the limits and the anti-windup were reached, and left


def test_c_init_clears_the_memory(tmp_path):
    ctrl = controller_cases()[0].values[0]()
    res = export_controller(ctrl, "c", tmp_path)
    step = CStep(tmp_path, res.prefix, len(ctrl.measurement_names) - 2, len(ctrl.reference_names),
                 len(ctrl.input_names))
    compare(ctrl, step, steps=50, seed=1)
    step._init(step.state)  # a second run from init must match a reset controller
    compare(ctrl, step, steps=50, seed=2)


def test_header_lists_the_signals_in_order_with_units(tmp_path):
    ctrl = controller_cases()[3].values[0]()  # the process line's PI: idlers, four tension zones
    res = export_controller(ctrl, "c", tmp_path, prefix="proc_pi")
    header = (tmp_path / "proc_pi.h").read_text()
    for arr, names in (("meas", ctrl.measurement_names[:-2]), ("ref", ctrl.reference_names),
                       ("radii", ctrl.measurement_names[-2:]), ("u", ctrl.input_names)):
        block = re.search(rf"\* {arr}\[{len(names)}\]:.*?\n((?: \*   \[\d+\].*\n)+)", header)
        assert block, arr
        listed = re.findall(r"\[(\d+)\] (\S+)\s+(\S+)", block.group(1))
        assert [n for _, n, _ in listed] == list(names)
        assert [int(k) for k, _, _ in listed] == list(range(len(names)))
        units = {"t": "N", "v": "m/s", "R": "m", "r": None, "u": "input"}
        for _, n, unit in listed:
            want = units[n[0]]
            assert want is None or unit == want, (n, unit)
    assert "void proc_pi_step(proc_pi_state *s, const double *meas, const double *ref, const double *radii, " \
           "double *u);" in header
    source = (tmp_path / "proc_pi.c").read_text()
    includes = re.findall(r"#include\s+(\S+)", source)
    assert includes == ["<math.h>", '"proc_pi.h"']
    assert "#include" not in header
    assert res.program.sample_time == ctrl.sample_time
    assert np.isfinite(ctrl.limits).all()
