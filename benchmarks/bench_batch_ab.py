"""The batched closed-loop kernel against its version at another commit, on the Monte Carlo
benchmark's problem (``tensionctl bench --only monte-carlo``: ten-second runs of the 5-span PI
line at 1 kHz on lines drawn around it), interleaved in one process.

Run:  python benchmarks/bench_batch_ab.py --base <commit> [--repeats 15] [--runs 256]

``tensionctl/_kernels_batch.py`` at ``--base`` (``git show``) is loaded as a module of its own
and called in place of the working tree's by :func:`tensionctl.verify.batch.run_batched` (the
same set-up and arguments: the kernel reads its named tuples by field name, so an older kernel
runs on arguments with more fields).  Printed per version, best and median of ``--repeats``:
the kernel's wall time (``timings['kernel']``) and its thread CPU time (``time.thread_time``,
less disturbed by other work on a shared machine), their ratios, whether both give the same
summaries to the bit, and the load average.  Written for issue 17's load-cell gain (the base
before it: 9e52580); usable for any change of the kernel that keeps its arguments' names.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _load(base: str):
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{base}:tensionctl/_kernels_batch.py"],
                         capture_output=True, text=True, check=True).stdout
    src = src.replace("from ._jit import njit", "from tensionctl._jit import njit").replace(
        "from ._kernels import", "from tensionctl._kernels import")
    if "from ." in src:
        sys.exit(f"{base}'s kernel has relative imports this script does not rewrite")
    path = Path(tempfile.mkdtemp()) / "base_kernels_batch.py"
    path.write_text(src, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("base_kernels_batch", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.run_pi_batch


def _same(a, b) -> bool:
    return a.status == b.status and a.metrics.keys() == b.metrics.keys() and all(
        np.array_equal([a.metrics[z][m] for m in a.metrics[z]], [b.metrics[z][m] for m in b.metrics[z]],
                       equal_nan=True) for z in a.metrics)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit whose batched kernel is the baseline")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--runs", type=int, default=256)
    opts = ap.parse_args()
    import tensionctl._kernels_batch as kb
    from tensionctl.studies.bench import _monte_carlo_problem
    from tensionctl.verify.batch import run_batched

    fns = {"base": _load(opts.base), "working tree": kb.run_pi_batch}
    line, ctrl, sc, _, _, lines = _monte_carlo_problem(opts.runs, 10.0)
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    outs = {}

    def once(name):
        fn, spent = fns[name], [0.0]

        def timed(*args):
            c0 = time.thread_time()
            r = fn(*args)
            spent[0] += time.thread_time() - c0
            return r

        timed.signatures = fn.signatures
        kb.run_pi_batch = timed
        t: dict[str, float] = {}
        outs[name] = run_batched(lines, ctrl, sc, 1e-3, timings=t)
        wall[name].append(t["kernel"])
        cpu[name].append(spent[0])

    for name in fns:  # compile, or load numba's cache
        kb.run_pi_batch = fns[name]
        run_batched(lines[:2], ctrl, sc.__class__("warm-up", 0.01))
    load0 = os.getloadavg()
    for r in range(opts.repeats):
        for name in (list(fns) if r % 2 == 0 else list(fns)[::-1]):  # interleaved, order alternating
            once(name)
    kb.run_pi_batch = fns["working tree"]
    load1 = os.getloadavg()
    n = opts.runs
    for name in fns:
        print(f"{name}: kernel wall best {min(wall[name]):.4f} s ({n / min(wall[name]):.0f} runs/s), median "
              f"{np.median(wall[name]):.4f} s; thread CPU best {min(cpu[name]):.4f} s "
              f"({n / min(cpu[name]):.0f} runs per CPU s), median {np.median(cpu[name]):.4f} s")
    a, b = "working tree", "base"
    print(f"working tree / base: CPU best {min(cpu[a]) / min(cpu[b]):.3f}, median "
          f"{np.median(cpu[a]) / np.median(cpu[b]):.3f}; wall best {min(wall[a]) / min(wall[b]):.3f}, median "
          f"{np.median(wall[a]) / np.median(wall[b]):.3f} ({opts.repeats} interleaved repeats of {n} runs)")
    print("the same summaries to the bit:", all(_same(x, y) for x, y in zip(outs[a], outs[b])))
    print(f"load average {load0[0]:.2f} before, {load1[0]:.2f} after, on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
