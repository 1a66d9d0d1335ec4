"""The generated Structured Text: parsed with blark (a TwinCAT IEC 61131-3 grammar), its
function block's inputs and outputs checked, and its statements, translated back to Python
line by line, run against ``Controller.step`` with the same sequences as the C code."""

from __future__ import annotations

import re

import numpy as np
import pytest

from exporting import STStep, compare, controller_cases
from tensionctl.export import export_controller

blark = pytest.importorskip("blark", reason="blark (test extra) parses the generated Structured Text")


def _declarations(text: str) -> dict[str, dict[str, str]]:
    """``{section: {name: type}}`` of the function block as blark reads it."""
    result = blark.parse_source_code(text)
    if result.exception is not None:
        raise AssertionError(f"blark refuses the generated code: {result.exception}")
    items = result.transform().items
    assert len(items) == 1
    fb = items[0]
    out: dict[str, dict[str, str]] = {}
    for block in fb.declarations:
        section = block.block_header
        if "CONSTANT" in str(getattr(block, "attrs", "") or ""):
            section += " CONSTANT"
        for decl in block.items:
            for v in decl.variables:
                out.setdefault(section, {})[str(v.variable.name)] = str(decl.init.full_type_name)
    return {"name": str(fb.name), **out}


def _parsed_cases() -> list:
    """blark's Earley parser takes about 4 s per block of this size: PI and both LQR structures on
    the film line, one of them in REAL."""
    cases = {p.id: p.values[0] for p in controller_cases()}
    return [pytest.param(cases[name], real, id=f"{name}-{real}")
            for name, real in (("opp-pi", "LREAL"), ("opp-lqr", "REAL"), ("opp-lqr-centralised", "LREAL"))]


def test_blark_refuses_broken_text():
    """The parser is a real check: a block with an unclosed IF is refused."""
    text = ("FUNCTION_BLOCK fb\nVAR\n    x : LREAL := 0.0;\nEND_VAR\n"
            "IF x > 0.0 THEN\n    x := 1.0;\nEND_FUNCTION_BLOCK\n")
    assert blark.parse_source_code(text).exception is not None
    assert blark.parse_source_code(text.replace("END_FUNCTION", "END_IF;\nEND_FUNCTION")).exception is None


@pytest.mark.parametrize("make,real", _parsed_cases())
def test_blark_parses_the_block_and_its_inputs_and_outputs(make, real, tmp_path):
    ctrl = make()
    res = export_controller(ctrl, "st", tmp_path, real_type=real)
    assert [p.name for p in res.files] == [f"{res.prefix}.st", f"{res.prefix}_params.yaml"]
    decl = _declarations(res.files[0].read_text())
    assert decl["name"] == res.prefix
    n_meas, n_ref, n_u = len(ctrl.measurement_names) - 2, len(ctrl.reference_names), len(ctrl.input_names)
    assert decl["VAR_INPUT"] == {"meas": f"ARRAY [0..{n_meas - 1}] OF {real}",
                                 "refs": f"ARRAY [0..{n_ref - 1}] OF {real}",
                                 "radii": f"ARRAY [0..1] OF {real}", "reset": "BOOL"}
    assert decl["VAR_OUTPUT"] == {"u": f"ARRAY [0..{n_u - 1}] OF {real}", "saturated": f"ARRAY [0..{n_u - 1}] OF BOOL"}
    state = decl["VAR"]
    assert state["started"] == "BOOL"
    integrators = [n for n in state if re.fullmatch(r"(It|Iv|z)_\d+", n)]
    assert integrators, state
    assert all(state[n] == real for n in integrators)
    assert all(t.endswith(f"OF {real}") for t in decl["VAR CONSTANT"].values())


@pytest.mark.parametrize("make", controller_cases())
def test_st_statements_equal_the_controllers_own(make, tmp_path):
    ctrl = make()
    res = export_controller(ctrl, "st", tmp_path)
    step = STStep(res.files[0].read_text())
    assert 0 < compare(ctrl, step) < 300


def test_st_reset_clears_the_memory(tmp_path):
    ctrl = controller_cases()[1].values[0]()
    step = STStep(export_controller(ctrl, "st", tmp_path).files[0].read_text())
    compare(ctrl, step, steps=50, seed=1)
    ctrl.reset()
    first = True

    def run(meas, ref, radii):
        nonlocal first
        out = step(meas, ref, radii, reset=first)
        first = False
        return out

    compare(ctrl, run, steps=50, seed=2)


def test_st_and_c_come_from_the_same_program(tmp_path):
    """Both formats print one intermediate form: the same constants, in the same order."""
    ctrl = controller_cases()[0].values[0]()
    c = export_controller(ctrl, "c", tmp_path / "c")
    st = export_controller(ctrl, "st", tmp_path / "st")
    c_consts = re.findall(r"static const double (\w+)\[(\d+)\] = \{(.*?)\};", c.files[1].read_text())
    st_consts = re.findall(r"^\s+(\w+) : ARRAY\[0\.\.(\d+)\] OF LREAL := \[(.*?)\];", st.files[0].read_text(), re.M)
    assert [n for n, _, _ in c_consts] == [n for n, _, _ in st_consts]
    for (_, nc, vc), (_, ns, vs) in zip(c_consts, st_consts):
        assert int(nc) == int(ns) + 1
        np.testing.assert_array_equal([float(x) for x in vc.split(",")], [float(x) for x in vs.split(",")])
