"""Run metrics on synthetic signals with known answers (tensionctl.verify.metrics and zone_metrics):
a first-order step settles into the 2 % band at tau ln 50, a second-order step overshoots by
exp(-zeta pi / sqrt(1 - zeta^2)), a setpoint step is measured on its own window (a later speed
ramp is the ramp's), a response that never reaches its setpoint says so."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tensionctl import signals as sig
from tensionctl import load_line
from tensionctl.verify.metrics import DEFINITIONS, changes, step_metrics
from tensionctl.verify.result import SimulationResult, zone_metrics

DT = 1e-4
LINE = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


def _first_order(t, t0, tau, size=1.0):
    return np.where(t >= t0, size * (1 - np.exp(-(t - t0) / tau)), 0.0)


def test_changes_groups_a_ramp_and_finds_a_step() -> None:
    t = np.arange(0, 3, 0.01)
    r = 10 + np.where(t >= 0.5, 1.0, 0.0) + np.clip((t - 1.5) / 0.5, 0, 1) * 2.0
    cs = changes(r)
    assert len(cs) == 2
    assert cs[0].first == cs[0].last == 50 and cs[0].size == pytest.approx(1.0)
    assert t[cs[1].first] == pytest.approx(1.51) and t[cs[1].last] == pytest.approx(2.0)
    assert cs[1].size == pytest.approx(2.0)


def test_changes_finds_every_jump_a_sample_by_sample_test_finds() -> None:
    """``changes`` against the definition sample by sample (|r[k+1] - r[k]| > 1e-9 max(|r[k]|, 1e-300)),
    runs of jumps grouped, on random signals: zeros, moves below the tolerance, scales 1e-300 to 1e300."""
    rng = np.random.default_rng(4)
    for _ in range(300):
        n = int(rng.integers(2, 120))
        r = np.round(rng.standard_normal(n), int(rng.integers(0, 3))) * 10.0 ** int(rng.integers(-300, 300))
        r[rng.random(n) < 0.3] = 0.0
        if rng.random() < 0.3:
            r = r + rng.standard_normal(n) * 1e-12 * np.abs(r).max()
        jumps = [k for k in range(n - 1) if abs(r[k + 1] - r[k]) > 1e-9 * max(abs(r[k]), 1e-300)]
        expected = []
        for k in jumps:
            if expected and expected[-1][1] == k:  # the run goes on
                expected[-1][1] = k + 1
            else:
                expected.append([k + 1, k + 1])
        got = changes(r)
        assert [(c.first, c.last) for c in got] == [tuple(e) for e in expected]
        assert all(c.before == r[c.first - 1] and c.after == r[c.last] for c in got)


def test_first_order_step_settles_at_tau_ln_50() -> None:
    t = np.arange(0, 4, DT)
    tau = 0.25
    r = np.where(t >= 1.0, 1.0, 0.0)
    (c,) = changes(r + 5.0)
    m = step_metrics(t, 5.0 + _first_order(t, 1.0, tau), c, len(t))
    assert m.settling_time == pytest.approx(tau * math.log(50), abs=2 * DT)
    assert m.overshoot_pct == 0.0 and m.reached and m.peak_pct < 100.0


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot_closed_form(zeta: float) -> None:
    wn, t0 = 20.0, 0.5
    t = np.arange(0, 3, DT)
    wd, phi = wn * math.sqrt(1 - zeta**2), math.acos(zeta)
    tt = np.maximum(t - t0, 0.0)
    y = np.where(t >= t0, 1 - np.exp(-zeta * wn * tt) / math.sqrt(1 - zeta**2) * np.sin(wd * tt + phi), 0.0)
    (c,) = changes(np.where(t >= t0, 2.0, 1.0))
    m = step_metrics(t, 1.0 + y, c, len(t))
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m.overshoot_pct == pytest.approx(expected, abs=1e-3)
    assert m.peak_pct == pytest.approx(100 + expected, abs=1e-3)


def test_not_settled_at_the_window_end_is_inf_and_not_reached_is_flagged() -> None:
    t = np.arange(0, 2, DT)
    (c,) = changes(np.where(t >= 0.5, 1.0, 0.0) + 3.0)
    slow = step_metrics(t, 3.0 + _first_order(t, 0.5, 2.0), c, len(t))  # reaches 53 % by the end
    assert slow.settling_time == math.inf and not slow.reached
    assert slow.peak_pct == pytest.approx(100 * (1 - math.exp(-1.5 / 2.0)), abs=1e-2)
    short = step_metrics(t, 3.0 + _first_order(t, 0.5, 0.25), c, int(0.9 / DT))  # window ends at 0.9 s
    assert short.settling_time == math.inf and short.reached is False


def _result(line, t, y1, r1, y3, r3, rv) -> SimulationResult:
    signals = {sig.tension("s1"): y1, sig.tension_reference("s1"): r1, sig.tension("s3"): y3,
               sig.tension_reference("s3"): r3, sig.tension("s2"): y1, sig.SPEED_REFERENCE: rv}
    signals.update({sig.motor_input(r.name): np.full_like(t, 0.5) for r in line.rollers if r.is_driven})
    return SimulationResult(t, signals, "ok")


def test_zone_metrics_step_on_its_window_ramp_on_the_ramps() -> None:
    line = load_line(LINE)
    t = np.arange(0, 12, 1e-3)
    tau, base, size, bump = 0.2, 14.0, 0.7, 0.3
    r1 = base + np.where(t >= 1.0, size, 0.0)
    # the speed ramps up from 5 s: the tension deviates by a bump of 0.3 N centred at 6 s
    rv = 1.0 + np.clip((t - 5.0) / 2.0, 0, 1) * 0.2
    y1 = base + _first_order(t, 1.0, tau, size) + bump * np.exp(-(((t - 6.0) / 0.3) ** 2))
    y3 = np.full_like(t, base)
    m = zone_metrics(_result(line, t, y1, r1, y3, np.full_like(t, base), rv), line, None)
    s1 = m["unwind"]
    assert s1["settling_time"] == pytest.approx(tau * math.log(50), abs=2e-3)  # not inf: the ramp is not the step's
    assert s1["overshoot_pct"] == pytest.approx(0.0, abs=1e-2) and s1["step_peak_pct"] < 100.01  # the bump's tail only
    assert s1["ramp_deviation_pct"] == pytest.approx(100 * bump / (base + size), rel=1e-4)
    assert s1["peak_deviation_pct"] == pytest.approx(100 * bump / (base + size), rel=1e-4)  # the step is not counted
    assert s1["iae"] == pytest.approx(size * tau + bump * 0.3 * math.sqrt(math.pi), rel=2e-3)
    s3 = m["rewind"]  # no setpoint change: no step metrics, nothing deviates
    assert math.isnan(s3["overshoot_pct"]) and math.isnan(s3["settling_time"]) and s3["ramp_deviation_pct"] == 0.0
    assert set(s1) - {"elastodynamic_ratio"} <= set(DEFINITIONS)


def test_zone_metrics_whole_run_would_not_settle() -> None:
    """The bump at 6 s leaves the 2 % band of the step: on the whole run (the old measure) the step
    would not settle until after it; on its window it settles at tau ln 50."""
    line = load_line(LINE)
    t = np.arange(0, 8, 1e-3)
    r1 = 14.0 + np.where(t >= 1.0, 0.7, 0.0)
    rv = 1.0 + np.where(t >= 5.0, 0.1, 0.0)
    y1 = 14.0 + _first_order(t, 1.0, 0.2, 0.7) + 0.3 * np.exp(-(((t - 6.0) / 0.3) ** 2))
    whole = step_metrics(t, y1, changes(r1)[0], len(t))
    assert whole.settling_time > 5.0
    m = zone_metrics(_result(line, t, y1, r1, np.full_like(t, 14.0), np.full_like(t, 14.0), rv), line, None)
    assert m["unwind"]["settling_time"] == pytest.approx(0.2 * math.log(50), abs=2e-3)


def test_overshoot_words() -> None:
    from tensionctl.verify.metrics import overshoot_words

    assert overshoot_words(0.0, 73.0) == "not reached (peak 73 % of the step)"
    assert overshoot_words(21.5, 58.1) == "21.5; a zone not reached (peak 58.1 % of the step)"
    assert overshoot_words(4.48, 104.48) == "4.48" and overshoot_words(0.0, 99.0) == "0"
    assert overshoot_words(math.nan, math.nan) == "not measured"
