"""nanopos' loop margins against python-control's own margin test cases.

The systems and expected values are those of python-control's ``control/tests/margin_test.py``
(stability_margins, margin, phase_crossover_frequencies, disk_margins), the ``zmore`` torture
cases of Bavafi-Toosi, "A note on the gain and phase margin concepts", J. Control Syst.
Eng. 3(1), 2015, and ``lti_test.py::test_bandwidth``.  Expected tuples are python-control's
(gm, pm, sm, wpc, wgc, wsm) with frequencies in rad/s; nanopos reports hertz and dB.
"""

import warnings

import control
import numpy as np
import pytest

from nanopos.control import analysis as an

s = control.tf("s")
inf, nan = float("inf"), float("nan")
W = 2 * np.pi  # rad/s per Hz


def _as_pc(m: an.LoopMargins) -> tuple[float, ...]:
    """nanopos margins in python-control's units: (gm, pm, sm, wpc, wgc, wsm)."""
    return (10 ** (m.gain_margin_db / 20), m.phase_margin_deg, m.stability_margin,
            m.phase_crossover_hz * W, m.gain_crossover_hz * W, m.stability_margin_hz * W)


def _close(actual, desired, atol, rtol=0.0):
    np.testing.assert_allclose(np.asarray(actual, float), np.asarray(desired, float), atol=atol, rtol=rtol)


# --------------------------------------------------------------------------- margin_test.py::tsys
TSYS = {
    "no_crossings_2nd_order": (control.tf([1, 2], [1, 2, 3]),
                               (inf, inf, inf, nan, nan, nan), ([], [], [], [])),
    "third_order_gm2": (control.tf([1], [1, 2, 3, 4]),
                        (2.0, inf, 0.4170, 1.7321, nan, 1.6620), ([2.0], [], [1.7321], [])),
    "state_space_unstable_ol": (control.ss([[1.0, 4.0], [3.0, 2.0]], [[1.0], [-4.0]], [[1.0, 0.0]], [[0.0]]),
                                (inf, 147.0743, inf, nan, 2.5483, nan), ([], [147.0743], [], [2.5483])),
    "notch_three_crossovers": ((8.75 * (4 * s**2 + 0.4 * s + 1)) / ((100 * s + 1) * (s**2 + 0.22 * s + 1))
                               / (s**2 / 10.0**2 + 2 * 0.04 * s / 10.0 + 1),
                               (2.2716, 97.5941, 0.5591, 10.0053, 0.0850, 9.9918),
                               ([2.2716], [97.5941, -157.7844, 134.7359], [10.0053], [0.0850, 0.9373, 1.0919])),
    "first_order": (1 / (1 + s), (inf, inf, inf, nan, nan, nan), ([], [], [], [])),
    "lead_no_crossings": (3 * (10 + s) / (2 + s), (inf, inf, inf, nan, nan, nan), ([], [], [], [])),
    "nmp_no_phase_margin": (0.01 * (10 - s) / (2 + s) / (1 + s),
                            (300.0, inf, 0.9917, 5.6569, nan, 2.3171), ([300.0], [], [5.6569], [])),
}


@pytest.mark.parametrize("name", list(TSYS))
def test_stability_margins_tsys(name):
    L, ref, (gm_all, pm_all, wpc_all, wgc_all) = TSYS[name]
    m = an.loop_margins(L)
    _close(_as_pc(m), ref, atol=1.5e-2)
    _close(10 ** (np.array(m.gain_margins_db) / 20), gm_all, atol=1.5e-2)
    _close(m.phase_margins_deg, pm_all, atol=1.5e-2)
    _close(np.array(m.phase_crossovers_hz) * W, wpc_all, atol=1.5e-2)
    _close(np.array(m.gain_crossovers_hz) * W, wgc_all, atol=1.5e-2)


@pytest.mark.parametrize("name", list(TSYS))
def test_stability_margins_tsys_as_frequency_response_data(name):
    """Same reference, from an FRD on logspace(-2, 2, 2000) rad/s, as python-control checks it."""
    L, ref, _ = TSYS[name]
    m = an.loop_margins(control.FrequencyResponseData(L, np.logspace(-2, 2, 2000)))
    assert m.closed_loop_stable is None
    _close(_as_pc(m), ref, atol=1.5e-3)


