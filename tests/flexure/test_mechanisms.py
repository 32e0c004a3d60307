"""Builder: Mechanisms I/II and the XY mechanism against hand derivations and independent solvers."""

import control
import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from nanopos.flexure import analysis as A
from nanopos.flexure import library as L
from nanopos.flexure import mechanism as Mm

P = L._p()
KA = L.dpfm_stiffness(P)


def eq_4_11(y1, m1, m2, m3, kA, k, length):
    """Eq. (4.11) as printed (consistent, per issue 3) -> (M, K, b, c)."""
    al = -0.6 * y1 / length
    M = np.array([[m1 + m2 + m3, -al * (m2 + m3), al * (m2 + 2 * m3)],
                  [al * m1, m1, 0.0],
                  [al * (2 * m1 + m2), -al**2 * m2, m2 * (al**2 - 1)]])
    K = np.array([[kA, -al * kA, 2 * al * kA], [0, k, -k], [0, k, -2 * k]])
    return M, K


@given(y=st.floats(-5e-3, 5e-3), dm=st.floats(-30, 40))
@settings(max_examples=25, deadline=None)
def test_builder_reproduces_eq_4_11(y, dm):
    m2 = P["m"] * (1 + dm / 100)
    M, K = eq_4_11(y, P["m1"], m2, P["M"], KA, 2 * KA, P["L"])
    w_ref = np.sort(np.sqrt(sla.eigvals(K, M).real)) / (2 * np.pi)
    fm = A.model("mech1", y, mass_dev={"2": dm})
    np.testing.assert_allclose(A.modes(fm.lin)[0][0], w_ref, rtol=1e-9)
    # zeros of X1/P from Eq. (4.11) with python-control, against the builder's pencil
    Mi = np.linalg.inv(M)
    n = 3
    sys = control.ss(np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, np.zeros((n, n))]]),
                     np.r_[np.zeros(n), Mi @ [1, 0, 0]][:, None], np.r_[[1, 0, 0], np.zeros(n)][None, :], 0)
    zr = np.sort(np.abs(control.zeros(sys)))
    zo = np.sort(np.abs(A.zeros_s(A.zeros_mu(fm.lin, *fm.siso()))[0]))
    np.testing.assert_allclose(zo, zr, rtol=1e-6)


def test_dof_counts_follow_the_thesis():
    assert A.model("mech1").lin.M.shape[1] == 3       # §4.4.2
    assert A.model("mech2").lin.M.shape[1] == 4       # §4.4.3
    fm = A.model("xy", 0.0)
    assert fm.lin.M.shape[1] == 10                    # §4.5: 13 stages x 2 - 16 PFMs
    assert len(fm.mech.stages) == 13 and len(fm.mech.pfms) == 16


def test_operating_point_static_solution_eq_4_6():
    fm = A.model("mech1", 5e-3)
    q = fm.equilibrium.q[0]
    names = fm.mech.coord_names()
    Y1, Y2, X2 = q[names.index("1.y")], q[names.index("2.y")], q[names.index("2.x")]
    assert Y1 == pytest.approx(5e-3) and Y2 == pytest.approx(2.5e-3, rel=1e-9)          # Eq. (4.6a)
    assert X2 == pytest.approx(0.6 * Y2**2 / P["L"], rel=1e-9)                          # Eq. (4.6b)
    assert fm.equilibrium.load_scale[0, 0] == pytest.approx(KA * 5e-3, rel=1e-9)        # F = a EI/L^3 Y1
    assert abs(q[names.index("1.x")]) < 1e-15 and abs(q[names.index("3.x")]) < 1e-15   # Eq. (4.6c)


def test_first_modes_hand_estimates():
    # Mech I X mode: sqrt(kA / (m1 + m2 + m3)) at Y=0 (no coupling)
    f = A.modes(A.model("mech1", 0.0).lin)[0][0]
    assert f[0] == pytest.approx(np.sqrt(KA / (P["m1"] + P["m"] + P["M"])) / (2 * np.pi), rel=1e-9)
    # Y modes at Y = 0: m1 - k - m2 - k - ground (k = 2 a EI/L^3 per PFM), decoupled from X
    k = 2 * KA
    wy = np.sqrt(sla.eigvalsh(np.array([[k, -k], [-k, 2 * k]]), np.diag([P["m1"], P["m"]]))) / (2 * np.pi)
    np.testing.assert_allclose(f[1:], wy, rtol=1e-9)
    # XY: X mode ~ sqrt(4 kA / m_eff), m_eff = m1 + m3 + m9 + Ma + secondaries (2, 8 full; 4, 10, 7, 13 quarter)
    fx = A.modes(A.model("xy", 0.0).lin)[0][0]
    m_eff = P["m1"] + 2 * P["M"] + P["Ma"] + 2 * P["m"] + 4 * P["m"] / 4
    assert fx[0] == pytest.approx(np.sqrt(4 * KA / m_eff) / (2 * np.pi), rel=2e-3)


