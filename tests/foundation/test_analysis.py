"""Loop analysis against textbook loops with known answers and python-control's own results."""

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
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


# --------------------------------------------------------------- issue 12: margins as the reference tools
def test_upper_and_lower_gain_margins_of_a_conditionally_stable_loop():
    # type3 of python-control's margin tests: phase below -180° at low frequency
    L = (s + 0.1) ** 2 / (s**3 * (s + 1))
    m = an.loop_margins(L)
    gm, _, _, wpc, _, _ = control.stability_margins(L)
    assert m.closed_loop_stable
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-6) and m.gain_margin_db < 0
    assert m.lower_gain_margin_db == m.gain_margin_db and m.upper_gain_margin_db == float("inf")
    assert m.lower_phase_crossover_hz == pytest.approx(wpc / (2 * np.pi), rel=1e-6)
    assert np.isnan(m.upper_phase_crossover_hz)
    # extra lag above the crossover: an upper margin (+7.0 dB) appears beside the lower one (-23.2 dB)
    L2 = L / (s / 5 + 1) ** 2
    m2 = an.loop_margins(L2)
    assert m2.closed_loop_stable
    assert m2.upper_gain_margin_db == pytest.approx(20 * np.log10(control.stability_margins(L2)[0]), abs=1e-6)
    assert m2.upper_gain_margin_db == pytest.approx(6.97, abs=0.01)
    assert m2.lower_gain_margin_db == pytest.approx(-23.20, abs=0.01)
    assert m2.gain_margin_db == m2.upper_gain_margin_db
    for k_db, stable in ((7.0, False), (6.9, True), (-23.1, True), (-23.3, False)):
        assert an.is_closed_loop_stable(L2 * 10 ** (k_db / 20)) == stable


def test_gain_margin_at_dc_of_a_type0_loop():
    # L(0) = -1/4 (a real, negative DC gain): the loop goes unstable at 4x gain, at ω = 0
    L = 0.5 * (s - 1) / (s + 2)
    m = an.loop_margins(L)
    assert m.phase_crossovers_hz == (0.0,)
    assert m.gain_margin_db == pytest.approx(20 * np.log10(4), abs=1e-9) and m.phase_crossover_hz == 0.0
    gm, _, _, wpc, _, _ = control.stability_margins(L)
    assert (gm, wpc) == pytest.approx((4.0, 0.0))
    assert m.closed_loop_stable and not an.is_closed_loop_stable(4.01 * L)


def test_gain_margin_at_infinite_frequency_of_a_biproper_loop():
    # L(0) = -1/4, L(∞) = -1/2: 1 + kL(∞) = 0 at k = 2 (MATLAB's allmargin lists the Inf frequency;
    # python-control's polynomial method misses it and reports the DC margin, 12 dB)
    L = -0.5 * (s + 1) / (s + 2)
    m = an.loop_margins(L)
    assert m.phase_crossovers_hz == (0.0, float("inf"))
    assert m.gain_margins_db == pytest.approx((20 * np.log10(4), 20 * np.log10(2)))
    assert m.gain_margin_db == pytest.approx(20 * np.log10(2)) and m.phase_crossover_hz == float("inf")
    assert control.stability_margins(L)[0] == pytest.approx(4.0)
    assert m.closed_loop_stable


def test_discrete_gain_margin_at_nyquist():
    # L(z) = 0.5/z is -0.5 at z = -1: the gain margin 6 dB sits at the Nyquist frequency
    dt = 1e-3
    L = control.tf([0.5], [1, 0], dt)
    m = an.loop_margins(L)
    assert m.phase_crossovers_hz == pytest.approx((0.5 / dt,))
    assert m.gain_margin_db == pytest.approx(20 * np.log10(2), abs=1e-9)
    assert m.closed_loop_stable and not an.is_closed_loop_stable(2.01 * L)


def test_no_crossing_is_inf_not_the_grid_end():
    m = an.loop_margins(1 / (s + 1))
    assert (m.gain_margin_db, m.phase_margin_deg, m.stability_margin) == (float("inf"),) * 3
    assert np.isnan(m.phase_crossover_hz) and np.isnan(m.gain_crossover_hz) and np.isnan(m.stability_margin_hz)
    assert m.lower_gain_margin_db == float("-inf")


def test_grid_adapts_to_poles_and_zeros():
    f_lo, f_hi = an.frequency_span_hz((s + 2 * np.pi * 3) / ((s + 2 * np.pi * 0.2) * (s + 2 * np.pi * 400)))
    assert f_lo == pytest.approx(0.02, rel=1e-6) and f_hi == pytest.approx(4000.0, rel=1e-6)
    # crossover at 1 mHz, far below the old 0.01 Hz floor; integrator pole at 0 does not count
    m = an.loop_margins(2 * np.pi * 1e-3 / s * 1 / (s / (2 * np.pi * 1e-2) + 1))
    assert m.gain_crossover_hz == pytest.approx(1e-3, rel=2e-2)
    assert an.gain_at_db(2 * np.pi * 1e-3 / s * 1 / (s / (2 * np.pi * 1e-2) + 1), m.gain_crossover_hz) == \
        pytest.approx(0.0, abs=1e-9)
    # high gain: the 0 dB crossing of the asymptote is included above the last pole
    assert an.loop_margins(1e6 / s).gain_crossover_hz == pytest.approx(1e6 / (2 * np.pi), rel=1e-9)
    # discrete: up to (just below) the Nyquist frequency
    Ld = control.sample_system(control.ss(1 / (s + 1)), 1e-3)
    assert an.default_grid(Ld)[-1] == pytest.approx(500.0, rel=1e-5) and an.default_grid(Ld)[-1] < 500.0