def test_mag_phase_omega_gh58():
    L = control.tf(15, [1, 6, 11, 6])
    ref = control.stability_margins(L)
    m = an.loop_margins(control.FrequencyResponseData(L, np.logspace(-2, 2, 1000)))
    _close(np.array(_as_pc(m))[[0, 1, 3, 4]], np.array(ref)[[0, 1, 3, 4]], atol=1.5e-3)
    _close(_as_pc(an.loop_margins(L)), ref, atol=1e-6)


# --------------------------------------------------------------------------- phase crossover frequencies
@pytest.mark.parametrize("tfargs, omega_ref, gain_ref", [
    (([1], [1, 2, 3, 4]), [1.7325, 0.0], [-0.5, 0.25]),
    (([1], [1, 1]), [0.0], [1.0]),
    (([2], [1, 3, 3, 1]), [1.732, 0.0], [-0.25, 2.0]),
    ((np.array([3, 11, 3]) * 1e-4, [1.0, -2.7145, 2.4562, -0.7408], 0.1), [1.6235, 0.0], [-0.28598, 1.88889]),
    (([200.0], [1.0, 21.0, 20.0, 0.0]), [4.47213595, 0.0], [-0.47619048, inf]),
])
def test_phase_crossover_frequencies(tfargs, omega_ref, gain_ref):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f, val = an.real_axis_crossings(control.tf(*tfargs))
    _close(f * W, omega_ref, atol=1.5e-3)
    _close(val, gain_ref, atol=1.5e-3)


# --------------------------------------------------------------------------- FRD data
def test_frd_measured_response_times_model():
    f = np.array([0.005, 0.010, 0.020, 0.030, 0.040, 0.050, 0.060, 0.070, 0.080, 0.090, 0.100, 0.200, 0.300,
                  0.400, 0.500, 0.750, 1.000, 1.250, 1.500, 1.750, 2.000, 2.250, 2.500, 2.750, 3.000, 3.250,
                  3.500, 3.750, 4.000, 4.250, 4.500, 4.750, 5.000, 6.000, 7.000, 8.000, 9.000, 10.000])
    gain_db = np.array([0.0] * 11 + [0.1, 0.2, 0.3, 0.5, 0.5, -0.4, -2.3, -4.8, -7.3, -9.6, -11.7, -13.6, -15.3,
                                     -16.9, -18.3, -19.6, -20.8, -22.0, -23.1, -24.1, -25.0, -25.9, -29.1, -31.9,
                                     -34.2, -36.2, -38.1])
    phase = np.array([0, -1, -2, -3, -4, -5, -6, -7, -8, -9, -10, -19, -29, -40, -51, -81, -114, -144, -168, -187,
                      -202, -214, -224, -233, -240, -247, -253, -259, -264, -269, -273, -277, -280, -292, -301,
                      -307, -313, -317])
    frd = control.FrequencyResponseData(10 ** (gain_db / 20) * np.exp(1j * np.radians(phase)), W * f, smooth=True)
    L = frd * (1 + 1.9 * s) * (1 / s**2)
    m = an.loop_margins(L)
    assert m.phase_margin_deg == pytest.approx(44.55, abs=0.01)
    gm, pm, sm, wpc, wgc, wsm = control.stability_margins(L)
    _close(_as_pc(m), (gm, pm, sm, wpc, wgc, wsm), atol=1e-6, rtol=1e-6)


def test_frd_crossings_at_the_first_and_last_point_gh407():
    w = np.linspace(0.99, 2.01, 11)
    m = an.loop_margins(control.FrequencyResponseData(0.6 * np.exp(1j * np.radians(-180 * (2 * w - 1))), w))
    _close(10 ** (np.array(m.gain_margins_db) / 20), [1 / 0.6, 1 / 0.6], atol=0.01)
    _close(np.array(m.phase_crossovers_hz) * W, [1.0, 2.0], atol=0.01)
    mag = -(2 * w - 3) ** 4 + 2
    m = an.loop_margins(control.FrequencyResponseData(mag * np.exp(-0.5j * np.pi), w))
    _close(m.phase_margins_deg, [90.0, 90.0], atol=0.01)
    _close(np.array(m.gain_crossovers_hz) * W, [1.0, 2.0], atol=0.01)
    w = np.arange(0.9, 2.1, 0.1)
    m = an.loop_margins(control.FrequencyResponseData(0.6 * np.exp(1j * np.radians(-180 * (2 * w - 1))), w))
    assert m.stability_margin == pytest.approx(1 - 0.6, abs=0.01)
    assert m.stability_margin_hz * W == pytest.approx(1.0, abs=0.01)


