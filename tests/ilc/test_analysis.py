"""Convergence criterion Eq. (3.10), converged error Eq. (3.12), gain robustness: known answers."""

import control
import numpy as np
import pytest

from nanopos.control.ilc import analysis as A
from nanopos.control.ilc import filters as F

FS = 10_000.0
DT = 1 / FS


def test_ideal_loop_gives_one_minus_lambda():
    T = control.tf([1.0], [1.0], DT)
    c = A.convergence_criterion(T, F.phase_lead(0.3, 0, FS))
    assert abs(c.max_value - 0.7) < 1e-12 and c.exit_hz is None and c.monotonic


def test_one_sample_delay_exit_frequency_is_analytic():
    # T = z^-1, L = λ: |1 - λ e^{-jω}|² = 1 - 2λcosω + λ² > 1  <=>  cos ω < λ/2
    lam = 0.5
    T = control.tf([1.0], [1.0, 0.0], DT)
    c = A.convergence_criterion(T, F.phase_lead(lam, 0, FS))
    assert abs(c.max_value - (1 + lam)) < 1e-6                      # at Nyquist
    assert abs(c.exit_hz - np.arccos(lam / 2) / (2 * np.pi) * FS) < 1e-3
    # one sample of lead compensates the delay exactly
    c1 = A.convergence_criterion(T, F.phase_lead(lam, 1, FS))
    assert abs(c1.max_value - (1 - lam)) < 1e-12


def test_q_filter_limits_the_criterion_by_its_gain():
    T = control.tf([1.0], [1.0, 0.0], DT)
    Q = F.butterworth_q(4, 200.0, FS)
    c = A.convergence_criterion(T, F.phase_lead(0.5, 0, FS), Q)
    f = c.f_hz
    expected = np.abs(Q.frequency_response(f) * (1 - 0.5 * np.exp(-2j * np.pi * f / FS)))
    assert abs(c.max_value - expected.max()) < 1e-12


def test_converged_error_eq_3_12():
    T = control.tf([1.0], [1.0], DT)
    e0 = np.sin(2 * np.pi * 5 * np.arange(2000) / FS)
    L = F.phase_lead(0.4, 0, FS)
    np.testing.assert_allclose(A.converged_error(e0, T, L, None), 0.0, atol=1e-12)     # Q = 1: zero error
    q = 0.9
    Qc = F.IlcFilter([], [], q, 0, False, FS)
    expected = (1 - q) / (1 - q * (1 - 0.4)) * e0
    np.testing.assert_allclose(A.converged_error(e0, T, L, Qc), expected, atol=1e-12)


def test_gain_robustness_matches_brute_force():
    # loop g/(z-1) (a sampled integrator); T_k = k g/(z - 1 + k g)
    g = 0.2
    loop = control.tf([g], [1.0, -1.0], DT)
    L = F.phase_lead(0.5, 1, FS)
    rob = A.gain_robustness(loop, L, None, k_max=12.0, n_grid=200)
    f = A.frequency_grid(FS, 4000)
    def crit(k):
        if abs(1 - k * g) >= 1:
            return np.inf
        T = k * g / (np.exp(2j * np.pi * f / FS) - 1 + k * g)
        return np.max(np.abs(1 - 0.5 * np.exp(2j * np.pi * f / FS) * T))
    ks = np.linspace(0.01, 12, 4000)
    good = np.array([crit(k) < 1 for k in ks])
    lo = ks[good].min()
    hi = ks[good].max()
    assert abs(rob.lower_factor - lo) < 0.01
    assert abs(rob.upper_factor - hi) < 0.01


def test_nominal_violation_is_reported():
    from nanopos.errors import NanoposError

    loop = control.tf([0.2], [1.0, -1.0], DT)
    with pytest.raises(NanoposError):
        A.gain_robustness(loop, F.phase_lead(1.9, 0, FS), None)


def test_iteration_helpers():
    rms = np.array([10, 5, 2, 1.1, 1.0, 1.0, 0.9, 1.0])
    assert A.iterations_to_reach(rms, 1.1) == 3
    assert A.iterations_to_reach(rms, 0.1) is None
    assert A.settled_iteration(rms, 0.15, 4) == 3
