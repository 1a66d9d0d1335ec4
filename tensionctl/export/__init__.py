"""Controller code for the drive: C99 and IEC 61131-3 Structured Text, and drive units.

``export_controller(controller, "c" | "st", directory)`` writes the controller's step as code
that a drive or PLC runs, with the same arithmetic as :meth:`Controller.step` (cascade,
schedule interpolation over the roll radii, anti-windup, filters, feed-forward), and a
parameter list in drive units next to it.  Both formats are printed from one intermediate form
(:mod:`tensionctl.export.ir`), built from the controller's arrays at export time
(:mod:`tensionctl.export.build`).  PI, LQR, state-space and MPC controllers export; the MPC's
step (:mod:`tensionctl.export.mpc`) solves its condensed QP exactly with a dual active-set
method (Goldfarb-Idnani) under a fixed cap of active-set changes per step.

``export_fmu(line, "line.fmu")`` writes the line's nonlinear plant as an FMI 2.0
co-simulation FMU (:mod:`tensionctl.export.fmu`).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from .._version import __version__
from ..design.base import Controller
from .build import ExportError, build_program, refusal
from .c import c_sources
from .fmu import FMUResult, export_fmu
from .ir import StepProgram
from .mpc import DEPENDENT_TOL
from .st import REAL_TYPES, st_source
from .units import drive_parameters

__all__ = ["ExportError", "ExportResult", "FMUResult", "FORMATS", "export_fmu", "REAL_TYPES", "build_program",
           "check_prefix",
           "default_prefix", "export_controller", "refusal"]

FORMATS = ("c", "st")

_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*")
MAX_PREFIX = 80


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    controller : str
    format : str
        ``c`` or ``st``.
    prefix : str
        Prefix of the C identifiers and file names, or the function block's name.
    files : tuple of Path
        Every file written: the code, then the drive parameter list.
    program : StepProgram
        The intermediate form the code was printed from.
    """

    controller: str
    format: str
    prefix: str
    files: tuple[Path, ...]
    program: StepProgram


def default_prefix(name: str) -> str:
    """The default prefix of a controller's code.

    Parameters
    ----------
    name : str
        The controller's name.

    Returns
    -------
    str
        ``tc_<name>`` with every run of characters other than letters and digits made one ``_``.
    """
    core = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")
    return f"tc_{core}" if core else "tc_controller"


def check_prefix(prefix: str) -> str | None:
    """Check a prefix of the generated code.

    Parameters
    ----------
    prefix : str

    Returns
    -------
    str or None
        Why ``prefix`` is no identifier in both C and IEC 61131-3 (a letter, then letters and
        digits with single underscores between them, at most 80 characters), or None.
    """
    if len(prefix) > MAX_PREFIX:
        return f"at most {MAX_PREFIX} characters (got {len(prefix)})"
    if not _IDENT.fullmatch(prefix):
        return ("must start with a letter and hold only letters, digits and single underscores between them "
                f"(an identifier in C and in IEC 61131-3; got {prefix!r})")
    return None


def export_controller(controller: Controller, format: str, directory: str | os.PathLike[str],
                      prefix: str | None = None, real_type: str = "LREAL",
                      qp_iterations: int | None = None) -> ExportResult:
    """Write ``controller``'s step as C99 or Structured Text, with its drive parameter list.

    Parameters
    ----------
    controller : Controller
        A designed (or loaded) PI, LQR, state-space or MPC (``solver: daqp``) controller with a
        sample time.
    format : {"c", "st"}
        ``c``: ``<prefix>.h`` and ``<prefix>.c``; ``st``: ``<prefix>.st`` (one FUNCTION_BLOCK).
    directory : path-like
        Folder to write into (created if missing).
    prefix : str, optional
        Prefix of the C struct, functions and files, or the function block's name (default
        :func:`default_prefix` of the controller's name).
    real_type : {"LREAL", "REAL"}
        Structured Text only: the floating-point type (an MPC: LREAL only).
    qp_iterations : int, optional
        MPC only: the QP solver's cap of active-set changes per step (default four times the
        QP's variables, at most the design's ``max_iter``).

    Returns
    -------
    ExportResult
        The files written, ``<prefix>_params.yaml`` (drive units) last.

    Raises
    ------
    ExportError
        (a :class:`~tensionctl.design.DesignError`) for a continuous design or an MPC with
        ``solver: osqp``.
    ValueError
        For an unknown format or real type, a prefix that is no identifier, a bad
        ``qp_iterations``, an MPC in REAL, or a controller without a compiled step (a PI with
        ``trim: pair``).
    """
    if format not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)} (got {format!r})")
    if real_type not in REAL_TYPES:
        raise ValueError(f"real type must be one of {', '.join(REAL_TYPES)} (got {real_type!r})")
    prefix = default_prefix(controller.name) if prefix is None else prefix
    why = check_prefix(prefix)
    if why:
        raise ValueError(f"prefix {why}")
    if real_type != "LREAL" and controller.settings.method.value == "mpc":
        raise ValueError(f"an MPC exports in LREAL only: its QP solver's tolerances (down to "
                         f"{DEPENDENT_TOL:g}) are far below {real_type}'s precision")
    if getattr(controller, "trims_reach_other_drives", False):
        raise ExportError(f"its step has no compiled form to export yet (trim {controller.settings.trim.value!r}); "
                          "export it with trim 'own'", "trim", controller.name)
    program = build_program(controller, qp_iterations)
    if format == "c":
        texts = c_sources(program, prefix, __version__)
    else:
        texts = {f"{prefix}.st": st_source(program, prefix, __version__, real_type)}
    params_name = f"{prefix}_params.yaml"
    doc = drive_parameters(controller, list(texts))
    header = (f"# Drive parameters of controller '{controller.name}' (tensionctl {__version__}), next to "
              f"{', '.join(texts)}.\n"
              "# PI gains also as Tn = kp/ki (s); feed-forward split into named torques (N m). SI units; per-unit "
              "where the line file rates the drives (rated_torque, rated_speed, gear_ratio).\n")
    texts[params_name] = header + yaml.safe_dump(doc, sort_keys=False, width=110, default_flow_style=None)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, text in texts.items():
        path = out / name
        path.write_text(text, encoding="utf-8")
        files.append(path)
    return ExportResult(controller.name, format, prefix, tuple(files), program)
