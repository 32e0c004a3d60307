"""FRF estimators against digital filters whose response is known exactly (scipy.signal.freqz)."""

import numpy as np
import pytest
from scipy import signal

from nanopos.errors import NanoposError
from nanopos.identify import excitation as exc
from nanopos.identify.frf import (FRF, h1_estimate, h2_estimate, indirect_plant, log_bin, periodic_estimate,
                                  three_point_estimate)

FS = 1000.0
# a lightly damped 2nd-order digital resonator (exact reference: freqz)
B, A = signal.iirpeak(120.0, Q=8.0, fs=FS)
B = np.convolve(B, [1.0, 0.3])  # extra zero so phase is non-trivial


def exact(f):
    return signal.freqz(B, A, worN=f, fs=FS)[1]


def test_h1_recovers_filter_with_unit_coherence_without_noise():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(2**16)
    y = signal.lfilter(B, A, u)
    frf = h1_estimate(u, y, FS, nperseg=1024)
    m = (frf.f_hz > 5) & (frf.f_hz < 450)
    rel = np.abs(frf.response[m] / exact(frf.f_hz[m]) - 1)
    assert np.median(rel) < 5e-3
    assert np.min(frf.coherence[m]) > 0.99


def test_h1_biased_and_h2_unbiased_under_input_noise():
    # textbook (Bendat & Piersol): with noise n on the measured input, H1 = H Suu/(Suu + Snn), H2 = H
    rng = np.random.default_rng(2)
    u_true = rng.standard_normal(2**17)
    y = signal.lfilter(B, A, u_true)
    u_meas = u_true + 0.5 * rng.standard_normal(u_true.size)  # Snn/Suu = 0.25
    h1 = h1_estimate(u_meas, y, FS, nperseg=512)
    h2 = h2_estimate(u_meas, y, FS, nperseg=512)
    m = (h1.f_hz > 80) & (h1.f_hz < 160)  # where the output SNR is large
    ratio1 = np.abs(h1.response[m] / exact(h1.f_hz[m]))
    ratio2 = np.abs(h2.response[m] / exact(h2.f_hz[m]))
    assert np.median(ratio1) == pytest.approx(1 / 1.25, rel=0.03)
    assert np.median(ratio2) == pytest.approx(1.0, rel=0.03)


def test_periodic_estimator_exact_on_noise_free_multisine():
    n = 1000
    lines = exc.multisine_lines(2.0, 400.0, FS, n)
    u = exc.repeat_periods(exc.schroeder_multisine(lines, n), 4)
    y = signal.lfilter(B, A, u)
    frf = periodic_estimate(u, y, FS, n, n_skip=1)
    np.testing.assert_allclose(frf.f_hz, lines * FS / n)
    np.testing.assert_allclose(frf.response, exact(frf.f_hz), rtol=1e-8)
    assert np.max(frf.variance) < 1e-20


def test_periodic_variance_matches_white_noise_theory():
    # output noise sigma^2 per sample -> FFT noise variance N sigma^2 per bin; var(H) = N sigma^2 / (P |U|^2)
    n, P, sigma = 500, 16, 0.05
    lines = exc.multisine_lines(2.0, 400.0, FS, n)
    u1 = exc.schroeder_multisine(lines, n)
    u = exc.repeat_periods(u1, P + 1)
    rng = np.random.default_rng(3)
    y = signal.lfilter(B, A, u) + sigma * rng.standard_normal(u.size)
    frf = periodic_estimate(u, y, FS, n, n_skip=1)
    U = np.fft.rfft(u1)[lines]
    theory = n * sigma**2 / (P * np.abs(U) ** 2)
    ratio = frf.variance / theory
    assert np.median(ratio) == pytest.approx(1.0, rel=0.1)
    # and the estimate scatters around the truth by about that variance
    z = np.abs(frf.response - exact(frf.f_hz)) ** 2 / theory
    assert np.mean(z) == pytest.approx(1.0, rel=0.15)


