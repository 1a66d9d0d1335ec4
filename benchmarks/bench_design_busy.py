"""Design at scale with the machine's other core idle and busy, both pinned.

Run:  python benchmarks/bench_design_busy.py [--repeats 5] [--spans 199]

The job of ``tensionctl bench --only design-at-scale`` (linearise, decentralised LQR, every
margin through ``loop_report``) pinned to core 0, timed with core 1 idle and with a busy loop
pinned to it (``taskset -c 1``), interleaved; wall and CPU time (``time.process_time``), best and
median, and the load average.  On a machine shared with other work the wall times measure that
work too (pinning pushes it onto core 0), and the CPU time is the job's own cost.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from tensionctl.analysis.loops import loop_report
from tensionctl.design.gains import design_controller
from tensionctl.design.settings import LQRSettings
from tensionctl.linear import linearize
from tensionctl.studies.bench import generated_line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--spans", type=int, default=199, help="spans of the generated line (199: the benchmark's 101 zones)")
    args = ap.parse_args()
    line = generated_line(args.spans)

    def job():
        linearize(line)
        return loop_report(design_controller(LQRSettings(name="lqr", schedule_points=1), line))

    os.sched_setaffinity(0, {0})
    job()  # imports and first-call costs, not counted
    times: dict[str, list[tuple[float, float]]] = {"idle": [], "busy": []}
    loads = []
    for _ in range(args.repeats):
        for state in times:
            busy = None
            if state == "busy":
                busy = subprocess.Popen(["taskset", "-c", "1", sys.executable, "-c", "while 1: pass"])
                time.sleep(0.3)
            loads.append(os.getloadavg()[0])
            t0, c0 = time.perf_counter(), time.process_time()
            job()
            times[state].append((time.perf_counter() - t0, time.process_time() - c0))
            if busy is not None:
                busy.kill()
                busy.wait()
    for state, rows in times.items():
        a = np.array(rows)
        print(f"{state}: wall best {a[:, 0].min():.3f} s, median {np.median(a[:, 0]):.3f} s; "
              f"CPU best {a[:, 1].min():.3f} s, median {np.median(a[:, 1]):.3f} s")
    idle, busy = np.array(times["idle"]), np.array(times["busy"])
    print(f"busy / idle, wall: best {busy[:, 0].min() / idle[:, 0].min():.2f}, "
          f"median {np.median(busy[:, 0]) / np.median(idle[:, 0]):.2f}; load average {min(loads):.2f}-{max(loads):.2f}")


if __name__ == "__main__":
    main()
