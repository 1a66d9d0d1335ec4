"""The generic linear state-space controller (method ``statespace``) as drive code: the C
compiled with the system compiler and driven through ctypes, and the Structured Text (parsed by
blark; its statements translated back to Python) against ``StateSpaceController.step`` with the
random measurement sequences of the PI and LQR tests (kicks into the torque limits, a moving
speed reference, radii across the roll), to 1e-12; the refusal of a continuous controller
without a sample time; the drive parameter list's state-space section."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest
import yaml

from exporting import DAMPED_WEB, CStep, STStep, compare
from lines import FILM, build, cli_runner, stderr_of
from tensionctl.cli import cli
from tensionctl.design import LQRSettings, PISettings, StateSpaceController, StateSpaceSettings, design_controller
from tensionctl.design.registry import method_entry
from tensionctl.export import ExportError, build_program, export_controller


def _readme_pi_ss(**changes) -> dict:
    """The three-integrator PI of the README's state-space subsection (continuous matrices)."""
    entry = dict(
        name="pi-ss", method="statespace", sample_time=0.001, dt=None, discretize="zoh",
        states=["I_s1", "I_s3", "I_lead"],
        inputs=["t_s1", "t_s3", "v_unwind", "v_lead", "v_rewind", "r_t_s1", "r_t_s3", "r_v"],
        outputs=["u_unwind", "u_lead", "u_rewind"],
        A=[[0, 0, 0], [0, 0, 0], [0, 0, 0]],
        B=[[-1, 0, 0, 0, 0, 1, 0, 0], [0, -1, 0, 0, 0, 0, 1, 0], [0, 0, 0, -1, 0, 0, 0, 1]],
        C=[[-0.069, 0, 0], [0, 0, 39.1], [0, 0.104, 0]],
        D=[[0.0158, 0, -7.1, 0, 0, -0.0158, 0, 7.1], [0, 0, 0, -1.65, 0, 0, 0, 1.65],
           [0, -0.0125, 0, 0, -4.49, 0, 0.0125, 4.49]])
    entry.update(changes)
    return entry


def _random_system(line, seed: int = 5, n: int = 4) -> dict:
    """A dense discrete system of ``n`` states reading a shuffled subset of the measurements:
    general matrices (nothing an LQR or PI would give), stable (spectral radius 0.9)."""
    base = design_controller(LQRSettings(name="base", sample_time=1e-3), line)
    rng = np.random.default_rng(seed)
    meas = list(base.measurement_names[:-2])
    rng.shuffle(meas)
    inputs = meas[:-1] + list(base.reference_names)[::-1]  # one measurement left out, references reversed
    outputs = list(base.input_names)[::-1]
    A = rng.standard_normal((n, n))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    y0 = dict(zip(base.measurement_names, base.measurements_at_operating_point()))
    y0.update(zip(base.reference_names, base.references_at_operating_point()))
    scale = np.array([1.0 / y0[name] for name in inputs])  # input deviations relative to their value
    B = rng.standard_normal((n, len(inputs))) * scale
    lim = base.limits[::-1]
    C = rng.standard_normal((len(outputs), n)) * lim[:, None] * 5.0
    D = rng.standard_normal((len(outputs), len(inputs))) * scale * lim[:, None] * 20.0
    return dict(name="random", method="statespace", dt=1e-3, inputs=inputs, outputs=outputs, A=A.tolist(),
                B=B.tolist(), C=C.tolist(), D=D.tolist(), windup_states=["x0", "x2"],
                torque_limits={base.line.rollers[i].name: float(x) for i, x in zip(base.line.driven, base.limits)})