BL, AL = signal.butter(2, 150.0, fs=FS)  # loop-test plant: 2nd-order low-pass


def _closed_loop(r, noise, k=0.8):
    """Discrete loop u = k z^-1 (r - y_meas), y_meas = G u + noise (lfilter convention, powers of z^-1)."""
    nl = np.concatenate([[0.0], k * BL])         # z^-1 k B
    pad = max(nl.size, AL.size)
    nl = np.pad(nl, (0, pad - nl.size))
    dl = np.pad(AL, (0, pad - AL.size))
    den = dl + nl                                # 1 + L = (A + z^-1 k B)/A
    assert np.all(np.abs(np.roots(den)) < 1)     # closed loop stable
    y = signal.lfilter(nl, den, r) + signal.lfilter(dl, den, noise)
    u = k * np.concatenate([[0.0], (r - y)[:-1]])
    return u, y


def _exact_loop_plant(f):
    return signal.freqz(BL, AL, worN=f, fs=FS)[1]


def test_three_point_method_exact_without_noise():
    n = 1000
    lines = exc.multisine_lines(2.0, 400.0, FS, n)
    r = exc.repeat_periods(exc.schroeder_multisine(lines, n), 4)
    u, y = _closed_loop(r, np.zeros_like(r))
    frf = three_point_estimate(r, u, y, FS, n_period=n, n_skip=2)
    np.testing.assert_allclose(frf.response, _exact_loop_plant(frf.f_hz), rtol=1e-9)


def test_three_point_method_removes_closed_loop_bias():
    # output noise is fed back into u, so the direct u -> y estimate tends to -1/C where the
    # noise dominates; dividing the r -> y by the r -> u estimate is unbiased (noise is
    # uncorrelated with r).
    rng = np.random.default_rng(5)
    r = rng.standard_normal(2**17)
    u, y = _closed_loop(r, rng.standard_normal(r.size))
    tp = three_point_estimate(r, u, y, FS, nperseg=512)
    naive = h1_estimate(u, y, FS, nperseg=512)
    m = (tp.f_hz > 5) & (tp.f_hz < 250)
    rel_tp = np.median(np.abs(tp.response[m] / _exact_loop_plant(tp.f_hz[m]) - 1))
    rel_naive = np.median(np.abs(naive.response[m] / _exact_loop_plant(naive.f_hz[m]) - 1))
    assert rel_tp < 0.1
    assert rel_naive > 0.5


def test_indirect_method_inverts_complementary_sensitivity():
    f = np.linspace(1, 400, 50)
    G = exact(f)
    C = 2.0 + 0.0j * f
    T = G * C / (1 + G * C)
    P = indirect_plant(FRF(f, T), C)
    np.testing.assert_allclose(P.response, G, rtol=1e-12)


def test_log_bin_preserves_a_smooth_response_and_reduces_points():
    f = np.linspace(1, 1000, 5000)
    H = 1 / (1 + 1j * f / 50)
    b = log_bin(FRF(f, H), per_decade=20)
    assert b.f_hz.size <= 61
    np.testing.assert_allclose(b.response, 1 / (1 + 1j * b.f_hz / 50), rtol=0.05)


def test_band_selection_and_errors():
    f = np.linspace(1, 100, 100)
    frf = FRF(f, np.ones(100, complex))
    assert frf.band(10, 20).f_hz.min() >= 10
    with pytest.raises(NanoposError, match="no frequency point"):
        frf.band(200, 300)
    with pytest.raises(NanoposError, match="same length"):
        h1_estimate(np.ones(10), np.ones(11), FS)
    with pytest.raises(NanoposError, match="constant"):
        h1_estimate(np.ones(100), np.ones(100), FS)
    with pytest.raises(NanoposError, match="periods"):
        periodic_estimate(np.arange(100.0), np.arange(100.0), FS, 60, n_skip=1)
    assert frf.to_frd().omega.size == 100
