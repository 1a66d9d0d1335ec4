"""The banded sweeps of this tree against those of an earlier revision, interleaved in one process.

Run:  python benchmarks/bench_banded_ab.py [--rev 0806496] [--repeats 7] [--spans 201]

``loop_report`` of the decentralised LQR on ``generated_line(spans)`` (201: the 101 zones of
``tensionctl bench --only design-at-scale``) with :class:`~tensionctl.analysis.banded.
BandedSensitivity` from this tree (B) and from ``git show REV:tensionctl/analysis/banded.py``
(A), alternating A and B; thread CPU time (``time.thread_time``: the other agents' work on the
machine does not count) best and median of each, the margins of the two compared, and the load
average before and after.  Also the sweeps alone: ``sensitivity_diagonal`` at 3 and 32
frequencies and ``sensitivity`` at 16.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import tensionctl.analysis.loops as loops
from tensionctl.analysis.banded import BandedSensitivity
from tensionctl.analysis.loop_model import loop_model
from tensionctl.design.gains import design_controller
from tensionctl.design.settings import LQRSettings
from tensionctl.studies.bench import generated_line

ROOT = Path(__file__).resolve().parents[1]


def _old_module(rev: str):
    """``tensionctl/analysis/banded.py`` at ``rev``, imported as ``tensionctl.analysis._banded_ab``."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:tensionctl/analysis/banded.py"],
                          check=True, capture_output=True, text=True).stdout
    spec = importlib.util.spec_from_loader("tensionctl.analysis._banded_ab", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "tensionctl.analysis"
    exec(compile(text, f"{rev}:banded.py", "exec"), mod.__dict__)
    return mod


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.thread_time()
        fn()
        best = min(best, time.thread_time() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="0806496", help="revision of banded.py for A")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--spans", type=int, default=201)
    args = ap.parse_args()
    old = _old_module(args.rev)
    line = generated_line(args.spans)
    ctrl = design_controller(LQRSettings(name="lqr", schedule_points=1), line)
    print("load average before", os.getloadavg())
    kinds = {"A": old.BandedSensitivity, "B": BandedSensitivity}
    times: dict[str, list[float]] = {"A": [], "B": []}
    reports = {}
    for i in range(args.repeats + 1):
        for name, cls in kinds.items():
            loops.BandedSensitivity = cls
            t = time.thread_time()
            reports[name] = loops.loop_report(ctrl)
            if i:  # the first round warms up
                times[name].append(time.thread_time() - t)
    loops.BandedSensitivity = BandedSensitivity
    for name in kinds:
        v = np.array(times[name])
        print(f"loop_report {name}: best {v.min():.3f} s, median {np.median(v):.3f} s (thread CPU, {len(v)} runs)")
    print(f"ratio A/B of the best: {min(times['A']) / min(times['B']):.2f}")
    a, b = reports["A"], reports["B"]
    rel = abs(a.disk_margin - b.disk_margin) / abs(b.disk_margin)
    for x, y in zip(a.actuators, b.actuators):
        pairs = [(getattr(x.margins, f), getattr(y.margins, f))
                 for f in ("gain_margin_db", "phase_margin_deg", "delay_margin", "crossover")]
        for u, v in pairs + [(x.disk_margin, y.disk_margin)]:
            if np.isfinite(u) or np.isfinite(v):
                rel = max(rel, abs(u - v) / abs(v) if v else abs(u))
    print(f"stable {a.stable} {b.stable}; disk margin {a.disk_margin!r} {b.disk_margin!r}; every margin "
          f"(gain, phase, delay, crossover, disk, per actuator) agrees to {rel:.1e} relative")
    lm = loop_model(ctrl, disturbances=False)
    w = np.geomspace(1e-3, np.pi / lm.dt, 32)
    for name, cls in kinds.items():
        ev = cls(lm, check=False)
        d3 = _best(lambda: ev.sensitivity_diagonal(w[:3]), 3 * args.repeats)
        d32 = _best(lambda: ev.sensitivity_diagonal(w), args.repeats)
        f16 = _best(lambda: ev.sensitivity(w[:16]), args.repeats)
        print(f"sweeps {name}: diagonal 3 freq {d3 * 1e3:.2f} ms, 32 freq {d32 * 1e3:.2f} ms; full 16 freq {f16 * 1e3:.2f} ms")
    print("load average after", os.getloadavg())


if __name__ == "__main__":
    sys.exit(main())
