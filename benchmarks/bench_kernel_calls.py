"""How the closed loop's kernels take their arguments, measured on the real loop (issue 16, goal 1).

Run:  python benchmarks/bench_kernel_calls.py [--repeats 7]

The benchmark's 60 s run of the 5-span line at 1 kHz (``tensionctl bench --only
nonlinear-closed-loop``: its PI, and the LQR of the same line) is captured once, as the
simulator hands it to its compiled loop, and the same loop source is run four ways on copies of
those arguments, interleaved, best of ``--repeats``:

* ``refcounted tuples``: the named tuples as they are, with numba's reference counting (the
  loops before issue 16): every array of every tuple handed to an inlined helper is counted,
  every call;
* ``structref``: each argument group as a numba structref (one counted pointer per group; each
  field read is counted), the work arrays a tuple (the loop unpacks them);
* ``flat arguments``: the groups' fields as separate arguments, generated from the same source
  by rewriting ``P.radius`` as ``P__radius`` (reported as failing if numba cannot compile it:
  Python 3.11 compiles a call of more than 30 positional arguments as ``f(*args)``, which
  numba's inliner refuses);
* ``refcount off``: the loop as shipped, compiled without reference counting
  (:func:`tensionctl._jit.njit` ``refcount=False``).

Printed: CPU time of the calling thread per sample (``time.thread_time``, less disturbed by other
work on the machine than wall time, which is printed too), whether each way's record equals the
shipped loop's to the bit, and the load average.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import os
import pickle
import textwrap
import time
from unittest import mock

import numpy as np

from tensionctl import _kernel_types as kt
from tensionctl import _kernels
from tensionctl.design import LQRSettings, PISettings, design_controller
from tensionctl.design._kernel_arrays import KernelKind
from tensionctl.studies.bench import generated_line
from tensionctl.verify import Scenario, Step, simulate


def capture(method: str) -> tuple:
    """The arguments the simulator hands its loop for the benchmark's run under ``method``."""
    line = generated_line(5)
    settings = (PISettings(name="pi", sample_time=None, feedforward=False, schedule_points=1,
                           torque_limits={line.rollers[i].name: 1e6 for i in line.driven})
                if method == "pi" else LQRSettings(name="lqr", schedule_points=1))
    ctrl = design_controller(settings, line)
    span = line.spans[line.zones[0].setpoint_span].name
    scenario = Scenario("step", 60.0, {span: (Step(0.5, 1.0),)})
    simulate(line, ctrl, Scenario("warm-up", 0.01), sample_time=1e-3)  # compile or load the cache
    got = {}
    loop = KernelKind.loop

    def spy(kind):
        kernel = loop(kind)

        def run(*args):
            if args[4].r.shape[0] > 1:  # the run itself, not the one-sample warm-up
                got["args"] = pickle.dumps(args)
            return kernel(*args)

        run.signatures = kernel.signatures
        return run

    with mock.patch.object(KernelKind, "loop", spy):
        simulate(line, ctrl, scenario, sample_time=1e-3)
    return got["args"]


# ------------------------------------------------------------------------------- structref
def structref_way(loop):
    """``loop``'s source compiled anew, its argument groups passed as numba structrefs."""
    import numba
    from numba.core import types
    from numba.experimental import structref

    kinds = {}

    def kind_of(group):
        cls = type(group)
        if cls not in kinds:
            class Kind(types.StructRef):
                def preprocess_fields(self, fields):
                    return tuple((n, types.unliteral(t)) for n, t in fields)

            structref.register(Kind)
            structref.define_boxing(Kind, type(f"{cls.__name__}Ref", (structref.StructRefProxy,), {}))
            kinds[cls] = Kind
        return kinds[cls]

    def convert(group):
        kind = kind_of(group)([(f, numba.typeof(getattr(group, f))) for f in group._fields])
        fields = group._fields
        src = (f"def make({', '.join(fields)}):\n    s = structref.new(struct_type__)\n"
               + "".join(f"    s.{f} = {f}\n" for f in fields) + "    return s\n")
        space = {"structref": structref, "struct_type__": kind}  # a name no field has
        exec(src, space)  # noqa: S102 - a constructor for these fields, generated here
        return numba.njit(space["make"])(*group)

    # the loop's source in a namespace whose damped loop (called on a damped web) is compiled with
    # the counting too: compiled without it, it could not take structrefs
    space = dict(vars(_kernels))
    damped = "_run_pi_damped" if loop is _kernels.run_pi else "_run_lqr_damped"
    space[damped] = numba.njit(error_model="numpy")(getattr(_kernels, damped).py_func)
    exec(compile(textwrap.dedent(inspect.getsource(loop.py_func)).split("\n", 1)[1], "<structref loop>", "exec"),
         space)  # noqa: S102 - the loop's own source without its decorator
    compiled = numba.njit(error_model="numpy")(space[loop.__name__])

    def prepare(args):  # the work arrays stay a tuple: the loop unpacks them
        x, groups = args[0], [convert(g) for g in args[1:-1]]
        return lambda: compiled(x, *groups, args[-1])

    return prepare


