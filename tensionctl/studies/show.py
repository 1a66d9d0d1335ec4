"""What a design file holds, in one look: its zones, controllers, requirements and scenarios
(``tensionctl show FILE``).

:func:`design_summary` reads a :class:`~tensionctl.design.settings.Design` into plain data (the
``--format json`` output) and :func:`summary_text` prints that as tables.  A line file without
controllers shows its zones only.  Nothing is designed: the controllers' settings are those the
file gives (the defaults it leaves out are not repeated), the requirements are the ones in force
(the file's, else the defaults every ``check`` uses).
"""

from __future__ import annotations

from typing import Any

from ..design.settings import Design
from ..errors import LineError, LineFileError
from ..tables import format_table
from ..verify.requirements import requirements_from
from ..verify.scenarios import Ramp, Scenario, ScenarioKind, Step, scenarios_from

__all__ = ["design_summary", "summary_text"]

_HEADLINE = ("name", "method", "material", "sample_time", "tune")


def _profile(changes: tuple) -> list[dict[str, float | str]]:
    out: list[dict[str, float | str]] = []
    for c in changes:
        if isinstance(c, Step):
            out.append({"kind": "step", "time": c.time, "size": c.size})
        elif isinstance(c, Ramp):
            out.append({"kind": "ramp", "start": c.start, "end": c.end, "size": c.size})
        else:  # a profile kind added later: its name
            out.append({"kind": type(c).__name__.lower()})
    return out


def _scenario(sc: Scenario) -> dict[str, Any]:
    return {"name": sc.name, "duration": sc.duration,
            "tension_changes": {span: _profile(ch) for span, ch in sc.tension_changes.items()},
            "speed_changes": _profile(sc.speed_changes),
            "torque_disturbances": {r: _profile(ch) for r, ch in sc.torque_disturbances.items()},
            "radii": dict(sc.radii), "noise": dict(sc.noise), "load_cell_filter": sc.load_cell_filter,
            "eccentric_roll": None if sc.eccentric is None else
            {"roller": sc.eccentric.roller, "eccentricity": sc.eccentric.eccentricity, "phase": sc.eccentric.phase}}


def design_summary(design: Design, file: str | None = None) -> dict[str, Any]:
    """The zones, controllers, requirements and scenarios of ``design`` as plain data.

    Parameters
    ----------
    design
        As :func:`~tensionctl.design.load_design` returns it.
    file
        The file's name, for error messages (default: ``design.source``).

    Returns
    -------
    dict
        ``line`` (name, speed m/s, material, transport), ``zones`` (name, kind, roller, spans,
        setpoint span and tension in N), ``controllers`` (name, method, material, sample time
        in s, tune, and ``settings``: every other field the file sets), ``requirements`` (the
        ones in force, ``source`` ``file`` or ``defaults``, with the per-controller overrides)
        and ``scenarios`` (the file's: duration in s, setpoint, speed and torque profiles in N,
        m/s and N m, noise, radii).

    Raises
    ------
    LineFileError
        The file's requirements or scenarios are invalid (the field path and the problem).
    """
    file = file or design.source or design.line.name
    line = design.line
    try:
        req = requirements_from(design)
        scenarios = scenarios_from(design.scenarios, line)
    except LineError as exc:
        raise LineFileError(file, exc.path, exc.problem) from None
    zones = []
    for z in line.zones:
        span = line.spans[z.setpoint_span] if z.setpoint_span is not None else None
        zones.append({"name": z.name, "kind": z.kind.value, "roller": line.rollers[z.roller].name,
                      "spans": [line.spans[j].name for j in z.spans],
                      "setpoint_span": span.name if span is not None else None,
                      "tension_N": span.tension if span is not None else None,
                      "load_cell_gain": span.load_cell_gain if span is not None else None})
    controllers = []
    for c in design.controllers:
        given = c.model_dump(mode="json", exclude_unset=True)  # what the file gives, defaults or not
        entry = {"name": c.name, "method": c.method.value,
                 "material": None if c.material is None else getattr(c.material, "value", c.material),
                 "sample_time": c.sample_time, "tune": bool(getattr(c, "tune", False)),
                 "settings": {k: v for k, v in given.items() if k not in _HEADLINE}}
        controllers.append(entry)
    reqs = req.model_dump(mode="json", exclude={"controllers"})
    return {
        "file": file,
        "line": {"name": line.name, "speed_m_s": line.speed, "material": line.web.material.value,
                 "transport": line.transport.value, "rollers": len(line.rollers), "spans": len(line.spans)},
        "zones": zones,
        "controllers": controllers,
        "requirements": {"source": "file" if design.requirements is not None else "defaults", **reqs,
                         "controllers": {k: v.model_dump(mode="json", exclude_none=True)
                                         for k, v in req.controllers.items()}},
        "scenarios": [_scenario(s) for s in scenarios],
    }


