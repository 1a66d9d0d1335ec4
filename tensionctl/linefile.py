"""Reading line and design files (YAML) into :class:`~tensionctl.line.Line` objects.

The file's structure (keys, types, required fields, allowed names) is checked by a pydantic
schema; values and topology are checked by the dataclasses of :mod:`tensionctl.line`.  Every
problem becomes one :class:`~tensionctl.errors.LineFileError` whose message names the file,
the field path and what is wrong, e.g.::

    designs/film.yaml: line.rollers[1].radius: must be positive (got -0.025)

YAML is read with two corrections to PyYAML's YAML 1.1 habits: numbers such as ``1e-3``
(no dot) are floats, as in YAML 1.2, and a key given twice in one mapping is an error
rather than silently taking the last value.  Reading is bounded, so that no file, however
hostile, makes the loader hang or overflow the stack: lists and mappings may be nested at
most :data:`MAX_DEPTH` deep, aliases (``*name``) may expand to at most
:data:`MAX_ALIAS_NODES` nodes in all (a "billion laughs" file is refused while it is read,
before anything expands it) and may not refer to a node that contains them.  Values quoted
in error messages are cut to :data:`~tensionctl.errors.QUOTE_LIMIT` characters.
"""

from __future__ import annotations

import difflib
import os
import re
from pathlib import Path
from typing import Annotated, Any, Optional

import yaml
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError

from .errors import LineError, LineFileError, clip, shorten
from .line import MAX_NAME_LENGTH, Carriage, Line, RollEquation, Roller, RollerKind, Span, Transport, Web
from .materials import MaterialKind

__all__ = ["load_line", "line_from_mapping", "read_yaml", "parse_yaml", "schema_error", "LINE_KEYS", "DESIGN_KEYS",
           "MAX_DEPTH", "MAX_ALIAS_NODES"]

Number = Annotated[float, Strict()]  # int or float; no strings, no booleans
Name = Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_-]+$", max_length=MAX_NAME_LENGTH)]