# --------------------------------------------------------------------------- zmore torture cases
_EX21 = 0.002 * (s + 0.02) * (s + 0.05) * (s + 5) * (s + 10) / (
    (s - 0.0005) * (s + 0.0001) * (s + 0.01) * (s + 0.2) * (s + 1) * (s + 100) ** 2)
ZMORE = {
    "typem1": s / (s + 1),
    "type0": 1 / (s + 1) ** 3,
    "type1": (s + 0.1) / s / (s + 1),
    "type2": (s + 0.1) / s**2 / (s + 1),
    "type3": (s + 0.1) * (s + 0.1) / s**3 / (s + 1),
    "example21": _EX21,
    "example22": _EX21 * (s**2 - 2 * s + 401),
    "example23": ((s + 0.1) ** 2 + 1) * (s - 0.1) / (((s + 0.1) ** 2 + 4) * (s + 1)),
    "example24": _EX21 * 20000,
    "example25a": s / (s**2 + 2 * s + 2) ** 4,
    "example25b": s / (s**2 + 2 * s + 2) ** 4 * 100,
    "example26a": ((s - 0.1) ** 2 + 1) / ((s + 0.1) * ((s - 0.2) ** 2 + 4)),
    "example26b": ((s - 0.1) ** 2 + 1) / ((s - 0.3) * ((s - 0.2) ** 2 + 4)),
}


@pytest.mark.parametrize("name, K, atol, ref", [
    ("typem1", 2.0, 1.5e-3, (inf, -120.0007, nan, 0.5774)),
    ("type0", 0.8, 1.5e-3, (10.0014, inf, 1.7322, nan)),
    ("type0", 2.0, 1e-2, (4.000, 67.6058, 1.7322, 0.7663)),
    ("type1", 1.0, 1e-4, (inf, 144.9032, nan, 0.3162)),
    ("type2", 1.0, 1e-4, (inf, 44.4594, nan, 0.7907)),
    ("type3", 1.0, 1.5e-3, (0.0626, 37.1748, 0.1119, 0.7951)),
    ("example21", 1.0, 1e-2, (0.0100, -14.5640, 0.0, 0.0022)),
    ("example21", 1000.0, 1e-2, (0.1793, 22.5215, 0.0243, 0.0630)),
    ("example21", 5000.0, 1.5e-3, (4.5596, 21.2101, 0.4385, 0.1868)),
])
def test_zmore_margin(name, K, atol, ref):
    """python-control's ``margin`` (gm, pm, wpc, wgc) on the torture cases."""
    m = an.loop_margins(K * ZMORE[name])
    _close(np.array(_as_pc(m))[[0, 1, 3, 4]], ref, atol=atol)


def test_example21_all_crossings_and_the_dc_gain_margin():
    """Open-loop pole at +0.0005 rad/s: crossings far below 0.01 Hz and a gain margin at ω = 0."""
    m = an.loop_margins(ZMORE["example21"])
    _close(10 ** (np.array(m.gain_margins_db) / 20), [0.01, 179.2931, 2.2798e4, 1.5946e7, 7.2477e8], atol=1e-3,
           rtol=1e-3)
    _close(np.array(m.phase_crossovers_hz) * W, [0, 0.0243, 0.4385, 6.8640, 84.9323], atol=1e-3, rtol=1e-3)
    _close(m.phase_margins_deg, [-14.5640], atol=1e-3)
    _close(np.array(m.gain_crossovers_hz) * W, [0.0022], atol=1e-3, rtol=1e-3)
    assert m.stability_margin == pytest.approx(0.2496, abs=1e-3)
    assert m.stability_margin_hz * W == pytest.approx(0.0022, abs=1e-3)
    assert m.phase_crossover_hz == 0.0  # the margin nearest to instability: the DC gain, -40 dB
    assert m.gain_margin_db == pytest.approx(-40.0, abs=1e-6)
    assert m.lower_gain_margin_db == pytest.approx(-40.0, abs=1e-6)
    assert m.upper_gain_margin_db == pytest.approx(20 * np.log10(179.2931), abs=0.01)  # ref rtol 1e-3
    assert m.closed_loop_stable is False
    k1000 = an.loop_margins(1000 * ZMORE["example21"])
    assert k1000.closed_loop_stable is True
    assert k1000.gain_margin_db == pytest.approx(20 * np.log10(0.1793), abs=0.01)  # lower: gain reduction
    assert k1000.upper_gain_margin_db == pytest.approx(20 * np.log10(22.798), abs=0.01)
    assert np.isfinite(k1000.phase_margin_deg)  # the crossover at 0.01 Hz is found (was PM = inf)


