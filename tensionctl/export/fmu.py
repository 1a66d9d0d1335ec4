"""The line as an FMI 2.0 FMU, co-simulation and model exchange (C source, plus a binary where a
C compiler is found).

The FMU holds the nonlinear plant of :class:`~tensionctl.plant.NonlinearPlant` (the
right-hand side of :func:`tensionctl._kernels.rhs_into`, written out in C from the plant's
kernel arrays at export time) and integrates it with classical RK4 over each communication
step, in substeps no longer than the simulator's own step (``h |λ|max ≤ 0.5`` on the plant's
Jacobian at the operating point).

* inputs: ``u_<roller>`` of every driven roller (motor input; torque = torque_gain × u, start
  the steady input) and ``d_<roller>`` of every roller (torque disturbance, N m, start 0);
* outputs: ``v_<roller>`` (m/s), ``t_<span>`` (N, the damping's ``c λ̇/λ`` included),
  ``lambda_<span>`` (stretch), ``R_<unwind>``, ``R_<rewind>`` (m); on a line with carriages
  (dancers, festoons: :mod:`tensionctl.carriage`) also ``x_<carriage>`` (m), ``xdot_<carriage>``
  (m/s) and ``F_<carriage>`` (N, its load), the spans on a carriage at their length now with
  Eq. 12's moving-roller term, as the plant and the kernels;
* model exchange: the states ``x_<state>`` and their derivatives ``der(x_<state>)``, the
  importer's integrator advancing them;
* parameters (fixed): every number the model uses (radii, inertias, frictions, torque gains,
  core radii, span lengths, each carriage's mass, damping, spring rate, preload and geometry, the
  web's stiffness, damping, ``h/2π`` and ``2πρb``, the wound-in stretch, the RK4 substep) and the initial state (``start_<state>``, default the operating
  point at the line's current radii).

The FMU's C needs nothing beyond ``<math.h>``, ``<stdlib.h>`` and ``<string.h>``; it declares
the FMI 2.0 types itself, so it compiles without the standard's headers.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .. import equations as eq
from .._kernel_types import PlantArrays
from .. import signals as sig
from .._version import __version__
from ..line import Line
from ..plant import NonlinearPlant
from .build import ExportError
from .text import real_literal

__all__ = ["FMUResult", "export_fmu"]


@dataclass(frozen=True)
class FMUResult:
    """What :func:`export_fmu` wrote.

    Attributes
    ----------
    path : Path
        The ``.fmu`` archive.
    model_identifier : str
    guid : str
    binary : str or None
        The platform folder of the binary built into the archive (``linux64``), or None for a
        source-only FMU.
    substep : float
        The RK4 substep, s.
    """

    path: Path
    model_identifier: str
    guid: str
    binary: str | None
    substep: float


@dataclass(frozen=True)
class _Var:
    name: str
    causality: str
    start: float
    unit: str
    description: str


_DERIVED = ("inv_length", "inv_inertia", "inv_lam_wound")
"""Kernel-array fields that are reciprocals of others (the compiled kernels multiply by them):
the C source divides by the originals, so they are neither written nor part of the FMU's GUID."""


def _identifier(name: str) -> str:
    core = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")
    return "tc_line_" + (core or "line")


def _lit(x: float) -> str:
    return real_literal(float(x), "e")


def _substep(plant: NonlinearPlant) -> float:
    """The simulator's RK4 step: ``h |λ|max ≤ 0.5`` on the plant's Jacobian at the operating point."""
    J = plant.jacobian(0.0, plant.x0, plant.u0)
    lam = float(np.abs(np.linalg.eigvals(np.asarray(J, float))).max())
    return 0.5 / lam if lam > 0 else 1e-3


