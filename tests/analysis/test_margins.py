"""Margins against closed forms: first-order plant under PI, pure delay approximations."""

from __future__ import annotations

import math

import control
import pytest

from tensionctl.analysis import loop_margins


@pytest.mark.parametrize("a,g,kp,ki", [(2.0, 5.0, 3.0, 4.0), (0.1, 40.0, 0.5, 2.0), (10.0, 1.0, 20.0, 100.0)])
def test_first_order_plant_with_pi_matches_closed_form(a, g, kp, ki):
    # L(s) = (kp s + ki) g / (s (s + a)):  |L(jω)| = 1 solves a quadratic in ω²
    L = control.ss(control.tf([kp * g, ki * g], [1.0, a, 0.0]))
    m = loop_margins(L)
    # ω⁴ + (a² - g²kp²) ω² - g²ki² = 0
    b = a**2 - (g * kp) ** 2
    w2 = (-b + math.sqrt(b**2 + 4 * (g * ki) ** 2)) / 2
    wc = math.sqrt(w2)
    phase = math.atan2(kp * wc, ki) - math.pi / 2 - math.atan2(wc, a)  # ∠(kp jω + ki) - 90° - ∠(jω + a)
    pm = 180.0 + math.degrees(phase)
    assert m.crossover == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-7)
    assert m.delay_margin == pytest.approx(math.radians(pm) / wc, rel=1e-8)
    assert math.isinf(m.gain_margin_db)  # phase never reaches -180°
    assert m.stable


def test_third_order_gain_margin_closed_form():
    # L = k / (s + 1)³: phase -180° at ω = √3, |L| = k / 8 there
    k = 4.0
    L = control.ss(control.tf([k], [1, 3, 3, 1]))
    m = loop_margins(L)
    assert m.phase_crossovers[0] == pytest.approx(math.sqrt(3), rel=1e-9)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(8 / k), abs=1e-8)
    assert m.stable
    unstable = loop_margins(control.ss(control.tf([10.0], [1, 3, 3, 1])))
    assert not unstable.stable
    assert unstable.gain_margin_db == pytest.approx(20 * math.log10(10 / 8), abs=1e-8)  # |L| > 1 at -180°


def test_discrete_integrator_loop():
    # L(z) = k T / (z - 1): crossover where |k T / (e^{jωT} - 1)| = 1 -> 2 sin(ωT/2) = k T
    T, k = 0.01, 20.0
    L = control.ss([[1.0]], [[T * k]], [[1.0]], [[0.0]], T)
    m = loop_margins(L)
    wc = 2 / T * math.asin(k * T / 2)
    assert m.crossover == pytest.approx(wc, rel=1e-9)
    # ∠ 1/(e^{jθ} - 1) = -(π + θ)/2  ->  PM = 90° - θ/2
    assert m.phase_margin_deg == pytest.approx(90 - math.degrees(wc * T) / 2, abs=1e-6)
    assert m.stable


def test_sampled_integrator_gain_margin_at_z_minus_one():
    # L(z) = k T / (z - 1): real and negative at z = -1, L(-1) = -k T / 2; the closed-loop pole
    # z = 1 - g k T leaves the unit circle through -1 at the gain g = 2 / (k T)
    T, k = 0.01, 20.0
    m = loop_margins(control.ss([[1.0]], [[T * k]], [[1.0]], [[0.0]], T))
    assert m.gain_margin_db == pytest.approx(20 * math.log10(2 / (k * T)), abs=1e-9)
    assert m.gain_margin_up_db == m.gain_margin_db and math.isinf(m.gain_margin_down_db)
    assert m.gm_frequency == pytest.approx(math.pi / T, rel=1e-12)
    assert m.phase_crossovers[-1] == pytest.approx(math.pi / T, rel=1e-12)
    assert m.delay_margin_samples == pytest.approx(m.delay_margin / T, rel=1e-12)


def test_negative_dc_gain_is_a_phase_crossing():
    # L(s) = -k / (s + 1): L(0) = -k; the closed-loop pole s = k g - 1 crosses at g = 1 / k
    k = 0.25
    m = loop_margins(control.ss([[-1.0]], [[1.0]], [[-k]], [[0.0]]))
    assert m.stable
    assert m.gain_margin_db == pytest.approx(20 * math.log10(1 / k), abs=1e-9)
    assert m.gm_frequency == 0.0


def test_negative_feedthrough_is_a_phase_crossing_at_infinity():
    # L(s) = -0.5 s / (s + 1) = -0.5 + 0.5 / (s + 1): the closed-loop pole s = -1 / (1 - g / 2)
    # goes through infinity at g = 2
    m = loop_margins(control.ss([[-1.0]], [[1.0]], [[0.5]], [[-0.5]]))
    assert m.stable
    assert m.gain_margin_db == pytest.approx(20 * math.log10(2.0), abs=1e-9)
    assert math.isinf(m.gm_frequency)


def test_open_loop_unstable_sampled_loop_has_lower_and_upper_margins_at_the_axis_ends():
    # L(z) = (z - 0.2) / ((z - 1.5)(z - 0.5)); with gain k the characteristic polynomial is
    # z² + (k - 2) z + (0.75 - 0.2 k), and Jury's conditions give stability for
    # 0.25 / 0.8 < k < 3.75 / 1.2: a pole leaves through z = 1 below (L(1) = -3.2) and through
    # z = -1 above (L(-1) = -0.32)
    L = control.ss(control.tf([1.0, -0.2], [1.0, -2.0, 0.75], 0.1))
    m = loop_margins(L)
    assert m.stable
    assert m.gain_margin_down_db == pytest.approx(20 * math.log10(1 / 0.3125), abs=1e-9)
    assert m.gain_margin_up_db == pytest.approx(20 * math.log10(3.125), abs=1e-9)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(3.125), abs=1e-9)
    assert m.gm_frequency == pytest.approx(math.pi / 0.1, rel=1e-12)
