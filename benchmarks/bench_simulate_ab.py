"""The simulator end to end, this tree against an earlier revision, interleaved in one process.

Run:  python benchmarks/bench_simulate_ab.py [--rev 5c47b4a] [--method pi|lqr] [--rounds 21]

The run of ``tensionctl bench --only nonlinear-closed-loop`` (the 5-span line, a 1 N step, 60 s at
1 kHz, the PI or the LQR without feed-forward) through :func:`tensionctl.verify.simulate`, kernel
and post-processing, by this tree's package (B) and by the package at ``--rev`` (A: ``git
archive`` into a temporary folder, imported under another name, ``tcbase``; its numba cache is
its own, so its first run compiles, a few minutes), alternating A and B each round.  Printed:
thread CPU time (``time.thread_time``) best and median of each, their ratio, the largest
difference of any recorded signal relative to its largest value, and the load average.

Why interleaved in one process: on the machines here the same run's time varies up to 2x from
process to process and over minutes (a virtual machine's memory and its neighbours), so that
best-of-repeats in separate processes can rank two trees either way.
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _package_at(rev: str, folder: Path) -> str:
    """The ``tensionctl`` package at ``rev`` unpacked into ``folder`` as ``tcbase``; its name.
    (The package imports itself relatively, so it runs under another name.)"""
    archive = folder / "rev.tar"
    with archive.open("wb") as f:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev, "tensionctl"], check=True, stdout=f)
    with tarfile.open(archive) as tar:
        tar.extractall(folder, filter="data")
    (folder / "tensionctl").rename(folder / "tcbase")
    sys.path.insert(0, str(folder))
    return "tcbase"


def _job(package: str, method: str):
    """The benchmark's run under ``package``, warmed up (compiled or loaded from the cache)."""
    design = importlib.import_module(package + ".design")
    bench = importlib.import_module(package + ".studies.bench")
    verify = importlib.import_module(package + ".verify")
    line = bench.generated_line(5)
    if method == "pi":
        settings = design.PISettings(name="pi", sample_time=None, feedforward=False, schedule_points=1,
                                     torque_limits={line.rollers[i].name: 1e6 for i in line.driven})
    else:
        settings = design.LQRSettings(name="lqr", schedule_points=1, feedforward=False)
    ctrl = design.design_controller(settings, line)
    span = line.spans[line.zones[0].setpoint_span].name
    scenario = verify.Scenario("step", 60.0, {span: (verify.Step(0.5, 1.0),)})
    verify.simulate(line, ctrl, verify.Scenario("warm-up", 0.01), sample_time=1e-3)
    return lambda: verify.simulate(line, ctrl, scenario, sample_time=1e-3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="5c47b4a", help="revision for A")
    ap.add_argument("--method", choices=("pi", "lqr"), default="pi")
    ap.add_argument("--rounds", type=int, default=21)
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = {f"A ({opts.rev})": _job(_package_at(opts.rev, Path(tmp)), opts.method),
                "B (this tree)": _job("tensionctl", opts.method)}
        times: dict[str, list[float]] = {k: [] for k in jobs}
        last = {}
        load0 = os.getloadavg()[0]
        for _ in range(opts.rounds):
            for name, run in jobs.items():
                t0 = time.thread_time()
                last[name] = run()
                times[name].append(time.thread_time() - t0)
    a, b = (last[k] for k in jobs)
    diff = max(float(np.max(np.abs(b[s] - a[s])) / (np.max(np.abs(a[s])) + 1e-300)) for s in a.signals)
    for name, t in times.items():
        print(f"{opts.method} {name}: best {min(t) * 1e3:.2f} ms, median {np.median(t) * 1e3:.2f} ms thread CPU")
    ta, tb = times.values()
    print(f"A/B best {min(ta) / min(tb):.3f}, median {np.median(ta) / np.median(tb):.3f}; largest difference of "
          f"a signal {diff:.1e} of its largest value; load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