def _variables(plant: NonlinearPlant, P: PlantArrays, h: float) -> tuple[list[_Var], dict[str, int]]:
    line = plant.line
    radius, inertia, friction, gain, core, length = P.radius, P.inertia, P.friction, P.gain, P.core, P.length
    out: list[_Var] = []
    where: dict[str, int] = {}

    def add(kind: str, v: _Var) -> None:
        where.setdefault(kind, len(out))
        out.append(v)

    for a, i in enumerate(line.driven):
        r = line.rollers[i]
        add("u", _Var(sig.motor_input(r.name), "input", float(plant.u0[a]), "1",
                      f"motor input of {r.name} (torque = {r.torque_gain:g} N m per unit)"))
    for r in line.rollers:
        add("d", _Var(sig.disturbance(r.name), "input", 0.0, "N.m", f"torque disturbance on {r.name}"))
    for r in line.rollers:
        add("v", _Var(sig.speed(r.name), "output", float(plant.x0[plant.layout.speed(r.name)]), "m/s",
                      f"surface speed of {r.name}"))
    tens = plant.tensions(plant.x0)
    for j, s in enumerate(line.spans):
        add("t", _Var(sig.tension(s.name), "output", float(tens[j]), "N", f"tension of span {s.name}"))
    for s in line.spans:
        add("lam", _Var(sig.stretch(s.name), "output", float(plant.x0[plant.layout.stretch(s.name)]), "1",
                        f"stretch of span {s.name}"))
    for r in line.rolls:
        add("R", _Var(sig.radius(r.name), "output", float(plant.x0[plant.layout.radius(r.name)]), "m",
                      f"radius of roll {r.name}"))
    for c in line.carriages:
        add("xc", _Var(sig.position(c.name), "output", float(plant.x0[plant.layout.position(c.name)]), "m",
                       f"position of carriage {c.name} (0 at the line file's span lengths)"))
    for c in line.carriages:
        add("xdc", _Var(sig.carriage_speed(c.name), "output", float(plant.x0[plant.layout.carriage_speed(c.name)]),
                        "m/s", f"speed of carriage {c.name}"))
    for c in line.carriages:
        add("fc", _Var(sig.carriage_force(c.name), "output", float(c.preload), "N",
                       f"load force on carriage {c.name} (its preload)"))
    # parameters: the kernel arrays, then the initial state
    for i, r in enumerate(line.rollers):
        add("p_radius", _Var(f"radius_{r.name}", "parameter", float(radius[i]), "m",
                             f"radius of {r.name}" + (" (unused: a roll's radius is a state)" if r.is_roll else "")))
    for i, r in enumerate(line.rollers):
        add("p_inertia", _Var(f"inertia_{r.name}", "parameter", float(inertia[i]), "kg.m2",
                              f"inertia of {r.name}"
                              + (" (core and motor; the wound web is added)" if r.is_roll else "")))
    for i, r in enumerate(line.rollers):
        add("p_friction", _Var(f"friction_{r.name}", "parameter", float(friction[i]), "N.m.s/rad",
                               f"viscous bearing friction of {r.name}"))
    for i, r in enumerate(line.rollers):
        add("p_gain", _Var(f"torque_gain_{r.name}", "parameter", float(gain[i]), "N.m",
                           f"torque per unit input of {r.name} (0: idle)"))
    for i, r in enumerate(line.rollers):
        add("p_core", _Var(f"core_radius_{r.name}", "parameter", float(core[i]), "m",
                           f"core radius of {r.name} (0: not a roll)"))
    for j, s in enumerate(line.spans):
        add("p_length", _Var(f"length_{s.name}", "parameter", float(length[j]), "m", f"length of span {s.name}"))
    for name, unit, what, values in (("mass", "kg", "moving mass", P.car_mass),
                                     ("damping", "N.s/m", "viscous damping", P.car_damping),
                                     ("stiffness", "N/m", "spring rate", P.car_stiffness),
                                     ("preload", "N", "load force F0", P.car_preload),
                                     ("geometry", "1", "span lengthening per unit of travel g", P.car_geometry)):
        for k, c in enumerate(line.carriages):
            add(f"p_car_{name}", _Var(f"carriage_{name}_{c.name}", "parameter", float(values[k]), unit,
                                      f"{what} of carriage {c.name}"))
    c_h, k_rho, law, stiff, lam_wound, damping = P.c_h, P.k_rho, P.law, P.stiffness, P.lam_wound, P.damping
    law_name = ("G A (Neo-Hookean: t = G A (lambda - 1/lambda^2))" if law == 0.0
                else "E A (Hookean: t = E A (lambda - 1))")
    add("p_scalar", _Var("web_stiffness", "parameter", stiff, "N", f"web stiffness {law_name}"))
    out.append(_Var("web_damping", "parameter", damping, "N.s", "Kelvin-Voigt damping c (t += c dlambda/dt / lambda)"))
    out.append(_Var("c_h", "parameter", c_h, "m", "web thickness / (2 pi): roll radius change per radian"))
    out.append(_Var("k_rho", "parameter", k_rho, "kg/m2", "2 pi rho b: dJ/dR = k_rho R^3"))
    out.append(_Var("wound_stretch", "parameter", lam_wound, "1", "stretch of the web wound off the unwind"))
    out.append(_Var("rk4_substep", "parameter", h, "s", "longest RK4 substep inside a communication step"))
    for n, x in zip(plant.layout.names, plant.x0):
        add("x0", _Var(f"start_{n}", "parameter", float(x), "", f"initial {n}"))
    for s in plant.layout.signals:
        add("xs", _Var(f"x_{s.name}", "local", 0.0, "" if s.unit == "1" else s.unit, f"state {s.name} (model exchange)"))
    for s in plant.layout.signals:
        rate = {"m/s": "m/s2", "1": "1/s", "m": "m/s"}[s.unit]
        add("der", _Var(f"der(x_{s.name})", "local", 0.0, rate, f"derivative of the state {s.name}"))
    return out, where


