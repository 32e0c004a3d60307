"""Transfer-function fitting: recovery of the thesis' Eqs. (3.1) and (5.2) from noise-free data,
delays, stability enforcement, fit report, and property tests on random 2nd-order systems."""

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nanopos.errors import NanoposError
from nanopos.identify.fit import (first_resonance_hz, fit_aaa, fit_report, fit_sk, fit_tf, fit_with_delay_search,
                                  modal_table, nmp_pair, real_poles_hz, reflect_unstable)
from nanopos.identify.frf import FRF
from nanopos.plant.linear import single_axis_plant, xy_plant

F_HZ = np.arange(1.0, 1000.25, 0.25)  # the §3.2.1 band at the 4 s chirp resolution


def frf_of(G, f=F_HZ, delay=0.0):
    s = 2j * np.pi * f
    return FRF(f, np.asarray(G(s), dtype=complex) * np.exp(-s * delay))


def _match_roots(true, fitted):
    """Largest relative error of natural frequency [-] after matching roots one to one."""
    true, fitted = list(true), list(fitted)
    assert len(true) == len(fitted)
    worst = 0.0
    for r in sorted(true, key=abs):
        j = int(np.argmin([abs(r - q) for q in fitted]))
        q = fitted.pop(j)
        worst = max(worst, abs(abs(q) - abs(r)) / abs(r))
        assert np.sign(q.real) == np.sign(r.real)  # RHP zero stays RHP
    return worst


def _dc(G):
    return float(np.real(G(0j)))


@pytest.mark.parametrize("method", ["sk", "aaa"])
def test_recovers_eq_3_1_from_noise_free_data(method):
    P = single_axis_plant()
    fit = fit_tf(frf_of(P), 2, 5, method=method)
    assert _match_roots(P.poles(), fit.poles()) < 0.01
    assert _match_roots(P.zeros(), fit.zeros()) < 0.01
    assert fit.dc_gain() == pytest.approx(_dc(P), rel=0.01)
    # the thesis' physics read off the fit: 53.0 Hz coil pole (R/L), 28.96 Hz pole pair
    assert real_poles_hz(fit)[0] == pytest.approx(333.1 / (2 * np.pi), rel=1e-6)
    assert first_resonance_hz(fit) == pytest.approx(np.sqrt(3.31e4) / (2 * np.pi), rel=1e-6)


@pytest.mark.parametrize("known", [None, nmp_pair(7500.0)], ids=["free", "fixed-nmp-pair"])
@pytest.mark.parametrize("method", ["sk", "aaa"])
def test_recovers_eq_5_2_from_noise_free_data(method, known):
    G = xy_plant()
    fit = fit_tf(frf_of(G), 9, 11, method=method, known=known)
    assert _match_roots(G.poles(), fit.poles()) < 0.01
    assert _match_roots(G.zeros(), fit.zeros()) < 0.01  # including the RHP zero at 7500 rad/s
    assert fit.dc_gain() == pytest.approx(_dc(G), rel=0.01)
    assert first_resonance_hz(fit) == pytest.approx(np.sqrt(1.164e4) / (2 * np.pi), rel=1e-4)


def test_known_delay_and_delay_search():
    P = single_axis_plant()
    tau = 70e-6
    f = np.geomspace(1, 1000, 300)
    data = frf_of(P, f=f, delay=tau)
    fixed = fit_sk(data, 2, 5, delay_s=tau)
    assert _match_roots(P.poles(), fixed.poles()) < 1e-6
    np.testing.assert_allclose(fixed.response(f), data.response, rtol=1e-8)
    searched = fit_with_delay_search(data, 2, 5, max_delay_s=1e-3)
    assert searched.delay_s == pytest.approx(tau, rel=0.02)
    assert _match_roots(P.poles(), searched.poles()) < 0.01
    # ignoring the delay bends the poles (why the twin fit estimates it)
    assert _match_roots(P.poles(), fit_sk(data, 2, 5).poles()) > 0.02


