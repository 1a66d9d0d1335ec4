"""What a run's files say about its columns: units and the inputs' torque gains and limits in
the JSON metadata, the CSV headers unchanged (readers of ``time,t_s1,...`` keep working)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lines import FILM, build
from tensionctl import signals as sig
from tensionctl.design import PISettings, design_controller
from tensionctl.verify import Scenario, Step, simulate


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    line = build(FILM)
    ctrl = design_controller(PISettings(name="pi", schedule_points=1, torque_limits={"lead": 0.4}), line)
    res = simulate(line, ctrl, Scenario("small", 0.3, {"s1": (Step(0.1, 0.14),)}))
    folder = tmp_path_factory.mktemp("run")
    csv_path, json_path = res.save(folder)
    with csv_path.open() as fh:
        header = next(csv.reader(fh))
    return line, ctrl, res, header, json.loads(json_path.read_text())


def test_every_column_has_its_unit(saved):
    line, _, res, header, meta = saved
    assert header == ["time", *res.signals]  # the names alone, as before
    units = meta["units"]
    assert list(units) == header
    assert units["time"] == "s" and units["t_s1"] == "N" and units["r_t_s1"] == "N" and units["e_s1"] == "N"
    assert units["v_lead"] == "m/s" and units["r_v"] == "m/s" and units["R_unwind"] == "m" and units["u_lead"] == "1"


def test_inputs_carry_torque_gain_and_limit(saved):
    line, ctrl, res, _, meta = saved
    inputs = meta["inputs"]
    assert list(inputs) == list(ctrl.input_names)
    assert inputs["u_lead"] == {"roller": "lead", "torque_gain": 1.0, "limit": 0.4}  # FILM gives no torque_gain
    for name, info in inputs.items():
        k = ctrl.input_names.index(name)
        assert info["limit"] == ctrl.limits[k]
        assert info["torque_gain"] == line.rollers[line.roller_index(sig.signal(name).element)].torque_gain
        assert np.max(np.abs(res[name])) <= info["limit"] * (1 + 1e-12)  # the controller keeps to it


def test_the_compile_notice_sees_the_kernels_numba_cached(saved):
    """After a compiled PI run in this process, numba has written (or loaded) its cache: the
    notice's probe finds the index of the kernel that ran, so a second process says nothing."""
    from tensionctl import _kernels, progress

    _, _, res, _, _ = saved
    assert res.meta["engine"] == "compiled"
    assert _kernels.run_pi.signatures  # the kernel the run used
    assert progress._cached(_kernels.run_pi)
