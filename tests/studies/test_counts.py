"""How often the studies compute the same thing (issue 13): the operating point once per (line,
law, span model), the plants a check closes its controllers around linearised once, and every
controller of a report designed once (handed to check, the form table and the figures).

The counts are ceilings measured on the shipped film line when the sharing went in; before it a
PI design computed 25 operating points (11 distinct) and a check 502 (40 distinct) with 149
linearisations, and a report designed 4 of its 4 controllers twice (the form table designed
each method's first again on its own form, and ``pi`` on the Hookean form, which is ``pi-hookean``)."""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import pytest

import tensionctl as tc
from tensionctl import operating
from tensionctl.design import gains
from tensionctl.design.base import design_form
from tensionctl.linear import build

ROOT = Path(__file__).resolve().parents[2]
FILM = ROOT / "designs" / "opp-film-4roll.yaml"


class Counts:
    """Operating points computed (past the cache), linearisations, and designs by what they design."""

    def __init__(self) -> None:
        self.op = 0
        self.lin = 0
        self.designs: Counter = Counter()


def _swap(monkeypatch, orig, wrapper) -> int:
    """Replace ``orig`` by ``wrapper`` under every name a tensionctl module holds it by."""
    n = 0
    for name, mod in list(sys.modules.items()):
        if name == "tensionctl" or name.startswith("tensionctl."):
            for attr, value in list(vars(mod).items()):
                if value is orig:
                    monkeypatch.setattr(mod, attr, wrapper)
                    n += 1
    return n


@pytest.fixture
def counts(monkeypatch) -> Counts:
    import tensionctl.studies  # noqa: F401  (every study module loaded, so that every name is swapped)

    c = Counts()
    compute, linearize, design = operating._compute, build.linearize, gains.design_controller

    def counted_compute(*a, **kw):
        c.op += 1
        return compute(*a, **kw)

    def counted_linearize(*a, **kw):
        c.lin += 1
        return linearize(*a, **kw)

    def counted_design(settings, line):
        # what is designed: the model form, the settings but for name and form, the line
        what = settings.model_dump(exclude={"name", "material", "model"}, mode="json")
        c.designs[(design_form(settings, line), json.dumps(what, sort_keys=True), line)] += 1
        return design(settings, line)

    monkeypatch.setattr(operating, "_compute", counted_compute)  # the cache calls it by its module name
    assert _swap(monkeypatch, linearize, counted_linearize) >= 3
    assert _swap(monkeypatch, design, counted_design) >= 3
    operating._cached.cache_clear()  # a computation earlier in this process would hide one here
    yield c
    operating._cached.cache_clear()  # nothing computed under the wrapper outlives the test


def test_the_operating_point_is_cached_and_immutable():
    line = tc.load_line(FILM)
    operating._cached.cache_clear()
    a = tc.operating_point(line)
    assert tc.operating_point(tc.load_line(FILM)) is a  # equal lines, one computation
    assert tc.operating_point(line, "hookean") is not a
    assert tc.operating_point(line, transport="kinematic") is not a
    other = line.replace(speed=line.speed * 1.1)
    assert tc.operating_point(other).speed[line.master] == pytest.approx(1.1 * a.speed[line.master])
    with pytest.raises(TypeError):
        a.tension[line.spans[0].name] = 0.0  # read-only mappings: no caller changes another's point
    with pytest.raises(AttributeError):
        a.flow = 0.0  # frozen


def test_one_pi_design(counts):
    design = tc.load_design(FILM)
    settings = design.controller("pi")
    tc.design_controller(settings, design.line)
    # 11 schedule radii: one linear model and one operating point at each (25 points before),
    # and the end of the roll the coupling guard judges that the schedules do not hold (unwind
    # full with the rewind at its core, and the reverse: one new point on this line)
    assert 0 < counts.op <= 12
    assert 0 < counts.lin <= 13


def test_one_check(counts):
    report = tc.check_file(FILM)
    assert report.passed
    assert len(counts.designs) == 4 and max(counts.designs.values()) == 1  # each controller designed once
    assert 0 < counts.op <= 40  # 502 before the cache
    # 149 before the plants were shared between the controllers; 89 before the PI's coupling guard
    # judged the two ends of the roll (its two PIs' design models there); 93 before the MPC's
    # margin guard judged them too (the whole line's plant at both ends: its MPC's, and one
    # re-linearised law)
    assert 0 < counts.lin <= 96


def test_one_report_designs_each_controller_once(counts, tmp_path):
    tc.make_report(FILM, tmp_path, quick=True)
    twice = {k: n for k, n in counts.designs.items() if n > 1}
    assert not twice, f"designed more than once: {[(k[0].label, n) for k, n in twice.items()]}"
    # the file's 4; the form table's 3 methods x 4 forms less the 4 that are the file's own (pi on
    # the Hookean form is pi-hookean); the sweep's 3 strains x 3 distinct settings x 2 laws: 34 before
    assert sum(counts.designs.values()) <= 4 + 8 + 18
    assert 0 < counts.op <= 134  # 1350 before; 127 before the PI's coupling guard judged the ends of the roll
    # 463 before; 309 before the PI's coupling guard judged the ends of the roll (two models for
    # each of the report's PI designs: the file's, the form table's and the strain sweep's); 340
    # before the MPC's margin guard judged them too (its MPC designs' plants at both ends)
    assert 0 < counts.lin <= 390
