"""DP flexure bearing (§2.3.3) against hand calculations and the builder."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nanopos.errors import NanoposError
from nanopos.flexure import analysis as A
from nanopos.flexure import bearing as B

T, W, L, E = 0.75e-3, 25.4e-3, 80e-3, 68.9e9


def test_motion_stiffness_hand_calculation():
    ei = E * W * T**3 / 12
    r = B.thesis_bearing()
    assert r.motion_stiffness == pytest.approx(24 * ei / L**3, rel=1e-12)   # 2.884 N/mm
    assert r.motion_stiffness / 1e3 == pytest.approx(2.884, abs=1e-3)


def test_stress_and_safety_factor_hand_calculation():
    sigma = 3 * E * T * 2.5e-3 / L**2
    r = B.thesis_bearing()
    assert r.max_beam_stress == pytest.approx(sigma, rel=1e-12)
    assert r.safety_factor == pytest.approx(276e6 / sigma, rel=1e-12)
    # the allowed stroke at the design safety factor gives exactly that factor back
    assert B.safety_factor(276e6, E, T, L, r.stroke_at_design_safety) == pytest.approx(4.0, rel=1e-12)


def test_natural_frequency_with_moving_masses():
    r = B.thesis_bearing()
    assert r.natural_frequency == pytest.approx(np.sqrt(r.motion_stiffness / 0.148) / (2 * np.pi), rel=1e-12)
    r2 = B.thesis_bearing(secondary_mass=0.01)
    assert r2.natural_frequency == pytest.approx(np.sqrt(r.motion_stiffness / (0.148 + 0.005)) / (2 * np.pi))


def test_offaxis_x_matches_builder_full_model():
    desc = {"name": "dp", "model": "full", "beam": {"length": L, "thickness": T, "height": W, "youngs_modulus": E},
            "stage": [{"name": "s", "mass": 0.148}, {"name": "m", "mass": 0.01}],
            "dpfm": [{"name": "D", "ends": ["s", "ground"], "secondary": "m", "beam_axis_deg": 0.0}],
            "input": [{"name": "Fy", "stage": "s", "axis_deg": 90}, {"name": "Fx", "stage": "s", "axis_deg": 0}],
            "output": [{"name": "Y", "stage": "s", "axis_deg": 90}, {"name": "X", "stage": "s", "axis_deg": 0}],
            "operating_point": {"input": "Fy", "output": "Y", "value": 0.0}}
    for d in (0.0, 2e-3, 5e-3):
        fm = A.model(desc, d)
        b, c = fm.siso("Fx", "X")
        k = 1 / float(c[0] @ np.linalg.solve(fm.lin.K[0], b[0]))
        assert k == pytest.approx(float(B.dpfm_bearing_x_stiffness(E, W, T, L, d)), rel=1e-9)
    # at zero deflection: two PFMs' elastic axial stiffness 2 E W T / L in series
    assert float(B.dpfm_bearing_x_stiffness(E, W, T, L, 0.0)) == pytest.approx(E * W * T / L, rel=1e-12)


def test_z_stiffness_at_centre_is_guided_bending():
    Iz = T * W**3 / 12
    kz = B.offaxis_stiffness_curve(0.0, T, W, L, E)[1]
    assert float(kz) == pytest.approx(2 * 12 * E * Iz / L**3, rel=1e-12)


@given(st.floats(0.0, 8e-3), st.floats(0.0, 8e-3))
@settings(max_examples=40, deadline=None)
def test_offaxis_stiffness_falls_with_displacement(d1, d2):
    lo, hi = sorted((d1, d2))
    kx, kz = B.offaxis_stiffness_curve(np.array([lo, hi]), T, W, L, E)
    assert kx[1] <= kx[0] * (1 + 1e-12) and kz[1] <= kz[0] * (1 + 1e-12)


def test_snap_in_check():
    r = B.thesis_bearing(negative_stiffness=1.3e3)
    assert r.snap_in_stable and r.snap_in_margin == pytest.approx(
        min(r.offaxis_x_stiffness, r.offaxis_z_stiffness) / 1.3e3)
    weak = B.thesis_bearing(negative_stiffness=1e8)
    assert not weak.snap_in_stable


@pytest.mark.parametrize("kw,msg", [
    (dict(thickness=-1e-3), "thickness must be > 0"),
    (dict(spacing=0.5e-3), "spacing"),
    (dict(stroke=20e-3), "beyond the beam constraint"),
    (dict(length=float("nan")), "length must be"),
])
def test_impossible_designs_refused(kw, msg):
    args = dict(thickness=T, width=W, length=L, spacing=40e-3)
    args.update(kw)
    with pytest.raises(NanoposError, match=msg):
        B.dp_bearing(**args)
