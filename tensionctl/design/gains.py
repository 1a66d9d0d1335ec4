"""Versioned YAML gain files: what a drive or PLC engineer loads, and what rebuilds the same
controller in tensionctl.

A gain file holds the schema version, the tensionctl version, the line's parameters and their
fingerprint (SHA-256 of the canonical parameter list; the rolls' *current* radii are left out,
they change as the rolls wind), and per controller: method, material assumption, sample time,
the full settings, torque limits, and

* PI: per zone the measured signals, the actuated input, the speed- and tension-loop gains with
  units in continuous form (``kp``, ``ki``) and discrete form (``kp``, ``ki·Ts`` per sample),
  the load-cell filter and the radius schedule;
* LQR: per block the gain matrices K (one per schedule radius) with their state, integral and
  input names;
* MPC: horizon, weights and constraints (the QP is rebuilt from them on load);
* statespace: the law, the matrices the step runs (discrete at the sample time; continuous for a
  continuous controller) with their state, input and output names, and the operating point the
  inputs are measured from (the controller is rebuilt from its settings, which hold the
  matrices as given: edit those).

Floats are written with ``repr`` precision, so a round trip is exact.

A person may edit the gains: the PI ``continuous`` gains and the LQR ``K`` matrices are what
:func:`load_gains` builds the controller from.  The PI ``discrete`` blocks are derived from the
continuous gains (``kp``, ``ki × sample_time``) for a PLC; they may be deleted, and when present
must agree with the continuous gains to a relative 1e-9 (a block that disagrees is refused,
naming both values: tensionctl will not guess which of the two a person meant).  Everything
else that follows from the settings (sample time, torque limits, the MPC section) must agree
with them, numbers to the same relative 1e-9.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Annotated, Any, Callable, Literal, Mapping, Optional

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError

from .. import signals as sig
from .._version import __version__
from ..errors import LineError, LineFileError, clip, shorten
from ..line import Line
from ..linefile import read_yaml
from .base import Controller, DesignError, check_material, design_line
from .lqr import LQRBlock, LQRController, linearize_layout
from .mpc import MPCController, design_mpc
from .pi import PIController, PIGains, ZoneLoops
from .pi.active import ActiveLoop
from .registry import METHODS, method_entry
from .settings import (ControllerSettings, LQRSettings, Method, MPCSettings, PISettings, StateSpaceSettings,
                       controller_settings, plain_schema_error)
from .statespace import StateSpaceController, design_statespace

__all__ = ["GainFileError", "SCHEMA_VERSION", "REL_TOL", "design_controller", "line_parameters", "fingerprint",
           "gains_document", "write_gains", "load_gains", "gain_file_controllers"]

SCHEMA_VERSION = 1
REL_TOL = 1e-9
"""Relative tolerance of every comparison of two numbers in a gain file (a discrete gain with the
continuous one it derives from, a stored sample time or torque limit with the settings')."""


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=REL_TOL, abs_tol=0.0)


class GainFileError(LineFileError):
    """A gain file is malformed or was made for another line."""


def design_controller(settings: ControllerSettings, line: Line) -> Controller:
    """Design the controller that ``settings`` describes for ``line`` (on the model form its
    ``material`` and ``model`` settings name: :func:`~tensionctl.design.base.design_form`)."""
    line = design_line(settings, line)
    return method_entry(settings).design(settings, line)


