"""Helpers of the export tests: controllers to export, the measurement sequences they are driven
with, the generated C compiled and called through ctypes, and the generated Structured Text
translated back to Python."""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lines import FILM, build
from tensionctl.design import LQRSettings, PISettings, design_controller, load_design
from tensionctl.design.base import Controller

DESIGNS = Path(__file__).parents[2] / "designs"
DAMPED_WEB = {**FILM["web"], "damping": 600.0}  # N s: c/(E A) = 10 ms


def c_compiler() -> str | None:
    """The system C compiler (``cc``, else ``gcc`` or ``clang``), or None."""
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def controller_cases() -> list:
    """``(id, factory)`` pairs: PI and LQR (decentralised and centralised) on shipped designs and
    on the film line built in code (an idler in its unwind zone), with feed-forward on and off
    and both roll equations."""

    def shipped(file: str, name: str, **changes):
        def make() -> Controller:
            design = load_design(DESIGNS / file)
            settings = design.controller(name)
            if changes:
                settings = type(settings).model_validate({**settings.model_dump(), **changes})
            line = design.line
            return design_controller(settings, line)
        return make

    def film(settings, **line_changes):
        return lambda: design_controller(settings, build(FILM, **line_changes))

    cases = [
        ("opp-pi", shipped("opp-film-4roll.yaml", "pi")),
        ("opp-lqr", shipped("opp-film-4roll.yaml", "lqr")),
        ("opp-lqr-centralised", shipped("opp-film-4roll.yaml", "lqr", structure="centralised")),
        ("process-pi", shipped("process-line-6span.yaml", "pi")),
        ("process-lqr", shipped("process-line-6span.yaml", "lqr")),
        ("process-lqr-centralised", shipped("process-line-6span.yaml", "lqr", structure="centralised")),
        ("winder-pi-hookean", shipped("winder-3motor.yaml", "pi-hookean")),
        ("winder-lqr", shipped("winder-3motor.yaml", "lqr")),
        ("nonwoven-pi", shipped("nonwoven-large-strain.yaml", "pi")),
        ("dancer-pi", shipped("opp-film-dancer.yaml", "pi")),  # a zone holding its carriage: x_dancer, r_x_dancer
        ("festoon-pi", shipped("festoon-accumulator.yaml", "pi")),
        ("dancer-lqr", shipped("opp-film-dancer.yaml", "lqr")),  # x_dancer, xdot_dancer states; integrates x
        ("spring-dancer-lqr", shipped("opp-film-spring-dancer.yaml", "lqr")),  # x_ref moves with r_t_s1
        ("film-pi-no-feedforward", film(PISettings(name="pi-noff", sample_time=1e-3, feedforward=False))),
        ("film-pi-no-filters", film(PISettings(name="pi-nofilt", sample_time=2e-3, load_cell_filter=None,
                                               reference_filter=None, schedule_points=3))),
        ("film-lqr-paper-roll", film(LQRSettings(name="lqr-paper", sample_time=1e-3), roll_equation="paper",
                                     transport="mass-balance")),
        ("film-lqr-centralised", film(LQRSettings(name="lqr-c", sample_time=1e-3, structure="centralised"),
                                      transport="mass-balance")),
        # a damped web (Kelvin-Voigt, relaxation time 10 ms): whatever the design makes of the
        # damping, the exported step must still be the controller's own
        ("film-lqr-damped", film(LQRSettings(name="lqr-d", sample_time=1e-3), web=DAMPED_WEB)),
        ("film-pi-damped", film(PISettings(name="pi-d", sample_time=1e-3), web={**DAMPED_WEB, "damping": 60.0})),
    ]
    return [pytest.param(factory, id=name) for name, factory in cases]


def sequence(ctrl: Controller, steps: int = 300, seed: int = 11) -> list[tuple[np.ndarray, np.ndarray]]:
    """Measurement and reference vectors (``Controller.step``'s order, radii last) for ``steps``
    samples: random around the operating point, radii across (and past) the schedules, on the
    schedule radii themselves now and then, kicks that drive the inputs into their limits, and
    a moving speed reference (feed-forward of the acceleration)."""
    line = ctrl.line
    rng = np.random.default_rng(seed)
    extra = np.random.default_rng(seed + 1000)
    y0, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
    lo = np.array([line.rollers[0].core_radius, line.rollers[-1].core_radius])
    hi = np.array([line.rollers[0].full_radius, line.rollers[-1].full_radius])
    marks = [np.linspace(lo[i], hi[i], 5) for i in range(2)]
    out = []
    for k in range(steps):
        y = y0 * (1 + 2e-3 * rng.standard_normal(len(y0)))
        y[-2:] = lo + (hi - lo) * (rng.random(2) * 1.2 - 0.1)  # across and past the schedules
        if k % 17 == 5:  # exactly on a schedule radius or an end
            y[-2:] = [marks[i][rng.integers(0, 5)] for i in range(2)]
        r = r0 * (1 + 2e-3 * rng.standard_normal(len(r0)))
        # a signal whose operating value is 0 (a carriage's position and its setpoint) moves by
        # millimetres (a generator of its own: the other signals' sequences stay as they were)
        y[:-2] += np.where(y0[:-2] == 0.0, 1e-3 * extra.standard_normal(len(y0) - 2), 0.0)
        r += np.where(r0 == 0.0, 1e-3 * extra.standard_normal(len(r0)), 0.0)
        if 40 <= k % 60 < 48:
            y[:-2] *= 1.0 + (3.0 if k % 120 < 60 else -0.6)  # kicks that saturate, both ways
        out.append((y, r))
    return out


