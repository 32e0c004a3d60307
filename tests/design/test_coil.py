"""Coil design: turns, resistance, wire-gauge trade-off (Fig. 2.9), current limits."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nanopos.actuator import coil
from nanopos.errors import NanoposError


def test_awg_diameters():
    assert coil.awg_diameter(36) == pytest.approx(0.127e-3)
    assert coil.awg_diameter(25) == pytest.approx(0.455e-3, abs=0.001e-3)  # §2.3.1 item 4
    assert coil.awg_diameter(24) / coil.awg_diameter(30) == pytest.approx(92 ** (6 / 39))


def test_turns_and_resistance_hand_calc():
    d, t, l, f = 0.455e-3, 15e-3, 26e-3, 0.63
    n = coil.coil_turns(d, t, l, f)
    assert n == pytest.approx(f * t * l / (math.pi * d ** 2 / 4))
    assert n == pytest.approx(1511.1, abs=0.5)
    R = coil.coil_resistance(n, d, 14.2e-3, t)
    hand = 1.72e-8 * 2 * n * 2 * math.pi * (14.2e-3 + 7.5e-3) / (math.pi * d ** 2 / 4)
    assert R == pytest.approx(hand)
    assert 40 < R < 48  # thesis measured 44.3 ohm


@settings(max_examples=50, deadline=None)
@given(R=st.floats(1.0, 1e3), d=st.floats(0.1e-3, 1e-3))
def test_turns_from_resistance_inverts(R, d):
    n = coil.turns_from_resistance(R, d, 14.2e-3, 15e-3)
    assert coil.coil_resistance(n, d, 14.2e-3, 15e-3) == pytest.approx(R, rel=1e-12)


def test_max_current_voltage_or_power_limited():
    assert coil.max_continuous_current(44.3, 20.0, 25.0) == pytest.approx(25 / 44.3)  # 0.564 A (voltage)
    assert coil.max_continuous_current(20.0, 20.0, 25.0) == pytest.approx(1.0)        # power-limited
    assert coil.max_continuous_current(44.3, 20.0, None) == pytest.approx(math.sqrt(20 / 44.3))
    with pytest.raises(NanoposError):
        coil.max_continuous_current(0.0)


def test_wire_tradeoff_scaling_laws():
    d = coil.awg_diameter(np.arange(20, 31))
    tab = coil.wire_tradeoff(d, 14.2e-3, 15e-3, 26e-3, 0.63, power=20.0)
    np.testing.assert_allclose(tab["current"] * tab["voltage"], 20.0, rtol=1e-12)
    # R ~ 1/d^4 for a fixed window and fill
    np.testing.assert_allclose(tab["resistance"] * d ** 4, tab["resistance"][0] * d[0] ** 4, rtol=1e-12)


def test_refuses_wire_or_fill_that_does_not_fit():
    with pytest.raises(NanoposError, match="fill"):
        coil.coil_turns(0.4e-3, 15e-3, 26e-3, 0.95)
    with pytest.raises(NanoposError, match="does not fit"):
        coil.coil_turns(20e-3, 15e-3, 26e-3, 0.6)
    with pytest.raises(NanoposError):
        coil.wire_area(-1e-3)


def test_time_constant():
    tau, fc = coil.electrical_time_constant(0.133, 44.3)
    assert tau == pytest.approx(3.0e-3, abs=0.01e-3)   # §2.4.1: 3 ms
    assert fc == pytest.approx(53.0, abs=0.2)          # "or 53 Hz"


def test_wheeler_textbook_case():
    # Wheeler's multilayer formula, hand-evaluated: a = 1 in, b = 1 in, c = 0.5 in, N = 100 -> 0.8*1*1e4/20 uH
    assert coil.wheeler_multilayer_inductance(100, 0.0254, 0.0254, 0.0127) == pytest.approx(400e-6)