def line_parameters(line: Line) -> dict[str, Any]:
    """The line's parameters as a flat ``{path: value}`` mapping (current roll radii left out)."""
    out: dict[str, Any] = {}
    w = line.web
    for key in ("material", "youngs_modulus", "width", "thickness", "density"):
        v = getattr(w, key)
        out[f"web.{key}"] = v.value if key == "material" else float(v)
    if w.damping != 0.0:  # only when damped: the fingerprints of elastic lines stay as they were
        out["web.damping"] = float(w.damping)
    out["speed"] = float(line.speed)
    out["transport"] = line.transport.value
    out["roll_equation"] = line.roll_equation.value
    out["wound_tension"] = float(line.wound_tension)
    out["master"] = line.master
    for i, r in enumerate(line.rollers):
        p = f"rollers[{i}]"
        out[f"{p}.name"] = r.name
        out[f"{p}.kind"] = r.kind.value
        if not r.is_roll:
            out[f"{p}.radius"] = float(r.radius)
        for key in ("inertia", "friction", "torque_gain", "core_radius", "full_radius"):
            v = getattr(r, key)
            out[f"{p}.{key}"] = None if v is None else float(v)
    for j, s in enumerate(line.spans):
        out[f"spans[{j}].name"] = s.name
        out[f"spans[{j}].length"] = float(s.length)
        out[f"spans[{j}].tension"] = None if s.tension is None else float(s.tension)
    for k, c in enumerate(line.carriages):  # only with carriages: other lines' fingerprints stay as they were
        p = f"carriages[{k}]"
        out[f"{p}.name"] = c.name
        out[f"{p}.spans"] = ",".join(c.spans)
        for key in ("mass", "damping", "preload", "stiffness", "geometry"):
            out[f"{p}.{key}"] = float(getattr(c, key))
        out[f"{p}.stroke"] = f"{c.stroke[0]!r},{c.stroke[1]!r}"
        out[f"{p}.position"] = None if c.position is None else float(c.position)
    return out


def fingerprint(line: Line) -> str:
    """``sha256:<hex>`` of the canonical JSON of :func:`line_parameters`."""
    digest = _digest(line_parameters(line))
    assert digest is not None  # a line's parameters are flat text keys and scalars
    return digest


