"""Where the condensed MPC step's time goes, step by step, on the benchmark's three sequences.

Run:  python benchmarks/bench_mpc_phases.py [--steps 400] [--only bound-active]

The sequences and the closed loop are those of ``tensionctl bench --only mpc-step``
(:func:`tensionctl.studies.bench._mpc_sequences`; the first 5 steps left out, as there).  Each
step is timed whole (``MPCController.step``) and in its phases, by wrapping the condensed QP's
methods: the active-set tests of regions (``_test``: the kept one, and a new one's check), the
dual active-set solve (``_solve_dual``, which includes choosing the next region, and its
compiled kernel apart), building a region (``_make_region``), the whole QP solve (``solve``:
DAQP is what the others leave of it) and the step outside the QP (estimate, saturation).  Printed: median and p95 per sequence, then the mean phases of the slowest
5 % of steps and of the steps below the median, and each source's median.  Times are wall
clock: on a loaded machine the slowest steps include time the process was not running.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

from tensionctl.design.mpc import controller as mpc
from tensionctl.design.mpc import design_mpc
from tensionctl.design.settings import MPCSettings
from tensionctl.studies.bench import _mpc_sequences

PHASES = ("_test", "_solve_dual", "_make_region", "solve")


def _wrap(phase: dict[str, float]) -> None:
    for name in PHASES:
        orig = getattr(mpc.CondensedQP, name)

        def timed(self, *args, _orig=orig, _name=name, **kw):
            t0 = time.perf_counter()
            out = _orig(self, *args, **kw)
            phase[_name] += time.perf_counter() - t0
            return out

        setattr(mpc.CondensedQP, name, timed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--only", default=None, help="one sequence: inactive, bound-active or nonwoven")
    args = ap.parse_args()
    phase: dict[str, float] = collections.defaultdict(float)
    _wrap(phase)
    for name, settings, line, refs in _mpc_sequences():
        if args.only and name != args.only:
            continue
        ctrl = design_mpc(MPCSettings.model_validate({**settings.model_dump(), "solver": "daqp"}), line)
        qp = ctrl.qp
        kernel, spent = qp._dual, [0.0]
        if kernel is not None:
            def dual(*a, _k=kernel):
                t0 = time.perf_counter()
                out = _k(*a)
                spent[0] += time.perf_counter() - t0
                return out

            qp._dual = dual
        y_op, r0 = ctrl.measurements_at_operating_point(), ctrl.references_at_operating_point()
        x, rows = np.zeros(ctrl.n), []
        for k in range(args.steps):
            r = refs(k, r0)
            phase.clear()
            spent[0] = 0.0
            t0 = time.perf_counter()
            u = ctrl.step(np.concatenate([y_op[:-2] + x, y_op[-2:]]), r)
            t = time.perf_counter() - t0
            parts = {"region tests": phase["_test"], "dual solve": phase["_solve_dual"], "of it the kernel": spent[0],
                     "building regions": phase["_make_region"], "qp solve": phase["solve"],
                     "outside the qp": t - phase["solve"]}
            rows.append((t, parts, qp.last_source, qp.iterations))
            x = ctrl.Ad @ x + ctrl.Bd @ (u - ctrl.u0)
        rows = rows[5:]
        T = np.array([r[0] for r in rows])
        p95 = np.percentile(T, 95)
        print(f"{name}: median {np.median(T) * 1e6:.1f} us, p95 {p95 * 1e6:.1f} us; sources "
              f"{dict(collections.Counter(r[2] for r in rows))}")
        for label, sel in (("slowest 5 %", [r for r in rows if r[0] >= p95]),
                           ("below the median", [r for r in rows if r[0] < np.median(T)])):
            mean = {key: np.mean([r[1][key] for r in sel]) * 1e6 for key in sel[0][1]}
            print(f"  {label} ({len(sel)} steps, {np.mean([r[0] for r in sel]) * 1e6:.1f} us): "
                  + ", ".join(f"{key} {v:.1f}" for key, v in mean.items())
                  + f"; sources {dict(collections.Counter(r[2] for r in sel))}")
        for source in ("region", "dual", "daqp"):
            sel = [r for r in rows if r[2] == source]
            if sel:
                its = np.array([r[3] for r in sel])
                print(f"  {source}: {len(sel)} steps, median {np.median([r[0] for r in sel]) * 1e6:.1f} us, "
                      f"iterations median {np.median(its):.0f}, max {its.max()}")


if __name__ == "__main__":
    main()
