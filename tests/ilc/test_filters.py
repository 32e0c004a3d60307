"""Learning and robustness filters against hand calculations and scipy."""

import numpy as np
import pytest
import scipy.signal as sps

from nanopos.control.ilc import filters as F
from nanopos.control.ilc.analysis import response
from nanopos.errors import NanoposError

FS = 10_000.0
f = np.linspace(0.5, 4999.0, 997)
w = 2 * np.pi * f / FS


def test_phase_lead_is_gain_times_linear_phase():
    L = F.phase_lead(0.5, 6, FS)
    np.testing.assert_allclose(L.frequency_response(f), 0.5 * np.exp(6j * w), rtol=1e-12)
    x = np.random.default_rng(1).normal(size=100)
    np.testing.assert_allclose(L.apply(x, "periodic"), 0.5 * np.roll(x, -6), atol=1e-12)


def test_butterworth_q_is_zero_phase_squared_magnitude():
    Q = F.butterworth_q(7, 400.0, FS)
    b, a = sps.butter(7, 400.0, fs=FS)
    _, h = sps.freqz(b, a, worN=f, fs=FS)
    q = Q.frequency_response(f)
    np.testing.assert_allclose(q.imag, 0.0, atol=1e-12)
    np.testing.assert_allclose(q.real, np.abs(h) ** 2, rtol=1e-9, atol=1e-14)
    assert abs(Q.frequency_response(np.array([400.0]))[0] - 0.5) < 1e-9   # -6 dB at the cutoff (forward-backward)
    # periodic application of a 20 Hz sine scales it by |H(20 Hz)|^2 without phase shift
    n = 5000
    x = np.sin(2 * np.pi * 20 * np.arange(n) / FS)
    np.testing.assert_allclose(Q.apply(x), Q.frequency_response(np.array([20.0]))[0].real * x, atol=1e-10)
    # finite-trial application equals scipy's sosfiltfilt
    y = np.random.default_rng(0).normal(size=3000)
    np.testing.assert_allclose(Q.apply(y, "pad"), sps.sosfiltfilt(sps.butter(7, 400.0, fs=FS, output="sos"), y),
                               rtol=1e-9, atol=1e-12)


def test_appendix_a_printed_coefficients_are_unstable_and_match_butter_7_400():
    printed = F.appendix_a_q_printed(FS)
    assert not printed.is_stable
    assert F.max_pole_radius(printed) > 1.3
    order, fc, err = F.matching_butterworth(F.APPENDIX_A_Q_NUM, F.APPENDIX_A_Q_DEN, FS)
    assert (order, fc) == (7, 400.0)
    assert err < 0.01                                     # agrees to the printed two decimals
    assert F.butterworth_q(7, 400.0, FS).is_stable


def test_zpetc_gives_zero_phase_error_on_nmp_plant(nmp_T):
    L = F.zpetc(nmp_T, 1.0)
    lt = L.frequency_response(f) * response(nmp_T, f)
    np.testing.assert_allclose(lt.imag, 0.0, atol=1e-9)                   # zero phase error
    expected = np.abs(np.exp(1j * w) - 1.5) ** 2 / (1 - 1.5) ** 2          # |Bu(e^jw)|^2 / Bu(1)^2
    np.testing.assert_allclose(lt.real, expected, rtol=1e-9)
    assert L.is_stable                                                     # NMP zero not inverted
    assert L.lead == 2                                                     # relative degree 1 + 1 NMP zero
    # time domain: T(L r) of a periodic multi-sine has no phase shift at any harmonic
    n = 1000
    t = np.arange(n) / FS
    r = sum(np.sin(2 * np.pi * k * 10 * t + k) for k in (1, 3, 7, 20))
    y_hat = np.fft.rfft(L.apply(r))
    y_hat = y_hat * response(nmp_T, np.fft.rfftfreq(n, 1 / FS))
    r_hat = np.fft.rfft(r)
    for k in (1, 3, 7, 20):
        assert abs(np.angle(y_hat[k] / r_hat[k])) < 1e-9


def test_zmetc_unit_magnitude_and_nmp_ignore(nmp_T):
    Lm = F.zmetc(nmp_T, 1.0)
    lt = Lm.frequency_response(f) * response(nmp_T, f)
    np.testing.assert_allclose(np.abs(lt), 1.0, rtol=1e-9)
    assert Lm.is_stable
    Li = F.nmp_ignore(nmp_T, 1.0)
    lt = Li.frequency_response(f) * response(nmp_T, f)
    z = np.exp(1j * w)
    np.testing.assert_allclose(lt, (z - 1.5) / z / (1 - 1.5), rtol=1e-9)


def test_shaped_gain_and_cascade():
    G = F.shaped_gain(1.0, 0.25, 50.0, 0, FS)
    g = G.frequency_response(np.array([0.01, 50.0 * 30, 4000.0])).real
    assert abs(g[0] - 1.0) < 1e-6 and abs(g[2] - 0.25) < 0.01 and g[1] < 0.3
    Q = F.butterworth_q(3, 300.0, FS)
    L = F.phase_lead(0.7, 3, FS)
    c = F.cascade(L, Q)
    np.testing.assert_allclose(c.frequency_response(f), L.frequency_response(f) * Q.frequency_response(f),
                               rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("bad", [dict(order=0, cutoff_hz=100.0), dict(order=3, cutoff_hz=6000.0)])
def test_bad_q_spec_refused(bad):
    with pytest.raises(NanoposError):
        F.butterworth_q(fs=FS, **bad)


def test_bad_learning_gain_refused():
    with pytest.raises(NanoposError):
        F.phase_lead(-1.0, 2)
    with pytest.raises(NanoposError):
        F.phase_lead(0.5, 1.5)
