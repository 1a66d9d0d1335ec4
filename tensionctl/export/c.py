"""C99 back-end: a header and a source file per controller, needing nothing beyond ``<math.h>``.

The header declares the state struct ``<prefix>_state``, ``<prefix>_init`` and
``<prefix>_step`` and lists the signals of each array in order with their units; the source
holds the gains as ``static const`` tables and the step printed from the
:class:`~tensionctl.export.ir.StepProgram`.  The state struct holds the memory, the work arrays
(:attr:`~tensionctl.export.ir.Storage.WORK`) and the reported outputs other than ``u``, the
``saturated`` flags last.  Integers are ``long`` (at least 32 bits, as IEC's ``DINT``).
"""

from __future__ import annotations

from .ir import (FUNCTIONS, Assign, Bin, Bool, Call, Cmp, Comment, Exit, Expr, For, If, Int, Logic, Neg, Not, Num,
                 Ref, StepProgram, Storage, Type, Var, precedence)
from .text import header_lines, real_literal

__all__ = ["c_sources"]

_IN_PARAMS = ("meas", "ref", "radii")

_MEMORY = {"mpc": "disturbance estimate, last state and input, warm start", "": "integrators, filters"}
"""What a controller's memory holds, for the header's words on init."""


def _ctype(t: Type) -> str:
    return {Type.REAL: "double", Type.INT: "long", Type.BOOL: "int"}[t]


def _literal(x: float) -> str:
    return real_literal(x, exponent="e")


class _Printer:
    def __init__(self, prog: StepProgram) -> None:
        self.prog = prog

    def name(self, v: Var) -> str:
        if v.storage in (Storage.STATE, Storage.WORK) or (v.storage is Storage.OUTPUT and v.name != "u"):
            return f"s->{v.name}"
        return v.name

    def expr(self, e: Expr, parent: int = 0, right: bool = False) -> str:
        p = precedence(e)
        text = self._bare(e)
        if p < parent or (right and p == parent) or (isinstance(e, (Neg,)) and parent > 0) \
                or (isinstance(e, Num) and p == 30 and parent > 0):
            return f"({text})"
        return text

    def _bare(self, e: Expr) -> str:
        if isinstance(e, Num):
            return _literal(e.value)
        if isinstance(e, Int):
            return str(e.value)
        if isinstance(e, Bool):
            return "1" if e.value else "0"
        if isinstance(e, Ref):
            base = self.name(e.var)
            return base if e.index is None else f"{base}[{self.expr(e.index)}]"
        if isinstance(e, Bin):
            p = precedence(e)
            return f"{self.expr(e.left, p)} {e.op} {self.expr(e.right, p, right=True)}"
        if isinstance(e, Neg):
            return f"-{self.expr(e.operand, 30)}"
        if isinstance(e, Call):
            return f"{FUNCTIONS[e.fn][0]}({', '.join(self.expr(a) for a in e.args)})"
        if isinstance(e, Cmp):
            return f"{self.expr(e.left, 6)} {e.op} {self.expr(e.right, 6)}"
        if isinstance(e, Logic):
            op = "&&" if e.op == "and" else "||"
            return f"{self._operand(e.left)} {op} {self._operand(e.right)}"
        if isinstance(e, Not):
            return f"!({self.expr(e.operand)})"
        raise TypeError(f"unknown expression {e!r}")

    def _operand(self, e: Expr) -> str:
        """An operand of a logical operator: anything but a plain variable in parentheses."""
        text = self.expr(e)
        return text if isinstance(e, (Ref, Bool)) else f"({text})"

    def stmts(self, body, indent: int) -> list[str]:
        pad = "    " * indent
        out: list[str] = []
        for s in body:
            if isinstance(s, Comment):
                out.append(f"{pad}/* {s.text} */")
            elif isinstance(s, Assign):
                out.append(f"{pad}{self.expr(s.target)} = {self.expr(s.value)};")
            elif isinstance(s, If):
                for k, (cond, block) in enumerate(s.branches):
                    kw = "if" if k == 0 else "} else if"
                    out.append(f"{pad}{kw} ({self.expr(cond)}) {{")
                    out += self.stmts(block, indent + 1)
                if s.orelse:
                    out.append(f"{pad}}} else {{")
                    out += self.stmts(s.orelse, indent + 1)
                out.append(f"{pad}}}")
            elif isinstance(s, For):
                i = self.expr(s.var)
                out.append(f"{pad}for ({i} = {self.expr(s.start)}; {i} < {self.expr(s.stop, 6)}; ++{i}) {{")
                out += self.stmts(s.body, indent + 1)
                out.append(f"{pad}}}")
            elif isinstance(s, Exit):
                out.append(f"{pad}break;")
            else:
                raise TypeError(f"unknown statement {s!r}")
        return out


def _signal_table(prog: StepProgram) -> list[str]:
    lines = []
    for arr, sigs, what in (("meas", prog.meas, "measurements"), ("ref", prog.ref, "references"),
                            ("radii", prog.radii, f"measured roll radii (used by: {prog.radii_use})"),
                            ("u", prog.out, "outputs: motor inputs, absolute ("
                             + ("the steady inputs included" if prog.method == "mpc" else "feed-forward included")
                             + "), saturated")):
        lines.append(f"{arr}[{len(sigs)}]: {what}")
        for k, s in enumerate(sigs):
            lines.append(f"  [{k}] {s.name:<20} {s.unit:<6} {s.meaning}")
    return lines


