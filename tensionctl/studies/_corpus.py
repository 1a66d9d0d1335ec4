"""A seeded corpus of generated lines with idlers and stiff webs (the ``tuning-corpus`` benchmark).

Each line: unwind, a master and 0-2 process rollers (driven) in random order between them,
rewind (3-5 driven rollers); 0-2 idlers at random places between the rollers; one tension
setpoint per tension zone on a random span of the zone.  Drawn ranges:

* web: modulus 4-70 GPa (log-uniform: PET film to aluminium foil), thickness 12-50 µm,
  width 0.3-1.5 m, density 1200-1450 kg/m³ below 20 GPa (polymer films) and 2700 above (foil);
* line speed 1-5 m/s; span lengths 0.5-3 m;
* setpoints at a strain ``t / (E A)`` of 0.01-0.1 % (log-uniform), each zone its own;
* rolls on 3- or 6-inch cores, the unwind 2-4× its core, the rewind 1.05-1.5× (its full
  radius the line loader's default, by conserved wound area); inertia of core, shaft and motor
  ``0.08 (b / 0.6 m)`` kg m² × 0.5-2, friction 3-8e-3 N m s/rad;
* driven rollers: radius 0.05-0.1 m, inertia ``0.1 (b / 0.6 m)(R / 0.1 m)³`` kg m² × 0.5-2
  (steel shell and motor, as the shipped foil line), friction 1-4e-3 N m s/rad;
* idlers: radius 0.03-0.06 m, inertia ``2.5e-3 (b / 0.6 m)(R / 0.05 m)³`` kg m² × 0.5-2
  (aluminium tube), friction 1-5e-4 N m s/rad.

Line ``i`` of seed ``s`` is drawn from ``numpy.random.default_rng([s, i, attempt])``: a draw
that the line loader refuses (plausibility ranges, an idler drag larger than its zone's
setpoint, ...) or that has no operating point is drawn again with the next ``attempt``, so a
corpus is reproducible and its first lines do not depend on how many lines are asked for.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import LineError, OperatingPointError
from ..line import Line
from ..linefile import line_from_mapping
from ..operating import operating_point

__all__ = ["corpus_mapping", "corpus_line", "corpus_lines", "MAX_ATTEMPTS"]

MAX_ATTEMPTS = 100
"""Draws tried for one line before giving up (a generator bug, not bad luck)."""


def _logu(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def corpus_mapping(rng: np.random.Generator, name: str) -> dict[str, Any]:
    """One candidate line as a line-file mapping (``{"line": {...}}``), drawn from ``rng``.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of the draws (consumed).
    name : str
        The line's name.

    Returns
    -------
    dict
        A mapping for :func:`tensionctl.line_from_mapping` (not validated).
    """
    E = _logu(rng, 4e9, 7e10)
    h = float(rng.uniform(12e-6, 50e-6))
    b = float(rng.uniform(0.3, 1.5))
    rho = float(rng.uniform(1200, 1450)) if E < 2e10 else 2700.0
    EA = E * b * h
    speed = float(rng.uniform(1.0, 5.0))
    wide = b / 0.6

    n_process = int(rng.integers(0, 3))
    n_idlers = int(rng.integers(0, 3))
    # the rollers between the rolls: master and process rollers in random order, idlers anywhere
    middle = ["master"] + [f"p{k + 1}" for k in range(n_process)]
    middle = [middle[k] for k in rng.permutation(len(middle))]
    for k in range(n_idlers):
        middle.insert(int(rng.integers(0, len(middle) + 1)), f"i{k + 1}")

    def roll(kind: str) -> dict[str, Any]:
        core = float(rng.choice([0.0381, 0.0762]))
        grow = rng.uniform(2.0, 4.0) if kind == "unwind" else rng.uniform(1.05, 1.5)
        return {"name": kind, "kind": kind, "core_radius": core, "radius": float(core * grow),
                "inertia": 0.08 * wide * _logu(rng, 0.5, 2.0), "friction": float(rng.uniform(3e-3, 8e-3))}

    rollers = [roll("unwind")]
    for r in middle:
        if r.startswith("i"):
            R = float(rng.uniform(0.03, 0.06))
            rollers.append({"name": r, "kind": "idle", "radius": R,
                            "inertia": 2.5e-3 * wide * (R / 0.05) ** 3 * _logu(rng, 0.5, 2.0),
                            "friction": float(rng.uniform(1e-4, 5e-4))})
        else:
            R = float(rng.uniform(0.05, 0.1))
            rollers.append({"name": r, "kind": "driven", "radius": R,
                            "inertia": 0.1 * wide * (R / 0.1) ** 3 * _logu(rng, 0.5, 2.0),
                            "friction": float(rng.uniform(1e-3, 4e-3))})
    rollers.append(roll("rewind"))

    spans = [{"name": f"s{j + 1}", "length": float(rng.uniform(0.5, 3.0))} for j in range(len(rollers) - 1)]
    driven = [k for k, r in enumerate(rollers) if r["kind"] != "idle"]
    for a, c in zip(driven[:-1], driven[1:]):  # one tension zone per gap between driven rollers
        j = int(rng.integers(a, c))
        spans[j]["tension"] = EA * _logu(rng, 1e-4, 1e-3)
    web = {"material": "neo-hookean", "youngs_modulus": E, "width": b, "thickness": h, "density": rho}
    return {"line": {"name": name, "web": web, "speed": speed, "transport": "mass-balance",
                     "roll_equation": "momentum", "master": "master", "rollers": rollers, "spans": spans}}


def corpus_line(seed: int, index: int) -> Line:
    """Line ``index`` of the corpus of ``seed`` (module docstring): the first draw that the
    line loader accepts and that has an operating point.

    Parameters
    ----------
    seed, index : int
        Non-negative.

    Returns
    -------
    Line

    Raises
    ------
    RuntimeError
        No valid draw in :data:`MAX_ATTEMPTS` attempts.
    """
    last = ""
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, index, attempt])
        data = corpus_mapping(rng, f"corpus-{seed}-{index}")
        try:
            line = line_from_mapping(data)
            operating_point(line)
        except (LineError, OperatingPointError) as exc:
            last = str(exc)
            continue
        return line
    raise RuntimeError(f"no valid corpus line {index} of seed {seed} in {MAX_ATTEMPTS} draws (last: {last})")


def corpus_lines(n: int, seed: int = 0) -> list[Line]:
    """The first ``n`` lines of the corpus of ``seed``.

    Parameters
    ----------
    n : int
        Number of lines.
    seed : int
        Corpus seed.

    Returns
    -------
    list of Line
    """
    return [corpus_line(seed, i) for i in range(n)]
