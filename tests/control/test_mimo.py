"""MIMO analysis of the 2x2 XY loop: RGA, Gershgorin, generalized Nyquist, decoupler (issue 12, item 4)."""

import json
import warnings

import control
import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.control import mimo as mm
from nanopos.errors import NanoposError
from nanopos.plant import compose
from nanopos.system import load_system

S = control.tf("s")
DT = 1e-4


@pytest.fixture(scope="module")
def xy():
    s = load_system("xy")
    return s, [compose.controller(s, 0), compose.controller(s, 1)]


@pytest.fixture(scope="module")
def analyses():
    return {key: mm.xy_analysis(*key) for key in (("linear", (0.0, 0.0)), ("physics", (0.0, 0.0)),
                                                  ("physics", (0.0, 3e-3)), ("physics", (3e-3, 3e-3)))}


def _gain(M):
    M = np.asarray(M, float)
    return control.ss(np.zeros((0, 0)), np.zeros((0, M.shape[1])), np.zeros((M.shape[0], 0)), M)


def _mimo(entries):
    """A 2x2 state space from SISO entries (no Slycot: each entry realised, then mixed)."""
    blocks = control.append(*[control.ss(e) for row in entries for e in row])
    sin = np.array([[1, 0], [0, 1], [1, 0], [0, 1]])
    sout = np.array([[1, 1, 0, 0], [0, 0, 1, 1]])
    return control.ss(_gain(sout) * blocks * _gain(sin))


# ----------------------------------------------------------------------------- RGA and Gershgorin
def test_rga_of_the_distillation_column():
    G0 = np.array([[87.8, -86.4], [108.2, -109.6]])
    lam = mm.rga(G0).real
    l11 = 1 / (1 - (-86.4 * 108.2) / (87.8 * -109.6))         # 35.07 (Skogestad & Postlethwaite)
    assert lam[0, 0] == pytest.approx(l11, rel=1e-12) and lam[0, 0] == pytest.approx(35.07, abs=0.01)
    assert lam == pytest.approx(np.array([[l11, 1 - l11], [1 - l11, l11]]), rel=1e-12)
    assert mm.rga_number(lam) == pytest.approx(4 * (l11 - 1), rel=1e-12)


def test_rga_of_a_diagonal_plant_is_identity_at_every_frequency():
    P = _mimo([[2 / (S + 1), 0 * S], [0 * S, 5 / (S ** 2 + S + 100)]])
    f = np.geomspace(0.01, 100, 50)
    Pjw = mm.frequency_response_matrix(P, f)
    assert Pjw.shape == (50, 2, 2)
    assert Pjw[:, 1, 1] == pytest.approx(np.asarray(5 / ((2j * np.pi * f) ** 2 + 2j * np.pi * f + 100)), rel=1e-9)
    lam = mm.rga(Pjw)
    assert np.max(np.abs(lam - np.eye(2))) < 1e-12 and np.max(mm.rga_number(lam)) < 1e-12
    with pytest.raises(NanoposError, match="singular"):
        mm.rga(np.ones((2, 2)))


def test_frequency_response_matrix_discrete_and_frf():
    P = control.sample_system(_mimo([[1 / (S + 1), 0.5 / (S + 2)], [0.2 / (S + 3), 1 / (S + 4)]]), DT, "zoh")
    f = np.array([0.0, 10.0, 1000.0, 5000.0])
    M = mm.frequency_response_matrix(P, f)
    z = np.exp(2j * np.pi * f * DT)
    assert M[:, 0, 1] == pytest.approx(np.asarray(P[0, 1](z)).reshape(-1), rel=1e-9)
    assert mm.frequency_response_matrix(M, f) == pytest.approx(M)
    with pytest.raises(NanoposError, match="Nyquist"):
        mm.frequency_response_matrix(P, [6000.0])
    with pytest.raises(NanoposError, match="n_f"):
        mm.frequency_response_matrix(M[:3], f)


