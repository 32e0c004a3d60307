"""Loop analysis against textbook loops with known answers and python-control's own results."""

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad

from nanopos.control import analysis as an
from nanopos.errors import NanoposError

s = control.tf("s")


def test_third_order_type1_gain_margin_textbook():
    # L = K/(s(s+1)(s+2)): phase crossover at w = sqrt(2) rad/s, |L| = K/6 there.
    for K in (1.0, 2.0, 4.0):
        m = an.loop_margins(K / (s * (s + 1) * (s + 2)))
        assert m.phase_crossover_hz == pytest.approx(np.sqrt(2) / (2 * np.pi), rel=1e-6)
        assert m.gain_margin_db == pytest.approx(20 * np.log10(6 / K), abs=1e-6)


def test_integrator_loop_phase_margin_and_sensitivity_bandwidth():
    wc = 2 * np.pi * 50.0
    L = wc / s
    m = an.loop_margins(L)
    assert m.gain_crossover_hz == pytest.approx(50.0, rel=1e-8)
    assert m.phase_margin_deg == pytest.approx(90.0, abs=1e-6)
    assert m.gain_margin_db == float("inf")
    # S = s/(s + wc): |S| = -3.01 dB exactly at wc
    assert an.sensitivity_bandwidth_hz(L, level_db=-10 * np.log10(2)) == pytest.approx(50.0, rel=1e-6)
    dm = an.disk_margin(L)
    assert dm["alpha"] == pytest.approx(2.0, rel=1e-6)
    assert dm["phase_margin_deg"] == pytest.approx(90.0, abs=1e-3)


def test_second_order_phase_margin_closed_form():
    # L = wn^2 / (s (s + 2 zeta wn)): PM = atan(2 zeta / sqrt(sqrt(1 + 4 zeta^4) - 2 zeta^2))
    for zeta in (0.2, 0.5, 0.8):
        wn = 10.0
        m = an.loop_margins(wn**2 / (s * (s + 2 * zeta * wn)))
        pm = np.degrees(np.arctan(2 * zeta / np.sqrt(np.sqrt(1 + 4 * zeta**4) - 2 * zeta**2)))
        assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)


@settings(max_examples=25, deadline=None)
@given(K=st.floats(0.5, 20.0), a=st.floats(0.5, 20.0), b=st.floats(25.0, 200.0), tau=st.floats(1e-4, 5e-3))
def test_margins_match_python_control(K, a, b, tau):
    L = K * a * b / (s * (s + a)) * (1 - tau / 2 * s) / (1 + tau / 2 * s) * 1 / (s / b + 1)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
    m = an.loop_margins(L, np.logspace(-3, 4, 40000))
    if np.isfinite(pm):
        assert m.phase_margin_deg == pytest.approx(pm, abs=1e-4)
        assert m.gain_crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-5)
    if np.isfinite(gm):
        assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-4)


def test_open_loop_bandwidth_first_order():
    # exactly -3 dB: 1 + (f/7)^2 = 10^0.3
    expected = 7.0 * np.sqrt(10**0.3 - 1)
    assert an.open_loop_bandwidth_hz(1 / (s / (2 * np.pi * 7.0) + 1)) == pytest.approx(expected, rel=1e-6)


def test_zoh_phase_loss_and_validation():
    assert an.zoh_phase_loss_deg(2500.0, 10000.0) == pytest.approx(45.0)
    assert an.zoh_phase_loss_deg(100.0, 10000.0, delay_samples=1) == pytest.approx(360 * 100 * 1.5 / 1e4)
    with pytest.raises(NanoposError):
        an.zoh_phase_loss_deg(100.0, -1.0)


def test_zoh_estimate_matches_sampled_loop_at_low_frequency():
    # ZOH-sampled integrator loop: phase lag vs continuous approaches wT/2 for f << fs
    P = 100 / s
    C = control.tf([1], [1])
    Ld = an.sampled_loop(P, C, 10000.0)
    f = 50.0
    lag = an.phase_at_deg(P * C, f) - an.phase_at_deg(Ld, f)
    assert lag == pytest.approx(float(an.zoh_phase_loss_deg(f, 10000.0)), rel=1e-3)


def test_sine_tracking_error_first_order_closed_loop():
    tau = 1e-3
    T = 1 / (tau * s + 1)
    f, A = 2.0, 4e-3
    w = 2 * np.pi * f
    expected = A * abs(1j * w * tau / (1j * w * tau + 1))
    assert an.sine_tracking_error_amplitude(T, f, A) == pytest.approx(expected, rel=1e-9)
    # a perfect pre-filter F = 1/T removes the error
    assert an.sine_tracking_error_amplitude(T, f, A, F=tau * s + 1) == pytest.approx(0.0, abs=1e-15)


def test_waterbed_bound_hand_calculation_and_checks():
    b = an.waterbed_lower_bound(0.1, 10.0, 100.0, 0.2, 1.0)
    assert b == pytest.approx((10 * np.log(10) - 3 * 0.2 * 100 / 2) / 90)
    with pytest.raises(NanoposError):
        an.waterbed_lower_bound(1.5, 10.0, 100.0, 0.2, 1.0)
    with pytest.raises(NanoposError):
        an.waterbed_lower_bound(0.1, 10.0, 100.0, 0.6, 1.0)
    # the bound holds for a real loop: the actual peak is above it
    L = 2 * np.pi * 30 / s * 1 / (s / (2 * np.pi * 300) + 1) ** 2
    chk = an.waterbed_check(L, 3.0, 1000.0, 1.0)
    assert chk.actual_peak_db >= chk.bound_db


def test_disturbance_tfs_and_area_ratio_against_quadrature():
    G = 1 / (s + 1)
    C = control.tf([1], [1])
    Tdi = an.input_disturbance_tf(G, C)  # 1/(s+2)
    Tdo = an.output_disturbance_tf(G, C)  # (s+1)/(s+2)
    assert abs(an.freqresp(Tdi, 0.0)) == pytest.approx(0.5)
    assert abs(an.freqresp(Tdo, 0.0)) == pytest.approx(0.5)
    g = quad(lambda f: 1 / np.hypot(1, 2 * np.pi * f), 1, 100, limit=200)[0]
    t = quad(lambda f: 1 / np.hypot(2, 2 * np.pi * f), 1, 100, limit=200)[0]
    assert an.area_ratio(G, Tdi, 1, 100) == pytest.approx(g / t, rel=1e-4)


def test_closed_loop_stability_and_bad_input():
    assert an.is_closed_loop_stable(1 / (s * (s + 1) * (s + 2)))
    assert not an.is_closed_loop_stable(10 / (s * (s + 1) * (s + 2)))
    with pytest.raises(NanoposError):
        an.loop_margins("not a system")
    with pytest.raises(NanoposError):
        an.loop_margins(control.rss(2, 2, 2))


def test_reconciling_gain_recovers_known_factor():
    L = 2 * np.pi * 100 / s
    k = an.reconciling_gain(lambda k: an.loop_margins(k * L).gain_crossover_hz, 70.0)
    assert k == pytest.approx(0.7, rel=1e-5)