def test_disk_margin_units_on_the_printed_chapter3_loop():
    from nanopos.plant import linear

    L = linear.single_axis_plant() * linear.single_axis_controller()
    dm = an.disk_margin(L)
    f = an.default_grid(L, 20000)
    alpha, dgm_db, dpm = control.disk_margins(L, 2 * np.pi * f)
    assert dm["gain_margin_db"] == pytest.approx(dgm_db, rel=1e-12)  # dB as python-control returns it
    assert dm["alpha"] == pytest.approx(0.2767, abs=1e-3)
    assert dm["gain_margin_db"] == pytest.approx(2.42, abs=0.01)
    assert dm["phase_margin_deg"] == pytest.approx(15.75, abs=0.01)
    # the disk gain range from alpha: (1 - a/2)/(1 + a/2) .. (1 + a/2)/(1 - a/2)
    a = dm["alpha"]
    assert dm["gain_range_db"][1] == pytest.approx(20 * np.log10((1 + a / 2) / (1 - a / 2)), rel=1e-12)


def test_closed_loop_bandwidth_of_the_printed_loops():
    from nanopos.plant import linear

    loops = ((linear.single_axis_plant(), linear.single_axis_controller()), (linear.xy_plant(), linear.xy_controller()))
    for P, C in loops:
        L = P * C
        ref = control.bandwidth(control.feedback(L, 1)) / (2 * np.pi)
        assert an.closed_loop_bandwidth_hz(L) == pytest.approx(ref, rel=1e-6)


def test_sampled_loops_do_not_warn_and_cascade_realisation_is_exact():
    import warnings

    from nanopos.plant import linear

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        L1 = an.sampled_loop(linear.single_axis_plant(), linear.single_axis_controller(), 1e4)
        L2 = an.sampled_loop(linear.xy_plant(), linear.xy_controller(), 1e4, delay_samples=1)
        L3 = an.sampled_loop(linear.xy_plant(form="ss"), linear.xy_controller(form="ss"), 1e4, delay_samples=1)
        assert an.is_closed_loop_stable(L1) and an.is_closed_loop_stable(L2)
    f = np.logspace(0, np.log10(4999.0), 300)
    # the expanded 11th-order Eq. (5.2) TF now samples as accurately as the factored state space
    np.testing.assert_allclose(an.freqresp(L2, f), an.freqresp(L3, f), rtol=1e-7)
    G = linear.xy_plant()
    np.testing.assert_allclose(an.freqresp(an.conditioned_ss(G), f), an.freqresp(G, f), rtol=1e-8)
    with pytest.raises(NanoposError, match="improper"):
        an.conditioned_ss(s + 1)


_stable_pole = st.tuples(st.floats(0.05, 50.0), st.floats(0.05, 0.9), st.booleans())


@settings(max_examples=30, deadline=None)
@given(poles=st.lists(_stable_pole, min_size=1, max_size=3), zero=st.floats(0.01, 30.0),
       K=st.floats(0.05, 50.0), integrators=st.integers(0, 2))
def test_random_loops_match_python_control(poles, zero, K, integrators):
    """Random loops (real or lightly damped complex poles, a zero, 0-2 integrators) vs stability_margins."""
    L = K * (s / zero + 1) / s**integrators
    for wn, zeta, cplx in poles:
        L = L * (1 / (s**2 / wn**2 + 2 * zeta * s / wn + 1) if cplx else 1 / (s / wn + 1))
    gm, pm, sm, wpc, wgc, wsm = control.stability_margins(L, returnall=True)
    # a loop passing within 1 % of -1 is marginal: its phase can hug -180 deg to 1e-3 deg over a
    # decade (a zero cancelling a pole pair on a double integrator), and where exactly it crosses
    # is rounding, not a margin (found by hypothesis: both tools then disagree on a crossing)
    assume(sm.size == 0 or float(np.min(sm)) > 1e-2)
    m = an.loop_margins(L)
    keep = np.isfinite(gm) & (gm > 0)
    np.testing.assert_allclose(10 ** (np.array(m.gain_margins_db) / 20), gm[keep], rtol=1e-5)
    np.testing.assert_allclose(np.array(m.phase_crossovers_hz) * 2 * np.pi, wpc[keep], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(m.phase_margins_deg, pm, atol=1e-5)
    np.testing.assert_allclose(np.array(m.gain_crossovers_hz) * 2 * np.pi, wgc, rtol=1e-6)
    g1, p1, _, w1, w2, _ = control.stability_margins(L)
    assert 10 ** (m.gain_margin_db / 20) == pytest.approx(g1, rel=1e-5)
    assert m.phase_margin_deg == pytest.approx(p1, abs=1e-5) if np.isfinite(p1) else m.phase_margin_deg == p1
    cl = control.feedback(L, 1).poles().real
    if np.min(np.abs(cl)) > 1e-9:       # marginal loops (poles on the imaginary axis) have no answer
        assert m.closed_loop_stable == bool(np.all(cl < 0))