class _Schema(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class WebSchema(_Schema):
    material: MaterialKind
    youngs_modulus: Number
    width: Number
    thickness: Number
    density: Number
    damping: Number = 0.0


class RollerSchema(_Schema):
    name: Name
    kind: RollerKind
    radius: Number
    inertia: Number
    friction: Number
    torque_gain: Optional[Number] = None
    core_radius: Optional[Number] = None
    full_radius: Optional[Number] = None
    rated_torque: Optional[Number] = None
    rated_speed: Optional[Number] = None
    gear_ratio: Optional[Number] = None


class SpanSchema(_Schema):
    name: Name
    length: Number
    tension: Optional[Number] = None
    load_cell_gain: Number = 1.0  # the span's load cell reads load_cell_gain * t (a calibration error)


class CarriageSchema(_Schema):
    name: Name
    spans: list[Name]
    mass: Number
    damping: Number
    preload: Number
    stroke: tuple[Number, Number]
    stiffness: Number = 0.0
    geometry: Number = 1.0
    position: Optional[Number] = None
    force_gain: Optional[Number] = None  # an actuated carriage (active dancer): N per unit input
    force_limit: Optional[Number] = None  # its actuator's largest force, N


class LineSchema(_Schema):
    name: Name
    web: WebSchema
    speed: Number
    transport: Transport = Transport.MASS_BALANCE
    roll_equation: RollEquation = RollEquation.MOMENTUM
    wound_tension: Number = 0.0
    master: Optional[Name] = None
    rollers: list[RollerSchema]
    spans: list[SpanSchema]
    carriages: list[CarriageSchema] = Field(default_factory=list)


class DesignSchema(_Schema):
    """A design file: the line plus sections later layers read (not checked here)."""

    line: LineSchema
    controllers: Any = None
    requirements: Any = None
    scenarios: Any = None
    envelope: Any = None
    uncertainty: Any = None  # the Monte Carlo sweep's spreads (tensionctl.verify.uncertainty)


LINE_KEYS = tuple(LineSchema.model_fields)
DESIGN_KEYS = tuple(DesignSchema.model_fields)

# ------------------------------------------------------------------ YAML reading

_FLOAT_12 = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


MAX_DEPTH = 50
"""Lists and mappings nested deeper than this are refused (a line file needs 4 levels, a gain
file 9)."""

MAX_ALIAS_NODES = 10_000
"""Budget of nodes that aliases may expand to, summed over every alias of a file (an alias
``*a`` of a mapping of three keys and values costs 7).  Files that share roller defaults with
``<<: *defaults`` use a few hundred at most."""

_PROBLEM_CHARS = 200  # a YAML problem text (it can quote an anchor or a tag) is cut to this


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats (``1e-3``), duplicate keys refused, and bounded:
    nesting depth, alias expansion and cycles checked while composing; a value its
    constructor cannot read (an over-long integer, a 30 February) is a YAML error at its
    line and column."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._depth = 0  # collections open around the node being composed
        self._aliased = 0  # nodes reached through aliases so far
        self._size: dict[int, int] = {}  # id(node) -> node count with aliases expanded (when complete)

    def compose_node(self, parent: Any, index: Any) -> yaml.Node:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            node = super().compose_node(parent, index)  # an undefined alias raises here
            size = self._size.get(id(node))
            if size is None:
                raise yaml.composer.ComposerError(
                    None, None, f"alias *{clip(event.anchor, 40)} refers to a list or mapping that contains it "
                    "(a cycle)", event.start_mark)
            self._aliased += size
            if self._aliased > MAX_ALIAS_NODES:
                raise yaml.composer.ComposerError(
                    None, None, f"aliases expand to more than {MAX_ALIAS_NODES} nodes (an alias bomb?); a line, "
                    "design or gain file needs few aliases or none", event.start_mark)
            return node
        event = self.peek_event()
        collection = isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent))
        if collection:
            if self._depth >= MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"lists and mappings nested more than {MAX_DEPTH} deep; a line, design or gain "
                    "file needs at most 10 levels", event.start_mark)
            self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            if collection:
                self._depth -= 1
        size = self._size
        if isinstance(node, yaml.SequenceNode):
            size[id(node)] = 1 + sum(size[id(item)] for item in node.value)
        elif isinstance(node, yaml.MappingNode):
            size[id(node)] = 1 + sum(size[id(k)] + size[id(v)] for k, v in node.value)
        else:
            size[id(node)] = 1
        return node

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except yaml.YAMLError:
            raise
        except Exception as exc:  # noqa: BLE001 - a constructor choking on the file's text: a YAML error
            tag = str(node.tag).replace("tag:yaml.org,2002:", "!!")
            if isinstance(node, yaml.ScalarNode):
                value = node.value
                if tag == "!!int" and "digits" in str(exc):  # CPython's limit on int() of long text
                    problem = f"the integer {shorten(value, 40)} is too long to read ({len(value)} characters)"
                elif tag == "!!timestamp" and isinstance(exc, ValueError):
                    problem = f"{shorten(value, 40)} is not a valid date or time ({clip(exc, 80)})"
                else:
                    problem = f"cannot read {shorten(value, 40)} as {clip(tag, 40)}"
            else:
                kind = "list" if isinstance(node, yaml.SequenceNode) else "mapping"
                problem = f"cannot read this {kind} as {clip(tag, 40)}"
            raise yaml.constructor.ConstructorError(None, None, problem, node.start_mark) from None


_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _first in list("-+0123456789."):
    _Loader.yaml_implicit_resolvers[_first] = [
        (tag, rx) for tag, rx in _Loader.yaml_implicit_resolvers.get(_first, []) if tag != "tag:yaml.org,2002:float"
    ]
    _Loader.yaml_implicit_resolvers[_first].insert(0, ("tag:yaml.org,2002:float", _FLOAT_12))


