"""Export linear models as JSON, YAML or MATLAB ``.mat``, and read them back.

All three carry the same content: ``states``, ``inputs`` (motor inputs then torque
disturbances), ``outputs``, the explicit ``A``, ``B``, ``C``, ``D`` (for the scaled forms
``A = M⁻¹(C + couplings)``), and ``zones``: each zone's ``M``, ``C``, ``B``, ``E``, couplings
``A`` (by neighbouring zone) and signal names.  In ``.mat`` files the zones are a cell array of
structs with a ``name`` field (zone names need not be MATLAB identifiers), and each zone's
couplings a cell array of structs ``{zone, A}``.
"""

from __future__ import annotations

import enum
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io
import yaml

from .. import _json
from .._version import __version__
from ..linefile import parse_yaml
from ..tables import format_table
from .model import LinearModel

__all__ = ["ExportFormat", "model_to_dict", "model_text", "write_model", "read_model"]


class ExportFormat(str, enum.Enum):
    """File formats of :func:`write_model`."""

    JSON = "json"
    YAML = "yaml"
    MAT = "mat"


def _matrix(a: Any) -> list[list[float]]:
    arr = a.toarray() if hasattr(a, "toarray") else np.asarray(a, float)
    return [[float(v) for v in row] for row in np.atleast_2d(arr)]


def model_to_dict(model: LinearModel) -> dict[str, Any]:
    """Plain-data form of a linear model (lists of floats, names as strings)."""
    return {
        "tensionctl_version": __version__,
        "line": model.line.name,
        "form": model.form.value,
        "material": model.material.value,
        "transport": model.transport.value,
        "scaled": model.scaled,
        "t_ref": model.t_ref,
        "v_ref": model.v_ref,
        "states": list(model.states),
        "inputs": list(model.inputs + model.disturbances),
        "outputs": list(model.outputs),
        "A": _matrix(model.A),
        "B": _matrix(model.B),
        "C": _matrix(model.C),
        "D": _matrix(model.D),
        "zones": {
            name: {
                "kind": z.kind.value,
                "states": list(z.states),
                "inputs": list(z.inputs),
                "disturbances": list(z.disturbances),
                "outputs": list(z.outputs),
                "M": _matrix(z.M),
                "C": _matrix(z.C),
                "B": _matrix(z.B),
                "E": _matrix(z.E),
                "A": {other: _matrix(blk) for other, blk in z.A.items()},
            }
            for name, z in model.zones.items()
        },
    }


def _to_mat(data: dict[str, Any]) -> dict[str, Any]:
    def cell(names: list[str]) -> np.ndarray:
        out = np.empty((len(names),), dtype=object)
        out[:] = names
        return out

    zones = np.empty((len(data["zones"]),), dtype=object)
    for k, (name, z) in enumerate(data["zones"].items()):
        coup = np.empty((len(z["A"]),), dtype=object)
        for c, (other, blk) in enumerate(z["A"].items()):
            coup[c] = {"zone": other, "A": np.array(blk)}
        zones[k] = {
            "name": name,
            "kind": z["kind"],
            "states": cell(z["states"]),
            "inputs": cell(z["inputs"]),
            "disturbances": cell(z["disturbances"]),
            "outputs": cell(z["outputs"]),
            "M": np.array(z["M"]),
            "C": np.array(z["C"]),
            "B": np.array(z["B"]),
            "E": np.array(z["E"]),
            "A": coup,
        }
    out = {k: v for k, v in data.items() if k != "zones"}
    for key in ("states", "inputs", "outputs"):
        out[key] = cell(data[key])
    for key in ("A", "B", "C", "D"):
        out[key] = np.array(data[key], float)
    out["zones"] = zones
    return out


def write_model(model: LinearModel, path: str | os.PathLike[str], fmt: ExportFormat | str | None = None) -> Path:
    """Write ``model`` to ``path`` as JSON, YAML or .mat (default: from the file suffix)."""
    path = Path(path)
    if fmt is None:
        fmt = {".json": "json", ".yaml": "yaml", ".yml": "yaml", ".mat": "mat"}.get(path.suffix.lower())
        if fmt is None:
            raise ValueError(f"{path}: cannot tell the format from the suffix; use .json, .yaml or .mat")
    fmt = ExportFormat(fmt)
    data = model_to_dict(model)
    if fmt is ExportFormat.JSON:
        path.write_text(_json.dumps(data, indent=1) + "\n", encoding="utf-8")
    elif fmt is ExportFormat.YAML:
        path.write_text(yaml.safe_dump(data, sort_keys=False, width=1000), encoding="utf-8")
    else:
        scipy.io.savemat(path, _to_mat(data), oned_as="column")
    return path