def test_gershgorin_radii_and_return_difference():
    M = np.array([[1.0, 2.0], [3.0, 4.0]])
    c, r = mm.gershgorin_radii(M, "column")
    assert c.real.tolist() == [1.0, 4.0] and r.tolist() == [3.0, 2.0]
    assert mm.gershgorin_radii(M, "row")[1].tolist() == [2.0, 3.0]
    # I + L = [[3, 0.5], [0.5, 2]]: excluded; [[1.2, 0.5], [0.5, 2]] at the 2nd frequency: radius 0.5 < 1.2
    L = np.array([[[2.0, 0.5], [0.5, 1.0]], [[0.2, 0.5], [0.5, 1.0]], [[-0.8, 0.5], [0.5, 1.0]]])
    g = mm.gershgorin_check(L, [1.0, 2.0, 3.0])
    assert g.excluded.tolist() == [True, True, False] and not g.dominant
    assert g.worst_ratio == pytest.approx(0.5 / 0.2) and g.worst_hz == 3.0


# ----------------------------------------------------------------------------- generalized Nyquist
MIX = np.array([[1.0, 0.2], [0.1, 1.0]])


def _cases():
    third = control.ss(control.tf([1], [1, 3, 3, 1]))                       # 1/(s+1)^3: SISO k_crit = 8
    P3 = control.append(third, third) * _gain(MIX)
    unst = control.ss(control.tf([1], [1, -1]))                             # open loop pole at +1, per axis
    Pu = control.append(unst, unst) * _gain(MIX)
    return {"stable": (P3 * 4.0, True, 0, 0), "unstable": (P3 * 7.5, False, 0, 2),   # each diagonal loop alone is stable (7.5 < 8)
            "open-loop unstable, stabilised": (Pu * 3.0, True, 2, 0),
            "open-loop unstable, gain too low": (Pu * 0.5, False, 2, 2)}


@pytest.mark.parametrize("name", list(_cases()))
@pytest.mark.parametrize("discrete", [False, True])
def test_generalized_nyquist_agrees_with_closed_loop_poles(name, discrete):
    L, stable, p_ol, z_cl = _cases()[name]
    if discrete:
        L = control.sample_system(L, 0.01, "zoh")
    gn = mm.generalized_nyquist(L)
    ok, poles = mm.closed_loop_poles_verdict(L)
    assert (gn.stable, ok) == (stable, stable)
    assert (gn.open_loop_unstable, gn.closed_loop_unstable) == (p_ol, z_cl)
    assert gn.encirclements == p_ol - z_cl
    n_out = int(np.sum(np.abs(poles) > 1)) if discrete else int(np.sum(poles.real > 0))
    assert n_out == z_cl and gn.discrete == discrete
    assert gn.loci.shape == (gn.f_hz.size, 2)


def test_characteristic_loci_are_the_eigenvalues_and_continuous():
    L = _cases()["stable"][0]
    f = np.geomspace(0.01, 100, 400)
    Ljw = mm.frequency_response_matrix(L, f)
    loci = mm.characteristic_loci(Ljw)
    assert np.prod(1 + loci, axis=1) == pytest.approx(np.linalg.det(np.eye(2) + Ljw), rel=1e-9)
    g = 4.0 / (2j * np.pi * f + 1) ** 3                        # L = 4 g MIX: loci 4 g mu_k, mu = 1 +- sqrt(0.02)
    a = np.column_stack([g * (1 + np.sqrt(0.02)), g * (1 - np.sqrt(0.02))])
    a = a if abs(loci[0, 0] - a[0, 0]) < abs(loci[0, 0] - a[0, 1]) else a[:, ::-1]
    assert loci == pytest.approx(a, rel=1e-9, abs=1e-12)      # each branch follows one locus: no swaps


# ----------------------------------------------------------------------------- decoupled design
def test_static_decoupler_diagonalises_the_dc_gain(xy):
    P = mm.xy_plant("physics", (3e-3, 3e-3))
    D = mm.decoupler(P)
    P0 = mm.frequency_response_matrix(P, [0.0])[0].real
    PD = P0 @ D
    assert abs(PD[0, 1]) < 1e-12 * abs(PD[0, 0]) and abs(PD[1, 0]) < 1e-12 * abs(PD[1, 1])
    assert np.diagonal(PD) == pytest.approx(np.diagonal(P0), rel=1e-12)
    assert D[0, 1] == pytest.approx(-0.00853, abs=2e-5)            # the mechanism's 0.85 % static coupling
    K = mm.decoupled_controller(D, xy[1])
    f = np.array([1.0, 70.0])
    Kjw = mm.frequency_response_matrix(K, f)
    Cjw = mm.frequency_response_matrix(mm.diagonal_controller(xy[1]), f)
    assert (K.ninputs, K.noutputs) == (2, 2) and Kjw == pytest.approx(D @ Cjw, rel=1e-9)


