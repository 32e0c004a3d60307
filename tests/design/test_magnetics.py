"""Axisymmetric FE magnetostatics against independent references."""

import math

import numpy as np
import pytest
from scipy.special import ellipe, ellipk

from nanopos.actuator import coil
from nanopos.actuator import magnetics as fe
from nanopos.actuator.geometry import MMAGeometry
from nanopos.actuator.ironfree import force_constant_ironfree
from nanopos.errors import NanoposError

G = MMAGeometry()
N = float(coil.coil_turns(0.455e-3, G.coil_thickness, G.coil_length, 0.63))
X = np.array([-5e-3, -2e-3, 0.0, 3e-3, 5e-3])


@pytest.fixture(scope="module")
def iron_solution():
    return fe.coil_solve(G, N, x=X)


def test_ironfree_fe_matches_magpylib():
    """Built-in cross-check: FE reciprocity at mu_r = 1 vs direct Lorentz force in magpylib's field."""
    kt_fe = fe.coil_solve(G, N, x=X, iron=False).force_constant
    kt_mp = force_constant_ironfree(G, N, X)
    np.testing.assert_allclose(kt_fe, kt_mp, rtol=3e-3)
    assert 30 < kt_mp[2] < 40


def _coil_linkage_of_magnet(x_magnet):
    """Flux linkage [Wb] of the series coils due to the magnet at x (magnet-only solve, with iron)."""
    from skfem import Functional

    mesh = fe._build_mesh(G, fe.mesh_size(G, "medium"), magnet_centers=(x_magnet,))
    basis, psi = fe._solve(G, mesh, G.iron_relative_permeability, 1.0, 0.0, x_magnet)
    area = G.coil_thickness * G.coil_length

    @Functional
    def link(w):
        _, sign, _ = fe._materials(G, G.iron_relative_permeability, w.x, None)
        return sign * (N / area) * w["psi"]

    return 2 * math.pi * link.assemble(basis, psi=basis.interpolate(psi))


def test_reciprocity_against_virtual_work_with_iron(iron_solution):
    """K_t(0) by reciprocity (one coil solve) equals dLambda/dx from magnet-only solves at moved positions.

    (The Lorentz force on the coils is not the mover force once iron is present: part of the
    reaction acts on the back iron; the co-energy derivative gives the force on the magnet.)
    """
    h = 1e-3
    kt_vw = (_coil_linkage_of_magnet(h) - _coil_linkage_of_magnet(-h)) / (2 * h)
    assert kt_vw == pytest.approx(iron_solution.force_constant[2], rel=3e-3)


def test_iron_raises_kt_and_profile_is_symmetric(iron_solution):
    kt = iron_solution.force_constant
    assert kt[2] > fe.coil_solve(G, N, x=[0.0], iron=False).force_constant[0] * 1.05
    assert kt[0] == pytest.approx(kt[-1], rel=1e-6)       # even in x
    nonuni = (kt[2] - kt.min()) / kt[2]
    assert 0.05 < nonuni < 0.10                            # thesis: 9 %, < 10 %


def test_mesh_convergence(iron_solution):
    med = fe.coil_solve(G, N, x=X, mesh="medium")
    np.testing.assert_allclose(iron_solution.force_constant, med.force_constant, rtol=2e-3)
    assert iron_solution.inductance == pytest.approx(med.inductance, rel=2e-3)


def test_fe_beta_scale_invariance():
    betas = []
    for a in (0.5, 1.0, 2.0):
        g = G.scaled(a)
        n = float(coil.coil_turns(0.455e-3, g.coil_thickness, g.coil_length, 0.63))
        R = float(coil.coil_resistance(n, 0.455e-3, g.coil_inner_radius, g.coil_thickness))
        kt = fe.coil_solve(g, n, x=[0.0]).force_constant[0]
        betas.append(kt / math.sqrt(R * g.magnet_mass))
    assert (max(betas) - min(betas)) / np.mean(betas) < 2e-3


def _loop_mutual(a, b, d):
    k2 = 4 * a * b / ((a + b) ** 2 + d ** 2)
    k = np.sqrt(k2)
    return 4e-7 * math.pi * np.sqrt(a * b) * ((2 / k - k) * ellipk(k2) - 2 / k * ellipe(k2))


def test_ironfree_inductance_vs_wheeler_and_maxwell():
    """L = 2 L_self - 2 M (opposed coils in series): Wheeler's formula + Maxwell's loop mutual inductance."""
    L_fe = fe.coil_solve(G, N, x=[0.0], iron=False).inductance
    a = G.coil_inner_radius + G.coil_thickness / 2
    L_self = coil.wheeler_multilayer_inductance(N, a, G.coil_length, G.coil_thickness)
    t, w = np.polynomial.legendre.leggauss(6)
    r = 0.5 * G.coil_thickness * t + a
    wr = 0.5 * G.coil_thickness * w
    (l0, l1), (u0, u1) = G.coil_z_ranges
    zl = 0.5 * (l1 - l0) * t + 0.5 * (l1 + l0)
    zu = 0.5 * (u1 - u0) * t + 0.5 * (u1 + u0)
    wz = 0.5 * G.coil_length * w
    n_density = N / (G.coil_thickness * G.coil_length)
    M = 0.0
    for ri, wri in zip(r, wr):
        for rj, wrj in zip(r, wr):
            d = zu[:, None] - zl[None, :]
            M += wri * wrj * np.sum(np.outer(wz, wz) * _loop_mutual(ri, rj, d))
    M *= n_density ** 2
    assert L_fe == pytest.approx(2 * L_self - 2 * M, rel=0.03)


def test_reluctance_force_towards_centre_and_odd():
    f = fe.reluctance_force(G, [-5e-3, 0.0, 2.5e-3, 5e-3])
    assert abs(f[1]) < 1e-3
    assert f[0] == pytest.approx(-f[3], rel=1e-3)
    assert f[3] < 0 and f[2] < 0 and f[3] < f[2]          # restoring, growing with x
    assert 0.5 < -f[3] < 1.2                               # ~0.8 N at 5 mm


def test_back_iron_not_saturated(iron_solution):
    b = fe.magnet_field_peak_iron(G) + iron_solution.peak_iron_flux_density_per_amp * 0.6
    assert b < 1.6  # 1020 steel saturates at 1.6 T (§2.3.1): linear iron is adequate


def test_geometry_refusals():
    with pytest.raises(NanoposError, match="positive"):
        MMAGeometry(magnet_radius=-1e-3)
    with pytest.raises(NanoposError, match="do not fit.*by 5 mm"):
        MMAGeometry(coil_length=30e-3)
    with pytest.raises(NanoposError, match=r"longer than the magnet allows.*exceeded by 0.3 mm"):
        MMAGeometry().check_stroke(8e-3)
    with pytest.raises(NanoposError, match="metres"):
        MMAGeometry(magnet_length=25.4)
    with pytest.raises(NanoposError):
        fe.mesh_size(G, "ultra")
    with pytest.raises(NanoposError):
        fe.coil_solve(G, -5.0)


@pytest.mark.slow
def test_fine_mesh_agrees_with_coarse_default():
    coarse = fe.coil_solve(G, N, x=X)
    fine = fe.coil_solve(G, N, x=X, mesh="fine")
    np.testing.assert_allclose(coarse.force_constant, fine.force_constant, rtol=1e-3)
    assert coarse.inductance == pytest.approx(fine.inductance, rel=1e-3)
    f_c = fe.reluctance_force(G, [5e-3])[0]
    f_f = fe.reluctance_force(G, [5e-3], mesh="fine")[0]
    assert f_c == pytest.approx(f_f, rel=1e-2)
