"""IEC 61131-3 Structured Text back-end: one ``FUNCTION_BLOCK`` per controller.

The block's ``VAR_INPUT`` holds the arrays ``meas``, ``refs`` (the C code's ``ref``; ``REF``
is an operator in IEC 61131-3, 3rd edition) and ``radii`` and a ``reset`` flag; its
``VAR_OUTPUT`` the inputs ``u`` and the ``saturated`` flags; its ``VAR`` the memory (with the
initial values that ``reset`` restores) and the work arrays (``reset`` leaves them: the step
writes them before it reads them), ``VAR_TEMP`` the values of one step and ``VAR CONSTANT`` the
gains.  Scalars the step reports (an MPC's QP status and iterations) are outputs too.  Arrays are indexed from 0, as in the C code.  The arithmetic is
``LREAL`` (64-bit, the same as the C code's ``double``) or ``REAL`` (32-bit; the gains are
then rounded to single precision).
"""

from __future__ import annotations

from .ir import (FUNCTIONS, Assign, Bin, Bool, Call, Cmp, Comment, Exit, Expr, For, If, Int, Logic, Neg, Not, Num,
                 Ref, StepProgram, Storage, Type, Var, precedence)
from .text import header_lines, real_literal

__all__ = ["st_source", "REAL_TYPES", "ST_NAMES"]

REAL_TYPES = ("LREAL", "REAL")

ST_NAMES = {"ref": "refs"}
"""Names of the intermediate form's arrays that the function block spells differently."""


def _literal(x: float) -> str:
    return real_literal(x, exponent="E")


class _Printer:
    def __init__(self, real: str) -> None:
        self.real = real

    def type(self, t: Type) -> str:
        return {Type.REAL: self.real, Type.INT: "DINT", Type.BOOL: "BOOL"}[t]

    def expr(self, e: Expr, parent: int = 0, right: bool = False) -> str:
        p = precedence(e)
        text = self._bare(e)
        if p < parent or (right and p == parent) or (isinstance(e, Neg) and parent > 0) \
                or (isinstance(e, Num) and p == 30 and parent > 0):
            return f"({text})"
        return text

    def _bare(self, e: Expr) -> str:
        if isinstance(e, Num):
            return _literal(e.value)
        if isinstance(e, Int):
            return str(e.value)
        if isinstance(e, Bool):
            return "TRUE" if e.value else "FALSE"
        if isinstance(e, Ref):
            base = ST_NAMES.get(e.var.name, e.var.name)
            return base if e.index is None else f"{base}[{self.expr(e.index)}]"
        if isinstance(e, Bin):
            p = precedence(e)
            return f"{self.expr(e.left, p)} {e.op} {self.expr(e.right, p, right=True)}"
        if isinstance(e, Neg):
            return f"-{self.expr(e.operand, 30)}"
        if isinstance(e, Call):
            return f"{FUNCTIONS[e.fn][1]}({', '.join(self.expr(a) for a in e.args)})"
        if isinstance(e, Cmp):
            op = {"==": "=", "!=": "<>"}.get(e.op, e.op)
            return f"{self.expr(e.left, 6)} {op} {self.expr(e.right, 6)}"
        if isinstance(e, Logic):
            return f"{self._operand(e.left)} {e.op.upper()} {self._operand(e.right)}"
        if isinstance(e, Not):
            return f"NOT ({self.expr(e.operand)})"
        raise TypeError(f"unknown expression {e!r}")

    def _operand(self, e: Expr) -> str:
        text = self.expr(e)
        return text if isinstance(e, (Ref, Bool)) else f"({text})"

    def stmts(self, body, indent: int) -> list[str]:
        pad = "    " * indent
        out: list[str] = []
        for s in body:
            if isinstance(s, Comment):
                out.append(f"{pad}(* {s.text} *)")
            elif isinstance(s, Assign):
                out.append(f"{pad}{self.expr(s.target)} := {self.expr(s.value)};")
            elif isinstance(s, If):
                for k, (cond, block) in enumerate(s.branches):
                    kw = "IF" if k == 0 else "ELSIF"
                    out.append(f"{pad}{kw} {self.expr(cond)} THEN")
                    out += self.stmts(block, indent + 1)
                if s.orelse:
                    out.append(f"{pad}ELSE")
                    out += self.stmts(s.orelse, indent + 1)
                out.append(f"{pad}END_IF;")
            elif isinstance(s, For):
                last = Int(s.stop.value - 1) if isinstance(s.stop, Int) else s.stop - Int(1)
                out.append(f"{pad}FOR {self.expr(s.var)} := {self.expr(s.start)} TO {self.expr(last)} DO")
                out += self.stmts(s.body, indent + 1)
                out.append(f"{pad}END_FOR;")
            elif isinstance(s, Exit):
                out.append(f"{pad}EXIT;")
            else:
                raise TypeError(f"unknown statement {s!r}")
        return out

    def init(self, v: Var) -> str:
        if v.size is not None:
            return "[" + ", ".join(self.literal(v.type, x) for x in v.value) + "]"
        return self.literal(v.type, v.value)

    @staticmethod
    def literal(t: Type, value) -> str:
        if t is Type.BOOL:
            return "TRUE" if value else "FALSE"
        if t is Type.INT:
            return str(int(value))
        return _literal(float(value))

    def decl_type(self, v: Var) -> str:
        return self.type(v.type) if v.size is None else f"ARRAY[0..{v.size - 1}] OF {self.type(v.type)}"


