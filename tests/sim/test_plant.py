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
    G = physical.cascade_ss(__import__("nanopos").params.load("xy").tf("Gyy"))
    f = np.logspace(0, 3.3, 300)
    s = 2j * np.pi * f
    a = np.asarray(G(s)).ravel()
    b = np.asarray(xy_plant()(s)).ravel()
    assert np.max(np.abs(a / b - 1)) < 1e-6


def test_identified_mass_and_stiffness_from_eq_3_1_by_hand():
    p = physical.identify_single_axis()
    # M = G_a K_t / (1.28e4 m/V/s^3 * L) = 5 * 29.95 / (1.28e4 * 0.133)
    assert p["M"] == pytest.approx(5 * 29.95 / (1.28e4 * 0.133), rel=1e-9)
    # DC gain of the model equals G_a K_t / (R k_total) = P(0)
    assert 5 * 29.95 / (44.3 * p["k_total"]) == pytest.approx(control.dcgain(single_axis_plant()), rel=1e-3)
    assert p["k_total"] == pytest.approx(3430.0, rel=0.03)  # close to the 3.43 N/mm design


def test_physical_linear_limit_matches_eq_3_1():
    m = physical.single_axis_physical("aluminium")
    f = np.concatenate([np.logspace(0, np.log10(80), 100), np.logspace(np.log10(200), 3, 60)])
    r = physical.linear_match(m, f)
    assert r["max_rel_error"] < 0.10
    low = physical.linear_match(m, np.logspace(0, 1, 30))
    assert low["max_rel_error"] < 0.01


def test_modes_of_fig_3_2_present():
    m = physical.single_axis_physical()
    fz = np.sort(np.abs(np.imag(m.sys.poles()))) / (2 * np.pi)
    for target in (98.0, 110.0, 153.0):
        assert np.min(np.abs(fz - target)) < 2.0


def test_plastic_bobbin_has_less_damping_and_phase_lead():
    al = physical.single_axis_physical("aluminium")
    pl = physical.single_axis_physical("plastic")
    assert pl.info["c"] < al.info["c"]
    f = 240.0
    ph_al = np.angle(np.asarray(al.position_tf()(2j * np.pi * f)).item(), deg=True)
    ph_pl = np.angle(np.asarray(pl.position_tf()(2j * np.pi * f)).item(), deg=True)
    assert (ph_pl - ph_al) % 360 > 0  # aluminium lags


def test_coil_time_constant_is_3_ms():
    m = physical.single_axis_physical()
    sys = m.sys
    t = np.linspace(0, 0.03, 3001)
    _, y = control.step_response(control.ss(sys.A, sys.B[:, [0]], sys.C[[1], :], 0), T=t)
    y = np.squeeze(y)
    i63 = np.argmax(y >= (1 - math.exp(-1)) * y[-1])
    assert t[i63] == pytest.approx(0.133 / 44.3, rel=0.03)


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
