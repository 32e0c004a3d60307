"""Disturbance generators: spectra (Welch) and RMS against their specification.

Statistical bounds: a Welch estimate averaged over K independent segments (Hann, 50 %
overlap: about 1.9 K equivalent degrees of freedom per 2) has a relative standard deviation of
about 1/sqrt(K_eff) per bin; averaging over a band of B bins divides it by about sqrt(B).  The
bounds below are five such standard deviations (plus the window's leakage bias where the PSD
is steep), so a correct generator fails them with probability << 1e-4 per check.  The RMS of a
record of N samples of coloured noise with correlation time tau scatters by about
sqrt(tau fs / N); the bounds are again several of those.
"""

import math

import numpy as np
import pytest
from scipy import signal

from nanopos.errors import NanoposError
from nanopos.sim import disturbances as D

FS = 10_000.0
N = 1 << 21            # 210 s of samples
NPERSEG = 1 << 15      # 0.31 Hz bins, K = 127 segments (50 % overlap)


def _welch(x):
    return signal.welch(x, fs=FS, nperseg=NPERSEG, axis=0)


def _band_ratio(f, p, s, lo, hi):
    m = (f >= lo) & (f < hi)
    return float(np.mean(p[m]) / np.mean(s[m])), int(m.sum())


def _bound(nbins, bias=0.0):
    k_eff = 2 * N / NPERSEG * 0.95      # Hann, 50 % overlap: about 0.95 of 2N/nperseg independent averages
    return 5.0 / math.sqrt(k_eff * nbins) + bias


def test_shaped_noise_has_the_specified_psd_and_rms():
    rng = np.random.default_rng(0)

    def psd(f):
        return 1e-18 * (1.0 + (f / 300.0) ** 2) ** -1
    x = D.shaped_noise(N, FS, psd, rng)
    f, p = _welch(x)
    for lo, hi in ((5, 50), (50, 500), (500, 2000), (2000, 4900)):
        r, nb = _band_ratio(f, p, psd(f), lo, hi)
        assert abs(r - 1) < _bound(nb), (lo, hi, r)
    want = D.rms_of_psd(psd, FS)
    assert np.std(x) == pytest.approx(want, rel=0.02)      # correlation time ~ 1/(2 pi 300 Hz): scatter ~ 0.1 %


def test_floor_vibration_psd_shape_and_rms():
    rng = np.random.default_rng(1)
    rms, fc, fhp = 25e-9, 17.17, 1.5
    x = D.floor_vibration(N, FS, rms, rng, corner=fc, highpass=fhp, order=2.0, channels=2)
    assert x.shape == (N, 2)
    f, p = _welch(x)
    s = D.floor_vibration_psd(f, rms, FS, fc, fhp, 2.0)
    for c in range(2):
        # flat part, corner, f^-4 roll-off (leakage of the Hann window is negligible at these slopes)
        for lo, hi in ((3, 10), (10, 25), (25, 60), (60, 200)):
            r, nb = _band_ratio(f, p[:, c], s, lo, hi)
            assert abs(r - 1) < _bound(nb, 0.02), (c, lo, hi, r)
    # not white: the specified PSD falls by > 40 dB from 5 Hz to 200 Hz
    assert s[np.searchsorted(f, 200.0)] < 1e-4 * s[np.searchsorted(f, 5.0)]
    # expected RMS: the band-limited process (correlation time ~ 1/fc) over 210 s scatters by ~ 2 %
    assert np.std(x, axis=0) == pytest.approx([rms, rms], rel=0.12)
    assert D.rms_of_psd(lambda ff: D.floor_vibration_psd(ff, rms, FS, fc, fhp), FS) == pytest.approx(rms, rel=1e-9)
    with pytest.raises(NanoposError):
        D.floor_vibration_psd(f, rms, FS, corner=1.0, highpass=2.0)