@pytest.mark.parametrize("name, K", [(n, 1.0) for n in ZMORE] + [("typem1", 2.0), ("type0", 0.8), ("type0", 2.0),
                                                                  ("example21", 1000.0), ("example21", 5000.0)])
def test_zmore_returnall_matches_python_control(name, K):
    """Every crossing python-control finds (its polynomial method), and the picked margins."""
    L = K * ZMORE[name]
    gm, pm, sm, wpc, wgc, wsm = control.stability_margins(L, returnall=True)
    m = an.loop_margins(L)
    finite = np.isfinite(gm) & (gm > 0)  # python-control also lists L(0) = 0 as a crossing with GM inf
    _close(10 ** (np.array(m.gain_margins_db) / 20), gm[finite], atol=1e-6, rtol=1e-5)
    _close(np.array(m.phase_crossovers_hz) * W, wpc[finite], atol=1e-9, rtol=1e-6)
    _close(m.phase_margins_deg, pm, atol=1e-4)
    _close(np.array(m.gain_crossovers_hz) * W, wgc, atol=1e-9, rtol=1e-6)
    _close(_as_pc(m), control.stability_margins(L), atol=1e-6, rtol=1e-5)
    poles = control.feedback(L, 1).poles()
    assert m.closed_loop_stable == bool(np.all(poles.real < 0))


# --------------------------------------------------------------------------- discrete
@pytest.mark.parametrize("cnum, cden, dt, ref, rtol", [
    ([2], [1, 3, 2, 0], 1e-2, [2.955761, 32.398492, 0.429535, 1.403725, 0.749367, 0.923898], 1e-5),  # gh-465
    ([2], [1, 3, 3, 1], 0.1, [3.4927, 65.4212, 0.5763, 1.6283, 0.76625, 1.2019], 1e-4),
    ([1.1 * 4 * np.pi**2], [1, 2 * 0.2 * 2 * np.pi, 4 * np.pi**2], 0.05,
     [2.3842, 18.161, 0.26953, 11.712, 8.7478, 9.1504], 1e-4),  # gh-523 a
    ([5e4], [1.0, 101.0, 10101.0, 10100.0, 10000.0], 1e-3,
     [18.8766, 26.3564, 0.406841, 9.76358, 2.32933, 2.55986], 1e-5),  # gh-523 b
])
def test_stability_margins_discrete(cnum, cden, dt, ref, rtol):
    L = control.tf(cnum, cden).sample(dt)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for sys in (L, control.ss(L), an.conditioned_ss(L)):
            _close(_as_pc(an.loop_margins(sys)), ref, atol=0.0, rtol=max(rtol, 2e-5))


# --------------------------------------------------------------------------- disk margins
def test_siso_disk_margin_in_db():
    L = control.tf(25, [1, 10, 10, 10])
    dm = an.disk_margin(L)
    assert dm["alpha"] == pytest.approx(0.46, abs=0.1)
    assert dm["gain_margin_db"] == pytest.approx(4.05, abs=0.1)  # python-control returns dB already
    assert dm["phase_margin_deg"] == pytest.approx(25.8, abs=0.1)
    lo, hi = dm["gain_range_db"]
    assert hi == pytest.approx(dm["gain_margin_db"], rel=1e-9) and lo == pytest.approx(-hi, rel=1e-9)
    # S-based disk (skew 1) = minimum distance from the Nyquist plot to -1
    assert an.disk_margin(L, skew=1.0)["alpha"] == pytest.approx(control.stability_margins(L)[2], abs=0.01)
    assert an.loop_margins(L).stability_margin == pytest.approx(control.stability_margins(L)[2], rel=1e-6)


