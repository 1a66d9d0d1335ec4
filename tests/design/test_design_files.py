"""Malformed design files (``controllers`` entries) and malformed gain files.

Every bad ``controllers`` entry is one ``LineFileError`` naming the file, the field path
(``controllers[<i>].<field>``) and the problem, in one line; ``tensionctl design`` exits 2 with
``error: ...`` on stderr and never a traceback.  Every bad gain file is one ``GainFileError``
(a ``ValueError``) naming the file and the problem.  Files are variations of
``designs/opp-film-4roll.yaml`` written to ``tmp_path`` (the style of ``test_linefile_errors.py``).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any, Callable

import pytest

import yaml

from lines import cli_runner as _runner, stderr_of as _stderr, stdout_of as _stdout
import tensionctl
from tensionctl import LineFileError, design_controller, line_from_mapping, load_design
from tensionctl.cli import cli
from tensionctl.design import (
    GainFileError,
    LQRController,
    LQRSettings,
    MPCController,
    MPCSettings,
    PIController,
    PISettings,
    Structure,
    gain_file_controllers,
    load_gains,
    write_gains,
)
from tensionctl.linefile import read_yaml
from tensionctl.materials import MaterialKind

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"
EXIT_BAD_INPUT = 2
LEAKS = ("Input should", "validation error", "errors.pydantic.dev", "Traceback", "Tuple should", "Value error")

PI = {"name": "pi-nh", "method": "pi", "material": "neo-hookean", "sample_time": 0.001}
LQR = {"name": "lqr", "method": "lqr", "structure": "decentralised", "sample_time": 0.001}
MPC = {"name": "mpc", "method": "mpc", "sample_time": 0.01, "horizon": 20}
VALID = [PI, LQR, MPC]
DROP = object()  # marks a key to remove


def _entry(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    out = {**base, **changes}
    return {k: v for k, v in out.items() if v is not DROP}


def _at(i: int, **changes: Any) -> list[Any]:
    """The valid controllers list with entry ``i`` changed (``key=DROP`` removes a key)."""
    out = copy.deepcopy(VALID)
    out[i] = _entry(out[i], **changes)
    return out


def _write_design(tmp_path: Path, controllers: Any, name: str = "design.yaml") -> Path:
    data = yaml.safe_load(DESIGN.read_text(encoding="utf-8"))
    data["controllers"] = controllers
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _check_message(exc: LineFileError, file: str, path: str, expect: str) -> str:
    msg = str(exc)
    assert isinstance(exc, ValueError)
    assert exc.__cause__ is None, f"chained {type(exc.__cause__).__name__} would show in tracebacks"
    assert exc.file == file
    assert exc.path == path, msg
    assert msg.startswith(f"{file}: {path}: " if path else f"{file}: "), msg
    assert expect in msg, f"expected {expect!r} in {msg!r}"
    assert "\n" not in msg and "\r" not in msg, f"message is not a single line: {msg!r}"
    for leak in LEAKS:
        assert leak not in msg, f"{leak!r} leaked into {msg!r}"
    return msg


# ------------------------------------------------------------------ malformed controllers entries

CASES: list[tuple[str, Any, str, str]] = [
    # required keys, method
    ("missing_name", _at(0, name=DROP), "controllers[0].name", "required key is missing"),
    ("missing_method", _at(1, method=DROP), "controllers[1].method",
     "required key is missing; expected 'pi', 'lqr', 'mpc' or 'statespace'"),
    ("unknown_method_pid", _at(0, method="pid"), "controllers[0].method", "got 'pid'; expected 'pi', 'lqr', 'mpc' or 'statespace'"),
    ("method_not_text", _at(2, method=3), "controllers[2].method", "got 3; expected 'pi', 'lqr', 'mpc' or 'statespace'"),
    ("name_with_space", _at(0, name="pi nh"), "controllers[0].name", "name must be letters, digits, '_' and '-' only"),
    # unknown keys
    ("misspelled_horizon", _at(2, horizon=DROP, horizn=20), "controllers[2].horizn",
     "unknown key 'horizn' (did you mean 'horizon'?)"),
    ("key_of_another_method", _at(1, horizon=20), "controllers[1].horizon", "unknown key 'horizon'; allowed keys:"),
    ("misspelled_loop_key", _at(0, loops={"unwind": {"kp_sped": 1.0}}), "controllers[0].loops.unwind.kp_sped",
     "unknown key 'kp_sped'"),
    # wrong types
    ("sample_time_string", _at(0, sample_time="0.001"), "controllers[0].sample_time", "must be a number (got '0.001')"),
    ("horizon_bool", _at(2, horizon=True), "controllers[2].horizon", "must be a whole number (got True)"),
    ("horizon_fraction", _at(2, horizon=2.5), "controllers[2].horizon", "must be a whole number (got 2.5)"),
    ("loops_list", _at(0, loops=["unwind", "rewind"]), "controllers[0].loops",
     "must be a mapping of keys to values (got list)"),
    ("feedforward_string", _at(1, feedforward="yes"), "controllers[1].feedforward",
     "must be true or false (got 'yes')"),
    ("hand_gain_string", _at(0, loops={"unwind": {"kp_speed": "2.0", "ki_speed": 40.0}}),
     "controllers[0].loops.unwind.kp_speed", "must be a number (got '2.0')"),
    ("torque_limit_key_number", _at(0, torque_limits={1: 2.0}), "controllers[0].torque_limits",
     "key 1 must be a text string"),
    ("tension_band_three_values", _at(2, tension_band=[0.2, 1.0, 3.0]), "controllers[2].tension_band",
     "must be a list of 2 values"),
    # out of range
    ("sample_time_zero", _at(0, sample_time=0), "controllers[0].sample_time", "must be positive (got 0)"),
    ("sample_time_negative", _at(1, sample_time=-0.001), "controllers[1].sample_time", "must be positive (got -0.001)"),
    ("speed_bandwidth_zero", _at(0, speed_bandwidth=0), "controllers[0].speed_bandwidth", "must be at least 1e-06 (got 0)"),
    ("loop_speed_bandwidth_negative", _at(0, loops={"lead": {"speed_bandwidth": -5.0}}),
     "controllers[0].loops.lead.speed_bandwidth", "must be at least 1e-06 (got -5.0)"),
    ("tension_weight_zero", _at(2, tension_weight=0), "controllers[2].tension_weight", "must be positive (got 0)"),
    ("tension_weight_negative", _at(2, tension_weight=-1.0), "controllers[2].tension_weight",
     "must be positive (got -1.0)"),
    ("phase_margin_zero", _at(0, phase_margin=0), "controllers[0].phase_margin", "must be positive (got 0)"),
    ("phase_margin_95", _at(0, phase_margin=95), "controllers[0].phase_margin", "must be below 90 (got 95)"),
    ("horizon_zero", _at(2, horizon=0), "controllers[2].horizon", "must be at least 1 (got 0)"),
    ("schedule_points_zero_pi", _at(0, schedule_points=0), "controllers[0].schedule_points",
     "must be at least 1 (got 0)"),
    ("schedule_points_zero_lqr", _at(1, schedule_points=0), "controllers[1].schedule_points",
     "must be at least 1 (got 0)"),
    ("tension_deviation_above_one", _at(1, tension_deviation=1.5), "controllers[1].tension_deviation",
     "must be below 1 (got 1.5)"),
    ("disturbance_gain_above_one", _at(2, disturbance_gain=1.5), "controllers[2].disturbance_gain",
     "must be at most 1 (got 1.5)"),
    ("max_iter_too_small", _at(2, max_iter=5), "controllers[2].max_iter", "must be at least 10 (got 5)"),
    # choices
    ("structure_distributed", _at(1, structure="distributed"), "controllers[1].structure",
     "got 'distributed'; expected 'decentralised' or 'centralised'"),
    ("material_rubber", _at(0, material="rubber"), "controllers[0].material",
     "got 'rubber'; expected 'neo-hookean' or 'hookean'"),
    # torque limits and PI loops against the line
    ("torque_limit_idle_roller", _at(0, torque_limits={"idler1": 1.0}), "controllers[0].torque_limits.idler1",
     "not a driven roller; driven rollers: lead, rewind, unwind"),
    ("torque_limit_unknown_roller", _at(1, torque_limits={"ghost": 1.0}), "controllers[1].torque_limits.ghost",
     "not a driven roller; driven rollers: lead, rewind, unwind"),
    ("torque_limit_negative", _at(2, torque_limits={"lead": -0.5}), "controllers[2].torque_limits.lead",
     "must be positive (got -0.5)"),
    ("pi_loop_unknown_zone", _at(0, loops={"ghost": {"speed_bandwidth": 10.0}}), "controllers[0].loops.ghost",
     "no such zone; zones: unwind, lead, rewind"),
    ("pi_loop_kp_speed_without_ki", _at(0, loops={"unwind": {"kp_speed": 2.0}}), "controllers[0].loops.unwind",
     "give both of ki_speed and kp_speed or neither"),
    ("pi_loop_ki_tension_without_kp", _at(0, loops={"rewind": {"ki_tension": 0.1}}), "controllers[0].loops.rewind",
     "give both of ki_tension and kp_tension or neither"),
    # MPC specifics
    ("mpc_sample_time_null", _at(2, sample_time=None), "controllers[2].sample_time",
     "MPC is discrete: give a positive sample time in s"),
    ("tension_band_lower_above_upper", _at(2, tension_band=[0.9, 0.5]), "controllers[2].tension_band",
     "lower fraction must be below the upper one"),
    ("tension_band_lower_equals_upper", _at(2, tension_band=[0.5, 0.5]), "controllers[2].tension_band",
     "lower fraction must be below the upper one"),
    ("tension_band_lower_zero", _at(2, tension_band=[0, 3.0]), "controllers[2].tension_band[0]",
     "must be positive (got 0)"),
    ("speed_band_lower_above_upper", _at(2, speed_band=[1.2, 0.8]), "controllers[2].speed_band",
     "lower fraction must be below the upper one"),
    # shape of the section
    ("controllers_mapping", {"pi-nh": PI}, "controllers", "must be a list (got dict)"),
    ("controllers_text", "pi-nh", "controllers", "must be a list (got str)"),
    ("entry_text", [PI, "lqr"], "controllers[1]", "must be a mapping of keys to values (got str)"),
    ("entry_null", [PI, LQR, None], "controllers[2]", "must be a mapping of keys to values (got nothing)"),
    ("duplicate_names", [PI, _entry(LQR, name="pi-nh")], "controllers[1].name",
     "duplicate controller name 'pi-nh' (controllers[0])"),
    # NaN and infinity
    ("nan_speed_bandwidth", _at(0, speed_bandwidth=math.nan), "controllers[0].speed_bandwidth",
     "must be finite (got nan)"),
    ("nan_phase_margin", _at(0, phase_margin=math.nan), "controllers[0].phase_margin", "must be finite (got nan)"),
    ("nan_sample_time", _at(1, sample_time=math.nan), "controllers[1].sample_time", "must be finite (got nan)"),
    ("nan_tension_deviation", _at(1, tension_deviation=math.nan), "controllers[1].tension_deviation",
     "must be finite (got nan)"),
    ("nan_tension_weight", _at(2, tension_weight=math.nan), "controllers[2].tension_weight",
     "must be finite (got nan)"),
    ("nan_tension_band", _at(2, tension_band=[math.nan, 3.0]), "controllers[2].tension_band[0]",
     "must be finite (got nan)"),
    ("nan_hand_gain", _at(0, loops={"unwind": {"kp_speed": math.nan, "ki_speed": 40.0}}),
     "controllers[0].loops.unwind.kp_speed", "must be finite (got nan)"),
    ("inf_torque_limit", _at(0, torque_limits={"lead": math.inf}), "controllers[0].torque_limits.lead",
     "must be finite (got inf)"),
]
IDS = [c[0] for c in CASES]


def test_case_table_is_large_and_distinct():
    assert len(CASES) >= 30
    assert len(set(IDS)) == len(IDS)


@pytest.mark.parametrize("name, controllers, path, expect", CASES, ids=IDS)
def test_load_design_rejects(tmp_path: Path, name: str, controllers: Any, path: str, expect: str):
    file = str(_write_design(tmp_path, controllers))
    with pytest.raises(LineFileError) as info:
        load_design(file)
    assert type(info.value) is LineFileError
    msg = _check_message(info.value, file, path, expect)
    assert path.startswith("controllers"), msg
    if isinstance(controllers, list):
        assert "controllers[" in msg, msg


@pytest.mark.parametrize("name, controllers, path, expect", CASES, ids=IDS)
def test_cli_design_rejects(tmp_path: Path, name: str, controllers: Any, path: str, expect: str):
    file = _write_design(tmp_path, controllers)
    out = tmp_path / "g.yaml"
    result = _runner().invoke(cli, ["design", str(file), "-o", str(out)])
    _refused_in_one_line(result, file, path, expect)
    assert not out.exists()


def _refused_in_one_line(result, file: Path, path: str, expect: str) -> str:
    """A CLI result refused with exit 2, one line ``error: FILE: PATH: ...`` holding ``expect``,
    no traceback and nothing on standard output; returns the standard error."""
    stderr = _stderr(result)
    assert result.exit_code == EXIT_BAD_INPUT, (result.exit_code, result.output, stderr)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert stderr.startswith(f"error: {file}: {path}: "), stderr
    assert expect in stderr, stderr
    assert stderr.count("\n") == 1, f"message is not one line: {stderr!r}"
    assert "Traceback" not in result.output and "Traceback" not in stderr
    assert _stdout(result) == ""
    return stderr


# ------------------------------------------------------------------ positive controls


def test_valid_controllers_load_with_documented_defaults(tmp_path: Path):
    path = _write_design(tmp_path, VALID)
    design = load_design(path)
    assert design.source == str(path)
    assert design.line.name == "opp-film-4roll"
    pi, lqr, mpc = design.controllers
    assert [type(c) for c in design.controllers] == [PISettings, LQRSettings, MPCSettings]
    assert [c.name for c in design.controllers] == ["pi-nh", "lqr", "mpc"]
    # PI
    assert pi.material is MaterialKind.NEO_HOOKEAN and pi.sample_time == 0.001
    assert pi.phase_margin == 60 and pi.speed_bandwidth == 40 and pi.tension_bandwidth is None
    assert pi.load_cell_filter == 5 and pi.schedule_points == 5 and pi.feedforward is True
    assert pi.loops == {} and pi.torque_limits == {}
    # LQR
    assert lqr.structure is Structure.DECENTRALISED and lqr.material is None and lqr.sample_time == 0.001
    assert (lqr.tension_deviation, lqr.speed_deviation, lqr.integral_time, lqr.input_fraction) == (0.05, 0.01, 0.5, 0.5)
    assert lqr.schedule_points == 5 and lqr.feedforward is True
    # MPC
    assert mpc.sample_time == 0.01 and mpc.horizon == 20 and mpc.material is None
    assert (mpc.tension_weight, mpc.speed_weight, mpc.input_rate_weight) == (1.0, 1.0, 1e-2)
    assert mpc.tension_band == (0.2, 3.0) and mpc.speed_band == (0.0, 1.5)
    assert (mpc.soft_penalty, mpc.disturbance_gain, mpc.eps, mpc.max_iter) == (100.0, 0.5, 1e-4, 4000)
    assert design.controller("lqr") is lqr
    with pytest.raises(KeyError):
        design.controller("nope")


def test_minimal_entries_take_the_defaults(tmp_path: Path):
    entries = [{"name": "a", "method": "pi"}, {"name": "b", "method": "lqr"}, {"name": "c", "method": "mpc"}]
    design = load_design(_write_design(tmp_path, entries))
    assert design.controllers == (PISettings(name="a"), LQRSettings(name="b"), MPCSettings(name="c"))
    assert design.controllers[0].sample_time == 0.001 and design.controllers[2].sample_time == 0.01


def test_overrides_that_are_valid_load(tmp_path: Path):
    """The neighbours of the malformed cases: the same keys with good values."""
    entries = [
        _entry(PI, sample_time=None,
               loops={"unwind": {"kp_speed": 2.0, "ki_speed": 40.0}, "lead": {"phase_margin": 45}},
               torque_limits={"lead": 0.5}, feedforward=False),
        _entry(LQR, structure="centralised", torque_limits={"unwind": 3.0, "rewind": 2.0}),
        _entry(MPC, tension_band=[0.5, 2.0], speed_band=[0.5, 1.2]),
    ]
    pi, lqr, mpc = load_design(_write_design(tmp_path, entries)).controllers
    assert pi.sample_time is None and pi.loops["unwind"].kp_speed == 2.0 and pi.loops["lead"].phase_margin == 45
    assert pi.torque_limits == {"lead": 0.5} and pi.feedforward is False
    assert lqr.structure is Structure.CENTRALISED
    assert mpc.tension_band == (0.5, 2.0) and mpc.speed_band == (0.5, 1.2)


def test_cli_design_writes_every_controller(tmp_path: Path):
    path = _write_design(tmp_path, VALID)
    out = tmp_path / "g.yaml"
    result = _runner().invoke(cli, ["design", str(path), "-o", str(out)])
    assert result.exit_code == 0, (result.output, _stderr(result))
    assert out.is_file()
    assert f"wrote {out}" in _stdout(result)
    doc = yaml.safe_load(out.read_text(encoding="utf-8"))
    assert [c["name"] for c in doc["controllers"]] == ["pi-nh", "lqr", "mpc"]
    line = load_design(path).line
    assert isinstance(load_gains(out, line, "pi-nh"), PIController)
    assert isinstance(load_gains(out, line, "lqr"), LQRController)
    assert isinstance(load_gains(out, line, "mpc"), MPCController)


def test_cli_design_one_controller(tmp_path: Path):
    path = _write_design(tmp_path, VALID)
    out = tmp_path / "g.yaml"
    result = _runner().invoke(cli, ["design", str(path), "--controller", "lqr", "-o", str(out)])
    assert result.exit_code == 0, (result.output, _stderr(result))
    doc = yaml.safe_load(out.read_text(encoding="utf-8"))
    assert [c["name"] for c in doc["controllers"]] == ["lqr"]
    assert isinstance(load_gains(out, load_design(path).line), LQRController)  # the only one: no name needed


def test_cli_design_unknown_controller(tmp_path: Path):
    path = _write_design(tmp_path, VALID)
    out = tmp_path / "g.yaml"
    result = _runner().invoke(cli, ["design", str(path), "--controller", "nope", "-o", str(out)])
    stderr = _stderr(result)
    assert result.exit_code == EXIT_BAD_INPUT, (result.output, stderr)
    assert "no controller 'nope'" in stderr and "pi-nh, lqr, mpc" in stderr, stderr
    assert "Traceback" not in result.output and "Traceback" not in stderr
    assert not out.exists()


def test_cli_design_without_controllers(tmp_path: Path):
    path = _write_design(tmp_path, [])
    out = tmp_path / "g.yaml"
    result = _runner().invoke(cli, ["design", str(path), "-o", str(out)])
    stderr = _stderr(result)
    assert result.exit_code == EXIT_BAD_INPUT, (result.output, stderr)
    assert f"error: {path}: controllers: the design file has no controllers to design" in stderr, stderr
    assert len(stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.output and "Traceback" not in stderr
    assert not out.exists()


# ------------------------------------------------------------------ malformed gain files


@pytest.fixture(scope="module")
def good_gains(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """A gain file with the three valid controllers, and the line it was designed for."""
    folder = tmp_path_factory.mktemp("gains")
    design = load_design(_write_design(folder, VALID))
    built = [design_controller(s, design.line) for s in design.controllers]
    path = write_gains(built, design.line, folder / "good.yaml")
    return path, design.line


def _other_line():
    """The design's line with the lead roller's inertia changed (read with tensionctl's loader:
    PyYAML's safe_load reads ``2.0e9`` as text)."""
    data = read_yaml(DESIGN)
    data["line"]["rollers"][2]["inertia"] = 2.0e-3
    return line_from_mapping(data)


def _blocks(g: dict) -> list:
    return g["controllers"][1]["lqr"]["blocks"]


def _loop(g: dict, i: int = 0) -> dict:
    return g["controllers"][0]["pi"]["loops"][i]


def _set(g: dict, keys: tuple, value: Any) -> None:
    for k in keys[:-1]:
        g = g[k]
    if value is DROP:
        del g[keys[-1]]
    else:
        g[keys[-1]] = value


def _scale(values: list, j: int, factor: float) -> None:
    values[j] = values[j] * factor


def _k_drop_column(g: dict) -> None:
    for K in _blocks(g)[0]["K"]:
        for row in K:
            row.pop()


def _k_ragged(g: dict) -> None:
    _blocks(g)[0]["K"][0][0].append(1.0)


Mutation = Callable[[dict], None]


def _m(*keys_value) -> Mutation:
    *keys, value = keys_value
    return lambda g: _set(g, tuple(keys), value)


# (id, mutation or raw text, controller name asked for, path, expected phrase)
GAIN_CASES: list[tuple[str, Any, Any, str, str]] = [
    ("schema_version_2", _m("schema_version", 2), "pi-nh", "schema_version", "unsupported 2; this tensionctl reads 1"),
    ("schema_version_text", _m("schema_version", "1"), "pi-nh", "schema_version", "unsupported '1'"),
    ("schema_version_bool", _m("schema_version", True), "pi-nh", "schema_version", "unsupported True"),
    ("schema_version_missing", _m("schema_version", DROP), "pi-nh", "schema_version", "required key is missing"),
    ("missing_line", _m("line", DROP), "pi-nh", "line", "required key is missing"),
    ("line_not_mapping", _m("line", "opp-film-4roll"), "pi-nh", "line",
     "must be a mapping of keys to values (got str)"),
    ("fingerprint_changed", _m("line", "fingerprint", "sha256:" + "0" * 64), "pi-nh", "line.fingerprint",
     "does not match the file's own line.parameters"),
    ("parameters_edited", _m("line", "parameters", "speed", 2.0), "pi-nh", "line.fingerprint",
     "does not match the file's own line.parameters"),
    ("unknown_top_level_key", _m("comment", "tuned by hand"), "pi-nh", "comment", "unknown key 'comment'"),
    ("misspelled_top_level_key", lambda g: g.update(controlers=g.pop("controllers")), "pi-nh", "controllers",
     "unknown key 'controlers' (did you mean 'controllers'?)"),
    ("K_wrong_shape", _k_drop_column, "lqr", "controllers[1].lqr.blocks[0].K",
     "expected shape (5, 1, 5), got (5, 1, 4)"),
    ("K_ragged", _k_ragged, "lqr", "controllers[1].lqr.blocks[0].K",
     "expected shape (5, 1, 5); its rows have unequal lengths"),
    ("K_not_nested", lambda g: _set(g, ("controllers", 1, "lqr", "blocks", 0, "K"), [1.0, 2.0]), "lqr",
     "controllers[1].lqr.blocks[0].K[0]", "must be a list (got float)"),
    ("K_inf", lambda g: _set(_blocks(g)[0]["K"][0][0], (0,), math.inf), "lqr",
     "controllers[1].lqr.blocks[0].K[0][0][0]",
     "must be finite (got inf)"),
    ("pi_gain_list_short", lambda g: _loop(g)["speed_loop"]["continuous"]["kp"].pop(), "pi-nh",
     "controllers[0].pi.loops[0].speed_loop.continuous.kp", "expected 5 values (one per schedule radius), got 4"),
    ("pi_gain_list_long", lambda g: _loop(g)["tension_loop"]["continuous"]["ki"].append(1.0), "pi-nh",
     "controllers[0].pi.loops[0].tension_loop.continuous.ki", "expected 5 values (one per schedule radius), got 6"),
    ("pi_discrete_list_short", lambda g: _loop(g)["speed_loop"]["discrete"]["kp"].pop(), "pi-nh",
     "controllers[0].pi.loops[0].speed_loop.discrete.kp",
     "expected 5 values (one per schedule radius), got 4; the discrete block is derived from the continuous gains"),
    ("pi_discrete_gain_edited", lambda g: _scale(_loop(g)["tension_loop"]["discrete"]["ki_per_sample"], 1, 2.0),
     "pi-nh", "controllers[0].pi.loops[0].tension_loop.discrete.ki_per_sample[1]",
     "but tension_loop.continuous.ki[1] "),
    ("pi_continuous_edited_discrete_stale", lambda g: _scale(_loop(g, 1)["speed_loop"]["continuous"]["kp"], 0, 1.1),
     "pi-nh", "controllers[0].pi.loops[1].speed_loop.discrete.kp[0]",
     "the discrete block is derived from the continuous gains: after editing those, update this block or delete it"),
    ("pi_discrete_on_continuous_controller",
     lambda g: (_set(g, ("controllers", 0, "sample_time"), None), _set(g, ("controllers", 0, "settings", "sample_time"), None)),
     "pi-nh", "controllers[0].pi.loops[0].speed_loop.discrete", "a continuous controller has no discrete gains"),
    ("gain_not_numeric", lambda g: _set(_loop(g)["speed_loop"]["continuous"]["kp"], (0,), "fast"), "pi-nh",
     "controllers[0].pi.loops[0].speed_loop.continuous.kp[0]", "must be a number (got 'fast')"),
    ("gain_numeric_text", lambda g: _set(_loop(g)["speed_loop"]["continuous"]["kp"], (0,), "4.6"), "pi-nh",
     "controllers[0].pi.loops[0].speed_loop.continuous.kp[0]", "must be a number (got '4.6')"),
    ("gain_bool", lambda g: _set(_loop(g)["speed_loop"]["continuous"]["ki"], (1,), True), "pi-nh",
     "controllers[0].pi.loops[0].speed_loop.continuous.ki[1]", "must be a number (got True)"),
    ("gain_nan", lambda g: _set(_loop(g)["tension_loop"]["continuous"]["kp"], (0,), math.nan), "pi-nh",
     "controllers[0].pi.loops[0].tension_loop.continuous.kp[0]", "must be finite (got nan)"),
    ("unknown_controller_name", lambda g: None, "nope", "controllers",
     "no controller 'nope'; the file holds: pi-nh, lqr, mpc"),
    ("several_controllers_no_name", lambda g: None, None, "controllers",
     "the file holds several controllers (pi-nh, lqr, mpc); name one"),
    ("empty_controllers", _m("controllers", []), None, "controllers", "the file holds no controller"),
    ("controllers_not_list", _m("controllers", {"pi-nh": 1}), None, "controllers", "must be a list (got dict)"),
    ("controller_not_mapping", _m("controllers", ["pi-nh"]), None, "controllers[0]",
     "must be a mapping of keys to values (got str)"),
    ("duplicate_controller_names", _m("controllers", 1, "name", "pi-nh"), "pi-nh", "controllers[1].name",
     "duplicate controller name 'pi-nh' (controllers[0])"),
    ("method_pid", _m("controllers", 0, "method", "pid"), "pi-nh", "controllers[0].method",
     "got 'pid'; expected 'pi', 'lqr', 'mpc' or 'statespace'"),
    ("method_not_the_settings", _m("controllers", 0, "method", "lqr"), "pi-nh", "controllers[0].method",
     "is 'lqr' but the settings give 'pi'"),
    ("name_not_the_settings", _m("controllers", 0, "settings", "name", "other"), "pi-nh", "controllers[0].name",
     "is 'pi-nh' but the settings give 'other'"),
    ("material_rubber", _m("controllers", 0, "material", "rubber"), "pi-nh", "controllers[0].material",
     "got 'rubber'; expected 'neo-hookean' or 'hookean'"),
    ("material_not_the_settings", _m("controllers", 0, "material", "hookean"), "pi-nh", "controllers[0].material",
     "is 'hookean' but the settings give 'neo-hookean'"),
    ("sample_time_not_the_settings", _m("controllers", 0, "sample_time", 0.002), "pi-nh", "controllers[0].sample_time",
     "is 0.002 but the settings give 0.001"),
    ("torque_limit_edited", _m("controllers", 0, "torque_limits", "u_lead", 1.0), "pi-nh",
     "controllers[0].torque_limits.u_lead", "is 1.0 but the settings give"),
    ("settings_out_of_range", _m("controllers", 0, "settings", "phase_margin", 95), "pi-nh",
     "controllers[0].settings.phase_margin", "must be below 90 (got 95)"),
    ("settings_unknown_key", _m("controllers", 2, "settings", "horizn", 5), "mpc", "controllers[2].settings.horizn",
     "unknown key 'horizn' (did you mean 'horizon'?)"),
    ("pi_section_missing", _m("controllers", 0, "pi", DROP), "pi-nh", "controllers[0].pi",
     "required for a PI controller"),
    ("pi_zone_unknown", lambda g: _set(_loop(g), ("zone",), "ghost"), "pi-nh", "controllers[0].pi.loops[0].zone",
     "expected 'unwind' (zone 'unwind' of this line), got 'ghost'"),
    ("pi_measured_empty", lambda g: _set(_loop(g), ("measured",), []), "pi-nh", "controllers[0].pi.loops[0].measured",
     "expected ['t_s1', 'v_unwind']"),
    ("pi_loop_missing", lambda g: g["controllers"][0]["pi"]["loops"].pop(), "pi-nh", "controllers[0].pi.loops",
     "expected 3 loops, one per zone (unwind, lead, rewind), got 2"),
    ("lqr_section_missing", _m("controllers", 1, "lqr", DROP), "lqr", "controllers[1].lqr",
     "required for an LQR controller"),
    ("lqr_unknown_input", lambda g: _set(_blocks(g)[0], ("inputs",), ["u_ghost"]), "lqr",
     "controllers[1].lqr.blocks[0].inputs[0]", "no signal 'u_ghost' in this line"),
    ("lqr_block_missing", lambda g: _blocks(g).pop(), "lqr", "controllers[1].lqr.blocks", "must drive each input once"),
    ("lqr_structure_not_the_settings", _m("controllers", 1, "lqr", "structure", "distributed"), "lqr",
     "controllers[1].lqr.structure", "is 'distributed' but the settings give 'decentralised'"),
    ("mpc_section_missing", _m("controllers", 2, "mpc", DROP), "mpc", "controllers[2].mpc",
     "required for an MPC controller"),
    ("mpc_horizon_edited", _m("controllers", 2, "mpc", "horizon", 5), "mpc", "controllers[2].mpc.horizon",
     "is 5 but the settings give 20"),
    ("not_yaml", "controllers: [a, b\n  : ]: x\n", "pi-nh", "", "invalid YAML at line 2"),
    ("holds_a_list", "- schema_version\n- line\n", "pi-nh", "",
     "a gain file holds a mapping (schema_version, line, controllers); got list"),
    ("empty_file", "", "pi-nh", "", "the file is empty"),
]
GAIN_IDS = [c[0] for c in GAIN_CASES]


def _check_gain_error(exc: GainFileError, file: str, path: str, expect: str) -> None:
    assert type(exc) is GainFileError
    assert isinstance(exc, ValueError)
    _check_message(exc, file, path, expect)


def test_gain_case_table_is_large_and_distinct():
    assert len(GAIN_CASES) >= 12
    assert len(set(GAIN_IDS)) == len(GAIN_IDS)


def test_good_gain_file_survives_a_yaml_round_trip(good_gains, tmp_path: Path):
    """The control for the mutations below: safe_load + safe_dump alone changes nothing."""
    good, line = good_gains
    path = tmp_path / "same.yaml"
    path.write_text(yaml.safe_dump(yaml.safe_load(good.read_text(encoding="utf-8")), sort_keys=False), encoding="utf-8")
    for name, cls in (("pi-nh", PIController), ("lqr", LQRController), ("mpc", MPCController)):
        c = load_gains(path, line, name)
        assert type(c) is cls and c.name == name
    assert isinstance(load_gains(good, line, "lqr"), LQRController)


def _changed_gain_file(good: Path, file: Path, change: Any) -> Path:
    """``file``: the text ``change``, or the good gain file with ``change(doc)`` applied."""
    if isinstance(change, str):
        file.write_text(change, encoding="utf-8")
    else:
        doc = yaml.safe_load(good.read_text(encoding="utf-8"))
        change(doc)
        file.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return file


@pytest.mark.parametrize("case, change, name, path, expect", GAIN_CASES, ids=GAIN_IDS)
def test_load_gains_rejects(good_gains, tmp_path: Path, case: str, change: Any, name: Any, path: str, expect: str):
    good, line = good_gains
    file = _changed_gain_file(good, tmp_path / f"{case}.yaml", change)
    with pytest.raises(GainFileError) as info:
        load_gains(file, line, name)
    _check_gain_error(info.value, str(file), path, expect)


# the cases gain_file_controllers refuses like load_gains: the file as a whole (YAML, schema version,
# schema of every controller, fingerprint, names); the rest is one controller's content against the line
FILE_LEVEL = {
    "schema_version_2", "schema_version_text", "schema_version_bool", "schema_version_missing", "missing_line",
    "line_not_mapping", "fingerprint_changed", "parameters_edited", "unknown_top_level_key", "misspelled_top_level_key",
    "K_not_nested", "K_inf", "gain_not_numeric", "gain_numeric_text", "gain_bool", "gain_nan", "empty_controllers",
    "controllers_not_list", "controller_not_mapping", "duplicate_controller_names", "method_pid", "material_rubber",
    "not_yaml", "holds_a_list", "empty_file",
}


@pytest.mark.parametrize("case, change, name, path, expect", GAIN_CASES, ids=GAIN_IDS)
def test_gain_file_controllers_validates_like_load_gains(good_gains, tmp_path: Path, case: str, change: Any,
                                                         name: Any, path: str, expect: str):
    good, line = good_gains
    file = _changed_gain_file(good, tmp_path / f"{case}.yaml", change)
    for with_line in (None, line):
        if case in FILE_LEVEL:
            with pytest.raises(GainFileError) as info:
                gain_file_controllers(file, with_line)
            _check_gain_error(info.value, str(file), path, expect)
        else:
            names = gain_file_controllers(file, with_line)
            assert names == [c["name"] for c in yaml.safe_load(file.read_text(encoding="utf-8"))["controllers"]]


def test_file_level_cases_exist():
    assert FILE_LEVEL <= set(GAIN_IDS), FILE_LEVEL - set(GAIN_IDS)


def test_gain_file_controllers_of_another_line(good_gains):
    good, _ = good_gains
    assert gain_file_controllers(good) == ["pi-nh", "lqr", "mpc"]
    with pytest.raises(GainFileError) as info:
        gain_file_controllers(good, _other_line())
    _check_gain_error(info.value, str(good), "line.fingerprint", "line.rollers[2].inertia is 0.002 here")


def test_load_gains_names_the_parameter_of_another_line(good_gains):
    good, _ = good_gains
    with pytest.raises(GainFileError) as info:
        load_gains(good, _other_line(), "pi-nh")
    _check_gain_error(info.value, str(good), "line.fingerprint", "the gains were designed for another line: "
                      "line.rollers[2].inertia is 0.002 here, 0.0012 in the file")


def test_load_gains_missing_file(tmp_path: Path, good_gains):
    _, line = good_gains
    missing = str(tmp_path / "no-such-gains.yaml")
    with pytest.raises(GainFileError) as info:
        load_gains(missing, line)
    assert str(info.value) == f"{missing}: no such file"


def test_gain_file_error_is_exported():
    assert tensionctl.design.GainFileError is GainFileError
    assert issubclass(GainFileError, LineFileError) and issubclass(GainFileError, ValueError)


# ------------------------------------------------------------------ tensionctl validate: every section


def _write_sections(tmp_path: Path, name: str = "design.yaml", **sections: Any) -> Path:
    """The shipped film design with sections replaced (``section=DROP`` removes one)."""
    data = read_yaml(DESIGN)
    for key, value in sections.items():
        if value is DROP:
            data.pop(key, None)
        else:
            data[key] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _validate_refuses(file: Path, path: str, expect: str) -> str:
    stderr = _refused_in_one_line(_runner().invoke(cli, ["validate", str(file)]), file, path, expect)
    for leak in LEAKS:
        assert leak not in stderr, stderr
    return stderr


@pytest.mark.parametrize("name, controllers, path, expect", CASES, ids=IDS)
def test_cli_validate_rejects_controllers_as_design_does(tmp_path: Path, name: str, controllers: Any, path: str,
                                                         expect: str):
    file = _write_design(tmp_path, controllers)
    stderr = _validate_refuses(file, path, expect)
    design = _runner().invoke(cli, ["design", str(file), "-o", str(tmp_path / "g.yaml")])
    assert _stderr(design) == stderr  # the same message, word for word


REQUIREMENT_CASES: list[tuple[str, Any, str, str]] = [
    ("not_mapping", [6, 30], "requirements", "must be a mapping of keys to values (got list)"),
    ("misspelled_key", {"phase_margin": 30}, "requirements.phase_margin",
     "unknown key 'phase_margin' (did you mean 'phase_margin_deg'?)"),
    ("negative_gain_margin", {"gain_margin_db": -1}, "requirements.gain_margin_db", "must not be negative (got -1)"),
    ("margin_as_text", {"disk_margin": "0.1"}, "requirements.disk_margin", "must be a number (got '0.1')"),
    ("nan_phase_margin", {"phase_margin_deg": math.nan}, "requirements.phase_margin_deg", "must be finite (got nan)"),
    ("law_rubber", {"laws": ["rubber"]}, "requirements.laws[0]", "got 'rubber'; expected 'neo-hookean' or 'hookean'"),
    ("step_settling_zero", {"step": {"settling_time": 0}}, "requirements.step.settling_time", "must be positive (got 0)"),
    ("step_misspelled", {"step": {"overshot_pct": 30}}, "requirements.step.overshot_pct",
     "unknown key 'overshot_pct' (did you mean 'overshoot_pct'?)"),
    ("unknown_controller", {"controllers": {"ghost": {"gain_margin_db": 3}}}, "requirements.controllers.ghost",
     "no such controller; controllers: lqr, mpc, pi, pi-hookean"),
    ("override_unknown_key", {"controllers": {"pi": {"laws": ["hookean"]}}}, "requirements.controllers.pi.laws",
     "unknown key 'laws'"),
]

SCENARIO_CASES: list[tuple[str, Any, str, str]] = [
    ("not_list", {"name": "x", "duration": 1}, "scenarios", "must be a list (got dict)"),
    ("negative_duration", [{"name": "x", "duration": -1}], "scenarios[0].duration", "must be positive (got -1)"),
    ("inf_duration", [{"name": "x", "duration": math.inf}], "scenarios[0].duration", "must be finite (got inf)"),
    ("step_on_a_span_without_setpoint", [{"name": "x", "duration": 1,
                                          "tension_steps": [{"span": "s2", "time": 0, "size": 1}]}],
     "scenarios[0].tension_steps[0].span", "not a zone's setpoint span; those are: s1, s3"),
    ("torque_on_unknown_roller", [{"name": "x", "duration": 1,
                                   "torque_steps": [{"roller": "ghost", "time": 0, "size": 1}]}],
     "scenarios[0].torque_steps[0].roller", "no such roller; rollers: unwind, idler1, lead, rewind"),
    ("ramp_ends_before_start", [{"name": "x", "duration": 1, "speed_ramps": [{"start": 2, "end": 1, "size": 0.1}]}],
     "scenarios[0].speed_ramps[0].end", "must be after start"),
    ("builtin_name", [{"name": "setpoint-step", "duration": 1}], "scenarios[0].name",
     "'setpoint-step' is already a scenario name"),
    ("duplicate_name", [{"name": "x", "duration": 1}, {"name": "x", "duration": 2}], "scenarios[1].name",
     "'x' is already a scenario name"),
    ("misspelled_key", [{"name": "x", "duration": 1, "sed": 3}], "scenarios[0].sed",
     "unknown key 'sed' (did you mean 'seed'?)"),
]


@pytest.mark.parametrize("name, requirements, path, expect", REQUIREMENT_CASES, ids=[c[0] for c in REQUIREMENT_CASES])
def test_cli_validate_rejects_requirements(tmp_path: Path, name: str, requirements: Any, path: str, expect: str):
    _validate_refuses(_write_sections(tmp_path, requirements=requirements), path, expect)


@pytest.mark.parametrize("name, scenarios, path, expect", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_cli_validate_rejects_scenarios(tmp_path: Path, name: str, scenarios: Any, path: str, expect: str):
    _validate_refuses(_write_sections(tmp_path, scenarios=scenarios), path, expect)


def test_cli_validate_rejects_a_bad_line_in_a_design_file(tmp_path: Path):
    data = read_yaml(DESIGN)
    data["line"]["rollers"][1]["radius"] = -0.025
    file = tmp_path / "design.yaml"
    file.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    _validate_refuses(file, "line.rollers[1].radius", "must be positive (got -0.025)")


def test_cli_validate_checks_requirements_against_the_controllers(tmp_path: Path):
    """Requirements for a controller of the file are fine; without controllers the same
    override names none."""
    ok = _write_sections(tmp_path, "ok.yaml", requirements={"controllers": {"mpc": {"phase_margin_deg": 10}}})
    assert _runner().invoke(cli, ["validate", str(ok)]).exit_code == 0
    bad = _write_sections(tmp_path, "bad.yaml", controllers=DROP,
                          requirements={"controllers": {"mpc": {"phase_margin_deg": 10}}})
    _validate_refuses(bad, "requirements.controllers.mpc", "no such controller")


def test_cli_validate_accepts_line_files_and_full_design_files(tmp_path: Path):
    """A line file with no design sections (under ``line:`` or at top level) still validates;
    so does a design file with every section, and every shipped design."""
    line_only = _write_sections(tmp_path, "line.yaml", controllers=DROP, requirements=DROP, scenarios=DROP)
    bare = tmp_path / "bare.yaml"
    bare.write_text(yaml.safe_dump(read_yaml(DESIGN)["line"], sort_keys=False), encoding="utf-8")
    full = _write_sections(tmp_path, "full.yaml")
    shipped = sorted(str(p) for p in DESIGN.parent.glob("*.yaml"))
    result = _runner().invoke(cli, ["validate", str(line_only), str(bare), str(full), *shipped])
    assert result.exit_code == 0, (result.output, _stderr(result))
    out = _stdout(result).splitlines()
    assert out[0] == f"{line_only}: ok (opp-film-4roll: 4 rollers, 3 zones)"
    assert out[1] == f"{bare}: ok (opp-film-4roll: 4 rollers, 3 zones)"
    assert out[2] == f"{full}: ok (opp-film-4roll: 4 rollers, 3 zones, 4 controllers, requirements, 1 scenario)"
    assert len(out) == 3 + len(shipped) and all(": ok (" in o for o in out)