def _cases() -> list:
    film = lambda **kw: build(FILM, **kw)  # noqa: E731

    def from_lqr(**settings):
        def make():
            lqr = design_controller(LQRSettings(name="lqr", sample_time=1e-3, schedule_points=1, **settings), film())
            return StateSpaceController.from_controller(lqr)
        return make

    def from_pi():
        line = film()
        pi = design_controller(PISettings(name="pi", schedule_points=1), line)
        sys_ = pi.as_statespace()
        integrators = [s for s in sys_.state_labels if s.startswith("I_")]
        return StateSpaceController.from_system(sys_, line, {"name": "pi-ss", "windup_states": integrators})

    def entry(make_entry, **line_changes):
        return lambda: design_controller(StateSpaceSettings.model_validate(make_entry()), film(**line_changes))

    cases = [
        ("lqr-form", from_lqr()),
        ("lqr-form-centralised", from_lqr(structure="centralised")),
        ("lqr-form-no-feedforward", from_lqr(feedforward=False)),
        ("pi-form-filters-run", from_pi),  # A not the identity; only the integrators may be held
        ("readme-continuous-zoh", entry(_readme_pi_ss)),
        ("readme-continuous-tustin", entry(lambda: _readme_pi_ss(discretize="tustin", sample_time=2e-3))),
        ("readme-no-anti-windup", entry(lambda: _readme_pi_ss(anti_windup="none"))),
        ("random-dense", entry(lambda: _random_system(film()))),
        ("random-dense-damped", entry(lambda: _random_system(film(web=DAMPED_WEB), seed=8), web=DAMPED_WEB)),
        ("static-gain", entry(lambda: {**_readme_pi_ss(), "A": [], "B": [], "C": [], "states": None,
                                       "name": "static"})),
    ]
    return [pytest.param(factory, id=name) for name, factory in cases]


def test_statespace_is_exportable():
    assert method_entry("statespace").exportable


@pytest.mark.parametrize("make", _cases())
def test_c_step_equals_the_statespace_controllers_own(make, tmp_path):
    ctrl = make()
    res = export_controller(ctrl, "c", tmp_path)
    step = CStep(tmp_path, res.prefix, len(ctrl.measurement_names) - 2, len(ctrl.reference_names),
                 len(ctrl.input_names))
    saturated = compare(ctrl, step)
    assert 0 < saturated < 300  # the limits and the anti-windup were reached, and left
    header = (tmp_path / f"{res.prefix}.h").read_text()
    states = re.findall(r"double (x_\d+);", header)
    assert states == [f"x_{j}" for j in range(ctrl.A.shape[0])]


@pytest.mark.parametrize("make", _cases())
def test_st_statements_equal_the_statespace_controllers_own(make, tmp_path):
    ctrl = make()
    step = STStep(export_controller(ctrl, "st", tmp_path).files[0].read_text())
    assert 0 < compare(ctrl, step) < 300


def test_the_exported_matrices_are_the_discretised_ones(tmp_path):
    """A continuous controller is written at its discretisation at the sample time: the C
    tables hold A_d, B_d (the ZOH of integrators: I and T B), C, D."""
    ctrl = design_controller(StateSpaceSettings.model_validate(_readme_pi_ss()), build(FILM))
    assert ctrl.continuous
    res = export_controller(ctrl, "c", tmp_path)
    text = res.files[1].read_text()
    tables = {n: np.array([float(v) for v in vals.split(",")])
              for n, _, vals in re.findall(r"static const double (\w+)\[(\d+)\] = \{(.*?)\};", text)}
    np.testing.assert_array_equal(tables["SS_A"], np.eye(3).ravel())
    np.testing.assert_allclose(tables["SS_B"], 1e-3 * ctrl.B.ravel(), rtol=1e-12, atol=0)
    np.testing.assert_array_equal(tables["SS_C"], ctrl.C.ravel())
    np.testing.assert_array_equal(tables["SS_D"], ctrl.D.ravel())
    np.testing.assert_array_equal(tables["YOP"], ctrl.y_op)
    np.testing.assert_array_equal(tables["ROP"], ctrl.r_op)


@pytest.mark.parametrize("real", ["LREAL", "REAL"])
def test_blark_parses_the_statespace_block(real, tmp_path):
    pytest.importorskip("blark", reason="blark (test extra) parses the generated Structured Text")
    from test_export_st import _declarations

    ctrl = design_controller(StateSpaceSettings.model_validate(_readme_pi_ss()), build(FILM))
    res = export_controller(ctrl, "st", tmp_path, prefix="FB_SS", real_type=real)
    decl = _declarations(res.files[0].read_text())
    assert decl["name"] == "FB_SS"
    assert decl["VAR_INPUT"] == {"meas": f"ARRAY [0..4] OF {real}", "refs": f"ARRAY [0..2] OF {real}",
                                 "radii": f"ARRAY [0..1] OF {real}", "reset": "BOOL"}
    assert decl["VAR_OUTPUT"] == {"u": f"ARRAY [0..2] OF {real}", "saturated": "ARRAY [0..2] OF BOOL"}
    assert {n: t for n, t in decl["VAR"].items() if n.startswith("x_")} == {f"x_{j}": real for j in range(3)}
    consts = decl["VAR CONSTANT"]
    assert consts["SS_A"] == f"ARRAY [0..8] OF {real}" and consts["SS_B"] == f"ARRAY [0..23] OF {real}"
    assert consts["SS_C"] == f"ARRAY [0..8] OF {real}" and consts["SS_D"] == f"ARRAY [0..23] OF {real}"


