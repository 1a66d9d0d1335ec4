"""The equations of :mod:`tensionctl.equations`: right against independent derivations, the same
on every type they run on (floats, numpy, numba, generated code), and written nowhere else."""

from __future__ import annotations

import ast
import inspect
import io
import math
import re
import tokenize
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from tensionctl import equations as eq

PACKAGE = Path(eq.__file__).resolve().parent
RNG = np.random.default_rng(7)


# ------------------------------------------------------------------ independent derivations
def test_roll_inertia_is_the_integral_of_the_wound_annulus():
    """J(R) - J_c = ∫ r² dm over the wound annulus, dm = ρ b 2π r dr."""
    rho, b, r_c, R, J_c = 910.0, 1.3, 0.085, 0.61, 2.7
    wound, _ = quad(lambda r: r**2 * rho * b * 2.0 * math.pi * r, r_c, R, epsabs=0, epsrel=1e-13)
    assert eq.roll_inertia(J_c, 2.0 * math.pi * rho * b, R, r_c) == pytest.approx(J_c + wound, rel=1e-13)


@pytest.mark.parametrize("fn, slope, args, at", [
    (eq.neo_hookean_tension, eq.neo_hookean_stiffness, (3.1e5,), 0),
    (eq.roll_inertia, lambda J_c, k, R, rc: eq.roll_inertia_slope(k, R), (1.7, 5.3e3, None, 0.08), 2),
])
def test_slopes_are_the_complex_step_derivatives(fn, slope, args, at):
    """Each slope against the complex-step derivative of its equation (exact to rounding)."""
    for x in (1.0, 1.003, 1.4, 2.0) if at == 0 else (0.09, 0.3, 0.75):
        full = list(args)
        full.insert(at, x) if at == 0 else full.__setitem__(at, x)
        z = list(full)
        z[at] = complex(x, 1e-30)
        assert slope(*full) == pytest.approx(fn(*z).imag / 1e-30, rel=1e-12)


@pytest.mark.parametrize("jdot", [0.0, 1.0])
def test_winding_factor_slope_is_its_complex_step_derivative(jdot):
    J_c, k_rho, r_c = 1.7, 5.3e3, 0.08
    for R in (0.09, 0.3, 0.75):
        z = complex(R, 1e-30)
        w = eq.winding_factor(eq.roll_inertia(J_c, k_rho, z, r_c), z, k_rho, jdot)
        J, dJ = eq.roll_inertia(J_c, k_rho, R, r_c), eq.roll_inertia_slope(k_rho, R)
        assert eq.winding_factor_slope(J, dJ, R, k_rho, jdot) == pytest.approx(w.imag / 1e-30, rel=1e-12)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
@pytest.mark.parametrize("jdot", [0.0, 1.0])
def test_roll_speed_rate_follows_from_the_angular_equation(sign, jdot):
    """``v̇`` of a roll from ``v = ωR``: ``v̇ = ω̇ R + ω Ṙ``, with ``J ω̇ = Στ`` (momentum) or
    ``d(Jω)/dt = Στ`` (paper: ``J ω̇ = Στ - J̇ ω``), ``Ṙ = s c_h v/R``, ``Στ = τ + t_net R - b_f ω``."""
    c_h, k_rho, J_c, r_c = 1e-5 / (2 * math.pi), 2 * math.pi * 950.0 * 1.2, 0.9, 0.076
    for _ in range(20):
        R, v = RNG.uniform(0.08, 0.7), RNG.uniform(0.5, 12.0)
        t_down, t_up, tau, b_f = RNG.uniform(0, 900, 2).tolist() + [RNG.uniform(-300, 300), RNG.uniform(0, 0.2)]
        if sign < 0:
            t_up = 0.0  # the unwind: no span arrives
        else:
            t_down = 0.0  # the rewind: none leaves
        J = eq.roll_inertia(J_c, k_rho, R, r_c)
        omega, R_dot = v / R, sign * c_h * v / R
        torque_sum = tau + (t_down - t_up) * R - b_f * omega
        omega_dot = (torque_sum - jdot * eq.roll_inertia_slope(k_rho, R) * R_dot * omega) / J
        expected = omega_dot * R + omega * R_dot
        load = eq.roller_load(v, t_down, t_up, R, eq.winding_factor(J, R, k_rho, jdot), b_f, sign, c_h)
        # b_f here is per rad/s: the roller equation's -b_f v carries it as b_f ω R = b_f v
        assert eq.speed_rate(load, tau, R, J) == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert eq.radius_rate(sign, c_h, v, R) == pytest.approx(R_dot, rel=1e-15)