def _model_description(line: Line, ident: str, guid: str, variables: list[_Var], where: dict[str, int],
                       h: float, transport: str, law: str) -> str:
    rows = []
    for k, v in enumerate(variables):
        attrs = f'name={quoteattr(v.name)} valueReference="{k}" description={quoteattr(v.description)} ' \
                f'causality="{v.causality}"'
        if v.causality == "parameter":
            attrs += ' variability="fixed" initial="exact"'
            real = f'<Real start="{_lit(v.start)}"' + (f' unit="{v.unit}"' if v.unit not in ("", "1") else "") + "/>"
        elif v.causality == "input":
            attrs += ' variability="continuous"'
            real = f'<Real start="{_lit(v.start)}"' + (f' unit="{v.unit}"' if v.unit not in ("", "1") else "") + "/>"
        else:
            attrs += ' variability="continuous" initial="calculated"'
            deriv = ""
            if v.name.startswith("der(x_"):
                deriv = f' derivative="{k - (where["der"] - where["xs"]) + 1}"'
            real = "<Real" + (f' unit="{v.unit}"' if v.unit not in ("", "1") else "") + deriv + "/>"
        rows.append(f"    <ScalarVariable {attrs}>\n      {real}\n    </ScalarVariable>")
    outputs = [k + 1 for k, v in enumerate(variables) if v.causality == "output"]
    states = [k + 1 for k, v in enumerate(variables) if v.name.startswith("x_") and v.causality == "local"]
    derivs = [k + 1 for k, v in enumerate(variables) if v.name.startswith("der(x_")]
    units = sorted({v.unit for v in variables if v.unit not in ("", "1")})
    unit_defs = "\n".join(f'    <Unit name="{u}"/>' for u in units)
    unknowns = "\n".join(f'      <Unknown index="{i}"/>' for i in outputs)
    der_unknowns = "\n".join(f'      <Unknown index="{i}"/>' for i in derivs)
    initial = "\n".join(f'      <Unknown index="{i}"/>' for i in sorted(outputs + states + derivs))
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(line.name)} guid="{guid}"
  description={quoteattr(f"tensionctl nonlinear plant of line {line.name} ({law}, {transport} transport)")}
  generationTool="tensionctl {__version__}" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="{ident}.c"/>
    </SourceFiles>
  </CoSimulation>
  <ModelExchange modelIdentifier="{ident}" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="{ident}.c"/>
    </SourceFiles>
  </ModelExchange>
  <UnitDefinitions>
{unit_defs}
  </UnitDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="{_lit(min(1e-3, h))}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}
    </Outputs>
    <Derivatives>
{der_unknowns}
    </Derivatives>
    <InitialUnknowns>
{initial}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''


_FMI_TYPES = r'''
/* FMI 2.0 types and the platform, as the standard's fmi2TypesPlatform.h and fmi2FunctionTypes.h
   define them (declared here so that this file compiles without the standard's headers). */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#if defined(_WIN32)
#define FMI2_EXPORT __declspec(dllexport)
#else
#define FMI2_EXPORT __attribute__((visibility("default")))
#endif
'''


class _C:
    """C text of an expression: the operators of :mod:`tensionctl.equations` build it, so that the
    FMU's C evaluates the equations the plant and the kernels evaluate (fully parenthesised)."""

    def __init__(self, text: str) -> None:
        self.text = text

    @staticmethod
    def _of(x: "_C | float") -> str:
        return x.text if isinstance(x, _C) else _lit(float(x))

    def _bin(self, op: str, other: "_C | float", swap: bool = False) -> "_C":
        a, b = (self._of(other), self.text) if swap else (self.text, self._of(other))
        return _C(f"({a} {op} {b})")

    def __add__(self, o): return self._bin("+", o)  # noqa: E704
    def __radd__(self, o): return self._bin("+", o, True)  # noqa: E704
    def __sub__(self, o): return self._bin("-", o)  # noqa: E704
    def __rsub__(self, o): return self._bin("-", o, True)  # noqa: E704
    def __mul__(self, o): return self._bin("*", o)  # noqa: E704
    def __rmul__(self, o): return self._bin("*", o, True)  # noqa: E704
    def __truediv__(self, o): return self._bin("/", o)  # noqa: E704
    def __rtruediv__(self, o): return self._bin("/", o, True)  # noqa: E704
    def __neg__(self): return _C(f"(-{self.text})")  # noqa: E704

    def __pow__(self, n: int) -> "_C":
        return _C(f"pow({self.text}, {float(n)!r})")

    def __str__(self) -> str:
        return self.text


