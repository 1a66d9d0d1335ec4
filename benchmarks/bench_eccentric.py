"""What an eccentric roll costs a compiled run (issue 15's eccentric-roll scenario).

Run:  python benchmarks/bench_eccentric.py [--repeats 7]

The benchmark's 5-span line (``tensionctl bench``'s generated line) under its PI at 1 kHz, a
60 s run with a tension step, round and with the unwind 0.1 mm out of round, interleaved, best
of ``--repeats``: CPU time of the calling thread for the whole ``simulate`` call (set-up, the
compiled loop, post-processing; the first call of each compiles or loads the loop and is not
timed).  The eccentric run has its own compiled loop (``run_pi_eccentric``), whose right-hand
side adds a sine and the roll's own rows per evaluation; the round loop is the one every other
run uses.  Printed with the load average.
"""

from __future__ import annotations

import argparse
import os
import time

from tensionctl.design import PISettings, design_controller
from tensionctl.eccentric import EccentricRoll
from tensionctl.studies.bench import generated_line
from tensionctl.verify import Scenario, Step, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    opts = ap.parse_args()
    line = generated_line(5)
    ctrl = design_controller(PISettings(name="pi", sample_time=0.001, schedule_points=1), line)
    span = line.spans[line.zones[0].setpoint_span].name
    step = {span: (Step(0.5, 1.0),)}
    runs = {"round": Scenario("round", 60.0, step),
            "eccentric": Scenario("eccentric", 60.0, step, eccentric=EccentricRoll(line.unwind.name, 1e-4))}
    for sc in runs.values():  # compile, or load numba's cache
        simulate(line, ctrl, Scenario(sc.name, 0.01, eccentric=sc.eccentric))
    best = {k: float("inf") for k in runs}
    for rep in range(opts.repeats):
        for name in (list(runs) if rep % 2 else list(runs)[::-1]):
            c0 = time.thread_time()
            res = simulate(line, ctrl, runs[name])
            best[name] = min(best[name], time.thread_time() - c0)
            assert res.meta["engine"] == "compiled" and res.status == "ok"
    n = int(round(60.0 / 1e-3)) + 1
    for name, cpu in best.items():
        print(f"{name:10s} {cpu * 1e3:7.1f} ms CPU per run, {cpu / n * 1e9:5.0f} ns per sample")
    print(f"eccentric / round: {best['eccentric'] / best['round']:.2f}")
    print("load average", " ".join(f"{v:.2f}" for v in os.getloadavg()))


if __name__ == "__main__":
    main()
