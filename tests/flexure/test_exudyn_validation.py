"""PFM/DPFM models against geometrically exact 2D beams (Exudyn, 24 elements per beam).

Tolerances from issue 3: kinematic error <= 0.5 %, frequencies <= 1 %; transverse stiffness
versus axial load <= 1 %.  Eigenvalues are taken about the deformed static state.
"""

import numpy as np
import pytest

from nanopos.flexure import analysis as A
from nanopos.flexure import pfm

from .exudyn_ref import GuidedBeams      # exudyn is in the 'test' extra: a missing install fails loudly

L, T, H, E = 47.5e-3, 0.63e-3, 25e-3, 6.9e10
EI = E * H * T**3 / 12


def test_kinematic_error_at_2p5mm_matches_exact_beam():
    g = GuidedBeams(L, T, H, E, n_el=24)
    g.prescribe_tip_y(2.5e-3)
    d = g.solve()
    ref = -d[0]
    ours = -float(pfm.kinematic_axial_error_m(2.5e-3, L))
    assert d[1] == pytest.approx(2.5e-3, rel=1e-9)
    assert ours == pytest.approx(ref, rel=5e-3)
    assert ref == pytest.approx(0.0789e-3, rel=2e-3)   # a corotational FE model gives 0.0788 mm


@pytest.mark.parametrize("p", [-3.0, 0.0, 2.0, 5.0])
def test_transverse_stiffness_versus_axial_load(p):
    P_beam = p * EI / L**2                 # axial load on one beam of the PFM (tension +)
    g = GuidedBeams(L, T, H, E, n_el=24)
    y0 = g.solve(axial_force=P_beam)[1]
    dF = 12 * EI / L**3 * 1e-4
    y1 = g.solve(axial_force=P_beam, transverse_force=dF)[1]
    k_ref = dF / (y1 - y0)
    # Eq. (4.1) for the PFM (two beams, axial load 2 P_beam), halved per beam
    k_pfm = float(pfm.pfm_transverse_stiffness(E, H, T, L, axial_force=2 * P_beam))
    assert k_pfm / 2 == pytest.approx(k_ref, rel=1e-2)


def _desc(n_beams, model, y):
    beam = {"length": L, "thickness": T, "height": H, "youngs_modulus": E}
    d = {"name": "t", "model": model, "beam": beam, "stage": [{"name": "s", "mass": 0.284}],
         "input": [{"name": "Fy", "stage": "s", "axis_deg": 90}],
         "output": [{"name": "Y", "stage": "s", "axis_deg": 90}],
         "operating_point": {"input": "Fy", "output": "Y", "value": y}}
    if n_beams == 1:
        d["pfm"] = [{"name": "P", "base": "ground", "end": "s", "beam_axis_deg": 0}]
    else:
        d["stage"].append({"name": "m", "mass": 0.018})
        d["dpfm"] = [{"name": "D", "ends": ["s", "ground"], "secondary": "m", "beam_axis_deg": 180}]
    return d


@pytest.mark.parametrize("n_beams,deflection", [(1, 2.5e-3), (2, 5e-3)])
def test_modes_about_deflected_state(n_beams, deflection):
    # one guided-beam chain carries half the stage/secondary masses of a two-beam PFM/DPFM
    g = GuidedBeams(L, T, H, E, n_el=24, n_beams=n_beams, tip_mass=0.142, secondary_mass=0.009)
    g.prescribe_tip_y(deflection)
    g.solve()
    ref = g.eigenfrequencies_hz(2 * n_beams)
    fm = A.model(_desc(n_beams, "full", deflection))
    ours = A.modes(fm.lin)[0][0]
    np.testing.assert_allclose(ours, ref[:len(ours)], rtol=1e-2)
    # the simplified (rigid-axial, Eq. 4.4) model keeps the low transverse modes within 1 %
    simp = A.modes(A.model(_desc(n_beams, "simplified", deflection)).lin)[0][0]
    np.testing.assert_allclose(simp, ref[:len(simp)], rtol=1e-2)


@pytest.mark.parametrize("deflection", [1e-3, 5e-3])
def test_dpfm_bearing_stiffness_versus_deflection(deflection):
    from nanopos.flexure import bearing

    g = GuidedBeams(L, T, H, E, n_el=24, n_beams=2)
    g.prescribe_tip_y(deflection)
    x0 = g.solve()[0]
    dP = 1.0
    x1 = g.solve(axial_force=dP)[0]
    k_ref = 2 * dP / (x1 - x0)        # two beams per PFM in the lumped model
    k_bcm = float(bearing.dpfm_bearing_x_stiffness(E, H, T, L, deflection))
    assert k_bcm == pytest.approx(k_ref, rel=1e-2)
    fm = A.model({**_desc(2, "full", deflection), "input": [{"name": "Fy", "stage": "s", "axis_deg": 90},
                                                            {"name": "Fx", "stage": "s", "axis_deg": 0}],
                  "output": [{"name": "Y", "stage": "s", "axis_deg": 90}, {"name": "X", "stage": "s", "axis_deg": 0}]})
    b, c = fm.siso("Fx", "X")
    k_builder = 1 / float(c[0] @ np.linalg.solve(fm.lin.K[0], b[0]))
    assert k_builder == pytest.approx(k_bcm, rel=1e-9)


@pytest.mark.parametrize("deflection", [0.0, 2.5e-3])
def test_pfm_rotation_eq_4_3_against_rigid_stage_model(deflection):
    from .exudyn_ref import PFMRigidStage

    W = 9.22e-3
    ref = []
    for M in (0.0, 1.0):
        g = PFMRigidStage(L, T, H, E, W)
        if deflection:
            g.prescribe_stage_y(deflection)
        # (nothing loads the undeflected, unmoved stage: its rotation is exactly zero)
        ref.append(g.rotation_under_moment(M) if (M or deflection) else 0.0)
    y = deflection / L
    cth = float(pfm.rotational_compliance(y, T / L, L / W))
    # rotational compliance dTheta/dM = c_theta L / EI (elastic + elastokinematic, Eq. 4.3)
    assert ref[1] - ref[0] == pytest.approx(cth * L / EI, rel=5e-3)
    # parasitic rotation under the transverse force that holds the deflection: Theta = -c_theta (c/a) f
    f = deflection / L / float(pfm.transverse_compliance(0.0))
    assert ref[0] == pytest.approx(float(pfm.pfm_rotation(y, f, 0.0, 0.0, T / L, L / W)), rel=1e-2, abs=1e-9)
    # and the builder's rotation option reproduces the same compliance
    d = {"name": "r", "model": "full", "rotation": True,
         "beam": {"length": L, "thickness": T, "height": H, "youngs_modulus": E},
         "stage": [{"name": "s", "mass": 0.1, "inertia": 1e-4}],
         "pfm": [{"name": "p", "base": "ground", "end": "s", "beam_axis_deg": 0, "half_spacing": W}],
         "input": [{"name": "M", "stage": "s", "dof": "rotation"}, {"name": "F", "stage": "s", "axis_deg": 90}],
         "output": [{"name": "t", "stage": "s", "dof": "rotation"}, {"name": "Y", "stage": "s", "axis_deg": 90}],
         "operating_point": {"input": "F", "output": "Y", "value": deflection}}
    fm = A.model(d)
    b, c = fm.siso("M", "t")
    assert float(c[0] @ np.linalg.solve(fm.lin.K[0], b[0])) == pytest.approx(cth * L / EI, rel=1e-6)