def test_table_4_2_nmp_pairs():
    out = {}
    for dm in (-10, 10, 30):
        fm = A.model("mech2", 5e-3, mass_dev={"2": dm})
        out[dm] = int(A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso())).nmp_pairs[0])
    assert out == {-10: 0, 10: 1, 30: 0}


def test_same_orientation_copy_shows_no_nmp():
    desc = L.mech2()
    desc["dpfm"][1]["beam_axis_deg"] = 0.0     # second DPFM not mirrored
    for dm in (-10, 10, 30):
        fm = A.model(desc, 5e-3, mass_dev={"2": dm})
        assert A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso())).nmp_pairs_total[0] == 0


def test_symmetric_mech2_cancels_poles():
    fm = A.model("mech2", 5e-3)
    f = A.modes(fm.lin)[0][0]
    z = np.abs(A.zeros_s(A.zeros_mu(fm.lin, *fm.siso()))[0]) / (2 * np.pi)
    for fk in (f[1], f[2]):             # modes 2 and 3 are cancelled by zeros (node at stage 1)
        assert np.min(np.abs(z - fk)) < 1e-6 * fk


def test_thickness_scales_frequencies_not_nmp_count():
    for dm in (10, 30):
        n = [int(A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso())).nmp_pairs_total[0])
             for fm in (A.model("mech2", 5e-3, {"2": dm}, thickness=t) for t in (0.6e-3, 0.63e-3, 0.64e-3))]
        assert len(set(n)) == 1
    f1 = A.modes(A.model("mech2", 5e-3, thickness=0.6e-3).lin)[0][0]
    f2 = A.modes(A.model("mech2", 5e-3, thickness=0.63e-3).lin)[0][0]
    np.testing.assert_allclose(f2 / f1, (0.63 / 0.6) ** 1.5, rtol=1e-9)


def test_damping_to_min_phase_threshold_against_control_zeros():
    fm = A.model("mech2", 5e-3, mass_dev={"2": 10})
    s = A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso()))
    beta = float(s.damping_to_min_phase[0])
    assert beta > 0
    for factor, expect_nmp in ((0.9, True), (1.1, False)):
        z = control.zeros(A.state_space(fm, beta=factor * beta))
        z = z[np.abs(z) > 2 * np.pi * 100]
        assert bool(np.any(z.real > 0)) is expect_nmp
    # analytic damped zeros agree with control's
    zc = np.sort_complex(control.zeros(A.state_space(fm, beta=0.5 * beta)))
    za = np.sort_complex(A.damped_zeros(A.zeros_mu(fm.lin, *fm.siso())[0], 0.5 * beta))
    np.testing.assert_allclose(np.sort(np.abs(za)), np.sort(np.abs(zc)), rtol=1e-6)
    np.testing.assert_allclose(np.sort(za.real), np.sort(zc.real), atol=1e-6 * np.max(np.abs(zc)))


def test_margin_is_re_over_abs_of_worst_zero():
    fm = A.model("mech2", 5e-3, mass_dev={"2": 10})
    mu = A.zeros_mu(fm.lin, *fm.siso())
    z = A.zeros_s(mu)[0]
    worst = max(abs(v.real) / abs(v) for v in z if v.real > 0)
    assert A.nmp_summary(mu).nmp_margin[0] == pytest.approx(worst, rel=1e-12)


def test_frequency_response_matches_control():
    fm = A.model("mech2", 5e-3, mass_dev={"2": 10})
    f = np.array([10.0, 100.0, 140.0, 160.0])
    H = A.frequency_response(fm.lin, *fm.siso(), f, beta=1e-5)[0]
    Hc = control.frequency_response(A.state_space(fm, beta=1e-5), 2 * np.pi * f).complex.ravel()
    np.testing.assert_allclose(H, Hc, rtol=1e-8)


def test_modal_expansion_eq_4_19_sums_to_transfer_function():
    fm = A.model("mech2", 5e-3, mass_dev={"2": -10})
    fr, r = A.residues(fm.lin, *fm.siso())
    f = np.array([30.0, 120.0, 170.0])
    w = 2 * np.pi * f
    G = np.sum(r[0][None] / ((2 * np.pi * fr[0][None]) ** 2 - w[:, None] ** 2), axis=1)
    np.testing.assert_allclose(G, A.frequency_response(fm.lin, *fm.siso(), f)[0].real, rtol=1e-9)


