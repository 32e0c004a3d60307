"""Update laws against independent lifted-matrix implementations, and the monotone-convergence property."""

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sps
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nanopos.control.ilc import analysis as A
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import update as U
from nanopos.errors import NanoposError

from .conftest import FS, PeriodicRig, nmp_closed_loop


def periodic_zero_phase_impulse(sos, n, length=20000):
    """Periodised impulse response of the forward-backward filter: autocorrelation of h, wrapped into n."""
    imp = np.zeros(length)
    imp[0] = 1.0
    h = sps.sosfilt(sos, imp)
    ac = sps.fftconvolve(h, h[::-1])              # autocorrelation, lags -(L-1)..(L-1)
    lags = np.arange(-(length - 1), length)
    out = np.zeros(n)
    np.add.at(out, lags % n, ac)
    return out


def test_classical_update_equals_lifted_matrices():
    n = 256
    rng = np.random.default_rng(3)
    u, e = rng.normal(size=n), rng.normal(size=n)
    lam, gamma = 0.5, 6
    law = U.ClassicalIlc(F.phase_lead(lam, gamma, FS), F.butterworth_q(7, 400.0, FS))
    # independent lifted matrices: L = λ·(cyclic advance by γ), Q = circulant of the periodised
    # forward-backward impulse response (computed in the time domain with sosfilt)
    Lm = lam * np.roll(np.eye(n), gamma, axis=1)
    q = periodic_zero_phase_impulse(sps.butter(7, 400.0, fs=FS, output="sos"), n)
    Qm = sla.circulant(q)
    expected = Qm @ (u + Lm @ e)
    np.testing.assert_allclose(law.update([u], [e]), expected, rtol=1e-9, atol=1e-12)
    # and the lifted_matrix helper agrees, circulant (auto for a filter) and column by column
    np.testing.assert_allclose(U.lifted_matrix(law.Q, n), Qm, atol=1e-12)
    np.testing.assert_allclose(U.lifted_matrix(law.Q, n, "general"), Qm, atol=1e-12)


def test_lifted_matrix_toeplitz_for_a_trial_from_rest():
    n = 40
    b, a = sps.butter(2, 0.2)
    op = lambda x: sps.lfilter(b, a, x)           # noqa: E731  causal LTI, from rest
    G = U.lifted_matrix(op, n, "toeplitz")
    np.testing.assert_allclose(G, U.lifted_matrix(op, n, "general"), atol=1e-14)
    assert np.allclose(np.triu(G, 1), 0.0)
    with pytest.raises(NanoposError, match="structure must be"):
        U.lifted_matrix(op, n, "banded")


def test_excess_zero_form_equals_classical():
    T = nmp_closed_loop()
    L = F.zpetc(T, 0.5)
    Q = F.butterworth_q(5, 1000.0, FS)
    rng = np.random.default_rng(0)
    u, e = rng.normal(size=2000), rng.normal(size=2000)
    a = U.ClassicalIlc(L, Q).update([u], [e])
    b = U.ExcessZeroIlc(L, Q).update([u], [e])
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_three_buffer_law_uses_iteration_j_minus_2():
    rng = np.random.default_rng(1)
    us = [rng.normal(size=300) for _ in range(4)]
    es = [rng.normal(size=300) for _ in range(4)]
    law = U.ThreeBufferIlc(F.phase_lead(0.5, 0, FS), F.unity_q(FS))
    np.testing.assert_allclose(law.update(us, es), us[-3] + 0.5 * es[-3], atol=1e-12)
    # missing history counts as zero (Appendix A's buffers start at zero)
    np.testing.assert_allclose(law.update(us[:1], es[:1]), 0.0)
    # in periodic steady state (equal neighbours) the stacked filtering approaches the periodic law
    x = np.sin(2 * np.pi * 2 * np.arange(5000) / FS)
    law3 = U.ThreeBufferIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS))
    lawc = U.ClassicalIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS))
    np.testing.assert_allclose(law3.update([x] * 4, [x] * 4), lawc.update([x], [x]), atol=1e-9)


def test_norm_optimal_fft_equals_dense_lifted():
    n = 64
    T = nmp_closed_loop()
    G = U.lifted_matrix(lambda x: PeriodicRig(T).run_iteration(x, 0 * x), n)
    rng = np.random.default_rng(2)
    u, e = rng.normal(size=n), rng.normal(size=n)
    for s, r in ((0.0, 0.1), (0.05, 0.0), (0.01, 0.3)):
        Lu, Le = U.norm_optimal_matrices(G, s, r)
        np.testing.assert_allclose(U.NormOptimalIlc(T, FS, s, r).update([u], [e]), Lu @ u + Le @ e, atol=1e-10)


