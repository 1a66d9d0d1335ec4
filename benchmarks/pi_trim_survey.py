"""The default PI with ``trim: own`` against ``trim: pair`` on generated lines and the shipped designs.

Run:  python benchmarks/pi_trim_survey.py [--only SUBSTRING] [--trim own pair]

Per case and trim: whether ``loop_report`` finds the whole loop stable at every
:func:`~tensionctl.design.interconnect.roll_points` point, the smallest gain and phase margins over
the actuators and those points, the actuator the worst of them belongs to (by ``min(gm/6, pm/30)``),
whether the trims reach other drives (``mixed``) and the design's CPU time (process time: noisy
on a shared machine; compare the two trims' times only side by side).  Lines: the benchmark's
generated film line (:func:`tensionctl.studies.bench.generated_line`) at 3-15 spans and 1 and
5 m/s, the same line in aluminium foil (E 70 GPa, 2700 kg/m3) and in a soft film (E 50 MPa),
the 21- and 41-span film lines at 1 m/s (about 10 s of design for the 41), then every PI of
``designs/*.yaml`` as the file gives it with ``trim`` replaced.
"""

from __future__ import annotations

import argparse
import glob
import os
import time
from dataclasses import replace

import tensionctl as tc
from tensionctl.analysis.loops import loop_report
from tensionctl.design.base import DesignError
from tensionctl.design.interconnect import roll_points
from tensionctl.design.pi import PISettings, Trim
from tensionctl.studies.bench import generated_line

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def at_radii(line, R0: float, Rn: float):
    """``line`` with the unwind at ``R0`` and the rewind at ``Rn`` (m)."""
    return line.replace(rollers=tuple(
        replace(r, radius=R0) if r.name == line.unwind.name else replace(r, radius=Rn) if r.name == line.rewind.name
        else r for r in line.rollers))


def material(n: int, E: float, rho: float | None = None):
    line = generated_line(n)
    web = replace(line.web, youngs_modulus=E) if rho is None else replace(line.web, youngs_modulus=E, density=rho)
    return line.replace(web=web)


def cases():
    """``(name, line factory, settings factory)``, the survey's order."""
    default = lambda: PISettings(name="pi", sample_time=1e-3)  # noqa: E731
    for n in (3, 5, 8, 11, 15):
        for v in (1.0, 5.0):
            yield f"film{n}@{v:g}", (lambda n=n, v=v: generated_line(n, v)), default
    for n in (5, 8, 11, 15):
        yield f"foil{n}", (lambda n=n: material(n, 70e9, 2700.0)), default
    for n in (5, 8):
        yield f"soft{n}", (lambda n=n: material(n, 50e6)), default
    for n in (21, 41):
        yield f"film{n}@1", (lambda n=n: generated_line(n)), default
    for f in sorted(glob.glob(os.path.join(ROOT, "designs", "*.yaml"))):
        d = tc.load_design(f)
        for s in d.controllers:
            if s.method.value == "pi":
                yield f"{os.path.basename(f)[:-5]}:{s.name}", (lambda d=d: d.line), (lambda s=s: s)


def judge(ctrl, line) -> tuple[bool, float, float, str]:
    """Stable at every roll point, smallest gain margin (dB) and phase margin (deg), worst actuator."""
    stable, gm, pm, worst = True, float("inf"), float("inf"), (float("inf"), "")
    for R0, Rn in roll_points(line):
        rep = loop_report(ctrl, at_radii(line, R0, Rn))
        stable = stable and rep.stable
        for a in rep.actuators:
            g, p = a.margins.gain_margin_db, a.margins.phase_margin_deg
            gm, pm = min(gm, g), min(pm, p)
            worst = min(worst, (min(g / 6.0, p / 30.0), a.input))
    return stable, gm, pm, worst[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="cases whose name holds this")
    ap.add_argument("--trim", nargs="+", default=["own", "pair"], choices=[t.value for t in Trim])
    args = ap.parse_args()
    print(f"{'case':34s} {'trim':5s} {'stable':6s} {'min gm':>8s} {'min pm':>8s}  {'worst':14s} mixed  design")
    for name, make, settings in cases():
        if args.only not in name:
            continue
        line = make()
        for trim in args.trim:
            s = settings().model_copy(update={"trim": Trim(trim)})
            t0 = time.process_time()
            try:
                ctrl = tc.design_controller(s, line)
            except DesignError as exc:
                print(f"{name:34s} {trim:5s} design failed: {exc}")
                continue
            dt = time.process_time() - t0
            stable, gm, pm, worst = judge(ctrl, line)
            print(f"{name:34s} {trim:5s} {stable!s:6s} {gm:7.2f}  {pm:7.2f}   {worst:14s} "
                  f"{'yes' if not ctrl.has_compiled_step else 'no':5s} {dt:6.2f} s", flush=True)


if __name__ == "__main__":
    main()