@given(st.lists(st.floats(-20, 20), min_size=13, max_size=13), st.floats(-5e-3, 5e-3))
@settings(max_examples=30, deadline=None)
def test_residue_screen_never_misses_complex_zeros(dev, y):
    mech = Mm.build(L.xy())
    cm = Mm.compile_mechanism(mech)
    mf = 1 + np.array(dev)[None] / 100
    fm = A.linear_models(cm, y, mf)
    b, c = fm.siso()
    _, r = A.residues(fm.lin, b, c)
    nmp = A.nmp_summary(A.zeros_mu(fm.lin, b, c), (0, 1e6))
    if not A.residue_screen(r)[0]:
        assert nmp.nmp_pairs_total[0] == 0


def test_residue_screen_rules_out_collocated_case():
    fm = A.model("mech2", 5e-3, mass_dev={"2": 10})
    b = fm.lin.b[:, :, 0]
    _, r = A.residues(fm.lin, b, b)        # collocated: all residues >= 0
    assert not A.residue_screen(r)[0]


def test_geometric_stiffness_switch():
    # with a stiffness asymmetry the DPFM split is unequal, axial loads appear and the switch matters
    kw = dict(stiffness_dev={"D1.1": 10})
    fg = A.modes(A.model("mech2", 5e-3, **kw).lin)[0][0]
    fn = A.modes(A.model("mech2", 5e-3, geometric=False, **kw).lin)[0][0]
    assert np.max(np.abs(fg / fn - 1)) > 1e-6
    # ... while for the symmetric mechanism there is no axial load and it does not
    f0 = A.modes(A.model("mech2", 5e-3).lin)[0][0]
    f0n = A.modes(A.model("mech2", 5e-3, geometric=False).lin)[0][0]
    np.testing.assert_allclose(f0, f0n, rtol=1e-12)


def test_load_stiffening_emerges_from_the_axial_constraint():
    # one PFM with an axial tension P: transverse tangent stiffness 2 (a - i p) EI/L^3, Eq. (4.1)
    desc = {"name": "pfm", "beam": {"length": P["L"], "thickness": P["T"], "height": P["H"], "youngs_modulus": P["E"]},
            "stage": [{"name": "s", "mass": 1.0}],
            "pfm": [{"name": "p", "base": "ground", "end": "s", "beam_axis_deg": 0}],
            "input": [{"name": "Fx", "stage": "s", "axis_deg": 0}, {"name": "Fy", "stage": "s", "axis_deg": 90}],
            "output": [{"name": "Y", "stage": "s", "axis_deg": 90}]}
    cm = Mm.compile_mechanism(Mm.build(desc))
    ei_l3 = P["E"] * P["H"] * P["T"] ** 3 / 12 / P["L"] ** 3
    for p in (-5.0, 0.0, 10.0):
        tension = p * ei_l3 * P["L"]
        eq = Mm.equilibrium(cm, np.stack([cm.B[:, 0], cm.B[:, 1]], 1), force=np.array([[tension, 1e-3]]))
        lin = Mm.linearize(cm, eq)
        k = float(lin.K[0, 0, 0] / (lin.T[0, 1, 0] ** 2))
        assert k == pytest.approx(2 * (12 + 0.6 * p) * ei_l3, rel=1e-6)


def test_two_dimensional_operating_point():
    cm = A.compile_description("xy")
    fm = A.linear_models(cm, np.array([[2e-3, -3e-3]]), op_inputs=["Fx", "Fy"], op_outputs=["X1", "Y1"])
    names = cm.mech.coord_names()
    q = fm.equilibrium.q[0]
    assert q[names.index("1.x")] == pytest.approx(2e-3) and q[names.index("1.y")] == pytest.approx(-3e-3)


def test_nmp_threshold_is_inside_range_and_consistent():
    thr = A.nmp_threshold("mech2", {"2": 10}, 5e-3)
    assert 0 < thr < 5e-3
    for y, n in ((0.98 * thr, 0), (1.02 * thr, 1)):
        fm = A.model("mech2", y, mass_dev={"2": 10})
        assert A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso())).nmp_pairs[0] == n


def test_intentional_asymmetry_keeps_xy_minimum_phase():
    cm = A.compile_description("xy")
    ys = np.linspace(-5e-3, 5e-3, 21)
    mf = np.repeat(Mm.mass_factors(cm.mech, {"2": 30})[None], len(ys), 0)
    fm = A.linear_models(cm, ys, mf)
    s = A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso()), (0, 1e6))
    assert np.all(s.nmp_pairs_total == 0)
    fm0 = A.linear_models(cm, ys)
    assert np.any(A.nmp_summary(A.zeros_mu(fm0.lin, *fm0.siso())).nmp_pairs > 0)