def _names(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    return [str(v) for v in np.atleast_1d(value).tolist()]


def _arr(value: Any, shape_hint: tuple[int, int] | None = None) -> np.ndarray:
    a = np.atleast_2d(np.asarray(value, float))
    if shape_hint is not None and a.size == shape_hint[0] * shape_hint[1]:
        a = a.reshape(shape_hint)
    return a


def read_model(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a file written by :func:`write_model`: names as lists, matrices as arrays."""
    path = Path(path)
    if path.suffix.lower() == ".mat":
        raw = scipy.io.loadmat(path, simplify_cells=True)
        zones_raw = raw["zones"]
        if isinstance(zones_raw, dict):
            zones_raw = [zones_raw]
        zones = {}
        for z in zones_raw:
            coup = z["A"]
            coup = [coup] if isinstance(coup, dict) else list(np.atleast_1d(coup))
            nz = len(_names(z["states"]))
            zones[str(z["name"])] = {
                "kind": str(z["kind"]),
                "states": _names(z["states"]),
                "inputs": _names(z["inputs"]),
                "disturbances": _names(z["disturbances"]),
                "outputs": _names(z["outputs"]) if np.size(z["outputs"]) else [],
                "M": _arr(z["M"], (nz, nz)),
                "C": _arr(z["C"], (nz, nz)),
                "B": _arr(z["B"], (nz, 1)),
                "E": _arr(z["E"], (nz, len(_names(z["disturbances"])))),
                "A": {str(c["zone"]): np.atleast_2d(np.asarray(c["A"], float)) for c in coup},
            }
        states, inputs, outputs = _names(raw["states"]), _names(raw["inputs"]), _names(raw["outputs"])
        n = len(states)
        out = {k: raw[k] for k in ("line", "form", "material", "transport", "t_ref", "v_ref", "scaled")}
        out["scaled"] = bool(out["scaled"])
        out.update(
            states=states, inputs=inputs, outputs=outputs,
            A=_arr(raw["A"], (n, n)), B=_arr(raw["B"], (n, len(inputs))),
            C=_arr(raw["C"], (len(outputs), n)), D=_arr(raw["D"], (len(outputs), len(inputs))),
            zones=zones,
        )
        # couplings keep their exact block shapes only when the zone sizes are known
        for name, z in zones.items():
            for other, blk in z["A"].items():
                z["A"][other] = blk.reshape(len(z["states"]), len(zones[other]["states"]))
        return out
    text = path.read_text(encoding="utf-8")
    data = json.loads(text) if path.suffix.lower() == ".json" else parse_yaml(text, str(path))  # bounded loader
    for key in ("A", "B", "C", "D"):
        data[key] = np.array(data[key], float)
    for z in data["zones"].values():
        for key in ("M", "C", "B", "E"):
            z[key] = np.array(z[key], float)
        z["A"] = {k: np.array(v, float) for k, v in z["A"].items()}
    return data


def _block(title: str, mat: np.ndarray, rows: tuple[str, ...], cols: tuple[str, ...]) -> str:
    body = [[r, *[float(v) for v in row]] for r, row in zip(rows, np.atleast_2d(mat))]
    return f"{title}\n" + format_table(["", *cols], body)


def model_text(model: LinearModel) -> str:
    """Human-readable summary: the zone blocks with signal names, and the eigenvalues."""
    units = "scaled (t~ = t/t_ref, v~ = v/v_ref)" if model.scaled else "physical (N, m/s)"
    parts = [
        f"linear model of {model.line.name}: form {model.form.value}, material {model.material.value}, "
        f"transport {model.transport.value}, {units}; t_ref = {model.t_ref:g} N, v_ref = {model.v_ref:g} m/s",
        f"states  {', '.join(model.states)}",
        f"inputs  {', '.join(model.inputs + model.disturbances)}",
        f"outputs {', '.join(model.outputs)}",
    ]
    for name, z in model.zones.items():
        parts += ["", f"zone {name} ({z.kind.value})"]
        parts.append(_block("M", z.M, z.states, z.states))
        parts.append(_block("C", z.C, z.states, z.states))
        parts.append(_block("B", z.B, z.states, z.inputs))
        for other, blk in z.A.items():
            parts.append(_block(f"A[{other}]", blk, z.states, model.zones[other].states))
    ev = model.eigenvalues()
    parts += ["", "eigenvalues of A (1/s)"]
    parts += [f"  {v.real:+.6g} {v.imag:+.6g}j" for v in ev]
    return "\n".join(parts)