def c_sources(prog: StepProgram, prefix: str, version: str) -> dict[str, str]:
    """The header and source of ``prog`` as ``{file name: text}``.

    Parameters
    ----------
    prog : StepProgram
    prefix : str
        C identifier prefixing the struct, the functions and the file names.
    version : str
        tensionctl version, for the header comment.
    """
    P = _Printer(prog)
    guard = f"{prefix.upper()}_H"
    state_t = f"{prefix}_state"
    head = header_lines(prog, version) + [""] + _signal_table(prog) + [
        "",
        f"Use: {state_t} s; {prefix}_init(&s); then once per sample ({prog.sample_time:g} s)",
        f"{prefix}_step(&s, meas, ref, radii, u). s.saturated[i] is 1 where u[i] was clipped this step.",
        f"Call {prefix}_init again to clear the memory ({_MEMORY.get(prog.method, _MEMORY[''])}).",
    ]
    h = ["/*"] + [f" * {x}".rstrip() for x in head] + [" */", f"#ifndef {guard}", f"#define {guard}", ""]
    for arr, sigs in (("MEAS", prog.meas), ("REF", prog.ref), ("RADII", prog.radii), ("U", prog.out)):
        h.append(f"#define {prefix.upper()}_N_{arr} {len(sigs)}")
    h += ["", "typedef struct {"]
    for v in prog.of(Storage.STATE) + prog.of(Storage.WORK) + [o for o in prog.of(Storage.OUTPUT)
                                                               if o.name not in ("u", "saturated")]:
        dim = "" if v.size is None else f"[{v.size}]"
        h.append(f"    {_ctype(v.type)} {v.name}{dim};  /* {v.comment} */")
    h.append(f"    int saturated[{len(prog.out)}];  /* 1 where u was clipped at its limit in the last step */")
    h += [f"}} {state_t};", "",
          f"void {prefix}_init({state_t} *s);",
          f"void {prefix}_step({state_t} *s, const double *meas, const double *ref, const double *radii, double *u);",
          "", f"#endif /* {guard} */", ""]
    c = ["/*"] + [f" * {x}".rstrip() for x in header_lines(prog, version)] + [" */",
         "#include <math.h>", f'#include "{prefix}.h"', ""]
    for v in prog.of(Storage.CONST):
        vals = ", ".join(str(int(x)) if v.type is Type.INT else _literal(x) for x in v.value)
        c.append(f"/* {v.comment} */")
        c.append(f"static const {_ctype(v.type)} {v.name}[{v.size}] = {{{vals}}};")
    c += ["", f"void {prefix}_init({state_t} *s)", "{"]
    for v in prog.of(Storage.STATE):
        values = [v.value] if v.size is None else list(v.value)
        for k, init in enumerate(values):
            target = f"s->{v.name}" if v.size is None else f"s->{v.name}[{k}]"
            c.append(f"    {target} = {_init_literal(v.type, init)};")
    c.append(f"    {{ int i; for (i = 0; i < {len(prog.out)}; ++i) s->saturated[i] = 0; }}")
    c += ["}", "",
          f"void {prefix}_step({state_t} *s, const double *meas, const double *ref, const double *radii, double *u)",
          "{"]
    for v in prog.of(Storage.TEMP):
        if v.size is not None:
            raise ValueError(f"temporary {v.name} is an array: declare it Storage.WORK (the state struct)")
        zero = "0" if v.type is not Type.REAL else "0.0"
        c.append(f"    {_ctype(v.type)} {v.name} = {zero};  /* {v.comment} */")
    used = _used_inputs(prog)
    for name in _IN_PARAMS:
        if name not in used:
            c.append(f"    (void){name};  /* unused by this controller */")
    c += P.stmts(prog.body, 1)
    c += ["}", ""]
    return {f"{prefix}.h": "\n".join(h), f"{prefix}.c": "\n".join(c)}


def _init_literal(t: Type, value) -> str:
    if t is Type.BOOL:
        return "1" if value else "0"
    if t is Type.INT:
        return str(int(value))
    return _literal(float(value))


def _used_inputs(prog: StepProgram) -> set[str]:
    used: set[str] = set()

    def walk_e(e) -> None:
        if isinstance(e, Ref):
            used.add(e.var.name)
            if e.index is not None:
                walk_e(e.index)
        for attr in ("left", "right", "operand"):
            if hasattr(e, attr):
                walk_e(getattr(e, attr))
        if isinstance(e, Call):
            for a in e.args:
                walk_e(a)

    def walk(body) -> None:
        for s in body:
            if isinstance(s, Assign):
                walk_e(s.value)
            elif isinstance(s, If):
                for cond, block in s.branches:
                    walk_e(cond)
                    walk(block)
                walk(s.orelse)
            elif isinstance(s, For):
                walk_e(s.start)
                walk_e(s.stop)
                walk(s.body)

    walk(prog.body)
    return used
