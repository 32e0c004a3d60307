"""Physical plant: linear limit vs Eq. (3.1), identified parameters, coil time constant, profiles."""

import math

import control
import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.plant import physical
from nanopos.plant.linear import single_axis_plant, xy_plant


def test_linear_plant_is_eq_3_1_exactly():
    m = physical.single_axis_linear()
    f = np.logspace(0, 3, 200)
    s = 2j * np.pi * f
    a = np.asarray(m.position_tf()(s)).ravel()
    b = np.asarray(single_axis_plant()(s)).ravel()
    assert np.max(np.abs(a / b - 1)) < 1e-9


def test_cascade_realisation_of_gyy_matches_the_tf():
    G = __import__("nanopos").params.load("xy").tf("Gyy").as_ss(True)
    f = np.logspace(0, 3.3, 300)
    s = 2j * np.pi * f
    a = np.asarray(G(s)).ravel()
    b = np.asarray(xy_plant()(s)).ravel()
    assert np.max(np.abs(a / b - 1)) < 1e-6


def test_identified_mass_and_stiffness_from_eq_3_1_by_hand():
    p = physical.identify_single_axis("none")
    # M = G_a K_t / (1.28e4 m/V/s^3 * L) = 5 * 29.95 / (1.28e4 * 0.133)
    assert p["M"] == pytest.approx(5 * 29.95 / (1.28e4 * 0.133), rel=1e-9)
    # DC gain of the model equals G_a K_t / (R k_total) = P(0)
    assert 5 * 29.95 / (44.3 * p["k_total"]) == pytest.approx(control.dcgain(single_axis_plant()), rel=1e-3)
    assert p["k_total"] == pytest.approx(3430.0, rel=0.03)  # close to the 3.43 N/mm design


def test_physical_linear_limit_matches_eq_3_1():
    p = dict(physical.identify_single_axis("physical"), eps=0.0)  # out-of-plane modes off
    m = physical.single_axis_physical(identified=p)
    f = np.logspace(0, np.log10(400), 200)
    f = f[(np.abs(f - 92) > 3) & (np.abs(f - 99) > 3)]  # relative error is ill-posed at the 92 Hz anti-resonance
    r = physical.linear_match(m, f)
    assert r["max_rel_error"] < 0.09   # measured 8.2 % (25-40 Hz)
    m = physical.single_axis_physical()  # with the weakly coupled 110/153 Hz modes
    r = physical.linear_match(m, f[(np.abs(f - 110) > 10) & (np.abs(f - 153) > 10)])
    assert r["max_rel_error"] < 0.09
    low = physical.linear_match(m, np.logspace(0, 1, 30))
    assert low["max_rel_error"] < 0.04  # 0.5 % at 1 Hz, 3.2 % at 10 Hz


def test_identified_physical_parameters_near_design():
    p = physical.identify_single_axis("physical")
    assert p["Ke"] == p["Kt"] == pytest.approx(29.95)
    assert p["M"] == pytest.approx(0.148, rel=0.15)       # design m + m_a = 148 g
    assert p["k_total"] == pytest.approx(3430.0, rel=0.05)  # design 3.43 N/mm
    assert p["L"] < 0.133  # effective inductance below the step-response value


def test_modes_of_fig_3_2_present():
    m = physical.single_axis_physical()
    fz = np.sort(np.abs(np.imag(m.sys.poles()))) / (2 * np.pi)
    for target in (98.0, 110.0, 153.0):
        assert np.min(np.abs(fz - target)) < 2.0


def test_aluminium_shell_adds_damping_and_lag():
    e = physical.eddy_effect(240.0)
    assert e["aluminium"]["zeta_first"] > e["plastic"]["zeta_first"]
    assert 0 < e["extra_lag_deg"] < 30


