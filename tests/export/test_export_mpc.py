"""The exported MPC step (its condensed QP solved by the generated dual active-set method) against
``MPCController.step`` (the same QP solved by DAQP or the controller's active-set test).

The C is compiled (``-std=c99 -pedantic -Wall -Wextra -Werror``) and driven through ctypes; the
Structured Text is translated back to Python line by line (as the other controllers' ST is) and
its statements parsed by blark.  The sequences move the tension setpoints far up and down, kick
the measured tensions far out of their band and step the line speed, so that torque limits
and soft bands bind (counted on the controller's own solution, not assumed).

Tolerance: the first move agrees to 1e-9 of the torque limit, not 1e-12 as the straight-line
steps do.  Both sides solve the same strictly convex QP exactly, but by different sequences of
factorisations (DAQP's LDL' of the active set against Givens-updated ``J = L⁻ᵀ Q`` here, or the
controller's precomputed ``W_SS⁻¹``), and both accept a constraint violated by up to their primal
tolerance (DAQP 1e-9, this code 1e-10): their answers differ by rounding amplified by the
active set's conditioning, and the worst difference measured is printed by each test.
"""

from __future__ import annotations

import ctypes
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from exporting import DAMPED_WEB, DESIGNS, CStep, STStep
from lines import FILM, build
from tensionctl.design import MPCSettings, design_controller, load_design
from tensionctl.design.base import Controller
from tensionctl.export import build_program, export_controller
from tensionctl.export import ir
from tensionctl.export.c import c_sources
from tensionctl.export.mpc import QPStatus
from tensionctl.studies.bench import generated_line

TOL = 1e-9  # of the torque limit; see the module docstring


def _shipped(file: str):
    def make() -> Controller:
        design = load_design(DESIGNS / file)
        return design_controller(design.controller("mpc"), design.line)
    return make


def _generated() -> Controller:
    return design_controller(MPCSettings(name="mpc-gen", sample_time=0.01, horizon=10, input_rate_weight=1.0,
                                         disturbance_gain=0.2), generated_line(5))


def _dancer() -> Controller:
    design = load_design(DESIGNS / "opp-film-dancer.yaml")
    return design_controller(MPCSettings(name="mpc-dancer", sample_time=0.01, horizon=10, input_rate_weight=1.0,
                                         disturbance_gain=0.2), design.line)


def _damped() -> Controller:
    """A damped web (the measurement map C_y^-1 to the state) and a model never re-linearised
    (the radii unused by the code)."""
    return design_controller(MPCSettings(name="mpc-damped", sample_time=0.01, horizon=10, input_rate_weight=1.0,
                                         relinearise=None), build(FILM, web=DAMPED_WEB))


CASES = [pytest.param(_shipped("opp-film-4roll.yaml"), id="opp-film-4roll"),
         pytest.param(_shipped("winder-3motor.yaml"), id="winder-3motor"),
         pytest.param(_shipped("process-line-6span.yaml"), id="process-line-6span"),
         pytest.param(_generated, id="generated-5"),
         pytest.param(_dancer, id="opp-film-dancer"),
         pytest.param(_damped, id="film-damped")]
CASE = {p.id: p.values[0] for p in CASES}