class _DuplicateKey(yaml.MarkedYAMLError):
    pass


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, Any] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # ``<<: *defaults``: merged keys may be overridden; SafeLoader flattens them
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                "while reading a mapping", node.start_mark, "a key must be a single value, not a list or mapping",
                key_node.start_mark,
            ) from None
        if key in seen:
            raise _DuplicateKey(
                "while reading a mapping", node.start_mark, f"key {shorten(key)} is given twice", key_node.start_mark
            )
        seen[key] = True
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """Read a YAML file with tensionctl's bounded loader; errors become :class:`LineFileError`."""
    file = os.fspath(path)
    try:
        text = Path(file).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LineFileError(file, "", "no such file") from None
    except IsADirectoryError:
        raise LineFileError(file, "", "is a directory, not a YAML file") from None
    except UnicodeDecodeError as exc:
        raise LineFileError(file, "", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise LineFileError(file, "", f"cannot be read ({exc.strerror})") from None
    return parse_yaml(text, file)


def parse_yaml(text: str, file: str) -> Any:
    """Parse YAML ``text`` (read from ``file``, named in errors) with tensionctl's bounded loader.

    Raises
    ------
    LineFileError
        For invalid YAML, a key given twice, nesting deeper than :data:`MAX_DEPTH`, aliases
        beyond :data:`MAX_ALIAS_NODES` or in a cycle, and values that cannot be read; the
        message gives the line and column.
    """
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader derives from SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "somewhere"
        raise LineFileError(file, "", f"invalid YAML at {where}: {clip(exc.problem, _PROBLEM_CHARS)}") from None
    except yaml.reader.ReaderError as exc:  # a control character; its str() spans two lines
        before = text[: exc.position]
        where = f"line {before.count(chr(10)) + 1}, column {exc.position - before.rfind(chr(10))}"
        char = f"#x{exc.character:04x}" if isinstance(exc.character, int) else repr(exc.character)
        raise LineFileError(file, "", f"invalid YAML at {where}: {exc.reason} (character {char})") from None
    except yaml.YAMLError as exc:
        raise LineFileError(file, "", f"invalid YAML: {clip(exc, _PROBLEM_CHARS)}") from None


# ------------------------------------------------------------- error formatting


def _path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            part = clip(part, 80)  # an unknown key may be long
            out += f".{part}" if out else part
    return out


def _model_at(root: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The schema class that holds the last element of ``loc`` (for key suggestions)."""
    model: Any = root
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return None
        ann = field.annotation
        for candidate in (ann, *getattr(ann, "__args__", ())):
            if isinstance(candidate, type) and issubclass(candidate, BaseModel):
                model = candidate
                break
            inner = getattr(candidate, "__args__", ())
            hits = [c for c in inner if isinstance(c, type) and issubclass(c, BaseModel)]
            if hits:
                model = hits[0]
                break
        else:
            return None
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _describe(error: dict[str, Any], root: type[BaseModel]) -> tuple[str, str]:
    """(path, problem) for one pydantic error, in a user's words."""
    loc = tuple(p for p in error["loc"] if p not in ("float", "str", "none", "function-after[…]"))
    path = _path(loc)
    kind = error["type"]
    got = error.get("input")
    if kind == "missing":
        return path, "required key is missing"
    if kind == "invalid_key":  # the last element of loc is the offending key, not a list index
        return _path(loc[:-1]), f"key {shorten(loc[-1])} must be a text string"
    if kind == "extra_forbidden":
        model = _model_at(root, loc)
        allowed = list(model.model_fields) if model is not None else []
        hint = difflib.get_close_matches(clip(loc[-1], 80), allowed, n=1)
        text = f"unknown key {shorten(loc[-1])}"
        if hint:
            text += f" (did you mean {hint[0]!r}?)"
        if allowed:
            text += f"; allowed keys: {', '.join(allowed)}"
        return path, text
    if kind in ("float_type", "float_parsing"):
        if isinstance(got, int) and not isinstance(got, bool):  # an integer beyond a double's range
            return path, f"must be a number of magnitude below about 1.8e308 (got {shorten(got)})"
        return path, f"must be a number (got {shorten(got)})"
    if kind == "string_type":
        return path, f"must be a text string (got {shorten(got)})"
    if kind == "string_pattern_mismatch":
        return path, f"name must be letters, digits, '_' and '-' only (got {shorten(got)})"
    if kind == "string_too_long":
        return path, f"name must be at most {error['ctx']['max_length']} characters (got {len(got)}: {shorten(got, 40)})"
    if kind == "enum":
        return path, f"got {shorten(got)}; expected {error['ctx']['expected']}"
    what = "nothing" if got is None else type(got).__name__
    if kind == "list_type":
        return path, f"must be a list (got {what})"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return path, f"must be a mapping of keys to values (got {what})"
    return path, f"{error['msg']} (got {shorten(got)})"


def schema_error(exc: ValidationError, root: type[BaseModel], prefix: str = "") -> LineError:
    """One :class:`LineError` from a pydantic error: the first problem's path, the rest counted.

    Parameters
    ----------
    exc : ValidationError
    root : pydantic model class that was validated (for key suggestions)
    prefix : str
        Path of ``root`` inside the file (``"line"`` for a bare line, ``"controllers[2]"``...).
    """

    def full(path: str) -> str:
        if not prefix:
            return path
        if not path:
            return prefix
        return prefix + path if path.startswith("[") else f"{prefix}.{path}"

    problems = [_describe(e, root) for e in exc.errors()]
    path, problem = problems[0]
    if len(problems) > 1:
        problem += f" (and {len(problems) - 1} more problem(s): " + "; ".join(
            f"{full(p)}: {q}" for p, q in problems[1:4]
        ) + ("; ..." if len(problems) > 4 else "") + ")"
    return LineError(full(path), problem)


# ------------------------------------------------------------------- building


def _build_line(schema: LineSchema) -> Line:
    """Dataclasses from a structurally valid schema; value errors get their field path."""
    try:
        web = Web(**schema.web.model_dump())
    except LineError as exc:
        raise exc.within("line.web") from None
    rollers = []
    for i, r in enumerate(schema.rollers):
        try:
            rollers.append(Roller(**r.model_dump()))
        except LineError as exc:
            raise exc.within(f"line.rollers[{i}]") from None
    spans = []
    for j, s in enumerate(schema.spans):
        try:
            spans.append(Span(**s.model_dump()))
        except LineError as exc:
            raise exc.within(f"line.spans[{j}]") from None
    carriages = []
    for k, c in enumerate(schema.carriages):
        try:
            carriages.append(Carriage(**{**c.model_dump(), "spans": tuple(c.spans)}))
        except LineError as exc:
            raise exc.within(f"line.carriages[{k}]") from None
    return Line(
        name=schema.name,
        web=web,
        speed=schema.speed,
        rollers=tuple(rollers),
        spans=tuple(spans),
        transport=schema.transport,
        wound_tension=schema.wound_tension,
        master=schema.master,
        roll_equation=schema.roll_equation,
        carriages=tuple(carriages),
    )


def _validate(data: Any) -> LineSchema:
    """The line schema of a design file (``line:`` section) or of a bare line mapping."""
    if data is None:
        raise LineError("", "the file is empty; it must hold a mapping with a 'line' section")
    if not isinstance(data, dict):
        raise LineError("", f"the file must hold a mapping with a 'line' section (got {type(data).__name__})")
    root: type[_Schema]
    if "line" in data or not set(data) & set(LINE_KEYS):  # a design file, possibly with 'line' misspelled
        root, prefix = DesignSchema, ()
    else:
        root, prefix = LineSchema, ("line",)
    try:
        model = root.model_validate(data)
    except ValidationError as exc:
        raise schema_error(exc, root, "line" if prefix else "") from None
    return model.line if isinstance(model, DesignSchema) else model


def line_from_mapping(data: Any) -> Line:
    """Build a :class:`Line` from a mapping shaped like a line file (design or bare line).

    Raises
    ------
    LineError
        With the field path and the problem.
    """
    return _build_line(_validate(data))


def load_line(path: str | os.PathLike[str]) -> Line:
    """Read and validate a line or design file.

    Parameters
    ----------
    path : path-like
        A YAML file with a ``line`` section (a design file) or the line's keys at top level.

    Returns
    -------
    Line

    Raises
    ------
    LineFileError
        (a ``ValueError``) naming the file, the field path and the problem.
    """
    file = os.fspath(path)
    data = read_yaml(file)
    try:
        return line_from_mapping(data)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
