"""A closed-loop run on a damped web records the tension that acts on the rollers (elastic plus
Kelvin-Voigt), checked against the idler's own torque balance from the recorded speeds."""

from __future__ import annotations

import numpy as np
import pytest

from lines import FILM, build
from tensionctl.design import PISettings, design_controller
from tensionctl.verify.scenarios import builtin_scenario
from tensionctl.verify.simulate import simulate


@pytest.mark.parametrize("transport", ["mass-balance", "kinematic"])
def test_recorded_tension_balances_the_idler(transport):
    c = 30.0  # N s: relaxation time c/(E A) = 0.5 ms on this film
    line = build(dict(FILM, transport=transport, web=dict(FILM["web"], damping=c)))
    ctrl = design_controller(PISettings(name="pi", sample_time=0.001), line)
    res = simulate(line, ctrl, builtin_scenario("setpoint-step", line, duration=0.6))
    assert res.status == "ok"
    idler = line.rollers[line.roller_index("idler1")]
    t, v = res.time, res["v_idler1"]
    dv = np.gradient(v, t)  # central differences inside
    k = slice(5, len(t) - 5)

    def residual(t_up, t_down):  # J v' - (-b v + (t_down - t_up) R²), the idler's torque balance
        return np.abs((idler.inertia * dv - (-idler.friction * v + (t_down - t_up) * idler.radius**2))[k]).max()

    scale = np.abs(idler.inertia * dv[k]).max()
    total = residual(res["t_s1"], res["t_s2"])
    assert total < 0.02 * scale  # the central differences' own error (measured 0.7 %)
    if transport == "kinematic":  # there λ̇/λ = Δv/L exactly: the elastic part alone is known too
        vu, vl = res["v_unwind"], res["v_lead"]
        elastic = residual(res["t_s1"] - c * (v - vu) / line.spans[0].length,
                           res["t_s2"] - c * (vl - v) / line.spans[1].length)
        assert elastic > 5 * total  # the damping carries a share the balance sees (measured 11x)
