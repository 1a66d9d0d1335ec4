"""Malformed line files: every problem is one ``LineFileError`` naming the file, field path and problem.

The corpus lives in ``tests/data/malformed/``: one problem per file; the first line of each
file is ``# expect: <text the error message must contain>``, the second says what is wrong.
It includes hostile files (alias bombs, cycles, nesting 51 deep, every physical field at
1e308 and 1e-308, over-long integers, huge strings); inputs too large to commit (10,000-deep
nesting, a thousand rollers) are generated below.  Gain files have their own corpus,
``tests/data/malformed_gains/``, in the same format.
The same files go through the command line, which must exit 2 with a one-line message and
never a traceback.  Elements built in code (``Roller``, ``Span``, ``Web``, ``Line``) raise
``LineError`` with the field path.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


from lines import cli_runner as _runner, stderr_of as _stderr, stdout_of as _stdout
from tensionctl import LineError, LineFileError, load_line
from tensionctl.cli import cli
from tensionctl.line import Line, Roller, Span, Web
from tensionctl.linefile import line_from_mapping, read_yaml

CORPUS = Path(__file__).parent / "data" / "malformed"
FILES = sorted(CORPUS.glob("*.yaml"), key=lambda p: (int(p.name.split("_")[0]), p.name))
MIN_FILES = 175
MAX_MESSAGE = 600  # characters: a value quoted in a message is cut, however large it is
GAIN_CORPUS = Path(__file__).parent / "data" / "malformed_gains"
GAIN_FILES = sorted(GAIN_CORPUS.glob("*.yaml"), key=lambda p: (int(p.name.split("_")[0]), p.name))

# A valid design file (the positive control every malformed file is a variation of).
VALID_LINE = """\
line:
  name: pet-film-4roll
  web: {material: neo-hookean, youngs_modulus: 4.0e9, width: 0.3, thickness: 5.0e-5, density: 1390}
  speed: 1.0
  transport: kinematic
  wound_tension: 0.0
  master: lead
  rollers:
    - {name: unwind, kind: unwind, core_radius: 0.04, radius: 0.065, inertia: 8.5e-3, friction: 1e-3, torque_gain: 1.0}
    - {name: idler1, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 2.0e-4}
    - {name: lead, kind: driven, radius: 0.025, inertia: 1.1e-3, friction: 5.0e-4, torque_gain: 1.0}
    - {name: rewind, kind: rewind, core_radius: 0.02, radius: 0.026, inertia: 1.1e-3, friction: 1.0e-3}
  spans:
    - {name: s1, length: 0.75, tension: 14.0}
    - {name: s2, length: 1.2}
    - {name: s3, length: 1.25, tension: 14.0}
"""

EXIT_BAD_INPUT = 2


def _header(path: Path) -> tuple[str, str]:
    """(expected text, description) from the file's two comment lines (read as bytes: not all files are UTF-8)."""
    lines = path.read_bytes().splitlines()
    assert len(lines) >= 2, f"{path.name}: needs the '# expect:' line and a description line"
    first, second = lines[0].decode("ascii"), lines[1].decode("ascii")
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    assert second.startswith("# ") and len(second) > 4, f"{path.name}: second line must describe the problem"
    expect = first[len("# expect: "):].strip()
    assert expect, f"{path.name}: empty expectation"
    return expect, second[2:]


def _ids(paths: list[Path]) -> list[str]:
    return [p.stem for p in paths]


def _console_script() -> list[str]:
    """The installed ``tensionctl`` script (this interpreter's first), else ``python -m tensionctl.cli``."""
    exe = shutil.which("tensionctl", path=os.path.dirname(sys.executable)) or shutil.which("tensionctl")
    return [exe] if exe else [sys.executable, "-m", "tensionctl.cli"]


# ------------------------------------------------------------------ the corpus itself