def test_feedforward_input_inverts_the_speed_rate():
    for _ in range(20):
        load, J, R, gain = RNG.uniform(-50, 50), RNG.uniform(0.1, 9), RNG.uniform(0.03, 0.7), RNG.uniform(0.5, 40)
        ratio, accel = RNG.uniform(0.99, 1.01), RNG.uniform(-2, 2)
        u = eq.feedforward_input(load, J, ratio, accel, R, gain)
        assert eq.speed_rate(load, gain * u, R, J) == pytest.approx(ratio * accel, rel=1e-10, abs=1e-12)


def test_mass_balance_relative_rate_is_the_conserved_dry_length():
    """``d/dt(L/λ) = v_up/λ_in - v_down/λ`` with ``λ̇ = λ g``: ``-(L/λ²) λ g = -(L/λ) g``."""
    for _ in range(20):
        lam, lam_in = RNG.uniform(1.0, 1.6, 2)
        v_up, v_down, L = RNG.uniform(1, 10), RNG.uniform(1, 10), RNG.uniform(0.2, 5)
        g = eq.mass_balance_relative_rate(lam, lam_in, v_up, v_down, L)
        assert -L / lam * g == pytest.approx(v_up / lam_in - v_down / lam, rel=1e-12, abs=1e-14)
        assert eq.kinematic_relative_rate(v_up, v_down, L) == pytest.approx((v_down - v_up) / L, rel=1e-15)


@pytest.mark.parametrize("reciprocal, original, given", [
    ("speed_rate_reciprocal", "speed_rate", (3,)),
    ("kinematic_relative_rate_reciprocal", "kinematic_relative_rate", (2,)),
    ("mass_balance_relative_rate_reciprocal", "mass_balance_relative_rate", (1, 4)),
])
def test_the_reciprocal_forms_are_their_equations(reciprocal, original, given):
    """The kernels' forms with a divisor's reciprocal given (``given``: its positions) equal
    the equation with the division, to a few roundings, over signs and magnitudes of the
    other arguments (a wrong term would miss by far more than 1e-14)."""
    fr, fo = getattr(eq, reciprocal), getattr(eq, original)
    n = len(inspect.signature(fo).parameters)
    rng = np.random.default_rng(11)  # its own: the module's stream stays the other tests'
    for _ in range(200):
        args = [rng.uniform(-10, 10) * 10 ** rng.uniform(-3, 3) for _ in range(n)]
        for k in given:
            args[k] = rng.uniform(0.9, 1.6) * 10 ** rng.uniform(-3, 3)  # a length, stretch or inertia
        rec = [1.0 / a if k in given else a for k, a in enumerate(args)]
        ref = fo(*args)
        scale = max(abs(ref), *(abs(t) for t in _terms(original, args)))
        assert abs(fr(*rec) - ref) <= 8 * np.finfo(float).eps * scale, (args, fr(*rec), ref)


def _terms(name: str, a: list[float]) -> tuple[float, ...]:
    """The magnitudes the equation ``name`` sums at arguments ``a`` (a cancellation's rounding
    is relative to them, not to the sum)."""
    if name == "speed_rate":
        return a[0] / a[3], a[1] * a[2] / a[3]
    if name == "kinematic_relative_rate":
        return a[0] / a[2], a[1] / a[2]
    return a[3] / a[4], a[2] * a[0] / a[1] / a[4]


def test_the_neo_hookean_tension_is_the_law():
    """Eq. 17 as the kernels evaluate it (``(1/λ)(1/λ)``) against ``1/λ²`` in exact rationals."""
    from fractions import Fraction

    for lam in np.random.default_rng(12).uniform(1.0, 3.0, 50):
        exact = Fraction(7.5) * (Fraction(lam) - 1 / Fraction(lam) ** 2)
        assert abs(eq.neo_hookean_tension(lam, 7.5) - float(exact)) <= 4 * np.finfo(float).eps * 7.5 * lam


# --------------------------------------------------------------------- one source, every type
def _arguments(fn):
    n = len(inspect.signature(fn).parameters)
    return [RNG.uniform(1.05, 1.9) for _ in range(n)]


@pytest.mark.parametrize("name", eq.__all__)
def test_numpy_broadcasts_the_float_results(name):
    """The same arithmetic on arrays as on floats: to the bit, except that numpy's vectorised
    ``x**n`` and Python's ``pow`` may differ in the last bit (a quarter of the draws of
    ``roll_inertia_slope`` did; the test passed only by the draws it got): there to a few
    roundings of the largest term these arguments give (``1.9**5``; ``roll_inertia`` subtracts
    two fourth powers)."""
    fn = getattr(eq, name)
    rows = [_arguments(fn) for _ in range(6)]
    vec = fn(*(np.array(col) for col in zip(*rows)))
    ref = np.array([fn(*row) for row in rows])
    if "**" in inspect.getsource(fn).split('"""')[-1]:  # the body, not the docstring
        np.testing.assert_allclose(vec, ref, rtol=0, atol=16 * np.finfo(float).eps * 1.9**5)
    else:
        np.testing.assert_array_equal(vec, ref)