def _c_equations() -> dict[str, str]:
    """The C text of each equation the FMU's right-hand side uses, on its C variable names."""
    C = _C
    return {
        "neo_hookean": str(eq.neo_hookean_tension(C("lam"), C("stiff"))),
        "hookean": str(eq.hookean_tension(C("lam"), C("stiff"))),
        "roll_inertia": str(eq.roll_inertia(C("J"), C("k_rho"), C("R"), C("core"))),
        "load": str(eq.roller_load(C("v"), C("t_down"), C("t_up"), C("R"),
                                   eq.winding_factor(C("J"), C("R"), C("k_rho"), C("JDOT")),
                                   C("p[VR_FRICTION + i]"), C("ROLL_SIGN[i]"), C("c_h"))),
        "speed_rate": str(eq.speed_rate(C("load"), C("tau[i]"), C("R"), C("J"))),
        "kinematic": str(eq.kinematic_relative_rate(C("x[j]"), C("x[j + 1]"), C("p[VR_LENGTH + j]"))),
        "mass_balance": str(eq.mass_balance_relative_rate(C("lam"), C("lam_in"), C("x[j]"), C("x[j + 1]"),
                                                          C("p[VR_LENGTH + j]"))),
        "span_length": str(eq.span_length(C("p[VR_LENGTH + j]"), C("geom"), C("x[NX0 + k]"))),
        "kinematic_moving": str(eq.kinematic_relative_rate(C("x[j]"), C("x[j + 1]"), C("L_t"))),
        "mass_balance_moving": str(eq.mass_balance_relative_rate(C("lam"), C("lam_in"), C("x[j]"), C("x[j + 1]"),
                                                                 C("L_t"))),
        "moving_rate": str(eq.moving_length_relative_rate(C("geom"), C("x[NX0 + NC + k]"), C("L_t"))),
        "carriage_acceleration": str(eq.carriage_acceleration(
            C("p[VR_CAR_PRELOAD + k]"), C("total"), C("x[NX0 + k]"), C("x[NX0 + NC + k]"), C("p[VR_CAR_MASS + k]"),
            C("p[VR_CAR_DAMPING + k]"), C("p[VR_CAR_STIFFNESS + k]"), C("p[VR_CAR_GEOMETRY + k]"))),
        "unwind_radius": str(eq.radius_rate(-1.0, C("c_h"), C("x[0]"), C("R0"))),
        "rewind_radius": str(eq.radius_rate(1.0, C("c_h"), C("x[NR - 1]"), C("Rn"))),
    }