def compare(ctrl: Controller, run, steps: int = 300, seed: int = 11) -> int:
    """Drive ``ctrl.step`` and ``run(meas, ref, radii) -> (u, saturated)`` with the same sequence
    and require agreement to 1e-12 of the signal's scale; returns the number of saturated steps."""
    ctrl.reset()
    scale = float(np.abs(ctrl.limits).max())
    saturated = 0
    for k, (y, r) in enumerate(sequence(ctrl, steps, seed)):
        ref = ctrl.step(y, r)
        u, sat = run(y[:-2], r, y[-2:])
        np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-12 * scale, err_msg=f"step {k}")
        got = tuple(n for n, h in zip(ctrl.input_names, sat) if h)
        if got != ctrl.info.saturated:
            raise AssertionError(f"step {k}: saturated {got} against {ctrl.info.saturated}")
        saturated += bool(sat.any())
    return saturated


class CStep:
    """The generated C compiled into a shared library and called through ctypes."""

    def __init__(self, folder: Path, prefix: str, n_meas: int, n_ref: int, n_u: int) -> None:
        cc = c_compiler()
        if cc is None:
            pytest.skip("no C compiler (cc, gcc, clang) on this machine: the generated C cannot be compiled")
        lib = folder / f"lib{prefix}.so"
        cmd = [cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
               "-o", str(lib), str(folder / f"{prefix}.c"), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise AssertionError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
        self.lib = ctypes.CDLL(str(lib))
        self.header = (folder / f"{prefix}.h").read_text()
        self._struct = _state_struct(self.header)
        self.state = ctypes.create_string_buffer(max(1 << 16, ctypes.sizeof(self._struct)))
        dp = ctypes.POINTER(ctypes.c_double)
        self._init = getattr(self.lib, f"{prefix}_init")
        self._init.argtypes = [ctypes.c_void_p]
        self._step = getattr(self.lib, f"{prefix}_step")
        self._step.argtypes = [ctypes.c_void_p, dp, dp, dp, dp]
        self.n_u = n_u
        self.n_meas, self.n_ref = n_meas, n_ref
        self._init(self.state)

    def field(self, name: str):
        """A member of the state struct (a number, or a list for an array)."""
        value = getattr(self._struct.from_buffer(self.state), name)
        return list(value) if isinstance(value, ctypes.Array) else value

    def saturated(self) -> np.ndarray:
        """The state struct's ``saturated`` flags (its last member)."""
        return np.array(self.field("saturated"), bool)

    def __call__(self, meas: np.ndarray, ref: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = np.ascontiguousarray(meas, float)
        r = np.ascontiguousarray(ref, float)
        R = np.ascontiguousarray(radii, float)
        if m.shape != (self.n_meas,) or r.shape != (self.n_ref,):
            raise AssertionError(f"signal sizes {m.shape}, {r.shape}")
        u = np.zeros(self.n_u)
        dp = ctypes.POINTER(ctypes.c_double)
        self._step(self.state, m.ctypes.data_as(dp), r.ctypes.data_as(dp), R.ctypes.data_as(dp), u.ctypes.data_as(dp))
        return u, self.saturated()


_CTYPES = {"double": ctypes.c_double, "long": ctypes.c_long, "int": ctypes.c_int}


def _state_struct(header: str) -> type:
    """The header's state struct as a ctypes Structure (members ``type name;`` or ``type name[size];``)."""
    m = re.search(r"typedef struct \{(.*?)\}", header, re.S)
    fields = []
    for ln in m.group(1).splitlines():
        decl = ln.split("/*")[0].strip().rstrip(";")
        if not decl:
            continue
        f = re.fullmatch(r"(double|long|int) (\w+)(?:\[(\d+)\])?", decl)
        if f is None:
            raise AssertionError(f"state struct member not understood: {decl!r}")
        t = _CTYPES[f.group(1)]
        fields.append((f.group(2), t * int(f.group(3)) if f.group(3) else t))
    return type("State", (ctypes.Structure,), {"_fields_": fields})


# ------------------------------------------------------------------ Structured Text back to Python
_DECL = re.compile(r"^\s*(\w+)\s*:\s*(ARRAY\[0\.\.(\d+)\]\s+OF\s+)?(\w+)\s*(?::=\s*(.+?))?;")


class STStep:
    """The generated function block run in Python: its declarations become variables (the
    ``VAR`` block persists between calls, as a function block instance's memory does) and its
    statements are translated line by line (``:=`` to ``=``, ``IF/ELSIF/ELSE/END_IF`` and
    ``FOR i := a TO b DO/END_FOR`` to Python blocks, ``EXIT`` to ``break``, ``AND OR NOT``,
    ``= <>``, ``EXP SQRT ABS``, ``TRUE/FALSE``); anything else fails the test."""

    def __init__(self, text: str) -> None:
        self.ns: dict = {"EXP": math.exp, "SQRT": math.sqrt, "ABS": abs}
        self.io: dict[str, str] = {}
        lines = text.splitlines()
        start = next(i for i, ln in enumerate(lines) if ln.startswith("FUNCTION_BLOCK"))
        k = start + 1
        section = None
        while True:
            ln = _strip_comment(lines[k]).strip()
            k += 1
            if ln in ("VAR_INPUT", "VAR_OUTPUT", "VAR", "VAR_TEMP", "VAR CONSTANT"):
                section = ln
                continue
            if ln == "END_VAR":
                section = None
                continue
            if section is None and ln:
                k -= 1
                break
            if not ln:
                continue
            m = _DECL.match(ln)
            if m is None:
                raise AssertionError(f"declaration not understood: {ln!r}")
            name, arr, hi, typ, init = m.groups()
            self.io[name] = section
            zero = {"BOOL": False, "DINT": 0}.get(typ, 0.0)
            if arr:
                value = eval(init.replace("TRUE", "True").replace("FALSE", "False")) if init else [zero] * (int(hi) + 1)
                self.ns[name] = list(value)
            else:
                self.ns[name] = eval(_expr(init)) if init else zero
        end = next(i for i, ln in enumerate(lines) if ln.startswith("END_FUNCTION_BLOCK"))
        self.code = compile(_translate(lines[k:end]), "<st>", "exec")

    def __call__(self, meas, ref, radii, reset: bool = False) -> tuple[np.ndarray, np.ndarray]:
        self.ns["meas"], self.ns["refs"], self.ns["radii"] = list(map(float, meas)), list(map(float, ref)), \
            list(map(float, radii))
        self.ns["reset"] = reset
        exec(self.code, self.ns)
        return np.array(self.ns["u"], float), np.array(self.ns["saturated"], bool)


def _strip_comment(line: str) -> str:
    return re.sub(r"\(\*.*?\*\)", "", line)


def _expr(text: str) -> str:
    out = re.sub(r"\bAND\b", "and", text)
    out = re.sub(r"\bOR\b", "or", out)
    out = re.sub(r"\bNOT\b", "not", out)
    out = re.sub(r"\bTRUE\b", "True", out)
    out = re.sub(r"\bFALSE\b", "False", out)
    out = out.replace("<>", "!=")
    out = re.sub(r"(?<![<>:!=])=(?!=)", "==", out)
    if re.search(r"\*\*|\bMOD\b|\bXOR\b|\bDIV\b", out):
        raise AssertionError(f"operator the translation does not know in {text!r}")
    return out


def _translate(lines: list[str]) -> str:
    py, depth = [], 0
    for raw in lines:
        ln = _strip_comment(raw).strip()
        if not ln:
            continue
        if m := re.fullmatch(r"IF (.+) THEN", ln):
            py.append("    " * depth + f"if {_expr(m.group(1))}:")
            depth += 1
        elif m := re.fullmatch(r"ELSIF (.+) THEN", ln):
            py.append("    " * (depth - 1) + f"elif {_expr(m.group(1))}:")
        elif ln == "ELSE":
            py.append("    " * (depth - 1) + "else:")
        elif ln == "END_IF;":
            py.append("    " * depth + "pass")
            depth -= 1
        elif m := re.fullmatch(r"FOR (\w+) := (.+) TO (.+) DO", ln):  # the bounds are evaluated once, as in IEC
            py.append("    " * depth + f"for {m.group(1)} in range({_expr(m.group(2))}, ({_expr(m.group(3))}) + 1):")
            depth += 1
        elif ln == "END_FOR;":
            py.append("    " * depth + "pass")
            depth -= 1
        elif ln == "EXIT;":
            py.append("    " * depth + "break")
        elif m := re.fullmatch(r"(\w+|\w+\[[\w\[\]() +*-]+\]) := (.+);", ln):
            py.append("    " * depth + f"{m.group(1)} = {_expr(m.group(2))}")
        else:
            raise AssertionError(f"statement not understood: {ln!r}")
    if depth != 0:
        raise AssertionError("unbalanced IF/END_IF or FOR/END_FOR")
    return "\n".join(py) + "\n"