def test_crossover_decoupler_is_exact_for_a_misalignment():
    P = mm.xy_plant("linear")
    Pc = mm.frequency_response_matrix(P, [70.0])[0]
    PD = Pc @ mm.decoupler(P, 70.0)
    assert abs(PD[0, 1]) < 1e-9 * abs(PD[0, 0]) and PD[0, 0] == pytest.approx(Pc[0, 0], rel=1e-9)
    # a plant whose rows have different phases: the real approximation reduces, not removes, the coupling
    P2 = _mimo([[1 / (S + 1), 0.3 / (S + 10)], [0.3 / (S + 0.1), 1 / (S + 2)]])
    M = mm.frequency_response_matrix(P2, [1.0])[0]
    after = M @ mm.decoupler(P2, 1.0)
    assert np.max(mm.diagonal_dominance(after)) < 0.5 * np.max(mm.diagonal_dominance(M))
    with pytest.raises(NanoposError, match="singular"):
        mm.decoupler(np.ones((2, 2)))


# ----------------------------------------------------------------------------- the XY loop
def test_xy_linear_plant_rga_is_that_of_the_misalignment(analyses):
    r = analyses[("linear", (0.0, 0.0))]
    e = 0.01
    for x in r["rga"]:
        assert x["lambda11"] == pytest.approx(1 / (1 - e * e), rel=1e-9)
    assert r["plant_dominance_max"] == pytest.approx(e, rel=1e-9)
    pa, dc = r["per_axis"], r["decoupled"]
    assert pa["gershgorin_dominant"] and pa["agree"] and pa["nyquist_stable"] and pa["poles_stable"]
    assert 0.010 < pa["gershgorin_worst_ratio"] < 0.03                   # 0.0165 near 58 Hz
    assert dc["gershgorin_worst_ratio"] < 1e-8                            # P D is diagonal: L is diagonal


def test_xy_physics_rga_and_stability_over_the_operating_points(analyses):
    r0 = analyses[("physics", (0.0, 0.0))]
    assert r0["rga_number_max"] < 1e-9 and r0["per_axis"]["nyquist_stable"] and r0["per_axis"]["agree"]
    r33 = analyses[("physics", (3e-3, 3e-3))]
    assert 5.0 < r33["rga_number_max"] < 10.0 and 17.0 < r33["rga_number_max_hz"] < 19.0     # the split 18 Hz pair
    assert r33["plant_dominance_max"] > 1.0
    assert r33["per_axis"]["nyquist_stable"] and r33["per_axis"]["poles_stable"]
    assert not r33["per_axis"]["gershgorin_dominant"] and 2.0 < r33["per_axis"]["gershgorin_worst_ratio"] < 3.5
    r03 = analyses[("physics", (0.0, 3e-3))]
    for name in ("per_axis", "decoupled"):      # the 140 Hz mode of the X path destabilises C_yy there
        x = r03[name]
        assert (x["nyquist_stable"], x["poles_stable"]) == (False, False)
        assert (x["open_loop_unstable_poles"], x["nyquist_encirclements"], x["nyquist_closed_loop_unstable"]) == (0, -2, 2)
        assert 1.0 < x["max_pole_radius"] < 1.001
        assert 130.0 < x["gershgorin_worst_hz"] < 150.0


