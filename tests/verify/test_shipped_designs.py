"""Every shipped design's controllers on the nonlinear plant: tension steps tracked without
steady offset, and no web slack in the shipped scenarios (the file's and the built-in ones)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tensionctl import design_controller, load_design
from tensionctl.verify import builtin_scenario, simulate
from tensionctl.verify.scenarios import scenarios_from

DESIGNS = sorted((Path(__file__).resolve().parents[2] / "designs").glob("*.yaml"))
CASES = [(p, c.name) for p in DESIGNS for c in load_design(p).controllers]
_cache: dict = {}


def _controller(path, name):
    key = (path, name)
    if key not in _cache:
        d = load_design(path)
        _cache[key] = (d, design_controller(d.controller(name), d.line))
    return _cache[key]


@pytest.mark.parametrize("path,name", CASES, ids=[f"{p.stem}-{n}" for p, n in CASES])
def test_setpoint_step_tracked_without_offset(path, name):
    d, ctrl = _controller(path, name)
    # the soft nonwoven's loops are slow (PI tension crossovers near 1 rad/s, LQR integral
    # modes near -0.45 1/s): give them longer to settle
    duration = 14.0 if "nonwoven" in path.stem else 5.0
    res = simulate(d.line, ctrl, builtin_scenario("setpoint-step", d.line, duration=duration))
    assert res.status == "ok", res.events
    for z in d.line.zones:
        if z.setpoint_span is None:
            continue
        s = d.line.spans[z.setpoint_span].name
        err = abs(res[f"t_{s}"][-1] - res[f"r_t_{s}"][-1]) / res[f"r_t_{s}"][-1]
        assert err < 2e-3, (s, err)


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.stem)
def test_no_slack_web_in_the_shipped_scenarios(path):
    d = load_design(path)
    file_scenarios = scenarios_from(d.scenarios, d.line)
    assert file_scenarios, "every shipped design carries at least one scenario"
    for name in [c.name for c in d.controllers]:
        _, ctrl = _controller(path, name)
        for sc in file_scenarios:
            res = simulate(d.line, ctrl, sc)
            assert res.status == "ok" and not [e for e in res.events if e.kind in ("slack", "diverged")], (name, sc.name, res.events)
    names = [c.name for c in d.controllers]
    _, lqr = _controller(path, "lqr" if "lqr" in names else names[0])  # the foil line ships its tuned PI only
    for kind in ("speed-ramp", "torque-disturbance", "run-down", "large-strain"):
        res = simulate(d.line, lqr, builtin_scenario(kind, d.line, duration=4.0))
        assert res.status == "ok", (kind, res.events)
        assert all(res.metrics[z]["elastodynamic_ratio"] < 1e-3 for z in res.metrics)  # the paper's claim holds here