# --------------------------------------------------------------------------- bandwidth (lti_test.py)
def test_bandwidth_matches_python_control_cases():
    sys1 = control.tf(0.1, [1, 0.1])
    assert an.bandwidth_hz(sys1) * W == pytest.approx(0.099762834511098, rel=1e-7)
    sysd1 = control.tf([0.1, 0], [1, -0.9], 1)
    assert an.bandwidth_hz(sysd1) * W == pytest.approx(0.105207775532932, rel=1e-7)
    sys2 = sys1 * control.tf(1, [1, 2 * 0.001, 1])
    assert an.bandwidth_hz(sys2) * W == pytest.approx(0.101848388240241, rel=1e-7)
    assert an.bandwidth_hz(control.tf(1, 1)) == inf
    assert np.isnan(an.bandwidth_hz(control.tf(1, [1, 0])))
    with pytest.raises(ValueError):
        an.bandwidth_hz(sys1, 3.0)


@pytest.mark.parametrize("L", [2 * np.pi * 50 / s, 1 / (s * (s + 1) * (s + 2)),
                               (2 * np.pi * 30) ** 2 * (s / (2 * np.pi * 10) + 1) / s**2
                               / (s / (2 * np.pi * 100) + 1),
                               control.tf([1], [1, 2, 3, 4]), ZMORE["type0"] * 2.0])
def test_closed_loop_bandwidth_is_python_control_bandwidth_of_T(L):
    ref = control.bandwidth(control.feedback(L, 1)) / W
    assert an.closed_loop_bandwidth_hz(L) == pytest.approx(ref, rel=1e-6)


# --------------------------------------------------------------------------- a flexure loop
def _lead_lag_notch_two_mode_loop():
    """Lead-lag + notch controller on a rigid-body + two-resonance plant, crossover 40 Hz.

    Like the issue's example: conditionally stable, a phase crossover below the crossover
    (gain reduction margin) and one above it (gain increase margin).
    """
    w, fc, wr = 2 * np.pi, 40.0, 2 * np.pi * 300
    P = (1 / (2.0 * s**2) / (s**2 / wr**2 + 2 * 0.02 * s / wr + 1)
         * (s**2 / (w * 450) ** 2 + 2 * 0.03 * s / (w * 450) + 1)
         / (s**2 / (w * 700) ** 2 + 2 * 0.02 * s / (w * 700) + 1))
    C = ((s / (w * fc / 3) + 1) / (s / (w * fc * 3) + 1) * (s + w * fc / 4) / s
         * (s**2 + 2 * 0.02 * wr * s + wr**2) / (s**2 + 2 * 0.5 * wr * s + wr**2) / (s / (w * fc * 5) + 1))
    k = 1 / abs(an.freqresp(P * C, fc))
    return P, k * C


def test_conditionally_stable_flexure_loop_matches_python_control():
    P, C = _lead_lag_notch_two_mode_loop()
    L = P * C
    gm, pm, sm, wpc, wgc, wsm = control.stability_margins(L)
    m = an.loop_margins(L)
    assert m.closed_loop_stable
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-6)
    assert m.phase_crossover_hz == pytest.approx(wpc / W, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert m.gain_crossover_hz == pytest.approx(wgc / W, rel=1e-6)
    assert m.gain_margin_db > 0 and m.upper_gain_margin_db == m.gain_margin_db  # ~8.7 dB at ~84 Hz
    assert m.lower_gain_margin_db < -m.upper_gain_margin_db  # ~-12.6 dB at ~15 Hz: not "the" GM
    assert m.lower_phase_crossover_hz < m.gain_crossover_hz < m.upper_phase_crossover_hz


def test_sampled_flexure_loop_no_linalg_warning_and_margins_of_its_response():
    """The Tustin transform of the expanded controller polynomial used to warn (rcond ~ 1e-17)."""
    P, C = _lead_lag_notch_two_mode_loop()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Ld = an.sampled_loop(P, C, 1e4)
        m = an.loop_margins(Ld)
    assert m.closed_loop_stable
    # python-control on the sampled loop's own frequency response (its FRD method)
    f = an.default_grid(Ld)
    frd = control.FrequencyResponseData(an.freqresp(Ld, f), W * f, smooth=True)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(frd)
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-3)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert m.gain_crossover_hz == pytest.approx(wgc / W, rel=1e-5)
    assert m.phase_crossover_hz == pytest.approx(wpc / W, rel=1e-5)
    # sampling costs phase at the crossover (ZOH + Tustin), to within a degree of the ZOH estimate
    mc = an.loop_margins(P * C)
    lag = mc.phase_margin_deg - m.phase_margin_deg
    assert lag == pytest.approx(float(an.zoh_phase_loss_deg(mc.gain_crossover_hz, 1e4)), abs=1.0)