# ----------------------------------------------------------------------------- on the twin
def test_twin_runs_a_decoupled_mimo_controller(xy):
    from nanopos.sim import XYTwin
    from nanopos.sim.experiments import Circle, CrossAxis

    s, Cs = xy
    K = mm.decoupled_controller(mm.decoupler(mm.xy_plant("linear")), Cs)
    out = {}
    for name, ctrl in (("per_axis", Cs), ("decoupled", K)):
        with warnings.catch_warnings():        # the 5 mm circle exceeds the 20 W advisory rating
            warnings.simplefilter("ignore", RuntimeWarning)
            tw = XYTwin(seed=1, fidelity="full", controller=ctrl, noise=False)
            out[name, "cross"] = CrossAxis(amplitude=1e-3, frequency=1.0).run(tw).metrics["cross_rms_m"]
            tw = XYTwin(seed=1, fidelity="full", controller=ctrl, noise=False)
            out[name, "circle"] = Circle(diameter=5e-3, frequency=1.0).run(tw).metrics["contour_rms_m"]
    assert out["per_axis", "cross"] == pytest.approx(188e-9, rel=0.05)
    assert out["decoupled", "cross"] < 5e-9
    assert out["per_axis", "circle"] == pytest.approx(8.62e-6, rel=0.02)
    assert out["per_axis", "circle"] - out["decoupled", "circle"] == pytest.approx(14e-9, abs=6e-9)
    with pytest.raises(NanoposError, match="2x2"):
        XYTwin(fidelity="linear", controller=control.append(*[control.ss(c) for c in Cs + Cs[:1]]))


def test_twin_physics_cross_axis_at_3_3_mm(xy):
    from nanopos.sim import XYTwin
    from nanopos.sim.experiments import CrossAxis

    s, Cs = xy
    K = mm.decoupled_controller(mm.decoupler(mm.xy_plant("physics", (3e-3, 3e-3))), Cs)
    res = {}
    for name, ctrl in (("per_axis", Cs), ("decoupled", K)):
        tw = XYTwin(seed=1, fidelity="physics", controller=ctrl, noise=False)
        with warnings.catch_warnings():        # holding (3, 3) mm exceeds the 20 W advisory rating
            warnings.simplefilter("ignore", RuntimeWarning)
            res[name] = CrossAxis(amplitude=1e-3, frequency=1.0, hold=(3e-3, 3e-3)).run(tw).metrics["cross_rms_m"]
        assert tw.schedule_point == (3e-3, 3e-3)
    assert res["per_axis"] == pytest.approx(126e-9, rel=0.1)
    assert res["decoupled"] < 0.25 * res["per_axis"]


# ----------------------------------------------------------------------------- CLI
def _run(capsys, *argv):
    rc = main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_mimo_json_text_and_plot(capsys, tmp_path):
    png = tmp_path / "mimo.png"
    rc, o, e = _run(capsys, "control", "mimo", "--fidelity", "physics", "--point", "0,3e-3", "--plot", str(png),
                    "--json")
    assert rc == 0, e
    r = json.loads(o)
    assert r["point_m"] == [0.0, 0.003] and r["loop_rate_hz"] == 10000.0 and r["written"] == [str(png)]
    assert r["per_axis"]["nyquist_stable"] is False and r["per_axis"]["agree"] is True
    assert {"f_hz", "lambda11_re", "lambda11_im", "lambda11_abs", "rga_number"} <= set(r["rga"][0])
    assert png.stat().st_size > 10_000
    rc, o, e = _run(capsys, "control", "mimo", "--fidelity", "physics", "--point", "0,3e-3", "--plot", str(png))
    assert rc != 0 and "exists" in e and "--force" in e
    rc, o, e = _run(capsys, "control", "mimo")
    assert rc == 0, e
    assert "lambda11 1.0001" in o and "verdicts agree" in o and "UNSTABLE" not in o


@pytest.mark.parametrize("argv, msg", [(["--point", "0,3e-3"], "--fidelity physics"),
                                       (["--fidelity", "physics", "--point", "1,2,3"], "--point must be X,Y"),
                                       (["--fidelity", "physics", "--point", "0,0.01"], "stroke"),
                                       (["--decouple-hz", "-1"], "--decouple-hz")])
def test_cli_mimo_refuses_bad_options(capsys, argv, msg):
    rc, o, e = _run(capsys, "control", "mimo", *argv)
    assert rc != 0 and msg in e and len(e.strip().splitlines()) == 1