def test_continuous_statespace_without_sample_time_is_refused(tmp_path):
    ctrl_entry = _readme_pi_ss(sample_time=None)
    ctrl = design_controller(StateSpaceSettings.model_validate(ctrl_entry), build(FILM))
    with pytest.raises(ExportError, match=r"continuous state-space controller \(sample_time: null\)") as info:
        build_program(ctrl)
    assert info.value.field == "sample_time"
    data = {"line": copy.deepcopy(FILM), "controllers": [ctrl_entry]}
    file = tmp_path / "ss.yaml"
    file.write_text(yaml.safe_dump(data))
    res = cli_runner().invoke(cli, ["export", str(file), "--controller", "pi-ss", "--format", "st", "-o",
                                    str(tmp_path / "o")])
    assert res.exit_code == 2
    err = stderr_of(res)
    assert err.startswith(f"error: {file}: controllers[0].sample_time: controller 'pi-ss': a continuous "
                          "state-space controller")
    assert "give it a sample_time" in err and not (tmp_path / "o").exists()


def test_cli_exports_a_statespace_entry_and_its_gain_file_alike(tmp_path):
    data = {"line": copy.deepcopy(FILM), "controllers": [_readme_pi_ss()]}
    file = tmp_path / "ss.yaml"
    file.write_text(yaml.safe_dump(data))
    run = cli_runner().invoke
    gains = tmp_path / "gains.yaml"
    assert run(cli, ["design", str(file), "--controller", "pi-ss", "-o", str(gains)]).exit_code == 0
    a, b = tmp_path / "a", tmp_path / "b"
    res = run(cli, ["export", str(file), "--controller", "pi-ss", "--format", "c", "-o", str(a)])
    assert res.exit_code == 0, stderr_of(res)
    res = run(cli, ["export", str(file), "--controller", "pi-ss", "--format", "c", "--gains", str(gains), "-o", str(b)])
    assert res.exit_code == 0, stderr_of(res)
    assert sorted(p.name for p in a.iterdir()) == ["tc_pi_ss.c", "tc_pi_ss.h", "tc_pi_ss_params.yaml"]
    for f in a.iterdir():
        assert (b / f.name).read_text() == f.read_text(), f.name


def test_drive_parameters_of_a_statespace_controller(tmp_path):
    ctrl = design_controller(StateSpaceSettings.model_validate(_readme_pi_ss(windup_states=["I_s1"])), build(FILM))
    doc = yaml.safe_load(export_controller(ctrl, "c", tmp_path).files[-1].read_text())
    ss = doc["statespace"]
    Ad, Bd, Cd, Dd = ctrl.discrete_matrices(ctrl.sample_time)
    assert ss["states"] == ["I_s1", "I_s3", "I_lead"]
    assert ss["w"] == list(ctrl.measurement_names[:-2]) + list(ctrl.reference_names)
    assert ss["u"] == list(ctrl.input_names)
    assert ss["continuous"] is True and ss["discretized"] == "zoh"
    np.testing.assert_array_equal(ss["A"], Ad)
    np.testing.assert_array_equal(ss["B"], Bd)
    np.testing.assert_array_equal(ss["C"], Cd)
    np.testing.assert_array_equal(ss["D"], Dd)
    np.testing.assert_array_equal(ss["continuous_matrices"]["B"], ctrl.B)
    assert ss["operating_point"]["y_op"] == dict(zip(ctrl.measurement_names[:-2], ctrl.y_op.tolist()))
    assert ss["operating_point"]["r_op"] == dict(zip(ctrl.reference_names, ctrl.r_op.tolist()))
    assert ss["anti_windup"]["holds"] == ["I_s1"]
    assert doc["torque_limits_input_units"] == dict(zip(ctrl.input_names, ctrl.limits.tolist()))
    assert [e["input"] for e in doc["feedforward"]["rollers"]] == list(ctrl.input_names)
    assert "pi_loops" not in doc
