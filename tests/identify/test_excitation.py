"""Excitation signals: chirp frequency law, amplitude scheduling, Schroeder multisines."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nanopos.errors import NanoposError
from nanopos.identify import excitation as exc
from nanopos.plant.linear import single_axis_plant


def test_linear_chirp_cycle_count_matches_integral_of_frequency():
    # a linear sweep f0 -> f1 over T holds (f0 + f1)/2 * T cycles: count sign changes
    fs, T = 10_000.0, 2.0
    _, u = exc.chirp_signal(5.0, 200.0, T, fs, method="linear")
    crossings = np.count_nonzero(np.diff(np.signbit(u)))
    assert crossings / 2 == pytest.approx((5 + 200) / 2 * T, abs=1.0)


def test_log_chirp_instantaneous_frequency_is_geometric():
    t = np.array([0.0, 1.0, 2.0])
    f = exc.chirp_instantaneous_frequency(t, 1.0, 1000.0, 2.0, "logarithmic")
    np.testing.assert_allclose(f, [1.0, np.sqrt(1000.0), 1000.0])


def test_chirp_spectrum_is_confined_to_band():
    fs = 10_000.0
    _, u = exc.chirp_signal(100.0, 300.0, 1.0, fs, method="linear", taper_s=0.05)
    U = np.abs(np.fft.rfft(u)) ** 2
    f = np.fft.rfftfreq(u.size, 1 / fs)
    inside = U[(f > 90) & (f < 310)].sum()
    assert inside / U.sum() > 0.99


def test_chirp_starts_without_a_step():
    _, u = exc.chirp_signal(1.0, 1000.0, 1.0, 10_000.0, amplitude=2.0)
    assert abs(u[0]) < 1e-12  # sine start (phase -90 deg)


def test_amplitude_schedule_bounds_steady_state_response():
    P = single_axis_plant()
    g = lambda f: np.abs(P(2j * np.pi * np.asarray(f)))  # noqa: E731
    sched = exc.amplitude_schedule(g, 10e-6, 4.0, margin=0.5)
    f = np.geomspace(1, 1000, 3000)
    a = sched(f)
    assert np.all(a <= 4.0 + 1e-12)
    assert np.all(a * g(f) <= 0.5 * 10e-6 * 1.02)  # envelope sampled at 192 points/octave
    # low frequencies: |P| ~ 1 mm/V, so the amplitude is ~ 5 um / 1.2 mm/V (envelope incl. the 22 Hz peak)
    assert 2e-3 < a[0] < 6e-3
    # high frequencies are clipped at the actuator range
    assert a[-1] == pytest.approx(4.0)


def test_scale_to_bound_is_linear():
    u = np.sin(np.linspace(0, 2 * np.pi, 101))[:-1]  # zero mean
    y = 3.0 * u
    u2, k = exc.scale_to_bound(u, y, 1.0, fill=0.9)
    assert np.max(np.abs(3.0 * u2)) == pytest.approx(0.9)
    assert k == pytest.approx(0.3)


def test_schroeder_phases_equal_amplitudes_closed_form():
    K = 17
    phi = exc.schroeder_phases(np.ones(K))
    k = np.arange(1, K + 1)
    np.testing.assert_allclose(phi, -np.pi * k * (k - 1) / K, atol=1e-12)


def test_multisine_excites_only_its_lines_with_given_amplitudes():
    n = 1000
    lines = exc.multisine_lines(10.0, 400.0, 1000.0, n, grid="log", n_lines=30)
    amp = np.linspace(1, 2, lines.size)
    u = exc.schroeder_multisine(lines, n, amp)
    U = np.fft.rfft(u) * 2 / n
    np.testing.assert_allclose(np.abs(U[lines]), amp, rtol=1e-10)
    others = np.setdiff1d(np.arange(U.size), lines)
    assert np.max(np.abs(U[others])) < 1e-10


def test_schroeder_crest_factor_beats_random_phases():
    n = 4096
    lines = exc.multisine_lines(1.0, 1000.0, 4096.0, n)
    cf_s = exc.crest_factor(exc.schroeder_multisine(lines, n))
    cf_r = np.median([exc.crest_factor(exc.schroeder_multisine(lines, n, phases="random", seed=s))
                      for s in range(5)])
    assert cf_s < 2.0 < cf_r + 1.0
    assert cf_s < cf_r


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=2, max_value=6), st.floats(min_value=0.1, max_value=5.0))
def test_multisine_rms_and_repetition(periods, rms):
    n = 256
    lines = exc.multisine_lines(5.0, 100.0, 256.0, n, grid="odd")
    assert np.all(lines % 2 == 1)
    u1 = exc.schroeder_multisine(lines, n, rms=rms)
    assert np.sqrt(np.mean(u1**2)) == pytest.approx(rms)
    u = exc.repeat_periods(u1, periods)
    assert u.size == periods * n
    np.testing.assert_array_equal(u[-n:], u1)


@pytest.mark.parametrize("kw", [dict(f_min=0, f_max=10), dict(f_min=10, f_max=5), dict(f_min=1, f_max=6000)])
def test_bad_bands_are_rejected(kw):
    with pytest.raises(NanoposError, match="f_m"):
        exc.chirp_signal(kw["f_min"], kw["f_max"], 1.0, 10_000.0)


def test_bad_arguments_raise_one_line_errors():
    with pytest.raises(NanoposError):
        exc.chirp_signal(1, 100, 1.0, 1000.0, method="cubic")
    with pytest.raises(NanoposError):
        exc.schroeder_multisine(np.array([0, 3]), 16)
    with pytest.raises(NanoposError):
        exc.repeat_periods(np.ones(3), 0)
    with pytest.raises(NanoposError):
        exc.amplitude_schedule(lambda f: f, -1.0, 1.0)
