"""System trade-off of Eqs. (2.8)-(2.9)."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from nanopos.actuator import tradeoff as tr
from nanopos.errors import NanoposError


def test_thesis_design_point_hand_calc():
    # omega_n^2 = omega^2 + beta sqrt(m_a) sqrt(P) / ((m + m_a) Delta_0)
    w2 = (2 * math.pi * 10) ** 2 + 14 * math.sqrt(0.106) * math.sqrt(20) / (0.148 * 5e-3)
    fn = tr.max_natural_frequency(14, 0.106, 0.042, 20, 5e-3, 10)
    assert fn == pytest.approx(math.sqrt(w2) / (2 * math.pi))
    assert fn == pytest.approx(28.24, abs=0.01)  # thesis quotes 27 Hz


def test_eq_2_8_force():
    F = tr.actuation_force(0.148, 25.0, 10.0, 5e-3)
    assert F == pytest.approx(0.148 * ((2 * math.pi * 25) ** 2 - (2 * math.pi * 10) ** 2) * 5e-3)


@settings(max_examples=60, deadline=None)
@given(beta=st.floats(2, 60), ma=st.floats(0.01, 1), m=st.floats(0, 1), P=st.floats(0.5, 20),
       s=st.floats(1e-4, 2e-2), f=st.floats(0, 50))
def test_inverse_questions_are_consistent(beta, ma, m, P, s, f):
    fn = float(tr.max_natural_frequency(beta, ma, m, P, s, f))
    assert float(tr.power_needed(beta, ma, m, fn, s, f)) == pytest.approx(P, rel=1e-6)
    if fn - f > 1e-6 * fn:
        assert float(tr.range_reachable(beta, ma, m, fn, P, f)) == pytest.approx(s, rel=1e-6)


def test_best_actuator_mass_maximises_eq_2_9():
    m = 0.042
    g = lambda ma: math.sqrt(ma) / (m + ma)  # noqa: E731
    best = float(tr.best_actuator_mass(14, m))
    from scipy.optimize import minimize_scalar

    num = minimize_scalar(lambda ma: -g(ma), bounds=(1e-4, 10.0), method="bounded", options={"xatol": 1e-9})
    assert best == pytest.approx(num.x, rel=1e-4)          # d/dm_a [sqrt(m_a)/(m + m_a)] = 0 at m_a = m
    assert g(best) >= max(g(best * 0.9), g(best * 1.1))


def test_refusals():
    with pytest.raises(NanoposError, match=r"above the driver rating of 20 W \(by 5 W\)"):
        tr.max_natural_frequency(14, 0.106, 0.042, 25, 5e-3, 10)
    with pytest.raises(NanoposError):
        tr.max_natural_frequency(-1, 0.106, 0.042, 20, 5e-3, 10)
    with pytest.raises(NanoposError):
        tr.max_natural_frequency(14, 0.106, 0.042, 20, -5e-3, 10)