def _signal_comment(prog: StepProgram, arr: str) -> str:
    sigs = {"meas": prog.meas, "ref": prog.ref, "radii": prog.radii, "u": prog.out}[arr]
    return "; ".join(f"[{k}] {s.name} {s.unit}" for k, s in enumerate(sigs))


def st_source(prog: StepProgram, name: str, version: str, real: str = "LREAL") -> str:
    """The function block of ``prog`` as Structured Text.

    Parameters
    ----------
    prog : StepProgram
    name : str
        The function block's name (an IEC 61131-3 identifier).
    version : str
        tensionctl version, for the header comment.
    real : {"LREAL", "REAL"}
        Floating-point type of every real variable and constant.
    """
    if real not in REAL_TYPES:
        raise ValueError(f"real type must be one of {', '.join(REAL_TYPES)} (got {real!r})")
    P = _Printer(real)
    head = header_lines(prog, version) + [
        f"Arithmetic in {real}. Arrays are indexed from 0. Call once per sample ({prog.sample_time:g} s);",
        "reset = TRUE clears the memory (" + ("disturbance estimate, last state and input, warm start"
                                              if prog.method == "mpc" else "integrators, filters")
        + ") before the step, as at start-up.",
        "",
    ]
    for arr, what in (("meas", "measurements"), ("ref", "references"), ("radii", f"roll radii ({prog.radii_use})"),
                      ("u", "motor inputs, absolute, saturated")):
        sigs = {"meas": prog.meas, "ref": prog.ref, "radii": prog.radii, "u": prog.out}[arr]
        head.append(f"{ST_NAMES.get(arr, arr)}: {what}")
        head += [f"  [{k}] {s.name:<20} {s.unit:<6} {s.meaning}" for k, s in enumerate(sigs)]
    out = ["(*"] + [f"   {x}".rstrip() for x in head] + ["*)", f"FUNCTION_BLOCK {name}", "VAR_INPUT"]
    for v in prog.of(Storage.INPUT):
        out.append(f"    {ST_NAMES.get(v.name, v.name)} : ARRAY[0..{v.size - 1}] OF {real};  "
                   f"(* {_signal_comment(prog, v.name)} *)")
    out.append("    reset : BOOL;  (* TRUE: clear the memory before this step *)")
    out += ["END_VAR", "VAR_OUTPUT"]
    for v in prog.of(Storage.OUTPUT):
        what = {"u": _signal_comment(prog, "u"),
                "saturated": "TRUE where u was clipped at its limit in this step"}.get(v.name, v.comment)
        out.append(f"    {v.name} : {P.decl_type(v)};  (* {what} *)")
    out += ["END_VAR", "VAR"]
    for v in prog.of(Storage.STATE):
        out.append(f"    {v.name} : {P.decl_type(v)} := {P.init(v)};  (* {v.comment} *)")
    for v in prog.of(Storage.WORK):
        out.append(f"    {v.name} : {P.decl_type(v)};  (* {v.comment} *)")
    out += ["END_VAR", "VAR_TEMP"]
    for v in prog.of(Storage.TEMP):
        if v.size is not None:
            raise ValueError(f"temporary {v.name} is an array: declare it Storage.WORK (the block's VAR)")
        out.append(f"    {v.name} : {P.type(v.type)};  (* {v.comment} *)")
    out += ["END_VAR", "VAR CONSTANT"]
    for v in prog.of(Storage.CONST):
        vals = ", ".join(P.literal(v.type, x) for x in v.value)
        out.append(f"    (* {v.comment} *)")
        out.append(f"    {v.name} : {P.decl_type(v)} := [{vals}];")
    out.append("END_VAR")

    def initial(t: Type, x) -> Expr:
        return Bool(bool(x)) if t is Type.BOOL else Int(int(x)) if t is Type.INT else Num(float(x))

    reset = []
    for v in prog.of(Storage.STATE):
        if v.size is None:
            reset.append(Assign(Ref(v), initial(v.type, v.value)))
        else:
            reset += [Assign(v[k], initial(v.type, x)) for k, x in enumerate(v.value)]
    body = [If(((Ref(Var("reset", Storage.INPUT, Type.BOOL)), tuple(reset)),))] + list(prog.body)
    out += P.stmts(body, 0)
    out += ["END_FUNCTION_BLOCK", ""]
    return "\n".join(out)