def test_amplifier_noise_white_floor_and_flicker():
    rng = np.random.default_rng(2)
    sigma, fk = 21.2e-6, 10.0
    x = D.amplifier_noise(N, FS, sigma, rng, flicker_corner=fk)
    f, p = _welch(x)
    s = D.amplifier_noise_psd(f, sigma, FS, fk)
    for lo, hi in ((1, 3), (3, 10), (10, 30), (100, 1000), (1000, 4900)):
        r, nb = _band_ratio(f, p, s, lo, hi)
        # below 3 Hz the Hann window leaks a few per cent of the steep 1/f part into the band
        assert abs(r - 1) < _bound(nb, 0.05 if lo < 3 else 0.0), (lo, hi, r)
    # 1/f: at 1 Hz the PSD is 11x the white floor; the white floor is 2 sigma^2 / fs
    assert s[np.searchsorted(f, 1.0)] == pytest.approx(2 * sigma ** 2 / FS * (1 + fk / f[np.searchsorted(f, 1.0)]))
    want = math.sqrt(sigma ** 2 + 2 * sigma ** 2 / FS * fk * math.log((FS / 2) / (FS / N)))
    assert np.std(x) == pytest.approx(want, rel=0.03)
    # with no 1/f corner the stream is the plain white draw, sample for sample
    w = D.amplifier_noise(1000, FS, sigma, np.random.default_rng(5))
    assert np.array_equal(w, np.random.default_rng(5).standard_normal(1000) * sigma)


def test_sensor_jitter_is_white_with_its_rms():
    x = D.sensor_jitter(N, 3.73e-9, np.random.default_rng(3))
    f, p = _welch(x)
    s = np.full(f.size, 2 * 3.73e-9 ** 2 / FS)
    for lo, hi in ((1, 100), (100, 1000), (1000, 4900)):
        r, nb = _band_ratio(f, p, s, lo, hi)
        assert abs(r - 1) < _bound(nb), (lo, hi, r)
    assert np.std(x) == pytest.approx(3.73e-9, rel=5 / math.sqrt(N) * 2)


def test_power_factor_law():
    # sigma(P_ref) = sigma_ref; a = 0.5: noise power linear in (1 + P/P_s)
    assert D.amplifier_noise_power_factor(20.51, 0.5, 20.0, 20.51) == pytest.approx(1.0)
    assert D.amplifier_noise_power_factor(0.0, 0.5, 20.0, 20.51) == pytest.approx(1 / math.sqrt(1 + 20.51 / 20))
    assert D.amplifier_noise_power_factor(60.0, 1.0, 20.0, 0.0) == pytest.approx(4.0)
    assert np.all(D.amplifier_noise_power_factor(np.array([0.0, 5.0]), 0.0, 20.0, 3.0) == 1.0)
    with pytest.raises(NanoposError):
        D.amplifier_noise_power_factor(1.0, 0.5, 0.0)


def test_expected_drive_power_parseval():
    """A 2 A amplitude sine of current in 2.2 ohm dissipates 4.4 W on average."""
    n = 10_000
    i = 2.0 * np.sin(2 * np.pi * 5.0 * np.arange(n) / FS)
    p = D.expected_drive_power(i, FS, lambda f: np.ones((f.size, 1)), 2.2)
    assert p == pytest.approx([4.4], rel=1e-9)


def test_scale_expansion_drift():
    """0.6 ppm/K over 10 K at 10 mm: 60 nm short (§2.3.2), drift linear in a slow ramp."""
    t = np.array([0.0, 100.0])
    e = D.scale_expansion_drift(np.full(2, 10e-3), t, 0.6e-6, 0.0, 0.1)
    assert e[0] == 0.0 and e[1] == pytest.approx(-60e-9, rel=1e-5)
    e2 = D.scale_expansion_drift(np.full((2, 2), 10e-3), t, 0.6e-6, 0.0, 0.1)
    assert e2.shape == (2, 2) and e2[1, 1] == pytest.approx(e[1])


def test_twin_uses_the_system_disturbances_and_noise_false_is_quiet():
    from nanopos.sim import SingleAxisTwin, XYTwin

    xy = XYTwin(seed=0)
    assert xy.floor_rms == pytest.approx(25e-9) and xy._dist.flicker_corner == 10.0
    assert XYTwin(seed=0, noise=False).floor_rms == 0.0
    sa = SingleAxisTwin(seed=0, fidelity="linear")
    assert sa.floor_rms > 0 and sa._dist.power_exponent == 0.5
    # the power-dependent level follows the reference's expected power: a 2 mm 1 Hz sine draws more
    r = np.column_stack([1e-3 * np.sin(2 * np.pi * np.arange(20_000) / FS), np.zeros(20_000)])
    p = xy._expected_power(20_000, r, None)
    assert p[0] > 1.0 and p[1] == 0.0