def test_corpus_is_complete():
    assert len(FILES) >= MIN_FILES, f"only {len(FILES)} malformed files in {CORPUS} (need >= {MIN_FILES})"
    numbers = []
    for path in FILES:
        m = re.fullmatch(r"(\d\d\d?)_[a-z0-9_]+\.yaml", path.name)
        assert m, f"{path.name}: name must be NN_short_name.yaml (NNN from 100)"
        numbers.append(int(m.group(1)))
        _header(path)
    assert numbers == list(range(1, len(FILES) + 1)), "files must be numbered 01, 02, ... without gaps or repeats"
    assert not [p for p in CORPUS.iterdir() if p.suffix != ".yaml"], "only .yaml files belong in the corpus"


def test_expectations_are_distinct():
    """Each file tests its own problem: no two files expect the same text."""
    expects = [_header(p)[0] for p in FILES]
    dupes = {e for e in expects if expects.count(e) > 1}
    assert not dupes, f"several files expect the same message: {sorted(dupes)}"


# ------------------------------------------------------------------ load_line


def _check_message(exc: LineFileError, file: str, expect: str) -> str:
    msg = str(exc)
    assert isinstance(exc, ValueError)
    assert exc.file == file
    assert msg.startswith(f"{file}: "), msg
    assert expect in msg, f"expected {expect!r} in {msg!r}"
    assert "\n" not in msg and "\r" not in msg, f"message is not a single line: {msg!r}"
    assert len(msg) <= MAX_MESSAGE + len(file), f"message of {len(msg)} characters: {msg[:200]!r}..."
    # the field path is the one right after the file name
    assert msg.startswith(f"{file}: {exc.path}: " if exc.path else f"{file}: "), msg
    # no pydantic wording or links leak through
    for leak in ("Input should", "validation error", "errors.pydantic.dev", "Traceback"):
        assert leak not in msg, f"{leak!r} leaked into {msg!r}"
    return msg


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_load_line_rejects(path: Path):
    expect, _ = _header(path)
    file = str(path)
    with pytest.raises(LineFileError) as info:
        load_line(file)
    exc = info.value
    assert type(exc) is LineFileError
    assert exc.__cause__ is None, f"chained {type(exc.__cause__).__name__} would show in tracebacks"
    _check_message(exc, file, expect)


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_load_line_names_file_as_given(path: Path, monkeypatch: pytest.MonkeyPatch):
    """A relative path and a pathlib.Path appear in the message exactly as the caller wrote them."""
    expect, _ = _header(path)
    monkeypatch.chdir(CORPUS.parent)
    relative = os.path.join(CORPUS.name, path.name)
    with pytest.raises(LineFileError) as info:
        load_line(relative)
    _check_message(info.value, relative, expect)
    with pytest.raises(LineFileError) as info:
        load_line(Path(relative))
    _check_message(info.value, relative, expect)


@pytest.mark.parametrize("path", [p for p in FILES if "bare_line" in p.name], ids=_ids([p for p in FILES if "bare_line" in p.name]))
def test_bare_line_paths_start_with_line(path: Path):
    """A file with the line's keys at top level reports paths as if they sat under ``line:``."""
    assert "line:" not in path.read_text(encoding="utf-8").splitlines()[2:], f"{path.name} is not a bare-line file"
    with pytest.raises(LineFileError) as info:
        load_line(path)
    assert info.value.path.startswith("line."), info.value.path


def test_corpus_has_bare_line_files():
    assert len([p for p in FILES if "bare_line" in p.name]) >= 2


# ------------------------------------------------------------------ the command line


@pytest.mark.parametrize("path", FILES, ids=_ids(FILES))
def test_cli_params_rejects(path: Path):
    expect, _ = _header(path)
    result = _runner().invoke(cli, ["params", str(path)])
    stderr = _stderr(result)
    assert result.exit_code == EXIT_BAD_INPUT, (result.exit_code, result.output)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "error:" in stderr and path.name in stderr, stderr
    assert stderr.startswith(f"error: {path}: "), stderr
    assert expect in stderr, stderr
    assert stderr.count("\n") == 1, f"message is not one line: {stderr!r}"
    assert _stdout(result) == "", _stdout(result)
    assert "Traceback" not in result.output and "Traceback" not in stderr