def _changes_text(changes: list[dict[str, Any]], unit: str) -> str:
    parts = []
    for c in changes:
        if c["kind"] == "step":
            parts.append(f"step {c['size']:+g} {unit} at {c['time']:g} s")
        elif c["kind"] == "ramp":
            parts.append(f"ramp {c['size']:+g} {unit} over {c['start']:g}-{c['end']:g} s")
        else:
            parts.append(c["kind"])
    return ", ".join(parts)


def _settings_text(settings: dict[str, Any]) -> str:
    parts = []
    for k, v in settings.items():
        if isinstance(v, dict) and len(v) > 4:
            parts.append(f"{k} {{{len(v)} entries: see --format json}}")
        elif isinstance(v, list) and v and all(isinstance(x, list) for x in v):  # a matrix: its shape
            parts.append(f"{k} {len(v)}x{len(v[0])}")
        elif isinstance(v, list) and all(isinstance(x, str) for x in v):
            parts.append(f"{k} [{', '.join(v)}]")
        elif isinstance(v, list) and len(v) > 4:
            parts.append(f"{k} [{len(v)} entries: see --format json]")
        elif v is None:
            parts.append(f"{k} null")
        elif isinstance(v, dict):  # a per-zone override's own settings too, as "key value", not a repr
            inner = ", ".join(f"{a}: {{{_settings_text(b)}}}" if isinstance(b, dict) else f"{a}: {b}"
                              for a, b in v.items())
            parts.append(f"{k} {{{inner}}}")
        else:
            parts.append(f"{k} {v}")
    return "; ".join(parts) or "(defaults)"


def summary_text(summary: dict[str, Any]) -> str:
    """:func:`design_summary` as text: a heading line and one table per section."""
    ln = summary["line"]
    out = [f"{summary['file']}: line {ln['name']}, {ln['rollers']} rollers, {ln['spans']} spans, "
           f"{ln['speed_m_s']:g} m/s, {ln['material']} web, {ln['transport']} spans", "", "zones"]
    gains = any(z["load_cell_gain"] not in (None, 1.0) for z in summary["zones"])  # a column only when one is off 1
    out.append(format_table(["zone", "kind", "roller", "spans", "setpoint span", "tension N"]
                            + (["load cell gain"] if gains else []),
                            [[z["name"], z["kind"], z["roller"], ", ".join(z["spans"]) or "-",
                              z["setpoint_span"] or "(speed)", z["tension_N"]]
                             + ([z["load_cell_gain"] if z["load_cell_gain"] is not None else "-"] if gains else [])
                             for z in summary["zones"]]))
    out += ["", "controllers"]
    if summary["controllers"]:
        out.append(format_table(["controller", "method", "design law", "sample time s", "tune", "settings given"],
                                [[c["name"], c["method"], c["material"] or "(line's)",
                                  c["sample_time"] if c["sample_time"] else "continuous", "yes" if c["tune"] else "no",
                                  _settings_text(c["settings"])] for c in summary["controllers"]]))
    else:
        out.append("  (none: a line file)")
    r = summary["requirements"]
    out += ["", f"requirements ({'from the file' if r['source'] == 'file' else 'defaults: the file sets none'})"]
    rows = [[k, v] for k, v in r.items() if k not in ("source", "controllers") and v is not None
            and not isinstance(v, dict)]
    for k, v in r.items():  # the sections (step, roll_change, eccentric_roll): their keys, as the step's
        if k not in ("source", "controllers") and isinstance(v, dict) and v:
            rows.append([k, _settings_text({kk: vv for kk, vv in v.items() if vv is not None})])
    for name, over in r["controllers"].items():
        rows.append([f"controllers.{name}", _settings_text(over)])
    out.append(format_table(["requirement", "value"], [[k, ", ".join(map(str, v)) if isinstance(v, list) else v]
                                                       for k, v in rows]))
    out += ["", "scenarios"]
    if summary["scenarios"]:
        rows = []
        for s in summary["scenarios"]:
            what = [f"{span}: {_changes_text(ch, 'N')}" for span, ch in s["tension_changes"].items()]
            if s["speed_changes"]:
                what.append(f"speed: {_changes_text(s['speed_changes'], 'm/s')}")
            what += [f"torque on {r}: {_changes_text(ch, 'N m')}" for r, ch in s["torque_disturbances"].items()]
            what += [f"noise {k} {v:g}" for k, v in s["noise"].items() if v]
            if s["radii"]:
                what.append("radii " + ", ".join(f"{k} {v:g} m" for k, v in s["radii"].items()))
            if s["load_cell_filter"]:
                what.append(f"load-cell filter {s['load_cell_filter']:g} s")
            if s["eccentric_roll"]:
                ecc = s["eccentric_roll"]
                what.append(f"{ecc['roller']} out of round by {ecc['eccentricity'] * 1e3:g} mm (phase {ecc['phase']:g} rad)")
            rows.append([s["name"], s["duration"], "; ".join(what) or "(steady)"])
        out.append(format_table(["scenario", "duration s", "what happens"], rows))
    else:
        out.append("  (none in the file; built-in: " + ", ".join(k.value for k in ScenarioKind) + ")")
    return "\n".join(out)