def test_averaging_window_one_is_classical_and_mean_otherwise():
    law = U.ClassicalIlc(F.phase_lead(0.5, 2, FS), F.butterworth_q(3, 300.0, FS))
    rng = np.random.default_rng(4)
    us = [rng.normal(size=200) for _ in range(3)]
    es = [rng.normal(size=200) for _ in range(3)]
    np.testing.assert_allclose(U.AveragingIlc(law, 1).update(us, es), law.update(us, es))
    np.testing.assert_allclose(U.AveragingIlc(law, 3).update(us, es), law.step(np.mean(us, 0), np.mean(es, 0)))


def test_per_axis_and_ccilc():
    n = 400
    ref = np.column_stack([np.cos(2 * np.pi * np.arange(n) / n), np.sin(2 * np.pi * np.arange(n) / n)])
    nrm = U.path_normals(ref)
    np.testing.assert_allclose(nrm, ref, atol=1e-3)                 # outward radial for a CCW unit circle
    law = U.ClassicalIlc(F.phase_lead(0.5, 1, FS))
    rng = np.random.default_rng(5)
    u, e = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    per = U.PerAxisIlc([law, law]).update([u], [e])
    np.testing.assert_allclose(per, np.column_stack([law.update([u[:, k]], [e[:, k]]) for k in range(2)]))
    np.testing.assert_allclose(U.CrossCoupledIlc([law, law], ref, 0.0).update([u], [e]), per, atol=1e-12)
    cc = U.CrossCoupledIlc([law, law], ref, 1.0).update([u], [e])
    eps = np.sum(nrm * e, axis=1)
    np.testing.assert_allclose(cc, per + np.column_stack([law.update([0 * u[:, k]], [nrm[:, k] * eps])
                                                          for k in range(2)]), atol=1e-12)


def test_history_validation():
    from nanopos.errors import NanoposError

    law = U.ClassicalIlc(F.phase_lead(0.5, 0, FS))
    with pytest.raises(NanoposError):
        law.update([], [])
    with pytest.raises(NanoposError):
        law.update([np.zeros(10)], [np.full(10, np.nan)])


@st.composite
def stable_loops(draw):
    """Random stable discrete T(z) of order 1-3 with unit DC gain (real and complex poles)."""
    order = draw(st.integers(1, 3))
    poles = []
    if order >= 2 and draw(st.booleans()):
        r = draw(st.floats(0.1, 0.95))
        th = draw(st.floats(0.05, 3.0))
        poles += [r * np.exp(1j * th), r * np.exp(-1j * th)]
    while len(poles) < order:
        poles.append(draw(st.floats(-0.9, 0.95)))
    nz = draw(st.integers(0, order - 1))
    zeros = [draw(st.floats(-0.9, 0.9)) for _ in range(nz)]
    num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
    den = np.real(np.poly(poles))
    k = np.polyval(den, 1.0) / np.polyval(num, 1.0)
    return control.tf(k * num, den, 1 / FS)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(T=stable_loops(), lam=st.floats(0.05, 1.0), gamma=st.integers(0, 3), seed=st.integers(0, 2 ** 16))
def test_criterion_below_one_implies_monotone_error_decrease(T, lam, gamma, seed):
    L = F.phase_lead(lam, gamma, FS)
    n = 512
    c = A.convergence_criterion(T, L, None, f_hz=np.fft.rfftfreq(n, 1 / FS))
    assume(c.max_value < 0.999)
    rig = PeriodicRig(T)
    law = U.ClassicalIlc(L)
    r = np.random.default_rng(seed).normal(size=n)
    u = np.zeros(n)
    norms = []
    for _ in range(12):
        e = r - rig.run_iteration(r, u)
        norms.append(np.linalg.norm(e))
        u = law.update([u], [e])
    d = np.diff(norms)
    assert np.all(d <= 1e-9 * norms[0]), norms
    # and the per-iteration contraction never exceeds the criterion (Eq. 3.11 with Q = 1, e_inf = 0)
    assert np.all(np.array(norms[1:]) <= c.max_value * np.array(norms[:-1]) * (1 + 1e-9) + 1e-12)
