"""Optional third DoF (stage rotation) with the full PFM relations, Eq. (4.3), and Eq. (4.5)."""

import copy

import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.flexure import analysis as A
from nanopos.flexure import library as L
from nanopos.flexure import mechanism as Mm
from nanopos.flexure import pfm

Lb, T, H, E, W = 47.5e-3, 0.63e-3, 25e-3, 6.9e10, 9.22e-3
EI = E * H * T**3 / 12


def one_pfm(**extra):
    d = {"name": "r", "model": "full", "rotation": True,
         "beam": {"length": Lb, "thickness": T, "height": H, "youngs_modulus": E},
         "stage": [{"name": "s", "mass": 0.3, "inertia": 2e-4}],
         "pfm": [{"name": "p", "base": "ground", "end": "s", "beam_axis_deg": 0, "half_spacing": W}],
         "input": [{"name": "M", "stage": "s", "dof": "rotation"}, {"name": "F", "stage": "s", "axis_deg": 90}],
         "output": [{"name": "theta", "stage": "s", "dof": "rotation"}, {"name": "Y", "stage": "s", "axis_deg": 90}]}
    d.update(extra)
    return d


def static_compliance(fm, i, o):
    b, c = fm.siso(i, o)
    return float(c[0] @ np.linalg.solve(fm.lin.K[0], b[0]))


def test_rotational_compliance_is_eq_4_3():
    fm = A.model(one_pfm(), 0.0)
    cth = float(pfm.rotational_compliance(0.0, T / Lb, Lb / W))
    # Theta = c_theta (m - (c/a) f): dTheta/dM = c_theta L/EI, dTheta/dF = -(c/a) c_theta L^2/EI
    assert static_compliance(fm, "M", "theta") == pytest.approx(cth * Lb / EI, rel=1e-9)
    assert static_compliance(fm, "F", "theta") == pytest.approx(-(-6 / 12) * cth * Lb**2 / EI, rel=1e-9)
    # reciprocity (symmetric compliance) and Eq. (4.1) for the transverse part
    assert static_compliance(fm, "M", "Y") == pytest.approx(static_compliance(fm, "F", "theta"), rel=1e-12)
    assert static_compliance(fm, "F", "Y") == pytest.approx(1 / (24 * EI / Lb**3), rel=1e-3)


def test_moment_arms_assemble_into_rotational_stiffness():
    D = 0.04
    d = one_pfm()
    d["pfm"] = [{"name": "p1", "base": "ground", "end": "s", "beam_axis_deg": 0, "half_spacing": W,
                 "attach_end": [D, 0.0]},
                {"name": "p2", "base": "ground", "end": "s", "beam_axis_deg": 0, "half_spacing": W,
                 "attach_end": [-D, 0.0]}]
    cm = Mm.compile_mechanism(Mm.build(d))
    K = Mm.stiffness_matrix(cm, np.ones((1, 2)), np.zeros((1, 3)))[0]
    cth = float(pfm.rotational_compliance(0.0, T / Lb, Lb / W))
    C = np.array([[1 / (24 * EI / Lb**3), 0.5 * cth * Lb**2 / EI], [0.5 * cth * Lb**2 / EI, cth * Lb / EI]])
    kyy, kyt, ktt = np.linalg.inv(C)[0, 0], np.linalg.inv(C)[0, 1], np.linalg.inv(C)[1, 1]
    assert K[2, 2] == pytest.approx(2 * kyy * D**2 + 2 * ktt, rel=1e-9)
    assert K[1, 2] == pytest.approx(2 * kyt, rel=1e-9)
    assert K[1, 1] == pytest.approx(2 * kyy, rel=1e-9)


def test_simplified_rotation_reproduces_the_two_dof_model():
    # Eq. (4.5): Theta = 0 rigid; rollers also block rotation -> identical to the 2-DoF model
    d = copy.deepcopy(L.mech2())
    d["rotation"] = True
    for st in d["stage"]:
        st["inertia"] = 1e-4
    for dm in (-10, 10):
        f3 = A.modes(A.model(d, 5e-3, mass_dev={"2": dm}).lin)[0][0]
        f2 = A.modes(A.model("mech2", 5e-3, mass_dev={"2": dm}).lin)[0][0]
        np.testing.assert_allclose(f3, f2, rtol=1e-9)
        fm = A.model(d, 5e-3, mass_dev={"2": dm})
        assert A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso())).nmp_pairs[0] == (1 if dm == 10 else 0)


def test_full_rotation_mechanism_runs_and_adds_modes():
    d = copy.deepcopy(L.mech2())
    d["rotation"] = True
    d["model"] = "full"
    for st in d["stage"]:
        st["inertia"] = 1e-4
    for e in d["dpfm"]:
        e["half_spacing"] = [12.81e-3 / 2, 18.44e-3 / 2]
    fm = A.model(d, 5e-3, mass_dev={"2": 10})
    f = A.modes(fm.lin)[0][0]
    f2 = A.modes(A.model("mech2", 5e-3, mass_dev={"2": 10}).lin)[0][0]
    assert fm.lin.M.shape[1] > 4
    np.testing.assert_allclose(f[:4], f2, rtol=2e-2)       # constraint compliance barely moves the low modes
    assert A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso())).nmp_pairs[0] == 1


def test_rotation_needs_inertia_and_spacing():
    d = one_pfm()
    del d["stage"][0]["inertia"]
    with pytest.raises(NanoposError, match="stage 's': 'inertia'"):
        Mm.build(d)
    d = one_pfm()
    del d["pfm"][0]["half_spacing"]
    with pytest.raises(NanoposError, match="pfm 'p': 'half_spacing'"):
        Mm.build(d)
    d = copy.deepcopy(L.mech1())
    d["output"].append({"name": "t", "stage": "1", "dof": "rotation"})
    with pytest.raises(NanoposError, match="needs rotation = true"):
        Mm.build(d)