# ------------------------------------------------------------------------- flat arguments
class _Flatten(ast.NodeTransformer):
    """``P.radius`` -> ``P__radius``; a group parameter or argument -> its fields."""

    def __init__(self, groups: dict[str, type]) -> None:
        self.groups = groups

    def _fields(self, name: str) -> list[str]:
        return [f"{name}__{f}" for f in self.groups[name]._fields]

    def visit_FunctionDef(self, node):
        node.decorator_list, node.returns = [], None
        args = []
        for a in node.args.args:
            args += [ast.arg(n) for n in self._fields(a.arg)] if a.arg in self.groups else [ast.arg(a.arg)]
        node.args.args = args
        self.generic_visit(node)
        return node

    def visit_Attribute(self, node):
        if isinstance(node.value, ast.Name) and node.value.id in self.groups:
            return ast.copy_location(ast.Name(f"{node.value.id}__{node.attr}", node.ctx), node)
        self.generic_visit(node)
        return node

    def visit_Call(self, node):
        self.generic_visit(node)
        args = []
        for a in node.args:
            if isinstance(a, ast.Name) and a.id in self.groups:
                args += [ast.Name(n, ast.Load()) for n in self._fields(a.id)]
            else:
                args.append(a)
        node.args = args
        return node


def flat_way(method: str):
    """The loop and its helpers rewritten with flat arguments, compiled as the shipped ones are
    (inlined helpers, the loop with reference counting)."""
    import numba

    groups = {"P": kt.PlantArrays, "run": kt.RunSettings, "meas": kt.Measurements, "tables": kt.Tables,
              "rec": kt.Record, "FF": kt.FeedforwardArrays, "W": kt.Scratch,
              "C": kt.PIParams if method == "pi" else kt.LQRParams,
              "S": kt.PIMemory if method == "pi" else kt.LQRMemory}
    names = ["span_tension", "damped", "_moving_span_rate", "carriage_tensions_into", "carriages_into", "rhs_into",
             "rk4_into", "_ff_tensions", "feedforward_into", "_observe", "_advance",
             "pi_step" if method == "pi" else "lqr_step",
             "_run_pi_damped" if method == "pi" else "_run_lqr_damped", "run_pi" if method == "pi" else "run_lqr"]
    space = dict(vars(_kernels))
    for name in names:
        dispatcher = getattr(_kernels, name)
        tree = _Flatten(groups).visit(ast.parse(textwrap.dedent(inspect.getsource(dispatcher.py_func))))
        exec(compile(ast.fix_missing_locations(tree), f"<flat {name}>", "exec"), space)  # noqa: S102
        space[name] = numba.njit(error_model="numpy", inline=dispatcher.targetoptions.get("inline", "never"))(space[name])
    compiled = space[names[-1]]

    def prepare(args):
        flat = [v for g in args[1:] for v in g]
        return lambda: compiled(args[0], *flat)

    return prepare


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    opts = ap.parse_args()
    import numba

    for method in ("pi", "lqr"):
        blob = capture(method)
        shipped = _kernels.run_pi if method == "pi" else _kernels.run_lqr
        refcounted = numba.njit(error_model="numpy")(shipped.py_func)
        ways = {"refcounted tuples": lambda args, f=refcounted: (lambda: f(*args)),
                "structref": structref_way(shipped),
                "flat arguments": flat_way(method),
                "refcount off (shipped)": lambda args: (lambda: shipped(*args))}
        best = {k: (np.inf, np.inf) for k in ways}
        records, failed = {}, {}
        for rep in range(opts.repeats + 1):  # the first round compiles
            for name, prepare in ways.items():
                if name in failed:
                    continue
                args = pickle.loads(blob)
                try:
                    call = prepare(args)
                    c0, w0 = time.thread_time(), time.perf_counter()
                    out = call()
                    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
                except Exception as exc:  # a way numba cannot compile is reported, not fatal
                    lines = [ln for ln in str(exc).splitlines() if ln.strip()]
                    why = next((ln for ln in lines if "unsupported" in ln.lower()), lines[0] if lines else "")
                    failed[name] = f"{type(exc).__name__}: {why.strip()}"
                    continue
                if rep == 0:
                    records[name] = (out, args[0], args[5])
                else:
                    best[name] = (min(best[name][0], cpu), min(best[name][1], wall))
        ref_out, ref_x, ref_rec = records["refcount off (shipped)"]
        n = ref_rec.U.shape[1]  # one row per signal, one column per sample
        print(f"{method}: {n} samples, {ref_out[1]} right-hand sides")
        for name in ways:
            if name in failed:
                print(f"  {name:24s} does not compile: {failed[name]}")
                continue
            out, x, rec = records[name]
            same = tuple(out) == tuple(ref_out) and np.array_equal(x, ref_x) and all(
                np.array_equal(a, b) for a, b in zip(rec, ref_rec))
            cpu, wall = best[name]
            print(f"  {name:24s} {cpu * 1e3:7.2f} ms CPU ({cpu / n * 1e9:5.0f} ns per sample), "
                  f"{wall * 1e3:7.2f} ms wall; record {'bitwise equal' if same else 'DIFFERS'}")
    print("load average", " ".join(f"{v:.2f}" for v in os.getloadavg()))


if __name__ == "__main__":
    main()
