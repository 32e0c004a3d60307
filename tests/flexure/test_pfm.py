"""Beam constraint model PFM relations, Eqs. (4.1)-(4.5), against hand calculations."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nanopos.errors import NanoposError
from nanopos.flexure import pfm

L, T, H, E = 47.5e-3, 0.63e-3, 25e-3, 6.9e10


def test_kinematic_error_hand_calculation():
    # 0.6 * (2.5 mm)^2 / 47.5 mm = 0.078947 mm (thesis: ~0.08 mm)
    assert -pfm.kinematic_axial_error_m(2.5e-3, L) == pytest.approx(0.6 * 2.5e-3**2 / 47.5e-3, rel=1e-12)
    assert -pfm.kinematic_axial_error_m(2.5e-3, L) * 1e3 == pytest.approx(0.0789, abs=1e-4)


def test_compliances_hand_calculation():
    y = 2.5 / 47.5
    cx = 0.5 * ((0.63 / 47.5) ** 2 / 12 + y**2 / 700)
    assert pfm.axial_compliance(y, T / L) == pytest.approx(cx, rel=1e-12)
    assert cx == pytest.approx(9.31e-6, rel=1e-3)
    assert pfm.rotational_compliance(y, T / L, L / 9.22e-3) == pytest.approx((47.5 / 9.22) ** 2 * cx, rel=1e-12)
    assert pfm.transverse_compliance(0.0) == pytest.approx(1 / 24)


def test_second_moment_matches_table_4_1():
    # Table 4.1 prints I = 5.1e-13 m^4 ("5.1e-4 mm^3"): T = 0.63 mm gives 0.521 mm^4, T = 0.6 mm 0.45
    assert pfm.second_moment_of_area(H, T) == pytest.approx(5.1e-13, rel=3e-2)
    assert pfm.second_moment_of_area(H, 0.6e-3) == pytest.approx(4.5e-13, rel=1e-9)


def test_transverse_stiffness_unloaded_is_24_EI_over_L3():
    ei = E * H * T**3 / 12
    assert pfm.pfm_transverse_stiffness(E, H, T, L) == pytest.approx(24 * ei / L**3, rel=1e-12)


@given(st.floats(-15, 40))
@settings(max_examples=50, deadline=None)
def test_tension_stiffens_linearly(p):
    # k(p) = 2 (a - i p) EI/L^3 with i = -0.6: linear in p, slope 1.2 EI/L^3 per unit p
    ei = E * H * T**3 / 12
    P = p * ei / L**2
    k = pfm.pfm_transverse_stiffness(E, H, T, L, axial_force=P)
    assert k == pytest.approx((24 + 1.2 * p) * ei / L**3, rel=1e-10)


def test_axial_relation_reduces_to_eq_4_4_without_load():
    y = np.linspace(0, 0.05, 11)
    np.testing.assert_allclose(pfm.pfm_axial_displacement(y, 0.0, T / L), -0.6 * y**2)


def test_compressive_buckling_refused():
    with pytest.raises(NanoposError, match="buckling"):
        pfm.transverse_compliance(-25.0)


def test_negative_geometry_refused():
    with pytest.raises(NanoposError, match="beam length"):
        pfm.bending_stiffness_scale(E, H, T, -1.0)
