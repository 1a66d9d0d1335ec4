"""The intermediate form of one controller step, from which every back-end writes its code.

A :class:`StepProgram` is code over scalar variables and one-dimensional arrays: assignments
and ``if``/``elif``/``else`` over arithmetic (``+ - * /``, negation, ``exp``, ``sqrt``, ``abs``),
comparisons and logic, and counted loops (:class:`For`, left early with :class:`Exit`) whose
bounds the loop's body cannot change.  The PI, LQR and state-space builders
(:mod:`tensionctl.export.build`) unroll every loop of the controller's step over its zones,
blocks and signals when the program is made (straight-line code); the MPC's
(:mod:`tensionctl.export.mpc`) runs its QP solver in loops indexing arrays with integer
variables.  The back-ends (:mod:`tensionctl.export.c`, :mod:`tensionctl.export.st`) only
print the tree: the C and the Structured Text of one controller cannot drift apart.

An expression tree keeps the order of evaluation of the numpy step it mirrors (``a * b * c``
is ``(a * b) * c``); the back-ends print it with only the parentheses that order needs.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Union

__all__ = ["Type", "Storage", "Var", "Expr", "Num", "Int", "Bool", "Ref", "Bin", "Neg", "Call", "Cmp", "Logic",
           "Not", "Stmt", "Assign", "If", "For", "Exit", "Comment", "Signal", "StepProgram", "num", "lt", "le", "gt",
           "ge", "eq", "ne", "and_", "or_", "not_", "exp", "sqrt", "abs_", "precedence", "FUNCTIONS", "assigned"]


class Type(enum.Enum):
    """Type of a variable: floating point, integer (array indices) or boolean."""

    REAL = "real"
    INT = "int"
    BOOL = "bool"


class Storage(enum.Enum):
    """Where a variable lives.

    ``INPUT`` and ``OUTPUT`` are the step's signal arrays (``meas``, ``ref``, ``radii`` in;
    ``u`` and the ``saturated`` flags out), ``STATE`` the controller's memory between steps
    (the C state struct, the function block's ``VAR``), ``TEMP`` values of one step, ``CONST``
    gains, tables and limits, ``WORK`` arrays of one step too large for the stack (the C state
    struct, the function block's ``VAR``), which the step writes before it reads them and which
    neither ``init`` nor ``reset`` touches.  An ``OUTPUT`` other than the arrays ``u`` and
    ``saturated`` is a scalar the step reports (the C state struct, the block's ``VAR_OUTPUT``).
    """

    INPUT = "input"
    OUTPUT = "output"
    STATE = "state"
    TEMP = "temp"
    CONST = "const"
    WORK = "work"


@dataclass(frozen=True, eq=False)
class Var:
    """A variable of the step.

    Attributes
    ----------
    name : str
        Identifier, valid in C and in IEC 61131-3 (letters, digits, single underscores).
    storage : Storage
    type : Type
    size : int or None
        Length of a one-dimensional array, None for a scalar.
    value : tuple or float or int or bool or None
        The value of a constant, or the initial value of a state variable (a tuple for arrays).
    comment : str
        What it is, in words (printed next to its declaration).
    """

    name: str
    storage: Storage
    type: Type = Type.REAL
    size: int | None = None
    value: tuple | float | int | bool | None = None
    comment: str = ""

    def __getitem__(self, index: "Expr | int") -> "Ref":
        return Ref(self, index if isinstance(index, Expr) else Int(int(index)))

    @property
    def ref(self) -> "Ref":
        """The scalar variable as an expression."""
        return Ref(self)


class Expr:
    """An expression node; ``+ - * /``, unary ``-`` and ``**`` with a small integer exponent build
    :class:`Bin` and :class:`Neg` nodes (through :func:`binary`, which folds literals), so that
    the scalar equations of :mod:`tensionctl.equations` evaluate on expressions as on numbers."""

    def __add__(self, other: "Expr | float") -> Expr:
        return binary("+", self, num(other))

    def __radd__(self, other: "Expr | float") -> Expr:
        return binary("+", num(other), self)

    def __sub__(self, other: "Expr | float") -> Expr:
        return binary("-", self, num(other))

    def __rsub__(self, other: "Expr | float") -> Expr:
        return binary("-", num(other), self)

    def __mul__(self, other: "Expr | float") -> Expr:
        return binary("*", self, num(other))

    def __rmul__(self, other: "Expr | float") -> Expr:
        return binary("*", num(other), self)

    def __truediv__(self, other: "Expr | float") -> Expr:
        return binary("/", self, num(other))

    def __rtruediv__(self, other: "Expr | float") -> Expr:
        return binary("/", num(other), self)

    def __neg__(self) -> Expr:
        if isinstance(self, Num):
            return Num(-self.value)
        return Neg(self)

    def __pow__(self, n: int) -> Expr:
        """``x**n`` for ``n`` = 2, 3, 4 as products (``x⁴ = (x x)(x x)``); a literal's power folded."""
        if isinstance(self, Num):
            return Num(self.value**n)
        if n == 2:
            return self * self
        if n == 3:
            return (self * self) * self
        if n == 4:
            return (self * self) * (self * self)
        raise ValueError(f"only the powers 2, 3 and 4 are written out (got {n!r})")


@dataclass(frozen=True, eq=False)
class Num(Expr):
    """A floating-point literal (finite)."""

    value: float

    def __post_init__(self) -> None:
        if not math.isfinite(self.value):
            raise ValueError(f"a literal must be finite (got {self.value!r})")


@dataclass(frozen=True, eq=False)
class Int(Expr):
    """An integer literal (array indices)."""

    value: int


@dataclass(frozen=True, eq=False)
class Bool(Expr):
    """``TRUE`` or ``FALSE``."""

    value: bool


@dataclass(frozen=True, eq=False)
class Ref(Expr):
    """A variable, or an element of an array variable (``index`` an integer expression)."""

    var: Var
    index: Expr | None = None


@dataclass(frozen=True, eq=False)
class Bin(Expr):
    """``left op right`` with ``op`` one of ``+ - * /``."""

    op: str
    left: Expr
    right: Expr


@dataclass(frozen=True, eq=False)
class Neg(Expr):
    """``-operand``."""

    operand: Expr


FUNCTIONS = {"exp": ("exp", "EXP"), "sqrt": ("sqrt", "SQRT"), "abs": ("fabs", "ABS")}
"""The mathematical functions of :class:`Call`: name -> (``<math.h>``'s, IEC 61131-3's)."""


@dataclass(frozen=True, eq=False)
class Call(Expr):
    """A call of a mathematical function of one real argument (:data:`FUNCTIONS`)."""

    fn: str
    args: tuple[Expr, ...]

    def __post_init__(self) -> None:
        if self.fn not in FUNCTIONS:
            raise ValueError(f"unknown function {self.fn!r} (known: {', '.join(FUNCTIONS)})")


@dataclass(frozen=True, eq=False)
class Cmp(Expr):
    """``left op right`` with ``op`` one of ``< <= > >= == !=`` (boolean; IEC's ``=`` and ``<>``)."""

    op: str
    left: Expr
    right: Expr


@dataclass(frozen=True, eq=False)
class Logic(Expr):
    """``left and right`` or ``left or right``."""

    op: str
    left: Expr
    right: Expr


@dataclass(frozen=True, eq=False)
class Not(Expr):
    """``not operand``."""

    operand: Expr


def num(x: "Expr | float | int") -> Expr:
    """``x`` as an expression (a Python number becomes a :class:`Num` literal)."""
    if isinstance(x, Expr):
        return x
    if isinstance(x, bool):
        return Bool(x)
    return Num(float(x))


_FOLD = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b, "/": lambda a, b: a / b}


def binary(op: str, left: Expr, right: Expr) -> Expr:
    """``left op right``, folded where that is exact: two literals become their value (the same
    IEEE double operation the generated code would do), ``x*1``, ``1*x``, ``x/1``, ``x+0``,
    ``0+x`` and ``x-0`` become ``x``, ``0-x`` becomes ``-x``, and a literal zero factor drops
    its product (``0*x`` is 0 for every finite ``x``: a term the equations carry for other
    rollers, such as the winding term of a roller that is not a roll)."""
    a = left.value if isinstance(left, Num) else None
    b = right.value if isinstance(right, Num) else None
    if a is not None and b is not None and not (op == "/" and b == 0.0):
        value = _FOLD[op](a, b)
        if math.isfinite(value):
            return Num(value)
    if op == "*":
        if a == 0.0 or b == 0.0:
            return Num(0.0)
        if a == 1.0:
            return right
        if b == 1.0:
            return left
    elif op == "/" and b == 1.0:
        return left
    elif op == "+":
        if a == 0.0:
            return right
        if b == 0.0:
            return left
    elif op == "-":
        if b == 0.0:
            return left
        if a == 0.0:
            return -right
    return Bin(op, left, right)


def lt(a: Expr | float, b: Expr | float) -> Cmp:
    return Cmp("<", num(a), num(b))


def le(a: Expr | float, b: Expr | float) -> Cmp:
    return Cmp("<=", num(a), num(b))


def gt(a: Expr | float, b: Expr | float) -> Cmp:
    return Cmp(">", num(a), num(b))


def ge(a: Expr | float, b: Expr | float) -> Cmp:
    return Cmp(">=", num(a), num(b))


def eq(a: Expr | float, b: Expr | float) -> Cmp:
    return Cmp("==", num(a), num(b))


def ne(a: Expr | float, b: Expr | float) -> Cmp:
    return Cmp("!=", num(a), num(b))


def and_(*terms: Expr) -> Expr:
    """``terms[0] and terms[1] and ...`` (left to right)."""
    out = terms[0]
    for t in terms[1:]:
        out = Logic("and", out, t)
    return out


def or_(*terms: Expr) -> Expr:
    """``terms[0] or terms[1] or ...`` (left to right)."""
    out = terms[0]
    for t in terms[1:]:
        out = Logic("or", out, t)
    return out


def not_(a: Expr) -> Not:
    return Not(a)


def exp(a: Expr) -> Call:
    return Call("exp", (a,))


def sqrt(a: Expr) -> Call:
    return Call("sqrt", (a,))


def abs_(a: Expr) -> Call:
    return Call("abs", (a,))


def precedence(e: Expr) -> int:
    """Binding strength of an expression's top node (higher binds tighter)."""
    if isinstance(e, Bin):
        return 20 if e.op in "*/" else 10
    if isinstance(e, (Neg,)) or (isinstance(e, Num) and (e.value < 0 or math.copysign(1.0, e.value) < 0)):
        return 30
    if isinstance(e, Cmp):
        return 5
    if isinstance(e, Not):
        return 3
    if isinstance(e, Logic):
        return 2 if e.op == "and" else 1
    return 40


Stmt = Union["Assign", "If", "For", "Exit", "Comment"]


@dataclass(frozen=True, eq=False)
class Assign:
    """``target := value``."""

    target: Ref
    value: Expr


@dataclass(frozen=True, eq=False)
class If:
    """``if c0: b0 elif c1: b1 ... else: orelse``."""

    branches: tuple[tuple[Expr, tuple], ...]
    orelse: tuple = ()


def _refs(e: Expr, out: set) -> set:
    """The variables an expression reads (added to ``out``)."""
    if isinstance(e, Ref):
        out.add(e.var)
        if e.index is not None:
            _refs(e.index, out)
    for attr in ("left", "right", "operand"):
        if hasattr(e, attr):
            _refs(getattr(e, attr), out)
    if isinstance(e, Call):
        for a in e.args:
            _refs(a, out)
    return out


def assigned(body) -> set:
    """The variables the statements ``body`` assign (arrays by their variable), nested blocks included."""
    out: set = set()
    for s in body:
        if isinstance(s, Assign):
            out.add(s.target.var)
        elif isinstance(s, If):
            for _, block in s.branches:
                out |= assigned(block)
            out |= assigned(s.orelse)
        elif isinstance(s, For):
            out.add(s.var.var)
            out |= assigned(s.body)
    return out


@dataclass(frozen=True, eq=False)
class For:
    """``for var in range(start, stop): body`` (``var`` an integer scalar; no iteration when
    ``stop <= start``).

    The bounds are evaluated once, before the first iteration (IEC 61131-3's ``FOR``), so the
    body must not assign the loop variable or any variable the bounds read (C's ``for`` would
    read them again): refused with :class:`ValueError`.
    """

    var: Ref
    start: Expr
    stop: Expr
    body: tuple

    def __post_init__(self) -> None:
        if self.var.index is not None or self.var.var.type is not Type.INT:
            raise ValueError(f"loop variable {self.var.var.name} must be an integer scalar")
        bound_vars = _refs(self.start, set()) | _refs(self.stop, set()) | {self.var.var}
        changed = assigned(self.body) & bound_vars
        if changed:
            raise ValueError(f"loop over {self.var.var.name}: the body assigns {', '.join(sorted(v.name for v in changed))},"
                             " which the loop's bounds or counter read")


@dataclass(frozen=True, eq=False)
class Exit:
    """Leave the innermost :class:`For` (C's ``break``, IEC's ``EXIT``)."""


@dataclass(frozen=True, eq=False)
class Comment:
    """A comment line in the generated code."""

    text: str


@dataclass(frozen=True)
class Signal:
    """One element of a signal array: name as tensionctl calls it, unit and meaning."""

    name: str
    unit: str
    meaning: str


@dataclass(frozen=True)
class StepProgram:
    """One controller step in the intermediate form.

    Attributes
    ----------
    controller, method, line : str
        The controller's name, method (``pi``, ``lqr``) and line name.
    sample_time : float
        s; the step is called once per sample.
    description : tuple of str
        Lines describing the law, for the generated files' header comments.
    meas, ref, radii, out : tuple of Signal
        Elements of the arrays ``meas``, ``ref``, ``radii`` (in) and ``u`` (out), in order.
    radii_use : str
        What the radii are used for ("gain schedule and feed-forward", ..., or "unused").
    variables : tuple of Var
        Every variable (signal arrays, state, temporaries, constants), in declaration order.
    body : tuple of Stmt
        The step.
    """

    controller: str
    method: str
    line: str
    sample_time: float
    description: tuple[str, ...]
    meas: tuple[Signal, ...]
    ref: tuple[Signal, ...]
    radii: tuple[Signal, ...]
    out: tuple[Signal, ...]
    radii_use: str
    variables: tuple[Var, ...]
    body: tuple = field(default_factory=tuple)

    def of(self, storage: Storage) -> list[Var]:
        """The variables of one storage class, in declaration order."""
        return [v for v in self.variables if v.storage is storage]

    def input(self, name: str) -> Var:
        """The input or output array called ``name`` (``meas``, ``ref``, ``radii``, ``u``, ``saturated``)."""
        for v in self.variables:
            if v.name == name and v.storage in (Storage.INPUT, Storage.OUTPUT):
                return v
        raise KeyError(name)