def sequence(ctrl: Controller, steps: int = 240, seed: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    """Measurements (radii last, held at the design radii: the exported model does not
    re-linearise) and references: noise around the operating point, then per 80 steps the
    tension setpoints at 2.5 times theirs (the inputs run into their limits), the measured
    tensions kicked to 4 times their operating values (far past the band), a carriage's
    position to 0.97 of its half-stroke (past its stroke band), the line speed up by 30 %, the
    setpoints at 0.3 times theirs; a carriage's position setpoint moves by a tenth of its
    half-stroke."""
    rng = np.random.default_rng(seed)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    tension = np.array([n.startswith("t_") for n in ctrl.measurement_names[:-2]])
    position = np.array([n.startswith("x_") for n in ctrl.measurement_names[:-2]])
    r_tension = np.array([n.startswith("r_t") for n in ctrl.reference_names])
    r_position = np.array([n.startswith("r_x") for n in ctrl.reference_names])
    half = {c.name: 0.5 * (c.stroke[1] - c.stroke[0]) for c in ctrl.line.carriages}
    out = []
    for k in range(steps):
        y, r = y0.copy(), r0.copy()
        y[:-2] = y0[:-2] * (1 + 0.01 * rng.standard_normal(len(y0) - 2))
        for i, n in enumerate(ctrl.measurement_names[:-2]):
            if position[i]:
                y[i] = y0[i] + 0.02 * half[n[2:]] * rng.standard_normal()
        phase = k % 80
        if 10 <= phase < 30:
            r[r_tension] = 2.5 * r0[r_tension]
            for i, n in enumerate(ctrl.reference_names):
                if r_position[i]:
                    r[i] = r0[i] + 0.1 * half[n[4:]]
        if 30 <= phase < 36:
            y[:-2][tension] = 4.0 * y0[:-2][tension]
        if 36 <= phase < 40:  # a carriage measured near its end stop, past its stroke band
            y[:-2][position] = [y0[i] + 0.97 * half[n[2:]] for i, n in enumerate(ctrl.measurement_names[:-2])
                                if position[i]]
        if 50 <= phase < 60:
            r[-1] = 1.3 * r0[-1]
        if 60 <= phase < 70:
            r[r_tension] = 0.3 * r0[r_tension]
        out.append((y, r))
    return out


def _binding(ctrl) -> tuple[bool, bool, bool]:
    """Whether the controller's last solution has a first move at a torque limit, a soft band
    active (a band constraint at equality or a slack above zero), and a carriage's stroke band
    active."""
    qp, sol = ctrl.qp, ctrl._solution
    m, nU = ctrl.m, ctrl.qp.N * ctrl.m
    z = sol.z
    at_limit = bool(np.any(np.abs(z[:m] - qp.z_hi[:m]) < 1e-9) or np.any(np.abs(z[:m] - qp.z_lo[:m]) < 1e-9))
    X, E = qp.states(sol.p, z), np.tile(z[nU:], qp.N)
    active = (np.abs(X + E - qp.band_lo) < 1e-9) | (np.abs(X - E - qp.band_hi) < 1e-9) | (E > 1e-9)
    stroke = np.tile([name.startswith("x_") for name in ctrl.measurement_names[:-2]], qp.N)
    return at_limit, bool(active.any()), bool(active[stroke].any())


def drive(ctrl, run, steps: int = 240, seed: int = 3, fields=None) -> dict:
    """Drive ``ctrl.step`` and ``run(meas, ref, radii) -> (u, saturated)`` alike; returns the
    worst difference (fraction of the torque limit) and how often limits and bands bound."""
    ctrl.reset()
    worst, limits, bands, strokes = 0.0, 0, 0, 0
    for k, (y, r) in enumerate(sequence(ctrl, steps, seed)):
        want = ctrl.step(y, r)
        assert ctrl.info.status == "solved", (k, ctrl.info.status)
        u, sat = run(y[:-2], r, y[-2:])
        err = np.abs(u - want) / ctrl.limits
        worst = max(worst, float(err.max()))
        if fields is not None:
            status = fields("qp_status")
            assert status == QPStatus.SOLVED, f"step {k}: qp_status {status}"
        assert err.max() <= TOL, f"step {k}: first move differs by {err.max():.3g} of the limit"
        # the saturated flags agree where the unclipped move is not at its limit to rounding
        clear = np.abs(np.abs(want) - ctrl.limits) > TOL * ctrl.limits
        got = np.array([n in ctrl.info.saturated for n in ctrl.input_names])
        assert np.array_equal(sat[clear], got[clear]), (k, sat, got)
        at_limit, band, stroke = _binding(ctrl)
        limits += at_limit
        bands += band
        strokes += stroke
    return {"worst": worst, "limits": limits, "bands": bands, "strokes": strokes}


def _c_step(ctrl, folder: Path, **kw) -> CStep:
    """The compiled step, its state struct filled with garbage (0xA5 bytes, NaN as doubles) before
    init: a step that read a work array before writing it would show."""
    res = export_controller(ctrl, "c", folder, **kw)
    step = CStep(folder, res.prefix, len(ctrl.measurement_names) - 2, len(ctrl.reference_names),
                 len(ctrl.input_names))
    ctypes.memset(step.state, 0xA5, len(step.state))
    step._init(step.state)
    return step


@pytest.mark.parametrize("make", CASES)
def test_c_mpc_step_equals_the_controllers_own(make, tmp_path):
    ctrl = make()
    step = _c_step(ctrl, tmp_path)
    got = drive(ctrl, step, fields=step.field)
    print(f"{ctrl.line.name}/{ctrl.name}: worst first-move difference {got['worst']:.3g} of the torque limit; "
          f"torque limit bound in {got['limits']}, a band in {got['bands']} (a stroke band in {got['strokes']}) "
          "of 240 steps")
    assert got["limits"] >= 10 and got["bands"] >= 10, got  # the sequence made both bind
    assert got["strokes"] >= (5 if ctrl.line.carriages else 0), got  # and a carriage's stroke band


def test_model_stale_says_when_a_radius_moved(tmp_path):
    """model_stale is TRUE exactly where the controller would re-linearise (a radius moved past
    relinearise of its core-to-full range); without relinearise the code reads no radius."""
    ctrl = CASE["opp-film-4roll"]()
    step = _c_step(ctrl, tmp_path / "a")
    y, r = sequence(ctrl, steps=1)[0]
    tol = ctrl._radius_tol[0]
    for dR, stale in ((0.0, 0), (0.5 * tol, 0), (1.5 * tol, 1), (-1.5 * tol, 1)):
        radii = y[-2:] + np.array([dR, 0.0])
        step(y[:-2], r, radii)
        assert step.field("model_stale") == stale, dR
        assert ctrl._radii_moved(*radii) == bool(stale)
    damped = CASE["film-damped"]()
    export_controller(damped, "c", tmp_path / "b")
    assert "(void)radii;" in (tmp_path / "b" / "tc_mpc_damped.c").read_text()
    assert "MMAP" in (tmp_path / "b" / "tc_mpc_damped.c").read_text()


def test_c_mpc_init_clears_the_memory(tmp_path):
    ctrl = CASE["opp-film-4roll"]()
    step = _c_step(ctrl, tmp_path)
    drive(ctrl, step, steps=40, seed=1)
    step._init(step.state)
    drive(ctrl, step, steps=40, seed=2)


def test_iteration_cap_holds_the_last_input(tmp_path):
    """With a cap of 8 active-set changes (uncapped, this sequence needs up to 35) the steps that
    need more say so (qp_status 2, qp_iter 8), hold the last applied input and leave no warm
    start; the others report solved within the cap."""
    ctrl = CASE["opp-film-4roll"]()
    step = _c_step(ctrl, tmp_path, qp_iterations=8)
    assert "at most 8 active-set changes per step" in (tmp_path / "tc_mpc.h").read_text()
    capped = solved = 0
    last = ctrl.u0.copy()
    ctrl.reset()
    for y, r in sequence(ctrl, steps=240):
        u, _ = step(y[:-2], r, y[-2:])
        if step.field("qp_status") == QPStatus.CAPPED:
            capped += 1
            assert step.field("qp_iter") == 8 and step.field("nws") == 0
            np.testing.assert_array_equal(u, last)
        else:
            assert step.field("qp_status") == QPStatus.SOLVED and step.field("qp_iter") <= 8
            solved += 1
        last = u
    assert capped >= 5 and solved >= 5, (capped, solved)


def _mutated(program: ir.StepProgram, drop) -> ir.StepProgram:
    """``program`` without the statements for which ``drop(stmt)`` is true (at any depth)."""
    def walk(body) -> tuple:
        out = []
        for s in body:
            if drop(s):
                continue
            if isinstance(s, ir.If):
                s = ir.If(tuple((c, walk(b)) for c, b in s.branches), walk(s.orelse))
            elif isinstance(s, ir.For):
                s = ir.For(s.var, s.start, s.stop, walk(s.body))
            out.append(s)
        return tuple(out)
    return dataclasses.replace(program, body=walk(program.body))


def _picks(offset: int):
    """The selection of constraint ``ia + offset`` as the most violated one."""
    def match(s) -> bool:
        return (isinstance(s, ir.If) and len(s.branches) == 1 and any(
            isinstance(a, ir.Assign) and a.target.var.name == "ip" and isinstance(a.value, ir.Bin)
            and isinstance(a.value.right, ir.Int) and a.value.right.value == offset for a in s.branches[0][1]))
    return match


def _givens_of_drop(s) -> bool:
    """The rotation that restores R's triangle after a constraint is dropped."""
    return (isinstance(s, ir.If) and isinstance(s.branches[0][0], ir.Cmp) and s.branches[0][0].op == "!="
            and isinstance(s.branches[0][0].left, ir.Ref) and s.branches[0][0].left.var.name == "gy")


@pytest.mark.parametrize("what", ["upper band ignored", "no re-triangularisation after a drop"])
def test_a_wrong_active_set_update_is_caught(what, tmp_path):
    """The comparison is a real check: the same program without one kind of constraint in the
    selection, or without the Givens rotations of a drop, disagrees with the controller."""
    ctrl = CASE["opp-film-4roll"]()
    prog = build_program(ctrl)
    nU, n, nX = ctrl.qp.N * ctrl.m, ctrl.n, ctrl.qp.N * ctrl.n
    drop = _picks(2 * nU + n + nX) if what == "upper band ignored" else _givens_of_drop
    bad = _mutated(prog, drop)
    assert len(re.findall(r"\n", c_sources(bad, "tc_bad", "x")["tc_bad.c"])) < \
        len(re.findall(r"\n", c_sources(prog, "tc_bad", "x")["tc_bad.c"]))  # the mutation removed something
    for name, text in c_sources(bad, "tc_bad", "test").items():
        (tmp_path / name).write_text(text)
    step = CStep(tmp_path, "tc_bad", len(ctrl.measurement_names) - 2, len(ctrl.reference_names), len(ctrl.input_names))
    with pytest.raises(AssertionError, match="first move differs|qp_status|saturated"):
        drive(ctrl, step, fields=step.field)


def test_st_mpc_statements_equal_the_controllers_own(tmp_path):
    ctrl = CASE["opp-film-dancer"]()  # the dancer line's MPC: the smallest QP here with every kind of band
    res = export_controller(ctrl, "st", tmp_path)
    st = STStep(res.files[0].read_text())
    got = drive(ctrl, st, steps=100, fields=lambda name: st.ns[name])
    print(f"ST: worst first-move difference {got['worst']:.3g} of the torque limit; limits bound in "
          f"{got['limits']}, bands in {got['bands']} of 100 steps")
    assert got["limits"] >= 5 and got["bands"] >= 5, got


def test_blark_parses_the_mpc_block(tmp_path):
    """blark parses the MPC's function block: every declaration and statement (loops, EXIT,
    integer indexing, SQRT, ABS, = and <>).  Its Earley parser takes time cubic in a list's
    length (60 literals: 10 s; the block's 15,000 constants would take days), so each array's
    initial values are cut to their first four here; the list syntax itself is the same as the
    other controllers' constants, which the PI and LQR test parses whole."""
    blark = pytest.importorskip("blark", reason="blark (test extra) parses the generated Structured Text")
    ctrl = CASE["opp-film-dancer"]()
    text = export_controller(ctrl, "st", tmp_path).files[0].read_text()

    def cut(m: re.Match) -> str:
        items = m.group(1).split(", ")
        return ":= [" + ", ".join(items[:4]) + "];"

    short = re.sub(r":= \[(.*?)\];", cut, text)
    assert short.count("\n") == text.count("\n") and "FOR " in short and "EXIT;" in short
    result = blark.parse_source_code(short)
    assert result.exception is None, f"blark refuses the generated code: {result.exception}"
    fb = result.transform().items[0]
    decl = {str(v.variable.name): (block.block_header, str(d.init.full_type_name))
            for block in fb.declarations for d in block.items for v in d.variables}
    assert decl["u"] == ("VAR_OUTPUT", f"ARRAY [0..{ctrl.m - 1}] OF LREAL")
    assert decl["qp_status"] == ("VAR_OUTPUT", "DINT") and decl["qp_iter"] == ("VAR_OUTPUT", "DINT")
    assert decl["dhat"] == ("VAR", f"ARRAY [0..{ctrl.n - 1}] OF LREAL")
    assert decl["Jw"] == ("VAR", f"ARRAY [0..{ctrl.qp.nz ** 2 - 1}] OF LREAL")
    assert decl["BCOL"][1] == f"ARRAY [0..{ctrl.n * ctrl.horizon - 1}] OF DINT"


def test_st_and_c_of_the_mpc_come_from_the_same_program(tmp_path):
    """The same constants, in the same order, with the same values, in both formats."""
    ctrl = CASE["generated-5"]()
    c = export_controller(ctrl, "c", tmp_path / "c").files[1].read_text()
    st = export_controller(ctrl, "st", tmp_path / "st").files[0].read_text()
    c_consts = re.findall(r"static const (?:double|long) (\w+)\[(\d+)\] = \{(.*?)\};", c)
    st_consts = re.findall(r"^\s+(\w+) : ARRAY\[0\.\.(\d+)\] OF (?:LREAL|DINT) := \[(.*?)\];", st, re.M)
    st_consts = [x for x in st_consts if x[0].isupper()]  # the VAR CONSTANT block (memory is lower case)
    assert [n for n, _, _ in c_consts] == [n for n, _, _ in st_consts] and len(c_consts) > 15
    for (_, nc, vc), (_, ns, vs) in zip(c_consts, st_consts):
        assert int(nc) == int(ns) + 1
        np.testing.assert_array_equal([float(x) for x in vc.split(",")], [float(x) for x in vs.split(",")])


def test_a_loop_whose_body_moves_its_bounds_is_refused():
    """C reads a for loop's bound every iteration, IEC 61131-3 once: the intermediate form refuses
    a body that assigns the counter or a variable of the bounds, so both mean the same."""
    i = ir.Var("i", ir.Storage.TEMP, ir.Type.INT)
    n = ir.Var("n", ir.Storage.TEMP, ir.Type.INT)
    x = ir.Var("x", ir.Storage.WORK, size=4)
    ok = ir.For(i.ref, ir.Int(0), n.ref, (ir.Assign(x[i.ref], ir.Num(1.0)),))
    assert ok.stop is not None
    with pytest.raises(ValueError, match="the body assigns n"):
        ir.For(i.ref, ir.Int(0), n.ref, (ir.If(((ir.Bool(True), (ir.Assign(n.ref, ir.Int(2)),)),)),))
    with pytest.raises(ValueError, match="the body assigns i"):
        ir.For(i.ref, ir.Int(0), ir.Int(4), (ir.Assign(i.ref, ir.Int(2)),))
    with pytest.raises(ValueError, match="integer scalar"):
        ir.For(x[0], ir.Int(0), ir.Int(4), ())
    with pytest.raises(ValueError, match="unknown function"):
        ir.Call("log", (ir.Num(1.0),))


def test_st_mpc_reset_clears_the_memory(tmp_path):
    ctrl = CASE["opp-film-dancer"]()
    st = STStep(export_controller(ctrl, "st", tmp_path).files[0].read_text())
    drive(ctrl, st, steps=40, seed=1)
    first = True

    def run(meas, ref, radii):
        nonlocal first
        out = st(meas, ref, radii, reset=first)
        first = False
        return out

    drive(ctrl, run, steps=40, seed=2)  # drive resets the controller; reset = TRUE the block
