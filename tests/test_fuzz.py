"""Fixed-seed fuzz of the line and design loader and the cheap model stages.

Mutants of the shipped designs (numbers replaced by extreme or odd values, keys deleted, types
changed, list items duplicated, dropped or swapped, names clashed, choices changed, unknown keys
added) go through ``load_design``-level validation and, when valid, through the operating point,
the scaled parameters, the nonlinear plant's right-hand side and both linear forms.  Each
mutant must end in one of two ways:

* an input error of the project: a ``LineFileError`` naming the file and a field path (or an
  ``OperatingPointError`` / ``ScalingError`` from a stage: a line with no steady state or no
  scaled form), with a one-line, bounded message;
* a result whose numbers are all finite.

Anything else (another exception, a NaN or an infinity in a result) fails and names the mutant.
No controller is designed and nothing is simulated, so the module runs in well under 30 s.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import random
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable

import numpy as np
import pytest
import yaml

import tensionctl as tc
from tensionctl.design.settings import design_from_mapping
from tensionctl.errors import LineError, LineFileError, OperatingPointError, ScalingError
from tensionctl.line import RANGES
from tensionctl.linefile import read_yaml

SEED = 20240917
N_MUTANTS = 1200
FILE_EVERY = 4  # every 4th mutant is written to a file and read by load_design (YAML included)
DESIGNS = sorted((Path(__file__).parents[1] / "designs").glob("*.yaml"))
BASES = {p.stem: read_yaml(p) for p in DESIGNS}
MAX_MESSAGE = 1200

ODD_NUMBERS: list[Any] = [
    0, 0.0, -0.0, -1, -1e-3, 1, 1e308, -1e308, 1.7976931348623157e308, 1e-308, 5e-324, -5e-324, 1e300, 1e-300,
    float("nan"), float("inf"), float("-inf"), 10**400, -(10**400), 2**63, 2**53 + 1, 1e-12, 1e12, 1e-9, 1e9,
]
ODD_VALUES: list[Any] = [
    None, True, False, "", "1.0", "nan", "x" * 5000, "é" * 100, [], {}, [1.0, 2.0], {"a": 1}, [[[]]], "unwind",
    "driven", "lead", "s1", {"name": "x"}, [None], "0x10", "2001-02-03",
]
CHOICES = {
    "material": ["neo-hookean", "hookean", "rubber", "Neo-Hookean", ""],
    "kind": ["unwind", "idle", "driven", "rewind", "spindle"],
    "transport": ["kinematic", "mass-balance", "warp"],
    "method": ["pi", "lqr", "mpc", "pid"],
    "master": ["unwind", "rewind", "lead", "nobody"],
}

Path_ = tuple[Any, ...]


def _walk(obj: Any, path: Path_ = ()) -> list[Path_]:
    """Every place in a YAML-shaped value: mapping keys and list indices."""
    out = [path]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _walk(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _walk(v, path + (i,))
    return out


def _get(obj: Any, path: Path_) -> Any:
    for p in path:
        obj = obj[p]
    return obj


def _set(obj: Any, path: Path_, value: Any) -> None:
    _get(obj, path[:-1])[path[-1]] = value


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(rng: random.Random, key: Any, old: float) -> Any:
    """An extreme or odd replacement for the number ``old`` stored under ``key``."""
    r = rng.random()
    if key in RANGES and r < 0.35:  # at, just inside or just outside the documented range
        lo, hi = RANGES[key].low, RANGES[key].high
        return rng.choice([lo, hi, lo * (1 - 1e-9), hi * (1 + 1e-9), lo * (1 + 1e-9), hi * (1 - 1e-9),
                           math.sqrt(lo * hi) if lo > 0 else hi / 2])
    if r < 0.65:
        return rng.choice(ODD_NUMBERS)
    if r < 0.9:
        return old * 10.0 ** rng.randint(-15, 15) if _is_number(old) else rng.choice(ODD_NUMBERS)
    return old * (1 + rng.choice([-1, 1]) * 10.0 ** -rng.randint(1, 15)) if _is_number(old) else 0


def _mutate(rng: random.Random, doc: dict[str, Any]) -> str:
    """Apply one random mutation to ``doc`` in place; return what was done."""
    places = [p for p in _walk(doc) if p]
    numbers = [p for p in places if _is_number(_get(doc, p))]
    lists = [p for p in _walk(doc) if isinstance(_get(doc, p), list) and _get(doc, p)]
    maps = [p for p in _walk(doc) if isinstance(_get(doc, p), dict)]
    op = rng.choices(["number", "delete", "type", "duplicate", "swap", "drop", "choice", "rename", "unknown", "none",
                      "extremes"], weights=[40, 8, 10, 6, 6, 4, 8, 5, 3, 2, 20])[0]
    if op == "extremes":  # many physical fields at once, anywhere in their documented ranges (ends likelier)
        changed = []
        for p in numbers:
            if p[0] == "line" and p[-1] in RANGES and rng.random() < 0.4:
                r = RANGES[p[-1]]
                lo = r.low if r.low > 0 else r.high * 1e-12
                _set(doc, p, rng.choice([r.low, r.high, lo * (r.high / lo) ** rng.random()]))
                changed.append(".".join(map(str, p)))
        if rng.random() < 0.7:
            _repair(rng, doc)
            changed.append("(repaired)")
        return f"extremes at {', '.join(changed)}"
    if op == "number" and numbers:
        p = rng.choice(numbers)
        value = _number(rng, p[-1], _get(doc, p))
        _set(doc, p, value)
        return f"{p} = {value!r:.60}"
    if op == "delete":
        p = rng.choice([q for q in places if isinstance(q[-1], str)] or places)
        del _get(doc, p[:-1])[p[-1]]
        return f"del {p}"
    if op == "type":
        p = rng.choice(places)
        value = copy.deepcopy(rng.choice(ODD_VALUES + ODD_NUMBERS))
        _set(doc, p, value)
        return f"{p} = {value!r:.60}"
    if op in ("duplicate", "swap", "drop") and lists:
        p = rng.choice(lists)
        items = _get(doc, p)
        i, j = rng.randrange(len(items)), rng.randrange(len(items))
        if op == "duplicate":
            items.insert(j, copy.deepcopy(items[i]))
        elif op == "swap":
            items[i], items[j] = items[j], items[i]
        else:
            del items[i]
        return f"{op} {p}[{i}]/[{j}]"
    if op == "choice":
        hits = [p for p in places if p[-1] in CHOICES]
        if hits:
            p = rng.choice(hits)
            value = rng.choice(CHOICES[p[-1]])
            _set(doc, p, value)
            return f"{p} = {value!r}"
    if op == "rename":
        named = [p for p in places if p[-1] == "name"]
        if len(named) > 1:
            a, b = rng.sample(named, 2)
            _set(doc, a, _get(doc, b))
            return f"{a} = name of {b}"
    if op == "unknown" and maps:
        p = rng.choice(maps)
        _get(doc, p)[rng.choice(["lenght", "notes", "radius", "x" * 300])] = 1.0
        return f"unknown key in {p}"
    if op == "none":
        p = rng.choice(places)
        _set(doc, p, None)
        return f"{p} = None"
    return "unchanged"


def _repair(rng: random.Random, doc: dict[str, Any]) -> None:
    """Make extreme values consistent, so that more of them reach the model stages: each roll's
    core <= radius <= full radius, and every setpoint a strain between 1e-8 and 5 of the web."""
    line = doc.get("line")
    if not isinstance(line, dict):
        return
    rollers, spans = line.get("rollers"), line.get("spans")
    for r in rollers if isinstance(rollers, list) else []:
        keys = [k for k in ("core_radius", "radius", "full_radius") if isinstance(r, dict) and _is_number(r.get(k))]
        if len(keys) > 1 and "core_radius" in keys:
            for k, v in zip(keys, sorted(r[k] for k in keys)):
                r[k] = v
            if "full_radius" not in r and "radius" in keys:  # the rewind's default may be below its radius
                r["full_radius"] = min(RANGES["full_radius"].high, 2 * r["radius"])
    web = line.get("web")
    try:  # the web may have been mutated into anything
        EA = float(web["youngs_modulus"]) * float(web["width"]) * float(web["thickness"])
    except (TypeError, KeyError, ValueError, OverflowError):
        return
    for span in spans if isinstance(spans, list) else []:
        if isinstance(span, dict) and _is_number(span.get("tension")) and math.isfinite(EA):
            t = EA * 10.0 ** rng.uniform(-8, math.log10(5))
            span["tension"] = min(max(t, RANGES["tension"].low), RANGES["tension"].high)


TAGS = ["!!int", "!!float", "!!bool", "!!str", "!!null", "!!timestamp", "!!binary", "!!set", "!!map", "!!seq",
        "!!omap", "!!pairs", "!!merge", "!!python/object:os.system", "!custom", "!", "!!value"]
SNIPPETS = ["*undefined", "&a", "&a *a", "<<: 5", "{<<: [1]}", "[&x [1], *x, *x]", "'unterminated", '"\\xzz"',
            "{a: 1, a: 2}", "? [1, 2]", "|", ">-", "- - - -", "\t1", "%YAML 1.1", "---", "...", "@", "`", "\x00"]


def _mutate_text(rng: random.Random, text: str) -> tuple[str, str]:
    """A mutation of the YAML text of a design: an explicit tag on a value, or a snippet of odd
    YAML (aliases, merges, directives, control characters) in place of a value or a line."""
    lines = text.splitlines(keepends=True)
    values = [i for i, row in enumerate(lines) if ": " in row and not row.rstrip().endswith(":")]
    i = rng.choice(values or range(len(lines)))
    key, _, value = lines[i].partition(": ")
    if rng.random() < 0.6 and value:
        tag = rng.choice(TAGS)
        lines[i] = f"{key}: {tag} {value}"
        return "".join(lines), f"line {i + 1}: {tag}"
    snippet = rng.choice(SNIPPETS)
    lines[i] = f"{key}: {snippet}\n" if rng.random() < 0.7 else snippet + "\n"
    return "".join(lines), f"line {i + 1}: {snippet!r}"


def _mutants() -> list[tuple[int, str, list[str], dict[str, Any]]]:
    rng = random.Random(SEED)
    out = []
    names = sorted(BASES)
    for k in range(N_MUTANTS):
        base = names[k % len(names)]
        doc = copy.deepcopy(BASES[base])
        steps = [_mutate(rng, doc) for _ in range(rng.choice([1, 1, 1, 2, 3]))]
        out.append((k, base, steps, doc))
    return out


# ------------------------------------------------------------------ finiteness


def _non_finite(obj: Any, where: str = "") -> list[str]:
    """Places in a result holding a number that is not finite."""
    bad: list[str] = []
    if obj is None or isinstance(obj, (str, bool, enumerate)) or isinstance(obj, (tc.Line,)):
        return bad
    if isinstance(obj, (int, float, np.number)):
        return [] if math.isfinite(float(obj)) else [f"{where} = {obj!r}"]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.all(np.isfinite(obj)):
            return [f"{where} has {int(np.sum(~np.isfinite(obj)))} non-finite entries"]
        return bad
    if hasattr(obj, "tocsr"):  # scipy sparse
        return _non_finite(obj.tocsr().data, where)
    if isinstance(obj, (dict, MappingProxyType)):
        for k, v in obj.items():
            bad += _non_finite(v, f"{where}[{k!r}]")
        return bad
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            bad += _non_finite(v, f"{where}[{i}]")
        return bad
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if f.name != "line":
                bad += _non_finite(getattr(obj, f.name), f"{where}.{f.name}")
        return bad
    if hasattr(obj, "value") and isinstance(getattr(obj, "value"), str):  # enums
        return bad
    raise AssertionError(f"{where}: unexpected {type(obj).__name__} in a result")


def _model_numbers(model: Any) -> dict[str, Any]:
    return {"A": model.A, "B": model.B, "C": model.C, "M": model.M, "x_op": dict(model.x_op),
            "t_ref": model.t_ref, "v_ref": model.v_ref,
            "zones": {n: (z.M, z.C, z.B, z.E, dict(z.A)) for n, z in model.zones.items()}}


STAGE_ERRORS = (OperatingPointError, ScalingError)


def _stages(line: tc.Line) -> list[tuple[str, Callable[[], Any]]]:
    def plant() -> Any:
        p = tc.NonlinearPlant(line)
        return {"x0": p.x0, "u0": p.u0, "rhs": p.rhs(0.0, p.x0, p.u0), "jac": p.jacobian(0.0, p.x0, p.u0)}

    return [
        ("operating_point", lambda: tc.operating_point(line).as_dict()),
        ("operating_point(hookean, mass-balance)",
         lambda: tc.operating_point(line, material="hookean", transport="mass-balance").as_dict()),
        ("scaled_parameters", lambda: tc.scaled_parameters(line)),
        ("plant", plant),
        ("linearize(exact)", lambda: _model_numbers(tc.linearize(line, form="exact"))),
        ("linearize(seed, scaled)", lambda: _model_numbers(tc.linearize(line, form="seed", scaled=True))),
    ]


def _check_input_error(exc: LineError, file: str | None) -> None:
    msg = str(exc)
    assert "\n" not in msg and "\r" not in msg, msg[:300]
    assert len(msg) <= MAX_MESSAGE, f"message of {len(msg)} characters: {msg[:300]}"
    if file is not None:
        assert isinstance(exc, LineFileError) and exc.file == file and msg.startswith(f"{file}: "), msg[:300]


def _stage_outcomes(line: tc.Line, what: str) -> dict[str, str]:
    """Each cheap stage on ``line``: 'ok' (all numbers finite) or the name of the input error it
    raised (OperatingPointError, ScalingError); fails on anything else."""
    out = {}
    for stage, run in _stages(line):
        try:
            with np.errstate(over="raise", divide="raise", invalid="raise"):  # an overflow or 0/0 is a finding
                result = run()
        except STAGE_ERRORS as exc:
            assert "\n" not in str(exc) and len(str(exc)) <= MAX_MESSAGE, str(exc)[:300]
            out[stage] = type(exc).__name__
            continue
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"{what}: {stage} raised {type(exc).__name__}: {str(exc)[:300]}")
        bad = _non_finite(result, stage)
        assert not bad, f"{what}: {stage} returned non-finite numbers: {bad[:3]}"
        out[stage] = "ok"
    return out


def _run(k: int, base: str, steps: list[str], doc: dict[str, Any], folder: Path) -> str:
    """The outcome of one mutant ('refused', 'stage-error' or 'ok'); fails on anything else."""
    what = f"mutant {k} of {base}: {'; '.join(steps)}"
    file = None
    try:
        if k % FILE_EVERY == 0:
            file = str(folder / f"m{k}.yaml")
            text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
            if k % (2 * FILE_EVERY) == 0:  # half of the files also get a mutation of the YAML text itself
                text, how = _mutate_text(random.Random(SEED + k), text)
                what += f"; text: {how}"
            Path(file).write_text(text, encoding="utf-8")
            design = tc.load_design(file)
        else:
            design = design_from_mapping(doc)
    except LineError as exc:
        _check_input_error(exc, file)
        return "refused"
    except Exception as exc:  # noqa: BLE001 - the point of the test
        pytest.fail(f"{what}: loading raised {type(exc).__name__}: {str(exc)[:300]}")
    outcomes = _stage_outcomes(design.line, what)
    return "ok" if all(o == "ok" for o in outcomes.values()) else "stage-error"


def test_fuzz_mutants_of_the_shipped_designs(tmp_path: Path):
    mutants = _mutants()
    assert len(mutants) >= 1000
    outcomes = [_run(k, base, steps, doc, tmp_path) for k, base, steps, doc in mutants]
    counts = {o: outcomes.count(o) for o in ("refused", "stage-error", "ok")}
    # the fuzz must reach both ends: refused inputs and valid lines that run through every stage
    assert counts["refused"] >= 300 and counts["ok"] >= 150, counts


def test_fuzz_is_deterministic():
    a, b = _mutants()[:50], _mutants()[:50]
    assert [(k, s) for k, _, s, _ in a] == [(k, s) for k, _, s, _ in b]


# ------------------------------------------------------------------ range corners


def _corner_mutants() -> list[tuple[str, str, float, dict[str, Any]]]:
    """Every physical field of every shipped design at each end of its documented range."""
    out = []
    for base, doc in sorted(BASES.items()):
        for p in _walk(doc["line"]):
            if p and p[-1] in RANGES and _is_number(_get(doc["line"], p)):
                r = RANGES[p[-1]]
                for value in (r.low, r.high):
                    mutant = copy.deepcopy(doc)
                    _set(mutant["line"], p, value)
                    out.append((base, ".".join(map(str, p)), value, mutant))
    return out


def test_range_corners_are_refused_cleanly_or_finite(tmp_path: Path):
    """At the ends of the ranges a line is either refused by a cross-field check (roll radius
    against core and full radius, idler drag against the setpoint, the strain of a span) or
    gives finite numbers in every cheap stage."""
    corners = _corner_mutants()
    assert len(corners) >= 100
    outcomes = [_run(i, base, [f"line.{p} = {v!r}"], doc, tmp_path) for i, (base, p, v, doc) in enumerate(corners)]
    assert outcomes.count("ok") >= len(corners) // 3, {o: outcomes.count(o) for o in set(outcomes)}


# ------------------------------------------------------------------ random lines across the ranges


def _anywhere(rng: random.Random, key: str) -> float:
    """A value of ``key`` anywhere in its range, log-uniform, or at one of its ends (one in three)."""
    r = RANGES[key]
    lo = r.low if r.low > 0 else r.high * 1e-12
    if rng.random() < 1 / 3:
        return rng.choice([0.0 if r.zero or r.low == 0 else r.low, r.high])
    return math.exp(math.log(lo) + rng.random() * (math.log(r.high) - math.log(lo)))


def _wide_line(rng: random.Random) -> dict[str, Any]:
    """A random line with every physical value anywhere in its documented range (consistent where
    the checks couple them: core <= radius <= full, setpoint strains 1e-9..10)."""
    n = rng.randint(1, 8)
    kinds = ["unwind"] + [rng.choice(["idle", "driven"]) for _ in range(n - 1)] + ["rewind"]
    web = {"material": rng.choice(["neo-hookean", "hookean"]),
           **{k: _anywhere(rng, k) for k in ("youngs_modulus", "width", "thickness", "density")}}
    EA = web["youngs_modulus"] * web["width"] * web["thickness"]
    rollers = []
    for i, kind in enumerate(kinds):
        r = {"name": f"r{i}", "kind": kind, "radius": _anywhere(rng, "radius"), "inertia": _anywhere(rng, "inertia"),
             "friction": _anywhere(rng, "friction")}
        if kind in ("unwind", "rewind"):
            core, radius, full = sorted(_anywhere(rng, "radius") for _ in range(3))
            r.update(core_radius=core, radius=radius, full_radius=full)
        if kind != "idle" and rng.random() < 0.7:
            r["torque_gain"] = _anywhere(rng, "torque_gain")
        rollers.append(r)
    spans = [{"name": f"s{j}", "length": _anywhere(rng, "length")} for j in range(n)]
    driven = [i for i, k in enumerate(kinds) if k != "idle"]
    t = RANGES["tension"]
    for a, b in zip(driven[:-1], driven[1:]):
        strain = rng.choice([1e-9, 1.0, 3.0, 10.0]) if rng.random() < 0.3 else 10 ** rng.uniform(-9, 1)
        spans[rng.randint(a, b - 1)]["tension"] = min(max(EA * strain, t.low), t.high)
    return {"line": {"name": "wide", "web": web, "speed": _anywhere(rng, "speed"),
                     "transport": rng.choice(["kinematic", "mass-balance"]),
                     "wound_tension": _anywhere(rng, "wound_tension"), "master": f"r{rng.choice(driven)}",
                     "rollers": rollers, "spans": spans}}


def test_random_lines_across_the_ranges(tmp_path: Path):
    """Lines drawn anywhere in the documented ranges: refused by a cross-field check (idler drag,
    strain) or finite in every cheap stage; no value inside the ranges overflows the model."""
    rng = random.Random(SEED + 1)
    outcomes = [_run(k + 1, "random line", [f"wide line {k}"], _wide_line(rng), tmp_path) for k in range(300)]
    # a frictionless roller (friction 0 one time in six) has no scaled form: a stage error
    counts = {o: outcomes.count(o) for o in ("refused", "stage-error", "ok")}
    assert counts["ok"] >= 50 and counts["ok"] + counts["stage-error"] >= 120, counts


# ------------------------------------------------------------------ valid extremes stay valid


def _chain(n_spans: int, **web: Any) -> dict[str, Any]:
    """A film line of ``n_spans`` spans: idlers and driven rollers alternating."""
    kinds = ["unwind"] + ["idle" if i % 2 else "driven" for i in range(1, n_spans)] + ["rewind"]
    rollers = [{"name": f"r{i}", "kind": k, "radius": 0.03, "inertia": 2e-3, "friction": 1e-4} for i, k in enumerate(kinds)]
    rollers[0].update(core_radius=0.04, radius=0.07)
    rollers[-1].update(core_radius=0.04, radius=0.045, full_radius=0.07)
    spans = [{"name": f"s{j}", "length": 0.8} for j in range(n_spans)]
    driven = [i for i, k in enumerate(kinds) if k != "idle"]
    for a in driven[:-1]:  # one setpoint per zone: the first span after each driven roller
        spans[a]["tension"] = 20.0
    return {"name": f"chain-{n_spans}", "speed": 1.0, "master": "r2" if n_spans > 2 else "r1",
            "web": {"material": "neo-hookean", "youngs_modulus": 2e9, "width": 0.3, "thickness": 2e-5,
                    "density": 905, **web},
            "rollers": rollers, "spans": spans}


def _extremes() -> list[tuple[str, dict[str, Any], set[str]]]:
    """(name, line mapping, stages allowed to raise an input error) of valid extreme lines."""
    out = []
    nonwoven = copy.deepcopy(BASES["nonwoven-large-strain"]["line"])
    EA = nonwoven["web"]["youngs_modulus"] * nonwoven["web"]["width"] * nonwoven["web"]["thickness"]
    for law, transport in [(m, t) for m in ("neo-hookean", "hookean") for t in ("kinematic", "mass-balance")]:
        d = copy.deepcopy(nonwoven)
        d["web"]["material"], d["transport"] = law, transport
        lam = 4.0  # 300 % strain in the law's own terms
        t300 = EA * (lam - 1) if law == "hookean" else EA / 3 * (lam - 1 / lam**2)
        for s in d["spans"]:
            if "tension" in s:
                s["tension"] = t300
        out.append((f"300 % strain, {law}, {transport}", d, set()))
    film = copy.deepcopy(BASES["opp-film-4roll"]["line"])
    film["web"]["thickness"], film["speed"] = 1e-5, 20.0
    out.append(("10 um film at 20 m/s", film, set()))
    light = copy.deepcopy(BASES["process-line-6span"]["line"])
    for r in light["rollers"]:
        r["inertia"] = 1e-7
    out.append(("1e-7 kg m2 inertias", light, set()))
    out.append(("50 spans", _chain(50), set()))
    frictionless = copy.deepcopy(BASES["winder-3motor"]["line"])
    for r in frictionless["rollers"]:
        r["friction"] = 0.0
    out.append(("frictionless rollers", frictionless, {"scaled_parameters", "linearize(seed, scaled)"}))
    return out


@pytest.mark.parametrize("name, data, raising", _extremes(), ids=[e[0] for e in _extremes()])
def test_valid_extremes_stay_valid_and_finite(name: str, data: dict[str, Any], raising: set[str]):
    """Physical extremes that are valid load and give finite results in every cheap stage; only a
    frictionless line has no scaled form, and says so (ScalingError)."""
    line = tc.line_from_mapping({"line": data})
    outcomes = _stage_outcomes(line, name)
    failed = {stage for stage, o in outcomes.items() if o != "ok"}
    assert failed == raising, outcomes
    for stage in raising:
        assert outcomes[stage] == "ScalingError"