def test_bobbin_shell_hand_calculation():
    sh = physical.bobbin_shell()
    # two 1 mm x 26 mm aluminium shells at r = 13.7 mm in series: R = 2 rho 2 pi r / (t l)
    assert sh["R_b"] == pytest.approx(2 * 4e-8 * 2 * math.pi * 13.7e-3 / (1e-3 * 26e-3))
    assert sh["K_b"] == pytest.approx(2 * 0.2 * 2 * math.pi * 13.7e-3)
    assert sh["damping_n_s_per_m"] == pytest.approx(sh["K_b"] ** 2 / sh["R_b"])


def test_coil_time_constant_is_3_ms():
    # with the identified back-EMF-free form of Eq. (3.1) (pole exactly at R/L)
    m = physical.single_axis_physical(back_emf="none")
    sys = m.sys
    t = np.linspace(0, 0.03, 3001)
    _, y = control.step_response(control.ss(sys.A, sys.B[:, [0]], sys.C[[1], :], 0), T=t)
    y = np.squeeze(y)
    i63 = np.argmax(y >= (1 - math.exp(-1)) * y[-1])
    assert t[i63] == pytest.approx(0.133 / 44.3, rel=0.03)


def test_coil_step_with_back_emf_is_2_to_3_ms():
    """With K_e = K_t the current overshoots (back-EMF once the stage moves): 63 % of the
    final value at 2.2 ms, 63 % of the peak at 3.1 ms - bracketing the thesis' 'about 3 ms'."""
    sys = physical.single_axis_physical().sys
    t = np.linspace(0, 0.05, 5001)
    _, y = control.step_response(control.ss(sys.A, sys.B[:, [0]], sys.C[[1], :], 0), T=t)
    y = np.squeeze(y)
    t_final = t[np.argmax(y >= (1 - math.exp(-1)) * y[-1])]
    t_peak = t[np.argmax(y >= (1 - math.exp(-1)) * y.max())]
    assert 1.8e-3 < t_final < t_peak < 3.3e-3
    assert y[-1] == pytest.approx(5.0 / 44.3, rel=0.01)  # 1 V command -> 5 V / R


def test_force_constant_profile_nonuniformity_and_asymmetry():
    a1, a2 = physical.force_constant_ratio_coefficients(0.09, 0.2, 5e-3)
    kt = physical.force_constant_profile(np.array([-5e-3, 0.0, 5e-3]), 30.0, a1, a2)
    drop = 1 - kt / 30.0
    assert max(drop) == pytest.approx(0.09) and min(drop[[0, 2]]) == pytest.approx(0.054)
    f = physical.reluctance_force(np.array([-5e-3, 5e-3]), 0.8, 0.0, 5e-3)
    assert f[0] == pytest.approx(0.8) and f[1] == pytest.approx(-0.8)  # towards the centre
    with pytest.raises(NanoposError):
        physical.force_constant_ratio_coefficients(1.5, 0.2, 5e-3)


def test_xy_cross_axis_ratio():
    m = physical.xy_plant(0.01)
    s = 2j * np.pi * 20.0
    H = np.asarray(control.ss(m.sys.A, m.sys.B[:, :2], m.sys.C[:2], 0)(s))
    assert abs(H[0, 0] / H[0, 1]) == pytest.approx(100.0, rel=1e-6)
    with pytest.raises(NanoposError):
        physical.xy_plant(2.0)


def test_actuator_engineer_profiles_plug_in():
    from nanopos.sim import SingleAxisTwin

    kp, fp, prov = physical.actuator_profile_coefficients("fe", 5e-3)
    x = 5e-3
    drop = -sum(c * x ** (k + 1) for k, c in enumerate(kp))
    assert 0.03 < drop < 0.15  # FE non-uniformity near the thesis' 9 %
    m = physical.single_axis_physical(mma="fe")
    assert m.kt0[0] == pytest.approx(29.95) and "fe" in m.info["mma_profile"]
    y = SingleAxisTwin(seed=0, mma="fe").run_iteration(np.zeros(2000), np.zeros(2000))
    assert np.all(np.isfinite(y))
    with pytest.raises(NanoposError):
        physical.single_axis_physical(mma="maxwell")
