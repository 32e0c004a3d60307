"""Lumped MMA model, Eqs. (2.1)-(2.7), beta invariance and the proportions optimiser."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nanopos.actuator import mma as lm
from nanopos.errors import NanoposError

MU0 = 4e-7 * math.pi
THESIS = dict(remanence=1.45, magnet_length=25.4e-3, pole_length=26e-3, magnet_radius=12.7e-3,
              gap_thickness=15e-3, resistivity=1.72e-8, magnet_density=7500.0)


def test_eq_2_1_hand_values():
    # F_m = B_r l_m / mu0; R_m = l_m/(pi mu0 r^2); R_g = ln(1 + t/r)/(2 pi mu0 l_p)
    assert lm.magnetomotive_force(1.45, 25.4e-3) == pytest.approx(1.45 * 25.4e-3 / MU0)
    assert lm.magnetomotive_force(1.45, 25.4e-3) == pytest.approx(29308.6, rel=1e-4)
    assert lm.magnet_reluctance(25.4e-3, 12.7e-3) == pytest.approx(25.4e-3 / (math.pi * MU0 * 12.7e-3 ** 2))
    assert lm.gap_reluctance(26e-3, 12.7e-3, 15e-3) == pytest.approx(math.log(1 + 15 / 12.7) / (2 * math.pi * MU0 * 26e-3))


def test_flux_and_gap_density_hand_calc():
    fm = lm.magnetomotive_force(1.45, 25.4e-3)
    rm = lm.magnet_reluctance(25.4e-3, 12.7e-3)
    rg = lm.gap_reluctance(26e-3, 12.7e-3, 15e-3)
    phi = lm.flux(fm, rm, rg)
    assert phi == pytest.approx(fm / (rm + 2 * rg))
    bg = lm.gap_flux_density(phi, 26e-3, 12.7e-3, 15e-3)
    assert bg == pytest.approx(phi / (2 * math.pi * 26e-3 * (12.7e-3 + 7.5e-3)))
    # Table 2.1 gives an air-gap flux density of 0.1-0.3 T; the lumped model (no leakage) sits at its top
    assert 0.1 < bg < 0.45


def test_closed_form_equals_composition_thesis_design():
    assert lm.beta_closed_form(**THESIS) == pytest.approx(lm.beta_lumped(**THESIS), rel=1e-12)
    # hand evaluation of Eq. (2.6)
    den = 25.4 * 26 / 12.7 ** 2 + math.log(1 + 15 / 12.7)
    root = math.sqrt(math.pi * 25.4e-3 * 26e-3 * 15e-3 / (4 * 1.72e-8 * 7500 * 12.7e-3 ** 2 * (12.7e-3 + 7.5e-3)))
    assert lm.beta_closed_form(**THESIS) == pytest.approx(1.45 / den * root, rel=1e-12)


def test_beta_from_constants_thesis_consistency():
    # Table 2.1: 4.5 N/sqrt(W) and 106 g give 13.8 ~ 14 sqrt(Hz)
    assert lm.beta_from_constants(4.5 * math.sqrt(44.3), 44.3, 0.106) == pytest.approx(13.82, abs=0.01)
    with pytest.raises(NanoposError):
        lm.beta_from_constants(30.0, 0.0, 0.1)


def test_scaling_spread_numerically_zero():
    assert lm.beta_scaling_spread([0.25, 0.5, 1, 2, 4], **THESIS) < 1e-12


lengths = st.floats(2e-3, 40e-3)


@settings(max_examples=60, deadline=None)
@given(lm_=lengths, lp=lengths, rm=lengths, tm=lengths, alpha=st.floats(0.05, 20), d=st.floats(0.05e-3, 2e-3),
       i=st.floats(0.01, 10), fill=st.floats(0.2, 0.9))
def test_beta_invariant_to_scale_wire_and_current(lm_, lp, rm, tm, alpha, d, i, fill):
    kw = dict(remanence=1.3, magnet_length=lm_, pole_length=lp, magnet_radius=rm, gap_thickness=tm,
              resistivity=1.7e-8, magnet_density=7500.0, copper_fill=fill)
    ref = lm.beta_closed_form(**kw)
    got = lm.beta_lumped(alpha=alpha, wire_diameter=d, current=i, **kw)
    assert got == pytest.approx(ref, rel=1e-9)


def test_fill_scaling():
    b1 = lm.beta_closed_form(**THESIS)
    b2 = lm.beta_closed_form(**THESIS, copper_fill=math.pi / 16)
    assert b2 == pytest.approx(b1 / 2)


def test_beta_map_shape_and_values():
    r = np.array([8e-3, 12.7e-3])
    t = np.array([10e-3, 15e-3, 20e-3])
    B = lm.beta_map(r, t, 25.4e-3, 26e-3)
    assert B.shape == (3, 2)
    assert B[1, 1] == pytest.approx(lm.beta_closed_form(**THESIS))


def test_constraint_helpers():
    assert lm.min_magnet_length(5e-3, 10e-3) == pytest.approx(20e-3)   # Eq. (2.10)
    assert lm.min_coil_length(5e-3, 12.7e-3) == pytest.approx(22.7e-3)  # Eq. (2.11)


def test_optimiser_beats_grid_and_respects_constraints():
    opt = lm.optimise_proportions(stroke=5e-3, coil_separation=10e-3, magnet_length=25.4e-3,
                                  max_outer_radius=36.8e-3, non_coil_radial=9.1e-3)
    assert opt.coil_length >= 2 * 5e-3 + opt.magnet_radius - 1e-9
    assert opt.magnet_radius + opt.coil_thickness + 9.1e-3 <= 36.8e-3 + 1e-9
    # brute force over a feasible grid (coil length at its Eq. 2.11 minimum and free) never does better
    best = 0.0
    for rm in np.linspace(3e-3, 27e-3, 49):
        for tc in np.linspace(2e-3, 27e-3, 51):
            if rm + tc + 9.1e-3 > 36.8e-3:
                continue
            for lc in np.linspace(10e-3 + rm, 10e-3 + rm + 60e-3, 25):
                best = max(best, float(lm.beta_closed_form(1.45, 25.4e-3, lc, rm, tc, 1.72e-8, 7500.0)))
    assert opt.beta >= best * (1 - 1e-6)
    assert opt.beta > lm.beta_closed_form(**THESIS)


def test_optimiser_refuses_short_magnet():
    with pytest.raises(NanoposError, match=r"Eq. \(2.10\).*short by 2"):
        lm.optimise_proportions(stroke=5e-3, coil_separation=10e-3, magnet_length=18e-3)