def test_unstable_poles_are_reflected_keeping_magnitude():
    wn, z = 2 * np.pi * 40, 0.1
    G_unstable = control.tf([wn**2], [1, -2 * z * wn, wn**2])
    data = frf_of(G_unstable, f=np.geomspace(1, 400, 300))
    free = fit_sk(data, 0, 2, stable=False)
    assert np.all(free.poles().real > 0)
    stab = fit_sk(data, 0, 2, stable=True)
    assert np.all(stab.poles().real < 0)
    np.testing.assert_allclose(np.abs(stab.response(data.f_hz)), np.abs(data.response), rtol=1e-6)
    np.testing.assert_allclose(np.sort(np.abs(stab.poles())), [wn, wn], rtol=1e-6)


def test_reflect_unstable_polynomial():
    p, k = reflect_unstable(np.poly([1.0, -2.0, 3 + 4j, 3 - 4j]))
    assert k == 3
    np.testing.assert_allclose(np.sort_complex(np.roots(p)), np.sort_complex([-1, -2, -3 + 4j, -3 - 4j]))


@settings(max_examples=30, deadline=None)
@given(st.floats(5.0, 300.0), st.floats(0.01, 0.9), st.floats(-3.0, 3.0))
def test_random_second_order_systems_are_recovered(f_n, zeta, log_gain):
    wn = 2 * np.pi * f_n
    k = 10.0**log_gain
    G = control.tf([k * wn**2], [1, 2 * zeta * wn, wn**2])
    fit = fit_sk(frf_of(G, f=np.geomspace(1, 1000, 200)), 0, 2)
    m = [d for d in modal_table(fit.poles()) if d["kind"] == "complex"]
    if zeta < 1:
        assert m and m[0]["f_hz"] == pytest.approx(f_n, rel=1e-6)
        assert m[0]["zeta"] == pytest.approx(zeta, rel=1e-5)
    assert fit.dc_gain() == pytest.approx(k, rel=1e-6)


def test_fit_report_bands():
    P = single_axis_plant()
    data = frf_of(P)
    fit = fit_sk(data, 2, 5)
    rep = fit_report(data, fit)
    assert [b["band_hz"] for b in rep] == [[1, 10], [10, 100], [100, 1000]]
    assert sum(b["points"] for b in rep) == F_HZ.size
    assert all(b["max_rel_error"] < 1e-8 for b in rep)
    # a deliberately wrong model shows up as a large error in the bands it misses
    bad = fit_sk(data, 0, 2)
    assert max(b["median_rel_error"] for b in fit_report(data, bad)) > 0.1


def test_weights_variance_and_errors():
    P = single_axis_plant()
    base = frf_of(P)
    with pytest.raises(NanoposError, match="variance"):
        fit_sk(base, 2, 5, weights="variance")
    data = FRF(base.f_hz, base.response, None, np.abs(base.response) ** 2 * 1e-4)
    fit = fit_sk(data, 2, 5, weights="variance")
    assert _match_roots(P.poles(), fit.poles()) < 1e-6
    with pytest.raises(NanoposError, match="proper"):
        fit_sk(base, 6, 5)
    with pytest.raises(NanoposError, match="weights"):
        fit_sk(base, 2, 5, weights="bogus")
    with pytest.raises(NanoposError, match="method"):
        fit_tf(base, 2, 5, method="levenberg")
    with pytest.raises(NanoposError, match="cannot determine"):
        fit_sk(FRF(base.f_hz[:5], base.response[:5]), 2, 5)
    with pytest.raises(NanoposError, match="nothing to fit"):
        fit_sk(base, 0, 1, known=nmp_pair(7500.0))


def test_best_method_keeps_lower_cost():
    P = single_axis_plant()
    rng = np.random.default_rng(0)
    base = frf_of(P, f=np.geomspace(1, 1000, 150))
    noisy = FRF(base.f_hz, base.response * (1 + 0.01 * (rng.standard_normal(150) + 1j * rng.standard_normal(150))))
    best = fit_tf(noisy, 2, 5, method="best")
    sk, aaa = fit_sk(noisy, 2, 5), fit_aaa(noisy, 2, 5)
    assert best.cost == pytest.approx(min(sk.cost, aaa.cost))
    assert best.info["other_cost"] == pytest.approx(max(sk.cost, aaa.cost))