@pytest.mark.parametrize("name", eq.__all__)
def test_numba_compiles_the_same_arithmetic(name):
    pytest.importorskip("numba", reason="numba is not installed: the compiled engine is off on this machine")
    from tensionctl._jit import njit

    fn = getattr(eq, name)
    compiled = njit(fn)
    for _ in range(5):
        args = _arguments(fn)
        # to rounding: ``x**4`` is libm's pow in Python and products in numba, and J(R) subtracts
        # two fourth powers, so a few ulps of each can show as 1e-15 of the difference
        assert compiled(*args) == pytest.approx(fn(*args), rel=1e-13, abs=0.0)


def test_generated_code_evaluates_the_same_equations():
    """The export's expression types (the drive code's IR and the FMU's C text) build the
    equations' own arithmetic: evaluating the IR gives the float result."""
    from tensionctl.export import ir

    def evaluate(e):
        if isinstance(e, ir.Num):
            return e.value
        if isinstance(e, ir.Neg):
            return -evaluate(e.operand)
        if isinstance(e, ir.Ref):
            return values[e.var.name]
        a, b = evaluate(e.left), evaluate(e.right)
        return {"+": a + b, "-": a - b, "*": a * b, "/": a / b}[e.op]

    for name in eq.__all__:
        fn = getattr(eq, name)
        params = list(inspect.signature(fn).parameters)
        values = dict(zip(params, _arguments(fn)))
        refs = [ir.Var(p, ir.Storage.TEMP).ref for p in params]
        assert evaluate(fn(*refs)) == pytest.approx(fn(*values.values()), rel=1e-15), name


# ----------------------------------------------------------------------- written nowhere else
FORBIDDEN = {
    "a fourth power (the roll inertia J(R))": re.compile(r"\*\*\s*4\b|pow\s*\([^)]*,\s*4"),
    "J over R squared (the winding factor of the roller balance)": re.compile(
        r"\bJ\w*\s*(\[[^\]]*\])?\s*/\s*(\(\s*R\w*\s*(\[[^\]]*\])?\s*\*\s*R|R\w*\s*(\[[^\]]*\])?\s*\*\*\s*2|R2\b)"),
    "t_down - t_up (the roller balance's tension term)": re.compile(r"t_down\s*-\s*t_up"),
    "friction times speed (the roller balance's friction term)":
        re.compile(r"friction\w*\s*(\[[^\]]*\])?\s*\*\s*v\b", re.IGNORECASE),
}
ALLOWED = {
    # the paper's scaled group k = (π/2) ρ b r_c⁴ / J_c (Section 3.1): a parameter, not an inertia
    ("scaling.py", "a fourth power (the roll inertia J(R))"),
}


def _code_and_strings(path: Path):
    """``(line, text)`` of the code of every line and of every string that is not a docstring
    (generated C and Structured Text are strings); comments and docstrings left out."""
    source = path.read_text(encoding="utf-8")
    docstrings = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                docstrings.add(first.lineno)
    lines: dict[int, list[str]] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT or (tok.type == tokenize.STRING and tok.start[0] in docstrings):
            continue
        if tok.type == tokenize.STRING or getattr(tokenize, "FSTRING_MIDDLE", None) == tok.type:
            yield tok.start[0], tok.string
        else:
            lines.setdefault(tok.start[0], []).append(tok.string)
    for n, parts in lines.items():
        yield n, " ".join(parts)


def test_no_module_writes_the_roller_balance_or_the_roll_inertia_itself():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel == "equations.py":
            continue
        for n, text in _code_and_strings(path):
            for what, pattern in FORBIDDEN.items():
                if pattern.search(text) and (rel, what) not in ALLOWED:
                    found.append(f"{rel}:{n}: {what}: {text.strip()[:90]}")
    assert not found, "call tensionctl.equations instead:\n" + "\n".join(found)


def test_the_guard_sees_a_roller_balance_written_out(tmp_path):
    """The guard can fail: the old kernel's lines trip it."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f(R, J, v, friction, t_down, t_up, k_rho, core):\n"
                   "    J += 0.25 * k_rho * (R**4 - core**4)\n"
                   "    return -friction * v + (J / R**2) * v * v + (t_down - t_up) * R * R\n"
                   "C = '''J += 0.25 * k_rho * (pow(R, 4.0) - pow(core, 4.0));'''\n")
    hits = {what for _, text in _code_and_strings(bad) for what, p in FORBIDDEN.items() if p.search(text)}
    assert hits == set(FORBIDDEN)