def _c_source(ident: str, guid: str, variables: list[_Var], where: dict[str, int], nr: int, ns: int,
              law: float, transport: float, jdot: float, roll_sign: np.ndarray, span_carriage: np.ndarray) -> str:
    nv = len(variables)
    starts = ", ".join(_lit(v.start) for v in variables)
    W = {"xc": 0, "xdc": 0, "fc": 0, **{f"p_car_{n}": 0 for n in ("mass", "damping", "stiffness", "preload",
                                                                  "geometry")}, **where}
    nc = int(span_carriage.max()) + 1 if span_carriage.size and span_carriage.max() >= 0 else 0
    signs = ", ".join(_lit(x) for x in roll_sign)
    cars = ", ".join(str(int(k)) for k in span_carriage) if ns else "-1"
    E = _c_equations()
    return f'''/*
 * FMI 2.0 co-simulation FMU of a tensionctl line (generated by tensionctl {__version__}).
 * The nonlinear plant of tensionctl.NonlinearPlant (tensionctl._kernels.rhs_into), integrated by
 * classical RK4 over each communication step in substeps of at most rk4_substep.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
{_FMI_TYPES}
#define NV {nv}        /* variables (value references 0..NV-1) */
#define NR {nr}        /* rollers */
#define NS {ns}        /* spans */
#define NC {nc}        /* carriages (moving rollers) */
#define NX0 (NR + NS + 2) /* states: speeds, stretches, the two roll radii, */
#define NX (NX0 + 2 * NC) /* then the carriages' positions and speeds */
#define LAW {_lit(law)}         /* 0 Neo-Hookean, 1 Hookean */
#define TRANSPORT {_lit(transport)}   /* 0 kinematic, 1 mass balance */
#define JDOT {_lit(jdot)}        /* 1: the roll equation keeps J' w (paper), 0: momentum */
/* first value reference of each group */
#define VR_U {W["u"]}
#define VR_D {W["d"]}
#define VR_V {W["v"]}
#define VR_T {W["t"]}
#define VR_LAM {W["lam"]}
#define VR_R {W["R"]}
#define VR_RADIUS {W["p_radius"]}
#define VR_INERTIA {W["p_inertia"]}
#define VR_FRICTION {W["p_friction"]}
#define VR_GAIN {W["p_gain"]}
#define VR_CORE {W["p_core"]}
#define VR_LENGTH {W["p_length"]}
#define VR_STIFF {W["p_scalar"]}
#define VR_DAMPING ({W["p_scalar"]} + 1)
#define VR_CH ({W["p_scalar"]} + 2)
#define VR_KRHO ({W["p_scalar"]} + 3)
#define VR_LAMW ({W["p_scalar"]} + 4)
#define VR_H ({W["p_scalar"]} + 5)
#define VR_X0 {W["x0"]}
#define VR_XS {W["xs"]}
#define VR_DER {W["der"]}
#define N_DRIVEN {W["d"] - W["u"]}
#define VR_XC {W["xc"]}
#define VR_XDC {W["xdc"]}
#define VR_FC {W["fc"]}
#define VR_CAR_MASS {W["p_car_mass"]}
#define VR_CAR_DAMPING {W["p_car_damping"]}
#define VR_CAR_STIFFNESS {W["p_car_stiffness"]}
#define VR_CAR_PRELOAD {W["p_car_preload"]}
#define VR_CAR_GEOMETRY {W["p_car_geometry"]}

static const double START[NV] = {{{starts}}};
static const double ROLL_SIGN[NR] = {{{signs}}};
static const int SPAN_CARRIAGE[NS > 0 ? NS : 1] = {{{cars}}}; /* the carriage carrying each span, -1: fixed */
static const char *GUID = "{guid}";

typedef struct {{
    double v[NV];      /* every variable, by value reference */
    double x[NX];      /* state */
    double time;
    int initialised;
    fmi2CallbackFunctions cb;
    char name[64];
}} Instance;

static double law_tension(double lam, double stiff)
{{
    if (lam < 1.0) return 0.0;
    if (LAW == 0.0) return {E['neo_hookean']};
    return {E['hookean']};
}}

/* lambda'/lambda of span j on carriage k at its length now L + g x, with the moving-roller
   term g x'/L (paper Eq. 12), as tensionctl._kernels._moving_span_rate */
static double moving_span_rate(const Instance *m, const double *x, int j, int k)
{{
    const double *p = m->v;
    double geom = p[VR_CAR_GEOMETRY + k], lam = x[NR + j], g;
    double L_t = {E['span_length']};
    if (TRANSPORT == 0.0) {{
        g = {E['kinematic_moving']};
    }} else {{
        double lam_in = j == 0 ? p[VR_LAMW] : x[NR + j - 1];
        g = {E['mass_balance_moving']};
    }}
    return g + {E['moving_rate']};
}}

/* span tensions at state x (damping included, clipped at 0) */
static void tensions(const Instance *m, const double *x, double *t)
{{
    const double *p = m->v;
    int j;
    for (j = 0; j < NS; ++j) {{
        double lam = x[NR + j];
        t[j] = law_tension(lam, p[VR_STIFF]);
        if (p[VR_DAMPING] != 0.0 && lam > 1.0) {{
            double g;
            if (SPAN_CARRIAGE[j] >= 0) {{
                g = moving_span_rate(m, x, j, SPAN_CARRIAGE[j]);
            }} else if (TRANSPORT == 0.0) {{
                g = {E['kinematic']};
            }} else {{
                double lam_in = j == 0 ? p[VR_LAMW] : x[NR + j - 1];
                g = {E['mass_balance']};
            }}
            t[j] = t[j] + p[VR_DAMPING] * g;
            if (t[j] < 0.0) t[j] = 0.0;
        }}
    }}
}}

/* torque on every roller: motor (gain u) plus disturbance */
static void torques(const Instance *m, double *tau)
{{
    const double *p = m->v;
    int i, a = 0;
    for (i = 0; i < NR; ++i) {{
        tau[i] = p[VR_D + i];
        if (p[VR_GAIN + i] != 0.0) {{
            tau[i] = p[VR_GAIN + i] * p[VR_U + a] + p[VR_D + i];
            ++a;
        }}
    }}
}}

static void rhs(const Instance *m, const double *x, const double *tau, double *dx)
{{
    const double *p = m->v;
    double t[NS > 0 ? NS : 1];
    double c_h = p[VR_CH], k_rho = p[VR_KRHO];
    double R0 = x[NR + NS], Rn = x[NR + NS + 1];
    int i, j;
    tensions(m, x, t);
    for (i = 0; i < NR; ++i) {{
        double R = p[VR_RADIUS + i], J = p[VR_INERTIA + i], v = x[i], load, core = p[VR_CORE + i];
        double t_down = i < NS ? t[i] : 0.0, t_up = i >= 1 ? t[i - 1] : 0.0;
        if (i == 0) {{
            R = R0;
            J = {E['roll_inertia']};
        }} else if (i == NR - 1) {{
            R = Rn;
            J = {E['roll_inertia']};
        }}
        load = {E['load']};
        dx[i] = {E['speed_rate']};
    }}
    for (j = 0; j < NS; ++j) {{
        double lam = x[NR + j];
        if (SPAN_CARRIAGE[j] >= 0) {{
            dx[NR + j] = lam * moving_span_rate(m, x, j, SPAN_CARRIAGE[j]);
        }} else if (TRANSPORT == 0.0) {{
            dx[NR + j] = lam * {E['kinematic']};
        }} else {{
            double lam_in = j == 0 ? p[VR_LAMW] : x[NR + j - 1];
            dx[NR + j] = lam * {E['mass_balance']};
        }}
    }}
    dx[NR + NS] = {E['unwind_radius']};
    dx[NR + NS + 1] = {E['rewind_radius']};
    for (i = 0; i < NC; ++i) {{  /* carriages: x' = v, m v' = F0 - g sum t_j - c v - k x */
        int k = i;
        double total = 0.0;
        for (j = 0; j < NS; ++j) {{
            if (SPAN_CARRIAGE[j] == k) total += t[j];
        }}
        dx[NX0 + k] = x[NX0 + NC + k];
        dx[NX0 + NC + k] = {E['carriage_acceleration']};
    }}
}}

static void rk4(const Instance *m, double *x, const double *tau, double h)
{{
    double k1[NX], k2[NX], k3[NX], k4[NX], xt[NX];
    int i;
    rhs(m, x, tau, k1);
    for (i = 0; i < NX; ++i) xt[i] = x[i] + 0.5 * h * k1[i];
    rhs(m, xt, tau, k2);
    for (i = 0; i < NX; ++i) xt[i] = x[i] + 0.5 * h * k2[i];
    rhs(m, xt, tau, k3);
    for (i = 0; i < NX; ++i) xt[i] = x[i] + h * k3[i];
    rhs(m, xt, tau, k4);
    for (i = 0; i < NX; ++i) x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}}

/* the outputs, the state variables and their derivatives from the state */
static void outputs(Instance *m)
{{
    double t[NS > 0 ? NS : 1], tau[NR], dx[NX];
    int i;
    torques(m, tau);
    rhs(m, m->x, tau, dx);
    for (i = 0; i < NX; ++i) {{
        m->v[VR_XS + i] = m->x[i];
        m->v[VR_DER + i] = dx[i];
    }}
    tensions(m, m->x, t);
    for (i = 0; i < NR; ++i) m->v[VR_V + i] = m->x[i];
    for (i = 0; i < NS; ++i) {{
        m->v[VR_T + i] = t[i];
        m->v[VR_LAM + i] = m->x[NR + i];
    }}
    m->v[VR_R] = m->x[NR + NS];
    m->v[VR_R + 1] = m->x[NR + NS + 1];
    for (i = 0; i < NC; ++i) {{
        m->v[VR_XC + i] = m->x[NX0 + i];
        m->v[VR_XDC + i] = m->x[NX0 + NC + i];
        m->v[VR_FC + i] = m->v[VR_CAR_PRELOAD + i];
    }}
}}

static int finite_state(const Instance *m)
{{
    int i;
    for (i = 0; i < NX; ++i) {{
        if (!(m->x[i] == m->x[i]) || m->x[i] > 1e300 || m->x[i] < -1e300) return 0;
    }}
    return m->x[NR + NS] > 0.0 && m->x[NR + NS + 1] > 0.0;
}}

static void logmsg(Instance *m, fmi2Status status, const char *message)
{{
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, status, "error", message);
}}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) {{ return "default"; }}
FMI2_EXPORT const char *fmi2GetVersion(void) {{ return "2.0"; }}

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{{
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                          const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{{
    Instance *m;
    (void)resources; (void)visible; (void)logging;
    (void)type;  /* both co-simulation and model exchange */
    if (guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    m = (Instance *)calloc(1, sizeof(Instance));
    if (m == NULL) return NULL;
    if (cb) memcpy((void *)&m->cb, cb, sizeof(fmi2CallbackFunctions));
    strncpy(m->name, name ? name : "{ident}", sizeof(m->name) - 1);
    memcpy(m->v, START, sizeof(START));
    return m;
}}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {{ free(c); }}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                                           fmi2Boolean stopDefined, fmi2Real stop)
{{
    Instance *m = (Instance *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    m->time = start;
    return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {{ (void)c; return fmi2OK; }}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{{
    Instance *m = (Instance *)c;
    int i;
    if (!(m->v[VR_H] > 0.0)) {{
        logmsg(m, fmi2Error, "rk4_substep must be positive");
        return fmi2Error;
    }}
    for (i = 0; i < NX; ++i) m->x[i] = m->v[VR_X0 + i];
    outputs(m);
    m->initialised = 1;
    return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {{ (void)c; return fmi2OK; }}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{{
    Instance *m = (Instance *)c;
    memcpy(m->v, START, sizeof(START));
    m->initialised = 0;
    m->time = 0.0;
    return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{{
    Instance *m = (Instance *)c;
    size_t k;
    if (!m->initialised) {{
        int i;
        for (i = 0; i < NX; ++i) m->x[i] = m->v[VR_X0 + i];
    }}
    outputs(m);
    for (k = 0; k < n; ++k) {{
        if (vr[k] >= NV) return fmi2Error;
        value[k] = m->v[vr[k]];
    }}
    return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{{
    Instance *m = (Instance *)c;
    size_t k;
    for (k = 0; k < n; ++k) {{
        if (vr[k] >= NV) return fmi2Error;
        if (vr[k] >= VR_V && vr[k] < VR_RADIUS) return fmi2Error;  /* outputs cannot be set */
        if (vr[k] >= VR_XS) return fmi2Error;  /* states and derivatives: fmi2SetContinuousStates */
        if (vr[k] >= VR_RADIUS && m->initialised) return fmi2Error;  /* fixed parameters */
        m->v[vr[k]] = value[k];
    }}
    return fmi2OK;
}}

#define UNSUPPORTED_GET(NAME, T) \\
    FMI2_EXPORT fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) \\
    {{ (void)c; (void)vr; (void)value; return n == 0 ? fmi2OK : fmi2Error; }}
#define UNSUPPORTED_SET(NAME, T) \\
    FMI2_EXPORT fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T value[]) \\
    {{ (void)c; (void)vr; (void)value; return n == 0 ? fmi2OK : fmi2Error; }}
UNSUPPORTED_GET(fmi2GetInteger, fmi2Integer)
UNSUPPORTED_GET(fmi2GetBoolean, fmi2Boolean)
UNSUPPORTED_GET(fmi2GetString, fmi2String)
UNSUPPORTED_SET(fmi2SetInteger, fmi2Integer)
UNSUPPORTED_SET(fmi2SetBoolean, fmi2Boolean)
UNSUPPORTED_SET(fmi2SetString, fmi2String)

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {{ (void)c; (void)s; return fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {{ (void)c; (void)s; return fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {{ (void)c; (void)s; return fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{{ (void)c; (void)s; (void)n; return fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{{ (void)c; (void)s; (void)b; (void)n; return fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{{ (void)c; (void)b; (void)n; (void)s; return fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                                    fmi2Real dz[])
{{ (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error; }}

FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[], const fmi2Real value[])
{{ (void)c; (void)vr; (void)order; (void)value; return n == 0 ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[], fmi2Real value[])
{{ (void)c; (void)vr; (void)order; (void)value; return n == 0 ? fmi2OK : fmi2Error; }}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{{
    Instance *m = (Instance *)c;
    double tau[NR], hs;
    long k, n;
    (void)noSetPrior;
    if (!(h >= 0.0)) return fmi2Error;
    torques(m, tau);
    n = (long)ceil(h / m->v[VR_H]);
    if (n < 1) n = 1;
    hs = h / (double)n;
    for (k = 0; k < n; ++k) rk4(m, m->x, tau, hs);
    m->time = t + h;
    if (!finite_state(m)) {{
        logmsg(m, fmi2Error, "the state left the physical range (a slack or runaway line)");
        return fmi2Error;
    }}
    outputs(m);
    return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {{ (void)c; return fmi2Error; }}

/* model exchange: the importer's integrator advances the state */
FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {{ ((Instance *)c)->time = t; return fmi2OK; }}
FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{{
    Instance *m = (Instance *)c;
    size_t i;
    if (n != NX) return fmi2Error;
    for (i = 0; i < n; ++i) m->x[i] = x[i];
    return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{{
    Instance *m = (Instance *)c;
    size_t i;
    if (n != NX) return fmi2Error;
    for (i = 0; i < n; ++i) x[i] = m->x[i];
    return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{{
    Instance *m = (Instance *)c;
    double tau[NR];
    if (n != NX) return fmi2Error;
    torques(m, tau);
    rhs(m, m->x, tau, dx);
    return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{{
    Instance *m = (Instance *)c;
    size_t i;
    for (i = 0; i < n && i < NX; ++i) x[i] = fabs(m->v[VR_X0 + i]) > 0.0 ? fabs(m->v[VR_X0 + i]) : 1.0;
    return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n)
{{ (void)c; (void)z; return n == 0 ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) {{ (void)c; return fmi2OK; }}
FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{{
    (void)c;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {{ (void)c; return fmi2OK; }}
FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEvent,
                                                   fmi2Boolean *terminate)
{{
    Instance *m = (Instance *)c;
    (void)noSetPrior;
    *enterEvent = fmi2False;
    *terminate = finite_state(m) ? fmi2False : fmi2True;
    return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{{
    Instance *m = (Instance *)c;
    if (s == fmi2LastSuccessfulTime) {{ *v = m->time; return fmi2OK; }}
    return fmi2Discard;
}}
FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
'''