def test_cli_validate_stops_at_first_bad_file(tmp_path: Path):
    good = tmp_path / "good.yaml"
    good.write_text(VALID_LINE, encoding="utf-8")
    bad = next(p for p in FILES if "radius_negative" in p.name)
    result = _runner().invoke(cli, ["validate", str(good), str(bad)])
    assert result.exit_code == EXIT_BAD_INPUT
    assert f"{good}: ok" in _stdout(result)
    assert _stderr(result).startswith(f"error: {bad}: line.rollers[1].radius: must be positive")
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    "name", ["radius_negative", "invalid_yaml_syntax", "not_utf8", "misspelled_roller_key", "slack_span"]
)
def test_console_script_exit_code(name: str):
    path = next(p for p in FILES if p.stem.endswith(name))
    expect, _ = _header(path)
    proc = subprocess.run(
        [*_console_script(), "params", str(path)], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == EXIT_BAD_INPUT, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    assert proc.stderr.startswith(f"error: {path}: "), proc.stderr
    assert expect in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stdout == ""


# ------------------------------------------------------------------ paths that are not files


def test_nonexistent_path(tmp_path: Path):
    missing = str(tmp_path / "no-such-line.yaml")
    with pytest.raises(LineFileError) as info:
        load_line(missing)
    assert str(info.value) == f"{missing}: no such file"
    result = _runner().invoke(cli, ["params", missing])
    assert result.exit_code == EXIT_BAD_INPUT
    assert _stderr(result) == f"error: {missing}: no such file\n"
    assert "Traceback" not in result.output


def test_directory_path(tmp_path: Path):
    folder = str(tmp_path)
    with pytest.raises(LineFileError) as info:
        load_line(folder)
    assert str(info.value) == f"{folder}: is a directory, not a YAML file"
    result = _runner().invoke(cli, ["params", folder])
    stderr = _stderr(result)
    assert result.exit_code == EXIT_BAD_INPUT
    assert "is a directory" in stderr and folder in stderr, stderr
    assert "Traceback" not in result.output and "Traceback" not in stderr


def test_directory_path_console_script(tmp_path: Path):
    proc = subprocess.run(
        [*_console_script(), "params", str(tmp_path)], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == EXIT_BAD_INPUT
    assert "is a directory" in proc.stderr and "Traceback" not in proc.stderr


# ------------------------------------------------------------------ positive controls


def test_valid_line_loads(tmp_path: Path):
    path = tmp_path / "valid.yaml"
    path.write_text(VALID_LINE, encoding="utf-8")
    line = load_line(path)
    assert line.name == "pet-film-4roll"
    assert [r.name for r in line.rollers] == ["unwind", "idler1", "lead", "rewind"]
    assert line.master == "lead"
    result = _runner().invoke(cli, ["params", str(path)])
    assert result.exit_code == 0, _stderr(result)
    assert "pet-film-4roll" in _stdout(result)


def test_valid_bare_line_loads(tmp_path: Path):
    bare = "".join(l[2:] for l in VALID_LINE.splitlines(keepends=True)[1:])
    path = tmp_path / "bare.yaml"
    path.write_text(bare, encoding="utf-8")
    assert load_line(path) == load_line(_write(tmp_path / "design.yaml", VALID_LINE))


def test_merge_keys_are_not_duplicates(tmp_path: Path):
    """``<<: *anchor`` merges (YAML's way to share roller defaults) load; explicit keys override merged ones."""
    text = VALID_LINE.replace(
        "    - {name: idler1, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 2.0e-4}\n",
        "    - &idler {name: idler1, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 2.0e-4}\n",
    ).replace(
        "    - {name: lead, kind: driven, radius: 0.025, inertia: 1.1e-3, friction: 5.0e-4, torque_gain: 1.0}\n",
        "    - {<<: *idler, name: lead, kind: driven, friction: 5.0e-4, torque_gain: 1.0}\n",
    )
    assert "<<: *idler" in text
    line = load_line(_write(tmp_path / "merge.yaml", text))
    assert line == load_line(_write(tmp_path / "plain.yaml", VALID_LINE))


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ elements built in code

WEB = dict(material="neo-hookean", youngs_modulus=4.0e9, width=0.3, thickness=5.0e-5, density=1390.0)
IDLER = dict(name="idler1", kind="idle", radius=0.025, inertia=1.1e-3, friction=2.0e-4)


def _rollers(**changes: dict) -> list[Roller]:
    specs = {
        "unwind": dict(name="unwind", kind="unwind", core_radius=0.04, radius=0.065, inertia=8.5e-3, friction=1e-3),
        "idler1": dict(IDLER),
        "lead": dict(name="lead", kind="driven", radius=0.025, inertia=1.1e-3, friction=5.0e-4),
        "rewind": dict(name="rewind", kind="rewind", core_radius=0.02, radius=0.026, inertia=1.1e-3, friction=1e-3),
    }
    for name, change in changes.items():
        specs[name].update(change)
    return [Roller(**s) for s in specs.values()]


def _spans() -> list[Span]:
    return [Span("s1", 0.75, 14.0), Span("s2", 1.2), Span("s3", 1.25, 14.0)]


def _line(**changes) -> Line:
    kwargs = dict(name="pet-film-4roll", web=Web(**WEB), speed=1.0, rollers=_rollers(), spans=_spans(), master="lead",
                  transport="kinematic")  # as VALID_LINE states it (the default is mass-balance)
    kwargs.update(changes)
    return Line(**kwargs)


def test_code_built_line_is_valid(tmp_path: Path):
    assert _line().zones[0].spans == (0, 1)
    assert _line() == load_line(_write(tmp_path / "valid.yaml", VALID_LINE))


@pytest.mark.parametrize(
    "changes, path, words",
    [
        (dict(radius=-0.025), "radius", "must be positive (got -0.025)"),
        (dict(radius="0.025"), "radius", "must be a number (got '0.025')"),
        (dict(radius=True), "radius", "must be a number (got True)"),
        (dict(inertia=0.0), "inertia", "must be positive"),
        (dict(friction=-1e-4), "friction", "must not be negative"),
        (dict(friction=math.nan), "friction", "must be finite"),
        (dict(kind="spindle"), "kind", "unknown roller kind 'spindle'"),
        (dict(torque_gain=1.0), "torque_gain", "an idle roller has no motor"),
        (dict(core_radius=0.01), "core_radius", "only the unwind and rewind rolls"),
        (dict(name="idler 1"), "name", "name must be letters"),
        (dict(name="idler1\n"), "name", "name must be letters"),  # a trailing newline is not a name
        (dict(name=7), "name", "name must be letters"),
        (dict(name="i" * 65), "name", "name must be at most 64 characters (got 65"),
        (dict(radius=1e-308), "radius", "must be between 1e-4 and 10 m (got 1e-308)"),
        (dict(radius=10**400), "radius", "must be a number of magnitude below about 1.8e308"),
        (dict(inertia=1e308), "inertia", "must be between 1e-9 and 1e7 kg m2 (got 1e+308)"),
        (dict(friction=1e-300), "friction", "must be 0 or between 1e-15 and 1e4 N m s/rad"),
        (dict(friction=0.0), None, None),  # frictionless: valid
        (dict(inertia=1e-7, radius=1e-4, friction=1e4), None, None),  # valid extremes
    ],
)
def test_roller_in_code(changes: dict, path: str | None, words: str | None):
    if path is None:
        Roller(**{**IDLER, **changes})
        return
    with pytest.raises(LineError) as info:
        Roller(**{**IDLER, **changes})
    assert info.value.path == path
    assert words in info.value.problem
    assert not isinstance(info.value, LineFileError)


@pytest.mark.parametrize(
    "kwargs, path, words",
    [
        (dict(kind="unwind", radius=0.065), "core_radius", "required for the unwind roll"),
        (dict(kind="rewind", core_radius=0.03, radius=0.026), "radius", "below its core radius"),
        (dict(kind="unwind", core_radius=0.02, radius=0.065, full_radius=0.06), "radius", "above its full radius"),
        (dict(kind="driven", torque_gain=0.0), "torque_gain", "must be positive"),
        (dict(kind="driven", torque_gain=-1.0), "torque_gain", "must be positive"),
    ],
)
def test_roll_in_code(kwargs: dict, path: str, words: str):
    with pytest.raises(LineError) as info:
        Roller(**{**IDLER, **kwargs})
    assert (info.value.path, words in info.value.problem) == (path, True), str(info.value)


@pytest.mark.parametrize(
    "kwargs, path, words",
    [
        (dict(length=0.0), "length", "must be positive"),
        (dict(length=math.inf), "length", "must be finite"),
        (dict(tension=0.0), "tension", "must be positive"),
        (dict(tension=-3.0), "tension", "must be positive"),
        (dict(name="s 1"), "name", "name must be letters"),
    ],
)
def test_span_in_code(kwargs: dict, path: str, words: str):
    with pytest.raises(LineError) as info:
        Span(**{"name": "s1", "length": 0.75, **kwargs})
    assert info.value.path == path and words in info.value.problem, str(info.value)


@pytest.mark.parametrize(
    "kwargs, path, words",
    [
        (dict(material="rubber"), "material", "unknown material 'rubber'"),
        (dict(youngs_modulus=0.0), "youngs_modulus", "must be positive"),
        (dict(width=-0.3), "width", "must be positive"),
        (dict(thickness=math.nan), "thickness", "must be finite"),
        (dict(density="1390"), "density", "must be a number"),
    ],
)
def test_web_in_code(kwargs: dict, path: str, words: str):
    with pytest.raises(LineError) as info:
        Web(**{**WEB, **kwargs})
    assert info.value.path == path and words in info.value.problem, str(info.value)


@pytest.mark.parametrize(
    "changes, path, words",
    [
        (dict(name="pet film"), "line.name", "name must be letters"),
        (dict(speed=0.0), "line.speed", "must be positive"),
        (dict(wound_tension=-1.0), "line.wound_tension", "must not be negative"),
        (dict(transport="warp"), "line.transport", "unknown transport 'warp'"),
        (dict(master="nobody"), "line.master", "unknown roller 'nobody'"),
        (dict(master="idler1"), "line.master", "is idle; the master must be driven"),
        (dict(spans=_spans()[:2]), "line.spans", "expected 3 spans"),
        (dict(rollers=_rollers()[:1], spans=[]), "line.rollers", "at least an unwind and a rewind"),
        (dict(rollers=_rollers()[1:] + _rollers()[-1:]), "line.rollers[0].kind", "must be the unwind roll"),
        (dict(rollers=_rollers(idler1=dict(name="lead"))), "line.rollers[2].name", "duplicate name 'lead'"),
        (dict(spans=[Span("s1", 0.75, 14.0), Span("s2", 1.2, 14.0), Span("s3", 1.25, 14.0)]),
         "line.spans[1].tension", "2 tension setpoints"),
        (dict(spans=[Span("s1", 0.75), Span("s2", 1.2, 14.0), Span("s3", 1.25, 14.0)],
              rollers=_rollers(idler1=dict(friction=1.0))), "line.spans[0]", "steady tension in span 's1'"),
        (dict(rollers=_rollers(unwind=dict(radius=9.0), rewind=dict(radius=9.0))), "line.rollers[3].full_radius",
         "(all the web of both rolls on the rewind) is above 10 m"),
    ],
)
def test_line_in_code(changes: dict, path: str, words: str):
    with pytest.raises(LineError) as info:
        _line(**changes)
    assert info.value.path == path and words in info.value.problem, str(info.value)
    assert str(info.value) == f"{path}: {info.value.problem}"


def test_line_from_mapping_raises_line_error_with_path(tmp_path: Path):
    """The in-memory loader gives the same field path, without a file name."""
    data = read_yaml(_write(tmp_path / "line.yaml", VALID_LINE))
    data["line"]["rollers"][1]["radius"] = -0.025
    with pytest.raises(LineError) as info:
        line_from_mapping(data)
    assert not isinstance(info.value, LineFileError)
    assert info.value.path == "line.rollers[1].radius"
    assert str(info.value) == "line.rollers[1].radius: must be positive (got -0.025)"


def test_within_prefixes_paths():
    err = LineError("radius", "must be positive")
    assert err.within("line.rollers[1]").path == "line.rollers[1].radius"
    assert LineError("[2]", "x").within("line.rollers").path == "line.rollers[2]"
    assert LineError("", "x").within("line.web").path == "line.web"


# ------------------------------------------------------------------ hostile input generated here
# (too large to commit: the loader refuses it while reading, so none of it is ever expanded)


def _refused(tmp_path: Path, name: str, text: str, expect: str) -> None:
    path = _write(tmp_path / name, text)
    with pytest.raises(LineFileError) as info:
        load_line(path)
    _check_message(info.value, str(path), expect)
    result = _runner().invoke(cli, ["params", str(path)])
    assert result.exit_code == EXIT_BAD_INPUT, (result.exit_code, repr(result.exception))
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    stderr = _stderr(result)
    assert stderr.startswith(f"error: {path}: ") and expect in stderr and stderr.count("\n") == 1, stderr[:300]


DEEP = "lists and mappings nested more than 50 deep"


@pytest.mark.parametrize(
    "name, text",
    [
        ("flow_list_10000", "line: " + "[" * 10_000 + "]" * 10_000 + "\n"),
        ("flow_mapping_10000", "line: " + "{a: " * 10_000 + "1" + "}" * 10_000 + "\n"),
        ("flow_unclosed_10000", "line:\n  speed: " + "[" * 10_000 + "\n"),
        ("block_sequence_5000", "line:\n  speed:\n    " + "- " * 5_000 + "1.0\n"),
        ("block_mapping_5000", "".join(" " * i + f"k{i}:\n" for i in range(5_000)) + " " * 5_000 + "v: 1\n"),
        ("speed_10000_deep", VALID_LINE.replace("  speed: 1.0\n", "  speed: " + "[" * 10_000 + "1" + "]" * 10_000 + "\n")),
    ],
)
def test_deep_nesting_is_refused_without_recursion_error(tmp_path: Path, name: str, text: str):
    """10,000-deep flow and 5,000-deep block nesting: a one-line error at the 51st level, no RecursionError."""
    _refused(tmp_path, f"{name}.yaml", text, DEEP)


def test_nesting_50_deep_is_allowed(tmp_path: Path):
    """The limit is on depth beyond 50, not on nesting as such: 50 levels parse (and the schema then
    says the speed is not a number)."""
    text = VALID_LINE.replace("  speed: 1.0\n", "  speed: " + "[" * 48 + "1" + "]" * 48 + "\n")
    _refused(tmp_path, "deep48.yaml", text, "line.speed: must be a number (got [[[[...]]]])")


def _bomb(levels: int, width: int, indent: str = "    ") -> str:
    rows = [f"{indent}- &a0 [" + ", ".join(["lol"] * width) + "]"]
    rows += [f"{indent}- &a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]" for k in range(1, levels)]
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize("levels, width", [(30, 2), (10, 10), (4, 1000)])
def test_alias_bombs_are_refused_while_reading(tmp_path: Path, levels: int, width: int):
    """2^30, 10^10 and 10^12 nodes if expanded: refused at the alias that passes the budget."""
    text = VALID_LINE.replace("  speed: 1.0\n", "  speed:\n" + _bomb(levels, width))
    _refused(tmp_path, f"bomb_{levels}x{width}.yaml", text, "aliases expand to more than 10000 nodes")


def test_alias_bomb_console_script(tmp_path: Path):
    """The installed command on a billion-laughs file: exit 2 at once, one line, no traceback."""
    path = _write(tmp_path / "bomb.yaml", VALID_LINE.replace("  speed: 1.0\n", "  speed:\n" + _bomb(9, 9)))
    proc = subprocess.run([*_console_script(), "validate", str(path)], capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == EXIT_BAD_INPUT, (proc.returncode, proc.stderr[-500:])
    assert proc.stderr.startswith(f"error: {path}: invalid YAML at line ") and proc.stderr.count("\n") == 1
    assert "aliases expand" in proc.stderr and "Traceback" not in proc.stderr


def test_legitimate_aliases_load(tmp_path: Path):
    """A 50-roller line whose idlers all merge one default (<<: *idler) stays within the alias budget."""
    n = 50
    rollers = ["    - {name: unwind, kind: unwind, core_radius: 0.04, radius: 0.065, inertia: 8.5e-3, friction: 1e-3}",
               "    - &idler {name: i1, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 2.0e-6}"]
    rollers += [f"    - {{<<: *idler, name: i{k}}}" for k in range(2, n - 1)]
    rollers += ["    - {<<: *idler, name: lead, kind: driven, torque_gain: 1.0}",
                "    - {name: rewind, kind: rewind, core_radius: 0.02, radius: 0.026, inertia: 1.1e-3, friction: 1e-3}"]
    m = len(rollers) - 1
    spans = [f"    - {{name: s{j}, length: 0.5{', tension: 14.0' if j in (0, m - 1) else ''}}}" for j in range(m)]
    text = ("line:\n  name: many-idlers\n"
            "  web: {material: neo-hookean, youngs_modulus: 4.0e9, width: 0.3, thickness: 5.0e-5, density: 1390}\n"
            "  speed: 1.0\n  master: lead\n  rollers:\n" + "\n".join(rollers) + "\n  spans:\n" + "\n".join(spans) + "\n")
    line = load_line(_write(tmp_path / "many.yaml", text))
    assert line.n_rollers == n + 1 and line.rollers[5].inertia == 1.1e-3


def test_too_many_rollers(tmp_path: Path):
    n = 1001
    rollers = ["    - {name: unwind, kind: unwind, core_radius: 0.04, radius: 0.065, inertia: 8.5e-3, friction: 1e-3}"]
    rollers += [f"    - {{name: i{k}, kind: idle, radius: 0.025, inertia: 1.1e-3, friction: 0}}" for k in range(1, n - 1)]
    rollers += ["    - {name: rewind, kind: rewind, core_radius: 0.02, radius: 0.026, inertia: 1.1e-3, friction: 1e-3}"]
    spans = [f"    - {{name: s{j}, length: 0.5{', tension: 14.0' if j == 0 else ''}}}" for j in range(n - 1)]
    text = ("line:\n  name: too-long\n"
            "  web: {material: neo-hookean, youngs_modulus: 4.0e9, width: 0.3, thickness: 5.0e-5, density: 1390}\n"
            "  speed: 1.0\n  rollers:\n" + "\n".join(rollers) + "\n  spans:\n" + "\n".join(spans) + "\n")
    _refused(tmp_path, "too-many.yaml", text, "line.rollers: a line has at most 1000 rollers (got 1001)")


def test_shorten_bounds_any_value():
    from tensionctl.errors import QUOTE_LIMIT, shorten

    cyclic: list = []
    cyclic.append(cyclic)
    nested: list = [1]
    for _ in range(10_000):  # deeper than repr() could go
        nested = [nested]
    for value in ("x" * 10**6, list(range(10**5)), {str(k): k for k in range(10**4)}, 16**5000, -(10**400), cyclic,
                  nested, b"\0" * 10**5, 1e308, float("nan")):
        text = shorten(value)
        assert len(text) <= QUOTE_LIMIT, text
    assert shorten(1e-308) == "1e-308" and shorten("ab") == "'ab'" and shorten(True) == "True"


def test_error_backstop_bounds_messages():
    """A message that quotes a value without shorten() is still cut (errors.PROBLEM_LIMIT)."""
    err = LineFileError("f.yaml", "line.x", "got " + "y" * 10**6)
    assert len(str(err)) < 1100 and "characters cut" in str(err)


# ------------------------------------------------------------------ gain files


def _gain_line() -> Line:
    return load_line(Path(__file__).parents[1] / "designs" / "opp-film-4roll.yaml")


def test_gain_corpus_is_complete():
    assert len(GAIN_FILES) >= 20
    numbers = []
    for path in GAIN_FILES:
        m = re.fullmatch(r"(\d\d)_[a-z0-9_]+\.yaml", path.name)
        assert m, f"{path.name}: name must be NN_short_name.yaml"
        numbers.append(int(m.group(1)))
        _header(path)
    assert numbers == list(range(1, len(GAIN_FILES) + 1))
    expects = [_header(p)[0] for p in GAIN_FILES]
    assert len(set(expects)) == len(expects), "several gain files expect the same message"


@pytest.mark.parametrize("path", GAIN_FILES, ids=_ids(GAIN_FILES))
def test_load_gains_rejects(path: Path):
    from tensionctl.design import gain_file_controllers, load_gains
    from tensionctl.design.gains import GainFileError

    expect, _ = _header(path)
    line = _gain_line()
    for load in (lambda: load_gains(str(path), line), lambda: gain_file_controllers(str(path), line)):
        with pytest.raises(GainFileError) as info:
            load()
        assert info.value.__cause__ is None
        _check_message(info.value, str(path), expect)


@pytest.mark.parametrize(
    "name, text",
    [
        ("parameters_10000_deep", "schema_version: 1\nline:\n  parameters:\n    speed: " + "[" * 10_000 + "]" * 10_000 + "\n"),
        ("controllers_5000_deep", "schema_version: 1\ncontrollers:\n  " + "- " * 5_000 + "x\n"),
        ("parameters_bomb_30x2", "schema_version: 1\nline:\n  parameters:\n    speed:\n" + _bomb(30, 2, "      ")),
    ],
)
def test_hostile_gain_files_generated(tmp_path: Path, name: str, text: str):
    from tensionctl.design import load_gains
    from tensionctl.design.gains import GainFileError

    path = _write(tmp_path / f"{name}.yaml", text)
    with pytest.raises(GainFileError) as info:
        load_gains(path, _gain_line())
    _check_message(info.value, str(path), "aliases expand" if "bomb" in name else DEEP)


def test_fingerprint_of_odd_parameters_does_not_raise():
    """The fingerprint is computed from a gain file's own parameters: those a person mangled
    (keys of mixed types, an integer too long to print) have none, and nothing raises."""
    from tensionctl.design.gains import _digest

    assert _digest({"a": {1: "x", "b": 2}}) is None
    assert _digest({"a": 16**5000}) is None
    assert _digest({"a": 1.0}).startswith("sha256:")


def test_readme_documents_every_range():
    """README's *Plausible values* table has one row per physical field, with the bounds the code checks."""
    from tensionctl.line import RANGES, _num

    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    rows = {}
    for row in readme.split("### Plausible values", 1)[1].split("\n\n", 3)[2].splitlines()[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        rows[cells[0].strip("`").split(".")[-1]] = cells[2]
    assert set(rows) == set(RANGES)
    for key, r in RANGES.items():
        want = f"{_num(r.low)} .. {_num(r.high)}"
        assert rows[key] == (f"0 or {want}" if r.zero else want), (key, rows[key])