def _digest(parameters: dict[str, Any]) -> str | None:
    """The fingerprint of ``parameters``, or None when they have no canonical JSON form (a gain
    file's parameters edited into nested keys of mixed types, an integer too long to print):
    no fingerprint matches them.  The size of ``parameters`` is bounded by the loader (aliases
    and nesting, :func:`~tensionctl.linefile.read_yaml`), so this cannot run away."""
    try:
        text = json.dumps(parameters, sort_keys=True, separators=(",", ":"), default=str)
    except (TypeError, ValueError, RecursionError):
        return None
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def _f(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [_f(v) for v in x.tolist()]
    if isinstance(x, (list, tuple)):
        return [_f(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def _pi_document(c: PIController) -> dict[str, Any]:
    Ts = c.sample_time
    loops = []
    for z in c.zones:
        def gains(gs: tuple[PIGains, ...], unit_p: str, unit_i: str) -> dict[str, Any]:
            d = {
                "continuous": {"kp": [g.kp for g in gs], "ki": [g.ki for g in gs], "kp_unit": unit_p, "ki_unit": unit_i},
            }
            if Ts:
                d["discrete"] = {"kp": [g.kp for g in gs], "ki_per_sample": [g.ki * Ts for g in gs],
                                 "form": "u[k] = kp e[k] + I[k]; I[k+1] = I[k] + ki_per_sample e[k]"}
            return d

        entry: dict[str, Any] = {
            "zone": z.zone,
            "actuated": sig.motor_input(z.roller),
            "measured": ([z.measured] if z.measured else []) + [sig.speed(z.roller)],
            "roll": z.roll,
            "radius_schedule_m": _f(z.radii),
            "speed_loop": gains(z.speed, "input per m/s", "input per m (per (m/s) s)"),
        }
        if z.tension is not None and z.carriage is not None:  # the dancer-position loop
            entry["tension_loop"] = gains(z.tension, "m/s per m", "m/s per m s")
            entry["load_cell_filter_rad_s"] = None if z.tension_filter is None else _f(z.tension_filter)
            entry["reference_filter_rad_s"] = None if z.reference_filter is None else _f(z.reference_filter)
        elif z.tension is not None:
            entry["tension_loop"] = gains(z.tension, "m/s per N", "m/s per N s")
            entry["load_cell_filter_rad_s"] = None if z.tension_filter is None else _f(z.tension_filter)
            entry["reference_filter_rad_s"] = None if z.reference_filter is None else _f(z.reference_filter)
        if z.active is not None:  # only on an active dancer's zone: other gain files stay as they were
            a = z.active
            entry["active_dancer"] = {
                "carriage": a.carriage, "input": a.input, "measured": [sig.tension(a.load_cell), a.speed_measurement],
                "law": "u = -(tension_gain (t - r_f) + speed_gain xdot) / force_gain;  r_f the prefiltered setpoint",
                "force_gain": a.force_gain, "tension_gain": a.tension_gain, "speed_gain": a.speed_gain,
                "units": "force_gain N per unit input, tension_gain N per N, speed_gain N s/m"}
        loops.append(entry)
    return {"loops": loops}


def _lqr_document(c: LQRController) -> dict[str, Any]:
    return {
        "structure": c.structure.value,
        "law": "u = u_ff - K[:, :n_states] (x - x_ref) - K[:, n_states:] z;  z' = y - r (integrals)",
        "blocks": [
            {
                "name": b.name,
                "states": list(b.states),
                "integrals": list(b.integrals),
                "inputs": list(b.inputs),
                "roll": b.roll,
                "radius_schedule_m": _f(b.radii),
                "K": _f(b.K),
                "K_unit": "input per N (t_), m/s (v_, xdot_), m (x_); integrals: N s (t_), m s (x_), m (v_)",
            }
            for b in c.blocks
        ],
    }


def _mpc_document(c: MPCController) -> dict[str, Any]:
    s = c.settings
    weights = {"tension": s.tension_weight, "speed": s.speed_weight, "input_rate": s.input_rate_weight,
               "soft_penalty": s.soft_penalty}
    units = "N for t_<span>, m/s for v_<roller>"
    if c.line.carriages:  # only with carriages: the gain files of other lines stay as they were
        weights["position"] = s.position_weight
        units += ", m for x_<carriage> (stroke_band of its stroke), m/s for xdot_<carriage>"
    return {
        "horizon": s.horizon,
        "weights": weights,
        "constraints": {
            "torque_limit": dict(zip(c.input_names, _f(c.limits))),
            "band_low": dict(zip(c._layout, _f(c.band[0] * c.scale))),
            "band_high": dict(zip(c._layout, _f(c.band[1] * c.scale))),
            "band_units": units,
        },
        "tracked": list(c.tracked),
    }


def _statespace_document(c: StateSpaceController) -> dict[str, Any]:
    Ts = c.sample_time
    A, B, C, D = c.discrete_matrices(Ts) if Ts else (c.A, c.B, c.C, c.D)
    return {
        "law": ("x[k+1] = A x[k] + B w[k]; u[k] = u_ff + C x[k] + D w[k]" if Ts else
                "x' = A x + B w; u = u_ff + C x + D w") + ";  w = [y - y_op; r - r_op]",
        "dt": Ts,
        "discretized": None if not (Ts and c.continuous) else c.method.value,
        "states": list(c.state_names),
        "inputs": list(c.measurement_names[:-2]) + list(c.reference_names),
        "outputs": list(c.input_names),
        "A": _f(A), "B": _f(B), "C": _f(C), "D": _f(D),
        "operating_point": dict(zip(list(c.measurement_names[:-2]) + list(c.reference_names),
                                    _f(np.concatenate([c.y_op, c.r_op])))),
        "units": "w: N for t_ and r_t_, m/s for v_ and r_v; u: input units",
    }


def gains_document(controllers: list[Controller], line: Line,
                   tuning: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The gain-file content for ``controllers`` designed for ``line``; ``tuning`` (by controller
    name) records how a tuned controller was tuned: the envelope, the goals reached
    (``TuneResult.as_dict``).  It is kept as written; ``check --gains`` re-verifies the gains."""
    entries = []
    for c in controllers:
        entry: dict[str, Any] = {
            "name": c.name,
            "method": c.settings.method.value,
            "material": c.material.value,
            "sample_time": c.sample_time,
            "settings": c.settings.model_dump(mode="json"),
            "torque_limits": dict(zip(c.input_names, _f(c.limits))),
        }
        if tuning and c.name in tuning:
            entry["tuning"] = dict(tuning[c.name])
        method = method_entry(c).method
        entry[method.value] = _SECTIONS[method][0](c)
        entries.append(entry)
    return {
        "schema_version": SCHEMA_VERSION,
        "tensionctl_version": __version__,
        "line": {"name": line.name, "fingerprint": fingerprint(line), "parameters": line_parameters(line)},
        "controllers": entries,
    }


def write_gains(controllers: list[Controller], line: Line, path: str | os.PathLike[str],
                tuning: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """Write a gain file for ``controllers`` (``tuning``: see :func:`gains_document`)."""
    path = Path(path)
    text = yaml.safe_dump(gains_document(controllers, line, tuning), sort_keys=False, width=120)
    header = (f"# tensionctl gain file (schema {SCHEMA_VERSION})\n"
              "# The controllers are rebuilt from the PI 'continuous' gains and the LQR 'K' matrices, which may be\n"
              "# edited. Each PI 'discrete' block is derived from them (kp, ki * sample_time): update or delete it\n"
              "# after editing the continuous gains. The line parameters must not be edited (fingerprint).\n")
    path.write_text(header + text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ loading
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


_Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]  # no strings, booleans, NaN or inf


class _LineEntry(_Strict):
    name: str
    fingerprint: str
    parameters: dict[str, Any]


class _Gains(_Strict):
    kp: list[_Number]
    ki: list[_Number]
    kp_unit: str
    ki_unit: str


class _DiscreteGains(_Strict):
    """Derived from the continuous gains; checked against them, never used to build."""

    kp: list[_Number]
    ki_per_sample: list[_Number]
    form: Optional[str] = None


class _LoopGains(_Strict):
    continuous: _Gains
    discrete: Optional[_DiscreteGains] = None


class _ActiveDancerDoc(_Strict):
    carriage: str
    input: str
    measured: list[str]
    law: str
    force_gain: _Number
    tension_gain: _Number
    speed_gain: _Number
    units: str


class _PILoop(_Strict):
    zone: str
    actuated: str
    measured: list[str]
    roll: Optional[str]
    radius_schedule_m: list[_Number]
    speed_loop: _LoopGains
    tension_loop: Optional[_LoopGains] = None
    load_cell_filter_rad_s: Optional[list[_Number]] = None
    reference_filter_rad_s: Optional[list[_Number]] = None
    active_dancer: Optional[_ActiveDancerDoc] = None


class _PIDoc(_Strict):
    loops: list[_PILoop]


class _LQRBlock(_Strict):
    name: str
    states: list[str]
    integrals: list[str]
    inputs: list[str]
    roll: Optional[str]
    radius_schedule_m: list[_Number]
    K: list[list[list[_Number]]]
    K_unit: str


class _LQRDoc(_Strict):
    structure: str
    law: str
    blocks: list[_LQRBlock]


class _Controller(_Strict):
    name: str
    method: Literal["pi", "lqr", "mpc", "statespace"]
    material: Literal["neo-hookean", "hookean"]
    sample_time: Optional[_Number]
    settings: dict[str, Any]
    torque_limits: dict[str, _Number]
    pi: Optional[_PIDoc] = None
    lqr: Optional[_LQRDoc] = None
    mpc: Optional[dict[str, Any]] = None
    statespace: Optional[dict[str, Any]] = None
    tuning: Optional[dict[str, Any]] = None


class _GainFile(_Strict):
    schema_version: Annotated[int, Strict()]
    tensionctl_version: str
    line: _LineEntry
    controllers: list[_Controller]


def _mismatch(file: str, stored: dict[str, Any], line: Line) -> GainFileError:
    here = line_parameters(line)
    diffs = [k for k in sorted(set(stored) | set(here)) if stored.get(k, "<absent>") != here.get(k, "<absent>")]
    shown = "; ".join(f"line.{clip(k)} is {shorten(here.get(k, '<absent>'))} here, "
                      f"{shorten(stored.get(k, '<absent>'))} in the file" for k in diffs[:3])
    more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
    return GainFileError(file, "line.fingerprint", f"the gains were designed for another line: {shown}{more}")


def _read(path: str | os.PathLike[str], line: Line | None) -> tuple[str, dict[str, Any], _GainFile]:
    """(file, raw mapping, typed document) of a gain file, after the file-level checks: YAML,
    schema version and schema, the fingerprint against the file's own parameters (and against
    ``line``'s when given), at least one controller, unique names."""
    file = os.fspath(path)
    try:
        data = read_yaml(file)
    except LineFileError as exc:
        raise GainFileError(exc.file, exc.path, exc.problem) from None
    if not isinstance(data, dict):
        got = "the file is empty" if data is None else f"got {type(data).__name__}"
        raise GainFileError(file, "", f"a gain file holds a mapping (schema_version, line, controllers); {got}")
    if "schema_version" not in data:
        raise GainFileError(file, "schema_version", f"required key is missing; this tensionctl reads {SCHEMA_VERSION}")
    version = data["schema_version"]
    if type(version) is not int or version != SCHEMA_VERSION:
        raise GainFileError(file, "schema_version", f"unsupported {shorten(version)}; this tensionctl reads {SCHEMA_VERSION}")
    try:
        doc = _GainFile.model_validate(data)
    except ValidationError as exc:
        err = plain_schema_error(exc, _GainFile)
        raise GainFileError(file, err.path, err.problem) from None
    own = _digest(doc.line.parameters)
    if own is None or doc.line.fingerprint != own:
        raise GainFileError(file, "line.fingerprint", "does not match the file's own line.parameters: "
                            "the file was edited or damaged")
    if line is not None and doc.line.fingerprint != fingerprint(line):
        raise _mismatch(file, doc.line.parameters, line)
    names = [c.name for c in doc.controllers]
    if not names:
        raise GainFileError(file, "controllers", "the file holds no controller")
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise GainFileError(file, f"controllers[{i}].name",
                                f"duplicate controller name {n!r} (controllers[{names.index(n)}])")
    return file, data, doc


def gain_file_controllers(path: str | os.PathLike[str], line: Line | None = None) -> list[str]:
    """The names of the controllers a gain file holds, in file order.

    The file goes through the same file-level checks as :func:`load_gains` (YAML, schema
    version, schema, the fingerprint against the file's own line parameters, at least one
    controller, unique names); with ``line`` also the fingerprint against that line.  Each
    controller's own content is checked when :func:`load_gains` rebuilds it.

    Raises
    ------
    GainFileError
    """
    _, _, doc = _read(path, line)
    return [c.name for c in doc.controllers]


def load_gains(path: str | os.PathLike[str], line: Line, name: str | None = None) -> Controller:
    """Rebuild the controller stored in a gain file, for ``line``.

    Parameters
    ----------
    path : path-like
    line : Line
        The line the controller will run on; its parameters must match the file's fingerprint.
    name : str, optional
        Which controller, when the file holds several.

    Raises
    ------
    GainFileError
        (a ``ValueError``) for a malformed file, an unknown schema version, a controller not in
        the file, or a fingerprint that does not match ``line`` (the message names the
        parameters that differ).
    """
    file, data, doc = _read(path, line)
    names = [c.name for c in doc.controllers]
    if name is None:
        if len(names) > 1:
            raise GainFileError(file, "controllers", f"the file holds several controllers ({', '.join(names)}); name one")
        k = 0
    elif name in names:
        k = names.index(name)
    else:
        raise GainFileError(file, "controllers", f"no controller {name!r}; the file holds: {', '.join(names)}")
    entry = doc.controllers[k]
    path_k = f"controllers[{k}]"
    try:
        settings = controller_settings(entry.settings, f"{path_k}.settings")
        return _rebuild(entry, settings, line, path_k, data["controllers"][k])
    except LineError as exc:
        raise GainFileError(file, exc.path, exc.problem) from None
    except DesignError as exc:  # settings that cannot be met on this line (e.g. a torque limit too small)
        raise GainFileError(file, f"{path_k}.settings", str(exc)) from None


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _first_difference(stored: Any, want: Any, path: str) -> tuple[str, Any, Any] | None:
    """(path, stored, wanted) of the first place two YAML-shaped values differ, else None.
    Numbers agree within the relative :data:`REL_TOL`; everything else must be equal."""
    if isinstance(stored, dict) and isinstance(want, dict):
        for key in list(want) + [k for k in stored if k not in want]:
            if key not in stored or key not in want:
                return f"{path}.{key}", stored.get(key, "<absent>"), want.get(key, "<absent>")
            found = _first_difference(stored[key], want[key], f"{path}.{key}")
            if found:
                return found
        return None
    if isinstance(stored, list) and isinstance(want, list) and len(stored) == len(want):
        for j, (a, b) in enumerate(zip(stored, want)):
            found = _first_difference(a, b, f"{path}[{j}]")
            if found:
                return found
        return None
    if _is_number(stored) and _is_number(want):
        return None if _close(stored, want) else (path, stored, want)
    return None if type(stored) is type(want) and stored == want else (path, stored, want)


def _rebuild(entry: _Controller, settings: ControllerSettings, line: Line, path: str,
             raw: dict[str, Any]) -> Controller:
    from ..materials import MaterialKind

    for key, stored, given in (("name", entry.name, settings.name), ("method", entry.method, settings.method.value),
                               ("sample_time", entry.sample_time, settings.sample_time),
                               ("material", entry.material, check_material(line, settings.material).value)):
        same = _close(stored, given) if _is_number(stored) and _is_number(given) else stored == given
        if not same:
            raise LineError(f"{path}.{key}", f"is {stored!r} but the settings give {given!r}")
    material = MaterialKind(entry.material)
    try:
        line = design_line(settings, line)
    except DesignError as exc:
        raise LineError(f"{path}.settings.model", exc.problem) from None
    c: Controller = _SECTIONS[method_entry(settings).method][1](entry, settings, line, material, path, raw)
    found = _first_difference(raw.get("torque_limits"), dict(zip(c.input_names, _f(c.limits))), f"{path}.torque_limits")
    if found:
        raise LineError(found[0], f"is {found[1]!r} but the settings give {found[2]!r} for this line "
                        f"(the torque limits follow from {path}.settings.torque_limits: edit those)")
    return c


def _rebuild_pi(entry: _Controller, settings: PISettings, line: Line, material: Any, path: str) -> PIController:
    if entry.pi is None:
        raise LineError(f"{path}.pi", "required for a PI controller")
    Ts = settings.sample_time
    loops = entry.pi.loops
    if len(loops) != len(line.zones):
        raise LineError(f"{path}.pi.loops", f"expected {len(line.zones)} loops, one per zone "
                        f"({', '.join(z.name for z in line.zones)}), got {len(loops)}")
    zones = []
    for i, (lp, z) in enumerate(zip(loops, line.zones)):
        p = f"{path}.pi.loops[{i}]"
        roller = line.rollers[z.roller]
        span = line.spans[z.setpoint_span].name if z.setpoint_span is not None else None
        held = line.carriages[z.carriage].name if span is None and z.carriage is not None else None
        outer = line.zone_output(z)
        want = {"zone": z.name, "actuated": sig.motor_input(roller.name),
                "measured": ([outer.name] if outer else []) + [sig.speed(roller.name)],
                "roll": roller.name if roller.is_roll else None}
        for key, value in want.items():
            if getattr(lp, key) != value:
                raise LineError(f"{p}.{key}",
                                f"expected {value!r} (zone {z.name!r} of this line), got {getattr(lp, key)!r}")
        if (lp.tension_loop is None) != (outer is None):
            raise LineError(f"{p}.tension_loop", f"required: zone {z.name!r} has a tension setpoint or holds a carriage"
                            if outer else f"zone {z.name!r} has no tension setpoint, so no tension loop")
        n = len(lp.radius_schedule_m)
        if n == 0:
            raise LineError(f"{p}.radius_schedule_m", "must hold at least one radius")
        sp = lp.speed_loop.continuous
        tl = lp.tension_loop.continuous if lp.tension_loop else None
        seqs = [("speed_loop.continuous.kp", sp.kp), ("speed_loop.continuous.ki", sp.ki)]
        if tl:
            seqs += [("tension_loop.continuous.kp", tl.kp), ("tension_loop.continuous.ki", tl.ki)]
        if lp.load_cell_filter_rad_s is not None:
            seqs.append(("load_cell_filter_rad_s", lp.load_cell_filter_rad_s))
        if lp.reference_filter_rad_s is not None:
            seqs.append(("reference_filter_rad_s", lp.reference_filter_rad_s))
        for what, seq in seqs:
            if len(seq) != n:
                raise LineError(f"{p}.{what}", f"expected {n} values (one per schedule radius), got {len(seq)}")
        for loop_name, loop in (("speed_loop", lp.speed_loop), ("tension_loop", lp.tension_loop)):
            if loop is not None and loop.discrete is not None:
                _check_discrete(loop, Ts, f"{p}.{loop_name}", loop_name, n)
        zones.append(ZoneLoops(
            zone=lp.zone,
            roller=roller.name,
            load_cell=span,
            roll=lp.roll,
            radii=np.array(lp.radius_schedule_m, float),
            speed=tuple(PIGains(p_, q) for p_, q in zip(sp.kp, sp.ki)),
            tension=tuple(PIGains(p_, q) for p_, q in zip(tl.kp, tl.ki)) if tl else None,
            tension_filter=tuple(lp.load_cell_filter_rad_s) if lp.load_cell_filter_rad_s else None,
            reference_filter=tuple(lp.reference_filter_rad_s) if lp.reference_filter_rad_s else None,
            carriage=held,
            active=_rebuild_active(lp, z, settings, line, p),
        ))
    try:
        return PIController(settings, line, material, tuple(zones))
    except DesignError:
        raise
    except (ValueError, KeyError) as exc:
        raise LineError(f"{path}.pi.loops", f"does not fit this line: {exc}") from None


def _rebuild_active(lp: _PILoop, z, settings: PISettings, line: Line, path: str) -> ActiveLoop | None:
    """A zone's active-dancer loop from its gain-file entry: present exactly where the design
    would have one (an actuated carriage on a zone with a load cell, ``active_dancer`` set), on
    the line's carriage, its force gain and measurements."""
    c = line.carriages[z.carriage] if z.carriage is not None else None
    expected = (settings.active_dancer is not None and c is not None and c.actuated and z.setpoint_span is not None)
    a = lp.active_dancer
    if a is None:
        if expected:
            raise LineError(f"{path}.active_dancer", f"required: carriage {c.name!r} of zone {z.name!r} is actuated "
                            "and the settings' active_dancer is set")
        return None
    if not expected:
        raise LineError(f"{path}.active_dancer", f"zone {z.name!r} has no active dancer here (an actuated carriage "
                        "under a load cell, with the settings' active_dancer set): delete this block")
    load_cell = line.spans[z.setpoint_span].name
    want = {"carriage": c.name, "input": sig.force_input(c.name),
            "measured": [sig.tension(load_cell), sig.carriage_speed(c.name)]}
    for key, value in want.items():
        if getattr(a, key) != value:
            raise LineError(f"{path}.active_dancer.{key}", f"expected {value!r} (zone {z.name!r} of this line), "
                            f"got {getattr(a, key)!r}")
    if not _close(a.force_gain, c.force_gain):
        raise LineError(f"{path}.active_dancer.force_gain", f"is {a.force_gain!r} but the line's carriage "
                        f"{c.name!r} has force_gain {c.force_gain!r}")
    for key in ("tension_gain", "speed_gain"):
        if getattr(a, key) < 0:
            raise LineError(f"{path}.active_dancer.{key}", f"must be >= 0 (got {getattr(a, key)!r})")
    return ActiveLoop(c.name, load_cell, float(c.force_gain), float(a.tension_gain), float(a.speed_gain))


def _check_discrete(loop: _LoopGains, Ts: float | None, path: str, loop_name: str, n: int) -> None:
    """The discrete block of a PI loop agrees with the continuous gains it derives from (it is
    optional: the controller is built from the continuous gains alone)."""
    if not Ts:
        raise LineError(f"{path}.discrete", "a continuous controller has no discrete gains; delete this block")
    derived = ("the discrete block is derived from the continuous gains: after editing those, "
               "update this block or delete it")
    g, d = loop.continuous, loop.discrete
    for key, given, source, factor in (("kp", d.kp, "kp", 1.0), ("ki_per_sample", d.ki_per_sample, "ki", Ts)):
        if len(given) != n:
            raise LineError(f"{path}.discrete.{key}",
                            f"expected {n} values (one per schedule radius), got {len(given)}; {derived}")
        for j, (value, base) in enumerate(zip(given, getattr(g, source))):
            want = base * factor
            if not _close(value, want):
                how = f"{loop_name}.continuous.{source}[{j}]" + (f" {base!r} * sample time {Ts!r}" if factor != 1.0
                                                                 else "")
                raise LineError(f"{path}.discrete.{key}[{j}]",
                                f"is {value!r} but {how} gives {want!r}; {derived}")


def _rebuild_lqr(entry: _Controller, settings: LQRSettings, line: Line, material: Any, path: str) -> LQRController:
    if entry.lqr is None:
        raise LineError(f"{path}.lqr", "required for an LQR controller")
    if entry.lqr.structure != settings.structure.value:
        raise LineError(f"{path}.lqr.structure", f"is {entry.lqr.structure!r} but the settings give "
                        f"{settings.structure.value!r}")
    states = linearize_layout(line)
    inputs = line.input_names  # the motors, then the actuated carriages' force inputs
    rolls = (None, line.unwind.name, line.rewind.name)
    blocks, driven = [], []
    for i, b in enumerate(entry.lqr.blocks):
        p = f"{path}.lqr.blocks[{i}]"
        for key, names, known in (("states", b.states, states), ("integrals", b.integrals, states),
                                  ("inputs", b.inputs, inputs)):
            for j, signal in enumerate(names):
                if signal not in known:
                    raise LineError(f"{p}.{key}[{j}]",
                                    f"no signal {signal!r} in this line; expected one of {', '.join(known)}")
        if b.roll not in rolls:
            raise LineError(f"{p}.roll", f"expected null or one of {', '.join(rolls[1:])}, got {b.roll!r}")
        if not b.radius_schedule_m:
            raise LineError(f"{p}.radius_schedule_m", "must hold at least one radius")
        want = (len(b.radius_schedule_m), len(b.inputs), len(b.states) + len(b.integrals))
        try:
            K = np.array(b.K, float)
        except ValueError:
            raise LineError(f"{p}.K", f"expected shape {want}; its rows have unequal lengths") from None
        if K.shape != want:
            raise LineError(f"{p}.K", f"expected shape {want}, got {K.shape}")
        blocks.append(LQRBlock(b.name, tuple(b.states), tuple(b.integrals), tuple(b.inputs), b.roll,
                               np.array(b.radius_schedule_m, float), K))
        driven += b.inputs
    if sorted(driven) != sorted(inputs):
        raise LineError(f"{path}.lqr.blocks", f"must drive each input once ({', '.join(inputs)}); "
                        f"they drive {', '.join(driven) or 'none'}")
    try:
        return LQRController(settings, line, material, tuple(blocks), ())
    except DesignError:
        raise
    except (ValueError, KeyError) as exc:
        raise LineError(f"{path}.lqr.blocks", f"does not fit this line: {exc}") from None


def _rebuild_mpc(entry: _Controller, settings: MPCSettings, line: Line, material: Any, path: str,
                 raw: dict[str, Any]) -> MPCController:
    """The MPC is rebuilt from its settings; the file's ``mpc`` section must agree with them."""
    if entry.mpc is None:
        raise LineError(f"{path}.mpc", "required for an MPC controller")
    c = design_mpc(settings, line)
    found = _first_difference(raw.get("mpc"), _mpc_document(c), f"{path}.mpc")
    if found:
        raise LineError(found[0], f"is {found[1]!r} but the settings give {found[2]!r} for this line "
                        f"(the MPC is rebuilt from {path}.settings: edit those)")
    return c


def _rebuild_statespace(entry: _Controller, settings: StateSpaceSettings, line: Line, material: Any, path: str,
                       raw: dict[str, Any]) -> StateSpaceController:
    """Rebuilt from its settings (which hold the matrices); the file's ``statespace`` section
    must agree with them."""
    if entry.statespace is None:
        raise LineError(f"{path}.statespace", "required for a statespace controller")
    try:
        c = design_statespace(settings, line)
    except DesignError as exc:
        raise LineError(f"{path}.settings" + (f".{exc.field}" if exc.field else ""), exc.problem) from None
    found = _first_difference(raw.get("statespace"), _statespace_document(c), f"{path}.statespace")
    if found:
        raise LineError(found[0], f"is {shorten(found[1])} but the settings give {shorten(found[2])} for this line "
                        f"(the controller is rebuilt from {path}.settings: edit those)")
    return c


_SECTIONS: dict[Method, tuple[Callable[..., dict[str, Any]], Callable[..., Controller]]] = {
    Method.PI: (_pi_document, lambda entry, settings, line, material, path, raw:
                _rebuild_pi(entry, settings, line, material, path)),
    Method.LQR: (_lqr_document, lambda entry, settings, line, material, path, raw:
                 _rebuild_lqr(entry, settings, line, material, path)),
    Method.MPC: (_mpc_document, _rebuild_mpc),
    Method.STATESPACE: (_statespace_document, _rebuild_statespace),
}
"""Per method, its gain-file section: ``(document(controller) -> dict, rebuild(entry, settings,
line, material, path, raw) -> Controller)``; the section's key is the method's name."""

_missing = set(METHODS) - set(_SECTIONS)
if _missing:  # a new method registered without its gain-file section fails at import, by name
    raise ImportError(f"gain files have no section for the design method(s) {sorted(m.value for m in _missing)}")