def _compile(source: Path, ident: str, folder: Path) -> str | None:
    """Build ``binaries/linux64/<ident>.so`` with the system C compiler (Linux x86-64 only)."""
    import platform
    import sys

    cc = next((shutil.which(n) for n in ("cc", "gcc", "clang") if shutil.which(n)), None)
    if cc is None or not sys.platform.startswith("linux") or platform.machine() not in ("x86_64", "AMD64"):
        return None
    out = folder / "binaries" / "linux64"
    out.mkdir(parents=True)
    cmd = [cc, "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-o", str(out / f"{ident}.so"),
           str(source), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ExportError(f"the FMU's C source did not compile ({' '.join(cmd)}): {proc.stderr.strip()[:500]}")
    return "linux64"


def export_fmu(line: Line, path: str | os.PathLike[str], material=None, transport=None,
               binary: bool = True) -> FMUResult:
    """Write ``line``'s nonlinear plant as an FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    line : Line
    path : path-like
        The ``.fmu`` file to write (its folder must exist).
    material, transport : optional
        Plant law and span model (default the line's), as :class:`~tensionctl.NonlinearPlant`.
    binary : bool
        Also build ``binaries/linux64`` with the system C compiler where there is one (the FMU
        always holds its C source).

    Returns
    -------
    FMUResult
    """
    plant = NonlinearPlant(line, material=material, transport=transport)
    P = plant.kernel_arrays()
    known = ("radius", "inertia", "friction", "gain", "roll_sign", "core", "length",
             *_DERIVED, "c_h", "k_rho", "law", "stiffness", "transport", "lam_wound", "jdot", "damping", "roll_state")
    carriage_fields = ("span_carriage", "span_geometry", "car_mass", "car_damping", "car_stiffness", "car_preload",
                       "car_geometry", "car_gain", "car_input", "car_x", "car_v")
    eccentric_fields = ("ecc_index", "ecc_e", "ecc_phase")  # empty for the round rolls this writer builds
    if line.actuated:  # the FMU's inputs are the motors' (issue 15's force input: not yet)
        names = ", ".join(line.carriages[k].name for k in line.actuated)
        raise ExportError(f"line {line.name!r} has an actuated carriage ({names}): the FMU has no force input for "
                          "it; export a line whose carriages are passive (no force_gain)", "line.carriages")
    if P._fields != known + carriage_fields + eccentric_fields or len(P.ecc_index):
        # a plant parameter the C source below would not carry (an eccentric roll: not written)
        raise ExportError(f"the plant's kernel arrays are {P._fields}, the FMU writer knows "
                          f"{known + carriage_fields + eccentric_fields} with every roll round; "
                          "update tensionctl/export/fmu.py")
    nr, ns = len(P.radius), len(P.length)
    if [plant.layout.radius(r.name) for r in line.rolls] != [nr + ns, nr + ns + 1]:
        # the C source below holds the two roll radii after the speeds and stretches
        raise ExportError("the FMU writer knows plants whose last two states are the unwind and rewind radii; "
                          "update tensionctl/export/fmu.py for this layout")
    nc = len(line.carriages)
    if list(P.car_x) != list(range(nr + ns + 2, nr + ns + 2 + nc)) or \
            list(P.car_v) != list(range(nr + ns + 2 + nc, nr + ns + 2 + 2 * nc)) or \
            not np.array_equal(P.span_geometry[P.span_carriage >= 0], P.car_geometry[P.span_carriage[P.span_carriage >= 0]]):
        # the C source holds the carriages' positions, then their speeds, after the radii; a span's g its carriage's
        raise ExportError("the FMU writer knows plants whose carriage positions and then speeds follow the radii; "
                          "update tensionctl/export/fmu.py for this layout")
    ident = _identifier(line.name)
    numbers = repr(tuple(np.concatenate([np.ravel(a) for f, a in zip(P._fields, P) if f not in _DERIVED]).tolist()))
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"tensionctl:{line.name}:{numbers}")) + "}"
    h = _substep(plant)
    variables, where = _variables(plant, P, h)
    law = plant.law.kind.value
    source = _c_source(ident, guid, variables, where, len(P.radius), len(P.length), P.law, P.transport,
                       P.jdot, P.roll_sign, np.asarray(P.span_carriage))
    xml = _model_description(line, ident, guid, variables, where, h, plant.transport.value, law)
    path = Path(path)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "sources").mkdir()
        (root / "sources" / f"{ident}.c").write_text(source, encoding="utf-8")
        (root / "modelDescription.xml").write_text(xml, encoding="utf-8")
        built = _compile(root / "sources" / f"{ident}.c", ident, root) if binary else None
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(root).as_posix())
    if not math.isfinite(h):
        raise ExportError("the plant's RK4 substep is not finite")
    return FMUResult(path, ident, guid, built, h)
